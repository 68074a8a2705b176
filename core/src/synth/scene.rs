//! Scene generation: terrain, rows, trees, structures, obstacles, weeds and
//! the robot's path, for each [`Family`].

use rand::{RngExt as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::geom::{Material, Prim, Shape};
use super::plants::{build_tree, TreeSpec};
use super::rows::{self, PathDistance, Rect, RowFrame, RowSpec};
use super::terrain::{HeightField, Hill, TerrainSpec};
use super::truth::{
    BevBox, CrownShape, GridSpec, ObjectKind, ObjectTruth, RowTruth, TerrainGrid, TraversableGrid, TreeTruth,
    LABEL_OBSTACLE, LABEL_STRUCTURE, LABEL_WEED,
};
use super::{Family, SynthError};

/// Default scene size: one hectare.
pub const DEFAULT_SIZE_M: [f32; 2] = [100.0, 100.0];
/// Default seed.
pub const DEFAULT_SEED: u64 = 1;
/// Default headland width: the band along the scene edge kept free of trees.
pub const DEFAULT_HEADLAND_M: f32 = 7.0;
/// Default number of obstacles (people, vehicles, bins, posts) per hectare.
pub const DEFAULT_OBSTACLES_PER_HA: f32 = 14.0;
/// Default number of weed clumps per hectare.
pub const DEFAULT_WEED_CLUMPS_PER_HA: f32 = 2500.0;
/// Largest scene side accepted (metres).
pub const MAX_SIZE_M: f32 = 2000.0;
/// Terrain is generated this far beyond the scene rectangle, so the scanner
/// sees ground past the headland (metres).
pub const SCENE_MARGIN_M: f32 = 8.0;
/// Height-field sample spacing (metres).
const TERRAIN_RES_M: f32 = 0.5;
/// Cell size of the traversable grid in the truth (metres).
pub const TRAVERSABLE_CELL_M: f32 = 0.5;
/// Steepest slope counted as traversable (degrees).
pub const TRAVERSABLE_MAX_SLOPE_DEG: f32 = 20.0;
/// Height band above ground that must be free for a cell to be traversable (metres).
pub const TRAVERSABLE_CLEARANCE_M: [f32; 2] = [0.15, 1.2];
/// Cell size of the terrain grid in the truth (metres).
pub const TERRAIN_GRID_CELL_M: f32 = 1.0;
/// Length of the pieces trellis wires are cast as (metres).
const WIRE_PIECE_M: f32 = 1.0;
/// Clearance the generator keeps between the path and trees or obstacles (metres).
const PATH_CLEARANCE_M: f32 = 0.9;

/// What scene to generate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneParams {
    /// Scene family.
    pub family: Family,
    /// Seed for every random choice. Default: [`DEFAULT_SEED`].
    pub seed: u64,
    /// Scene size along x and y (metres). Default: [`DEFAULT_SIZE_M`].
    pub size_m: [f32; 2],
    /// Width of the tree-free band along the edges (metres). Default: [`DEFAULT_HEADLAND_M`].
    pub headland_m: f32,
    /// Obstacles per hectare. Default: [`DEFAULT_OBSTACLES_PER_HA`].
    pub obstacles_per_ha: f32,
    /// Weed clumps per hectare (greenhouses get none). Default: [`DEFAULT_WEED_CLUMPS_PER_HA`].
    pub weed_clumps_per_ha: f32,
    /// Row heading, degrees from +x, for the structured and trellis families
    /// (greenhouse rows run along x or y and upland rows follow the contours,
    /// so those ignore it). Default `None`: drawn at random. Every other draw
    /// is the same either way, so a scene differs from its seed's default in
    /// its rows' direction only.
    #[serde(default)]
    pub row_heading_deg: Option<f32>,
}

impl Default for SceneParams {
    fn default() -> Self {
        Self::new(Family::Structured, DEFAULT_SEED)
    }
}

