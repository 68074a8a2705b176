//! Space for the fleet planner: a uniform cell grid over the graph, the
//! cells each edge sweeps (with when, along the edge, it enters and leaves
//! each one), and the reservation table of who holds which cell when.
//!
//! A robot is a disc of radius `separation / 2`; two robots whose discs
//! touch no common cell at the same time are at least `separation` apart.
//! Cells deep inside a tree row are dropped: nobody drives there, and two
//! robots on either side of a row are not in each other's way.

use crate::graph::{dubins::wrap, NavGraph, Piece, Pose};
use crate::rows::seg_dist;

/// Sampling step along an edge when its cells are collected, metres.
pub(super) const SAMPLE_STEP_M: f32 = 0.1;

/// Side of a block of cells, in cells. The table counts holds per block, so
/// a search skips a stretch of cells nobody holds without looking at each.
const BLOCK: usize = 8;
const _: () = assert!(BLOCK * BLOCK == u64::BITS as usize, "a block's cells are a word's bits");

/// The block of cell `c` in a grid `w` cells wide.
fn block_index(c: u32, w: usize) -> u32 {
    let c = c as usize;
    #[expect(clippy::cast_possible_truncation, reason = "fewer blocks than cells")]
    let b = ((c / w) / BLOCK * w.div_ceil(BLOCK) + (c % w) / BLOCK) as u32;
    b
}

/// Cell `c`'s bit in its block's 64 (a grid `w` cells wide): which of a
/// block's cells a record holds is one word.
fn cell_bit(c: u32, w: usize) -> u64 {
    let c = c as usize;
    1 << ((c / w) % BLOCK * BLOCK + (c % w) % BLOCK)
}

/// The cell grid over the graph's bounds.
#[derive(Debug, Clone)]
pub(super) struct CellGrid {
    lo: [f32; 2],
    cell: f32,
    dims: [usize; 2],
    /// Cells deep inside a tree row.
    blocked: Vec<bool>,
    /// Disc radius of a robot (half the separation), grown by half a sample step.
    radius: f32,
}

impl CellGrid {
    pub(super) fn new(graph: &NavGraph, cell: f32, separation: f32) -> Self {
        let b = graph.bounds;
        let pad = separation + 1.0;
        let lo = [b[0] - pad, b[1] - pad];
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "finite bounds, capped")]
        let dims = [(((b[2] - b[0] + 2.0 * pad) / cell).ceil() as usize).clamp(1, 8192), (((b[3] - b[1] + 2.0 * pad) / cell).ceil() as usize).clamp(1, 8192)];
        let mut g = Self { lo, cell, dims, blocked: vec![false; dims[0] * dims[1]], radius: 0.5 * separation + 0.5 * SAMPLE_STEP_M };
        let half_diag = cell * std::f32::consts::FRAC_1_SQRT_2;
        for row in &graph.rows {
            let segs: Vec<([f32; 2], [f32; 2])> = match row.polyline.as_slice() {
                [a] => vec![(*a, *a)],
                pl => pl.windows(2).map(|w| (w[0], w[1])).collect(),
            };
            let keep = row.half_width_m - half_diag;
            if keep <= 0.0 {
                continue;
            }
            for (a, bb) in segs {
                let (x0, y0) = g.cell_of(a[0].min(bb[0]) - row.half_width_m, a[1].min(bb[1]) - row.half_width_m);
                let (x1, y1) = g.cell_of(a[0].max(bb[0]) + row.half_width_m, a[1].max(bb[1]) + row.half_width_m);
                for cy in y0..=y1 {
                    for cx in x0..=x1 {
                        if seg_dist(g.centre(cx, cy), a, bb) < keep {
                            g.blocked[cy * dims[0] + cx] = true;
                        }
                    }
                }
            }
        }
        g
    }

    pub(super) fn len(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    /// `cells` (of this grid) sorted, without repeats, in place. A robot's
    /// plan lists tens of thousands of cells, most of them several times;
    /// one pass over a bitmap of the grid costs less than sorting them.
    pub(super) fn sort_cells(&self, cells: &mut Vec<u32>) {
        if cells.len() < 4096 {
            cells.sort_unstable();
            cells.dedup();
            return;
        }
        let mut bits = vec![0u64; self.len().div_ceil(64)];
        for &c in cells.iter() {
            bits[c as usize / 64] |= 1 << (c % 64);
        }
        cells.clear();
        for (w, &word) in bits.iter().enumerate() {
            let mut word = word;
            while word != 0 {
                #[expect(clippy::cast_possible_truncation, reason = "cell indices fit u32")]
                cells.push((w * 64) as u32 + word.trailing_zeros());
                word &= word - 1;
            }
        }
    }

    /// The block of cell `c` (see [`Table::block_held`]).
    pub(super) fn block_of(&self, c: u32) -> u32 {
        block_index(c, self.dims[0])
    }

    fn cell_of(&self, x: f32, y: f32) -> (usize, usize) {
        let f = |v: f32, o: f32, n: usize| {
            let c = ((v - o) / self.cell).floor();
            #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "clamped to the grid")]
            let c = if c.is_finite() { c.max(0.0) as usize } else { 0 };
            c.min(n - 1)
        };
        (f(x, self.lo[0], self.dims[0]), f(y, self.lo[1], self.dims[1]))
    }

    #[expect(clippy::cast_precision_loss, reason = "grid indices are small")]
    fn centre(&self, cx: usize, cy: usize) -> [f32; 2] {
        [self.lo[0] + (cx as f32 + 0.5) * self.cell, self.lo[1] + (cy as f32 + 0.5) * self.cell]
    }

    /// Calls `f` with every free cell a robot centred at `p` touches.
    pub(super) fn disc(&self, p: [f32; 2], mut f: impl FnMut(u32)) {
        let r = self.radius;
        let (x0, y0) = self.cell_of(p[0] - r, p[1] - r);
        let (x1, y1) = self.cell_of(p[0] + r, p[1] + r);
        let h = 0.5 * self.cell;
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                let c = self.centre(cx, cy);
                let dx = ((p[0] - c[0]).abs() - h).max(0.0);
                let dy = ((p[1] - c[1]).abs() - h).max(0.0);
                let i = cy * self.dims[0] + cx;
                if dx * dx + dy * dy <= r * r && !self.blocked[i] {
                    #[expect(clippy::cast_possible_truncation, reason = "grids are capped at 8192 x 8192")]
                    f(i as u32);
                }
            }
        }
    }

    /// Cells of a robot standing at `p`.
    pub(super) fn disc_cells(&self, p: [f32; 2]) -> Vec<u32> {
        let mut v = Vec::new();
        self.disc(p, |c| v.push(c));
        v
    }
}

