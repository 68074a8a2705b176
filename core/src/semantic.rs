//! Semantic map: one class per point, and the traversability grid.
//!
//! # Parameters
//! [`SemanticParams`]: grid resolution, the steepest drivable slope, the
//! height band above the terrain that must be clear, and how many obstacle
//! returns make a cell occupied.
//!
//! # Returns
//! - [`classify_points`]: one ASPRS class per input point, in input order:
//!   [`CLASS_GROUND`] (ground no steeper than the vehicle's limit),
//!   [`CLASS_TREE`] (inside a detected tree's 3D box and not ground),
//!   [`CLASS_OTHER`] (everything else: obstacles, structures, steep ground).
//! - [`Occupancy`]: free / occupied / unknown cells with their slope, in the
//!   cloud's local frame; [`Occupancy::write_ros_map`] writes it as a ROS
//!   `map_server` map (PGM + YAML) in the map frame.
//!
//! # Algorithm
//! 1. Points are bucketed by a 2 m grid of tree boxes (as in
//!    [`crate::detect::lift_to_3d`]) so the box test is O(points + boxes).
//! 2. Every point falls in one grid cell. Ground points count as floor;
//!    other points whose height above the terrain model lies in the
//!    clearance band count as obstacle returns.
//! 3. A cell is occupied with at least `min_obstacle_points` obstacle
//!    returns or when the terrain is steeper than the limit; free when it or
//!    one of its eight neighbours holds a ground point; unknown otherwise.
//!
//! # Notes
//! Cost O(points + cells); one byte and one `f32` per cell are kept.

use std::io::Write;
use std::path::Path;

use thiserror::Error;

use crate::cloud::PointCloud;
use crate::detect::Tree;
use crate::ground::{GroundResult, TerrainModel};

/// ASPRS class of drivable ground.
pub const CLASS_GROUND: u8 = 2;
/// ASPRS class of tree points (high vegetation).
pub const CLASS_TREE: u8 = 5;
/// ASPRS class of everything else.
pub const CLASS_OTHER: u8 = 1;

/// Default traversability grid resolution, metres.
pub const DEFAULT_GRID_RESOLUTION_M: f32 = 0.1;
/// Default steepest drivable slope, degrees.
pub const DEFAULT_MAX_SLOPE_DEG: f32 = 20.0;
/// Default height band above the terrain that must be clear, metres.
pub const DEFAULT_CLEARANCE_BAND_M: [f32; 2] = [0.2, 1.5];
/// Default obstacle returns that make a cell occupied.
pub const DEFAULT_MIN_OBSTACLE_POINTS: u16 = 2;
/// Largest grid accepted, cells (a 2 km square at 0.1 m).
pub const MAX_GRID_CELLS: usize = 400_000_000;

/// Parameters of the semantic stage.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SemanticParams {
    /// Cell side of the traversability grid, metres. Default: [`DEFAULT_GRID_RESOLUTION_M`].
    pub grid_resolution_m: f32,
    /// Steepest drivable slope, degrees. Default: [`DEFAULT_MAX_SLOPE_DEG`].
    pub max_slope_deg: f32,
    /// Heights above the terrain where returns block the vehicle, metres.
    /// Default: [`DEFAULT_CLEARANCE_BAND_M`].
    pub clearance_band_m: [f32; 2],
    /// Obstacle returns that make a cell occupied. Default: [`DEFAULT_MIN_OBSTACLE_POINTS`].
    pub min_obstacle_points: u16,
}

impl Default for SemanticParams {
    fn default() -> Self {
        Self {
            grid_resolution_m: DEFAULT_GRID_RESOLUTION_M,
            max_slope_deg: DEFAULT_MAX_SLOPE_DEG,
            clearance_band_m: DEFAULT_CLEARANCE_BAND_M,
            min_obstacle_points: DEFAULT_MIN_OBSTACLE_POINTS,
        }
    }
}

