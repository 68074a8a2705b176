//! Ground: the Cloth Simulation Filter (CSF).
//!
//! Separates bare ground from everything standing on it (trees, weeds,
//! people, vehicles) by dropping a cloth onto the cloud turned upside down
//! and keeping the points the settled cloth touches (Zhang et al. 2016,
//! "An Easy-to-Use Airborne LiDAR Data Filtering Method Based on Cloth
//! Simulation"). The settled cloth is also a terrain height model, which
//! later stages use for height above ground and slope.
//!
//! # Parameters
//! [`CsfParams`]: cloth resolution, class threshold, iteration cap,
//! rigidness, time step and slope smoothing, with the reference
//! implementation's meanings. Defaults are the orchard paper's best
//! (resolution 0.1 m, class threshold 0.1 m) and the reference's defaults for
//! the rest.
//!
//! # Returns
//! [`GroundResult`]: one ground flag per input point in input order, the
//! [`TerrainModel`] (the settled cloth as a grid), and how the simulation ran.
//!
//! # Algorithm
//! Step for step the reference (jianboqi/CSF, the code behind the
//! `cloth-simulation-filter` Python package), so that both label the same
//! points:
//! 1. Invert the cloud (height h = -z). Lay a cloth of particles on a grid of
//!    the given resolution over the cloud's xy extent plus two cells of
//!    margin, 0.05 above the highest inverted point.
//! 2. For every particle, the height of the nearest point that rounds to its
//!    cell; particles with none take the first such height along their row
//!    (right, then left), then their column (down, then up), then a
//!    breadth-first search over the cloth.
//! 3. Repeat up to the iteration cap: a Verlet step under gravity with
//!    damping; the internal-force step, where each particle in turn pulls its
//!    16 neighbours (distance 1 and 2, diagonals included) towards its height
//!    by the rigidness's precomputed share; then collision: a particle that
//!    fell below its height is put on it and pinned. Stop early once the
//!    largest vertical move of a free particle is below 0.005 (but not 0).
//! 4. Slope smoothing (optional): in each connected patch of more than 50
//!    free particles, pin the particles next to pinned ones whose heights
//!    differ by less than 0.3, and spread that pinning through the patch.
//! 5. A point is ground when its height is within the class threshold of the
//!    cloth, interpolated bilinearly at the point.
//!
//! # Notes
//! - Quirks kept on purpose, since they decide which points are ground:
//!   gravity enters as `0.2 * dt^2` and is multiplied by `dt^2` again in the
//!   Verlet step; the early stop ignores a step in which no free particle
//!   moved; the internal-force step updates in place (Gauss-Seidel) in
//!   particle order; a particle reached by step 2's search stays "visited",
//!   which slope smoothing then treats as already seen.
//! - Bug not kept: where the extent is a whole multiple of the resolution,
//!   rounding can put a point's interpolation cell one past the cloth's last
//!   column or row (in `f64`, 0.3 m at 0.1 m gives 6 columns and a point in
//!   column 5), and the reference reads outside its particle array (upstream
//!   issue 69); here the far cell is clamped to the cloth. From `f32` input
//!   coordinates, as ours are, a search of 1.8 million extents and
//!   resolutions found no case that reaches it, so labels cannot differ
//!   from the reference's for this reason.
//! - Parallel without changing the result: the in-place force step runs as a
//!   wavefront (row `y` may work on a block of columns only once row `y - 1`
//!   has finished the block after it, so no two threads ever touch the same
//!   particle and every particle sees its neighbours exactly as the
//!   sequential order would). The other steps are independent per particle
//!   or per point. Heights are `f64`, as in the reference.
//! - Cost: O(points) to rasterise and classify, O(particles x iterations)
//!   to simulate; about 33 bytes per particle.

mod cloth;
pub mod metrics;
mod terrain;

use thiserror::Error;

use crate::cloud::PointCloud;

pub use metrics::Confusion;
pub use terrain::TerrainModel;

