//! Space for the fleet planner: a uniform cell grid over the graph, the
//! cells each edge sweeps (with when, along the edge, it enters and leaves
//! each one), and the reservation table of who holds which cell when.
//!
//! A robot is a disc of radius `separation / 2`; two robots whose discs
//! touch no common cell at the same time are at least `separation` apart.
//! Cells deep inside a tree row are dropped: nobody drives there, and two
//! robots on either side of a row are not in each other's way.

use crate::graph::{dubins::wrap, EdgeClass, NavGraph, Piece, Pose};
use crate::rows::seg_dist;

/// Sampling step along an edge when its cells are collected, metres.
pub(super) const SAMPLE_STEP_M: f32 = 0.1;

/// Side of a block of cells, in cells. The table counts holds per block, so
/// a search skips a stretch of cells nobody holds without looking at each.
const BLOCK: usize = 8;

/// The block of cell `c` in a grid `w` cells wide.
fn block_index(c: u32, w: usize) -> u32 {
    let c = c as usize;
    #[expect(clippy::cast_possible_truncation, reason = "fewer blocks than cells")]
    let b = ((c / w) / BLOCK * w.div_ceil(BLOCK) + (c % w) / BLOCK) as u32;
    b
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
    /// The motion is a turn: it holds all its cells for its whole duration.
    pub(super) hold: bool,
}

impl Sweep {
    /// Collects the cells of `pieces` (driven from `start`).
    pub(super) fn of(grid: &CellGrid, pieces: &[Piece], pivot_rate: f32, hold: bool) -> Self {
        let mut idx: std::collections::HashMap<u32, usize> = std::collections::HashMap::new();
        let mut spans: Vec<Span> = Vec::new();
        let mut visit = |p: [f32; 2], s: f32, pv: f32| {
            grid.disc(p, |c| match idx.get(&c) {
                Some(&k) => {
                    spans[k].s_out = s;
                    spans[k].p_out = pv;
                }
                None => {
                    idx.insert(c, spans.len());
                    spans.push(Span { cell: c, s_in: s, p_in: pv, s_out: s, p_out: pv });
                }
            });
        };
        let (mut s, mut pv) = (0.0f32, 0.0f32);
        let mut pts = Vec::new();
        for piece in pieces {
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
                    #[expect(clippy::cast_precision_loss, reason = "short pieces")]
                    let n = (pts.len().max(2) - 1) as f32;
                    for (k, &p) in pts.iter().enumerate() {
                        #[expect(clippy::cast_precision_loss, reason = "short pieces")]
                        visit(p, s + l * k as f32 / n, pv);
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
                    g.s_lo = g.s_lo.min(sp.s_in);
                    g.p_lo = g.p_lo.min(sp.p_in);
                    g.s_hi = g.s_hi.max(sp.s_out);
                    g.p_hi = g.p_hi.max(sp.p_out);
                }
                _ => groups.push(Group { block, end, s_lo: sp.s_in, p_lo: sp.p_in, s_hi: sp.s_out, p_hi: sp.p_out }),
            }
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
        if self.hold {
            (0.0, self.duration(v))
        } else {
            (f64::from(sp.s_in / v + sp.p_in), f64::from(sp.s_out / v + sp.p_out))
        }
    }

    /// Duration at driving speed `v`, seconds.
    pub(super) fn duration(&self, v: f32) -> f64 {
        f64::from(self.length_m / v + self.pivot_s)
    }
}

/// Whether an edge class is a turn (held whole).
pub(super) fn is_turn(class: EdgeClass) -> bool {
    class == EdgeClass::Turn
}

/// Whether a join's pieces turn (any arc or pivot).
pub(super) fn turns(pieces: &[Piece]) -> bool {
    pieces.iter().any(|p| !matches!(p, Piece::Line { .. }))
}

/// One reservation of a cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Hold {
    pub(super) t0: f64,
    pub(super) t1: f64,
    pub(super) robot: u32,
}

