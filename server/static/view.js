// The interactive 2D map: a canvas with pan (drag), zoom (wheel, pinch,
// keys), tree picking (click) and pose picking (click for the position,
// drag for the heading). Everything is kept in the map frame (metres, +y up);
// the graph's local coordinates get its origin added once, on load.

const COLOURS = {
  bounds: '#e9eeeb',
  grid: 'rgba(40, 70, 55, 0.06)',
  corridor: 'rgba(226, 211, 178, 0.65)',
  corridorEdge: 'rgba(190, 170, 128, 0.55)',
  rowBand: 'rgba(79, 157, 93, 0.10)',
  row: '#2e6b3b',
  tree: 'rgba(79, 157, 93, 0.78)',
  treeEdge: '#2e6b3b',
  treeSelected: '#ffd166',
  aisle: '#2f7fc1',
  headland: '#7b5ea7',
  turn: '#d08b1a',
  node: { access: '#1f5f94', turn_around: '#d08b1a', corridor_end: '#555f5a' },
  route: '#e8590c',
  routeCasing: 'rgba(255, 255, 255, 0.9)',
  start: '#1f9d55',
  goal: '#c92a2a',
};

const CLICK_SLOP_PX = 5;
const MIN_SCALE = 0.5; // px per metre
const MAX_SCALE = 400;

/** Points along one edge geometry piece (map frame, local + origin). */
function piecePoints(piece, ox, oy) {
  if (piece.type === 'line') return [[piece.from[0] + ox, piece.from[1] + oy], [piece.to[0] + ox, piece.to[1] + oy]];
  if (piece.type === 'arc') {
    const n = Math.max(4, Math.ceil(Math.abs(piece.sweep) / 0.1));
    const pts = [];
    for (let i = 0; i <= n; i += 1) {
      const a = piece.start_angle + (piece.sweep * i) / n;
      pts.push([piece.centre[0] + ox + piece.radius * Math.cos(a), piece.centre[1] + oy + piece.radius * Math.sin(a)]);
    }
    return pts;
  }
  if (piece.type === 'pivot') return [[piece.at[0] + ox, piece.at[1] + oy]];
  return [];
}

/** The point and direction halfway along a polyline. */
function midpoint(pts) {
  let total = 0;
  for (let i = 1; i < pts.length; i += 1) total += Math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]);
  let half = total / 2;
  for (let i = 1; i < pts.length; i += 1) {
    const [ax, ay] = pts[i - 1];
    const [bx, by] = pts[i];
    const l = Math.hypot(bx - ax, by - ay);
    if (l >= half && l > 0) {
      const t = half / l;
      return { x: ax + t * (bx - ax), y: ay + t * (by - ay), angle: Math.atan2(by - ay, bx - ax), length: total };
    }
    half -= l;
  }
  return null;
}

export class MapView {
  /**
   * @param {HTMLElement} container the element holding the canvas (gets data-* hooks)
   * @param {HTMLCanvasElement} canvas
   * @param {object} on callbacks: tree(tree|null), pose(kind, pose), cursor({x,y}|null), hover(tree|null)
   */
  constructor(container, canvas, on) {
    this.container = container;
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.on = on;
    this.data = null;
    this.route = null;
    this.poses = { start: null, goal: null };
    this.selectedTree = null;
    this.mode = 'pan';
    this.layers = { corridors: true, rows: true, trees: true, graph: true, arrows: true, nodes: true };
    this.view = { cx: 0, cy: 0, scale: 10 };
    this.pointers = new Map();
    this.gesture = null;
    this.frame = 0;
    this.resize = this.resize.bind(this);
    new ResizeObserver(this.resize).observe(container);
    this.bindInput();
    this.resize();
  }

  // ---- data --------------------------------------------------------------

