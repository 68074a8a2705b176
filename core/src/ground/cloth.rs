//! The cloth itself: grid, rasterisation, simulation, slope smoothing and
//! the final distance test. See the parent module for the algorithm.
//!
//! Heights are kept in the reference's inverted frame (h = -z) and in `f64`,
//! with every floating-point operation in the reference's order, so that the
//! two agree bit for bit on the cloth and hence on the labels.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use super::{CsfParams, GroundError, GroundResult, TerrainModel};
use crate::cloud::PointCloud;

/// Gravity as the reference applies it (multiplied by dt^2 twice, see the module docs).
const GRAVITY: f64 = 0.2;
/// Fraction of velocity lost per step.
const DAMPING: f64 = 0.01;
/// Height of the cloth above the highest inverted point at the start.
const CLOTH_START_HEIGHT: f64 = 0.05;
/// Cells of margin around the cloud's extent on each side.
const MARGIN_CELLS: usize = 2;
/// The early stop: largest vertical move of a free particle below this.
const EARLY_STOP_MOVE: f64 = 0.005;
/// Slope smoothing: neighbouring terrain heights closer than this join a pinned patch.
const SMOOTH_THRESHOLD: f64 = 0.3;
/// Slope smoothing: cloth to terrain distance below which a particle may be pinned.
const HEIGHT_THRESHOLD: f64 = 9999.0;
/// Slope smoothing only looks at free patches of more particles than this.
const MIN_PATCH_FOR_SMOOTHING: usize = 50;
/// "No point yet" for nearest heights and distances (the reference's `MIN_INF`, `MAX_INF`).
const NO_HEIGHT: f64 = -9_999_999_999.0;
const NO_DISTANCE: f64 = 9_999_999_999.0;
/// Columns per wavefront block; at least 4 so that rows two blocks apart never share a particle.
const BLOCK: usize = 32;

/// Share of the height difference a particle moves towards a pinned neighbour,
/// by rigidness (the reference's `singleMove1`, i.e. 0.3 applied repeatedly).
const SINGLE_MOVE: [f64; 4] = [0.0, 0.3, 0.51, 0.657];
/// Share each of two free particles moves towards the other (`doubleMove1`).
const DOUBLE_MOVE: [f64; 4] = [0.0, 0.3, 0.42, 0.468];

/// The 16 neighbours a particle pulls, in the order the reference connects
/// them (distance 1 including diagonals, then distance 2), as (dx, dy).
const NEIGHBOURS: [(isize, isize); 16] = [
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, -1),
    (1, -1),
    (1, 0),
    (0, 1),
    (1, 1),
    (-2, -2),
    (-2, 0),
    (-2, 2),
    (0, -2),
    (2, -2),
    (2, 0),
    (0, 2),
    (2, 2),
];

/// Particle heights shared between wavefront workers. Each particle is
/// written by one worker at a time (the schedule guarantees it), so relaxed
/// loads and stores suffice; the row-progress counters order them.
struct Heights(Vec<AtomicU64>);

impl Heights {
    fn new(n: usize, h: f64) -> Self {
        Self((0..n).map(|_| AtomicU64::new(h.to_bits())).collect())
    }

    #[inline]
    fn get(&self, i: usize) -> f64 {
        f64::from_bits(self.0[i].load(Ordering::Relaxed))
    }

    #[inline]
    fn set(&self, i: usize, v: f64) {
        self.0[i].store(v.to_bits(), Ordering::Relaxed);
    }
}

struct Cloth {
    width: usize,
    height: usize,
    origin_x: f64,
    origin_y: f64,
    step: f64,
    pos: Heights,
    old: Vec<f64>,
    /// Terrain height under each particle (the reference's `heightvals`).
    terrain: Vec<f64>,
    movable: Vec<bool>,
    /// Set by the fill-in search and read by slope smoothing (a reference quirk).
    visited: Vec<bool>,
}

impl Cloth {
    #[inline]
    fn neighbour(&self, i: usize, j: usize, d: (isize, isize)) -> Option<usize> {
        cloth_neighbour(self.width, self.height, i, j, d)
    }

    fn grid_x(&self, i: usize) -> f64 {
        self.origin_x + i as f64 * self.step
    }

