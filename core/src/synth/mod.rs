//! A LiDAR orchard simulator with ground truth.
//!
//! No labelled orchard maps can be downloaded, so the project makes its own:
//! [`generate_scene`] builds a randomised orchard of one [`Family`] from a
//! seed, and [`scan`] drives a robot with a 32-beam spinning LiDAR
//! (RS-Helios-like) along the aisles and headlands, ray-casts every beam
//! against the scene and accumulates the returns into one map in the map
//! frame, as LIO-SAM would output. The result, a [`SimulatedMap`], carries
//! the cloud (with intensity), one label per point (see [`truth`] for the
//! encoding) and a [`Truth`] record: trees with BEV boxes, rows, obstacles,
//! structures, the traversable area, the terrain and the trajectory.
//! [`render_bev_png`] draws it from above.
//!
//! ```
//! use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
//!
//! let scene = generate_scene(&SceneParams { size_m: [30.0, 30.0], headland_m: 4.0, ..SceneParams::new(Family::Structured, 7) })?;
//! let map = scan(&scene, &LidarParams { scan_spacing_m: 6.0, azimuth_step_deg: 1.0, ..LidarParams::default() })?;
//! assert_eq!(map.labels.len(), map.cloud.len());
//! assert!(map.truth.point_counts.tree > 0 && map.truth.point_counts.ground > 0);
//! # Ok::<(), orchard_core::synth::SynthError>(())
//! ```
//!
//! # Parameters
//! - [`SceneParams`]: family, seed, size (default one hectare), headland
//!   width, obstacle and weed densities. The family's ranges are in
//!   [`Family::spec`]; what was drawn for a scene is in [`Layout`].
//! - [`LidarParams`]: beams, elevation range, azimuth step, range noise,
//!   ranges, mount height, scan spacing, voxel size, registration noise.
//!
//! # Algorithm
//! 1. Scene ([`scene`]): terrain height field (slopes, hills, undulation,
//!    roughness); rows at any heading, gently curved where the family allows,
//!    with missing trees and jittered spacing; trees as a bare trunk, scaffold
//!    branches and a porous crown (a dome of lobed ellipsoids, or a spindle of
//!    stacked tiers); trellis posts and wires, greenhouse walls, pillars,
//!    roof frame and pots; people, vehicles, bins and posts clear of the
//!    path; weed patches. The path is a boustrophedon through the corridors
//!    joined along the headland, or a wiggly lawnmower for orchards without rows.
//! 2. Scan ([`scan`]): poses every `scan_spacing_m` along the path, the robot
//!    tilted to the terrain; rays walk a uniform 1 m grid (DDA) and meet the
//!    height field (march and bisect), solids (cylinders, capsules, boxes)
//!    and porous volumes (exponential stopping depth per the volume's
//!    density); detection falls with range and reflectivity; range noise,
//!    per-scan registration error and intensity from material, incidence
//!    and range are added; scans are merged (first return per voxel).
//!
//! # Notes
//! - Same seed and parameters give the same map, byte for byte, with or
//!   without rayon (feature `parallel`) and whatever the thread count.
//! - Scene families: `structured` (lychee/citrus domes, rows 5–7 m),
//!   `trellis` (apple spindles touching along rows 3–4 m apart, posts and
//!   wires), `greenhouse` (potted trees, walls, pillars, roof frame, flat
//!   floor), `upland` (rows along the contours of slopes up to 15 degrees
//!   with hills), `unstructured` (trees placed haphazardly, no rows).
//! - Follows the setting of Pan et al., "A Novel Perception and Semantic
//!   Mapping Method for Robot Autonomy in Orchards": a BEV tree detector
//!   trained on these maps sees density falling with range and canopies
//!   shadowing what lies behind them, as in real maps.

mod geom;
pub mod lidar;
mod nav;
mod plants;
pub mod render;
mod rows;
pub mod scene;
pub mod terrain;
pub mod truth;

use std::fmt;
use std::io::Write;
use std::str::FromStr;