/// Default cloth resolution (grid spacing), metres: the paper's best for orchards.
pub const DEFAULT_CLOTH_RESOLUTION_M: f64 = 0.1;
/// Default class threshold, metres: the paper's best for orchards.
pub const DEFAULT_CLASS_THRESHOLD_M: f64 = 0.1;
/// Default iteration cap (the reference's).
pub const DEFAULT_MAX_ITERATIONS: u32 = 500;
/// Default rigidness (the reference's): 3, for flat terrain.
pub const DEFAULT_RIGIDNESS: u8 = 3;
/// Default time step (the reference's).
pub const DEFAULT_TIME_STEP: f64 = 0.65;
/// Default for slope smoothing (the reference's `bSloopSmooth`).
pub const DEFAULT_SLOPE_SMOOTHING: bool = true;
/// Default cap on cloth particles: 200 million (about 6.6 GB), a 1.4 km
/// square at 0.1 m.
pub const DEFAULT_MAX_PARTICLES: u64 = 200_000_000;

/// Parameters of the Cloth Simulation Filter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct CsfParams {
    /// Grid spacing of the cloth, metres (the reference's `cloth_resolution`).
    /// Default: [`DEFAULT_CLOTH_RESOLUTION_M`].
    pub cloth_resolution_m: f64,
    /// Points within this height of the cloth are ground, metres
    /// (`class_threshold`). Default: [`DEFAULT_CLASS_THRESHOLD_M`].
    pub class_threshold_m: f64,
    /// Iteration cap (`interations`). Default: [`DEFAULT_MAX_ITERATIONS`].
    pub max_iterations: u32,
    /// Cloth stiffness, 1 (steep slopes) to 3 (flat terrain) (`rigidness`).
    /// Default: [`DEFAULT_RIGIDNESS`].
    pub rigidness: u8,
    /// Simulation time step (`time_step`). Default: [`DEFAULT_TIME_STEP`].
    pub time_step: f64,
    /// Post-process steep slopes (`bSloopSmooth`). Default: [`DEFAULT_SLOPE_SMOOTHING`].
    pub slope_smoothing: bool,
    /// Refuse clouds whose cloth would have more particles than this.
    /// Default: [`DEFAULT_MAX_PARTICLES`].
    pub max_particles: u64,
}

impl Default for CsfParams {
    fn default() -> Self {
        Self {
            cloth_resolution_m: DEFAULT_CLOTH_RESOLUTION_M,
            class_threshold_m: DEFAULT_CLASS_THRESHOLD_M,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            rigidness: DEFAULT_RIGIDNESS,
            time_step: DEFAULT_TIME_STEP,
            slope_smoothing: DEFAULT_SLOPE_SMOOTHING,
            max_particles: DEFAULT_MAX_PARTICLES,
        }
    }
}

/// Why the filter could not run.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GroundError {
    /// The cloud has no points.
    #[error("the cloud is empty: there is no ground to find")]
    EmptyCloud,
    /// A point has a NaN or infinite coordinate.
    #[error("point {index} has a non-finite coordinate {point:?}")]
    NonFinitePoint {
        /// Index of the first such point.
        index: usize,
        /// Its coordinates.
        point: [f32; 3],
    },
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
    /// The cloth would be larger than [`CsfParams::max_particles`].
    #[error(
        "the cloud spans {extent_x_m:.1} m x {extent_y_m:.1} m: at {resolution_m} m the cloth \
         would need {width} x {height} = {particles} particles, more than the limit of {limit}; \
         use a coarser resolution or tile the map"
    )]
    ClothTooLarge {
        /// Extent along x, metres.
        extent_x_m: f64,
        /// Extent along y, metres.
        extent_y_m: f64,
        /// The resolution asked for.
        resolution_m: f64,
        /// Particles across.
        width: u64,
        /// Particles along.
        height: u64,
        /// `width * height`.
        particles: u64,
        /// The configured limit.
        limit: u64,
    },
    /// The progress callback of [`classify_ground_with_progress`] asked to stop.
    #[error("stopped on request after {iteration} cloth iterations")]
    Cancelled {
        /// Iterations run when it stopped.
        iteration: u32,
    },
}

/// The filter's output.
#[derive(Debug, Clone)]
pub struct GroundResult {
    /// One flag per input point, in input order: true for ground.
    pub is_ground: Vec<bool>,
    /// The settled cloth as a terrain height model.
    pub terrain: TerrainModel,
    /// Simulation iterations run.
    pub iterations: u32,
    /// Whether the early stop ended the simulation before the cap.
    pub stopped_early: bool,
}

impl GroundResult {
    /// Number of ground points.
    #[must_use]
    pub fn ground_count(&self) -> usize {
        self.is_ground.iter().filter(|&&g| g).count()
    }
}