    fn grid_y(&self, j: usize) -> f64 {
        self.origin_y + j as f64 * self.step
    }
}

/// Reports the share of the iteration cap run; false stops the simulation.
type Hook<'a> = &'a dyn Fn(f32) -> bool;

pub(super) fn run(cloud: &PointCloud, params: &CsfParams, progress: Hook<'_>) -> Result<GroundResult, GroundError> {
    run_with(cloud, params, Schedule::default(), progress)
}

/// Builds the cloth and lets it settle (steps 1 to 4 of the algorithm).
fn settle(cloud: &PointCloud, params: &CsfParams, schedule: Schedule, progress: Hook<'_>) -> Result<(Cloth, u32, bool), GroundError> {
    let step = params.cloth_resolution_m;
    let (mut min_x, mut max_x, mut min_y, mut max_y, mut max_h) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN, f64::MIN);
    for p in cloud.points() {
        let (x, y, h) = (f64::from(p[0]), f64::from(p[1]), -f64::from(p[2]));
        min_x = min_x.min(x);
        max_x = max_x.max(x);
        min_y = min_y.min(y);
        max_y = max_y.max(y);
        max_h = max_h.max(h);
    }
    let cells = |extent: f64| (extent / step).floor() + (2 * MARGIN_CELLS) as f64;
    let (wf, hf) = (cells(max_x - min_x), cells(max_y - min_y));
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "checked against the limit first")]
    let (width, height) = (wf as u64, hf as u64);
    if wf * hf > params.max_particles as f64 {
        return Err(GroundError::ClothTooLarge {
            extent_x_m: max_x - min_x,
            extent_y_m: max_y - min_y,
            resolution_m: step,
            width,
            height,
            particles: width.saturating_mul(height),
            limit: params.max_particles,
        });
    }
    let (width, height) = (width as usize, height as usize);
    let n = width * height;
    let margin = MARGIN_CELLS as f64 * step;
    let mut cloth = Cloth {
        width,
        height,
        origin_x: min_x - margin,
        origin_y: min_y - margin,
        step,
        pos: Heights::new(n, max_h + CLOTH_START_HEIGHT),
        old: vec![max_h + CLOTH_START_HEIGHT; n],
        terrain: Vec::new(),
        movable: vec![true; n],
        visited: vec![false; n],
    };
    cloth.terrain = rasterise(&mut cloth, cloud);
    let (iterations, stopped_early) = simulate(&mut cloth, params, schedule, progress)?;
    if params.slope_smoothing {
        smooth_slopes(&mut cloth);
    }
    Ok((cloth, iterations, stopped_early))
}

/// [`run`] with a chosen schedule for the internal-force step.
pub(super) fn run_with(cloud: &PointCloud, params: &CsfParams, schedule: Schedule, progress: Hook<'_>) -> Result<GroundResult, GroundError> {
    let (cloth, iterations, stopped_early) = settle(cloud, params, schedule, progress)?;
    let (width, height, step, n) = (cloth.width, cloth.height, cloth.step, cloth.width * cloth.height);
    let is_ground = classify(&cloth, cloud, params.class_threshold_m);
    #[expect(clippy::cast_possible_truncation, reason = "terrain heights as f32")]
    let z = (0..n).map(|i| -cloth.pos.get(i) as f32).collect();
    let terrain = TerrainModel::new([cloth.origin_x, cloth.origin_y], step, width, height, z);
    Ok(GroundResult { is_ground, terrain, iterations, stopped_early })
}