use thiserror::Error;

use crate::cloud::{CloudError, PointCloud};

pub use lidar::{scan, LidarParams};
pub use nav::{random_fleet, TruthNav, TruthNavError};
pub use render::{render_bev_png, render_bev_png_file, DEFAULT_BEV_METRES_PER_PIXEL};
pub use scene::{generate_scene, FamilySpec, Layout, Scene, SceneParams};
pub use truth::{Label, PointCounts, Truth};

/// A scene family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// Broad dome canopies (lychee, citrus) in rows 5–7 m apart.
    Structured,
    /// Apple spindles touching along the row, posts and wires.
    Trellis,
    /// Potted trees in a greenhouse: flat floor, walls, pillars, roof frame.
    Greenhouse,
    /// Rows on slopes up to 15 degrees, with hills.
    Upland,
    /// Trees placed haphazardly, no rows.
    Unstructured,
}

impl Family {
    /// Every family, in declaration order.
    pub const ALL: [Self; 5] = [Self::Structured, Self::Trellis, Self::Greenhouse, Self::Upland, Self::Unstructured];

    /// The family's name, as on the command line and in `truth.json`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Structured => "structured",
            Self::Trellis => "trellis",
            Self::Greenhouse => "greenhouse",
            Self::Upland => "upland",
            Self::Unstructured => "unstructured",
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Family {
    type Err = SynthError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| SynthError::UnknownFamily { name: s.to_owned() })
    }
}

/// Why a simulation could not be made or written.
#[derive(Debug, Error)]
pub enum SynthError {
    /// A parameter is out of range, NaN or infinite.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParam {
        /// Field name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// No family has this name.
    #[error("unknown scene family `{name}` (expected structured, trellis, greenhouse, upland or unstructured)")]
    UnknownFamily {
        /// What was asked for.
        name: String,
    },
    /// Building the cloud failed (a bug: columns are built together).
    #[error("building the cloud: {0}")]
    Cloud(CloudError),
    /// A file could not be created or written.
    #[error("{file}: {source}")]
    Io {
        /// File name.
        file: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Encoding the PNG failed.
    #[error("writing the PNG: {0}")]
    Png(String),
}

/// A simulated survey: the map, one label per point, and the truth.
#[derive(Debug, Clone)]
pub struct SimulatedMap {
    /// The accumulated map in the map frame, with intensity (0..=255).
    pub cloud: PointCloud,
    /// One label per point, in cloud order (see [`truth`]).
    pub labels: Vec<u32>,
    /// Everything known about the scene and the survey.
    pub truth: Truth,
}

impl SimulatedMap {
    /// ASPRS classes for the points: 2 ground, 5 trees, 1 everything else.
    #[must_use]
    pub fn asprs_classes(&self) -> Vec<u8> {
        self.labels.iter().map(|&l| Label::decode(l).asprs_class()).collect()
    }

