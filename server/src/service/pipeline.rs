//! The one place the service meets `orchard-core`'s processing: a job's
//! stored input becomes a [`RunInput`], [`run`] calls
//! [`orchard_core::pipeline::process`] and turns its output into records for
//! the tables and files in the result folder, and [`graph_forms`] turns a
//! stored graph into what the API sends and a [`Router`] for route queries.
//! Runs on a worker's own thread; `progress` is called at every stage
//! boundary and inside the ground and detection stages (every few cloth
//! iterations, every batch of tiles), and returning `false` stops the run at
//! that call.
//!
//! Coordinates: the API and the tables are in the map frame (the cloud's
//! origin added), as the pipeline's files are; route poses too.

use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use axum::body::Bytes;
use orchard_core::detect::{ChmParams, OdnDetector, TreeDetector};
use orchard_core::graph::NavGraph;
use orchard_core::io::ReadOptions;
use orchard_core::pipeline::{process, PipelineError, ProcessOutput, ProcessParams, Stage};
use orchard_core::route::{Router, SearchBuffers};
use serde::{Deserialize, Serialize};
use sha2::{Digest as _, Sha256};

use super::config::Config;
use super::db::jobs::JobRow;
use super::db::maps::MapRow;
use super::db::results::{Record, TreeRecord};

/// Checks re-processing parameters (a [`ProcessParams`] in JSON) before a job is queued.
///
/// # Errors
/// A message naming what does not fit.
pub fn validate_params(value: &serde_json::Value) -> Result<(), String> {
    serde_json::from_value::<ProcessParams>(value.clone()).map(|_| ()).map_err(|e| format!("params: {e}"))
}

/// A tree given by a user instead of detected (map frame).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserTree {
    /// Crown centre x, metres, map frame.
    pub x: f64,
    /// Crown centre y, metres, map frame.
    pub y: f64,
    /// Crown diameter, metres. Default: 2.
    #[serde(default = "default_crown")]
    pub crown_diameter: f32,
}

fn default_crown() -> f32 {
    2.0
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
        if !(0.2..=50.0).contains(&self.crown_diameter) {
            return Err(format!("crown_diameter {} is outside 0.2 to 50 m", self.crown_diameter));
        }
        Ok(())
    }
}

/// Everything a run needs.
#[derive(Debug)]
pub struct RunInput {
    /// The uploaded cloud.
    pub cloud_path: PathBuf,
    /// Its display name, for errors.
    pub name: String,
    /// Parameters (user trees folded in).
    pub params: ProcessParams,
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
        let mut params: ProcessParams = serde_json::from_str(&job.params).map_err(|e| format!("params: {e}"))?;
        if let Some(trees) = &job.trees {
            let trees: Vec<UserTree> = serde_json::from_str(trees).map_err(|e| format!("trees: {e}"))?;
            params.user_trees = Some(
                trees
                    .iter()
                    .map(|t| orchard_core::pipeline::UserTree { xy: [t.x, t.y], crown_diameter_m: t.crown_diameter })
                    .collect(),
            );
        }
        Ok(Self {
            cloud_path: config.data_dir.join(&map.blob_path),
            name: map.name.clone(),
            params,
            out_dir,
            max_points: config.max_points,
        })
    }
}