  /** Shows a map: `trees`, `rows` (the /rows body) and `graph` (the /graph body). */
  setData({ trees, rows, graph }) {
    const [ox, oy] = graph ? graph.origin : [0, 0];
    const edges = graph ? graph.edges.map((e) => {
      const pieces = e.geometry.map((p) => ({ type: p.type, pts: piecePoints(p, ox, oy) }));
      const line = pieces.filter((p) => p.type !== 'pivot').flatMap((p) => p.pts);
      return { ...e, pieces, mid: line.length > 1 ? midpoint(line) : null };
    }) : [];
    const nodes = graph ? graph.nodes.map((n) => ({ ...n, x: n.pose.x + ox, y: n.pose.y + oy, heading: n.pose.heading })) : [];
    this.data = {
      trees: trees.trees,
      rows: rows ? rows.rows : [],
      corridors: (rows && rows.corridors) || [],
      direction: rows && rows.direction,
      nodes,
      nodeById: new Map(nodes.map((n) => [n.id, n])),
      edges,
      edgeById: new Map(edges.map((e) => [e.id, e])),
      bounds: this.boundsOf(trees.trees, nodes, graph),
    };
    this.selectedTree = null;
    this.route = null;
    this.poses = { start: null, goal: null };
    const d = this.container.dataset;
    d.state = 'ready';
    d.treeCount = String(this.data.trees.length);
    d.rowCount = String(this.data.rows.length);
    d.nodeCount = String(nodes.length);
    d.edgeCount = String(edges.length);
    delete d.routeLength;
    this.fit();
  }

  /** Empties the view (no map chosen, or loading). */
  clear(state = 'empty') {
    this.data = null;
    this.route = null;
    this.poses = { start: null, goal: null };
    const d = this.container.dataset;
    for (const k of ['treeCount', 'rowCount', 'nodeCount', 'edgeCount', 'routeLength', 'mapId', 'mapVersion']) delete d[k];
    d.state = state;
    this.redraw();
  }

