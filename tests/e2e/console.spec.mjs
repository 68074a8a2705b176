// Browser test of the web console: Debian's headless chromium driven by
// playwright-core against a running `orchard serve`. It starts nothing:
//
//   ORCHARD_URL=http://127.0.0.1:8080 ORCHARD_E2E_MAP=/tmp/map/map.pcd node console.spec.mjs
//
// ORCHARD_E2E_ARTIFACTS (default: target/e2e-artifacts of the repository)
// receives the screenshots. CHROMIUM overrides /usr/bin/chromium. Exits
// non-zero at the first failed step.

import { mkdirSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
const BASE = (process.env.ORCHARD_URL || '').replace(/\/$/, '');
const MAP = process.env.ORCHARD_E2E_MAP;
const ARTIFACTS = process.env.ORCHARD_E2E_ARTIFACTS || path.resolve(here, '../../target/e2e-artifacts');
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const JOB_TIMEOUT_MS = 180_000;

if (!BASE || !MAP) {
  console.error('set ORCHARD_URL (the running service) and ORCHARD_E2E_MAP (a point cloud to upload)');
  process.exit(2);
}

// ---- tiny harness ---------------------------------------------------------

const results = [];
function check(cond, message) {
  if (!cond) throw new Error(message);
}

async function api(method, p, body) {
  const init = { method, headers: { Accept: 'application/json' } };
  if (body) { init.headers['Content-Type'] = 'application/json'; init.body = JSON.stringify(body); }
  const r = await fetch(`${BASE}${p}`, init);
  const json = await r.json().catch(() => null);
  return { status: r.status, json };
}

// ---- the run --------------------------------------------------------------

mkdirSync(ARTIFACTS, { recursive: true });
const profile = mkdtempSync(path.join(tmpdir(), 'orchard-e2e-profile-'));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: CHROMIUM,
  headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync'],
  viewport: { width: 1440, height: 900 },
});
const page = context.pages()[0] || await context.newPage();
page.setDefaultTimeout(20_000);
const pageErrors = [];
page.on('pageerror', (e) => pageErrors.push(String(e)));
page.on('console', (m) => {
  // Failed API answers (the 422 this test provokes) are logged by the browser itself; script errors are not like that.
  if (m.type() === 'error' && !/Failed to load resource/.test(m.text())) pageErrors.push(m.text());
});

const shot = async (name) => {
  const file = path.join(ARTIFACTS, `${name}.png`);
  await page.screenshot({ path: file, fullPage: false });
  return file;
};

const ctx = {};

/** Drags from map point (x, y) a couple of metres along `heading`, in the current mode. */
async function dragPose(x, y, heading) {
  const a = await page.evaluate(([x, y]) => window.orchardConsole.toScreen(x, y), [x, y]);
  const b = await page.evaluate(([x, y]) => window.orchardConsole.toScreen(x, y),
    [x + 2.5 * Math.cos(heading), y + 2.5 * Math.sin(heading)]);
  await page.mouse.move(a.x, a.y);
  await page.mouse.down();
  await page.mouse.move(b.x, b.y, { steps: 8 });
  await page.mouse.up();
}

/** How many canvas pixels are close to the route colour (#e8590c). */
const ROUTE_PIXELS = () => {
  const c = document.getElementById('canvas');
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let n = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (Math.abs(d[i] - 0xe8) < 24 && Math.abs(d[i + 1] - 0x59) < 24 && Math.abs(d[i + 2] - 0x0c) < 24) n += 1;
  }
  return n;
};
const routePixels = () => page.evaluate(ROUTE_PIXELS);