/// Where along a motion a cell is entered and left: distance driven (m)
/// and pivot time spent (s) so far, so times follow for any speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Span {
    pub(super) cell: u32,
    pub(super) s_in: f32,
    pub(super) p_in: f32,
    pub(super) s_out: f32,
    pub(super) p_out: f32,
}

/// A run of a sweep's spans in one block of cells, with bounds on when
/// the run's cells are entered and left (distance and pivot time, each
/// bounded on its own, so times from them bound the run's times).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Group {
    pub(super) block: u32,
    /// `spans[previous end..end]` lie in `block`.
    pub(super) end: u32,
    /// Their cells, one bit each (see [`cell_bit`]).
    mask: u64,
    /// No pivoting, and the distances over which the cells are held join
    /// into one: the times the run holds its cells, together, are exactly
    /// its window at any speed.
    solid: bool,
    s_lo: f32,
    p_lo: f32,
    s_hi: f32,
    p_hi: f32,
}

/// The cells a motion sweeps, and how long it takes.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Sweep {
    /// Sorted by block of cells.
    pub(super) spans: Vec<Span>,
    /// The runs of `spans` in one block.
    pub(super) groups: Vec<Group>,
    /// Length driven, metres.
    pub(super) length_m: f32,
    /// Time spent pivoting, seconds.
    pub(super) pivot_s: f32,
    /// The motion is a turn with a pivot: it holds all its cells for its
    /// whole duration.
    pub(super) hold: bool,
}

impl Sweep {
    /// Collects the cells of `pieces` (driven from `start`).
    ///
    /// A motion with a pivot (a turn on the spot, or a join through one)
    /// holds all its cells for its whole duration. Otherwise each run of
    /// arcs holds its cells from the run's start to its end, as one area,
    /// and straights hold theirs as they pass: so a turn area is held by
    /// one robot at a time while that robot turns in it (the checker's
    /// rule: a turn is where the heading changes), and the straight runs
    /// out of and into corridors, or along a headland lane, are followed
    /// and crossed as other straights are.
    pub(super) fn of(grid: &CellGrid, pieces: &[Piece], pivot_rate: f32) -> Self {
        let hold = pieces.iter().any(|p| matches!(p, Piece::Pivot { .. }));
        let mut idx: std::collections::HashMap<u32, usize> = std::collections::HashMap::new();
        let mut spans: Vec<Span> = Vec::new();
        // Distances and pivot times only grow along a motion, but an arc
        // run's cells are visited at its start after later cells, so the
        // bounds are kept as least and greatest.
        let mut visit = |p: [f32; 2], s: f32, pv: f32| {
            grid.disc(p, |c| match idx.get(&c) {
                Some(&k) => {
                    let sp = &mut spans[k];
                    sp.s_in = sp.s_in.min(s);
                    sp.s_out = sp.s_out.max(s);
                    sp.p_out = sp.p_out.max(pv);
                }
                None => {
                    idx.insert(c, spans.len());
                    spans.push(Span { cell: c, s_in: s, p_in: pv, s_out: s, p_out: pv });
                }
            });
        };
        // Per piece, the distances at which its run of turning pieces
        // (arcs, and straights too short to sample between them) starts
        // and ends; `None` for straights.
        let turning = |p: &Piece| matches!(p, Piece::Arc { .. }) || (matches!(p, Piece::Line { .. }) && p.length() < SAMPLE_STEP_M);
        let mut runs: Vec<Option<(f32, f32)>> = vec![None; pieces.len()];
        let (mut at, mut i) = (0.0f32, 0);
        while !hold && i < pieces.len() {
            let j = i + pieces[i..].iter().take_while(|p| turning(p)).count().max(1);
            let end = at + pieces[i..j].iter().map(Piece::length).sum::<f32>();
            if turning(&pieces[i]) {
                runs[i..j].fill(Some((at, end)));
            }
            (at, i) = (end, j);
        }
        let (mut s, mut pv) = (0.0f32, 0.0f32);
        let mut pts = Vec::new();
        for (piece, run) in pieces.iter().zip(&runs) {
            match *piece {
                Piece::Pivot { at, from_heading, to_heading } => {
                    visit(at, s, pv);
                    pv += wrap(to_heading - from_heading).abs() / pivot_rate;
                    visit(at, s, pv);
                }
                _ => {
                    pts.clear();
                    piece.sample(SAMPLE_STEP_M, &mut pts);
                    let l = piece.length();
                    if let Some((a, b)) = *run {
                        for &p in &pts {
                            visit(p, a, pv);
                            visit(p, b, pv);
                        }
                    } else {
                        #[expect(clippy::cast_precision_loss, reason = "short pieces")]
                        let n = (pts.len().max(2) - 1) as f32;
                        for (k, &p) in pts.iter().enumerate() {
                            #[expect(clippy::cast_precision_loss, reason = "short pieces")]
                            visit(p, s + l * k as f32 / n, pv);
                        }
                    }
                    s += l;
                }
            }
        }
        // By block, so blocks nobody holds are skipped whole (see `Table::block_held`).
        spans.sort_unstable_by_key(|sp| (grid.block_of(sp.cell), sp.cell));
        let mut groups: Vec<Group> = Vec::new();
        for (i, sp) in spans.iter().enumerate() {
            let block = grid.block_of(sp.cell);
            #[expect(clippy::cast_possible_truncation, reason = "a sweep's spans fit u32")]
            let end = i as u32 + 1;
            match groups.last_mut() {
                Some(g) if g.block == block => {
                    g.end = end;
                    g.mask |= cell_bit(sp.cell, grid.dims[0]);
                    g.s_lo = g.s_lo.min(sp.s_in);
                    g.p_lo = g.p_lo.min(sp.p_in);
                    g.s_hi = g.s_hi.max(sp.s_out);
                    g.p_hi = g.p_hi.max(sp.p_out);
                }
                _ => groups.push(Group { block, end, mask: cell_bit(sp.cell, grid.dims[0]), solid: false, s_lo: sp.s_in, p_lo: sp.p_in, s_hi: sp.s_out, p_hi: sp.p_out }),
            }
        }
        let mut from = 0;
        let mut held: Vec<(f32, f32)> = Vec::new();
        for g in &mut groups {
            held.clear();
            held.extend(spans[from..g.end as usize].iter().map(|sp| (sp.s_in, sp.s_out)));
            from = g.end as usize;
            held.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
            let mut reach = f32::NEG_INFINITY;
            let joined = held.iter().enumerate().all(|(k, &(a, b))| {
                let ok = k == 0 || a <= reach;
                reach = reach.max(b);
                ok
            });
            g.solid = g.p_hi == 0.0 && joined;
        }
        Self { spans, groups, length_m: s, pivot_s: pv, hold }
    }