/// Why the semantic stage could not run or write.
#[derive(Debug, Error)]
pub enum SemanticError {
    /// A parameter is out of range.
    #[error("parameter `{name}` is {value}, expected {expected}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// The ground result does not cover the cloud.
    #[error("the ground result has {flags} flags for {points} points")]
    GroundMismatch {
        /// Ground flags.
        flags: usize,
        /// Points in the cloud.
        points: usize,
    },
    /// The cloud has no points.
    #[error("the cloud is empty")]
    EmptyCloud,
    /// The grid would be too large.
    #[error("the traversability grid would need {cells} cells (limit {MAX_GRID_CELLS})")]
    GridTooLarge {
        /// Cells needed.
        cells: usize,
    },
    /// A cell array does not match the grid size.
    #[error("{len} cells given for a {width} x {height} grid")]
    CellCount {
        /// Cells given.
        len: usize,
        /// Grid width.
        width: usize,
        /// Grid height.
        height: usize,
    },
    /// Writing a file failed.
    #[error("{file}: {source}")]
    Io {
        /// File name.
        file: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// State of one traversability cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum CellState {
    /// Never observed.
    Unknown = 0,
    /// Observed ground, drivable.
    Free = 1,
    /// An obstacle, a tree or too steep.
    Occupied = 2,
}

/// The traversability grid, in the cloud's local frame.
///
/// Cell `(i, j)` covers `origin + [i, j] * resolution` to one cell further;
/// cells are stored row by row from the smallest y.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Occupancy {
    origin: [f32; 2],
    resolution: f32,
    width: usize,
    height: usize,
    cells: Vec<CellState>,
    slope_deg: Vec<f32>,
}

impl Occupancy {
    /// A grid from cells made elsewhere (a survey, the simulator's truth).
    /// `slope_deg` may be empty (all slopes unknown, NaN).
    ///
    /// # Errors
    /// [`SemanticError::CellCount`] when the arrays do not match the size;
    /// [`SemanticError::InvalidParameter`] for a bad resolution or origin.
    pub fn from_cells(
        origin: [f32; 2],
        resolution: f32,
        width: usize,
        height: usize,
        cells: Vec<CellState>,
        slope_deg: Vec<f32>,
    ) -> Result<Self, SemanticError> {
        if !(resolution.is_finite() && resolution > 0.0 && origin.iter().all(|v| v.is_finite())) {
            return Err(SemanticError::InvalidParameter { name: "resolution", value: f64::from(resolution), expected: "a positive number of metres and a finite origin" });
        }
        let n = width.saturating_mul(height);
        let slope_deg = if slope_deg.is_empty() { vec![f32::NAN; cells.len()] } else { slope_deg };
        if cells.len() != n || slope_deg.len() != n || n == 0 {
            return Err(SemanticError::CellCount { len: cells.len(), width, height });
        }
        Ok(Self { origin, resolution, width, height, cells, slope_deg })
    }

    /// Local-frame corner of cell (0, 0).
    #[must_use]
    pub fn origin(&self) -> [f32; 2] {
        self.origin
    }
    /// Cell side, metres.
    #[must_use]
    pub fn resolution(&self) -> f32 {
        self.resolution
    }
    /// Cells along x.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }
    /// Cells along y.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }
    /// Cells, row by row from the smallest y.
    #[must_use]
    pub fn cells(&self) -> &[CellState] {
        &self.cells
    }
    /// Terrain slope per cell, degrees (NaN where unknown).
    #[must_use]
    pub fn slopes_deg(&self) -> &[f32] {
        &self.slope_deg
    }
    /// The local-frame rectangle `[x0, y0, x1, y1]` the grid covers.
    #[must_use]
    #[expect(clippy::cast_precision_loss, reason = "grid sizes are far below 2^24")]
    pub fn bounds(&self) -> [f32; 4] {
        let [x0, y0] = self.origin;
        [x0, y0, x0 + self.width as f32 * self.resolution, y0 + self.height as f32 * self.resolution]
    }