/// Terrain height under each particle: the inverted height of the nearest
/// point rounding to its cell, filled in where no point does.
fn rasterise(cloth: &mut Cloth, cloud: &PointCloud) -> Vec<f64> {
    let n = cloth.width * cloth.height;
    let mut nearest = vec![NO_HEIGHT; n];
    let mut dist = vec![NO_DISTANCE; n];
    for p in cloud.points() {
        let (px, py) = (f64::from(p[0]), f64::from(p[1]));
        let (dx, dy) = (px - cloth.origin_x, py - cloth.origin_y);
        // Truncation, as C++'s int(): the values are positive.
        #[expect(clippy::cast_possible_truncation, reason = "as the reference")]
        let (col, row) = ((dx / cloth.step + 0.5) as i64, (dy / cloth.step + 0.5) as i64);
        let (Ok(col), Ok(row)) = (usize::try_from(col), usize::try_from(row)) else { continue };
        if col >= cloth.width || row >= cloth.height {
            continue;
        }
        let k = row * cloth.width + col;
        let (ex, ey) = (px - cloth.grid_x(col), py - cloth.grid_y(row));
        let d = ex * ex + ey * ey;
        if d < dist[k] {
            dist[k] = d;
            nearest[k] = -f64::from(p[2]);
        }
    }
    drop(dist);
    fill_heights(cloth, &nearest)
}

/// The reference's fill-in for particles without a point: the first height
/// along the row to the right, then to the left, then down the column, then
/// up; failing all four, a breadth-first search over the cloth.
fn fill_heights(cloth: &mut Cloth, nearest: &[f64]) -> Vec<f64> {
    let (w, h) = (cloth.width, cloth.height);
    let has = |k: usize| nearest[k] > NO_HEIGHT;
    // Per column, the rows that have a height, to answer "down" and "up" quickly.
    let mut column_rows: Vec<Vec<u32>> = vec![Vec::new(); w];
    for j in 0..h {
        for (i, rows) in column_rows.iter_mut().enumerate() {
            if has(j * w + i) {
                rows.push(u32::try_from(j).unwrap_or(u32::MAX));
            }
        }
    }
    let mut terrain = vec![0.0; w * h];
    let mut scratch = SearchScratch::default();
    let mut right = vec![usize::MAX; w];
    for j in 0..h {
        let row = &nearest[j * w..(j + 1) * w];
        let mut next = usize::MAX;
        for i in (0..w).rev() {
            right[i] = next;
            if row[i] > NO_HEIGHT {
                next = i;
            }
        }
        let mut left = usize::MAX;
        for i in 0..w {
            let k = j * w + i;
            terrain[k] = if row[i] > NO_HEIGHT {
                row[i]
            } else if right[i] != usize::MAX {
                row[right[i]]
            } else if left != usize::MAX {
                row[left]
            } else {
                let rows = &column_rows[i];
                let at = rows.partition_point(|&r| (r as usize) < j);
                if at > 0 {
                    nearest[rows[at - 1] as usize * w + i]
                } else if at < rows.len() {
                    nearest[rows[at] as usize * w + i]
                } else {
                    search_height(cloth, nearest, &mut scratch, i, j)
                }
            };
            if row[i] > NO_HEIGHT {
                left = i;
            }
        }
    }
    terrain
}

/// Scratch space for [`search_height`], allocated at its first use.
#[derive(Default)]
struct SearchScratch {
    /// `stamp[k] == generation`: particle k was queued by the current search.
    stamp: Vec<u32>,
    generation: u32,
    queue: Vec<usize>,
}

/// The reference's last resort: breadth-first over the cloth's neighbour
/// lists from particle (i, j), returning the first height found.
///
/// Exactly the reference's search, including its bookkeeping: (i, j) stays
/// marked visited afterwards (slope smoothing reads the mark), the start's
/// neighbours are queued unmarked (so they may be queued twice), and every
/// particle popped or left queued is unmarked at the end, which clears the
/// mark of an earlier start among (i, j)'s neighbours. Marks made during the
/// search live in `scratch` (a generation stamp) instead of being set and
/// cleared one by one.
fn search_height(cloth: &mut Cloth, nearest: &[f64], scratch: &mut SearchScratch, i: usize, j: usize) -> f64 {
    let (w, h) = (cloth.width, cloth.height);
    let neighbours = |k: usize| {
        let (i, j) = (k % w, k / w);
        NEIGHBOURS.iter().filter_map(move |&d| cloth_neighbour(w, h, i, j, d))
    };
    if scratch.stamp.is_empty() {
        scratch.stamp = vec![0; w * h];
    }
    if scratch.generation == u32::MAX {
        scratch.stamp.fill(0);
        scratch.generation = 0;
    }
    scratch.generation += 1;
    let generation = scratch.generation;
    let start = j * w + i;
    let queue = &mut scratch.queue;
    queue.clear();
    queue.extend(neighbours(start));
    let initial = queue.len();
    cloth.visited[start] = true;
    let mut head = 0;
    let mut found = NO_HEIGHT;
    while head < queue.len() {
        let k = queue[head];
        head += 1;
        if nearest[k] > NO_HEIGHT {
            found = nearest[k];
            break;
        }
        for q in neighbours(k) {
            if !cloth.visited[q] && scratch.stamp[q] != generation {
                scratch.stamp[q] = generation;
                queue.push(q);
            }
        }
    }
    // Particles queued by the search carried no mark before it; only the
    // start's neighbours can have had one, and the reference clears it.
    for &k in &queue[..initial] {
        cloth.visited[k] = false;
    }
    found
}