    /// Bounds on when the cells of `g` are entered and left, from the start
    /// of the motion at speed `v`.
    pub(super) fn window(&self, g: &Group, v: f32) -> (f64, f64) {
        if self.hold {
            (0.0, self.duration(v))
        } else {
            (f64::from(g.s_lo / v + g.p_lo), f64::from(g.s_hi / v + g.p_hi))
        }
    }

    /// When `sp` is entered and left, from the start of the motion at speed `v`.
    pub(super) fn times(&self, sp: &Span, v: f32) -> (f64, f64) {
        if self.hold { (0.0, self.duration(v)) } else { span_times(sp, v) }
    }

    /// Duration at driving speed `v`, seconds.
    pub(super) fn duration(&self, v: f32) -> f64 {
        f64::from(self.length_m / v + self.pivot_s)
    }
}

/// Where the cell of bit `bit` is among a record's cells (`mask`): its
/// cells' spans are sorted by cell, one each, and a block's bits follow
/// its cells' order.
fn rank(mask: u64, bit: u64) -> usize {
    (mask & (bit - 1)).count_ones() as usize
}

/// When `sp` of a motion that is not held whole is entered and left, from
/// the motion's start at speed `v`.
fn span_times(sp: &Span, v: f32) -> (f64, f64) {
    (f64::from(sp.s_in / v + sp.p_in), f64::from(sp.s_out / v + sp.p_out))
}

/// One reservation of a cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Hold {
    pub(super) t0: f64,
    pub(super) t1: f64,
    pub(super) robot: u32,
}

/// How far two holds may overlap and still count as apart, seconds: more
/// than the rounding of times through `f32` distances and speeds, so a
/// robot that follows another as closely as the table allows fits behind
/// it whichever of the two is checked against the other. The table's
/// margins (100 ms each side) keep the overlap well clear of a conflict.
const OVERLAP_SLACK_S: f64 = 2e-3;

/// Which cells a record holds: a run of an edge's sweep, a run of the
/// table's own spans (sweeps of a plan's own joins, copied in), or a run
/// of the table's standing cells. Each run is sorted by cell.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cells {
    Edge { edge: u32, from: u32, end: u32 },
    Own { from: u32, end: u32 },
    Standing { from: u32, end: u32 },
}

/// One robot's pass through, or stay in, one block of cells: what the
/// table keeps instead of a hold per cell. An Ackermann robot's plan of
/// 1-2 km sweeps some 86,000 cells; with a hold per cell, writing the
/// plans was half of planning 20 of them. A cell's own times follow from its
/// span when a search asks for them, and most searches never ask: a
/// block nobody passes at the time is skipped on the record's bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Rec {
    /// Bounds on when the record's cells are held, seconds.
    t0: f64,
    t1: f64,
    /// When the motion left, and its speed (a pass).
    depart: f64,
    speed: f32,
    robot: u32,
    /// Every cell is held from `t0` to `t1` (a turn, or standing).
    whole: bool,
    /// The cells held together are held exactly from `t0` to `t1` (see [`Group::solid`]).
    solid: bool,
    /// The cells held, one bit each ([`cell_bit`]), and where they are.
    mask: u64,
    cells: Cells,
}

/// The records of one block: finite ones sorted by start, with the latest
/// end of each and those before it (so the first that may overlap a time
/// window is found by binary search, however long a wait before it was);
/// and the robots parked there for good.
#[derive(Debug, Clone, Default)]
struct BlockRecs {
    finite: Vec<Rec>,
    reach: Vec<f64>,
    forever: Vec<Rec>,
}

impl BlockRecs {
    /// Sets `reach` from `finite[from..]` on.
    fn reach_from(&mut self, from: usize) {
        self.reach.truncate(from);
        let mut m = self.reach.last().copied().unwrap_or(f64::NEG_INFINITY);
        for r in &self.finite[from..] {
            m = m.max(r.t1);
            self.reach.push(m);
        }
    }

    /// Records other than `me`'s whose bounds overlap the open window `(lo, hi)`.
    fn overlapping(&self, me: u32, lo: f64, hi: f64) -> impl Iterator<Item = &Rec> {
        let finite: &[Rec] = if self.finite.first().is_none_or(|r| r.t0 >= hi) || self.reach.last().is_none_or(|&e| lo >= e) {
            &[]
        } else {
            // Records before the first reaching past `lo` end before `lo`.
            &self.finite[self.reach.partition_point(|&e| e <= lo)..]
        };
        let forever = self.forever.iter().filter(move |r| r.robot != me && r.t0 < hi);
        forever.chain(finite.iter().take_while(move |r| r.t0 < hi).filter(move |r| r.t1 > lo && r.robot != me))
    }
}

