// Small formatting helpers shared by the console's modules.

/** Metres, with a sensible precision. */
export function metres(m) {
  if (m == null || !Number.isFinite(m)) return '–';
  return m >= 100 ? `${m.toFixed(0)} m` : `${m.toFixed(1)} m`;
}

/** Seconds as "1 min 05 s" or "12.3 s". */
export function duration(s) {
  if (s == null || !Number.isFinite(s)) return '–';
  if (s < 60) return `${s.toFixed(1)} s`;
  const min = Math.floor(s / 60);
  return `${min} min ${String(Math.round(s - min * 60)).padStart(2, '0')} s`;
}

/** Bytes as KB/MB/GB. */
export function bytes(n) {
  if (!Number.isFinite(n)) return '–';
  const units = ['B', 'KB', 'MB', 'GB', 'TB'];
  let i = 0;
  while (n >= 1024 && i < units.length - 1) { n /= 1024; i += 1; }
  return `${n.toFixed(i === 0 ? 0 : 1)} ${units[i]}`;
}

/** An ISO time as a short local date and time. */
export function when(iso) {
  if (!iso) return '–';
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toLocaleString(undefined, { year: 'numeric', month: 'short', day: 'numeric', hour: '2-digit', minute: '2-digit' });
}

/** Radians (counter-clockwise from +x) as degrees. */
export function degrees(rad) {
  return `${Math.round((rad * 180) / Math.PI)}°`;
}

/** A snake_case name as words. */
export function words(name) {
  return name ? String(name).replace(/_/g, ' ') : '–';
}

/** Creates an element with attributes and children. */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v == null || v === false) continue;
    if (k === 'class') node.className = v;
    else if (k === 'text') node.textContent = v;
    else node.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c != null) node.append(c);
  return node;
}

/** Fills a <dl> with [term, value] pairs. */
export function facts(dl, pairs) {
  dl.replaceChildren(...pairs.flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: v })]));
}