/// Runs the Cloth Simulation Filter on `cloud`.
///
/// # Errors
/// [`GroundError::EmptyCloud`], [`GroundError::NonFinitePoint`],
/// [`GroundError::InvalidParameter`], or [`GroundError::ClothTooLarge`]
/// (checked before anything is allocated for the cloth).
///
/// # Examples
/// ```
/// use orchard_core::ground::{classify_ground, CsfParams};
/// use orchard_core::PointCloud;
///
/// // A flat 4 m x 4 m floor every 0.1 m, with a 2 m post in the middle.
/// let mut cloud = PointCloud::with_capacity(1700, false);
/// for i in 0..40 {
///     for j in 0..40 {
///         cloud.push([i as f32 * 0.1, j as f32 * 0.1, 0.0], 0.0);
///     }
/// }
/// for k in 0..20 {
///     cloud.push([2.0, 2.0, 0.1 * k as f32 + 0.2], 0.0);
/// }
/// let result = classify_ground(&cloud, &CsfParams::default()).unwrap();
/// assert_eq!(result.ground_count(), 1600);
/// assert!(!result.is_ground[1610]);
/// ```
pub fn classify_ground(cloud: &PointCloud, params: &CsfParams) -> Result<GroundResult, GroundError> {
    classify_ground_with_progress(cloud, params, &|_| true)
}

/// [`classify_ground`] that says how far it is: `progress(fraction)` (0 to
/// 1, never decreasing) is called after every cloth iteration but one that
/// ends the simulation early, with the share of [`CsfParams::max_iterations`] run, which
/// jumps ahead when the early stop ends the simulation; returning false stops
/// the filter there. The callback never touches the cloth: the result is the
/// same bit for bit as [`classify_ground`]'s.
///
/// # Errors
/// As [`classify_ground`], and [`GroundError::Cancelled`] when `progress`
/// returned false.
pub fn classify_ground_with_progress(
    cloud: &PointCloud,
    params: &CsfParams,
    progress: &dyn Fn(f32) -> bool,
) -> Result<GroundResult, GroundError> {
    validate(params)?;
    if cloud.is_empty() {
        return Err(GroundError::EmptyCloud);
    }
    if let Some(index) = cloud.points().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(GroundError::NonFinitePoint { index, point: cloud.point(index) });
    }
    cloth::run(cloud, params, progress)
}