fn cloth_neighbour(w: usize, h: usize, i: usize, j: usize, (dx, dy): (isize, isize)) -> Option<usize> {
    let x = i.checked_add_signed(dx).filter(|&x| x < w)?;
    let y = j.checked_add_signed(dy).filter(|&y| y < h)?;
    Some(y * w + x)
}

/// Runs the simulation; returns the iterations run and whether the early stop fired.
///
/// Only free particles move, so the Verlet step, the largest move and the
/// collision walk a list of them, and the internal-force step skips blocks
/// with no free particle within reach (a pinned particle among pinned
/// neighbours changes nothing). Neither changes any result.
fn simulate(cloth: &mut Cloth, params: &CsfParams, schedule: Schedule, progress: Hook<'_>) -> Result<(u32, bool), GroundError> {
    let dt2 = params.time_step * params.time_step;
    // The reference adds (0, -g, 0) * dt^2 as the acceleration, then scales
    // it by dt^2 again in every Verlet step.
    let accel = -GRAVITY * dt2;
    let rig = usize::from(params.rigidness);
    let (single, double) = (SINGLE_MOVE[rig], DOUBLE_MOVE[rig]);
    let blocks = cloth.width.div_ceil(BLOCK);
    let mut free: Vec<usize> = (0..cloth.width * cloth.height).filter(|&k| cloth.movable[k]).collect();
    let mut free_per_block = vec![0u32; cloth.height * blocks];
    for &k in &free {
        free_per_block[(k / cloth.width) * blocks + (k % cloth.width) / BLOCK] += 1;
    }
    for iteration in 1..=params.max_iterations {
        for &k in &free {
            let h = cloth.pos.get(k);
            cloth.pos.set(k, h + (h - cloth.old[k]) * (1.0 - DAMPING) + accel * dt2);
            cloth.old[k] = h;
        }
        let active = active_blocks(&free_per_block, cloth.height, blocks);
        internal_forces(cloth, &active, single, double, schedule);
        // The largest move is taken before any collision, as in the reference;
        // each particle's move depends on itself only, so one pass does both.
        let mut max_move = 0.0f64;
        free.retain(|&k| {
            let h = cloth.pos.get(k);
            let moved = (cloth.old[k] - h).abs();
            if moved > max_move {
                max_move = moved;
            }
            if h < cloth.terrain[k] {
                cloth.pos.set(k, h + (cloth.terrain[k] - h));
                cloth.movable[k] = false;
                free_per_block[(k / cloth.width) * blocks + (k % cloth.width) / BLOCK] -= 1;
                false
            } else {
                true
            }
        });
        if max_move != 0.0 && max_move < EARLY_STOP_MOVE {
            return Ok((iteration, true));
        }
        // Once every particle is pinned, later iterations change nothing.
        if free.is_empty() {
            return Ok((iteration, false));
        }
        #[expect(clippy::cast_precision_loss, reason = "a fraction for display")]
        let done = iteration as f32 / params.max_iterations as f32;
        if !progress(done) {
            return Err(GroundError::Cancelled { iteration });
        }
    }
    Ok((params.max_iterations, false))
}