    /// Writes `labels.bin`: one little-endian `u32` per point, in cloud order.
    ///
    /// # Errors
    /// Whatever `out` returns.
    pub fn write_labels<W: Write>(&self, mut out: W) -> std::io::Result<()> {
        let mut buf = Vec::with_capacity(4 * 65_536);
        for chunk in self.labels.chunks(65_536) {
            buf.clear();
            for &l in chunk {
                buf.extend_from_slice(&l.to_le_bytes());
            }
            out.write_all(&buf)?;
        }
        out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::truth::{LABEL_GROUND, LABEL_OBSTACLE, LABEL_STRUCTURE, LABEL_TREE_BASE};
    use super::*;

    /// A small scene and a coarse sensor: quick in debug builds.
    fn small_map(family: Family, seed: u64) -> SimulatedMap {
        let p = SceneParams {
            size_m: [36.0, 36.0],
            headland_m: 5.0,
            obstacles_per_ha: 150.0,
            ..SceneParams::new(family, seed)
        };
        let scene = generate_scene(&p).expect("valid scene params");
        let lidar = LidarParams { scan_spacing_m: 4.0, azimuth_step_deg: 0.8, ..LidarParams::default() };
        scan(&scene, &lidar).expect("valid lidar params")
    }

    #[test]
    fn family_names_round_trip() {
        for f in Family::ALL {
            assert_eq!(f.to_string().parse::<Family>().ok(), Some(f));
            assert_eq!(serde_json::to_string(&f).ok(), Some(format!("\"{f}\"")));
        }
        assert!(matches!("orchard".parse::<Family>(), Err(SynthError::UnknownFamily { .. })));
    }

    #[test]
    fn same_seed_same_map_different_seed_different_map() {
        let a = small_map(Family::Structured, 5);
        let b = small_map(Family::Structured, 5);
        assert_eq!(a.cloud, b.cloud);
        assert_eq!(a.labels, b.labels);
        let c = small_map(Family::Structured, 6);
        assert_ne!(a.cloud.x(), c.cloud.x());
    }

    #[cfg(feature = "parallel")]
    #[test]
    fn thread_count_does_not_change_the_map() {
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
        let a = one.install(|| small_map(Family::Trellis, 9));
        let three = rayon::ThreadPoolBuilder::new().num_threads(3).build().expect("pool");
        let b = three.install(|| small_map(Family::Trellis, 9));
        assert_eq!(a.cloud, b.cloud);
        assert_eq!(a.labels, b.labels);
    }

    #[test]
    fn every_family_has_ground_trees_and_obstacles_or_structures() {
        for family in Family::ALL {
            let m = small_map(family, 3);
            let c = &m.truth.point_counts;
            assert!(c.ground > 1000 && c.tree > 1000, "{family}: {c:?}");
            assert!(c.obstacle > 0, "{family}: no obstacle points: {c:?}");
            if matches!(family, Family::Trellis | Family::Greenhouse) {
                assert!(c.structure > 0, "{family}: no structure points: {c:?}");
            }
            assert_eq!(c.unknown, 0);
            assert_eq!(m.labels.len(), m.cloud.len());
            let seen = m.labels.iter().filter(|&&l| l >= LABEL_TREE_BASE).map(|&l| l - LABEL_TREE_BASE).max();
            assert!(seen.is_some_and(|id| (id as usize) < m.truth.trees.len()), "{family}");
            assert!(m.labels.iter().any(|&l| l == LABEL_OBSTACLE || l == LABEL_STRUCTURE));
        }
    }

    #[test]
    fn tree_points_lie_in_their_trees_bev_box() {
        for family in [Family::Structured, Family::Trellis, Family::Unstructured] {
            let m = small_map(family, 4);
            for (p, &l) in m.cloud.points().zip(&m.labels) {
                if let Label::Tree(id) = Label::decode(l) {
                    let t = &m.truth.trees[id as usize];
                    assert!(t.bev_box.contains(p[0], p[1], 0.12), "{family}: point {p:?} of tree {id} outside {:?}", t.bev_box);
                    assert!(p[2] < t.ground_z + t.height_m + 0.12 && p[2] > t.ground_z - 0.4, "{family}: {p:?} {t:?}");
                }
            }
        }
    }

    #[test]
    fn ground_points_lie_on_the_terrain() {
        for family in [Family::Upland, Family::Greenhouse] {
            let p = SceneParams { size_m: [36.0, 36.0], headland_m: 5.0, ..SceneParams::new(family, 2) };
            let scene = generate_scene(&p).expect("valid");
            let lidar = LidarParams { scan_spacing_m: 4.0, azimuth_step_deg: 0.8, ..LidarParams::default() };
            let m = scan(&scene, &lidar).expect("valid");
            let mut worst = 0.0f32;
            for (q, &l) in m.cloud.points().zip(&m.labels) {
                if l == LABEL_GROUND {
                    worst = worst.max((q[2] - scene.ground_height(q[0], q[1])).abs());
                }
            }
            // 2 cm range noise (4 sigma, mostly vertical for steep beams), 1 cm pose noise.
            assert!(worst < 0.15, "{family}: a ground point is {worst} m off the terrain");
        }
    }

    #[test]
    fn density_falls_with_distance_from_the_trajectory() {
        let m = small_map(Family::Greenhouse, 1);
        let traj: Vec<[f32; 2]> = m.truth.trajectory.iter().map(|p| [p[0], p[1]]).collect();
        let (mut near, mut far) = (0usize, 0usize);
        let ground = m.cloud.points().zip(&m.labels).filter(|&(_, &l)| l == LABEL_GROUND);
        for (p, _) in ground {
            let d = rows::polyline_dist([p[0], p[1]], &traj);
            if d < 3.0 {
                near += 1;
            } else if (6.0..9.0).contains(&d) {
                far += 1;
            }
        }
        // Per unit area: the 6-9 m band is as wide as the 0-3 m band.
        assert!(near > 2 * far, "near {near} far {far}");
    }

    #[test]
    fn voxel_downsampling_keeps_one_point_per_voxel() {
        let scene = generate_scene(&SceneParams { size_m: [30.0, 30.0], headland_m: 4.0, ..SceneParams::new(Family::Structured, 8) })
            .expect("valid");
        let base = LidarParams { scan_spacing_m: 5.0, azimuth_step_deg: 1.0, ..LidarParams::default() };
        let raw = scan(&scene, &LidarParams { voxel_m: None, ..base.clone() }).expect("valid");
        let vox = scan(&scene, &LidarParams { voxel_m: Some(0.2), ..base }).expect("valid");
        assert_eq!(raw.cloud.len() as u64, raw.truth.scan_stats.returns);
        assert!(vox.cloud.len() < raw.cloud.len() / 2, "{} vs {}", vox.cloud.len(), raw.cloud.len());
        let mut keys: Vec<(i64, i64, i64)> = vox
            .cloud
            .points()
            .map(|p| p.map(|v| ((v + 1000.0) / 0.2).floor() as i64))
            .map(|[a, b, c]| (a, b, c))
            .collect();
        let n = keys.len();
        keys.sort_unstable();
        keys.dedup();
        // Keys are taken from a different origin, so a voxel may straddle two here; never more.
        assert!(keys.len() * 100 >= n * 99, "{} distinct voxels for {n} points", keys.len());
    }

    #[test]
    fn labels_file_is_little_endian_u32_per_point() {
        let m = small_map(Family::Structured, 1);
        let mut buf = Vec::new();
        m.write_labels(&mut buf).expect("in memory");
        assert_eq!(buf.len(), 4 * m.cloud.len());
        assert_eq!(u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]), m.labels[0]);
        assert_eq!(m.asprs_classes().iter().filter(|&&c| c == 2).count() as u64, m.truth.point_counts.ground);
    }

    #[test]
    fn bev_png_is_a_valid_picture_of_the_scene() {
        let m = small_map(Family::Structured, 1);
        let mut buf = Vec::new();
        render_bev_png(&m, &mut buf, 0.2).expect("renders");
        let decoder = png::Decoder::new(std::io::Cursor::new(buf));
        let reader = decoder.read_info().expect("valid PNG");
        let info = reader.info();
        let g = &m.truth.terrain.grid;
        assert_eq!(info.width as usize, (g.cols as f32 * g.cell_m / 0.2).ceil() as usize);
        assert!(matches!(render_bev_png(&m, Vec::new(), 0.0), Err(SynthError::InvalidParam { .. })));
    }

    #[test]
    fn truth_serialises_and_reads_back() {
        let m = small_map(Family::Upland, 1);
        let json = serde_json::to_string(&m.truth).expect("serialises");
        let back: Truth = serde_json::from_str(&json).expect("parses");
        assert_eq!(back.trees.len(), m.truth.trees.len());
        assert_eq!(back.point_counts, m.truth.point_counts);
        assert!(json.contains("\"family\":\"upland\""));
    }
}
