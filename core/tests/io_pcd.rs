//! PCD reading and writing: the real files in `tests/data`, round trips,
//! and corrupted input.

mod common;

use std::io::Cursor;

use common::{corruptions, test_data};
use orchard_core::io::{read, read_file, write_pcd_to, Format, PcdEncoding, ReadError, ReadOptions};
use orchard_core::PointCloud;
use proptest::prelude::*;

const ISPRS: [&str; 15] = ["11", "12", "21", "22", "23", "24", "31", "41", "42", "51", "52", "53", "54", "61", "71"];

#[test]
fn close_range_orchard_scan_reads_every_point() {
    let loaded = read_file(test_data("orchard_scans/orchard.pcd"), &ReadOptions::default()).expect("readable");
    assert_eq!(loaded.cloud.len(), 72_748);
    assert_eq!(loaded.format, Format::Pcd { encoding: PcdEncoding::Binary, width: 72_748, height: 1 });
    let b = loaded.cloud.bounds().expect("non-empty");
    assert!(b.size()[0] > 10.0 && b.size()[2] > 4.0, "{b:?}");
}

#[test]
fn ouster_frame_drops_its_no_return_points() {
    let loaded = read_file(test_data("orchard_scans/orchard_colored.pcd"), &ReadOptions::default()).expect("readable");
    assert_eq!(loaded.stats.points_in_file, 128 * 512);
    assert_eq!(loaded.stats.dropped_no_return, 17_673);
    assert_eq!(loaded.cloud.len(), 128 * 512 - 17_673);
    assert!(loaded.cloud.points().all(|p| p != [0.0; 3]));
}

/// The ISPRS samples are `binary_compressed` with UTM coordinates: counts
/// must match the labelled text files and coordinates must survive the
/// origin shift exactly.
#[test]
fn isprs_compressed_samples_match_their_labelled_text() {
    for s in ISPRS {
        let full = read_file(test_data(&format!("isprs/samp{s}-utm.pcd")), &ReadOptions::default()).expect("readable");
        let ground = read_file(test_data(&format!("isprs/samp{s}-utm-ground.pcd")), &ReadOptions::default()).expect("readable");
        let text = std::fs::read_to_string(test_data(&format!("isprs/samp{s}_labeled.txt"))).expect("readable");
        let rows: Vec<[f64; 4]> = text
            .lines()
            .map(|l| {
                let v: Vec<f64> = l.split_whitespace().map(|t| t.parse().expect("number")).collect();
                [v[0], v[1], v[2], v[3]]
            })
            .collect();
        assert!(matches!(full.format, Format::Pcd { encoding: PcdEncoding::BinaryCompressed, .. }));
        assert_eq!(full.cloud.len(), rows.len(), "sample {s}");
        assert_eq!(ground.cloud.len(), rows.iter().filter(|r| r[3] == 0.0).count(), "sample {s}");
        let o = full.cloud.origin();
        assert!(o[0] > 100_000.0 && o[1] > 1_000_000.0, "UTM coordinates get an origin: {o:?}");
        for (i, r) in rows.iter().enumerate().step_by(97) {
            let p = full.cloud.point(i);
            for axis in 0..3 {
                let map = o[axis] + f64::from(p[axis]);
                assert!((map - r[axis]).abs() < 1e-3, "sample {s} point {i} axis {axis}: {map} vs {}", r[axis]);
            }
        }
    }
}