/// A finite hold as the table keeps it: times in `f32`, rounded outwards
/// (so a kept hold covers at least the asked one). Its resolution is
/// under a millisecond over the default horizon of four hours, and 8 ms
/// at a day; the table margins are 100 ms. Half the size of a [`Hold`]:
/// the table's cells are read at random, and the fewer cache lines they
/// take, the faster a plan is reserved.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Held {
    t0: f32,
    t1: f32,
    robot: u32,
}

impl Held {
    fn new(t0: f64, t1: f64, robot: u32) -> Self {
        Self { t0: round_down(t0), t1: round_up(t1), robot }
    }

    fn hold(self) -> Hold {
        Hold { t0: f64::from(self.t0), t1: f64::from(self.t1), robot: self.robot }
    }
}

/// How far two holds may overlap and still count as apart, seconds: more
/// than the rounding of [`Held`] over the default horizon, so a robot
/// that follows another as closely as the table allows fits behind it
/// whichever of the two is checked against the other. The table's margins
/// (100 ms each side) keep the overlap well clear of a conflict.
const OVERLAP_SLACK_S: f64 = 2e-3;

/// The greatest `f32` not above `t`.
#[expect(clippy::cast_possible_truncation, reason = "rounded down below")]
fn round_down(t: f64) -> f32 {
    let x = t as f32;
    if f64::from(x) > t { x.next_down() } else { x }
}

/// The least `f32` not below `t`.
#[expect(clippy::cast_possible_truncation, reason = "rounded up below")]
fn round_up(t: f64) -> f32 {
    let x = t as f32;
    if f64::from(x) < t { x.next_up() } else { x }
}

/// Finite holds a cell keeps in itself; more go to the table's pool.
const INLINE: usize = 2;

/// The holds on one cell: finite ones sorted by start, with the longest
/// finite duration (so those overlapping a time window are found by binary
/// search), and an index into the table's lists of holds for ever (robots
/// parked; few cells have them).
///
/// Up to [`INLINE`] finite holds are kept here: a table holds hundreds of
/// thousands of cells, most of them by one or two robots. More move to a
/// run of the table's pool ([`Table::pool`]), which grows by moving the run
/// to the pool's end with twice the room; the pool is never compacted,
/// so a copy of the table is a few memcpys and nothing is allocated or
/// freed per cell (with a heap allocation per cell of three or more
/// holds, about a tenth of a 20-Ackermann-robot plan went to the
/// allocator).
#[derive(Debug, Clone, Copy, Default)]
struct CellHolds {
    inline: [Held; INLINE],
    /// Finite holds.
    len: u32,
    /// Where the run in the pool starts, and its room (0: inline).
    at: u32,
    cap: u32,
    longest: f32,
    /// Latest end of the finite holds.
    end: f32,
    /// Index into [`Table::forever`] (0: none).
    forever: u32,
}

/// Who holds which cell when.
///
/// Most cells are never held, so a cell keeps only an index into the list
/// of hold lists (0: the empty list); a fresh table is one zeroed array and
/// a copy is a few memcpys' worth (hold lists and their pool hold no pointers).
#[derive(Debug, Clone)]
pub(super) struct Table {
    slot: Vec<u32>,
    lists: Vec<CellHolds>,
    /// Runs of finite holds of cells with more than [`INLINE`].
    pool: Vec<Held>,
    /// Holds per block of cells.
    block_holds: Vec<u32>,
    /// Per block, the times some cell of it is held: disjoint, sorted, and
    /// never shrunk by [`Table::release`] (it only serves to skip blocks,
    /// so covering too much is safe). Index into `busy_lists` (0: none).
    block_busy: Vec<u32>,
    busy_lists: Vec<Vec<(f64, f64)>>,
    /// Holds for ever, per cell that has any (0: the empty list).
    forever: Vec<Vec<Hold>>,
    /// The grid's width in cells.
    width: usize,
}