/// Blocks whose particles or neighbours (two rows and columns away) include a free one.
fn active_blocks(free_per_block: &[u32], height: usize, blocks: usize) -> Vec<bool> {
    let mut row_any = vec![false; height * blocks];
    // Spread over columns first (a block's neighbours reach into the blocks beside it)...
    for j in 0..height {
        for b in 0..blocks {
            let lo = b.saturating_sub(1);
            let hi = (b + 1).min(blocks - 1);
            row_any[j * blocks + b] = (lo..=hi).any(|c| free_per_block[j * blocks + c] > 0);
        }
    }
    // ...then over rows two up and two down.
    let mut active = vec![false; height * blocks];
    for j in 0..height {
        let (lo, hi) = (j.saturating_sub(2), (j + 2).min(height - 1));
        for b in 0..blocks {
            active[j * blocks + b] = (lo..=hi).any(|r| row_any[r * blocks + b]);
        }
    }
    active
}

/// A row's progress (columns done), on its own cache line so that
/// neighbouring rows' workers do not contend for it.
#[repr(align(64))]
struct Progress(AtomicUsize);

/// Rows a worker takes at a time and interleaves. Each row runs
/// [`ROW_SKEW`] columns behind the one above it, so the rows' dependency
/// chains are independent and the processor overlaps them.
const BAND_ROWS: usize = 4;
/// Columns between the particles of neighbouring rows worked on together:
/// 5, so that their 5 x 5 neighbourhoods never overlap.
const ROW_SKEW: usize = 5;

/// How the internal-force step is scheduled. Every schedule gives the same
/// result bit for bit; tests compare them.
#[derive(Debug, Clone, Copy)]
pub(super) struct Schedule {
    /// Rows interleaved by one worker.
    pub(super) band_rows: usize,
    /// Worker threads (1: the calling thread only).
    pub(super) threads: usize,
}

impl Default for Schedule {
    fn default() -> Self {
        #[cfg(feature = "parallel")]
        let threads = rayon::current_num_threads();
        #[cfg(not(feature = "parallel"))]
        let threads = 1;
        Self { band_rows: BAND_ROWS, threads }
    }
}

/// The internal-force step: every particle in index order pulls its
/// neighbours, updating heights in place.
///
/// Particle (i, r) shares neighbours with the particles of row r - 1 up to
/// column i + 4, and with none beyond, so it may run once row r - 1 has
/// finished column i + 4 and the rows above it are further ahead. Workers
/// take bands of rows in order; inside a band row r + 1 trails row r by
/// [`ROW_SKEW`] columns, and the band's first row waits on the previous
/// band's last row through a progress counter. This is the sequential order
/// up to swapping particles that share nothing, so the heights come out
/// bit for bit the same.
fn internal_forces(cloth: &Cloth, active: &[bool], single: f64, double: f64, schedule: Schedule) {
    let (w, h) = (cloth.width, cloth.height);
    let blocks = w.div_ceil(BLOCK);
    let band = schedule.band_rows.max(1);
    let bands = h.div_ceil(band);
    let progress: Vec<Progress> = (0..bands).map(|_| Progress(AtomicUsize::new(0))).collect();
    let next_band = AtomicUsize::new(0);
    let worker = || loop {
        let n = next_band.fetch_add(1, Ordering::Relaxed);
        if n >= bands {
            return;
        }
        let first = n * band;
        let rows = band.min(h - first);
        let steps = w + (rows - 1) * ROW_SKEW;
        let mut t = 0;
        while t < steps {
            let chunk_end = (t + BLOCK).min(steps);
            if n > 0 {
                // The previous band's last row must have finished column chunk_end + 3.
                let need = (chunk_end + 4).min(w);
                let mut spins = 0u32;
                while progress[n - 1].0.load(Ordering::Acquire) < need {
                    spins += 1;
                    if spins < 256 {
                        std::hint::spin_loop();
                    } else {
                        std::thread::yield_now();
                    }
                }
            }
            for step in t..chunk_end {
                for k in 0..rows {
                    let Some(i) = step.checked_sub(k * ROW_SKEW).filter(|&i| i < w) else { continue };
                    let j = first + k;
                    if active[j * blocks + i / BLOCK] {
                        pull_neighbours(cloth, i, j, single, double);
                    }
                }
            }
            // Columns of the band's last row now done.
            let done = (chunk_end).saturating_sub((rows - 1) * ROW_SKEW).min(w);
            progress[n].0.store(done, Ordering::Release);
            t = chunk_end;
        }
        progress[n].0.store(w, Ordering::Release);
    };
    #[cfg(feature = "parallel")]
    {
        let threads = schedule.threads.min(bands).max(1);
        if threads > 1 {
            rayon::scope(|s| {
                for _ in 0..threads {
                    s.spawn(|_| worker());
                }
            });
            return;
        }
    }
    worker();
}