    /// Index of the cell containing `(x, y)`, if on the grid.
    #[must_use]
    pub fn index(&self, x: f32, y: f32) -> Option<usize> {
        let (gx, gy) = ((x - self.origin[0]) / self.resolution, (y - self.origin[1]) / self.resolution);
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "checked non-negative and in range")]
        (gx >= 0.0 && gy >= 0.0 && (gx as usize) < self.width && (gy as usize) < self.height).then(|| gy as usize * self.width + gx as usize)
    }

    /// State of the cell containing `(x, y)`; [`CellState::Unknown`] off the grid.
    #[must_use]
    pub fn state_at(&self, x: f32, y: f32) -> CellState {
        self.index(x, y).map_or(CellState::Unknown, |i| self.cells[i])
    }

    /// Whether every cell within `radius` of `(x, y)` is free.
    #[must_use]
    pub fn disc_is_free(&self, x: f32, y: f32, radius: f32) -> bool {
        let r = radius.max(0.0);
        let steps = (r / self.resolution).ceil();
        #[expect(clippy::cast_possible_truncation, reason = "small step counts")]
        let n = steps as i32;
        for dj in -n..=n {
            for di in -n..=n {
                #[expect(clippy::cast_precision_loss, reason = "small offsets")]
                let (dx, dy) = (di as f32 * self.resolution, dj as f32 * self.resolution);
                if dx.hypot(dy) <= r && self.state_at(x + dx, y + dy) != CellState::Free {
                    return false;
                }
            }
        }
        true
    }

    /// Free distance from `(x, y)` along `heading` (radians), metres: how far
    /// a point can move before reaching a cell that is not free, up to `cap`.
    #[must_use]
    pub fn free_run(&self, x: f32, y: f32, heading: f32, cap: f32) -> f32 {
        let step = 0.5 * self.resolution;
        let (s, c) = heading.sin_cos();
        let mut d = 0.0;
        while d < cap {
            if self.state_at(x + c * d, y + s * d) != CellState::Free {
                return d;
            }
            d += step;
        }
        cap
    }

    /// Counts of (free, occupied, unknown) cells.
    #[must_use]
    pub fn counts(&self) -> (usize, usize, usize) {
        let mut c = (0, 0, 0);
        for s in &self.cells {
            match s {
                CellState::Free => c.0 += 1,
                CellState::Occupied => c.1 += 1,
                CellState::Unknown => c.2 += 1,
            }
        }
        c
    }

    /// Writes the grid as a ROS `map_server` map: a binary PGM (free 254,
    /// occupied 0, unknown 205; first row at the largest y) and its YAML
    /// (`mode: trinary`), whose `origin` is the map-frame position of the
    /// lower-left cell: the grid's local origin plus `map_origin`. Each file
    /// is written to a temporary name and renamed.
    ///
    /// # Errors
    /// [`SemanticError::Io`] naming the file.
    pub fn write_ros_map(&self, pgm: &Path, yaml: &Path, map_origin: [f64; 3]) -> Result<(), SemanticError> {
        let mut img = Vec::with_capacity(self.cells.len() + 32);
        write!(img, "P5\n{} {}\n255\n", self.width, self.height).map_err(|e| io_err(pgm, e))?;
        for j in (0..self.height).rev() {
            img.extend(self.cells[j * self.width..(j + 1) * self.width].iter().map(|s| match s {
                CellState::Free => 254u8,
                CellState::Occupied => 0,
                CellState::Unknown => 205,
            }));
        }
        write_atomic(pgm, &img)?;
        let image = pgm.file_name().map_or_else(|| pgm.display().to_string(), |n| n.to_string_lossy().into_owned());
        let text = format!(
            "# ROS map_server occupancy map, map frame (cloud origin applied)\nimage: {image}\nmode: trinary\nresolution: {}\norigin: [{:.4}, {:.4}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            self.resolution,
            f64::from(self.origin[0]) + map_origin[0],
            f64::from(self.origin[1]) + map_origin[1],
        );
        write_atomic(yaml, text.as_bytes())
    }
}

