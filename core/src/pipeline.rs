//! The whole pipeline on one map: ground, detection, semantics, rows, graph.
//!
//! This is the contract the command line (`orchard process`) and the
//! service code against: [`process`] takes a cloud, [`ProcessParams`]
//! (serde, defaults are the product's), a [`TreeDetector`] and a progress
//! callback, and returns a [`ProcessOutput`] or a [`PipelineError`] naming
//! the stage that failed. [`ProcessOutput::write_dir`] writes the product
//! files.
//!
//! # Algorithm
//! 1. [`Stage::Ground`]: the Cloth Simulation Filter.
//! 2. [`Stage::Detect`]: the detector's bird's-eye boxes, lifted to 3D with
//!    [`crate::detect::lift_to_3d`] (or the user's tree positions).
//! 3. [`Stage::Semantic`]: per-point classes and the traversability grid.
//! 4. [`Stage::Rows`]: the iterative Hough row finder (or the user's row lines).
//! 5. [`Stage::Graph`]: the navigation graph for the vehicle profile.
//!
//! # Frames
//! Every in-memory result is in the cloud's local frame (`f32`, relative to
//! [`PointCloud::origin`]). Every file [`ProcessOutput::write_dir`] writes is
//! in the map frame: the origin is added (in `f64`) to trees, grid origin
//! and graph coordinates. User input ([`ProcessParams::user_trees`],
//! [`ProcessParams::user_row_lines`]) is in the map frame too.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;
use thiserror::Error;

use crate::cloud::PointCloud;
use crate::detect::{self, DetectError, Tree, TreeDetector};
use crate::graph::{self, GraphError, GraphParams, NavGraph};
use crate::ground::{classify_ground_with_progress, CsfParams, GroundError, GroundResult};
use crate::io::{write_file, WriteError};
use crate::rows::{self, RowError, RowMap, RowParams, RowTree};
use crate::semantic::{self, Occupancy, SemanticError, SemanticParams};

/// A stage of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Ground filter.
    Ground,
    /// Tree detection.
    Detect,
    /// Point classes and the traversability grid.
    Semantic,
    /// Rows, corridors, headlands.
    Rows,
    /// Navigation graph.
    Graph,
}

impl Stage {
    /// Every stage, in pipeline order.
    pub const ALL: [Self; 5] = [Self::Ground, Self::Detect, Self::Semantic, Self::Rows, Self::Graph];

    /// The stage's name, as in `report.json` and the serde form.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Ground => "ground",
            Self::Detect => "detect",
            Self::Semantic => "semantic",
            Self::Rows => "rows",
            Self::Graph => "graph",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A user-supplied tree (map frame), for orchards the detector or the row
/// finder cannot handle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UserTree {
    /// Map-frame x, y.
    pub xy: [f64; 2],
    /// Crown diameter, metres. Default: 2 m.
    #[serde(default = "default_user_crown")]
    pub crown_diameter_m: f32,
}

fn default_user_crown() -> f32 {
    2.0
}

/// Everything the pipeline can be told. `Default` is the product's defaults.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ProcessParams {
    /// Ground filter.
    pub csf: CsfParams,
    /// Point classes and the traversability grid.
    pub semantic: SemanticParams,
    /// Row finding.
    pub rows: RowParams,
    /// Navigation graph and vehicle profile.
    pub graph: GraphParams,
    /// Tree positions to use instead of detection (map frame). Their 3D
    /// boxes are a crown-sized square lifted from the points, as detections are.
    pub user_trees: Option<Vec<UserTree>>,
    /// Row lines to use instead of the Hough row finder (map frame polylines).
    pub user_row_lines: Option<Vec<Vec<[f64; 2]>>>,
}