#[inline]
fn pull_neighbours(cloth: &Cloth, i: usize, j: usize, single: f64, double: f64) {
    let w = cloth.width;
    let k = j * w + i;
    let m1 = cloth.movable[k];
    let mut h1 = cloth.pos.get(k);
    let interior = i >= 2 && j >= 2 && i + 2 < w && j + 2 < cloth.height;
    for &d in &NEIGHBOURS {
        let q = if interior {
            // In the interior every neighbour exists.
            k.wrapping_add_signed(d.1 * w as isize + d.0)
        } else {
            match cloth.neighbour(i, j, d) {
                Some(q) => q,
                None => continue,
            }
        };
        let m2 = cloth.movable[q];
        if !m1 && !m2 {
            continue;
        }
        let h2 = cloth.pos.get(q);
        let c = h2 - h1;
        match (m1, m2) {
            (true, true) => {
                let half = c * double;
                h1 += half;
                cloth.pos.set(q, h2 + -half);
            }
            (true, false) => h1 += c * single,
            _ => cloth.pos.set(q, h2 + -(c * single)),
        }
    }
    if m1 {
        cloth.pos.set(k, h1);
    }
}

/// Slope smoothing (the reference's `movableFilter`).
fn smooth_slopes(cloth: &mut Cloth) {
    let (w, h) = (cloth.width, cloth.height);
    let mut slot = vec![0u32; w * h]; // position in its patch (`c_pos`)
    for x in 0..w {
        for y in 0..h {
            let seed = y * w + x;
            if !cloth.movable[seed] || cloth.visited[seed] {
                continue;
            }
            // Breadth-first over free particles (4-neighbours), recording for
            // each member the patch positions of its free neighbours.
            let mut patch: Vec<usize> = vec![seed];
            let mut links: Vec<u32> = Vec::new();
            let mut link_start: Vec<usize> = Vec::new();
            cloth.visited[seed] = true;
            let mut head = 0;
            while head < patch.len() {
                let k = patch[head];
                head += 1;
                link_start.push(links.len());
                let (cx, cy) = (k % w, k / w);
                let around = [
                    (cx > 0).then(|| k - 1),
                    (cx + 1 < w).then(|| k + 1),
                    (cy > 0).then(|| k - w),
                    (cy + 1 < h).then(|| k + w),
                ];
                for q in around.into_iter().flatten() {
                    if !cloth.movable[q] {
                        continue;
                    }
                    if cloth.visited[q] {
                        links.push(slot[q]);
                    } else {
                        cloth.visited[q] = true;
                        let s = u32::try_from(patch.len()).unwrap_or(u32::MAX);
                        slot[q] = s;
                        links.push(s);
                        patch.push(q);
                    }
                }
            }
            link_start.push(links.len());
            if patch.len() > MIN_PATCH_FOR_SMOOTHING {
                let edges = pin_patch_edges(cloth, &patch);
                spread_pinning(cloth, &patch, &links, &link_start, edges);
            }
        }
    }
}

/// Pins the patch members next to a pinned particle on similar terrain
/// (`findUnmovablePoint`); returns their positions in the patch.
fn pin_patch_edges(cloth: &mut Cloth, patch: &[usize]) -> Vec<usize> {
    let (w, h) = (cloth.width, cloth.height);
    let mut edges = Vec::new();
    for (s, &k) in patch.iter().enumerate() {
        let (x, y) = (k % w, k / w);
        let around = [(x > 0).then(|| k - 1), (x + 1 < w).then(|| k + 1), (y > 0).then(|| k - w), (y + 1 < h).then(|| k + w)];
        for q in around.into_iter().flatten() {
            let hk = cloth.pos.get(k);
            if !cloth.movable[q]
                && (cloth.terrain[k] - cloth.terrain[q]).abs() < SMOOTH_THRESHOLD
                && hk - cloth.terrain[k] < HEIGHT_THRESHOLD
            {
                if cloth.movable[k] {
                    cloth.pos.set(k, hk + (cloth.terrain[k] - hk));
                }
                cloth.movable[k] = false;
                edges.push(s);
                break;
            }
        }
    }
    edges
}