impl Table {
    pub(super) fn new(grid: &CellGrid) -> Self {
        let blocks = grid.dims[0].div_ceil(BLOCK) * grid.dims[1].div_ceil(BLOCK);
        Self { slot: vec![0; grid.len()], lists: vec![CellHolds::default()], pool: Vec::new(), block_holds: vec![0; blocks], block_busy: vec![0; blocks], busy_lists: vec![Vec::new()], forever: vec![Vec::new()], width: grid.dims[0] }
    }

    /// Makes this table a copy of `base` (a table of the same grid), in
    /// the memory it has.
    pub(super) fn copy_from(&mut self, base: &Self) {
        debug_assert_eq!((self.slot.len(), self.width), (base.slot.len(), base.width));
        self.slot.clone_from(&base.slot);
        self.lists.clone_from(&base.lists);
        self.pool.clone_from(&base.pool);
        self.block_holds.clone_from(&base.block_holds);
        self.block_busy.clone_from(&base.block_busy);
        self.busy_lists.clone_from(&base.busy_lists);
        self.forever.clone_from(&base.forever);
    }

    /// Makes room for `cells` more held cells, so that filling the table
    /// does not move its hold lists again and again.
    pub(super) fn make_room(&mut self, cells: usize) {
        self.lists.reserve(cells);
    }

    /// Whether some cell of block `b` may be held at a time in `(lo, hi)`.
    pub(super) fn block_busy(&self, b: u32, lo: f64, hi: f64) -> bool {
        let list = &self.busy_lists[self.block_busy[b as usize] as usize];
        let k = list.partition_point(|iv| iv.1 <= lo);
        list.get(k).is_some_and(|iv| iv.0 < hi)
    }

    /// Adds `[t0, t1]` to block `b`'s busy times.
    fn mark_busy(&mut self, b: u32, t0: f64, t1: f64) {
        let slot = &mut self.block_busy[b as usize];
        if *slot == 0 {
            #[expect(clippy::cast_possible_truncation, reason = "at most one list per block")]
            let k = self.busy_lists.len() as u32;
            *slot = k;
            self.busy_lists.push(Vec::new());
        }
        let list = &mut self.busy_lists[*slot as usize];
        // Mostly a robot's pass marks its block after what is there, or
        // right on from it: no search then.
        match list.last_mut() {
            None => return list.push((t0, t1)),
            Some(last) if t0 > last.1 => return list.push((t0, t1)),
            Some(last) if t0 >= last.0 => {
                last.1 = last.1.max(t1);
                return;
            }
            Some(_) => {}
        }
        // Intervals touching [t0, t1] merge with it.
        let a = list.partition_point(|iv| iv.1 < t0);
        let b = list.partition_point(|iv| iv.0 <= t1);
        if a == b {
            list.insert(a, (t0, t1));
        } else {
            let merged = (list[a].0.min(t0), list[b - 1].1.max(t1));
            list[a] = merged;
            list.drain(a + 1..b);
        }
    }

    /// Whether anybody (`me` included) holds a cell of block `b`.
    pub(super) fn block_held(&self, b: u32) -> bool {
        self.block_holds[b as usize] > 0
    }

    pub(super) fn reserve(&mut self, cell: u32, t0: f64, t1: f64, robot: u32) {
        let block = block_index(cell, self.width);
        self.mark_busy(block, t0, t1);
        self.hold(cell, block, t0, t1, robot);
    }

    /// Reserves the cells `sweep` sweeps when driven from `depart` at
    /// speed `v`, on its own (plans go through [`PlanHolds`]; this is what
    /// its test compares it with).
    #[cfg(test)]
    fn reserve_sweep(&mut self, sweep: &Sweep, depart: f64, v: f32, robot: u32) {
        let mut from = 0;
        for g in &sweep.groups {
            let (a, b) = sweep.window(g, v);
            self.mark_busy(g.block, depart + a, depart + b);
            for sp in &sweep.spans[from..g.end as usize] {
                let (a, b) = sweep.times(sp, v);
                self.hold(sp.cell, g.block, depart + a, depart + b, robot);
            }
            from = g.end as usize;
        }
    }

