//! Agreement with the reference Cloth Simulation Filter (the PyPI package
//! `cloth-simulation-filter`, which `.ci/run` installs), point by point, on
//! the real clouds in `tests/data` at resolutions 0.5, 0.25 and 0.1.
//!
//! The reference runs single-threaded (`OMP_NUM_THREADS=1`): with threads its
//! own output changes from run to run.

mod common;

use std::path::{Path, PathBuf};

use common::test_data;
use orchard_core::ground::{classify_ground, CsfParams};
use orchard_core::io::{read_file, ReadOptions};
use orchard_core::PointCloud;

#[path = "../../tests/reference/csf_reference.rs"]
mod csf_reference;

/// The reference's labels for `cloud`, and its filtering time in seconds.
fn reference(cloud: &PointCloud, p: &CsfParams) -> (Vec<bool>, f64) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/reference/csf_reference.py");
    csf_reference::run_reference(&script, cloud, p).unwrap_or_else(|e| panic!("{e}"))
}

fn load(rel: &str) -> PointCloud {
    read_file(test_data(rel), &ReadOptions::default()).expect("readable").cloud
}

/// Runs both and returns the share of points with the same label.
fn agreement(name: &str, cloud: &PointCloud, p: &CsfParams) -> f64 {
    let ours = classify_ground(cloud, p).expect("ours runs");
    let (theirs, seconds) = reference(cloud, p);
    assert_eq!(theirs.len(), cloud.len());
    let same = ours.is_ground.iter().zip(&theirs).filter(|(a, b)| a == b).count();
    let share = same as f64 / cloud.len() as f64;
    eprintln!(
        "{name} @ {} m: {} points, agreement {:.4}% ({} differ), ground ours {} ref {}, ref {:.2} s",
        p.cloth_resolution_m,
        cloud.len(),
        100.0 * share,
        cloud.len() - same,
        ours.ground_count(),
        theirs.iter().filter(|&&g| g).count(),
        seconds
    );
    share
}

/// What the suite runs on every change: cases where the reference finishes in
/// seconds. The full matrix is `full_matrix_against_the_reference` below.
#[test]
fn agrees_with_the_reference_on_real_clouds() {
    let cases: [(&str, &[f64]); 4] = [
        ("orchard_scans/orchard.pcd", &[0.5, 0.25, 0.1]),
        ("las/pyfor_test.laz", &[0.5, 0.25]),
        ("las/csf_sample.ply", &[0.5]),
        ("orchard_scans/orchard_colored.pcd", &[0.5]),
    ];
    for (rel, resolutions) in cases {
        let cloud = load(rel);
        for &res in resolutions {
            let p = CsfParams { cloth_resolution_m: res, ..CsfParams::default() };
            let share = agreement(rel, &cloud, &p);
            assert!(share >= 0.995, "{rel} @ {res}: {share}");
        }
    }
}

fn isprs_samples() -> Vec<String> {
    let dir: PathBuf = test_data("isprs");
    let mut samples: Vec<String> = std::fs::read_dir(dir)
        .expect("listable")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with("-utm.pcd"))
        .collect();
    samples.sort();
    assert_eq!(samples.len(), 15);
    samples
}

/// The airborne ISPRS samples with the CSF paper's airborne settings (1 m
/// cloth, 0.5 m threshold, rigidness 2).
#[test]
fn agrees_with_the_reference_on_every_isprs_sample() {
    for s in isprs_samples() {
        let cloud = load(&format!("isprs/{s}"));
        let p = CsfParams { cloth_resolution_m: 1.0, class_threshold_m: 0.5, rigidness: 2, ..CsfParams::default() };
        let share = agreement(&s, &cloud, &p);
        assert!(share >= 0.995, "{s}: {share}");
    }
}

/// Every real cloud at 0.5, 0.25 and 0.1 m (Autzen, in feet, at 0.5 ft), and
/// the ISPRS samples at 0.5 m. The reference needs about 20 minutes for this
/// (single-threaded, mostly on the sparse single Ouster frame), so it is not
/// part of every run:
/// `cargo test --release -p orchard-core --test ground_reference -- --ignored --nocapture`.
#[test]
#[ignore = "about 20 minutes: the reference is slow on sparse clouds"]
fn full_matrix_against_the_reference() {
    let mut worst = 1.0f64;
    for rel in ["las/csf_sample.ply", "orchard_scans/orchard.pcd", "orchard_scans/orchard_colored.pcd", "las/pyfor_test.laz"] {
        let cloud = load(rel);
        for res in [0.5, 0.25, 0.1] {
            let p = CsfParams { cloth_resolution_m: res, ..CsfParams::default() };
            worst = worst.min(agreement(rel, &cloud, &p));
        }
    }
    // Autzen is in feet and 1,177 x 563 ft: a 0.1 ft cloth would be 66
    // million particles (tens of GB for the reference), so 0.5 ft only.
    let autzen = load("las/autzen_trim.laz");
    worst = worst.min(agreement("las/autzen_trim.laz", &autzen, &CsfParams { cloth_resolution_m: 0.5, ..CsfParams::default() }));
    for s in isprs_samples() {
        let cloud = load(&format!("isprs/{s}"));
        let p = CsfParams { cloth_resolution_m: 0.5, class_threshold_m: 0.5, rigidness: 2, ..CsfParams::default() };
        worst = worst.min(agreement(&s, &cloud, &p));
    }
    assert!(worst >= 0.995, "worst agreement {worst}");
}

/// Simulated orchards of every family (40 m squares, lighter scans so the
/// reference keeps up) at the three resolutions.
#[test]
fn agrees_with_the_reference_on_every_simulator_family() {
    use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
    for family in Family::ALL {
        let scene = generate_scene(&SceneParams { size_m: [40.0, 40.0], headland_m: 5.0, ..SceneParams::new(family, 3) })
            .expect("valid scene");
        let lidar = LidarParams { scan_spacing_m: 4.0, azimuth_step_deg: 0.4, ..LidarParams::default() };
        let cloud = scan(&scene, &lidar).expect("valid lidar").cloud;
        for res in [0.5, 0.25, 0.1] {
            let p = CsfParams { cloth_resolution_m: res, ..CsfParams::default() };
            let share = agreement(family.name(), &cloud, &p);
            assert!(share >= 0.995, "{family} @ {res}: {share}");
        }
    }
}