/// Spreads pinning from the edge members through the patch over similar
/// terrain (`handle_slop_connected`).
fn spread_pinning(cloth: &mut Cloth, patch: &[usize], links: &[u32], link_start: &[usize], edges: Vec<usize>) {
    let mut seen = vec![false; patch.len()];
    let mut queue = VecDeque::with_capacity(edges.len());
    for s in edges {
        seen[s] = true;
        queue.push_back(s);
    }
    while let Some(s) = queue.pop_front() {
        let centre = patch[s];
        for &t in &links[link_start[s]..link_start[s + 1]] {
            let t = t as usize;
            let q = patch[t];
            let hq = cloth.pos.get(q);
            if (cloth.terrain[centre] - cloth.terrain[q]).abs() < SMOOTH_THRESHOLD
                && (hq - cloth.terrain[q]).abs() < HEIGHT_THRESHOLD
            {
                if cloth.movable[q] {
                    cloth.pos.set(q, hq + (cloth.terrain[q] - hq));
                }
                cloth.movable[q] = false;
                if !seen[t] {
                    seen[t] = true;
                    queue.push_back(t);
                }
            }
        }
    }
}

/// The cloth columns (or rows) either side of offset `d` from the cloth's
/// origin. The reference reads one past the last column or row when rounding
/// puts a point there (upstream issue 69); here the far side is clamped.
fn interpolation_cells(d: f64, step: f64, n: usize) -> (usize, usize) {
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "positive by construction, truncated as the reference")]
    let c0 = ((d / step) as usize).min(n - 1);
    (c0, (c0 + 1).min(n - 1))
}