/// What a run produced.
#[derive(Debug)]
pub struct RunOutput {
    /// Trees, map frame.
    pub trees: Vec<TreeRecord>,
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
    /// Report, JSON (the pipeline's report plus the row map's corridors).
    pub report: String,
    /// `[{stage, seconds}]`, JSON.
    pub timings_json: String,
    /// The same timings: (stage, seconds).
    pub timings: Vec<(String, f64)>,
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
pub type Progress<'a> = dyn Fn(&str, f64, String) -> bool + Sync + 'a;

fn timings_json(timings: &[(String, f64)]) -> String {
    let list: Vec<_> = timings.iter().map(|(s, t)| serde_json::json!({ "stage": s, "seconds": t })).collect();
    serde_json::Value::Array(list).to_string()
}

/// Share of the whole run before the pipeline's stages (reading) and after them (writing).
const READ_SHARE: f64 = 0.1;
const WRITE_SHARE: f64 = 0.1;

/// Runs the processing of one job: read, the five stages, write.
///
/// # Errors
/// [`RunError::Cancelled`] when `progress` said stop, [`RunError::Failed`] otherwise.
pub fn run(input: &RunInput, progress: &Progress<'_>) -> Result<RunOutput, RunError> {
    let failed = |e: &dyn std::fmt::Display| RunError::Failed(e.to_string().replace(&input.cloud_path.display().to_string(), &input.name));
    let started = Instant::now();
    if !progress("read", 0.0, "[]".to_owned()) {
        return Err(RunError::Cancelled);
    }
    let loaded = orchard_core::io::read_file(&input.cloud_path, &ReadOptions { max_points: input.max_points })
        .map_err(|e| failed(&e))?;
    let cloud = loaded.cloud;
    let mut timings = vec![("read".to_owned(), started.elapsed().as_secs_f64())];
    let done_so_far = Mutex::new(timings.clone());
    let stage_progress = |stage: Stage, fraction: f32| {
        let index = Stage::ALL.iter().position(|s| *s == stage).unwrap_or(0);
        #[expect(clippy::cast_precision_loss, reason = "five stages")]
        let overall = READ_SHARE + (1.0 - READ_SHARE - WRITE_SHARE) * (index as f64 + f64::from(fraction)) / Stage::ALL.len() as f64;
        let t = done_so_far.lock().map(|t| timings_json(&t)).unwrap_or_default();
        progress(stage.name(), overall, t)
    };
    let out = match process(&cloud, &input.params, shared_detector(), &stage_progress) {
        Ok(out) => out,
        Err(PipelineError::Cancelled { .. }) => return Err(RunError::Cancelled),
        Err(e) => return Err(failed(&e)),
    };
    timings.extend(out.timings.iter().map(|(s, t)| (s.name().to_owned(), *t)));
    if !progress("write", 1.0 - WRITE_SHARE, timings_json(&timings)) {
        return Err(RunError::Cancelled);
    }
    let t = Instant::now();
    out.write_dir(&cloud, &input.out_dir).map_err(|e| failed(&e))?;
    let output = records(&out, &cloud, input, timings_json(&timings))?;
    timings.push(("write".to_owned(), t.elapsed().as_secs_f64()));
    Ok(RunOutput { timings_json: timings_json(&timings), timings, ..output })
}

/// The detector every job of this process uses: the shipped 3D-ODN weights,
/// parsed on first use (about 3.6 MB) and then shared by the worker threads.
/// Detection takes `&self` and the network keeps no state between calls, so
/// jobs on two workers may run it at the same time. Falls back to the
/// canopy-height baseline as [`orchard_core::detect::default_detector`] does
/// (its name in the job's report says so).
pub fn shared_detector() -> &'static (dyn TreeDetector + Send + Sync) {
    static DETECTOR: OnceLock<Box<dyn TreeDetector + Send + Sync>> = OnceLock::new();
    DETECTOR
        .get_or_init(|| match OdnDetector::shipped() {
            Ok(d) => Box::new(d),
            Err(err) => {
                tracing::error!(cause = %err, "the shipped detector weights do not load; using the canopy-height baseline");
                Box::new(ChmParams::default())
            }
        })
        .as_ref()
}

/// The records and documents of a finished run, map frame.
fn records(out: &ProcessOutput, cloud: &orchard_core::PointCloud, input: &RunInput, timings: String) -> Result<RunOutput, RunError> {
    let o = cloud.origin();
    let m3 = |p: [f32; 3]| [f64::from(p[0]) + o[0], f64::from(p[1]) + o[1], f64::from(p[2]) + o[2]];
    let m2 = |p: [f32; 2]| [f64::from(p[0]) + o[0], f64::from(p[1]) + o[1]];
    let row_of: std::collections::HashMap<u32, u32> =
        out.rows.rows.iter().flat_map(|r| r.tree_ids.iter().map(move |&t| (t, r.id))).collect();
    let trees = out
        .trees
        .iter()
        .map(|t| TreeRecord {
            id: t.id,
            centre: m3(t.centre),
            min: m3(t.min),
            max: m3(t.max),
            score: t.score,
            height: t.height,
            crown_diameter: t.crown_diameter,
            row_id: row_of.get(&t.id).copied(),
        })
        .collect();
    let rows = out
        .rows
        .rows
        .iter()
        .map(|r| Record {
            id: i64::from(r.id),
            a: 0.0,
            b: 0.0,
            data: serde_json::json!({
                "id": r.id,
                "polyline": r.polyline.iter().map(|&p| m2(p)).collect::<Vec<_>>(),
                "tree_ids": r.tree_ids,
                "mean_crown_m": r.mean_crown_m,
            })
            .to_string(),
        })
        .collect();
    let g = &out.graph;
    let nodes = g
        .nodes
        .iter()
        .map(|n| {
            let [x, y, _] = g.to_map(n.pose);
            Record { id: i64::from(n.id), a: x, b: y, data: serde_json::to_string(n).unwrap_or_default() }
        })
        .collect();
    let edges = g
        .edges
        .iter()
        .map(|e| Record {
            id: i64::from(e.id),
            a: f64::from(e.from),
            b: f64::from(e.to),
            data: serde_json::to_string(e).unwrap_or_default(),
        })
        .collect();
    let graph_json = serde_json::to_string(g).map_err(|e| RunError::Failed(format!("graph: {e}")))?;
    let corridors: Vec<_> = out
        .rows
        .corridors
        .iter()
        .map(|c| {
            serde_json::json!({
                "id": c.id, "left_row": c.left_row, "right_row": c.right_row, "width_m": c.width_m,
                "centreline": c.centreline.iter().map(|&p| m2(p)).collect::<Vec<_>>(),
            })
        })
        .collect();
    let mut report = out.report_json(cloud);
    report["row_map"] = serde_json::json!({
        "direction": out.rows.direction, "spacing_m": out.rows.spacing_m, "corridors": corridors,
    });
    let mut hash = Sha256::new();
    hash.update(graph_json.as_bytes());
    hash.update(input.out_dir.display().to_string().as_bytes());
    hash.update(serde_json::to_vec(&out.trees_json(o)).unwrap_or_default());
    Ok(RunOutput {
        trees,
        rows,
        nodes,
        edges,
        graph_json,
        etag: hex::encode(&hash.finalize()[..12]),
        detector: out.detector.clone(),
        report: report.to_string(),
        timings_json: timings,
        timings: Vec::new(),
    })
}