    /// Adds a hold on `cell` (in `block`) without marking the block busy.
    fn hold(&mut self, cell: u32, block: u32, t0: f64, t1: f64, robot: u32) {
        let slot = &mut self.slot[cell as usize];
        if *slot == 0 {
            #[expect(clippy::cast_possible_truncation, reason = "at most one list per cell, and grids are capped at 8192 x 8192")]
            let k = self.lists.len() as u32;
            *slot = k;
            self.lists.push(CellHolds::default());
        }
        let list = &mut self.lists[*slot as usize];
        if t1.is_finite() {
            let h = Held::new(t0, t1, robot);
            let holds = finite_mut(list, &mut self.pool);
            // Mostly after every hold there (no search then).
            let at = if holds.last().is_none_or(|x| x.t0 <= h.t0) { holds.len() } else { holds.partition_point(|x| x.t0 <= h.t0) };
            // A robot's consecutive edges hold a shared cell back to back:
            // one hold then covers both.
            let h = match at.checked_sub(1).map(|k| &mut holds[k]) {
                Some(prev) if prev.robot == robot && prev.t1 >= h.t0 => {
                    prev.t1 = prev.t1.max(h.t1);
                    *prev
                }
                _ => {
                    insert(list, &mut self.pool, at, h);
                    self.block_holds[block as usize] += 1;
                    h
                }
            };
            // In f64, rounded up: `longest` must not fall short (see `overlaps`).
            list.longest = list.longest.max(round_up(f64::from(h.t1) - f64::from(h.t0)));
            list.end = list.end.max(h.t1);
        } else {
            if list.forever == 0 {
                #[expect(clippy::cast_possible_truncation, reason = "at most one list per cell")]
                let k = self.forever.len() as u32;
                list.forever = k;
                self.forever.push(Vec::new());
            }
            self.forever[list.forever as usize].push(Hold { t0, t1, robot });
            self.block_holds[block as usize] += 1;
        }
    }

    /// Whether nobody holds anything (a robot planned alone).
    pub(super) fn is_empty(&self) -> bool {
        self.lists.len() == 1
    }

    /// The holds on `cell` by robots other than `me` that overlap the open
    /// window `(lo, hi)` by more than [`OVERLAP_SLACK_S`]: those parked
    /// there from before `hi`, then the finite ones.
    fn overlaps(&self, cell: u32, me: u32, lo: f64, hi: f64) -> impl Iterator<Item = Hold> {
        let list = &self.lists[self.slot[cell as usize] as usize];
        let (lo, hi) = (lo + OVERLAP_SLACK_S, hi - OVERLAP_SLACK_S);
        // Most windows miss every finite hold: after the last, or before the
        // first. Holds starting before `lo - longest` end before `lo`.
        let holds = finite(list, &self.pool);
        let finite: &[Held] = if holds.first().is_none_or(|h| f64::from(h.t0) >= hi) || lo >= f64::from(list.end) {
            &[]
        } else {
            let from = lo - f64::from(list.longest);
            &holds[holds.partition_point(|h| f64::from(h.t0) <= from)..]
        };
        let forever = self.forever[list.forever as usize].iter().copied().filter(move |h| h.robot != me && h.t0 < hi);
        forever.chain(finite.iter().map(|h| h.hold()).take_while(move |h| h.t0 < hi).filter(move |h| h.t1 > lo && h.robot != me))
    }

    /// The latest end of the holds on `cell` by robots other than `me` that
    /// overlap the open window `(lo, hi)`, if any (infinite for a robot
    /// parked there).
    pub(super) fn latest_overlap(&self, cell: u32, me: u32, lo: f64, hi: f64) -> Option<f64> {
        self.overlaps(cell, me, lo, hi).map(|h| h.t1).reduce(f64::max)
    }

