//! Rerun recordings of a processed map: `orchard process MAP --rrd FILE` and
//! `GET /v1/maps/{id}/recording.rrd`.
//!
//! [`Layers`] gathers what a recording shows: the classified cloud, the tree
//! boxes, the navigation graph (which carries the rows and the corridors) and
//! any routes. [`encode`] turns them into the bytes of an `.rrd` file with the
//! `rerun` crate, when the binary is built with the `rerun` feature; without
//! it, [`encode`] answers [`RecordingError::NotBuilt`] and the callers say
//! [`NO_RERUN_SUPPORT`].
//!
//! # Entity paths
//! One layer per path, so each can be toggled in the viewer:
//! - `map/cloud/ground`, `map/cloud/tree`, `map/cloud/other`: the points by
//!   class, every `stride`-th point of the cloud unless the full cloud is asked
//!   for (at most [`DEFAULT_MAX_POINTS`] by default);
//! - `map/trees`: one box a tree, labelled with its id;
//! - `map/rows`: row centre lines; `map/corridors`: corridor outlines (centre
//!   line ± half the free width); `map/headlands`: the headland strip beyond
//!   each end of the block, as deep as the graph's headland paths reach;
//! - `graph/nodes` (coloured by kind), `graph/headings` (an arrow along each
//!   node's heading), `graph/edges/aisle`, `graph/edges/headland`,
//!   `graph/edges/turn` (one line strip an edge);
//! - `routes/0`, `routes/1`, …: routes asked for on the command line;
//! - `map/info`: a text document with the frame, the origin and the counts.
//!
//! # Frame
//! Everything is in the graph's local frame: the map frame less
//! [`NavGraph::origin`] (written in `map/info`), so `f32` positions keep
//! millimetres even for UTM maps. Flat layers (rows, corridors, the graph)
//! are drawn just above the ground, looked up in a coarse grid of the
//! ground points' heights.

use std::path::Path;

use orchard_core::graph::NavGraph;
use orchard_core::route::Route;
use orchard_core::PointCloud;

#[cfg(feature = "rerun")]
mod rrd;
#[cfg(feature = "rerun")]
pub use rrd::contents;

/// What a build without the `rerun` feature answers.
pub const NO_RERUN_SUPPORT: &str = "this build has no Rerun support; build with --features rerun";

/// Whether this build can write recordings (the `rerun` feature).
pub const ENABLED: bool = cfg!(feature = "rerun");

/// Most cloud points a recording holds unless the full cloud is asked for:
/// a size a laptop's viewer opens in seconds.
pub const DEFAULT_MAX_POINTS: usize = 500_000;

/// A tree's box, local frame (the graph's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TreeBox {
    /// The tree's id.
    pub id: u32,
    /// Smallest corner.
    pub min: [f32; 3],
    /// Largest corner.
    pub max: [f32; 3],
}

/// Everything one recording shows.
#[derive(Debug, Clone, Copy)]
pub struct Layers<'a> {
    /// The cloud (its own origin; shifted into the graph's frame when logged).
    pub cloud: &'a PointCloud,
    /// One ASPRS class per point (2 ground, 5 tree, anything else other);
    /// empty when unknown (every point is then "other").
    pub classes: &'a [u8],
    /// Tree boxes, in the graph's local frame.
    pub trees: &'a [TreeBox],
    /// The navigation graph, with its rows and corridor lanes.
    pub graph: &'a NavGraph,
    /// Routes to draw, in the graph's local frame.
    pub routes: &'a [Route],
}

/// How a recording is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// Most cloud points to log (`usize::MAX` for the full cloud).
    /// Default: [`DEFAULT_MAX_POINTS`].
    pub max_points: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self { max_points: DEFAULT_MAX_POINTS }
    }
}

impl Options {
    /// The full cloud when `full`, else the default cap.
    #[must_use]
    pub fn full_cloud(full: bool) -> Self {
        Self { max_points: if full { usize::MAX } else { DEFAULT_MAX_POINTS } }
    }
}

/// A finished recording.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The `.rrd` file's bytes.
    pub bytes: Vec<u8>,
    /// Cloud points logged.
    pub points: usize,
    /// Every `stride`-th point of the cloud was logged.
    pub stride: usize,
}

/// Why a recording could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// This binary was built without the `rerun` feature.
    #[error("{NO_RERUN_SUPPORT}")]
    NotBuilt,
    /// A result file the recording is built from is missing.
    #[error("this version has no {0}")]
    Missing(String),
    /// A result file could not be read or parsed.
    #[error("{file}: {reason}")]
    Input {
        /// The file.
        file: String,
        /// What went wrong.
        reason: String,
    },
    /// The Rerun SDK failed to log or encode.
    #[error("rerun: {0}")]
    Rerun(String),
}