fn io_err(path: &Path, source: std::io::Error) -> SemanticError {
    SemanticError::Io { file: path.display().to_string(), source }
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SemanticError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(|e| io_err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

fn validate(p: &SemanticParams) -> Result<(), SemanticError> {
    let bad = |name, value: f32, expected| Err(SemanticError::InvalidParameter { name, value: f64::from(value), expected });
    if !(p.grid_resolution_m.is_finite() && p.grid_resolution_m >= 0.01) {
        return bad("grid_resolution_m", p.grid_resolution_m, "at least 0.01 m");
    }
    if !(p.max_slope_deg.is_finite() && (0.0..90.0).contains(&p.max_slope_deg)) {
        return bad("max_slope_deg", p.max_slope_deg, "0 to 90 degrees");
    }
    let [lo, hi] = p.clearance_band_m;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return bad("clearance_band_m", lo, "a finite band [low, high] with low < high");
    }
    Ok(())
}

/// Boxes bucketed by a 2 m grid for point-in-box tests.
struct BoxIndex<'a> {
    trees: &'a [Tree],
    lo: [f32; 2],
    dims: [usize; 2],
    buckets: Vec<Vec<u32>>,
}

const BOX_CELL_M: f32 = 2.0;

impl<'a> BoxIndex<'a> {
    fn new(trees: &'a [Tree]) -> Self {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for t in trees.iter().filter(|t| t.min.iter().chain(&t.max).all(|v| v.is_finite())) {
            for k in 0..2 {
                lo[k] = lo[k].min(t.min[k]);
                hi[k] = hi[k].max(t.max[k]);
            }
        }
        if !(lo[0] <= hi[0] && lo[1] <= hi[1]) || (hi[0] - lo[0]).max(hi[1] - lo[1]) > 20_000.0 {
            return Self { trees, lo: [0.0; 2], dims: [0, 0], buckets: Vec::new() };
        }
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "finite extents below 20 km")]
        let dims = [((hi[0] - lo[0]) / BOX_CELL_M) as usize + 1, ((hi[1] - lo[1]) / BOX_CELL_M) as usize + 1];
        let mut idx = Self { trees, lo, dims, buckets: vec![Vec::new(); dims[0] * dims[1]] };
        for (i, t) in trees.iter().enumerate() {
            let (Some((ax, ay)), Some((bx, by))) = (idx.cell(t.min[0], t.min[1]), idx.cell(t.max[0], t.max[1])) else { continue };
            for cy in ay..=by {
                for cx in ax..=bx {
                    #[expect(clippy::cast_possible_truncation, reason = "tree counts fit u32")]
                    idx.buckets[cy * dims[0] + cx].push(i as u32);
                }
            }
        }
        idx
    }

    fn cell(&self, x: f32, y: f32) -> Option<(usize, usize)> {
        let (cx, cy) = ((x - self.lo[0]) / BOX_CELL_M, (y - self.lo[1]) / BOX_CELL_M);
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "checked non-negative and in range")]
        (cx >= 0.0 && cy >= 0.0 && (cx as usize) < self.dims[0] && (cy as usize) < self.dims[1]).then_some((cx as usize, cy as usize))
    }

    fn contains(&self, p: [f32; 3]) -> bool {
        let Some((cx, cy)) = self.cell(p[0], p[1]) else { return false };
        self.buckets[cy * self.dims[0] + cx].iter().any(|&i| {
            let t = &self.trees[i as usize];
            (0..3).all(|k| p[k] >= t.min[k] && p[k] <= t.max[k])
        })
    }
}