    /// Adds to `out` the robots other than `me` whose holds on `cell`
    /// overlap the open window `(lo, hi)`.
    pub(super) fn overlapping(&self, cell: u32, me: u32, lo: f64, hi: f64, out: &mut Vec<u32>) {
        out.extend(self.overlaps(cell, me, lo, hi).map(|h| h.robot));
    }

    /// Drops every hold of `robot` on `cells`.
    pub(super) fn release(&mut self, cells: impl IntoIterator<Item = u32>, robot: u32) {
        for c in cells {
            let k = self.slot[c as usize] as usize;
            if k != 0 {
                let list = &mut self.lists[k];
                let forever = &mut self.forever[list.forever as usize];
                let holds = finite_mut(list, &mut self.pool);
                let n = holds.len();
                let mut kept = 0;
                for k in 0..n {
                    if holds[k].robot != robot {
                        holds[kept] = holds[k];
                        kept += 1;
                    }
                }
                let before = forever.len();
                forever.retain(|h| h.robot != robot);
                #[expect(clippy::cast_possible_truncation, reason = "holds per cell fit u32")]
                let (kept, gone) = (kept as u32, (n - kept + before - forever.len()) as u32);
                list.len = kept;
                self.block_holds[block_index(c, self.width) as usize] -= gone;
            }
        }
    }

    /// Free intervals of a set of cells (for robot `me`), in time order.
    ///
    /// The busy times are built as a union, one cell at a time: each
    /// cell's finite holds come sorted by start, so each step is one linear
    /// merge (one robot's pass holds most of a place's cells at nearly the
    /// same times, so the union stays short).
    pub(super) fn free_intervals(&self, cells: &[u32], me: u32, margin: f64, busy: &mut Vec<(f64, f64)>) -> Vec<(f64, f64)> {
        busy.clear();
        // As in `overlaps`: holds apart by the slack count as apart.
        let margin = margin - OVERLAP_SLACK_S;
        let mut merged: Vec<(f64, f64)> = Vec::new();
        let mut parked = f64::INFINITY;
        for &c in cells {
            let list = &self.lists[self.slot[c as usize] as usize];
            for h in self.forever[list.forever as usize].iter().filter(|h| h.robot != me) {
                parked = parked.min(h.t0 - margin);
            }
            let mut holds = finite(list, &self.pool).iter().filter(|h| h.robot != me).map(|h| (f64::from(h.t0) - margin, f64::from(h.t1) + margin)).peekable();
            if holds.peek().is_none() {
                continue;
            }
            merged.clear();
            let mut old = busy.iter().copied().peekable();
            loop {
                let next = match (old.peek(), holds.peek()) {
                    (Some(a), Some(b)) => {
                        if a.0 <= b.0 { old.next() } else { holds.next() }
                    }
                    (Some(_), None) => old.next(),
                    (None, Some(_)) => holds.next(),
                    (None, None) => break,
                };
                let Some((t0, t1)) = next else { break };
                match merged.last_mut() {
                    Some(last) if t0 <= last.1 => last.1 = last.1.max(t1),
                    _ => merged.push((t0, t1)),
                }
            }
            std::mem::swap(busy, &mut merged);
        }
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

/// The finite holds of `list`, inline or in `pool`.
fn finite<'a>(list: &'a CellHolds, pool: &'a [Held]) -> &'a [Held] {
    let n = list.len as usize;
    if list.cap == 0 { &list.inline[..n] } else { &pool[list.at as usize..][..n] }
}

fn finite_mut<'a>(list: &'a mut CellHolds, pool: &'a mut [Held]) -> &'a mut [Held] {
    let n = list.len as usize;
    if list.cap == 0 { &mut list.inline[..n] } else { &mut pool[list.at as usize..][..n] }
}

/// Inserts `h` at position `at` of `list`'s finite holds, moving them to a
/// run of `pool` with more room when full.
fn insert(list: &mut CellHolds, pool: &mut Vec<Held>, at: usize, h: Held) {
    let n = list.len as usize;
    let room = if list.cap == 0 { INLINE } else { list.cap as usize };
    if n == room {
        let start = pool.len();
        if list.cap == 0 {
            pool.extend_from_slice(&list.inline);
        } else {
            pool.extend_from_within(list.at as usize..list.at as usize + n);
        }
        pool.resize(start + 2 * room, Held::default());
        #[expect(clippy::cast_possible_truncation, reason = "a pool of more than 4G holds is out of reach of the horizon's plans")]
        let (at, cap) = (start as u32, (2 * room) as u32);
        (list.at, list.cap) = (at, cap);
    }
    let holds: &mut [Held] = if list.cap == 0 { &mut list.inline } else { &mut pool[list.at as usize..][..list.cap as usize] };
    holds.copy_within(at..n, at + 1);
    holds[at] = h;
    list.len += 1;
}

/// A hold still open at the end of a robot's last event, which the next
/// event may continue.
#[derive(Debug, Clone, Copy)]
struct Open {
    block: u32,
    cell: u32,
    t0: f64,
    t1: f64,
}

/// How close to an event's end a hold must last to stay open, seconds.
const OPEN_EPS_S: f64 = 1e-6;

/// Writes one robot's plan into a table, event by event, joining the
/// holds consecutive events have on the same cell before they reach the
/// table: a robot's moves meet at a node, where the disc of the move
/// arriving and that of the move leaving are the same cells held back to
/// back (and so is a wait there). Each such cell then costs one hold
/// instead of one per event; about half a plan's holds are such
/// continuations. [`Table::hold`] still joins what slips through here.
pub(super) struct PlanHolds<'t> {
    table: &'t mut Table,
    grid: &'t CellGrid,
    robot: u32,
    /// Holds lasting to the last event's end, sorted by block and cell.
    open: Vec<Open>,
    next: Vec<Open>,
    /// A wait's cells by block and cell (kept to save an allocation per wait).
    keyed: Vec<(u32, u32)>,
}

impl<'t> PlanHolds<'t> {
    pub(super) fn new(table: &'t mut Table, grid: &'t CellGrid, robot: u32) -> Self {
        Self { table, grid, robot, open: Vec::new(), next: Vec::new(), keyed: Vec::new() }
    }