/// Who holds which cell when: per block of cells, the robots' passes
/// through it and stays in it ([`Rec`]).
#[derive(Debug, Clone)]
pub(super) struct Table {
    blocks: Vec<BlockRecs>,
    /// The graph's edge sweeps, which most records point into.
    sweeps: std::sync::Arc<[Sweep]>,
    /// Spans of sweeps that are not edges', and cells stood on. Never
    /// compacted: released records leave theirs until the next copy.
    own: Vec<Span>,
    standing: Vec<u32>,
    /// Records in the table.
    count: usize,
    /// The grid's width in cells.
    width: usize,
}

impl Table {
    pub(super) fn new(grid: &CellGrid, sweeps: &std::sync::Arc<[Sweep]>) -> Self {
        let blocks = grid.dims[0].div_ceil(BLOCK) * grid.dims[1].div_ceil(BLOCK);
        Self { blocks: vec![BlockRecs::default(); blocks], sweeps: std::sync::Arc::clone(sweeps), own: Vec::new(), standing: Vec::new(), count: 0, width: grid.dims[0] }
    }

    /// Makes this table a copy of `base` (a table of the same grid), in
    /// the memory it has.
    pub(super) fn copy_from(&mut self, base: &Self) {
        debug_assert_eq!((self.blocks.len(), self.width), (base.blocks.len(), base.width));
        self.blocks.clone_from(&base.blocks);
        self.sweeps = std::sync::Arc::clone(&base.sweeps);
        self.own.clone_from(&base.own);
        self.standing.clone_from(&base.standing);
        self.count = base.count;
    }

    /// Whether anybody (`me` included) holds a cell of block `b`.
    pub(super) fn block_held(&self, b: u32) -> bool {
        let r = &self.blocks[b as usize];
        !(r.finite.is_empty() && r.forever.is_empty())
    }

    /// Whether nobody holds anything (a robot planned alone).
    pub(super) fn is_empty(&self) -> bool {
        self.count == 0
    }

    fn add(&mut self, block: u32, r: Rec) {
        let list = &mut self.blocks[block as usize];
        self.count += 1;
        if r.t1.is_infinite() {
            list.forever.push(r);
            return;
        }
        // Mostly after every record there (no search then).
        let at = if list.finite.last().is_none_or(|x| x.t0 <= r.t0) { list.finite.len() } else { list.finite.partition_point(|x| x.t0 <= r.t0) };
        list.finite.insert(at, r);
        list.reach_from(at);
    }

    /// Holds the cells `sweep` (edge `edge`'s, or a sweep of the plan's
    /// own) sweeps when driven from `depart` at speed `v` by `robot`: one
    /// record per block.
    pub(super) fn pass(&mut self, sweep: &Sweep, edge: Option<u32>, depart: f64, v: f32, robot: u32) {
        let mut from = 0;
        for g in &sweep.groups {
            let (a, b) = sweep.window(g, v);
            #[expect(clippy::cast_possible_truncation, reason = "spans fit u32")]
            let cells = match edge {
                Some(edge) => Cells::Edge { edge, from, end: g.end },
                None => {
                    let at = self.own.len() as u32;
                    self.own.extend_from_slice(&sweep.spans[from as usize..g.end as usize]);
                    Cells::Own { from: at, end: self.own.len() as u32 }
                }
            };
            self.add(g.block, Rec { t0: depart + a, t1: depart + b, depart, speed: v, robot, whole: sweep.hold, solid: sweep.hold || g.solid, mask: g.mask, cells });
            from = g.end;
        }
    }

    /// Holds `cells` (sorted or not) from `t0` to `t1` (for ever if
    /// infinite) for `robot`: one record per block.
    pub(super) fn stand(&mut self, cells: &[u32], t0: f64, t1: f64, robot: u32) {
        let mut keyed: Vec<(u32, u32)> = cells.iter().map(|&c| (block_index(c, self.width), c)).collect();
        keyed.sort_unstable();
        keyed.dedup();
        for run in keyed.chunk_by(|a, b| a.0 == b.0) {
            #[expect(clippy::cast_possible_truncation, reason = "cells fit u32")]
            let from = self.standing.len() as u32;
            self.standing.extend(run.iter().map(|k| k.1));
            #[expect(clippy::cast_possible_truncation, reason = "cells fit u32")]
            let cells = Cells::Standing { from, end: self.standing.len() as u32 };
            let mask = run.iter().fold(0, |m, k| m | cell_bit(k.1, self.width));
            self.add(run[0].0, Rec { t0, t1, depart: t0, speed: 1.0, robot, whole: true, solid: true, mask, cells });
        }
    }

    /// Holds one cell from `t0` to `t1` for `robot`.
    pub(super) fn reserve(&mut self, cell: u32, t0: f64, t1: f64, robot: u32) {
        self.stand(&[cell], t0, t1, robot);
    }

    /// The spans of a record that is not held whole.
    fn spans_of(&self, r: &Rec) -> &[Span] {
        match r.cells {
            Cells::Standing { .. } => unreachable!("standing records hold their cells whole"),
            Cells::Edge { edge, from, end } => &self.sweeps[edge as usize].spans[from as usize..end as usize],
            Cells::Own { from, end } => &self.own[from as usize..end as usize],
        }
    }

    /// When record `r` holds `cell` (whose bit is `bit`), if it does.
    fn hold_of(&self, r: &Rec, cell: u32, bit: u64) -> Option<Hold> {
        if r.mask & bit == 0 {
            return None;
        }
        if r.whole {
            return Some(Hold { t0: r.t0, t1: r.t1, robot: r.robot });
        }
        let sp = &self.spans_of(r)[rank(r.mask, bit)];
        debug_assert_eq!(sp.cell, cell);
        let (a, b) = span_times(sp, r.speed);
        Some(Hold { t0: r.depart + a, t1: r.depart + b, robot: r.robot })
    }

