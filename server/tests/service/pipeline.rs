//! The service's side of processing, below HTTP: the detector every job
//! shares, progress and cancellation inside stages, and the size of the
//! compact graph a robot downloads.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use axum::body::Body;
use axum::http::{header, Request};
use orchard_core::detect::Detection;
use orchard_core::graph::GraphParams;
use orchard_core::ground::{classify_ground, CsfParams};
use orchard_core::pipeline::ProcessParams;
use orchard_core::rows::RowParams;
use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
use orchard_server::service::http::compression;
use orchard_server::service::pipeline::{graph_forms, run, shared_detector, RunError, RunInput};
use serde_json::Value;
use tower::ServiceExt as _;

use crate::helpers::small_map;

/// The issue's budget for a 2000-tree graph, compressed.
const COMPACT_BUDGET_BYTES: usize = 200_000;

#[test]
fn the_shared_detector_is_loaded_once_and_detects_the_same_from_two_threads_at_once() {
    // Arrange
    let scene = generate_scene(&SceneParams { size_m: [40.0, 40.0], headland_m: 6.0, ..SceneParams::new(Family::Structured, 7) })
        .expect("scene");
    let map = scan(&scene, &LidarParams { scan_spacing_m: 6.0, azimuth_step_deg: 1.0, ..LidarParams::default() }).expect("scan");
    let ground = classify_ground(&map.cloud, &CsfParams::default()).expect("ground");
    let detector = shared_detector();
    let alone = detector.detect(&map.cloud, &ground.terrain).expect("detect");

    // Act: the same map on two threads through the same detector, three times each
    let together: Vec<Vec<Vec<Detection>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|_| s.spawn(|| (0..3).map(|_| shared_detector().detect(&map.cloud, &ground.terrain).expect("detect")).collect()))
            .collect();
        handles.into_iter().map(|h| h.join().expect("thread")).collect()
    });

    // Assert
    assert_eq!(detector.name(), "3d-odn", "the shipped weights load");
    assert!(std::ptr::addr_eq(detector, shared_detector()), "one detector per process");
    assert!(alone.len() >= 4, "{} detections", alone.len());
    for run in together.iter().flatten() {
        assert_eq!(run, &alone);
    }
}

/// A run of the small simulated orchard, files in `dir`.
fn small_run(dir: &std::path::Path) -> RunInput {
    let cloud_path = dir.join("map.pcd");
    std::fs::write(&cloud_path, small_map()).expect("write map");
    RunInput {
        cloud_path,
        name: "map.pcd".to_owned(),
        params: ProcessParams::default(),
        out_dir: dir.join("out"),
        max_points: orchard_core::io::DEFAULT_MAX_POINTS,
    }
}

/// Overall fractions reported while `stage` was running, without its first and last.
fn inside(seen: &[(String, f64)], stage: &str) -> Vec<f64> {
    let of_stage: Vec<f64> = seen.iter().filter(|(s, _)| s == stage).map(|(_, f)| *f).collect();
    let (Some(first), Some(last)) = (of_stage.first(), of_stage.last()) else { return Vec::new() };
    of_stage.iter().copied().filter(|f| f > first && f < last).collect()
}

#[test]
fn progress_rises_inside_the_ground_and_detection_stages() {
    // Arrange
    let dir = tempfile::tempdir().expect("temp dir");
    let input = small_run(dir.path());
    let seen = Mutex::new(Vec::new());

    // Act
    let out = run(&input, &|stage, overall, _| {
        seen.lock().expect("lock").push((stage.to_owned(), overall));
        true
    });

    // Assert
    assert!(out.is_ok(), "{out:?}");
    let seen = seen.into_inner().expect("lock");
    assert!(seen.windows(2).all(|w| w[0].1 <= w[1].1), "progress went back: {seen:?}");
    assert!(seen.iter().all(|(_, f)| (0.0..=1.0).contains(f)), "{seen:?}");
    let (ground, detect) = (inside(&seen, "ground"), inside(&seen, "detect"));
    assert!(ground.len() >= 2, "ground reported {ground:?} between its start and end");
    assert!(detect.len() >= 2, "detection reported {detect:?} between its start and end");
    let mut distinct: Vec<u64> = seen.iter().map(|(_, f)| f.to_bits()).collect();
    distinct.dedup();
    assert!(distinct.len() >= 12, "{} distinct values: {seen:?}", distinct.len());
}