    /// The start of a hold entered at `t0` on `cell` (of `block`) at an
    /// event's start: an open hold's start if one continues there.
    /// `k` walks `open` (sorted as the event's cells are); holds passed by
    /// are closed.
    fn continued(&mut self, k: &mut usize, block: u32, cell: u32, t0: f64) -> f64 {
        while let Some(o) = self.open.get(*k) {
            if (o.block, o.cell) >= (block, cell) {
                break;
            }
            self.table.hold(o.cell, o.block, o.t0, o.t1, self.robot);
            *k += 1;
        }
        match self.open.get(*k) {
            Some(o) if (o.block, o.cell) == (block, cell) && o.t1 + OPEN_EPS_S >= t0 => {
                *k += 1;
                o.t0
            }
            _ => t0,
        }
    }

    /// Closes the open holds from `k` on, and opens those of the event just added.
    fn close_from(&mut self, k: usize) {
        for o in &self.open[k..] {
            self.table.hold(o.cell, o.block, o.t0, o.t1, self.robot);
        }
        std::mem::swap(&mut self.open, &mut self.next);
        self.next.clear();
    }

    /// The cells `sweep` sweeps when driven from `depart` at speed `v`;
    /// each block's busy times are marked once, with the window of the
    /// sweep's run of cells in it (a bound on theirs).
    pub(super) fn sweep(&mut self, sweep: &Sweep, depart: f64, v: f32) {
        let end = depart + sweep.duration(v);
        let mut k = 0;
        let mut from = 0;
        for g in &sweep.groups {
            let (a, b) = sweep.window(g, v);
            self.table.mark_busy(g.block, depart + a, depart + b);
            for sp in &sweep.spans[from..g.end as usize] {
                let (a, b) = sweep.times(sp, v);
                // Only a cell entered at the start can continue a hold.
                let t0 = if a == 0.0 { self.continued(&mut k, g.block, sp.cell, depart) } else { depart + a };
                let t1 = depart + b;
                if t1 + OPEN_EPS_S >= end {
                    self.next.push(Open { block: g.block, cell: sp.cell, t0, t1 });
                } else {
                    self.table.hold(sp.cell, g.block, t0, t1, self.robot);
                }
            }
            from = g.end as usize;
        }
        self.close_from(k);
    }