/// One ASPRS class per point, in input order (see the module docs).
///
/// # Parameters
/// - `cloud`, `ground`: the map and its ground stage result.
/// - `trees`: detected trees with 3D boxes, local frame.
/// - `params`: the steepest drivable slope is used.
///
/// # Errors
/// [`SemanticError::GroundMismatch`] when `ground` does not cover `cloud`;
/// [`SemanticError::InvalidParameter`].
pub fn classify_points(cloud: &PointCloud, ground: &GroundResult, trees: &[Tree], params: &SemanticParams) -> Result<Vec<u8>, SemanticError> {
    validate(params)?;
    if ground.is_ground.len() != cloud.len() {
        return Err(SemanticError::GroundMismatch { flags: ground.is_ground.len(), points: cloud.len() });
    }
    let index = BoxIndex::new(trees);
    let terrain = &ground.terrain;
    let class_of = |(p, &g): ([f32; 3], &bool)| -> u8 {
        if g {
            let steep = terrain.slope_deg_at(p[0], p[1]).is_some_and(|s| s > params.max_slope_deg);
            if steep { CLASS_OTHER } else { CLASS_GROUND }
        } else if index.contains(p) {
            CLASS_TREE
        } else {
            CLASS_OTHER
        }
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        let (x, y, z) = (cloud.x(), cloud.y(), cloud.z());
        Ok((0..cloud.len()).into_par_iter().map(|i| class_of(([x[i], y[i], z[i]], &ground.is_ground[i]))).collect())
    }
    #[cfg(not(feature = "parallel"))]
    Ok(cloud.points().zip(&ground.is_ground).map(class_of).collect())
}

/// Builds the traversability grid over the cloud's xy extent.
///
/// # Parameters
/// - `cloud`, `ground`: the map and its ground stage result (flags and terrain).
/// - `params`: resolution, slope limit, clearance band, obstacle threshold.
///
/// # Errors
/// [`SemanticError::EmptyCloud`], [`SemanticError::GroundMismatch`],
/// [`SemanticError::GridTooLarge`], [`SemanticError::InvalidParameter`].
pub fn occupancy(cloud: &PointCloud, ground: &GroundResult, params: &SemanticParams) -> Result<Occupancy, SemanticError> {
    validate(params)?;
    if ground.is_ground.len() != cloud.len() {
        return Err(SemanticError::GroundMismatch { flags: ground.is_ground.len(), points: cloud.len() });
    }
    let b = cloud.bounds().ok_or(SemanticError::EmptyCloud)?;
    let res = params.grid_resolution_m;
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "finite bounds; size checked below")]
    let (w, h) = ((((b.max[0] - b.min[0]) / res).floor() as usize) + 1, (((b.max[1] - b.min[1]) / res).floor() as usize) + 1);
    let cells = w.saturating_mul(h);
    if cells > MAX_GRID_CELLS {
        return Err(SemanticError::GridTooLarge { cells });
    }
    let origin = [b.min[0], b.min[1]];
    let (floor, obstacle) = count_returns(cloud, ground, origin, res, [w, h], params);
    Ok(finish_grid(&floor, &obstacle, origin, res, [w, h], &ground.terrain, params))
}

/// Per-cell ground and obstacle return counts.
fn count_returns(cloud: &PointCloud, ground: &GroundResult, origin: [f32; 2], res: f32, dims: [usize; 2], p: &SemanticParams) -> (Vec<u16>, Vec<u16>) {
    let [w, h] = dims;
    let (mut floor, mut obstacle) = (vec![0u16; w * h], vec![0u16; w * h]);
    let [lo, hi] = p.clearance_band_m;
    let (xs, ys, zs) = (cloud.x(), cloud.y(), cloud.z());
    for i in 0..xs.len() {
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "inside the bounds the grid was sized from")]
        let (cx, cy) = ((((xs[i] - origin[0]) / res) as usize).min(w - 1), (((ys[i] - origin[1]) / res) as usize).min(h - 1));
        let c = cy * w + cx;
        if ground.is_ground[i] {
            floor[c] = floor[c].saturating_add(1);
        } else if let Some(g) = ground.terrain.height_at(xs[i], ys[i]) {
            let above = zs[i] - g;
            if above >= lo && above <= hi {
                obstacle[c] = obstacle[c].saturating_add(1);
            }
        }
    }
    (floor, obstacle)
}