    /// Calls `f` with the times record `r` holds the cells of `cells`
    /// (`mask`: their bits) it has: once if it holds them all alike, else per cell.
    fn holds_among(&self, r: &Rec, mask: u64, mut f: impl FnMut(f64, f64)) {
        let mut met = r.mask & mask;
        if met == 0 {
            return;
        }
        if r.whole {
            f(r.t0, r.t1);
            return;
        }
        let spans = self.spans_of(r);
        while met != 0 {
            let bit = met & met.wrapping_neg();
            met ^= bit;
            let (a, b) = span_times(&spans[rank(r.mask, bit)], r.speed);
            f(r.depart + a, r.depart + b);
        }
    }

    /// The holds on `cell` that `recs` make and that overlap the open
    /// window `(lo, hi)` by more than [`OVERLAP_SLACK_S`].
    fn holds_on<'r>(&'r self, recs: impl Iterator<Item = &'r Rec> + 'r, cell: u32, lo: f64, hi: f64) -> impl Iterator<Item = Hold> + 'r {
        let (lo, hi) = (lo + OVERLAP_SLACK_S, hi - OVERLAP_SLACK_S);
        let bit = cell_bit(cell, self.width);
        recs.filter_map(move |r| self.hold_of(r, cell, bit)).filter(move |h| h.t0 < hi && h.t1 > lo)
    }

    /// The holds on `cell` by robots other than `me` that overlap the open
    /// window `(lo, hi)` by more than [`OVERLAP_SLACK_S`].
    fn overlaps(&self, cell: u32, me: u32, lo: f64, hi: f64) -> impl Iterator<Item = Hold> + '_ {
        let recs = self.blocks[block_index(cell, self.width) as usize].overlapping(me, lo + OVERLAP_SLACK_S, hi - OVERLAP_SLACK_S);
        self.holds_on(recs, cell, lo, hi)
    }

    /// Puts in `out` the records of block `b` by robots other than `me`
    /// that may hold a cell of it in the open window `(lo, hi)`: the ones
    /// [`Table::latest_among`] looks at for cells of that block and
    /// windows within this one.
    pub(super) fn block_records(&self, b: u32, me: u32, lo: f64, hi: f64, out: &mut Vec<Rec>) {
        out.clear();
        out.extend(self.blocks[b as usize].overlapping(me, lo + OVERLAP_SLACK_S, hi - OVERLAP_SLACK_S).copied());
    }

    /// As [`Table::latest_overlap`], over `recs` (from [`Table::block_records`]
    /// for the cell's block and a window holding this one).
    pub(super) fn latest_among(&self, recs: &[Rec], cell: u32, lo: f64, hi: f64) -> Option<f64> {
        self.holds_on(recs.iter(), cell, lo, hi).map(|h| h.t1).reduce(f64::max)
    }

    /// The latest end of the holds on `cell` by robots other than `me`
    /// that overlap the open window `(lo, hi)`, if any (infinite for a
    /// robot parked there).
    pub(super) fn latest_overlap(&self, cell: u32, me: u32, lo: f64, hi: f64) -> Option<f64> {
        self.overlaps(cell, me, lo, hi).map(|h| h.t1).reduce(f64::max)
    }

    /// Adds to `out` the robots other than `me` whose holds on `cell`
    /// overlap the open window `(lo, hi)`.
    pub(super) fn overlapping(&self, cell: u32, me: u32, lo: f64, hi: f64, out: &mut Vec<u32>) {
        out.extend(self.overlaps(cell, me, lo, hi).map(|h| h.robot));
    }

    /// Drops every record of `robot` in the blocks of `cells`: all it
    /// holds there (every caller releases all a robot holds in them).
    pub(super) fn release(&mut self, cells: &[u32], robot: u32) {
        let mut last = u32::MAX;
        for &c in cells {
            let b = block_index(c, self.width);
            if b == last {
                continue;
            }
            last = b;
            let list = &mut self.blocks[b as usize];
            let before = (list.finite.len(), list.forever.len());
            list.finite.retain(|r| r.robot != robot);
            list.forever.retain(|r| r.robot != robot);
            if list.finite.len() < before.0 {
                list.reach_from(0);
            }
            self.count -= before.0 + before.1 - list.finite.len() - list.forever.len();
        }
    }

    /// Free intervals of a set of cells (for robot `me`), in time order:
    /// the union of the others' holds on them, widened by `margin`, is
    /// what is not free. The cells are met block by block, each record of
    /// a block once (a place's cells are some hundred, a busy headland
    /// block's records as many).
    pub(super) fn free_intervals(&self, cells: &[u32], me: u32, margin: f64, busy: &mut Vec<(f64, f64)>) -> Vec<(f64, f64)> {
        busy.clear();
        // As in `overlaps`: holds apart by the slack count as apart.
        let margin = margin - OVERLAP_SLACK_S;
        let mut parked = f64::INFINITY;
        let mut keyed: Vec<(u32, u32)> = cells.iter().map(|&c| (block_index(c, self.width), c)).collect();
        keyed.sort_unstable();
        keyed.dedup();
        let mut one = Vec::new();
        for run in keyed.chunk_by(|a, b| a.0 == b.0) {
            let mask = run.iter().fold(0, |m, k| m | cell_bit(k.1, self.width));
            for r in self.blocks[run[0].0 as usize].overlapping(me, f64::NEG_INFINITY, f64::INFINITY) {
                if r.t1.is_infinite() {
                    self.holds_among(r, mask, |t0, _| parked = parked.min(t0 - margin));
                    continue;
                }
                // One pass holds neighbouring cells at overlapping times:
                // its holds here join into one interval, mostly with a
                // time they all share (the robot on the place's centre).
                if r.solid && r.mask & !mask == 0 {
                    // Every cell of the record is one of these.
                    busy.push((r.t0 - margin, r.t1 + margin));
                    continue;
                }
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                let (mut first_end, mut last_start) = (f64::INFINITY, f64::NEG_INFINITY);
                self.holds_among(r, mask, |t0, t1| {
                    (lo, hi) = (lo.min(t0), hi.max(t1));
                    (first_end, last_start) = (first_end.min(t1), last_start.max(t0));
                });
                if lo > hi {
                    continue;
                }
                if last_start <= first_end {
                    busy.push((lo - margin, hi + margin));
                    continue;
                }
                one.clear();
                self.holds_among(r, mask, |t0, t1| one.push((t0 - margin, t1 + margin)));
                one.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
                let from = busy.len();
                for &(t0, t1) in &one {
                    match busy[from..].last_mut() {
                        Some(last) if t0 <= last.1 => last.1 = last.1.max(t1),
                        _ => busy.push((t0, t1)),
                    }
                }
            }
        }
        busy.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let mut free = Vec::new();
        let mut t = 0.0f64;
        for &(a, b) in busy.iter() {
            let a = a.min(parked);
            if a > t {
                free.push((t, a));
            }
            t = t.max(b);
            if t >= parked {
                break;
            }
        }
        if t < parked {
            free.push((t, parked));
        }
        free.retain(|(a, b)| b > a);
        free
    }
}