    /// Standing on `cells` from `from` until `until` (for ever if infinite).
    pub(super) fn stand(&mut self, cells: &[u32], from: f64, until: f64) {
        if until.is_infinite() {
            // Parked: held for ever from `from`, apart from what led there.
            self.close_from(0);
            for &c in cells {
                self.table.reserve(c, from, until, self.robot);
            }
            return;
        }
        let mut keyed = std::mem::take(&mut self.keyed);
        keyed.clear();
        keyed.extend(cells.iter().map(|&c| (self.grid.block_of(c), c)));
        keyed.sort_unstable();
        let mut k = 0;
        for &(block, cell) in &keyed {
            self.table.mark_busy(block, from, until);
            let t0 = self.continued(&mut k, block, cell, from);
            self.next.push(Open { block, cell, t0, t1: until });
        }
        self.keyed = keyed;
        self.close_from(k);
    }

    /// Closes the holds still open.
    pub(super) fn finish(mut self) {
        self.close_from(0);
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
        let (grid, table) = grid_table();
        let cell = grid.disc_cells([20.0, 20.0])[0];
        (table, cell)
    }

    /// The holds on `cell`, of everybody, in the table's order.
    fn holds_on(table: &Table, cell: u32) -> Vec<Hold> {
        table.overlaps(cell, u32::MAX, f64::NEG_INFINITY, f64::INFINITY).collect()
    }

    #[test]
    fn a_plan_s_events_joined_before_the_table_give_the_holds_the_table_joins() {
        let (grid, mut joined) = grid_table();
        let mut apart = joined.clone();
        let line = |a: [f32; 2], b: [f32; 2]| Sweep::of(&grid, &[Piece::Line { from: a, to: b }], 1.0, false);
        // Drive 2 m, drive 2 m on, wait 5 s, turn on the spot, drive 3 m and park.
        let turn = Sweep::of(&grid, &[Piece::Pivot { at: [14.0, 20.0], from_heading: 0.0, to_heading: 1.5 }], 1.0, true);
        let moves = [line([10.0, 20.0], [12.0, 20.0]), line([12.0, 20.0], [14.0, 20.0])];
        let (v, mut t) = (0.5f32, 3.0f64);
        let mut holds = PlanHolds::new(&mut joined, &grid, 1);
        for m in &moves {
            holds.sweep(m, t, v);
            apart.reserve_sweep(m, t, v, 1);
            t += m.duration(v);
        }
        let stop = grid.disc_cells([14.0, 20.0]);
        holds.stand(&stop, t, t + 5.0);
        for &c in &stop {
            apart.reserve(c, t, t + 5.0, 1);
        }
        t += 5.0;
        let last = line([14.0, 20.0], [14.0, 23.0]);
        for m in [&turn, &last] {
            holds.sweep(m, t, v);
            apart.reserve_sweep(m, t, v, 1);
            t += m.duration(v);
        }
        let park = grid.disc_cells([14.0, 23.0]);
        holds.stand(&park, t, f64::INFINITY);
        holds.finish();
        for &c in &park {
            apart.reserve(c, t, f64::INFINITY, 1);
        }
        let mut seen = 0;
        for c in 0..u32::try_from(grid.len()).expect("small grid") {
            let h = holds_on(&joined, c);
            assert_eq!(h, holds_on(&apart, c), "cell {c}");
            assert_eq!(joined.block_held(grid.block_of(c)), apart.block_held(grid.block_of(c)));
            seen += h.len();
        }
        assert!(seen > 100, "{seen} holds");
        // A cell the second move enters and the wait holds is held once,
        // from the move's entry through the wait and the turn.
        let wait = 3.0 + moves[0].duration(v) + moves[1].duration(v);
        let c = grid.disc_cells([12.5, 20.0]).into_iter().find(|c| stop.contains(c)).expect("a cell of both");
        let h = holds_on(&joined, c);
        assert_eq!(h.len(), 1, "{h:?}");
        assert!(h[0].t0 < wait && h[0].t1 >= t - last.duration(v) - 1e-3, "{h:?}");
    }

