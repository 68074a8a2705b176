//! The one place the service meets `orchard-core`'s processing: a job's
//! stored input becomes a [`RunInput`], [`run`] turns it into a
//! [`RunOutput`] (records for the tables, files in the result folder), and
//! [`graph_forms`] turns a stored graph into what the API sends. Runs on a
//! worker's own thread; `progress` returning `false` stops at the next
//! checkpoint.

use std::path::PathBuf;
use std::time::Instant;

use axum::body::Bytes;
use orchard_core::detect::{self, BevBox, Detection, DetectError, TreeDetector};
use orchard_core::ground::{CsfParams, TerrainModel};
use orchard_core::io::{LasWriteOptions, ReadOptions};
use orchard_core::PointCloud;
use serde::{Deserialize, Serialize};
use sha2::{Digest as _, Sha256};

use super::config::Config;
use super::db::jobs::JobRow;
use super::db::maps::MapRow;
use super::db::results::Record;

/// Parameters a job may carry; every field has a default.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Cloth Simulation Filter parameters.
    pub csf: CsfParams,
}

/// Checks re-processing parameters before a job is queued.
///
/// # Errors
/// A message naming what does not fit.
pub fn validate_params(value: &serde_json::Value) -> Result<(), String> {
    serde_json::from_value::<Params>(value.clone()).map(|_| ()).map_err(|e| format!("params: {e}"))
}

/// A tree given by a user instead of detected.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserTree {
    /// Crown centre, metres, in the map's local frame.
    pub x: f32,
    /// Crown centre, metres.
    pub y: f32,
    /// Crown diameter, metres.
    pub crown_diameter: f32,
    /// Confidence, default 1.
    #[serde(default = "one")]
    pub score: f32,
}

fn one() -> f32 {
    1.0
}

impl UserTree {
    /// Rejects non-finite coordinates and implausible diameters.
    ///
    /// # Errors
    /// What is wrong.
    pub fn check(&self) -> Result<(), String> {
        if !(self.x.is_finite() && self.y.is_finite()) {
            return Err("x and y must be finite numbers".to_owned());
        }
        if !(0.1..=50.0).contains(&self.crown_diameter) {
            return Err(format!("crown_diameter {} is outside 0.1 to 50 m", self.crown_diameter));
        }
        if !(0.0..=1.0).contains(&self.score) {
            return Err(format!("score {} is outside 0 to 1", self.score));
        }
        Ok(())
    }
}

/// A detector that returns the user's trees.
#[derive(Debug)]
struct UserTrees(Vec<Detection>);

impl TreeDetector for UserTrees {
    fn name(&self) -> &'static str {
        "user"
    }
    fn detect(&self, _: &PointCloud, _: &TerrainModel) -> Result<Vec<Detection>, DetectError> {
        Ok(self.0.clone())
    }
}

/// Everything a run needs.
#[derive(Debug)]
pub struct RunInput {
    /// The uploaded cloud.
    pub cloud_path: PathBuf,
    /// Its display name, for errors.
    pub name: String,
    /// Parameters.
    pub params: Params,
    /// Trees replacing detection.
    pub trees: Option<Vec<UserTree>>,
    /// Where result files go (a temporary folder, renamed on success).
    pub out_dir: PathBuf,
    /// Reader limit.
    pub max_points: u64,
}

impl RunInput {
    /// Builds the input of a stored job.
    ///
    /// # Errors
    /// A message when its stored parameters or trees no longer parse.
    pub fn from_job(job: &JobRow, map: &MapRow, config: &Config, out_dir: PathBuf) -> Result<Self, String> {
        let params: Params = serde_json::from_str(&job.params).map_err(|e| format!("params: {e}"))?;
        let trees = job.trees.as_deref().map(serde_json::from_str).transpose().map_err(|e| format!("trees: {e}"))?;
        Ok(Self {
            cloud_path: config.data_dir.join(&map.blob_path),
            name: map.name.clone(),
            params,
            trees,
            out_dir,
            max_points: config.max_points,
        })
    }
}

/// What a run produced.
#[derive(Debug)]
pub struct RunOutput {
    /// Trees.
    pub trees: Vec<detect::Tree>,
    /// Rows (id, JSON).
    pub rows: Vec<Record>,
    /// Graph nodes (id, x, y, JSON).
    pub nodes: Vec<Record>,
    /// Graph edges (id, from, to, JSON).
    pub edges: Vec<Record>,
    /// The whole graph, JSON.
    pub graph_json: String,
    /// Validator of this version.
    pub etag: String,
    /// Detector name.
    pub detector: String,
    /// Report, JSON.
    pub report: String,
    /// `[{stage, seconds}]`, JSON.
    pub timings_json: String,
}

/// Why a run ended without output.
#[derive(Debug)]
pub enum RunError {
    /// `progress` asked to stop.
    Cancelled,
    /// The input or a stage failed; the message is for the user.
    Failed(String),
}