const steps = [
  ['the console loads with its assets and no script errors', async () => {
    const response = await page.goto(`${BASE}/`);
    check(response && response.status() === 200, `GET / answered ${response && response.status()}`);
    await page.waitForFunction(() => window.orchardConsole !== undefined);
    await page.locator('#server-status[data-state="ok"]').waitFor();
    ctx.shots = [await shot('01-console')];
  }],

  ['a map uploaded through the file input is processed', async () => {
    await page.setInputFiles('#file-input', MAP);
    await page.locator('#upload-pct', { hasText: '100%' }).waitFor();
    await page.waitForFunction(() => {
      const s = document.getElementById('job-progress').dataset.jobState;
      return s === 'succeeded' || s === 'failed' || s === 'cancelled';
    }, null, { timeout: JOB_TIMEOUT_MS });
    const jobState = await page.getAttribute('#job-progress', 'data-job-state');
    check(jobState === 'succeeded', `the job ended ${jobState}: ${await page.textContent('#error-text')}`);
    const jobId = await page.getAttribute('#job-progress', 'data-job-id');
    const job = await api('GET', `/v1/jobs/${jobId}`);
    check(job.json.state === 'succeeded', `the API says the job is ${job.json.state}`);
    ctx.mapId = job.json.map_id;
    ctx.version = job.json.version;
  }],

  ['the map appears in the list with its version', async () => {
    await page.locator(`.map-item[data-map-id="${ctx.mapId}"] .badge-ready`).waitFor();
    await page.locator('#versions tr.current').waitFor();
  }],

  ['the trees are drawn, as many as the API has', async () => {
    await page.waitForFunction(([id, v]) => {
      const d = document.getElementById('map-view').dataset;
      return d.state === 'ready' && d.mapId === id && d.mapVersion === String(v);
    }, [ctx.mapId, ctx.version]);
    const drawn = Number(await page.getAttribute('#map-view', 'data-tree-count'));
    const trees = await api('GET', `/v1/maps/${ctx.mapId}/trees`);
    check(trees.status === 200, `GET trees answered ${trees.status}`);
    ctx.trees = trees.json.trees;
    check(drawn > 0, 'no tree is drawn');
    check(drawn === ctx.trees.length, `${drawn} trees drawn, the API has ${ctx.trees.length}`);
    ctx.shots.push(await shot('02-map'));
  }],

  ['clicking a tree shows its details', async () => {
    const tree = ctx.trees[0];
    const p = await page.evaluate(([x, y]) => window.orchardConsole.toScreen(x, y), [tree.centre[0], tree.centre[1]]);
    await page.mouse.click(p.x, p.y);
    await page.locator(`#tree-info[data-tree-id="${tree.id}"]`).waitFor();
    const title = await page.textContent('#tree-title');
    check(title.includes(String(tree.id)), `the tree panel says "${title}"`);
  }],

  ['a start and a goal set by click-drag draw the route', async () => {
    const graph = (await api('GET', `/v1/maps/${ctx.mapId}/graph`)).json;
    const [ox, oy] = graph.origin;
    const access = graph.nodes.filter((n) => n.kind === 'access').map((n) => ({ x: n.pose.x + ox, y: n.pose.y + oy, heading: n.pose.heading }));
    check(access.length >= 2, `the graph has ${access.length} access nodes`);
    // The two access nodes furthest apart that the API can route between.
    const pairs = [];
    for (const a of access) for (const b of access) if (a !== b) pairs.push([Math.hypot(a.x - b.x, a.y - b.y), a, b]);
    pairs.sort((p, q) => q[0] - p[0]);
    let chosen = null;
    for (const [, a, b] of pairs.slice(0, 40)) {
      const pose = ({ x, y, heading }) => ({ x, y, heading });
      const r = await api('POST', `/v1/maps/${ctx.mapId}/routes`, { start: pose(a), goal: { pose: pose(b) } });
      if (r.status === 200) { chosen = { a, b, route: r.json }; break; }
    }
    check(chosen, 'the API found no route between the furthest access nodes');
    ctx.start = chosen.a;
    await page.click('.seg[data-mode="start"]');
    await dragPose(chosen.a.x, chosen.a.y, chosen.a.heading);
    await page.click('.seg[data-mode="goal"]');
    await dragPose(chosen.b.x, chosen.b.y, chosen.b.heading);
    await page.locator('#map-view[data-route-length]').waitFor();
    const shown = Number(await page.getAttribute('#map-view', 'data-route-length'));
    const expected = chosen.route.length_m;
    check(shown > 0, `the drawn route is ${shown} m long`);
    check(Math.abs(shown - expected) <= Math.max(2, 0.1 * expected), `the drawn route is ${shown} m, the API's for these nodes ${expected} m`);
    const pixels = await routePixels();
    check(pixels > 200, `only ${pixels} route-coloured pixels on the canvas`);
    check(await page.isHidden('#error-banner'), `an error is shown: ${await page.textContent('#error-text')}`);
    ctx.shots.push(await shot('03-route'));
  }],

  ['a start inside a tree row is refused in words', async () => {
    const tree = ctx.trees.find((t) => t.row_id != null) || ctx.trees[0];
    await page.click('.seg[data-mode="start"]');
    await dragPose(tree.centre[0], tree.centre[1], 0);
    await page.locator('#error-banner').waitFor({ state: 'visible' });
    const text = (await page.textContent('#error-text')).trim();
    check(text.length > 10, `the error says only "${text}"`);
    check(!text.includes('{') && !/\b422\b/.test(text), `the error is not in plain words: "${text}"`);
    check(/row|tree|route/i.test(text), `the error does not say what is wrong: "${text}"`);
    check(!(await page.getAttribute('#map-view', 'data-route-length')), 'a route is still drawn');
    ctx.shots.push(await shot('04-error'));
  }],

  ['the wrong vehicle profile is explained', async () => {
    await page.click('.seg[data-mode="start"]');
    await dragPose(ctx.start.x, ctx.start.y, ctx.start.heading);
    await page.locator('#map-view[data-route-length]').waitFor();
    const graph = (await api('GET', `/v1/maps/${ctx.mapId}/graph`)).json;
    const other = graph.vehicle.kind === 'ackermann' ? 'differential_drive' : 'ackermann';
    await page.selectOption('#vehicle', other);
    await page.locator('#error-banner').waitFor({ state: 'visible' });
    const text = await page.textContent('#error-text');
    check(/vehicle/i.test(text), `the error does not mention the vehicle: "${text}"`);
    await page.selectOption('#vehicle', '');
    await page.locator('#map-view[data-route-length]').waitFor();
    check(await page.isHidden('#error-banner'), 'the error stays after a good route');
  }],

  ['no script errors on the page', async () => {
    check(pageErrors.length === 0, `errors: ${pageErrors.join(' | ')}`);
  }],
];

let failed = 0;
for (const [name, run] of steps) {
  const t = Date.now();
  try {
    await run();
    results.push(name);
    console.log(`ok   ${name} (${Date.now() - t} ms)`);
  } catch (err) {
    failed += 1;
    console.log(`FAIL ${name}: ${err.message}`);
    try { console.log(`     screenshot: ${await shot('failure')}`); } catch { /* the page is gone */ }
    break;
  }
}

await context.close();
rmSync(profile, { recursive: true, force: true });
const skipped = steps.length - results.length - failed;
if (ctx.shots) console.log(`screenshots: ${ctx.shots.join(', ')}`);
console.log(`e2e: ${results.length} passed, ${failed} failed${skipped ? `, ${skipped} skipped` : ''}`);
process.exit(failed ? 1 : 0);