fn finish_grid(floor: &[u16], obstacle: &[u16], origin: [f32; 2], res: f32, dims: [usize; 2], terrain: &TerrainModel, p: &SemanticParams) -> Occupancy {
    let [w, h] = dims;
    let mut cells = vec![CellState::Unknown; w * h];
    let mut slope_deg = vec![f32::NAN; w * h];
    for j in 0..h {
        for i in 0..w {
            let c = j * w + i;
            #[expect(clippy::cast_precision_loss, reason = "grid sizes are far below 2^24")]
            let (x, y) = (origin[0] + (i as f32 + 0.5) * res, origin[1] + (j as f32 + 0.5) * res);
            let slope = terrain.slope_deg_at(x, y);
            slope_deg[c] = slope.unwrap_or(f32::NAN);
            let seen_floor = (j.saturating_sub(1)..=(j + 1).min(h - 1)).any(|jj| (i.saturating_sub(1)..=(i + 1).min(w - 1)).any(|ii| floor[jj * w + ii] > 0));
            cells[c] = if obstacle[c] >= p.min_obstacle_points.max(1) || slope.is_some_and(|s| s > p.max_slope_deg) {
                CellState::Occupied
            } else if seen_floor {
                CellState::Free
            } else {
                CellState::Unknown
            };
        }
    }
    Occupancy { origin, resolution: res, width: w, height: h, cells, slope_deg }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ground::{classify_ground, CsfParams};

    fn floor_with_post() -> PointCloud {
        let mut c = PointCloud::with_capacity(2000, false);
        for i in 0..40 {
            for j in 0..40 {
                c.push([i as f32 * 0.1, j as f32 * 0.1, 0.0], 0.0);
            }
        }
        for k in 0..20 {
            c.push([2.0, 2.0, 0.1 * k as f32 + 0.2], 0.0);
        }
        c
    }

    #[test]
    fn a_post_is_occupied_and_the_floor_free() {
        let c = floor_with_post();
        let g = classify_ground(&c, &CsfParams::default()).expect("ground");
        let occ = occupancy(&c, &g, &SemanticParams::default()).expect("grid");
        assert_eq!(occ.state_at(2.0, 2.0), CellState::Occupied);
        assert_eq!(occ.state_at(1.0, 1.0), CellState::Free);
        assert_eq!(occ.state_at(-1.0, 1.0), CellState::Unknown);
    }

    #[test]
    fn points_in_a_tree_box_are_trees_and_floor_is_ground() {
        let c = floor_with_post();
        let g = classify_ground(&c, &CsfParams::default()).expect("ground");
        let tree = Tree { id: 1, centre: [2.0, 2.0, 0.0], min: [1.8, 1.8, 0.0], max: [2.2, 2.2, 2.5], score: 1.0, height: 2.5, crown_diameter: 0.4 };
        let classes = classify_points(&c, &g, &[tree], &SemanticParams::default()).expect("classes");
        assert_eq!(classes[0], CLASS_GROUND);
        assert!(classes[1600..].iter().all(|&k| k == CLASS_TREE));
        let none = classify_points(&c, &g, &[], &SemanticParams::default()).expect("classes");
        assert!(none[1600..].iter().all(|&k| k == CLASS_OTHER));
    }

    #[test]
    fn ros_map_has_the_right_size_and_origin() {
        let occ = Occupancy::from_cells([1.0, 2.0], 0.5, 3, 2, vec![CellState::Free, CellState::Occupied, CellState::Unknown, CellState::Free, CellState::Free, CellState::Free], vec![]).expect("grid");
        let dir = tempfile::tempdir().expect("tmp");
        let (pgm, yaml) = (dir.path().join("m.pgm"), dir.path().join("m.yaml"));
        occ.write_ros_map(&pgm, &yaml, [100.0, 200.0, 0.0]).expect("write");
        let img = std::fs::read(&pgm).expect("pgm");
        assert!(img.starts_with(b"P5\n3 2\n255\n"));
        // Top row of the image is the grid's last row (all free); then 254, 0, 205.
        assert_eq!(&img[img.len() - 6..], &[254, 254, 254, 254, 0, 205]);
        let y = std::fs::read_to_string(&yaml).expect("yaml");
        assert!(y.contains("origin: [101.0000, 202.0000, 0.0]") && y.contains("image: m.pgm"), "{y}");
    }
}