/// Heading from `a` to `b`, or `fallback` when they coincide.
pub(super) fn heading_between(a: [f32; 2], b: [f32; 2], fallback: f32) -> f32 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    if dx.hypot(dy) > 1e-4 { dy.atan2(dx) } else { fallback }
}

/// Samples `pieces` driven from `start` into timed poses (arcs every
/// `step` metres, pivots every 15 degrees), the first at `t0`, at speed
/// `v` and pivot rate `rate`. Returns the end time.
pub(super) fn timed_samples(start: Pose, pieces: &[Piece], t0: f64, v: f32, rate: f32, out: &mut Vec<super::TimedPose>) -> f64 {
    let mut t = t0;
    let mut heading = start.heading;
    for piece in pieces {
        match *piece {
            Piece::Line { from, to } => {
                let l = piece.length();
                if l > 1e-6 {
                    heading = heading_between(from, to, heading);
                    t += f64::from(l / v);
                    out.push(super::TimedPose::new(to[0], to[1], heading, t));
                }
            }
            Piece::Arc { sweep, .. } => {
                let l = piece.length();
                #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "short arcs")]
                let n = ((l / 0.5).ceil() as usize).max(1);
                let end = piece.end_pose(heading);
                for k in 1..=n {
                    #[expect(clippy::cast_precision_loss, reason = "small counts")]
                    let f = k as f32 / n as f32;
                    let p = piece.point_at(l * f);
                    let h = wrap(heading + sweep * f);
                    out.push(super::TimedPose::new(p[0], p[1], h, t + f64::from(l * f / v)));
                }
                t += f64::from(l / v);
                heading = end.heading;
            }
            Piece::Pivot { at, from_heading, to_heading } => {
                let d = wrap(to_heading - from_heading);
                #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "at most a few steps")]
                let n = ((d.abs() / 0.26).ceil() as usize).max(1);
                for k in 1..=n {
                    #[expect(clippy::cast_precision_loss, reason = "small counts")]
                    let f = k as f32 / n as f32;
                    out.push(super::TimedPose::new(at[0], at[1], wrap(from_heading + d * f), t + f64::from(d.abs() * f / rate)));
                }
                t += f64::from(d.abs() / rate);
                heading = to_heading;
            }
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A table over an empty 40 m x 40 m grid (no rows), and one of its cells.
    fn table() -> (Table, u32) {
        let (grid, table) = grid_table(Vec::new());
        let cell = grid.disc_cells([20.0, 20.0])[0];
        (table, cell)
    }

    /// The holds on `cell`, of everybody, in the table's order.
    fn holds_on(table: &Table, cell: u32) -> Vec<Hold> {
        table.overlaps(cell, u32::MAX, f64::NEG_INFINITY, f64::INFINITY).collect()
    }

    #[test]
    fn a_run_of_arcs_holds_its_area_from_start_to_end_and_straights_pass() {
        use std::f32::consts::{FRAC_PI_2, FRAC_PI_4};
        let (grid, _) = grid_table(Vec::new());
        let line = |a: [f32; 2], b: [f32; 2]| vec![Piece::Line { from: a, to: b }];
        // 4 m straight, a quarter turn left of radius 2 m (from 4 m to
        // 4 + pi m driven), 4 m straight: a Dubins path's shape.
        let mut pieces = line([10.0, 20.0], [14.0, 20.0]);
        pieces.push(Piece::Arc { centre: [14.0, 22.0], radius: 2.0, start_angle: -FRAC_PI_2, sweep: FRAC_PI_2 });
        pieces.extend(line([16.0, 22.0], [16.0, 26.0]));
        let sw = Sweep::of(&grid, &pieces, 1.0);
        assert!(!sw.hold, "a motion without a pivot is not held whole");
        let (a, b) = (4.0, 4.0 + std::f32::consts::PI);
        let span = |c: u32| *sw.spans.iter().find(|sp| sp.cell == c).expect("a swept cell has a span");
        // Every cell the arc's middle covers is held from the arc's start to its end.
        let mid = [14.0 + 2.0 * FRAC_PI_4.cos(), 22.0 - 2.0 * FRAC_PI_4.sin()];
        for c in grid.disc_cells(mid) {
            let sp = span(c);
            assert!(sp.s_in <= a + 1e-4 && sp.s_out >= b - 1e-4, "cell {c} near the arc's middle is held over {:.2}-{:.2} m, not the arc's {a:.2}-{b:.2}", sp.s_in, sp.s_out);
        }
        // Cells at the first straight's start are passed and left long
        // before the arc; cells at the last straight's end are entered long after it.
        for c in grid.disc_cells([10.0, 20.0]) {
            assert!(span(c).s_out < a - 1.5, "cell {c} at the start is held until {:.2} m", span(c).s_out);
        }
        for c in grid.disc_cells([16.0, 26.0]) {
            assert!(span(c).s_in > b + 1.5, "cell {c} at the end is held from {:.2} m", span(c).s_in);
        }
        // A pivot holds the whole motion.
        let mut pivoting = line([10.0, 20.0], [14.0, 20.0]);
        pivoting.push(Piece::Pivot { at: [14.0, 20.0], from_heading: 0.0, to_heading: FRAC_PI_2 });
        assert!(Sweep::of(&grid, &pivoting, 1.0).hold);
    }

    /// An empty 40 m x 40 m grid (no rows), and a table over it whose edges sweep `edges`.
    fn grid_table(edges: Vec<Vec<Piece>>) -> (CellGrid, Table) {
        let g = NavGraph {
            origin: [0.0; 3],
            vehicle: crate::graph::VehicleProfile::differential_drive(),
            direction: [1.0, 0.0],
            nodes: Vec::new(),
            edges: Vec::new(),
            rows: Vec::new(),
            lanes: Vec::new(),
            bounds: [0.0, 0.0, 40.0, 40.0],
        };
        let grid = CellGrid::new(&g, 0.25, 2.0);
        let sweeps: std::sync::Arc<[Sweep]> = edges.iter().map(|p| Sweep::of(&grid, p, 1.0)).collect();
        let table = Table::new(&grid, &sweeps);
        (grid, table)
    }

    #[test]
    fn a_plan_kept_by_block_gives_every_cell_the_times_its_span_gives() {
        // Robot 1 drives edge 0 (2 m), a join of its own (2 m), waits 5 s,
        // turns on the spot (edge 1, held whole), drives 3 m and parks.
        let line = |a: [f32; 2], b: [f32; 2]| vec![Piece::Line { from: a, to: b }];
        let edges = vec![line([10.0, 20.0], [12.0, 20.0]), vec![Piece::Pivot { at: [14.0, 20.0], from_heading: 0.0, to_heading: 1.5 }]];
        let (grid, mut table) = grid_table(edges);
        let edge = |e: usize| table.sweeps[e].clone();
        let own = [Sweep::of(&grid, &line([12.0, 20.0], [14.0, 20.0]), 1.0), Sweep::of(&grid, &line([14.0, 20.0], [14.0, 23.0]), 1.0)];
        let moves = [(edge(0), Some(0)), (own[0].clone(), None), (edge(1), Some(1)), (own[1].clone(), None)];
        let v = 0.5f32;
        let mut want: std::collections::HashMap<u32, Vec<Hold>> = std::collections::HashMap::new();
        let mut t = 3.0f64;
        for (k, (sweep, e)) in moves.iter().enumerate() {
            table.pass(sweep, *e, t, v, 1);
            for sp in &sweep.spans {
                let (a, b) = sweep.times(sp, v);
                want.entry(sp.cell).or_default().push(Hold { t0: t + a, t1: t + b, robot: 1 });
            }
            t += sweep.duration(v);
            if k == 1 {
                let stop = grid.disc_cells([14.0, 20.0]);
                table.stand(&stop, t, t + 5.0, 1);
                stop.iter().for_each(|&c| want.entry(c).or_default().push(Hold { t0: t, t1: t + 5.0, robot: 1 }));
                t += 5.0;
            }
        }
        let park = grid.disc_cells([14.0, 23.0]);
        table.stand(&park, t, f64::INFINITY, 1);
        park.iter().for_each(|&c| want.entry(c).or_default().push(Hold { t0: t, t1: f64::INFINITY, robot: 1 }));
        // Robot 2 crosses the same place later.
        let cross = Sweep::of(&grid, &line([13.0, 15.0], [13.0, 25.0]), 1.0);
        table.pass(&cross, None, 40.0, 1.0, 2);
        for sp in &cross.spans {
            let (a, b) = cross.times(sp, 1.0);
            want.entry(sp.cell).or_default().push(Hold { t0: 40.0 + a, t1: 40.0 + b, robot: 2 });
        }
        let key = |h: &Hold| (h.robot, h.t0.to_bits(), h.t1.to_bits());
        for c in 0..u32::try_from(grid.len()).expect("small grid") {
            let mut got = holds_on(&table, c);
            let mut w = want.remove(&c).unwrap_or_default();
            got.sort_by_key(key);
            w.sort_by_key(key);
            assert_eq!(got, w, "cell {c}");
            assert_eq!(table.block_held(grid.block_of(c)), !got.is_empty() || table.block_held(grid.block_of(c)));
        }
        // Robot 1 released: robot 2's holds stay, robot 1's go.
        let mut cells: Vec<u32> = moves.iter().flat_map(|(s, _)| s.spans.iter().map(|sp| sp.cell)).chain(park.iter().copied()).chain(grid.disc_cells([14.0, 20.0])).collect();
        grid.sort_cells(&mut cells);
        table.release(&cells, 1);
        for &c in &cells {
            assert!(holds_on(&table, c).iter().all(|h| h.robot == 2), "cell {c}");
        }
        let crossed = cross.spans.iter().filter(|sp| cells.binary_search(&sp.cell).is_ok()).count();
        assert!(crossed > 20, "{crossed} cells of both");
        assert!(cross.spans.iter().all(|sp| holds_on(&table, sp.cell).len() == 1));
        table.release(&cross.spans.iter().map(|sp| sp.cell).collect::<Vec<_>>(), 2);
        assert!(table.is_empty());
    }

    #[test]
    fn a_block_s_records_are_those_of_other_robots_overlapping_the_window() {
        let (grid, mut table) = grid_table(Vec::new());
        let cells = grid.disc_cells([20.0, 20.0]);
        table.stand(&cells, 10.0, 20.0, 1);
        let b = grid.block_of(cells[0]);
        let mut recs = Vec::new();
        let mut found = |me, lo, hi| {
            table.block_records(b, me, lo, hi, &mut recs);
            recs.iter().map(|r| r.robot).collect::<Vec<_>>()
        };
        assert_eq!(found(2, 15.0, 30.0), vec![1]);
        assert!(found(1, 15.0, 30.0).is_empty(), "a robot is never in its own way");
        assert!(found(2, 20.0, 30.0).is_empty());
        assert!(found(2, 0.0, 10.0).is_empty());
        assert!(table.block_held(b));
        table.stand(&cells, 50.0, f64::INFINITY, 3);
        table.block_records(b, 2, 60.0, 70.0, &mut recs);
        assert_eq!(recs.iter().map(|r| r.robot).collect::<Vec<_>>(), vec![3]);
        table.block_records(b, 2, 30.0, 40.0, &mut recs);
        assert!(recs.is_empty());
        // Every cell of the block held by the stand is met through the records.
        table.block_records(b, 2, 15.0, 16.0, &mut recs);
        for &c in cells.iter().filter(|&&c| grid.block_of(c) == b) {
            assert_eq!(table.latest_among(&recs, c, 15.0, 16.0), Some(20.0), "cell {c}");
        }
    }

    proptest! {
        #[test]
        fn many_holds_on_a_cell_are_all_found_and_go_with_their_robot(holds in proptest::collection::vec((0.0f64..1000.0, 0.1f64..50.0, 1u32..6), 1..40)) {
            let (grid, mut table) = grid_table(Vec::new());
            // Two cells of one block, and one of another.
            let c = grid.disc_cells([20.0, 20.0])[0];
            let cells = [c, c + 1, grid.disc_cells([30.0, 30.0])[0]];
            for (k, &(t0, d, r)) in holds.iter().enumerate() {
                table.reserve(cells[k % 3], t0, t0 + d, r);
            }
            for (j, &c) in cells.iter().enumerate() {
                let mine: Vec<_> = holds.iter().enumerate().filter(|(k, _)| k % 3 == j).map(|(_, h)| *h).collect();
                let got = holds_on(&table, c);
                prop_assert!(got.windows(2).all(|w| w[0].t0 <= w[1].t0), "unsorted: {got:?}");
                prop_assert_eq!(got.len(), mine.len());
                for &(t0, d, r) in &mine {
                    prop_assert!(got.iter().any(|h| h.robot == r && h.t0 == t0 && h.t1 == t0 + d), "{t0}+{d} of {r} lost: {got:?}");
                }
            }
            table.release(&cells, 3);
            for &c in &cells {
                prop_assert!(holds_on(&table, c).iter().all(|h| h.robot != 3));
            }
            let left = holds.iter().filter(|h| h.2 != 3).count();
            prop_assert_eq!(cells.iter().any(|&c| table.block_held(grid.block_of(c))), left > 0);
            prop_assert_eq!(table.is_empty(), left == 0);
        }

        #[test]
        fn a_window_touching_a_hold_meets_it_only_when_it_overlaps_past_the_slack(t0 in 0.0f64..14_400.0, d in 0.01f64..600.0, gap in -1.0f64..1.0) {
            let (mut table, c) = table();
            let t1 = t0 + d;
            table.reserve(c, t0, t1, 1);
            // A window starting `gap` after the hold ends (before, if negative).
            let lo = t1 + gap;
            let met = table.latest_overlap(c, 2, lo, lo + 5.0);
            if gap >= 0.0 {
                prop_assert!(met.is_none(), "window from {lo} meets the hold {t0}..{t1}");
            } else if gap < -OVERLAP_SLACK_S {
                prop_assert!(met.is_some_and(|e| e >= t1), "window from {lo} misses the hold {t0}..{t1}");
            }
            // The robot's own hold never counts.
            prop_assert!(table.latest_overlap(c, 1, lo, lo + 5.0).is_none());
            // Free intervals agree: the window's start is free exactly when nothing met it.
            let mut busy = Vec::new();
            let free = table.free_intervals(&[c], 2, 0.0, &mut busy);
            let starts_free = free.iter().any(|&(a, b)| a <= lo && lo < b);
            if gap >= 0.0 {
                prop_assert!(starts_free, "{lo} not free around the hold {t0}..{t1}: {free:?}");
            } else if gap < -OVERLAP_SLACK_S && lo > t0 {
                prop_assert!(!starts_free, "{lo} free inside the hold {t0}..{t1}: {free:?}");
            }
        }
    }

    #[test]
    fn holds_for_ever_are_met_from_their_start_and_released_with_their_robot() {
        let (mut table, c) = table();
        table.reserve(c, 10.0, f64::INFINITY, 1);
        table.reserve(c, 2.0, 4.0, 3);
        assert_eq!(table.latest_overlap(c, 2, 0.0, 9.0), Some(4.0));
        assert_eq!(table.latest_overlap(c, 2, 5.0, 9.0), None);
        assert_eq!(table.latest_overlap(c, 2, 9.0, 11.0), Some(f64::INFINITY));
        let mut busy = Vec::new();
        // Holds apart by the slack count as apart: free from a slack before a hold ends.
        let s = OVERLAP_SLACK_S;
        assert_eq!(table.free_intervals(&[c], 2, 0.0, &mut busy), vec![(0.0, 2.0 + s), (4.0 - s, 10.0 + s)]);
        table.release(&[c], 1);
        assert_eq!(table.latest_overlap(c, 2, 9.0, 11.0), None);
        assert_eq!(table.free_intervals(&[c], 2, 0.0, &mut busy), vec![(0.0, 2.0 + s), (4.0 - s, f64::INFINITY)]);
        assert!(table.block_held(table_block(&table, c)));
        table.release(&[c], 3);
        assert!(!table.block_held(table_block(&table, c)));
    }

    fn table_block(table: &Table, c: u32) -> u32 {
        block_index(c, table.width)
    }
}