impl SceneParams {
    /// Defaults for `family` with `seed`.
    #[must_use]
    pub fn new(family: Family, seed: u64) -> Self {
        Self {
            family,
            seed,
            size_m: DEFAULT_SIZE_M,
            headland_m: DEFAULT_HEADLAND_M,
            obstacles_per_ha: DEFAULT_OBSTACLES_PER_HA,
            weed_clumps_per_ha: DEFAULT_WEED_CLUMPS_PER_HA,
            row_heading_deg: None,
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`SynthError::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<(), SynthError> {
        let bad = |name: &'static str, value: f32, reason: &'static str| {
            Err(SynthError::InvalidParam { name, value: f64::from(value), reason })
        };
        for v in self.size_m {
            if !(v.is_finite() && v > 0.0 && v <= MAX_SIZE_M) {
                return bad("size_m", v, "must be finite, positive and at most 2000 m");
            }
        }
        let min_side = self.size_m[0].min(self.size_m[1]);
        if !(self.headland_m.is_finite() && self.headland_m >= 2.0 && self.headland_m * 2.0 + 4.0 <= min_side) {
            return bad("headland_m", self.headland_m, "must be at least 2 m and leave 4 m between the headlands");
        }
        if !(self.obstacles_per_ha.is_finite() && (0.0..=1000.0).contains(&self.obstacles_per_ha)) {
            return bad("obstacles_per_ha", self.obstacles_per_ha, "must be within 0..=1000");
        }
        if !(self.weed_clumps_per_ha.is_finite() && (0.0..=100_000.0).contains(&self.weed_clumps_per_ha)) {
            return bad("weed_clumps_per_ha", self.weed_clumps_per_ha, "must be within 0..=100000");
        }
        if let Some(h) = self.row_heading_deg
            && !h.is_finite()
        {
            return bad("row_heading_deg", h, "must be finite");
        }
        Ok(())
    }
}

/// The ranges a family draws from. Every generated tree lies within them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FamilySpec {
    /// Row spacing range (metres), or `None` for no rows.
    pub row_spacing_m: Option<[f32; 2]>,
    /// Crown diameter range (metres; spindles: width across the row).
    pub crown_diameter_m: [f32; 2],
    /// Tree height range (metres above ground).
    pub tree_height_m: [f32; 2],
    /// Range of the bare-trunk height below the crown (metres above ground).
    pub crown_base_m: [f32; 2],
    /// Steepest terrain slope (degrees).
    pub max_slope_deg: f32,
}

impl Family {
    /// The ranges this family draws from.
    #[must_use]
    pub fn spec(self) -> FamilySpec {
        let s = |rows: Option<[f32; 2]>, crown, height, base, slope| FamilySpec {
            row_spacing_m: rows,
            crown_diameter_m: crown,
            tree_height_m: height,
            crown_base_m: base,
            max_slope_deg: slope,
        };
        match self {
            Self::Structured => s(Some([5.0, 7.0]), [3.0, 5.0], [2.5, 5.0], [0.5, 1.0], 4.0),
            Self::Trellis => s(Some([3.0, 4.0]), [1.2, 2.0], [2.5, 3.8], [0.4, 0.7], 5.0),
            Self::Greenhouse => s(Some([2.5, 3.5]), [1.0, 2.2], [1.6, 3.0], [0.7, 1.1], 0.5),
            Self::Upland => s(Some([4.5, 7.0]), [2.5, 4.5], [2.5, 4.5], [0.4, 0.9], 15.0),
            Self::Unstructured => s(None, [2.0, 6.0], [2.0, 6.0], [0.4, 1.2], 6.0),
        }
    }
}

/// Trellis details.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrellisLayout {
    /// Distance between posts along a row (metres).
    pub post_spacing_m: f32,
    /// Wire heights above ground (metres).
    pub wire_heights_m: Vec<f32>,
}

/// Greenhouse details.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GreenhouseLayout {
    /// Width of one roof span, gutter to gutter (metres).
    pub span_m: f32,
    /// Distance between trusses and pillars along the rows (metres).
    pub bay_m: f32,
    /// Gutter (eave) height (metres).
    pub eave_m: f32,
    /// Ridge height (metres).
    pub ridge_m: f32,
}

/// What was drawn for one scene (written to `truth.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// Row heading (degrees from +x), if the family has rows.
    pub row_heading_deg: Option<f32>,
    /// Distance between neighbouring rows (metres).
    pub row_spacing_m: Option<f32>,
    /// Nominal distance between trees along a row (metres).
    pub tree_spacing_m: Option<f32>,
    /// Amplitude of the rows' sideways curve (metres).
    pub row_curve_amplitude_m: f32,
    /// Wavelength of the rows' curve (metres).
    pub row_curve_wavelength_m: f32,
    /// Chance that a slot is left empty.
    pub missing_tree_fraction: f32,
    /// Mean crown diameter of this scene (metres).
    pub mean_crown_diameter_m: f32,
    /// Target tree density for orchards without rows.
    pub trees_per_ha: Option<f32>,
    /// Foliage stopping rate range (per metre).
    pub canopy_density_per_m: [f32; 2],
    /// The terrain recipe.
    pub terrain: TerrainSpec,
    /// Steepest terrain gradient actually generated (degrees).
    pub steepest_slope_deg: f32,
    /// Lane spacing of the lawnmower path (orchards without rows).
    pub lane_spacing_m: Option<f32>,
    /// Trellis details.
    pub trellis: Option<TrellisLayout>,
    /// Greenhouse details.
    pub greenhouse: Option<GreenhouseLayout>,
}

/// A generated scene, ready to be scanned.
#[derive(Debug, Clone)]
pub struct Scene {
    /// What was asked for.
    pub params: SceneParams,
    /// What was drawn.
    pub layout: Layout,
    /// The scene rectangle `[x0, y0, x1, y1]`: `[0, 0, size_x, size_y]`.
    pub rect: [f32; 4],
    /// The simulated world: the rectangle plus [`SCENE_MARGIN_M`] of terrain.
    pub extent: [f32; 4],
    /// Trees, by id.
    pub trees: Vec<TreeTruth>,
    /// Rows, by id.
    pub rows: Vec<RowTruth>,
    /// Obstacles.
    pub obstacles: Vec<ObjectTruth>,
    /// Structures.
    pub structures: Vec<ObjectTruth>,
    /// The path the robot drives, as xy points.
    pub path: Vec<[f32; 2]>,
    pub(crate) terrain: HeightField,
    pub(crate) prims: Vec<Prim>,
}

impl Scene {
    /// Terrain height at `(x, y)`.
    #[must_use]
    pub fn ground_height(&self, x: f32, y: f32) -> f32 {
        self.terrain.height(x, y)
    }

    /// Length of the path (metres).
    #[must_use]
    pub fn path_length_m(&self) -> f32 {
        self.path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
    }

    /// Number of ray-casting primitives.
    #[must_use]
    pub fn primitive_count(&self) -> usize {
        self.prims.len()
    }

    /// Terrain heights at cell centres over the scene extent.
    #[must_use]
    pub fn terrain_grid(&self, cell_m: f32) -> TerrainGrid {
        let grid = grid_over(self.extent, cell_m);
        let mut heights = Vec::with_capacity(grid.cols * grid.rows);
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                let (x, y) = cell_centre(&grid, c, r);
                heights.push(self.terrain.height(x, y));
            }
        }
        TerrainGrid { grid, heights }
    }

    /// The traversable cells of the scene rectangle (see [`TraversableGrid`]).
    #[must_use]
    pub fn traversable(&self, cell_m: f32) -> TraversableGrid {
        let grid = grid_over(self.rect, cell_m);
        let max_tan = TRAVERSABLE_MAX_SLOPE_DEG.to_radians().cos();
        let mut free = vec![true; grid.cols * grid.rows];
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                let (x, y) = cell_centre(&grid, c, r);
                free[r * grid.cols + c] = self.terrain.normal(x, y)[2] >= max_tan;
            }
        }
        let [lo, hi] = TRAVERSABLE_CLEARANCE_M;
        let margin = 0.5 * cell_m;
        for p in self.prims.iter().filter(|p| p.label != LABEL_WEED) {
            let b = p.bounds;
            let cells = |a: f32, z: f32, o: f32, n: usize| {
                let i0 = ((a - margin - o) / cell_m).floor().max(0.0) as usize;
                let i1 = (((z + margin - o) / cell_m).floor().max(0.0) as usize).min(n.saturating_sub(1));
                i0..=i1
            };
            for r in cells(b.min[1], b.max[1], grid.origin[1], grid.rows) {
                for c in cells(b.min[0], b.max[0], grid.origin[0], grid.cols) {
                    let (x, y) = cell_centre(&grid, c, r);
                    let g = self.terrain.height(x, y);
                    if p.shape.covers(x, y, g + lo, g + hi, margin)
                        && let Some(f) = free.get_mut(r * grid.cols + c)
                    {
                        *f = false;
                    }
                }
            }
        }
        let cells = free
            .chunks(grid.cols.max(1))
            .map(|row| row.iter().map(|&f| if f { '1' } else { '0' }).collect())
            .collect();
        TraversableGrid { grid, max_slope_deg: TRAVERSABLE_MAX_SLOPE_DEG, clearance_m: TRAVERSABLE_CLEARANCE_M, cells }
    }
}

fn grid_over(r: Rect, cell_m: f32) -> GridSpec {
    GridSpec {
        origin: [r[0], r[1]],
        cell_m,
        cols: ((r[2] - r[0]) / cell_m).ceil().max(1.0) as usize,
        rows: ((r[3] - r[1]) / cell_m).ceil().max(1.0) as usize,
    }
}