    proptest! {
        #[test]
        fn many_holds_on_a_cell_stay_sorted_and_go_with_their_robot(holds in proptest::collection::vec((0.0f64..1000.0, 0.1f64..50.0, 1u32..6), 1..40)) {
            let (grid, mut table) = grid_table();
            // Two cells filled in turn, so their runs in the pool move past each other.
            let cells = [grid.disc_cells([20.0, 20.0])[0], grid.disc_cells([30.0, 30.0])[0]];
            for (k, &(t0, d, r)) in holds.iter().enumerate() {
                table.reserve(cells[k % 2], t0, t0 + d, r);
            }
            for (j, &c) in cells.iter().enumerate() {
                let mine: Vec<_> = holds.iter().enumerate().filter(|(k, _)| k % 2 == j).map(|(_, h)| *h).collect();
                let got = holds_on(&table, c);
                prop_assert!(got.windows(2).all(|w| w[0].t0 <= w[1].t0), "unsorted: {got:?}");
                // Every hold asked for is covered by one of its robot's.
                for &(t0, d, r) in &mine {
                    prop_assert!(got.iter().any(|h| h.robot == r && h.t0 <= t0 && h.t1 >= t0 + d), "{t0}+{d} of {r} lost: {got:?}");
                }
                prop_assert!(got.len() <= mine.len());
            }
            table.release(cells, 3);
            for &c in &cells {
                prop_assert!(holds_on(&table, c).iter().all(|h| h.robot != 3));
            }
            let left = holds.iter().filter(|h| h.2 != 3).count();
            prop_assert_eq!(table.block_held(grid.block_of(cells[0])) || table.block_held(grid.block_of(cells[1])), left > 0);
        }
    }

    /// An empty 40 m x 40 m grid (no rows) and a table over it.
    fn grid_table() -> (CellGrid, Table) {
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
        let table = Table::new(&grid);
        (grid, table)
    }

    proptest! {
        #[test]
        fn kept_holds_cover_the_asked_times(t0 in -1e5f64..1e5, d in 0.0f64..1e4) {
            let t1 = t0 + d;
            let h = Held::new(t0, t1, 3).hold();
            prop_assert!(h.t0 <= t0 && h.t1 >= t1, "{t0}..{t1} kept as {}..{}", h.t0, h.t1);
            // Within one f32 step either side.
            prop_assert!(t0 - h.t0 <= f64::from(f32::EPSILON) * t0.abs().max(1.0));
            prop_assert!(h.t1 - t1 <= f64::from(f32::EPSILON) * t1.abs().max(1.0));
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
    fn a_cell_s_holds_take_at_most_48_bytes() {
        // The reason for `Held`: see there.
        assert!(std::mem::size_of::<CellHolds>() <= 48, "{} bytes", std::mem::size_of::<CellHolds>());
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
        table.release([c], 1);
        assert_eq!(table.latest_overlap(c, 2, 9.0, 11.0), None);
        assert_eq!(table.free_intervals(&[c], 2, 0.0, &mut busy), vec![(0.0, 2.0 + s), (4.0 - s, f64::INFINITY)]);
        assert!(table.block_held(table_block(&table, c)));
        table.release([c], 3);
        assert!(!table.block_held(table_block(&table, c)));
    }

    fn table_block(table: &Table, c: u32) -> u32 {
        block_index(c, table.width)
    }
}