fn cloud_strategy() -> impl Strategy<Value = PointCloud> {
    let coord = prop_oneof![-5_000.0f32..5_000.0, any::<f32>().prop_filter("finite, near", |v| v.is_finite() && v.abs() < 9_000.0)];
    (1usize..300, any::<bool>(), any::<bool>()).prop_flat_map(move |(n, with_i, with_c)| {
        (
            proptest::collection::vec([coord.clone(), coord.clone(), coord.clone()], n),
            proptest::collection::vec(any::<f32>().prop_filter("finite", |v| v.is_finite()), n),
            proptest::collection::vec(any::<u8>(), n),
        )
            .prop_map(move |(pts, inten, classes)| {
                // (0, 0, 0) is the drivers' no-return marker, which readers drop.
                let pts: Vec<[f32; 3]> = pts.into_iter().map(|p| if p == [0.0; 3] { [1.0, 0.0, 0.0] } else { p }).collect();
                let mut c = PointCloud::from_columns(
                    pts.iter().map(|p| p[0]).collect(),
                    pts.iter().map(|p| p[1]).collect(),
                    pts.iter().map(|p| p[2]).collect(),
                    with_i.then_some(inten),
                )
                .expect("columns match");
                if with_c {
                    c.set_classification(classes).expect("one class per point");
                }
                c
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any cloud written in any encoding reads back bit-exact.
    #[test]
    fn random_clouds_round_trip_bit_exact(cloud in cloud_strategy(), enc in 0usize..3) {
        let encoding = [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed][enc];
        let mut bytes = Vec::new();
        write_pcd_to(&cloud, &mut bytes, "mem.pcd", encoding).expect("in-memory write");
        let back = read(Cursor::new(bytes), "mem.pcd", &ReadOptions::default()).expect("own output reads");
        prop_assert_eq!(back.stats.dropped_non_finite, 0);
        prop_assert_eq!(back.cloud, cloud);
    }

    /// Clouds with a survey origin come back at the same map coordinates.
    #[test]
    fn clouds_with_an_origin_round_trip(cloud in cloud_strategy(), east in 100_000u32..900_000, enc in 0usize..3) {
        let mut cloud = cloud;
        cloud.set_origin([f64::from(east), 5_400_000.0, 0.0]);
        let encoding = [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed][enc];
        let mut bytes = Vec::new();
        write_pcd_to(&cloud, &mut bytes, "mem.pcd", encoding).expect("in-memory write");
        let back = read(Cursor::new(bytes), "mem.pcd", &ReadOptions::default()).expect("own output reads").cloud;
        prop_assert_eq!(back.len(), cloud.len());
        let (o1, o2) = (cloud.origin(), back.origin());
        for i in 0..cloud.len() {
            let (a, b) = (cloud.point(i), back.point(i));
            for axis in 0..3 {
                let (ma, mb) = (o1[axis] + f64::from(a[axis]), o2[axis] + f64::from(b[axis]));
                // Exact up to the f32 rounding of the new local coordinate.
                prop_assert!((ma - mb).abs() <= 1e-3, "point {} axis {}: {} vs {}", i, axis, ma, mb);
            }
        }
    }
}

/// Truncated and mutated files never panic, and every error names the file.
#[test]
fn corrupted_pcd_files_give_errors_not_panics() {
    let mut inputs = vec![
        std::fs::read(test_data("orchard_scans/orchard.pcd")).expect("readable"),
        std::fs::read(test_data("isprs/samp24-utm.pcd")).expect("readable"),
    ];
    let small = PointCloud::from_columns(vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0, 6.0], Some(vec![7.0, 8.0])).expect("columns");
    let mut ascii = Vec::new();
    write_pcd_to(&small, &mut ascii, "a", PcdEncoding::Ascii).expect("write");
    inputs.push(ascii);
    let mut errors = 0;
    for (k, bytes) in inputs.iter().enumerate() {
        for (j, bad) in corruptions(bytes, 0x5eed + k as u64, 150).into_iter().enumerate() {
            let name = format!("corrupt-{k}-{j}.pcd");
            match read(Cursor::new(bad), &name, &ReadOptions::default()) {
                Ok(loaded) => assert!(!loaded.cloud.is_empty()),
                Err(e) => {
                    errors += 1;
                    assert!(e.to_string().starts_with(&name), "error does not name the file: {e}");
                }
            }
        }
    }
    // Truncation almost always breaks a file: the test must have seen errors.
    assert!(errors > 300, "only {errors} corrupted inputs were rejected");
}

#[test]
fn truncated_real_file_reports_claim_beyond_file() {
    let bytes = std::fs::read(test_data("orchard_scans/orchard.pcd")).expect("readable");
    let cut = bytes.len() - 1000;
    let err = read(Cursor::new(bytes[..cut].to_vec()), "orchard.pcd", &ReadOptions::default()).unwrap_err();
    match err {
        ReadError::ClaimExceedsFile { claimed_points, needed_bytes, available_bytes, .. } => {
            assert_eq!(claimed_points, 72_748);
            assert_eq!(needed_bytes, 72_748 * 12);
            assert_eq!(available_bytes, 72_748 * 12 - 1000);
        }
        other => panic!("unexpected error: {other}"),
    }
}

#[test]
fn point_limit_is_enforced_before_reading() {
    let err = read_file(test_data("orchard_scans/orchard.pcd"), &ReadOptions { max_points: 1000 }).unwrap_err();
    assert!(matches!(err, ReadError::TooManyPoints { claimed_points: 72_748, limit: 1000, .. }), "{err}");
}