fn cell_centre(g: &GridSpec, c: usize, r: usize) -> (f32, f32) {
    (g.origin[0] + (c as f32 + 0.5) * g.cell_m, g.origin[1] + (r as f32 + 0.5) * g.cell_m)
}

fn uni(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> f32 {
    if hi > lo { rng.random_range(lo..hi) } else { lo }
}

/// Generates a scene.
///
/// # Parameters
/// - `p`: family, seed, size and densities; see [`SceneParams`].
///
/// # Returns
/// The scene: primitives for the scanner plus the truth about trees, rows,
/// obstacles, structures and the path.
///
/// # Algorithm
/// 1. Draw the family's layout (row heading, spacing, curvature, crown sizes,
///    terrain recipe) from the seed.
/// 2. Sample the terrain height field over the scene plus a margin, scaling
///    its smooth part so no gradient exceeds the family's limit.
/// 3. Rows: lay out parallel curved rows, drop slots at random (missing
///    trees), find the corridors between rows and join them into a
///    boustrophedon path along the headland. No rows: a wiggly lawnmower path
///    first, then trees placed haphazardly (clustered) clear of it.
/// 4. Build trees, trellis or greenhouse structures, obstacles clear of the
///    path, and weed patches.
///
/// # Errors
/// [`SynthError::InvalidParam`] if `p` fails [`SceneParams::validate`].
pub fn generate_scene(p: &SceneParams) -> Result<Scene, SynthError> {
    p.validate()?;
    let salt = match p.family {
        Family::Structured => 0x5354,
        Family::Trellis => 0x5452,
        Family::Greenhouse => 0x4752,
        Family::Upland => 0x5550,
        Family::Unstructured => 0x554e,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ salt);
    let rect = [0.0, 0.0, p.size_m[0], p.size_m[1]];
    let extent = rows::shrink(rect, -SCENE_MARGIN_M);
    let spec = p.family.spec();
    let terrain_spec = terrain_spec(p.family, extent, &mut rng);
    let (terrain, steepest) = HeightField::generate(extent, TERRAIN_RES_M, &terrain_spec, &mut rng);
    let mut b = Builder {
        p: p.clone(),
        spec,
        rng,
        rect,
        extent,
        terrain,
        prims: Vec::new(),
        trees: Vec::new(),
        rows: Vec::new(),
        obstacles: Vec::new(),
        structures: Vec::new(),
    };
    let (layout, path) = match p.family {
        Family::Unstructured => b.unstructured(),
        _ => b.rowed(),
    };
    let layout = Layout { terrain: terrain_spec, steepest_slope_deg: steepest, ..layout };
    let pd = PathDistance::new(&path, b.extent, 0.25, 8.0);
    b.obstacles_along(&pd);
    if p.family != Family::Greenhouse {
        b.weeds();
    }
    Ok(Scene {
        params: b.p,
        layout,
        rect,
        extent,
        trees: b.trees,
        rows: b.rows,
        obstacles: b.obstacles,
        structures: b.structures,
        path,
        terrain: b.terrain,
        prims: b.prims,
    })
}

fn terrain_spec(family: Family, extent: Rect, rng: &mut ChaCha8Rng) -> TerrainSpec {
    let dir = uni(rng, 0.0, 360.0);
    let side = (extent[2] - extent[0]).min(extent[3] - extent[1]);
    let hills = |rng: &mut ChaCha8Rng, n: u32, amp: [f32; 2], sigma: [f32; 2]| -> Vec<Hill> {
        (0..n)
            .map(|_| {
                let sign = if rng.random_bool(0.7) { 1.0 } else { -1.0 };
                Hill {
                    centre: [uni(rng, extent[0], extent[2]), uni(rng, extent[1], extent[3])],
                    sigma_m: uni(rng, sigma[0], sigma[1]) * side / 100.0,
                    height_m: sign * uni(rng, amp[0], amp[1]) * side / 100.0,
                }
            })
            .collect()
    };
    let max = family.spec().max_slope_deg;
    let t = |slope, hills, und, wl, rough| TerrainSpec {
        slope_deg: slope,
        slope_direction_deg: dir,
        hills,
        undulation_m: und,
        undulation_wavelength_m: wl,
        roughness_m: rough,
        max_slope_deg: max,
    };
    match family {
        Family::Structured => {
            let s = uni(rng, 0.0, 2.0);
            let (u, wl) = (uni(rng, 0.1, 0.4), uni(rng, 30.0, 80.0));
            t(s, vec![], u, wl, 0.015)
        }
        Family::Trellis => {
            let s = uni(rng, 0.0, 3.0);
            let (u, wl) = (uni(rng, 0.05, 0.3), uni(rng, 30.0, 80.0));
            t(s, vec![], u, wl, 0.012)
        }
        Family::Greenhouse => t(0.0, vec![], 0.0, 50.0, 0.003),
        Family::Upland => {
            let s = uni(rng, 5.0, 12.0);
            let n = rng.random_range(2..=5);
            let h = hills(rng, n, [1.5, 5.0], [10.0, 25.0]);
            t(s, h, 0.3, uni(rng, 25.0, 60.0), 0.02)
        }
        Family::Unstructured => {
            let s = uni(rng, 0.0, 4.0);
            let n = rng.random_range(0..=2);
            let h = hills(rng, n, [0.5, 1.5], [10.0, 20.0]);
            let (u, wl) = (uni(rng, 0.2, 0.6), uni(rng, 20.0, 50.0));
            t(s, h, u, wl, 0.02)
        }
    }
}

struct Builder {
    p: SceneParams,
    spec: FamilySpec,
    rng: ChaCha8Rng,
    rect: Rect,
    extent: Rect,
    terrain: HeightField,
    prims: Vec<Prim>,
    trees: Vec<TreeTruth>,
    rows: Vec<RowTruth>,
    obstacles: Vec<ObjectTruth>,
    structures: Vec<ObjectTruth>,
}

/// Per-scene tree-size choices for rowed families.
struct RowCfg {
    mean_crown: f32,
    crown_hi: f32,
    along: [f32; 2],
    shape: CrownShape,
    density: [f32; 2],
}

impl Builder {
    fn area_ha(&self) -> f32 {
        (self.rect[2] - self.rect[0]) * (self.rect[3] - self.rect[1]) / 10_000.0
    }

    /// Families with rows: structured, trellis, greenhouse, upland.
    fn rowed(&mut self) -> (Layout, Vec<[f32; 2]>) {
        let family = self.p.family;
        let s = self.spec;
        let rs = s.row_spacing_m.unwrap_or([5.0, 7.0]);
        let r = &mut self.rng;
        let spacing = uni(r, rs[0], rs[1]);
        let crown_hi = s.crown_diameter_m[1].min(spacing - 1.2);
        let mean_crown = uni(r, s.crown_diameter_m[0], s.crown_diameter_m[1].min(spacing - 1.5));
        let heading = match family {
            Family::Greenhouse => if r.random_bool(0.5) { 0.0 } else { 90.0 },
            Family::Upland => self.contour_heading(),
            _ => {
                let drawn = uni(&mut self.rng, 0.0, 180.0);
                self.p.row_heading_deg.map_or(drawn, |h| h.rem_euclid(180.0))
            }
        };
        let r = &mut self.rng;
        let (amp, wl) = match family {
            Family::Structured => (uni(r, 0.0, 2.5), uni(r, 80.0, 200.0)),
            Family::Trellis => (uni(r, 0.0, 0.6), uni(r, 100.0, 250.0)),
            Family::Upland => (uni(r, 0.5, 4.0), uni(r, 60.0, 150.0)),
            _ => (0.0, 1.0e6),
        };
        let missing = match family {
            Family::Trellis => uni(r, 0.02, 0.06),
            Family::Greenhouse => uni(r, 0.02, 0.08),
            Family::Upland => uni(r, 0.04, 0.12),
            _ => uni(r, 0.03, 0.1),
        };
        let (tree_spacing, along, shape, density) = match family {
            Family::Trellis => {
                let ts = uni(r, 0.8, 1.3);
                (ts, [ts * 1.15, ts * 1.4], CrownShape::Spindle, [3.0, 6.0])
            }
            Family::Greenhouse => (mean_crown * uni(r, 1.1, 1.6), [0.0, 0.0], CrownShape::Dome, [2.5, 5.0]),
            _ => (mean_crown * uni(r, 0.85, 1.15), [0.0, 0.0], CrownShape::Dome, [2.5, 5.0]),
        };
        let (hs, hc) = heading_sincos(heading);
        let frame = RowFrame {
            centre: [0.5 * (self.rect[0] + self.rect[2]), 0.5 * (self.rect[1] + self.rect[3])],
            cos: hc,
            sin: hs,
            amp,
            wavelength: wl,
            phase: uni(r, 0.0, std::f32::consts::TAU),
        };
        let row_spec = RowSpec {
            spacing,
            tree_spacing,
            v_offset: uni(r, 0.0, spacing),
            missing,
            jitter_along: if family == Family::Trellis { 0.08 } else { 0.25 },
            jitter_across: if family == Family::Trellis { 0.05 } else { 0.12 },
        };
        let tree_area = rows::shrink(self.rect, self.p.headland_m);
        let drive = rows::shrink(self.rect, 0.5 * self.p.headland_m);
        let mut planned = rows::plan_rows(self.rect, tree_area, &frame, &row_spec, &mut self.rng);
        let d = rows::reach(self.rect, &frame, spacing);
        let corridors = rows::corridors(&planned, &frame, spacing, d, drive);
        let path = rows::boustrophedon(&corridors, drive);
        let greenhouse = (family == Family::Greenhouse).then(|| self.greenhouse(&frame, &mut planned, spacing));
        let cfg = RowCfg { mean_crown, crown_hi, along, shape, density };
        self.plant_rows(&planned, &frame, &cfg);
        let trellis = (family == Family::Trellis).then(|| self.trellis(&planned, &frame));
        let layout = Layout {
            row_heading_deg: Some(heading),
            row_spacing_m: Some(spacing),
            tree_spacing_m: Some(tree_spacing),
            row_curve_amplitude_m: amp,
            row_curve_wavelength_m: wl,
            missing_tree_fraction: missing,
            mean_crown_diameter_m: mean_crown,
            trees_per_ha: None,
            canopy_density_per_m: density,
            terrain: self.placeholder_terrain(),
            steepest_slope_deg: 0.0,
            lane_spacing_m: None,
            trellis,
            greenhouse,
        };
        (layout, path)
    }

    /// Upland rows run roughly along the contours: across the main slope.
    fn contour_heading(&mut self) -> f32 {
        let c = [0.5 * (self.rect[0] + self.rect[2]), 0.5 * (self.rect[1] + self.rect[3])];
        let n = self.terrain.normal(c[0], c[1]);
        let downhill = n[1].atan2(n[0]).to_degrees();
        (downhill + 90.0 + uni(&mut self.rng, -20.0, 20.0)).rem_euclid(180.0)
    }

    fn placeholder_terrain(&self) -> TerrainSpec {
        TerrainSpec {
            slope_deg: 0.0,
            slope_direction_deg: 0.0,
            hills: vec![],
            undulation_m: 0.0,
            undulation_wavelength_m: 1.0,
            roughness_m: 0.0,
            max_slope_deg: self.spec.max_slope_deg,
        }
    }

    fn plant_rows(&mut self, planned: &[rows::PlannedRow], frame: &RowFrame, cfg: &RowCfg) {
        let s = self.spec;
        for row in planned {
            let row_id = self.rows.len() as u32;
            let mut tree_ids = Vec::new();
            let mut gaps = 0;
            for slot in &row.slots {
                if !slot.planted {
                    gaps += 1;
                    continue;
                }
                let r = &mut self.rng;
                let crown_d = (cfg.mean_crown * uni(r, 0.88, 1.12)).clamp(s.crown_diameter_m[0], cfg.crown_hi);
                let height = match cfg.shape {
                    CrownShape::Spindle => uni(r, s.tree_height_m[0], s.tree_height_m[1]),
                    CrownShape::Dome if self.p.family == Family::Greenhouse => crown_d * uni(r, 1.1, 1.5),
                    CrownShape::Dome => crown_d * uni(r, 0.8, 1.15),
                }
                .clamp(s.tree_height_m[0], s.tree_height_m[1]);
                let clear = uni(r, s.crown_base_m[0], s.crown_base_m[1]);
                let yaw = match cfg.shape {
                    CrownShape::Spindle => frame.heading(slot.u),
                    CrownShape::Dome => uni(r, 0.0, std::f32::consts::PI),
                };
                let ground_z = self.terrain.height(slot.p[0], slot.p[1]);
                let tree = TreeSpec {
                    base: slot.p,
                    ground_z,
                    crown_d,
                    along_d: uni(r, cfg.along[0], cfg.along[1]),
                    height,
                    clear,
                    yaw,
                    shape: cfg.shape,
                    density: cfg.density,
                };
                if self.p.family == Family::Greenhouse {
                    self.pot(slot.p, ground_z, clear);
                }
                let id = self.trees.len() as u32;
                let t = build_tree(&tree, id, Some(row_id), &mut self.rng, &mut self.prims);
                self.trees.push(t);
                tree_ids.push(id);
            }
            let (u0, u1) = (row.slots.first().map_or(0.0, |s| s.u), row.slots.last().map_or(0.0, |s| s.u));
            let n = ((u1 - u0) / 2.0).ceil().max(1.0) as usize;
            let polyline = (0..=n).map(|k| frame.world(u0 + (u1 - u0) * k as f32 / n as f32, row.v)).collect();
            self.rows.push(RowTruth { id: row_id, polyline, tree_ids, gaps });
        }
    }

    fn pot(&mut self, p: [f32; 2], g: f32, clear: f32) {
        let r = uni(&mut self.rng, 0.22, 0.35);
        let h = (clear - uni(&mut self.rng, 0.25, 0.45)).max(0.3);
        let prim = Prim::solid(Shape::Cylinder { c: p, r, z0: g - 0.05, z1: g + h }, LABEL_STRUCTURE, Material::Plastic);
        self.structure(ObjectKind::Pot, prim);
    }

    fn structure(&mut self, kind: ObjectKind, prim: Prim) {
        self.structures.push(object_truth(kind, &[prim]));
        self.prims.push(prim);
    }

    /// Trellis posts along each row and wires between them.
    fn trellis(&mut self, planned: &[rows::PlannedRow], frame: &RowFrame) -> TrellisLayout {
        let post_spacing = uni(&mut self.rng, 6.0, 10.0);
        let n_wires = self.rng.random_range(3..=4);
        let top = uni(&mut self.rng, 2.8, 3.3);
        let wire_heights: Vec<f32> = (0..n_wires).map(|k| 0.8 + (top - 0.8) * k as f32 / (n_wires - 1) as f32).collect();
        for row in planned {
            let (u0, u1) = (row.slots.first().map_or(0.0, |s| s.u) - 0.8, row.slots.last().map_or(0.0, |s| s.u) + 0.8);
            let n = ((u1 - u0) / post_spacing).ceil().max(1.0) as usize;
            let posts: Vec<[f32; 3]> = (0..=n)
                .map(|k| {
                    let p = frame.world(u0 + (u1 - u0) * k as f32 / n as f32, row.v);
                    [p[0], p[1], self.terrain.height(p[0], p[1])]
                })
                .collect();
            for (k, q) in posts.iter().enumerate() {
                let r = if k == 0 || k == n { 0.07 } else { 0.05 };
                let prim = Prim::solid(
                    Shape::Cylinder { c: [q[0], q[1]], r, z0: q[2] - 0.3, z1: q[2] + top + 0.25 },
                    LABEL_STRUCTURE,
                    Material::Concrete,
                );
                self.structure(ObjectKind::TrellisPost, prim);
            }
            for w in posts.windows(2) {
                // Wires go in short pieces so that, on diagonal rows, each
                // piece's bounding box covers few grid cells.
                let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
                let pieces = (len / WIRE_PIECE_M).ceil().max(1.0) as usize;
                for &h in &wire_heights {
                    let at = |f: f32| [w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1]), w[0][2] + f * (w[1][2] - w[0][2]) + h];
                    let parts: Vec<Prim> = (0..pieces)
                        .map(|k| {
                            let shape = Shape::Capsule { a: at(k as f32 / pieces as f32), b: at((k + 1) as f32 / pieces as f32), r: 0.012 };
                            Prim::solid(shape, LABEL_STRUCTURE, Material::Wire)
                        })
                        .collect();
                    self.structures.push(object_truth(ObjectKind::TrellisWire, &parts));
                    self.prims.extend(parts);
                }
            }
        }
        TrellisLayout { post_spacing_m: post_spacing, wire_heights_m: wire_heights }
    }

    /// Greenhouse walls, pillars and roof frame. Pillars stand in every n-th
    /// row (slots next to them are emptied); gutters run above those rows.
    fn greenhouse(&mut self, frame: &RowFrame, planned: &mut [rows::PlannedRow], spacing: f32) -> GreenhouseLayout {
        let n = (8.0 / spacing).round().max(2.0);
        let span = n * spacing;
        let bay = uni(&mut self.rng, 4.0, 6.0);
        let eave = uni(&mut self.rng, 3.5, 4.5);
        let ridge = eave + span * uni(&mut self.rng, 0.15, 0.25);
        let wall_in = 0.3;
        let inner = rows::shrink(self.rect, wall_in);
        // Frame coordinates of the inner rectangle (the frame is axis-aligned, no curve).
        let corners = [[inner[0], inner[1]], [inner[2], inner[3]]].map(|p| {
            let (dx, dy) = (p[0] - frame.centre[0], p[1] - frame.centre[1]);
            (dx * frame.cos + dy * frame.sin, -dx * frame.sin + dy * frame.cos)
        });
        let (ua, ub) = (corners[0].0.min(corners[1].0), corners[0].0.max(corners[1].0));
        let (va, vb) = (corners[0].1.min(corners[1].1), corners[0].1.max(corners[1].1));
        // Walls.
        let (cx, cy) = (0.5 * (inner[0] + inner[2]), 0.5 * (inner[1] + inner[3]));
        let (hx, hy) = (0.5 * (inner[2] - inner[0]), 0.5 * (inner[3] - inner[1]));
        for (c, half) in [
            ([cx, inner[1]], [hx, 0.04]),
            ([cx, inner[3]], [hx, 0.04]),
            ([inner[0], cy], [0.04, hy]),
            ([inner[2], cy], [0.04, hy]),
        ] {
            let prim = Prim::solid(
                Shape::OBox { c, half, cos: 1.0, sin: 0.0, z0: -0.2, z1: eave },
                LABEL_STRUCTURE,
                Material::Plastic,
            );
            self.structure(ObjectKind::Wall, prim);
        }
        // Gutter lines: every n-th row, extended by whole spans to the walls.
        let v_ref = planned.first().map_or(0.0, |r| r.v);
        let mut gutters = vec![va];
        let k0 = ((va - v_ref) / span).ceil() as i32;
        let mut k = k0;
        while v_ref + k as f32 * span < vb - 0.5 {
            let v = v_ref + k as f32 * span;
            if v > va + 0.5 {
                gutters.push(v);
            }
            k += 1;
        }
        gutters.push(vb);
        let w = |u: f32, v: f32, z: f32| {
            let p = frame.world(u, v);
            [p[0], p[1], z]
        };
        let n_bays = ((ub - ua) / bay).round().max(1.0) as usize;
        let bays: Vec<f32> = (0..=n_bays).map(|i| ua + (ub - ua) * i as f32 / n_bays as f32).collect();
        let beam = |a, b, r| Prim::solid(Shape::Capsule { a, b, r }, LABEL_STRUCTURE, Material::Metal);
        for (gi, &v) in gutters.iter().enumerate() {
            self.structure(ObjectKind::RoofBeam, beam(w(ua, v, eave), w(ub, v, eave), 0.08));
            let interior = gi > 0 && gi + 1 < gutters.len();
            for &u in &bays[1..bays.len() - 1] {
                if interior {
                    let p = frame.world(u, v);
                    let prim = Prim::solid(
                        Shape::Cylinder { c: p, r: 0.05, z0: -0.2, z1: eave },
                        LABEL_STRUCTURE,
                        Material::Metal,
                    );
                    self.structure(ObjectKind::Pillar, prim);
                    for row in planned.iter_mut().filter(|r| (r.v - v).abs() < 0.5) {
                        for s in row.slots.iter_mut().filter(|s| (s.p[0] - p[0]).hypot(s.p[1] - p[1]) < 0.6) {
                            s.planted = false;
                        }
                    }
                }
            }
        }
        for g in gutters.windows(2) {
            let mid = 0.5 * (g[0] + g[1]);
            let rh = eave + (ridge - eave) * ((g[1] - g[0]) / span).min(1.0);
            self.structure(ObjectKind::RoofBeam, beam(w(ua, mid, rh), w(ub, mid, rh), 0.04));
            for &u in &bays {
                self.structure(ObjectKind::RoofBeam, beam(w(u, g[0], eave), w(u, mid, rh), 0.03));
                self.structure(ObjectKind::RoofBeam, beam(w(u, g[1], eave), w(u, mid, rh), 0.03));
                self.structure(ObjectKind::RoofBeam, beam(w(u, g[0], eave), w(u, g[1], eave), 0.025));
            }
        }
        GreenhouseLayout { span_m: span, bay_m: (ub - ua) / n_bays as f32, eave_m: eave, ridge_m: ridge }
    }

    /// No rows: a lawnmower path first, then trees placed haphazardly, in
    /// clusters, clear of it.
    fn unstructured(&mut self) -> (Layout, Vec<[f32; 2]>) {
        let s = self.spec;
        let drive = rows::shrink(self.rect, 0.5 * self.p.headland_m);
        let lane = uni(&mut self.rng, 9.0, 12.0);
        let wiggle = uni(&mut self.rng, 1.0, 2.5);
        let path = rows::lawnmower(drive, lane, wiggle, &mut self.rng);
        let pd = PathDistance::new(&path, self.extent, 0.25, 8.0);
        let density = uni(&mut self.rng, 80.0, 200.0);
        let target = (density * self.area_ha()).round() as usize;
        let mut placed: Vec<([f32; 2], f32)> = Vec::new();
        let mut attempts = 0;
        while placed.len() < target && attempts < 60 * target.max(1) {
            attempts += 1;
            let r = &mut self.rng;
            let crown = uni(r, s.crown_diameter_m[0], s.crown_diameter_m[1]);
            let rad = 0.5 * crown;
            let p = if !placed.is_empty() && r.random_bool(0.5) {
                let (q, qr) = placed[r.random_range(0..placed.len())];
                let a = uni(r, 0.0, std::f32::consts::TAU);
                let d = (rad + qr) * uni(r, 0.8, 1.3);
                [q[0] + d * a.cos(), q[1] + d * a.sin()]
            } else {
                [uni(r, self.rect[0], self.rect[2]), uni(r, self.rect[1], self.rect[3])]
            };
            if !rows::inside(rows::shrink(self.rect, 1.0 + rad), p) || pd.at(p) < rad + PATH_CLEARANCE_M {
                continue;
            }
            if placed.iter().any(|&(q, qr)| (p[0] - q[0]).hypot(p[1] - q[1]) < (0.7 * (rad + qr)).max(1.0)) {
                continue;
            }
            placed.push((p, rad));
        }
        let density_range = [2.0, 5.0];
        for &(p, rad) in &placed {
            let r = &mut self.rng;
            let crown_d = 2.0 * rad;
            let height = (crown_d * uni(r, 0.75, 1.25)).clamp(s.tree_height_m[0], s.tree_height_m[1]);
            let clear = uni(r, s.crown_base_m[0], s.crown_base_m[1]).min(0.4 * height);
            let spec = TreeSpec {
                base: p,
                ground_z: self.terrain.height(p[0], p[1]),
                crown_d,
                along_d: 0.0,
                height,
                clear,
                yaw: uni(r, 0.0, std::f32::consts::PI),
                shape: CrownShape::Dome,
                density: density_range,
            };
            let id = self.trees.len() as u32;
            let t = build_tree(&spec, id, None, &mut self.rng, &mut self.prims);
            self.trees.push(t);
        }
        let layout = Layout {
            row_heading_deg: None,
            row_spacing_m: None,
            tree_spacing_m: None,
            row_curve_amplitude_m: 0.0,
            row_curve_wavelength_m: 0.0,
            missing_tree_fraction: 0.0,
            mean_crown_diameter_m: if placed.is_empty() {
                0.0
            } else {
                placed.iter().map(|&(_, r)| 2.0 * r).sum::<f32>() / placed.len() as f32
            },
            trees_per_ha: Some(density),
            canopy_density_per_m: density_range,
            terrain: self.placeholder_terrain(),
            steepest_slope_deg: 0.0,
            lane_spacing_m: Some(lane),
            trellis: None,
            greenhouse: None,
        };
        (layout, path)
    }

    /// Whether an obstacle of footprint radius `rad` at `p` keeps clear of
    /// the path, trunks, crowns (vehicles) and other obstacles.
    fn obstacle_fits(&self, p: [f32; 2], rad: f32, under_crowns: bool, pd: &PathDistance, placed: &[([f32; 2], f32)]) -> bool {
        let area = if self.p.family == Family::Greenhouse { rows::shrink(self.rect, 0.6 + rad) } else { rows::shrink(self.rect, rad) };
        rows::inside(area, p)
            && pd.at(p) >= rad + PATH_CLEARANCE_M
            && self.trees.iter().all(|t| {
                let d = (p[0] - t.trunk[0]).hypot(p[1] - t.trunk[1]);
                let keep = if under_crowns { 0.5 } else { 0.5 * t.crown_diameter_m.max(t.bev_box.max[0] - t.bev_box.min[0]) };
                d >= rad + keep
            })
            && self.structures.iter().filter(|s| s.kind != ObjectKind::TrellisWire && s.kind != ObjectKind::RoofBeam).all(|s| {
                !s.bev_box.contains(p[0], p[1], rad + 0.3)
            })
            && placed.iter().all(|&(q, qr)| (p[0] - q[0]).hypot(p[1] - q[1]) >= rad + qr + 0.5)
    }

    fn obstacles_along(&mut self, pd: &PathDistance) {
        let n = (self.p.obstacles_per_ha * self.area_ha()).round() as usize;
        let headland = rows::shrink(self.rect, self.p.headland_m);
        let mut placed: Vec<([f32; 2], f32)> = Vec::new();
        for _ in 0..n {
            for _ in 0..80 {
                let r = &mut self.rng;
                let kind = match (self.p.family, r.random_range(0..100)) {
                    (Family::Greenhouse, x) if x < 50 => ObjectKind::Person,
                    (Family::Greenhouse, _) => ObjectKind::Bin,
                    (_, x) if x < 30 => ObjectKind::Person,
                    (_, x) if x < 45 => ObjectKind::Vehicle,
                    (_, x) if x < 80 => ObjectKind::Bin,
                    _ => ObjectKind::Post,
                };
                let (len, wid) = match kind {
                    ObjectKind::Vehicle => (uni(r, 3.2, 4.6), uni(r, 1.6, 2.0)),
                    ObjectKind::Bin => (uni(r, 1.1, 1.25), uni(r, 1.0, 1.2)),
                    _ => (0.5, 0.5),
                };
                let rad = 0.5 * len.hypot(wid);
                let in_headland = kind == ObjectKind::Vehicle || r.random_bool(0.6);
                let p = [uni(r, self.rect[0], self.rect[2]), uni(r, self.rect[1], self.rect[3])];
                if in_headland && rows::inside(headland, p) && self.p.family != Family::Unstructured {
                    continue;
                }
                let under_crowns = matches!(kind, ObjectKind::Person | ObjectKind::Post);
                if !self.obstacle_fits(p, rad, under_crowns, pd, &placed) {
                    continue;
                }
                placed.push((p, rad));
                self.obstacle(kind, p, len, wid);
                break;
            }
        }
    }

    fn obstacle(&mut self, kind: ObjectKind, p: [f32; 2], len: f32, wid: f32) {
        let g = self.terrain.height(p[0], p[1]);
        let r = &mut self.rng;
        let yaw = uni(r, 0.0, std::f32::consts::PI);
        let (sin, cos) = yaw.sin_cos();
        let obox = |c: [f32; 2], half: [f32; 2], z0: f32, z1: f32, m| {
            Prim::solid(Shape::OBox { c, half, cos, sin, z0, z1 }, LABEL_OBSTACLE, m)
        };
        let off = |dl: f32, dw: f32| [p[0] + dl * cos - dw * sin, p[1] + dl * sin + dw * cos];
        let parts: Vec<Prim> = match kind {
            ObjectKind::Person => {
                let h = uni(r, 1.55, 1.9);
                let body = Shape::Capsule { a: [p[0], p[1], g + 0.45], b: [p[0], p[1], g + h - 0.25], r: 0.2 };
                let legs = Shape::OBox { c: p, half: [0.12, 0.18], cos, sin, z0: g - 0.05, z1: g + 0.6 };
                let head = Shape::Capsule { a: [p[0], p[1], g + h - 0.15], b: [p[0], p[1], g + h - 0.1], r: 0.1 };
                [body, legs, head].into_iter().map(|s| Prim::solid(s, LABEL_OBSTACLE, Material::Cloth)).collect()
            }
            ObjectKind::Vehicle => {
                let h = uni(r, 1.4, 1.9);
                let (hl, hw) = (0.5 * len, 0.5 * wid);
                let mut v = vec![
                    obox(p, [hl, hw], g + 0.3, g + 0.3 + 0.5 * h, Material::Paint),
                    obox(off(-0.1 * len, 0.0), [0.3 * len, 0.92 * hw], g + 0.3 + 0.5 * h, g + h, Material::Paint),
                ];
                for (dl, dw) in [(0.33, 0.8), (0.33, -0.8), (-0.33, 0.8), (-0.33, -0.8)] {
                    v.push(obox(off(dl * len, dw * hw), [0.32, 0.12], g - 0.05, g + 0.64, Material::Soil));
                }
                v
            }
            ObjectKind::Bin => {
                let n = r.random_range(1..=3);
                (0..n)
                    .map(|k| {
                        let z0 = g + 0.72 * k as f32;
                        obox(p, [0.5 * len, 0.5 * wid], z0, z0 + 0.7, Material::Plastic)
                    })
                    .collect()
            }
            _ => {
                let h = uni(r, 1.0, 2.2);
                let rr = uni(r, 0.04, 0.08);
                vec![Prim::solid(Shape::Cylinder { c: p, r: rr, z0: g - 0.3, z1: g + h }, LABEL_OBSTACLE, Material::Metal)]
            }
        };
        self.obstacles.push(object_truth(kind, &parts));
        self.prims.extend(parts);
    }

    /// Weed and grass clumps, in patches across the scene and under trees.
    fn weeds(&mut self) {
        let n = (self.p.weed_clumps_per_ha * self.area_ha()).round() as usize;
        let under_trees = if self.trees.is_empty() { 0 } else { n * 3 / 10 };
        let per_patch = 40;
        let patches = (n - under_trees).div_ceil(per_patch);
        let e = rows::shrink(self.extent, 2.0);
        for _ in 0..patches {
            let r = &mut self.rng;
            let c = [uni(r, e[0], e[2]), uni(r, e[1], e[3])];
            let radius = uni(r, 1.5, 5.0);
            for _ in 0..per_patch {
                let r = &mut self.rng;
                let a = uni(r, 0.0, std::f32::consts::TAU);
                let d = radius * uni(r, 0.0, 1.0).sqrt();
                self.weed([c[0] + d * a.cos(), c[1] + d * a.sin()]);
            }
        }
        for _ in 0..under_trees {
            let r = &mut self.rng;
            let t = &self.trees[r.random_range(0..self.trees.len())];
            let (rad, trunk) = (0.5 * t.crown_diameter_m, t.trunk);
            let a = uni(r, 0.0, std::f32::consts::TAU);
            let d = rad * uni(r, 0.2, 1.1);
            self.weed([trunk[0] + d * a.cos(), trunk[1] + d * a.sin()]);
        }
    }

    fn weed(&mut self, p: [f32; 2]) {
        let r = &mut self.rng;
        let g = self.terrain.height(p[0], p[1]);
        let rxy = uni(r, 0.12, 0.4);
        let rz = uni(r, 0.06, 0.3);
        let a = uni(r, 0.0, std::f32::consts::PI);
        let shape = Shape::Ellipsoid {
            c: [p[0], p[1], g + rz * uni(r, 0.1, 0.5)],
            r: [rxy, rxy * uni(r, 0.6, 1.0), rz],
            cos: a.cos(),
            sin: a.sin(),
            z_cut: g - 0.05,
        };
        let density = uni(r, 6.0, 14.0);
        self.prims.push(Prim::porous(shape, density, LABEL_WEED, Material::Grass));
    }
}

