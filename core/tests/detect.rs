//! The shipped 3D-ODN detector: accuracy on a held-out simulated orchard,
//! the edge cases users hit (no trees, a map smaller than one local map) and
//! weights files that must be refused at load.

use orchard_core::detect::net::Odn;
use orchard_core::detect::odn::{encode_weights, WeightsHeader};
use orchard_core::detect::{evaluate, lift_to_3d, BevBox, DetectError, OdnConfig, OdnDetector, TreeDetector};
use orchard_core::ground::{classify_ground, CsfParams};
use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
use orchard_core::PointCloud;

fn shipped() -> OdnDetector {
    OdnDetector::shipped().expect("the shipped weights load")
}

fn weights_error(bytes: &[u8]) -> String {
    match OdnDetector::from_bytes(bytes) {
        Err(DetectError::Weights(m)) => m,
        Err(e) => panic!("unexpected error kind: {e}"),
        Ok(_) => panic!("bad weights were accepted"),
    }
}

fn shipped_bytes() -> Vec<u8> {
    std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/weights/odn.bin")).expect("weights file in the repository")
}

#[test]
fn held_out_structured_orchard_is_detected_like_the_paper_or_better() {
    // Seed 1001 is never drawn by training (7000-7399) or validation (500000+).
    let scene = generate_scene(&SceneParams { size_m: [50.0, 50.0], ..SceneParams::new(Family::Structured, 1001) }).expect("scene");
    let map = scan(&scene, &LidarParams::default()).expect("scan");
    let ground = classify_ground(&map.cloud, &CsfParams::default()).expect("ground");
    let det = shipped();
    let found = det.detect(&map.cloud, &ground.terrain).expect("detects");
    let truth: Vec<BevBox> = map.truth.trees.iter().map(|t| BevBox { min: t.bev_box.min, max: t.bev_box.max }).collect();
    let s = evaluate(&found, &truth, 0.5);
    assert!(truth.len() >= 20, "scene has {} trees", truth.len());
    assert!(s.f1 >= 0.9 && s.miou >= 0.75, "F1 {:.3} mIoU {:.3} on {} trees ({} found)", s.f1, s.miou, s.truth, s.detections);

    // Lifted to 3D: every tree's box holds points, and its height is plausible.
    let trees = lift_to_3d(&map.cloud, &ground.terrain, &found);
    assert_eq!(trees.len(), found.len());
    let spec = Family::Structured.spec();
    let ok = trees.iter().filter(|t| t.height > spec.tree_height_m[0] - 0.5 && t.height < spec.tree_height_m[1] + 1.0).count();
    assert!(ok * 10 >= trees.len() * 9, "{ok} of {} trees have a plausible height", trees.len());
    for t in &trees {
        assert!(t.min[2] <= t.max[2] && t.min[0] < t.max[0] && t.min[1] < t.max[1], "{t:?}");
    }
}

#[test]
fn trellis_rows_along_an_axis_get_boxes_of_the_right_length() {
    // Seed 1002's rows run 3 degrees off y with trees 0.92 m apart: touching
    // crowns whose box length along the row only their spacing tells. The
    // weights trained on uniform row headings drew boxes far too long there
    // (mIoU 0.54, F1 0.91).
    let scene = generate_scene(&SceneParams { size_m: [50.0, 50.0], ..SceneParams::new(Family::Trellis, 1002) }).expect("scene");
    let heading = scene.layout.row_heading_deg.expect("rows").rem_euclid(90.0);
    assert!(heading.min(90.0 - heading) < 5.0, "rows at {heading} degrees");
    let map = scan(&scene, &LidarParams::default()).expect("scan");
    let ground = classify_ground(&map.cloud, &CsfParams::default()).expect("ground");
    let found = shipped().detect(&map.cloud, &ground.terrain).expect("detects");
    let truth: Vec<BevBox> = map.truth.trees.iter().map(|t| BevBox { min: t.bev_box.min, max: t.bev_box.max }).collect();
    let s = evaluate(&found, &truth, 0.5);
    assert!(truth.len() >= 300, "scene has {} trees", truth.len());
    assert!(s.f1 >= 0.95 && s.miou >= 0.85, "F1 {:.3} mIoU {:.3} on {} trees ({} found)", s.f1, s.miou, s.truth, s.detections);
}