/// The final test: ground when within `threshold` of the cloth, interpolated
/// bilinearly (the reference's `c2cdist`).
fn classify(cloth: &Cloth, cloud: &PointCloud, threshold: f64) -> Vec<bool> {
    let (w, h) = (cloth.width, cloth.height);
    let test = |p: [f32; 3]| {
        let (dx, dy) = (f64::from(p[0]) - cloth.origin_x, f64::from(p[1]) - cloth.origin_y);
        let ((c0, c1), (r0, r1)) = (interpolation_cells(dx, cloth.step, w), interpolation_cells(dy, cloth.step, h));
        let sx = (dx - c0 as f64 * cloth.step) / cloth.step;
        let sy = (dy - r0 as f64 * cloth.step) / cloth.step;
        let at = |c: usize, r: usize| cloth.pos.get(r * w + c);
        let fxy = at(c0, r0) * (1.0 - sx) * (1.0 - sy)
            + at(c0, r1) * (1.0 - sx) * sy
            + at(c1, r1) * sx * sy
            + at(c1, r0) * sx * (1.0 - sy);
        (fxy - -f64::from(p[2])).abs() < threshold
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        let (x, y, z) = (cloud.x(), cloud.y(), cloud.z());
        (0..cloud.len()).into_par_iter().with_min_len(8192).map(|i| test([x[i], y[i], z[i]])).collect()
    }
    #[cfg(not(feature = "parallel"))]
    cloud.points().map(test).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbour_order_matches_the_reference_construction() {
        // Rebuild the reference's neighbour lists by running its two
        // construction loops on a 7 x 7 grid, and compare with NEIGHBOURS
        // filtered by existence.
        let (w, h) = (7usize, 7usize);
        let mut lists: Vec<Vec<usize>> = vec![Vec::new(); w * h];
        let mut link = |a: usize, b: usize| {
            lists[a].push(b);
            lists[b].push(a);
        };
        let id = |x: usize, y: usize| y * w + x;
        for ring in [1, 2] {
            for x in 0..w {
                for y in 0..h {
                    if x + ring < w {
                        link(id(x, y), id(x + ring, y));
                    }
                    if y + ring < h {
                        link(id(x, y), id(x, y + ring));
                    }
                    if x + ring < w && y + ring < h {
                        link(id(x, y), id(x + ring, y + ring));
                        link(id(x + ring, y), id(x, y + ring));
                    }
                }
            }
        }
        for y in 0..h {
            for x in 0..w {
                let ours: Vec<usize> = NEIGHBOURS.iter().filter_map(|&d| cloth_neighbour(w, h, x, y, d)).collect();
                assert_eq!(ours, lists[id(x, y)], "particle ({x}, {y})");
            }
        }
    }

    /// Bumpy, sloped terrain with posts and a hole, deterministic.
    fn test_cloud() -> PointCloud {
        let mut c = PointCloud::with_capacity(40_000, false);
        let mut s = 12345u64;
        let mut rnd = move || {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        for _ in 0..30_000 {
            let (x, y) = (rnd() * 24.0, rnd() * 17.0);
            if (x - 12.0).hypot(y - 8.0) < 2.0 {
                continue;
            }
            let z = 0.15 * x + (x * 0.7).sin() * 0.4 + (y * 0.5).cos() * 0.3;
            let lift = if (x % 4.0) < 0.6 && (y % 5.0) < 0.6 { 1.0 + rnd() * 2.0 } else { 0.0 };
            c.push([x, y, z + lift], 0.0);
        }
        c
    }

    #[test]
    fn every_schedule_gives_the_same_cloth_bit_for_bit() {
        let cloud = test_cloud();
        let params = CsfParams { cloth_resolution_m: 0.1, rigidness: 2, ..CsfParams::default() };
        let sequential = run_with(&cloud, &params, Schedule { band_rows: 1, threads: 1 }, &|_| true).expect("runs");
        let (seq_cloth, _, _) = settle(&cloud, &params, Schedule { band_rows: 1, threads: 1 }, &|_| true).expect("runs");
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
        for schedule in [
            Schedule { band_rows: 4, threads: 1 },
            Schedule { band_rows: 1, threads: 2 },
            Schedule { band_rows: 3, threads: 2 },
            Schedule { band_rows: 4, threads: 2 },
            Schedule { band_rows: 7, threads: 3 },
        ] {
            let other = pool.install(|| run_with(&cloud, &params, schedule, &|_| true)).expect("runs");
            let (cloth, _, _) = pool.install(|| settle(&cloud, &params, schedule, &|_| true)).expect("runs");
            let same = (0..seq_cloth.pos.0.len()).all(|k| seq_cloth.pos.get(k).to_bits() == cloth.pos.get(k).to_bits());
            assert!(same, "{schedule:?} changed the cloth");
            assert_eq!(sequential.is_ground, other.is_ground, "{schedule:?}");
            assert_eq!(sequential.iterations, other.iterations, "{schedule:?}");
        }
    }

    /// Upstream issue 69: in f64, an extent of 0.3 m at 0.1 m gives a cloth
    /// of 6 columns (floor(2.9999999999999996) + 4) while the point at 0.3
    /// lands in column 5, whose right neighbour would be column 6.
    #[test]
    fn interpolation_cell_stays_on_the_cloth() {
        let (res, min, max) = (0.1f64, 0.0f64, 0.3f64);
        let width = ((max - min) / res).floor() as usize + 2 * MARGIN_CELLS;
        assert_eq!(width, 6);
        let dx = max - (min - MARGIN_CELLS as f64 * res);
        assert_eq!(interpolation_cells(dx, res, width), (5, 5));
        assert_eq!(interpolation_cells(0.25, res, width), (2, 3));
    }

    #[test]
    fn move_tables_follow_repeated_thirty_percent_steps() {
        // singleMove: s' = s + (1 - s) * 0.3; doubleMove: d' = d + (1 - 2d) * 0.3.
        let (mut s, mut d) = (0.0f64, 0.0f64);
        for r in 1..4 {
            s += (1.0 - s) * 0.3;
            d += (1.0 - 2.0 * d) * 0.3;
            assert!((SINGLE_MOVE[r] - s).abs() < 1e-12 && (DOUBLE_MOVE[r] - d).abs() < 1e-12, "rigidness {r}");
        }
    }
}