/// Reports progress: stage name, overall fraction 0..1, timings so far
/// (JSON); returns `false` to stop.
pub type Progress<'a> = dyn Fn(&str, f64, String) -> bool + 'a;

struct Clock<'a> {
    progress: &'a Progress<'a>,
    timings: Vec<(String, f64)>,
    started: Instant,
    stages: usize,
    done: usize,
}

impl Clock<'_> {
    fn timings_json(&self) -> String {
        let list: Vec<_> =
            self.timings.iter().map(|(s, t)| serde_json::json!({ "stage": s, "seconds": t })).collect();
        serde_json::Value::Array(list).to_string()
    }

    /// Enters `stage`; `Err(Cancelled)` when asked to stop.
    fn enter(&mut self, stage: &str) -> Result<(), RunError> {
        #[expect(clippy::cast_precision_loss, reason = "a handful of stages")]
        let overall = self.done as f64 / self.stages as f64;
        self.started = Instant::now();
        if (self.progress)(stage, overall, self.timings_json()) { Ok(()) } else { Err(RunError::Cancelled) }
    }

    fn leave(&mut self, stage: &str) {
        self.timings.push((stage.to_owned(), self.started.elapsed().as_secs_f64()));
        self.done += 1;
    }
}

/// Runs the processing of one job.
///
/// # Errors
/// [`RunError::Cancelled`] when `progress` said stop, [`RunError::Failed`] otherwise.
pub fn run(input: &RunInput, progress: &Progress<'_>) -> Result<RunOutput, RunError> {
    let mut clock = Clock { progress, timings: Vec::new(), started: Instant::now(), stages: 4, done: 0 };
    clock.enter("read")?;
    let loaded = orchard_core::io::read_file(&input.cloud_path, &ReadOptions { max_points: input.max_points })
        .map_err(|e| RunError::Failed(e.to_string().replace(&input.cloud_path.display().to_string(), &input.name)))?;
    let mut cloud = loaded.cloud;
    clock.leave("read");

    clock.enter("ground")?;
    let ground = orchard_core::ground::classify_ground(&cloud, &input.params.csf).map_err(|e| RunError::Failed(e.to_string()))?;
    clock.leave("ground");

    clock.enter("detect")?;
    let detector: Box<dyn TreeDetector> = match &input.trees {
        Some(t) => Box::new(UserTrees(
            t.iter().map(|u| Detection { bev: BevBox::around(u.x, u.y, u.crown_diameter), score: u.score }).collect(),
        )),
        None => detect::default_detector(),
    };
    let detections = detector.detect(&cloud, &ground.terrain).map_err(|e| RunError::Failed(e.to_string()))?;
    let trees = detect::lift_to_3d(&cloud, &ground.terrain, &detections);
    clock.leave("detect");

    clock.enter("write")?;
    let classes: Vec<u8> = ground.is_ground.iter().map(|&g| if g { 2 } else { 1 }).collect();
    cloud.set_classification(classes).map_err(|e| RunError::Failed(e.to_string()))?;
    orchard_core::io::write_las(&cloud, &input.out_dir.join("classified.las"), &LasWriteOptions::default())
        .map_err(|e| RunError::Failed(e.to_string()))?;
    let trees_json = serde_json::to_string(&trees).map_err(|e| RunError::Failed(e.to_string()))?;
    std::fs::write(input.out_dir.join("trees.json"), &trees_json).map_err(|e| RunError::Failed(e.to_string()))?;
    clock.leave("write");

    let graph_json = serde_json::json!({ "nodes": [], "edges": [] }).to_string();
    let etag = hex::encode(&Sha256::digest(format!("{trees_json}\n{graph_json}\n{}", input.out_dir.display()))[..12]);
    let report = serde_json::json!({
        "points": cloud.len(),
        "format": loaded.format.to_string(),
        "dropped": loaded.stats,
        "ground_points": ground.ground_count(),
        "trees": trees.len(),
        "detector": detector.name(),
    });
    Ok(RunOutput {
        trees,
        rows: Vec::new(),
        nodes: Vec::new(),
        edges: Vec::new(),
        graph_json,
        etag,
        detector: detector.name().to_owned(),
        report: report.to_string(),
        timings_json: clock.timings_json(),
    })
}

/// A stored graph in the forms the API sends.
#[derive(Debug)]
pub struct GraphForms {
    /// Full JSON.
    pub json: Bytes,
    /// Compact JSON.
    pub compact: Bytes,
    /// GeoJSON feature collection.
    pub geojson: Bytes,
}

/// Builds the sent forms of a stored graph.
///
/// # Errors
/// When the stored JSON does not parse.
pub fn graph_forms(json: &str) -> Result<GraphForms, String> {
    let value: serde_json::Value = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let geojson = serde_json::json!({ "type": "FeatureCollection", "features": [] });
    Ok(GraphForms { json: Bytes::from(value.to_string()), compact: Bytes::from(value.to_string()), geojson: Bytes::from(geojson.to_string()) })
}