#[test]
fn bare_ground_has_no_trees_and_a_small_map_still_works() {
    // 30 m of gently sloping bare ground, 20 points per square metre.
    let (mut x, mut y, mut z) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..(30 * 5) {
        for j in 0..(30 * 4) {
            let (px, py) = (i as f32 * 0.2, j as f32 * 0.25);
            x.push(px);
            y.push(py);
            z.push(0.02 * px + 0.01 * ((i * 7 + j * 3) % 5) as f32);
        }
    }
    let cloud = PointCloud::from_columns(x, y, z, None).expect("cloud");
    let ground = classify_ground(&cloud, &CsfParams::default()).expect("ground");
    assert!(shipped().detect(&cloud, &ground.terrain).expect("detects").is_empty());

    // A 12 m crop of an orchard around one tree: smaller than two local maps.
    let scene = generate_scene(&SceneParams { size_m: [40.0, 40.0], ..SceneParams::new(Family::Upland, 1002) }).expect("scene");
    let map = scan(&scene, &LidarParams::default()).expect("scan");
    let tree = &map.truth.trees[map.truth.trees.len() / 2];
    let c = tree.bev_box.centre();
    let keep: Vec<usize> = (0..map.cloud.len()).filter(|&i| (map.cloud.x()[i] - c[0]).abs() < 4.0 && (map.cloud.y()[i] - c[1]).abs() < 4.0).collect();
    let crop = PointCloud::from_columns(
        keep.iter().map(|&i| map.cloud.x()[i]).collect(),
        keep.iter().map(|&i| map.cloud.y()[i]).collect(),
        keep.iter().map(|&i| map.cloud.z()[i]).collect(),
        None,
    )
    .expect("crop");
    let ground = classify_ground(&crop, &CsfParams::default()).expect("ground");
    let found = shipped().detect(&crop, &ground.terrain).expect("detects");
    let truth = BevBox { min: tree.bev_box.min, max: tree.bev_box.max };
    assert!(found.iter().any(|d| d.bev.iou(&truth) > 0.5), "the tree at {c:?} was not found in the 8 m crop: {found:?}");
}

#[test]
fn broken_weights_are_refused_with_a_reason() {
    let good = shipped_bytes();
    assert!(OdnDetector::from_bytes(&good).is_ok());

    let missing = OdnDetector::load(std::path::Path::new("/nonexistent/odn.bin")).expect_err("no file");
    assert!(missing.to_string().contains("/nonexistent/odn.bin"), "{missing}");

    assert!(weights_error(b"hello world, not weights").contains("not an orchard-map detector weights file"));
    for cut in [20, good.len() / 2, good.len() - 1] {
        let m = weights_error(&good[..cut]);
        assert!(m.contains("truncated"), "cut at {cut}: {m}");
    }
    let mut flipped = good.clone();
    let last = flipped.len() - 100;
    flipped[last] ^= 0x40;
    assert!(weights_error(&flipped).contains("checksum"));

    // Tensors of another network shape under a header claiming the shipped one.
    let shipped_header: WeightsHeader = shipped().header().clone();
    let other = OdnConfig { widths: [16, 32, 64], ..shipped_header.config.clone() };
    let model = Odn::new(&other, &burn::tensor::Device::flex());
    let bytes = encode_weights(&model, &shipped_header).expect("encodes");
    let m = weights_error(&bytes);
    assert!(m.contains("do not fit") || m.contains("tensors"), "{m}");

    // A header for a grid the encoding does not make.
    let mut h = shipped_header;
    h.config.cells = 64;
    let bytes = encode_weights(&Odn::new(&h.config, &burn::tensor::Device::flex()), &h).expect("encodes");
    assert!(weights_error(&bytes).contains("cells"));
}