  boundsOf(trees, nodes, graph) {
    let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
    const add = (x, y) => { x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y); };
    if (graph && graph.bounds && graph.bounds.length === 4) {
      add(graph.bounds[0] + graph.origin[0], graph.bounds[1] + graph.origin[1]);
      add(graph.bounds[2] + graph.origin[0], graph.bounds[3] + graph.origin[1]);
    }
    for (const t of trees) { add(t.min[0], t.min[1]); add(t.max[0], t.max[1]); }
    for (const n of nodes) add(n.x, n.y);
    if (!Number.isFinite(x0)) return [0, 0, 10, 10];
    return [x0, y0, x1, y1];
  }

  /** Draws a route (the POST /routes body), or removes it with null. */
  setRoute(route) {
    this.route = route;
    // Drawn at once, so the route is on the canvas when the hook says so.
    this.draw();
    if (route) this.container.dataset.routeLength = String(route.length_m);
    else delete this.container.dataset.routeLength;
  }

  /** Sets the start or goal pose marker ({x, y, heading} or null). */
  setPose(kind, pose) {
    this.poses[kind] = pose;
    this.redraw();
  }

  /** Highlights a tree (or none). */
  selectTree(tree) {
    this.selectedTree = tree;
    this.redraw();
  }

  setMode(mode) {
    this.mode = mode;
    this.container.dataset.mode = mode;
  }

  setLayer(name, on) {
    this.layers[name] = on;
    this.redraw();
  }

  /** The heading a pose gets when the user clicks without dragging: the nearest node's. */
  defaultHeading(x, y) {
    if (!this.data) return 0;
    let best = null;
    let bestD = Infinity;
    for (const n of this.data.nodes) {
      const d = Math.hypot(n.x - x, n.y - y);
      if (d < bestD) { bestD = d; best = n; }
    }
    if (best) return best.heading;
    const dir = this.data.direction;
    return dir ? Math.atan2(dir[1], dir[0]) : 0;
  }

  // ---- coordinates -------------------------------------------------------

  /** Map frame → CSS pixels inside the canvas. */
  project(x, y) {
    const { cx, cy, scale } = this.view;
    return [(x - cx) * scale + this.width / 2, this.height / 2 - (y - cy) * scale];
  }

  /** CSS pixels inside the canvas → map frame. */
  unproject(px, py) {
    const { cx, cy, scale } = this.view;
    return [(px - this.width / 2) / scale + cx, cy - (py - this.height / 2) / scale];
  }

  /** Map frame → viewport (client) coordinates, for tests and tooling. */
  toScreen(x, y) {
    const r = this.canvas.getBoundingClientRect();
    const [px, py] = this.project(x, y);
    return { x: r.left + px, y: r.top + py };
  }

  /** Viewport (client) coordinates → map frame. */
  toMap(clientX, clientY) {
    const r = this.canvas.getBoundingClientRect();
    const [x, y] = this.unproject(clientX - r.left, clientY - r.top);
    return { x, y };
  }

  fit() {
    if (!this.data) return;
    const [x0, y0, x1, y1] = this.data.bounds;
    const pad = 24;
    const sx = (this.width - 2 * pad) / Math.max(x1 - x0, 1);
    const sy = (this.height - 2 * pad) / Math.max(y1 - y0, 1);
    this.view = { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, scale: clamp(Math.min(sx, sy), MIN_SCALE, MAX_SCALE) };
    this.redraw();
  }

  zoomAt(px, py, factor) {
    const [mx, my] = this.unproject(px, py);
    const scale = clamp(this.view.scale * factor, MIN_SCALE, MAX_SCALE);
    this.view.scale = scale;
    // Keep the map point under the cursor where it was.
    this.view.cx = mx - (px - this.width / 2) / scale;
    this.view.cy = my + (py - this.height / 2) / scale;
    this.redraw();
  }

  panBy(dx, dy) {
    this.view.cx -= dx / this.view.scale;
    this.view.cy += dy / this.view.scale;
    this.redraw();
  }

  treeAt(x, y) {
    if (!this.data || !this.layers.trees) return null;
    let best = null;
    let bestD = Infinity;
    for (const t of this.data.trees) {
      const d = Math.hypot(t.centre[0] - x, t.centre[1] - y);
      const r = Math.max(t.crown_diameter / 2, 6 / this.view.scale);
      if (d <= r && d < bestD) { best = t; bestD = d; }
    }
    return best;
  }

  // ---- input -------------------------------------------------------------

  bindInput() {
    const c = this.canvas;
    const local = (e) => { const r = c.getBoundingClientRect(); return [e.clientX - r.left, e.clientY - r.top]; };

    c.addEventListener('pointerdown', (e) => {
      if (e.button !== undefined && e.button !== 0 && e.pointerType === 'mouse') return;
      c.setPointerCapture(e.pointerId);
      const [px, py] = local(e);
      this.pointers.set(e.pointerId, { px, py });
      if (this.pointers.size === 2) {
        // A second finger turns whatever the first began into a pinch.
        if (this.gesture && this.gesture.kind === 'pose') this.setPose(this.gesture.which, this.gesture.prev);
        this.container.classList.remove('panning');
        const [a, b] = [...this.pointers.values()];
        this.gesture = { kind: 'pinch', dist: Math.hypot(a.px - b.px, a.py - b.py), mid: [(a.px + b.px) / 2, (a.py + b.py) / 2] };
        return;
      }
      if (this.mode === 'start' || this.mode === 'goal') {
        if (!this.data) return;
        const [x, y] = this.unproject(px, py);
        const prev = this.poses[this.mode];
        this.gesture = { kind: 'pose', which: this.mode, prev, px, py, pose: { x, y, heading: this.defaultHeading(x, y) } };
        this.setPose(this.mode, this.gesture.pose);
      } else {
        this.gesture = { kind: 'pan', px, py, lastX: px, lastY: py, moved: 0 };
        this.container.classList.add('panning');
      }
    });

    c.addEventListener('pointermove', (e) => {
      const [px, py] = local(e);
      const [mx, my] = this.unproject(px, py);
      if (this.data) this.on.cursor({ x: mx, y: my });
      if (this.pointers.has(e.pointerId)) this.pointers.set(e.pointerId, { px, py });
      const g = this.gesture;
      if (!g) {
        const over = this.mode === 'pan' && this.treeAt(mx, my);
        this.container.classList.toggle('over-tree', Boolean(over));
        return;
      }
      if (g.kind === 'pinch' && this.pointers.size === 2) {
        const [a, b] = [...this.pointers.values()];
        const dist = Math.hypot(a.px - b.px, a.py - b.py);
        const mid = [(a.px + b.px) / 2, (a.py + b.py) / 2];
        this.panBy(mid[0] - g.mid[0], mid[1] - g.mid[1]);
        if (g.dist > 0) this.zoomAt(mid[0], mid[1], dist / g.dist);
        g.dist = dist;
        g.mid = mid;
      } else if (g.kind === 'pan') {
        this.panBy(px - g.lastX, py - g.lastY);
        g.moved = Math.max(g.moved, Math.hypot(px - g.px, py - g.py));
        g.lastX = px;
        g.lastY = py;
      } else if (g.kind === 'pose') {
        if (Math.hypot(px - g.px, py - g.py) >= CLICK_SLOP_PX) {
          g.pose = { ...g.pose, heading: Math.atan2(my - g.pose.y, mx - g.pose.x) };
          this.setPose(g.which, g.pose);
        }
      }
    });

    const end = (e) => {
      const [px, py] = local(e);
      this.pointers.delete(e.pointerId);
      const g = this.gesture;
      if (!g) return;
      if (g.kind === 'pinch') {
        if (this.pointers.size === 0) this.gesture = null;
        return;
      }
      this.gesture = null;
      this.container.classList.remove('panning');
      if (e.type === 'pointercancel') return;
      if (g.kind === 'pan' && g.moved < CLICK_SLOP_PX) {
        const [x, y] = this.unproject(px, py);
        const tree = this.treeAt(x, y);
        this.selectTree(tree);
        this.on.tree(tree);
      } else if (g.kind === 'pose') {
        this.on.pose(g.which, g.pose);
      }
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('pointerleave', () => { if (!this.gesture) this.on.cursor(null); });

    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      const [px, py] = local(e);
      const delta = e.deltaMode === 1 ? e.deltaY * 16 : e.deltaY;
      this.zoomAt(px, py, Math.exp(-delta * 0.0015));
    }, { passive: false });

    c.addEventListener('dblclick', (e) => {
      if (this.mode !== 'pan') return;
      const [px, py] = local(e);
      this.zoomAt(px, py, e.shiftKey ? 0.5 : 2);
    });

    this.container.addEventListener('keydown', (e) => {
      const step = 60;
      const keys = {
        '+': () => this.zoomAt(this.width / 2, this.height / 2, 1.25),
        '=': () => this.zoomAt(this.width / 2, this.height / 2, 1.25),
        '-': () => this.zoomAt(this.width / 2, this.height / 2, 0.8),
        ArrowLeft: () => this.panBy(step, 0),
        ArrowRight: () => this.panBy(-step, 0),
        ArrowUp: () => this.panBy(0, step),
        ArrowDown: () => this.panBy(0, -step),
      };
      if (keys[e.key]) { e.preventDefault(); keys[e.key](); }
    });
  }

  // ---- drawing -----------------------------------------------------------

  resize() {
    const r = this.container.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const firstSize = !this.width;
    this.width = Math.max(1, r.width);
    this.height = Math.max(1, r.height);
    this.canvas.width = Math.round(this.width * dpr);
    this.canvas.height = Math.round(this.height * dpr);
    this.dpr = dpr;
    if (firstSize && this.data) this.fit();
    this.draw();
  }

  redraw() {
    if (this.frame) return;
    this.frame = requestAnimationFrame(() => { this.frame = 0; this.draw(); });
  }

  draw() {
    const ctx = this.ctx;
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    ctx.clearRect(0, 0, this.width, this.height);
    if (!this.data) return;
    this.drawBackground(ctx);
    if (this.layers.corridors) this.drawCorridors(ctx);
    if (this.layers.rows) this.drawRows(ctx);
    if (this.layers.graph) this.drawEdges(ctx);
    if (this.layers.nodes) this.drawNodes(ctx);
    if (this.layers.trees) this.drawTrees(ctx);
    if (this.route) this.drawRoute(ctx);
    this.drawPose(ctx, this.poses.start, COLOURS.start, 'S');
    this.drawPose(ctx, this.poses.goal, COLOURS.goal, 'G');
    if (this.on.scale) this.on.scale(this.view.scale);
  }

  path(ctx, pts) {
    ctx.beginPath();
    pts.forEach(([x, y], i) => {
      const [px, py] = this.project(x, y);
      if (i === 0) ctx.moveTo(px, py); else ctx.lineTo(px, py);
    });
  }

  drawBackground(ctx) {
    const [x0, y0, x1, y1] = this.data.bounds;
    const [ax, ay] = this.project(x0, y1);
    const [bx, by] = this.project(x1, y0);
    ctx.fillStyle = COLOURS.bounds;
    ctx.fillRect(ax, ay, bx - ax, by - ay);
    // A grid at a round spacing that stays 40–200 px apart.
    const spacing = [1, 2, 5, 10, 20, 50, 100, 200, 500].find((s) => s * this.view.scale >= 40) || 1000;
    ctx.strokeStyle = COLOURS.grid;
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let x = Math.ceil(x0 / spacing) * spacing; x <= x1; x += spacing) {
      const [px] = this.project(x, 0);
      ctx.moveTo(px, ay); ctx.lineTo(px, by);
    }
    for (let y = Math.ceil(y0 / spacing) * spacing; y <= y1; y += spacing) {
      const [, py] = this.project(0, y);
      ctx.moveTo(ax, py); ctx.lineTo(bx, py);
    }
    ctx.stroke();
  }

  drawCorridors(ctx) {
    ctx.lineCap = 'round';
    ctx.lineJoin = 'round';
    for (const c of this.data.corridors) {
      if (!c.centreline || c.centreline.length < 2) continue;
      const w = Math.max((c.width_m || 1) * this.view.scale, 2);
      this.path(ctx, c.centreline);
      ctx.strokeStyle = COLOURS.corridorEdge;
      ctx.lineWidth = w + 2;
      ctx.stroke();
      ctx.strokeStyle = COLOURS.corridor;
      ctx.lineWidth = w;
      ctx.stroke();
    }
  }

  drawRows(ctx) {
    ctx.lineCap = 'round';
    ctx.lineJoin = 'round';
    for (const r of this.data.rows) {
      if (!r.polyline || r.polyline.length < 2) continue;
      this.path(ctx, r.polyline);
      ctx.strokeStyle = COLOURS.rowBand;
      ctx.lineWidth = Math.max((r.mean_crown_m || 2) * this.view.scale, 3);
      ctx.stroke();
      ctx.strokeStyle = COLOURS.row;
      ctx.lineWidth = 1.5;
      ctx.setLineDash([6, 4]);
      ctx.stroke();
      ctx.setLineDash([]);
    }
  }

  edgeColour(e) {
    return COLOURS[e.class] || COLOURS.aisle;
  }

  drawEdges(ctx) {
    ctx.lineCap = 'round';
    const arrows = this.layers.arrows && this.view.scale > 3;
    for (const e of this.data.edges) {
      ctx.strokeStyle = this.edgeColour(e);
      ctx.fillStyle = ctx.strokeStyle;
      ctx.lineWidth = e.class === 'turn' ? 1.2 : 1.6;
      for (const p of e.pieces) {
        if (p.type === 'pivot') {
          const [px, py] = this.project(p.pts[0][0], p.pts[0][1]);
          ctx.beginPath();
          ctx.arc(px, py, 4, 0, 2 * Math.PI);
          ctx.stroke();
        } else {
          this.path(ctx, p.pts);
          ctx.stroke();
        }
      }
      if (arrows && e.mid && e.mid.length * this.view.scale > 14) this.arrowHead(ctx, e.mid.x, e.mid.y, e.mid.angle, 6);
    }
  }

  arrowHead(ctx, x, y, angle, size) {
    const [px, py] = this.project(x, y);
    const a = -angle; // screen y points down
    ctx.beginPath();
    ctx.moveTo(px + size * Math.cos(a), py + size * Math.sin(a));
    ctx.lineTo(px + size * Math.cos(a + 2.5), py + size * Math.sin(a + 2.5));
    ctx.lineTo(px + size * Math.cos(a - 2.5), py + size * Math.sin(a - 2.5));
    ctx.closePath();
    ctx.fill();
  }

  drawNodes(ctx) {
    const r = clamp(this.view.scale * 0.12, 1.5, 3.5);
    for (const n of this.data.nodes) {
      const [px, py] = this.project(n.x, n.y);
      ctx.fillStyle = COLOURS.node[n.kind] || '#555';
      ctx.beginPath();
      ctx.arc(px, py, r, 0, 2 * Math.PI);
      ctx.fill();
    }
  }

  drawTrees(ctx) {
    const labels = this.view.scale > 14;
    ctx.font = '600 11px system-ui, sans-serif';
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    for (const t of this.data.trees) {
      const [px, py] = this.project(t.centre[0], t.centre[1]);
      const r = Math.max((t.crown_diameter / 2) * this.view.scale, 2.5);
      const selected = this.selectedTree && this.selectedTree.id === t.id;
      ctx.globalAlpha = 0.55 + 0.45 * clamp(t.score, 0, 1);
      ctx.beginPath();
      ctx.arc(px, py, r, 0, 2 * Math.PI);
      ctx.fillStyle = COLOURS.tree;
      ctx.fill();
      ctx.globalAlpha = 1;
      ctx.lineWidth = selected ? 3 : 1;
      ctx.strokeStyle = selected ? COLOURS.treeSelected : COLOURS.treeEdge;
      ctx.stroke();
      if (labels) {
        ctx.fillStyle = '#fff';
        ctx.fillText(String(t.id), px, py);
      }
    }
  }

  /** The route's polyline: start, the graph edges it takes, goal. */
  routePoints() {
    const r = this.route;
    const pts = [];
    const first = r.poses[0];
    if (first) pts.push([first.x, first.y]);
    for (const id of r.edge_ids || []) {
      const e = this.data.edgeById.get(id);
      if (!e) continue;
      for (const p of e.pieces) if (p.type !== 'pivot') pts.push(...p.pts);
    }
    if (pts.length <= 1) for (const p of r.poses.slice(1)) pts.push([p.x, p.y]);
    const last = r.poses[r.poses.length - 1];
    if (last && r.poses.length > 1) pts.push([last.x, last.y]);
    return pts;
  }

  drawRoute(ctx) {
    const pts = this.routePoints();
    if (pts.length < 2) return;
    ctx.lineCap = 'round';
    ctx.lineJoin = 'round';
    this.path(ctx, pts);
    ctx.strokeStyle = COLOURS.routeCasing;
    ctx.lineWidth = 8;
    ctx.stroke();
    ctx.strokeStyle = COLOURS.route;
    ctx.lineWidth = 4.5;
    ctx.stroke();
    // Direction chevrons along the route.
    ctx.fillStyle = '#fff';
    let carried = 0;
    const every = 70;
    for (let i = 1; i < pts.length; i += 1) {
      const [ax, ay] = this.project(pts[i - 1][0], pts[i - 1][1]);
      const [bx, by] = this.project(pts[i][0], pts[i][1]);
      const l = Math.hypot(bx - ax, by - ay);
      let s = every - carried;
      while (s < l) {
        const t = s / l;
        const [mx, my] = this.unproject(ax + t * (bx - ax), ay + t * (by - ay));
        this.arrowHead(ctx, mx, my, Math.atan2(-(by - ay), bx - ax), 3.5);
        s += every;
      }
      carried = (carried + l) % every;
    }
  }

  drawPose(ctx, pose, colour, letter) {
    if (!pose) return;
    const [px, py] = this.project(pose.x, pose.y);
    const a = -pose.heading;
    const len = 26;
    ctx.strokeStyle = colour;
    ctx.fillStyle = colour;
    ctx.lineWidth = 3;
    ctx.lineCap = 'round';
    ctx.beginPath();
    ctx.moveTo(px, py);
    ctx.lineTo(px + len * Math.cos(a), py + len * Math.sin(a));
    ctx.stroke();
    ctx.beginPath();
    const tip = [px + (len + 6) * Math.cos(a), py + (len + 6) * Math.sin(a)];
    ctx.moveTo(tip[0], tip[1]);
    ctx.lineTo(px + len * Math.cos(a) + 7 * Math.cos(a + Math.PI / 2), py + len * Math.sin(a) + 7 * Math.sin(a + Math.PI / 2));
    ctx.lineTo(px + len * Math.cos(a) + 7 * Math.cos(a - Math.PI / 2), py + len * Math.sin(a) + 7 * Math.sin(a - Math.PI / 2));
    ctx.closePath();
    ctx.fill();
    ctx.beginPath();
    ctx.arc(px, py, 9, 0, 2 * Math.PI);
    ctx.fill();
    ctx.strokeStyle = '#fff';
    ctx.lineWidth = 2;
    ctx.stroke();
    ctx.fillStyle = '#fff';
    ctx.font = '700 11px system-ui, sans-serif';
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    ctx.fillText(letter, px, py + 0.5);
  }
}

function clamp(v, lo, hi) {
  return Math.min(hi, Math.max(lo, v));
}