fn validate(p: &CsfParams) -> Result<(), GroundError> {
    let bad = |name, value, expected| Err(GroundError::InvalidParameter { name, value, expected });
    if !(p.cloth_resolution_m.is_finite() && p.cloth_resolution_m > 0.0) {
        return bad("cloth_resolution_m", p.cloth_resolution_m, "a positive number of metres");
    }
    if !(p.class_threshold_m.is_finite() && p.class_threshold_m > 0.0) {
        return bad("class_threshold_m", p.class_threshold_m, "a positive number of metres");
    }
    if !(1..=3).contains(&p.rigidness) {
        return bad("rigidness", f64::from(p.rigidness), "1, 2 or 3");
    }
    if !(p.time_step.is_finite() && p.time_step > 0.0) {
        return bad("time_step", p.time_step, "a positive number");
    }
    if p.max_iterations == 0 {
        return bad("max_iterations", 0.0, "at least 1");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_cloud(n: usize, spacing: f32, z: impl Fn(f32, f32) -> f32) -> PointCloud {
        let mut c = PointCloud::with_capacity(n * n, false);
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (i as f32 * spacing, j as f32 * spacing);
                c.push([x, y, z(x, y)], 0.0);
            }
        }
        c
    }

    #[test]
    fn empty_cloud_is_an_error() {
        let err = classify_ground(&PointCloud::default(), &CsfParams::default()).unwrap_err();
        assert_eq!(err, GroundError::EmptyCloud);
    }

    #[test]
    fn single_point_is_ground() {
        let c = PointCloud::from_columns(vec![5.0], vec![5.0], vec![1.0], None).expect("columns");
        let r = classify_ground(&c, &CsfParams::default()).expect("runs");
        assert_eq!(r.is_ground, vec![true]);
        assert_eq!((r.terrain.width(), r.terrain.height()), (4, 4));
    }

    #[test]
    fn all_points_at_one_height_are_ground() {
        let c = grid_cloud(30, 0.1, |_, _| 2.5);
        let r = classify_ground(&c, &CsfParams::default()).expect("runs");
        assert_eq!(r.ground_count(), c.len());
        let h = r.terrain.height_at(1.5, 1.5).expect("inside");
        assert!((h - 2.5).abs() < 0.06, "{h}");
    }

    #[test]
    fn nan_points_are_an_error_naming_the_first() {
        let c = PointCloud::from_columns(vec![0.0, f32::NAN], vec![0.0, 0.0], vec![0.0, 0.0], None).expect("columns");
        let err = classify_ground(&c, &CsfParams::default()).unwrap_err();
        assert!(matches!(err, GroundError::NonFinitePoint { index: 1, .. }), "{err}");
    }

    #[test]
    fn progress_rises_during_the_simulation_and_changes_nothing() {
        let c = grid_cloud(30, 0.1, |x, y| 0.8 * x + 0.3 * y);
        let seen = std::sync::Mutex::new(Vec::new());
        let plain = classify_ground(&c, &CsfParams::default()).expect("runs");
        let reported = classify_ground_with_progress(&c, &CsfParams::default(), &|f| {
            seen.lock().expect("lock").push(f);
            true
        })
        .expect("runs");
        let seen = seen.into_inner().expect("lock");
        assert!(plain.iterations > 2, "{} iterations", plain.iterations);
        // Every iteration but, after an early stop, the one the simulation ends on.
        let n = plain.iterations as usize;
        assert!((n - 1..=n).contains(&seen.len()), "{} calls: {seen:?}", seen.len());
        assert!(seen.windows(2).all(|w| w[0] < w[1]) && seen.iter().all(|f| (0.0..=1.0).contains(f)), "{seen:?}");
        assert_eq!(reported.is_ground, plain.is_ground);
        assert_eq!(reported.terrain, plain.terrain);
    }

    #[test]
    fn a_false_progress_stops_the_simulation_at_that_call() {
        let c = grid_cloud(30, 0.1, |x, y| 0.8 * x + 0.3 * y);
        let err = classify_ground_with_progress(&c, &CsfParams::default(), &|_| false).unwrap_err();
        assert_eq!(err, GroundError::Cancelled { iteration: 1 });
    }

    #[test]
    fn huge_extent_is_refused_with_the_grid_it_would_need() {
        let c = PointCloud::from_columns(vec![0.0, 200_000.0], vec![0.0, 1_000.0], vec![0.0, 0.0], None).expect("columns");
        let err = classify_ground(&c, &CsfParams::default()).unwrap_err();
        match err {
            GroundError::ClothTooLarge { width, height, .. } => {
                assert_eq!(width, 2_000_004);
                assert_eq!(height, 10_004);
            }
            other => panic!("unexpected: {other}"),
        }
        assert!(err.to_string().contains("2000004 x 10004"), "{err}");
    }

    #[test]
    fn invalid_parameters_are_named() {
        let c = grid_cloud(3, 1.0, |_, _| 0.0);
        for (p, name) in [
            (CsfParams { cloth_resolution_m: 0.0, ..CsfParams::default() }, "cloth_resolution_m"),
            (CsfParams { class_threshold_m: f64::NAN, ..CsfParams::default() }, "class_threshold_m"),
            (CsfParams { rigidness: 4, ..CsfParams::default() }, "rigidness"),
            (CsfParams { time_step: -1.0, ..CsfParams::default() }, "time_step"),
            (CsfParams { max_iterations: 0, ..CsfParams::default() }, "max_iterations"),
        ] {
            let err = classify_ground(&c, &p).unwrap_err();
            assert!(matches!(err, GroundError::InvalidParameter { name: n, .. } if n == name), "{err}");
        }
    }

    #[test]
    fn objects_on_a_slope_are_not_ground() {
        // A 10 degree slope with 1 m boxes standing on it.
        let slope = 10f32.to_radians().tan();
        let mut c = grid_cloud(80, 0.1, |x, _| x * slope);
        let ground_n = c.len();
        for k in 0..200 {
            let (x, y) = (2.0 + (k % 10) as f32 * 0.05, 2.0 + (k / 10) as f32 * 0.05);
            c.push([x, y, x * slope + 1.0], 0.0);
        }
        let r = classify_ground(&c, &CsfParams { rigidness: 2, ..CsfParams::default() }).expect("runs");
        let ground_ok = r.is_ground[..ground_n].iter().filter(|&&g| g).count();
        assert!(ground_ok as f64 > 0.97 * ground_n as f64, "{ground_ok} of {ground_n}");
        assert!(r.is_ground[ground_n..].iter().all(|&g| !g));
    }
}