#[test]
fn a_stop_asked_for_during_detection_ends_the_run_there() {
    // Arrange
    let dir = tempfile::tempdir().expect("temp dir");
    let input = small_run(dir.path());
    let (detect_started, stopped_at) = (AtomicBool::new(false), Mutex::new(None));
    let calls_after = AtomicUsize::new(0);

    // Act: say stop at the first report after detection started
    let out = run(&input, &|stage, overall, _| {
        if stopped_at.lock().expect("lock").is_some() {
            calls_after.fetch_add(1, Ordering::SeqCst);
            return false;
        }
        if stage == "detect" && detect_started.swap(true, Ordering::SeqCst) {
            *stopped_at.lock().expect("lock") = Some(overall);
            return false;
        }
        true
    });

    // Assert: cancelled at a report inside detection, nothing ran after it
    assert!(matches!(out, Err(RunError::Cancelled)), "{out:?}");
    let stopped_at = stopped_at.into_inner().expect("lock").expect("a report during detection");
    // Detection is the second of five stages, between the 10 % for reading and for writing.
    let detect_end = 0.1 + 0.8 * 2.0 / 5.0;
    assert!(stopped_at < detect_end - 1e-9, "stopped at {stopped_at}, the end of detection is {detect_end}");
    assert_eq!(calls_after.load(Ordering::SeqCst), 0);
    assert!(!input.out_dir.join("report.json").exists());
}

#[tokio::test]
async fn the_compact_graph_of_a_2000_tree_orchard_compresses_under_200_kb() {
    // Arrange: the true trees of a simulated 215 m square orchard, as `core/benches/route.rs` builds it
    let scene = generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, 11) }).expect("scene");
    let nav = scene.truth_nav(0.1, &RowParams::default(), &GraphParams::default()).expect("graph");
    let json = serde_json::to_string(&nav.graph).expect("graph json");
    let forms = graph_forms(&json).expect("forms");
    let compact: Value = serde_json::from_slice(&forms.compact).expect("compact json");

    // Act: what the service's compression layer sends for each encoding
    let mut sizes = Vec::new();
    for encoding in ["gzip", "br", "zstd"] {
        let body = forms.compact.clone();
        let app = axum::Router::new()
            .route("/", axum::routing::get(move || async move { ([(header::CONTENT_TYPE, "application/json")], body) }))
            .layer(compression());
        let request = Request::get("/").header(header::ACCEPT_ENCODING, encoding).body(Body::empty()).expect("request");
        let response = app.oneshot(request).await.expect("response");
        let sent = response.headers().get(header::CONTENT_ENCODING).and_then(|v| v.to_str().ok()).map(str::to_owned);
        let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.expect("body");
        sizes.push((encoding, sent, bytes.len()));
    }

    // Assert
    eprintln!(
        "{} trees, {} nodes, {} edges; compact {} B, full {} B; compressed: {sizes:?}",
        scene.trees.len(),
        nav.graph.nodes.len(),
        nav.graph.edges.len(),
        forms.compact.len(),
        forms.json.len()
    );
    assert!((1900..=2100).contains(&scene.trees.len()), "{} trees", scene.trees.len());
    assert_eq!(compact["nodes"].as_array().map(Vec::len), Some(nav.graph.nodes.len()));
    assert_eq!(compact["edges"].as_array().map(Vec::len), Some(nav.graph.edges.len()));
    for (encoding, sent, size) in sizes {
        assert_eq!(sent.as_deref(), Some(encoding), "the layer compresses with {encoding}");
        assert!(size < COMPACT_BUDGET_BYTES, "{encoding}: {size} bytes, budget {COMPACT_BUDGET_BYTES}");
    }
}

#[tokio::test]
async fn answers_as_small_as_a_route_are_sent_uncompressed() {
    // Arrange: a route-sized JSON body and one just past the threshold
    let small = "x".repeat(2000);
    let large = "x".repeat(usize::from(orchard_server::service::http::COMPRESS_MIN_BYTES) + 1);
    let app = axum::Router::new()
        .route("/small", axum::routing::get(move || async move { ([(header::CONTENT_TYPE, "application/json")], small) }))
        .route("/large", axum::routing::get(move || async move { ([(header::CONTENT_TYPE, "application/json")], large) }))
        .layer(compression());

    // Act
    let mut encodings = Vec::new();
    for path in ["/small", "/large"] {
        let request = Request::get(path).header(header::ACCEPT_ENCODING, "br, gzip").body(Body::empty()).expect("request");
        let response = app.clone().oneshot(request).await.expect("response");
        encodings.push(response.headers().get(header::CONTENT_ENCODING).and_then(|v| v.to_str().ok()).map(str::to_owned));
    }

    // Assert
    assert_eq!(encodings, [None, Some("br".to_owned())]);
}