/// Why the pipeline stopped.
#[derive(Debug, Error)]
pub enum PipelineError {
    /// The progress callback asked to stop.
    #[error("cancelled during the {stage} stage")]
    Cancelled {
        /// The stage running when it was cancelled.
        stage: Stage,
    },
    /// The ground filter failed.
    #[error("ground: {0}")]
    Ground(#[from] GroundError),
    /// The detector failed.
    #[error("detect: {0}")]
    Detect(#[from] DetectError),
    /// No tree was found (nor supplied): there is nothing to build rows on.
    #[error("detect: no trees found in the map")]
    NoTrees,
    /// The semantic stage failed.
    #[error("semantic: {0}")]
    Semantic(#[from] SemanticError),
    /// Rows could not be found.
    #[error("rows: {0}")]
    Rows(#[from] RowError),
    /// The graph could not be built.
    #[error("graph: {0}")]
    Graph(#[from] GraphError),
}

impl PipelineError {
    /// The stage the error belongs to.
    #[must_use]
    pub fn stage(&self) -> Stage {
        match self {
            Self::Cancelled { stage } => *stage,
            Self::Ground(_) => Stage::Ground,
            Self::Detect(_) | Self::NoTrees => Stage::Detect,
            Self::Semantic(_) => Stage::Semantic,
            Self::Rows(_) => Stage::Rows,
            Self::Graph(_) => Stage::Graph,
        }
    }
}

/// Why the output could not be written.
#[derive(Debug, Error)]
pub enum WriteDirError {
    /// A file or folder could not be written.
    #[error("{file}: {source}")]
    Io {
        /// File name.
        file: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The classified cloud could not be written.
    #[error(transparent)]
    Cloud(#[from] WriteError),
    /// The occupancy map could not be written.
    #[error(transparent)]
    Occupancy(#[from] SemanticError),
    /// The classes do not cover the cloud given.
    #[error("{classes} classes for a cloud of {points} points")]
    Mismatch {
        /// Classes in the output.
        classes: usize,
        /// Points in the cloud.
        points: usize,
    },
}

/// Everything the pipeline produced, in the cloud's local frame.
#[derive(Debug, Clone)]
pub struct ProcessOutput {
    /// The ground stage's result.
    pub ground: GroundResult,
    /// Trees with 3D boxes (ids from 1 in descending score).
    pub trees: Vec<Tree>,
    /// One ASPRS class per input point, in input order: 2 ground, 5 tree, 1 other.
    pub classes: Vec<u8>,
    /// The traversability grid.
    pub occupancy: Occupancy,
    /// Rows, corridors, headlands.
    pub rows: RowMap,
    /// The navigation graph.
    pub graph: NavGraph,
    /// Seconds per stage, in order.
    pub timings: Vec<(Stage, f64)>,
    /// The detector's name (`"user"` for user-supplied trees).
    pub detector: String,
}

/// The files [`ProcessOutput::write_dir`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WrittenFiles {
    /// Every file, in writing order.
    pub files: Vec<PathBuf>,
}

/// Runs the pipeline on `cloud`.
///
/// `progress(stage, fraction)` is called at the start (0) and end (1) of
/// every stage, and in between during the two long ones: after every cloth
/// iteration of the ground filter and after every batch of tiles of the detector (if it
/// reports, see [`TreeDetector::detect_with_progress`]). Fractions never
/// decrease within a stage. Returning false cancels with
/// [`PipelineError::Cancelled`] at that call, inside a stage too.
///
/// # Errors
/// The first failing stage's error, or [`PipelineError::Cancelled`].
pub fn process(
    cloud: &PointCloud,
    params: &ProcessParams,
    detector: &dyn TreeDetector,
    progress: &(dyn Fn(Stage, f32) -> bool + Sync),
) -> Result<ProcessOutput, PipelineError> {
    let mut timings = Vec::with_capacity(5);
    let run = |stage: Stage| -> Result<Instant, PipelineError> {
        if progress(stage, 0.0) { Ok(Instant::now()) } else { Err(PipelineError::Cancelled { stage }) }
    };
    let done = |stage: Stage, t: Instant, timings: &mut Vec<(Stage, f64)>| -> Result<(), PipelineError> {
        timings.push((stage, t.elapsed().as_secs_f64()));
        if progress(stage, 1.0) { Ok(()) } else { Err(PipelineError::Cancelled { stage }) }
    };
    let t = run(Stage::Ground)?;
    let ground = classify_ground_with_progress(cloud, &params.csf, &|f| progress(Stage::Ground, f)).map_err(|e| match e {
        GroundError::Cancelled { .. } => PipelineError::Cancelled { stage: Stage::Ground },
        other => PipelineError::Ground(other),
    })?;
    done(Stage::Ground, t, &mut timings)?;

    let t = run(Stage::Detect)?;
    let (trees, detector_name) = match &params.user_trees {
        Some(user) => (user_trees(cloud, &ground, user), "user".to_owned()),
        None => {
            let dets = detector.detect_with_progress(cloud, &ground.terrain, &|f| progress(Stage::Detect, f)).map_err(|e| match e {
                DetectError::Cancelled => PipelineError::Cancelled { stage: Stage::Detect },
                other => PipelineError::Detect(other),
            })?;
            (detect::lift_to_3d(cloud, &ground.terrain, &dets), detector.name().to_owned())
        }
    };
    if trees.is_empty() {
        return Err(PipelineError::NoTrees);
    }
    done(Stage::Detect, t, &mut timings)?;

    let t = run(Stage::Semantic)?;
    let classes = semantic::classify_points(cloud, &ground, &trees, &params.semantic)?;
    let occupancy = semantic::occupancy(cloud, &ground, &params.semantic)?;
    done(Stage::Semantic, t, &mut timings)?;

    let t = run(Stage::Rows)?;
    let row_trees: Vec<RowTree> = trees.iter().map(|t| RowTree { id: t.id, xy: [t.centre[0], t.centre[1]], crown_diameter_m: t.crown_diameter }).collect();
    let rows = match &params.user_row_lines {
        Some(lines) => {
            let local: Vec<Vec<[f32; 2]>> = lines.iter().map(|l| l.iter().map(|&p| to_local(cloud, p)).collect()).collect();
            rows::rows_from_lines(&row_trees, &local, Some(&occupancy), &params.rows)?
        }
        None => rows::find_rows(&row_trees, Some(&occupancy), &params.rows)?,
    };
    done(Stage::Rows, t, &mut timings)?;

    let t = run(Stage::Graph)?;
    let graph = graph::build(&rows, &row_trees, Some(&occupancy), cloud.origin(), &params.graph)?;
    done(Stage::Graph, t, &mut timings)?;
    Ok(ProcessOutput { ground, trees, classes, occupancy, rows, graph, timings, detector: detector_name })
}

#[expect(clippy::cast_possible_truncation, reason = "local coordinates are f32 by design")]
fn to_local(cloud: &PointCloud, p: [f64; 2]) -> [f32; 2] {
    let o = cloud.origin();
    [(p[0] - o[0]) as f32, (p[1] - o[1]) as f32]
}

/// User trees as detections of their crown size, lifted like the detector's.
fn user_trees(cloud: &PointCloud, ground: &GroundResult, user: &[UserTree]) -> Vec<Tree> {
    let dets: Vec<detect::Detection> = user
        .iter()
        .map(|u| {
            let [x, y] = to_local(cloud, u.xy);
            detect::Detection { bev: detect::BevBox::around(x, y, u.crown_diameter_m.max(0.2)), score: 1.0 }
        })
        .collect();
    detect::lift_to_3d(cloud, &ground.terrain, &dets)
}

fn io_err(path: &Path, source: std::io::Error) -> WriteDirError {
    WriteDirError::Io { file: path.display().to_string(), source }
}

fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), WriteDirError> {
    let text = serde_json::to_vec_pretty(value).map_err(|e| io_err(path, e.into()))?;
    semantic::write_atomic(path, &text).map_err(WriteDirError::from)
}

impl ProcessOutput {
    /// Writes the product files into `dir` (created if missing), each to a
    /// temporary name and then renamed: `classified.las`, `occupancy.pgm` +
    /// `occupancy.yaml`, `trees.json`, `graph.geojson`, `report.json`. All
    /// coordinates are in the map frame (`cloud`'s origin added).
    ///
    /// # Errors
    /// [`WriteDirError`] naming the file.
    pub fn write_dir(&self, cloud: &PointCloud, dir: &Path) -> Result<WrittenFiles, WriteDirError> {
        if self.classes.len() != cloud.len() {
            return Err(WriteDirError::Mismatch { classes: self.classes.len(), points: cloud.len() });
        }
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let mut files = Vec::new();
        let las = dir.join("classified.las");
        let tmp = dir.join("classified.tmp.las");
        let mut classified = cloud.clone();
        classified.set_classification(self.classes.clone()).map_err(|_| WriteDirError::Mismatch { classes: self.classes.len(), points: cloud.len() })?;
        write_file(&classified, &tmp)?;
        drop(classified);
        std::fs::rename(&tmp, &las).map_err(|e| io_err(&las, e))?;
        files.push(las);
        let (pgm, yaml) = (dir.join("occupancy.pgm"), dir.join("occupancy.yaml"));
        self.occupancy.write_ros_map(&pgm, &yaml, cloud.origin())?;
        files.extend([pgm, yaml]);
        let trees = dir.join("trees.json");
        write_json(&trees, &self.trees_json(cloud.origin()))?;
        files.push(trees);
        let graph = dir.join("graph.geojson");
        write_json(&graph, &self.graph.to_geojson())?;
        files.push(graph);
        let report = dir.join("report.json");
        write_json(&report, &self.report_json(cloud))?;
        files.push(report);
        Ok(WrittenFiles { files })
    }

    /// `trees.json`: frame, origin and every tree (map frame).
    #[must_use]
    pub fn trees_json(&self, origin: [f64; 3]) -> serde_json::Value {
        let m = |p: [f32; 3]| [f64::from(p[0]) + origin[0], f64::from(p[1]) + origin[1], f64::from(p[2]) + origin[2]];
        let row_of: std::collections::HashMap<u32, u32> = self.rows.rows.iter().flat_map(|r| r.tree_ids.iter().map(move |&t| (t, r.id))).collect();
        let trees: Vec<_> = self
            .trees
            .iter()
            .map(|t| {
                json!({
                    "id": t.id,
                    "centre": m(t.centre),
                    "box": { "min": m(t.min), "max": m(t.max) },
                    "score": t.score,
                    "height": t.height,
                    "crown_diameter": t.crown_diameter,
                    "row_id": row_of.get(&t.id),
                })
            })
            .collect();
        json!({ "frame": "map", "origin": origin, "detector": self.detector, "trees": trees })
    }

    /// `report.json`: counts and per-stage timings.
    #[must_use]
    pub fn report_json(&self, cloud: &PointCloud) -> serde_json::Value {
        let count = |c: u8| self.classes.iter().filter(|&&k| k == c).count();
        let (free, occupied, unknown) = self.occupancy.counts();
        let timings: serde_json::Map<String, serde_json::Value> = self.timings.iter().map(|(s, t)| (s.name().to_owned(), json!(t))).collect();
        json!({
            "points": cloud.len(),
            "origin": cloud.origin(),
            "frame": "map",
            "detector": self.detector,
            "classes": { "ground": count(semantic::CLASS_GROUND), "tree": count(semantic::CLASS_TREE), "other": count(semantic::CLASS_OTHER) },
            "trees": self.trees.len(),
            "rows": self.rows.rows.len(),
            "row_spacing_m": self.rows.spacing_m,
            "corridors": self.rows.corridors.len(),
            "occupancy": { "resolution_m": self.occupancy.resolution(), "width": self.occupancy.width(), "height": self.occupancy.height(), "free": free, "occupied": occupied, "unknown": unknown },
            "graph": { "vehicle": self.graph.vehicle, "nodes": self.graph.nodes.len(), "edges": self.graph.edges.len() },
            "timings_s": timings,
            "total_s": self.timings.iter().map(|(_, t)| t).sum::<f64>(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_names_match_serde() {
        for s in Stage::ALL {
            assert_eq!(serde_json::to_string(&s).ok(), Some(format!("\"{}\"", s.name())));
        }
    }

    #[test]
    fn default_params_round_trip_through_json() {
        let p = ProcessParams::default();
        let text = serde_json::to_string(&p).expect("serialises");
        let back: ProcessParams = serde_json::from_str(&text).expect("parses");
        assert_eq!(back, p);
        let partial: ProcessParams = serde_json::from_str(r#"{"graph":{"vehicle":{"kind":"ackermann"}}}"#).expect("parses");
        assert_eq!(partial.graph.vehicle.kind, graph::VehicleKind::Ackermann);
        assert_eq!(partial.csf, CsfParams::default());
    }

    #[test]
    fn cancelling_stops_at_the_first_stage() {
        let mut c = PointCloud::with_capacity(4, false);
        c.push([0.0, 0.0, 0.0], 0.0);
        let err = process(&c, &ProcessParams::default(), &detect::ChmParams::default(), &|_, _| false).unwrap_err();
        assert!(matches!(err, PipelineError::Cancelled { stage: Stage::Ground }), "{err}");
    }
}
