//! Rerun recordings from the command line and the library: with the `rerun`
//! feature, `orchard process --rrd` writes a recording whose layers match the
//! other outputs (read back with the SDK's decoder); without it, the flag is
//! refused with a message saying how to build one.

use std::path::PathBuf;
use std::process::Command;

fn orchard() -> Command {
    Command::new(env!("CARGO_BIN_EXE_orchard"))
}

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_feature_the_rrd_flag_says_how_to_build_one() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = orchard()
        .args(["process", "/nonexistent/map.pcd", "--quiet", "--out"])
        .arg(dir.path())
        .arg("--rrd")
        .arg(dir.path().join("map.rrd"))
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(orchard_server::recording::NO_RERUN_SUPPORT), "{err}");
    assert!(!dir.path().join("map.rrd").exists());
}

/// A simulated 40 m structured orchard, as a PCD file in `dir`.
#[cfg_attr(not(feature = "rerun"), expect(dead_code, reason = "the recording tests need the feature"))]
fn scene(dir: &std::path::Path) -> PathBuf {
    use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
    let scene = generate_scene(&SceneParams { size_m: [40.0, 40.0], headland_m: 6.0, ..SceneParams::new(Family::Structured, 7) }).expect("scene");
    let map = scan(&scene, &LidarParams { scan_spacing_m: 6.0, azimuth_step_deg: 1.0, ..LidarParams::default() }).expect("scan");
    let path = dir.join("map.pcd");
    orchard_core::io::write_file(&map.cloud, &path).expect("pcd");
    path
}

#[cfg(feature = "rerun")]
mod with_rerun {
    use std::collections::BTreeMap;

    use orchard_core::detect::default_detector;
    use orchard_core::graph::EdgeClass;
    use orchard_core::pipeline::{process, ProcessParams};
    use orchard_core::route::{Goal, RouteQuery, Router};
    use orchard_server::recording::{self, contents, Layers, Options, TreeBox, DEFAULT_MAX_POINTS};

    use super::{orchard, scene};

    fn cloud_points(c: &BTreeMap<String, usize>) -> usize {
        ["map/cloud/ground", "map/cloud/tree", "map/cloud/other"].iter().map(|p| c.get(*p).copied().unwrap_or(0)).sum()
    }

    #[test]
    fn process_writes_a_recording_whose_layers_match_the_other_outputs() {
        // Arrange
        let dir = tempfile::tempdir().expect("temp dir");
        let map = scene(dir.path());
        let (out_dir, rrd) = (dir.path().join("out"), dir.path().join("map.rrd"));

        // Act
        let out = orchard().arg("process").arg(&map).arg("--quiet").arg("--out").arg(&out_dir).arg("--rrd").arg(&rrd).output().expect("runs");

        // Assert
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("recording"), "{stdout}");
        let bytes = std::fs::read(&rrd).expect("recording written");
        let c = contents(&bytes).expect("reads back");
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out_dir.join("report.json")).expect("report")).expect("json");
        let trees: serde_json::Value = serde_json::from_slice(&std::fs::read(out_dir.join("trees.json")).expect("trees")).expect("json");
        println!("40 m scene: {} bytes; entities {c:?}", bytes.len());
        let n = |v: &serde_json::Value| usize::try_from(v.as_u64().expect("count")).expect("fits");
        assert_eq!(c.get("map/trees").copied(), trees["trees"].as_array().map(Vec::len));
        assert_eq!(c.get("map/rows").copied(), Some(n(&report["rows"])));
        assert_eq!(c.get("map/corridors").copied(), Some(n(&report["corridors"])));
        assert_eq!(c.get("graph/nodes").copied(), Some(n(&report["graph"]["nodes"])));
        assert_eq!(c.get("graph/headings").copied(), Some(n(&report["graph"]["nodes"])));
        let edges: usize = ["aisle", "headland", "turn"].iter().map(|k| c.get(&format!("graph/edges/{k}")).copied().unwrap_or(0)).sum();
        assert_eq!(edges, n(&report["graph"]["edges"]));
        assert!(c.get("map/headlands").copied().unwrap_or(0) >= 1, "{c:?}");
        assert_eq!(c.get("map/info").copied(), Some(1));
        let points = n(&report["points"]);
        let logged = cloud_points(&c);
        if points <= DEFAULT_MAX_POINTS {
            assert_eq!(logged, points);
        } else {
            assert!((DEFAULT_MAX_POINTS / 2..=DEFAULT_MAX_POINTS).contains(&logged), "{logged} of {points}");
        }
        assert!(c.get("map/cloud/ground").copied().unwrap_or(0) > 0 && c.get("map/cloud/tree").copied().unwrap_or(0) > 0, "{c:?}");
    }

    #[test]
    fn the_cloud_cap_the_full_cloud_and_routes_are_honoured() {
        // Arrange: the pipeline in-process, and a route along one aisle edge
        let dir = tempfile::tempdir().expect("temp dir");
        let cloud = orchard_core::io::read_file(scene(dir.path()), &orchard_core::io::ReadOptions::default()).expect("reads").cloud;
        let out = process(&cloud, &ProcessParams::default(), default_detector().as_ref(), &|_, _| true).expect("pipeline");
        let trees: Vec<TreeBox> = out.trees.iter().map(|t| TreeBox { id: t.id, min: t.min, max: t.max }).collect();
        let router = Router::new(out.graph.clone());
        let aisle = out.graph.edges.iter().find(|e| e.class == EdgeClass::Aisle).expect("an aisle edge");
        let (a, b) = (&out.graph.nodes[aisle.from as usize], &out.graph.nodes[aisle.to as usize]);
        let route = router.route(&RouteQuery { start: a.pose, goal: Goal::Pose(b.pose) }, &mut router.buffers()).expect("route");
        let routes = [route];
        let layers = Layers { cloud: &cloud, classes: &out.classes, trees: &trees, graph: &out.graph, routes: &routes };

        // Act
        let capped = recording::encode(&layers, &Options { max_points: 10_000 }).expect("capped");
        let full = recording::encode(&layers, &Options::full_cloud(true)).expect("full");

        // Assert
        let (cc, cf) = (contents(&capped.bytes).expect("reads"), contents(&full.bytes).expect("reads"));
        assert!(cloud_points(&cc) <= 10_000 && cloud_points(&cc) == capped.points, "{cc:?}");
        assert_eq!(capped.stride, cloud.len().div_ceil(10_000));
        assert_eq!(cloud_points(&cf), cloud.len());
        assert_eq!(full.stride, 1);
        assert_eq!(cc.get("routes/0").copied(), Some(1));
        assert!(capped.bytes.len() < full.bytes.len());
    }
}