/// Encodes `layers` as an `.rrd` recording.
///
/// # Errors
/// [`RecordingError::NotBuilt`] without the `rerun` feature;
/// [`RecordingError::Rerun`] when the SDK fails.
pub fn encode(layers: &Layers<'_>, options: &Options) -> Result<Recording, RecordingError> {
    #[cfg(feature = "rerun")]
    {
        rrd::encode(layers, options)
    }
    #[cfg(not(feature = "rerun"))]
    {
        let _ = (layers, options);
        Err(RecordingError::NotBuilt)
    }
}

/// The tree boxes of a `trees.json` document (map frame), in `graph`'s
/// local frame.
///
/// # Errors
/// [`RecordingError::Input`] when the document has no tree list or a tree
/// lacks its id or box.
pub fn trees_from_json(doc: &serde_json::Value, graph: &NavGraph) -> Result<Vec<TreeBox>, RecordingError> {
    let bad = |reason: &str| RecordingError::Input { file: "trees.json".to_owned(), reason: reason.to_owned() };
    let corner = |v: &serde_json::Value| -> Option<[f32; 3]> {
        let c: [f64; 3] = serde_json::from_value(v.clone()).ok()?;
        #[expect(clippy::cast_possible_truncation, reason = "local coordinates are f32 by design")]
        Some([(c[0] - graph.origin[0]) as f32, (c[1] - graph.origin[1]) as f32, (c[2] - graph.origin[2]) as f32])
    };
    let list = doc["trees"].as_array().ok_or_else(|| bad("no `trees` list"))?;
    list.iter()
        .map(|t| {
            let id = t["id"].as_u64().and_then(|i| u32::try_from(i).ok()).ok_or_else(|| bad("a tree without an id"))?;
            let (min, max) = corner(&t["box"]["min"]).zip(corner(&t["box"]["max"])).ok_or_else(|| bad("a tree without a box"))?;
            Ok(TreeBox { id, min, max })
        })
        .collect()
}

/// A recording of a stored version: `classified.las` and `trees.json` from
/// `result_dir`, with the version's `graph`.
///
/// # Errors
/// [`RecordingError::Missing`] for a missing file, [`RecordingError::Input`]
/// for one that does not read, and what [`encode`] returns.
pub fn encode_stored(result_dir: &Path, graph: &NavGraph, options: &Options, max_read: u64) -> Result<Recording, RecordingError> {
    if !ENABLED {
        return Err(RecordingError::NotBuilt);
    }
    let input = |file: &str, e: &dyn std::fmt::Display| RecordingError::Input { file: file.to_owned(), reason: e.to_string() };
    let trees_path = result_dir.join("trees.json");
    let text = match std::fs::read(&trees_path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(RecordingError::Missing("trees.json".to_owned())),
        Err(e) => return Err(input("trees.json", &e)),
    };
    let doc: serde_json::Value = serde_json::from_slice(&text).map_err(|e| input("trees.json", &e))?;
    let trees = trees_from_json(&doc, graph)?;
    let las = result_dir.join("classified.las");
    if !las.exists() {
        return Err(RecordingError::Missing("classified.las".to_owned()));
    }
    let cloud = orchard_core::io::read_file(&las, &orchard_core::io::ReadOptions { max_points: max_read })
        .map_err(|e| input("classified.las", &e))?
        .cloud;
    let classes = cloud.classification().unwrap_or(&[]);
    encode(&Layers { cloud: &cloud, classes, trees: &trees, graph, routes: &[] }, options)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_the_feature_encoding_says_how_to_get_it() {
        if ENABLED {
            return;
        }
        let err = encode_stored(Path::new("/nonexistent"), &empty_graph(), &Options::default(), 10).expect_err("no rerun");
        assert_eq!(err.to_string(), NO_RERUN_SUPPORT);
    }

    fn empty_graph() -> NavGraph {
        NavGraph {
            origin: [0.0; 3],
            vehicle: orchard_core::graph::VehicleProfile::default(),
            direction: [1.0, 0.0],
            nodes: Vec::new(),
            edges: Vec::new(),
            rows: Vec::new(),
            lanes: Vec::new(),
            bounds: [0.0; 4],
        }
    }

    #[test]
    fn trees_json_comes_into_the_graph_frame() {
        let mut g = empty_graph();
        g.origin = [500_000.0, 4_000_000.0, 100.0];
        let doc = serde_json::json!({ "trees": [{ "id": 3, "box": { "min": [500_001.0, 4_000_002.0, 100.0], "max": [500_002.0, 4_000_003.0, 104.0] } }] });
        let trees = trees_from_json(&doc, &g).expect("parses");
        assert_eq!(trees, vec![TreeBox { id: 3, min: [1.0, 2.0, 0.0], max: [2.0, 3.0, 4.0] }]);
        assert!(trees_from_json(&serde_json::json!({}), &g).is_err());
    }
}
