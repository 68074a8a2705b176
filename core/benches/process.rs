//! The whole pipeline (`pipeline::process`) on a one-hectare simulated
//! orchard of about 10 million points: per-stage timings and the total
//! (target: under 30 s on 2 cores). A plain `main`, not criterion: one run
//! takes seconds, and the stage split is the figure that matters.
//!
//! `cargo bench -p orchard-core --bench process`
//! (`ORCHARD_BENCH_SCAN_SPACING` sets the scan spacing, metres; default 3.6).

use std::time::Instant;

use orchard_core::detect::default_detector;
use orchard_core::pipeline::{process, ProcessParams};
use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};

fn main() {
    let spacing: f32 = std::env::var("ORCHARD_BENCH_SCAN_SPACING").ok().and_then(|s| s.parse().ok()).unwrap_or(3.6);
    let t = Instant::now();
    let scene = generate_scene(&SceneParams::new(Family::Structured, 1)).expect("scene");
    let map = scan(&scene, &LidarParams { scan_spacing_m: spacing, ..LidarParams::default() }).expect("scan");
    println!("simulated {} points in {:.1} s (not timed below)", map.cloud.len(), t.elapsed().as_secs_f64());
    let t = Instant::now();
    let out = process(&map.cloud, &ProcessParams::default(), default_detector().as_ref(), &|_, _| true).expect("pipeline");
    let total = t.elapsed().as_secs_f64();
    for (stage, s) in &out.timings {
        println!("{:<10} {s:7.3} s", stage.name());
    }
    println!("total      {total:7.3} s  ({} trees, {} rows, {} nodes, {} edges)", out.trees.len(), out.rows.rows.len(), out.graph.nodes.len(), out.graph.edges.len());
    let dir = tempfile::tempdir().expect("tmp");
    let t = Instant::now();
    out.write_dir(&map.cloud, dir.path()).expect("write");
    println!("write_dir  {:7.3} s", t.elapsed().as_secs_f64());
}