/// A stored graph in the forms the API sends, and its router.
#[derive(Debug)]
pub struct GraphForms {
    /// Full JSON (the `NavGraph`, local frame with its `origin`).
    pub json: Bytes,
    /// Compact JSON: nodes and edges as arrays, centimetres.
    pub compact: Bytes,
    /// Nav2 Route Server GeoJSON, map frame.
    pub geojson: Bytes,
    /// Route planner over the graph.
    pub router: Router,
    buffers: Mutex<Vec<SearchBuffers>>,
}

impl GraphForms {
    /// Runs `f` with a search buffer taken from a small pool.
    pub fn with_buffers<T>(&self, f: impl FnOnce(&Router, &mut SearchBuffers) -> T) -> T {
        let taken = self.buffers.lock().ok().and_then(|mut pool| pool.pop());
        let mut buf = taken.unwrap_or_else(|| self.router.buffers());
        let result = f(&self.router, &mut buf);
        if let Ok(mut pool) = self.buffers.lock()
            && pool.len() < 64
        {
            pool.push(buf);
        }
        result
    }
}

/// Builds the sent forms and the router of a stored graph.
///
/// # Errors
/// When the stored JSON does not parse.
pub fn graph_forms(json: &str) -> Result<GraphForms, String> {
    let graph: NavGraph = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let geojson = serde_json::to_vec(&graph.to_geojson()).map_err(|e| e.to_string())?;
    let compact = serde_json::to_vec(&compact(&graph)).map_err(|e| e.to_string())?;
    Ok(GraphForms {
        json: Bytes::from(json.to_owned()),
        compact: Bytes::from(compact),
        geojson: Bytes::from(geojson),
        router: Router::new(graph),
        buffers: Mutex::new(Vec::new()),
    })
}

/// The compact graph: local-frame centimetres and centiradians as integers,
/// kinds and classes as indices into name lists, edge geometry left out.
fn compact(g: &NavGraph) -> serde_json::Value {
    use orchard_core::graph::{EdgeClass, NodeKind};
    #[expect(clippy::cast_possible_truncation, reason = "centimetres of a map fit in i64")]
    let cm = |v: f32| (f64::from(v) * 100.0).round() as i64;
    let kind = |k: NodeKind| match k {
        NodeKind::Access => 0,
        NodeKind::CorridorEnd => 1,
        NodeKind::TurnAround => 2,
    };
    let class = |c: EdgeClass| match c {
        EdgeClass::Aisle => 0,
        EdgeClass::Headland => 1,
        EdgeClass::Turn => 2,
    };
    let nodes: Vec<_> = g
        .nodes
        .iter()
        .map(|n| serde_json::json!([cm(n.pose.x), cm(n.pose.y), cm(n.pose.heading), kind(n.kind), n.tree_id]))
        .collect();
    let edges: Vec<_> =
        g.edges.iter().map(|e| serde_json::json!([e.from, e.to, cm(e.cost_s) , class(e.class)])).collect();
    serde_json::json!({
        "format": "orchard-compact-graph/1",
        "origin": g.origin,
        "units": { "position": "cm", "heading": "centiradian", "cost": "centisecond" },
        "node_fields": ["x", "y", "heading", "kind", "tree_id"],
        "node_kinds": ["access", "corridor_end", "turn_around"],
        "edge_fields": ["from", "to", "cost", "class"],
        "edge_classes": ["aisle", "headland", "turn"],
        "nodes": nodes,
        "edges": edges,
    })
}