fn heading_sincos(deg: f32) -> (f32, f32) {
    // Exact values for axis-aligned headings keep greenhouse walls and rows parallel.
    match deg {
        0.0 => (0.0, 1.0),
        90.0 => (1.0, 0.0),
        d => d.to_radians().sin_cos(),
    }
}

fn object_truth(kind: ObjectKind, parts: &[Prim]) -> ObjectTruth {
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in parts {
        for k in 0..3 {
            min[k] = min[k].min(p.bounds.min[k]);
            max[k] = max[k].max(p.bounds.max[k]);
        }
    }
    let bev_box = BevBox { min: [min[0], min[1]], max: [max[0], max[1]] };
    let c = bev_box.centre();
    ObjectTruth { kind, centre: [c[0], c[1], min[2]], bev_box, height_m: max[2] - min[2] }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(family: Family, seed: u64) -> SceneParams {
        SceneParams { size_m: [40.0, 40.0], headland_m: 5.0, ..SceneParams::new(family, seed) }
    }

    #[test]
    fn invalid_params_are_errors() {
        for (size, headland) in [([0.0, 10.0], 5.0), ([f32::NAN, 10.0], 5.0), ([30.0, 30.0], 20.0), ([1e6, 10.0], 2.0)] {
            let p = SceneParams { size_m: size, headland_m: headland, ..SceneParams::default() };
            assert!(matches!(generate_scene(&p), Err(SynthError::InvalidParam { .. })), "{size:?} {headland}");
        }
        let p = SceneParams { obstacles_per_ha: -1.0, ..SceneParams::default() };
        assert!(generate_scene(&p).is_err());
        let p = SceneParams { row_heading_deg: Some(f32::NAN), ..SceneParams::default() };
        assert!(matches!(generate_scene(&p), Err(SynthError::InvalidParam { name: "row_heading_deg", .. })));
    }

    #[test]
    fn a_chosen_row_heading_turns_the_rows_and_keeps_the_other_draws() {
        for family in [Family::Structured, Family::Trellis] {
            let drawn = generate_scene(&small(family, 3)).expect("valid");
            for heading in [3.0_f32, 92.0, 181.0] {
                let p = SceneParams { row_heading_deg: Some(heading), ..small(family, 3) };
                let s = generate_scene(&p).expect("valid");
                assert_eq!(s.layout.row_heading_deg, Some(heading.rem_euclid(180.0)), "{family}");
                assert_eq!(s.layout.row_spacing_m, drawn.layout.row_spacing_m, "{family}: spacing is drawn as before");
                let row = s.rows.iter().max_by_key(|r| r.tree_ids.len()).expect("rows");
                let (a, b) = (row.polyline[0], row.polyline[row.polyline.len() - 1]);
                let seen = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees().rem_euclid(180.0);
                let off = (seen - heading.rem_euclid(180.0)).rem_euclid(180.0);
                assert!(off.min(180.0 - off) < 10.0, "{family} {heading}: row runs at {seen}");
            }
        }
        // Families whose rows have their own rule ignore it.
        let g = generate_scene(&SceneParams { row_heading_deg: Some(30.0), ..small(Family::Greenhouse, 3) }).expect("valid");
        assert!(g.layout.row_heading_deg.is_some_and(|h| h == 0.0 || h == 90.0));
    }

    #[test]
    fn structured_rows_are_five_to_seven_metres_apart() {
        for seed in 1..4 {
            let s = generate_scene(&small(Family::Structured, seed)).expect("valid");
            assert!(s.rows.len() >= 3, "seed {seed}: {} rows", s.rows.len());
            let spacing = s.layout.row_spacing_m.expect("rows");
            assert!((5.0..=7.0).contains(&spacing));
            for w in s.rows.windows(2) {
                let mid = w[0].polyline[w[0].polyline.len() / 2];
                let d = rows::polyline_dist(mid, &w[1].polyline);
                // Curved rows and short rows near corners: the nearest point of
                // the next row may be off the perpendicular, hence the slack.
                assert!(d > 4.5 && d < 7.5, "seed {seed}: rows {} and {} are {d} m apart", w[0].id, w[1].id);
            }
        }
    }

    #[test]
    fn crown_sizes_stay_in_family_ranges() {
        for family in Family::ALL {
            let s = generate_scene(&small(family, 11)).expect("valid");
            let spec = family.spec();
            assert!(!s.trees.is_empty(), "{family}");
            for t in &s.trees {
                let [lo, hi] = spec.crown_diameter_m;
                assert!(t.crown_diameter_m >= lo - 1e-4 && t.crown_diameter_m <= hi + 1e-4, "{family}: {}", t.crown_diameter_m);
                let [hlo, hhi] = spec.tree_height_m;
                assert!(t.height_m >= hlo - 1e-4 && t.height_m <= hhi + 1e-4, "{family}: {}", t.height_m);
            }
        }
    }

    #[test]
    fn upland_is_sloped_but_not_beyond_fifteen_degrees() {
        let s = generate_scene(&SceneParams::new(Family::Upland, 4)).expect("valid");
        assert!(s.layout.steepest_slope_deg > 5.0 && s.layout.steepest_slope_deg <= 15.01, "{}", s.layout.steepest_slope_deg);
    }

    #[test]
    fn path_keeps_clear_of_trunks_and_obstacles() {
        for family in Family::ALL {
            let s = generate_scene(&small(family, 2)).expect("valid");
            assert!(s.path_length_m() > 30.0, "{family}");
            for t in &s.trees {
                assert!(rows::polyline_dist(t.trunk, &s.path) > 0.8, "{family}: tree {} on the path", t.id);
            }
            for o in &s.obstacles {
                let c = o.bev_box.centre();
                assert!(rows::polyline_dist(c, &s.path) > 0.8, "{family}: {:?} on the path", o.kind);
            }
        }
    }

    #[test]
    fn trunks_are_not_traversable_but_the_path_mostly_is() {
        let s = generate_scene(&small(Family::Structured, 3)).expect("valid");
        let t = s.traversable(TRAVERSABLE_CELL_M);
        assert_eq!(t.cells.len(), t.grid.rows);
        for tree in &s.trees {
            assert!(!t.is_traversable(tree.trunk[0], tree.trunk[1]), "tree {}", tree.id);
        }
        let free = s.path.iter().filter(|p| t.is_traversable(p[0], p[1])).count();
        assert!(free as f32 > 0.9 * s.path.len() as f32, "{free} of {}", s.path.len());
    }

    #[test]
    fn greenhouse_and_trellis_have_their_structures() {
        let g = generate_scene(&small(Family::Greenhouse, 1)).expect("valid");
        for kind in [ObjectKind::Wall, ObjectKind::Pillar, ObjectKind::RoofBeam, ObjectKind::Pot] {
            assert!(g.structures.iter().any(|s| s.kind == kind), "{kind:?}");
        }
        let t = generate_scene(&small(Family::Trellis, 1)).expect("valid");
        for kind in [ObjectKind::TrellisPost, ObjectKind::TrellisWire] {
            assert!(t.structures.iter().any(|s| s.kind == kind), "{kind:?}");
        }
        assert!(t.trees.iter().all(|tr| tr.shape == CrownShape::Spindle));
    }
}
