//! LAS/LAZ and PLY through the public `orchard_core::io` API: the real files
//! in `tests/data/las`, round trips, truncated and mutated input.

mod common;

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use orchard_core::io::{
    read, read_file, write_file, write_las, write_las_to, Format, LasWriteOptions, LoadedCloud, PlyEncoding,
    ReadError, ReadOptions,
};
use orchard_core::PointCloud;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

fn data(name: &str) -> PathBuf {
    common::test_data(&format!("las/{name}"))
}

fn load(name: &str) -> LoadedCloud {
    read_file(data(name), &ReadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn class_counts(c: &PointCloud) -> BTreeMap<u8, usize> {
    let mut counts = BTreeMap::new();
    for &k in c.classification().expect("LAS clouds carry classes") {
        *counts.entry(k).or_default() += 1;
    }
    counts
}

/// Map-frame bounds (origin + local) as f64.
fn map_bounds(c: &PointCloud) -> ([f64; 3], [f64; 3]) {
    let b = c.bounds().expect("non-empty");
    let o = c.origin();
    (
        [0, 1, 2].map(|a| o[a] + f64::from(b.min[a])),
        [0, 1, 2].map(|a| o[a] + f64::from(b.max[a])),
    )
}

/// The `las` crate's own header bounds, as an oracle.
fn header_bounds(name: &str) -> ([f64; 3], [f64; 3]) {
    let reader = las::Reader::from_path(data(name)).expect("the las crate reads it");
    let b = reader.header().bounds();
    ([b.min.x, b.min.y, b.min.z], [b.max.x, b.max.y, b.max.z])
}

/// Checks every point against the `las` crate's row API (a different
/// decoding path from the column views the reader uses): map coordinates
/// within f32 rounding, intensity and class exact.
fn assert_matches_las_crate(name: &str, c: &PointCloud) {
    let mut reader = las::Reader::from_path(data(name)).expect("the las crate reads it");
    let rows = reader.read_all().expect("decodes");
    assert_eq!(rows.len(), c.len(), "{name}");
    let o = c.origin();
    let intensity = c.intensity().expect("LAS clouds carry intensity");
    let classes = c.classification().expect("LAS clouds carry classes");
    for (i, p) in rows.points().enumerate() {
        let p = p.expect("valid point");
        let local = c.point(i);
        for (a, want) in [p.x, p.y, p.z].into_iter().enumerate() {
            let tol = f64::from(local[a].abs()) * f64::from(f32::EPSILON) + 1e-9;
            assert!((o[a] + f64::from(local[a]) - want).abs() <= tol, "{name} point {i} axis {a}");
        }
        assert_eq!(intensity[i], f32::from(p.intensity), "{name} point {i}");
        assert_eq!(classes[i], u8::from(p.classification), "{name} point {i}");
    }
}

fn assert_bounds_close(got: ([f64; 3], [f64; 3]), want: ([f64; 3], [f64; 3]), tol: f64) {
    for a in 0..3 {
        assert!((got.0[a] - want.0[a]).abs() <= tol, "min[{a}]: {} vs {}", got.0[a], want.0[a]);
        assert!((got.1[a] - want.1[a]).abs() <= tol, "max[{a}]: {} vs {}", got.1[a], want.1[a]);
    }
}

// ---- the real files ----------------------------------------------------------

#[test]
fn pyfor_laz_reads_every_point_with_ground_tree_and_other_classes() {
    let loaded = load("pyfor_test.laz");
    let c = &loaded.cloud;
    assert_eq!(c.len(), 217_222);
    assert_eq!(loaded.stats.points_in_file, 217_222);
    assert!(matches!(loaded.format, Format::Las { compressed: true, version: (1, _), .. }), "{}", loaded.format);
    // Ground, high vegetation and unclassified dominate (plus a handful of
    // low-noise points, class 7).
    let counts = class_counts(c);
    for k in [1, 2, 5] {
        assert!(counts.get(&k).is_some_and(|&n| n > 10_000), "class {k}: {counts:?}");
    }
    assert!(counts.keys().all(|k| [1, 2, 5, 7].contains(k)), "{counts:?}");
    assert_matches_las_crate("pyfor_test.laz", c);
    // A 200 m x 200 m tile.
    let (min, max) = map_bounds(c);
    assert!((150.0..=250.0).contains(&(max[0] - min[0])) && (150.0..=250.0).contains(&(max[1] - min[1])));
    assert_bounds_close((min, max), header_bounds("pyfor_test.laz"), 0.01);
}

#[test]
fn autzen_laz_keeps_large_feet_coordinates_through_an_origin() {
    let loaded = load("autzen_trim.laz");
    let c = &loaded.cloud;
    assert_eq!(c.len(), 110_000);
    assert!(matches!(loaded.format, Format::Las { compressed: true, .. }), "{}", loaded.format);
    let counts = class_counts(c);
    assert_eq!(counts.keys().copied().collect::<Vec<_>>(), vec![1, 2], "{counts:?}");
    assert!(counts[&1] > 1_000 && counts[&2] > 1_000, "{counts:?}");
    assert!(c.intensity().is_some_and(|i| i.iter().any(|&v| v > 0.0)), "autzen has intensity");
    assert_matches_las_crate("autzen_trim.laz", c);
    // Oregon state plane in international feet: x ~ 637 kft, y ~ 850 kft.
    let o = c.origin();
    assert!(o[0] > 600_000.0 && o[1] > 800_000.0, "{o:?}");
    // Local coordinates stay small, so f32 keeps sub-millimetre resolution.
    let b = c.bounds().expect("non-empty");
    assert!(b.max.iter().chain(&b.min).all(|v| v.abs() < 20_000.0), "{b:?}");
    assert_bounds_close(map_bounds(c), header_bounds("autzen_trim.laz"), 0.01);
}

/// Parses a binary little-endian PLY of `double x y z` independently of the reader.
fn oracle_ply_doubles(bytes: &[u8]) -> Vec<[f64; 3]> {
    let end = b"end_header\n";
    let at = bytes.windows(end.len()).position(|w| w == end).expect("has a header") + end.len();
    let header = std::str::from_utf8(&bytes[..at]).expect("ascii header");
    assert!(header.contains("property double x\nproperty double y\nproperty double z\nend_header"));
    bytes[at..]
        .chunks_exact(24)
        .map(|r| [0, 8, 16].map(|o| f64::from_le_bytes(r[o..o + 8].try_into().expect("8 bytes"))))
        .collect()
}

#[test]
fn csf_sample_ply_matches_an_independent_parse() {
    let loaded = load("csf_sample.ply");
    let c = &loaded.cloud;
    assert_eq!(loaded.format, Format::Ply { encoding: PlyEncoding::BinaryLittleEndian });
    assert_eq!(c.len(), 100_000);
    assert!(c.intensity().is_none() && c.classification().is_none());
    let oracle = oracle_ply_doubles(&std::fs::read(data("csf_sample.ply")).expect("readable"));
    assert_eq!(oracle.len(), 100_000);
    let o = c.origin();
    for (i, want) in oracle.iter().enumerate() {
        let got = c.point(i);
        for a in 0..3 {
            let err = (o[a] + f64::from(got[a]) - want[a]).abs();
            assert!(err <= 1e-6 * want[a].abs().max(1.0), "point {i} axis {a}: {got:?} vs {want:?}");
        }
    }
}

#[test]
fn formats_are_told_by_content_not_by_name() {
    let dir = tempfile::tempdir().expect("temp dir");
    for name in ["pyfor_test.laz", "autzen_trim.laz", "csf_sample.ply"] {
        let original = load(name);
        let bytes = std::fs::read(data(name)).expect("readable");
        let renamed = dir.path().join("x.txt");
        std::fs::write(&renamed, &bytes).expect("writable");
        let from_file = read_file(&renamed, &ReadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let from_cursor = read(Cursor::new(bytes), "no-extension", &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        for other in [&from_file, &from_cursor] {
            assert_eq!(other.format, original.format, "{name}");
            assert_eq!(other.cloud, original.cloud, "{name}");
        }
    }
}

#[test]
fn max_points_limit_refuses_the_real_laz_before_decoding() {
    let err = read_file(data("pyfor_test.laz"), &ReadOptions { max_points: 1_000 }).unwrap_err();
    assert!(
        matches!(err, ReadError::TooManyPoints { claimed_points: 217_222, limit: 1_000, .. }),
        "{err}"
    );
}

#[test]
fn half_a_laz_file_is_truncated_not_a_panic() {
    let bytes = std::fs::read(data("pyfor_test.laz")).expect("readable");
    let cut = bytes[..bytes.len() / 2].to_vec();
    let err = read(Cursor::new(cut), "half.laz", &ReadOptions::default()).unwrap_err();
    match err {
        ReadError::Truncated { points_read, claimed_points, ref file, .. } => {
            assert_eq!(file, "half.laz");
            assert_eq!(claimed_points, 217_222);
            assert!(points_read < claimed_points);
        }
        other => panic!("expected Truncated, got {other}"),
    }
}

// ---- LAS/LAZ round trips -------------------------------------------------------

fn proptest_config() -> ProptestConfig {
    ProptestConfig {
        cases: 48,
        rng_seed: RngSeed::Fixed(0x0c0a_5eed),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

prop_compose! {
    fn arb_cloud()(
        n in 1usize..400,
        far in any::<bool>(),
        with_classes in any::<bool>(),
        wide_classes in any::<bool>(),
    )(
        xyz in prop::collection::vec([-2_000.0f32..2_000.0, -2_000.0f32..2_000.0, -50.0f32..300.0], n),
        intensity in prop::collection::vec(0u16..=u16::MAX, n),
        classes in prop::collection::vec(if wide_classes { 0u8..=255 } else { 0u8..=31 }, n),
        origin in if far {
            Just([637_000.0, 4_851_000.0, 0.0]).boxed()
        } else {
            Just([0.0; 3]).boxed()
        },
        with_classes in Just(with_classes),
    ) -> PointCloud {
        let col = |a: usize| xyz.iter().map(|p| p[a]).collect::<Vec<_>>();
        let intensity = intensity.iter().map(|&i| f32::from(i)).collect();
        let mut c = PointCloud::from_columns(col(0), col(1), col(2), Some(intensity)).expect("columns match");
        c.set_origin(origin);
        if with_classes {
            c.set_classification(classes).expect("one class per point");
        }
        c
    }
}

fn assert_same_map_points(written: &PointCloud, back: &PointCloud) {
    assert_eq!(back.len(), written.len());
    let (o1, o2) = (written.origin(), back.origin());
    for i in 0..written.len() {
        let (p, q) = (written.point(i), back.point(i));
        for a in 0..3 {
            let want = o1[a] + f64::from(p[a]);
            let got = o2[a] + f64::from(q[a]);
            let tol = 0.5e-3 + f64::from(q[a].abs()) * f64::from(f32::EPSILON) + 1e-9;
            assert!((got - want).abs() <= tol, "point {i} axis {a}: {got} vs {want}");
        }
    }
}

fn check_las_round_trip(c: &PointCloud, compressed: bool) {
    let options = LasWriteOptions { compressed };
    let bytes = write_las_to(c, Cursor::new(Vec::new()), "prop.las", &options).expect("writes").into_inner();
    let back = read(Cursor::new(bytes), "prop.las", &ReadOptions::default()).expect("reads back");
    let wide = c.classification().is_some_and(|k| k.iter().any(|&v| v > 31));
    let want_format = if wide { ((1, 4), 6) } else { ((1, 2), 1) };
    assert_eq!(back.format, Format::Las { version: want_format.0, compressed, point_format: want_format.1 });
    assert_same_map_points(c, &back.cloud);
    assert_eq!(back.cloud.intensity(), c.intensity());
    let want_classes = c.classification().map_or_else(|| vec![1; c.len()], <[u8]>::to_vec);
    assert_eq!(back.cloud.classification(), Some(want_classes.as_slice()));
}

proptest! {
    #![proptest_config(proptest_config())]

    #[test]
    fn las_round_trips_within_half_a_millimetre(c in arb_cloud()) {
        check_las_round_trip(&c, false);
    }

    #[test]
    fn laz_round_trips_within_half_a_millimetre(c in arb_cloud()) {
        check_las_round_trip(&c, true);
    }
}

#[test]
fn write_file_and_write_las_pick_las_or_laz_by_extension() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut c = PointCloud::from_columns(vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0, 6.0], None).expect("columns");
    c.set_classification(vec![2, 5]).expect("classes");
    for (name, compressed) in [("a.las", false), ("b.laz", true)] {
        let path = dir.path().join(name);
        write_file(&c, &path).expect("writes");
        let back = read_file(&path, &ReadOptions::default()).expect("reads");
        assert!(matches!(back.format, Format::Las { compressed: got, .. } if got == compressed), "{name}");
        assert_same_map_points(&c, &back.cloud);
        assert_eq!(back.cloud.classification(), Some(&[2, 5][..]));
        // `write_las` with the other option ignores the extension.
        write_las(&c, &path, &LasWriteOptions { compressed: !compressed }).expect("writes");
        let back = read_file(&path, &ReadOptions::default()).expect("reads");
        assert!(matches!(back.format, Format::Las { compressed: got, .. } if got != compressed), "{name}");
    }
}

#[test]
fn rewriting_the_real_laz_keeps_points_classes_and_intensity() {
    let original = load("autzen_trim.laz").cloud;
    let bytes = write_las_to(&original, Cursor::new(Vec::new()), "autzen.laz", &LasWriteOptions { compressed: true })
        .expect("writes")
        .into_inner();
    let back = read(Cursor::new(bytes), "autzen.laz", &ReadOptions::default()).expect("reads").cloud;
    assert_same_map_points(&original, &back);
    assert_eq!(back.classification(), original.classification());
    assert_eq!(back.intensity(), original.intensity());
}

// ---- PLY written by hand ---------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq)]
enum PlyKind {
    Ascii,
    Le,
    Be,
}

/// PLY bytes for `points`, with a `face` element (lists) before the vertices,
/// an extra `uchar` and a list property inside them, and intensity.
fn ply_bytes(points: &[[f64; 3]], intensity: &[u16], kind: PlyKind, double: bool) -> Vec<u8> {
    let fmt = match kind {
        PlyKind::Ascii => "ascii",
        PlyKind::Le => "binary_little_endian",
        PlyKind::Be => "binary_big_endian",
    };
    let ty = if double { "double" } else { "float" };
    let mut out = format!(
        "ply\nformat {fmt} 1.0\ncomment hand made\nelement face 2\nproperty list uchar int vertex_indices\n\
         element vertex {}\nproperty {ty} x\nproperty uchar red\nproperty {ty} y\n\
         property list uchar short extra\nproperty {ty} z\nproperty ushort intensity\n\
         element edge 1\nproperty int vertex1\nend_header\n",
        points.len()
    )
    .into_bytes();
    let push = |out: &mut Vec<u8>, le: &[u8], be: &[u8]| out.extend_from_slice(if kind == PlyKind::Be { be } else { le });
    let coord = |out: &mut Vec<u8>, v: f64| {
        if kind == PlyKind::Ascii {
            // Display prints the shortest text that parses back to the same value.
            if double {
                out.extend_from_slice(format!("{v} ").as_bytes());
            } else {
                out.extend_from_slice(format!("{} ", v as f32).as_bytes());
            }
        } else if double {
            push(out, &v.to_le_bytes(), &v.to_be_bytes());
        } else {
            push(out, &(v as f32).to_le_bytes(), &(v as f32).to_be_bytes());
        }
    };
    // Faces: a triangle and a quad.
    for face in [&[0i32, 1, 2][..], &[0, 1, 2, 3]] {
        if kind == PlyKind::Ascii {
            let items: Vec<String> = face.iter().map(ToString::to_string).collect();
            out.extend_from_slice(format!("{} {}\n", face.len(), items.join(" ")).as_bytes());
        } else {
            out.push(face.len() as u8);
            for v in face {
                push(&mut out, &v.to_le_bytes(), &v.to_be_bytes());
            }
        }
    }
    for (i, (p, &inten)) in points.iter().zip(intensity).enumerate() {
        let list_len = (i % 3) as u8;
        coord(&mut out, p[0]);
        if kind == PlyKind::Ascii {
            out.extend_from_slice(b"7 ");
        } else {
            out.push(7);
        }
        coord(&mut out, p[1]);
        if kind == PlyKind::Ascii {
            out.extend_from_slice(format!("{list_len}").as_bytes());
            for j in 0..list_len {
                out.extend_from_slice(format!(" -{j}").as_bytes());
            }
            out.push(b' ');
        } else {
            out.push(list_len);
            for j in 0..i16::from(list_len) {
                push(&mut out, &(-j).to_le_bytes(), &(-j).to_be_bytes());
            }
        }
        coord(&mut out, p[2]);
        if kind == PlyKind::Ascii {
            out.extend_from_slice(format!("{inten}\n").as_bytes());
        } else {
            push(&mut out, &inten.to_le_bytes(), &inten.to_be_bytes());
        }
    }
    // The edge element after the vertices is never read.
    if kind == PlyKind::Ascii {
        out.extend_from_slice(b"0\n");
    } else {
        out.extend_from_slice(&[0; 4]);
    }
    out
}

fn arb_kind() -> impl Strategy<Value = PlyKind> {
    prop_oneof![Just(PlyKind::Ascii), Just(PlyKind::Le), Just(PlyKind::Be)]
}

/// Any finite `f32` within ±10 km (beyond that the cloud gets an origin),
/// subnormals and -0.0 included.
fn finite_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        any::<f32>().prop_filter("finite, within 10 km", |v| v.is_finite() && v.abs() <= 10_000.0),
        -10_000.0f32..10_000.0,
        Just(-0.0f32),
        Just(f32::MIN_POSITIVE / 8.0),
    ]
}

proptest! {
    #![proptest_config(proptest_config())]

    #[test]
    fn ply_floats_read_back_bit_exact(
        points in prop::collection::vec([finite_f32(), finite_f32(), finite_f32()], 1..200),
        kind in arb_kind(),
    ) {
        let intensity: Vec<u16> = (0..points.len()).map(|i| (i * 331 % 65_536) as u16).collect();
        let wide: Vec<[f64; 3]> = points.iter().map(|p| p.map(f64::from)).collect();
        let loaded = read(Cursor::new(ply_bytes(&wide, &intensity, kind, false)), "p.ply", &ReadOptions::default())
            .expect("valid PLY");
        let enc = match kind {
            PlyKind::Ascii => PlyEncoding::Ascii,
            PlyKind::Le => PlyEncoding::BinaryLittleEndian,
            PlyKind::Be => PlyEncoding::BinaryBigEndian,
        };
        prop_assert_eq!(loaded.format, Format::Ply { encoding: enc });
        let c = &loaded.cloud;
        prop_assert_eq!(c.origin(), [0.0; 3]);
        prop_assert_eq!(c.len(), points.len());
        for (i, p) in points.iter().enumerate() {
            prop_assert_eq!(c.point(i).map(f32::to_bits), p.map(f32::to_bits), "point {}", i);
        }
        let want: Vec<f32> = intensity.iter().map(|&v| f32::from(v)).collect();
        prop_assert_eq!(c.intensity(), Some(want.as_slice()));
    }

    #[test]
    fn ply_doubles_read_back_within_f32_rounding(
        points in prop::collection::vec([-1e6f64..1e6, 4e6f64..6e6, -100.0f64..3000.0], 1..200),
        kind in arb_kind(),
    ) {
        let intensity = vec![0u16; points.len()];
        let loaded = read(Cursor::new(ply_bytes(&points, &intensity, kind, true)), "d.ply", &ReadOptions::default())
            .expect("valid PLY");
        let c = &loaded.cloud;
        prop_assert_eq!(c.len(), points.len());
        prop_assert!(c.origin()[1] >= 4e6, "northings get an origin: {:?}", c.origin());
        let o = c.origin();
        for (i, want) in points.iter().enumerate() {
            let got = c.point(i);
            for a in 0..3 {
                let tol = f64::from(got[a].abs()) * f64::from(f32::EPSILON) + 1e-9;
                prop_assert!((o[a] + f64::from(got[a]) - want[a]).abs() <= tol, "point {} axis {}", i, a);
            }
        }
    }
}

#[test]
fn hostile_vertex_count_is_refused_at_once() {
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n\
        property float x\nproperty float y\nproperty float z\nend_header\n"
        .to_vec();
    bytes.resize(200, 0);
    let started = Instant::now();
    let err = read(Cursor::new(bytes), "hostile.ply", &ReadOptions::default()).unwrap_err();
    assert!(started.elapsed() < Duration::from_secs(1));
    assert!(matches!(err, ReadError::ClaimExceedsFile { .. } | ReadError::TooManyPoints { .. }), "{err}");
    // Below the point limit, the file size alone refuses it.
    let mut bytes = b"ply\nformat ascii 1.0\nelement vertex 400000000\nproperty float x\nproperty float y\n\
        property float z\nend_header\n1 2 3\n"
        .to_vec();
    bytes.resize(200, b'\n');
    let err = read(Cursor::new(bytes), "hostile.ply", &ReadOptions::default()).unwrap_err();
    assert!(matches!(err, ReadError::ClaimExceedsFile { claimed_points: 400_000_000, .. }), "{err}");
}

// ---- fuzz-style: truncation and mutation -------------------------------------------

/// Feeds `bytes` to the reader; it must not panic, and any error must name the file.
fn must_not_panic(bytes: Vec<u8>, name: &str) -> Result<LoadedCloud, ReadError> {
    let result = read(Cursor::new(bytes), name, &ReadOptions::default());
    if let Err(e) = &result {
        assert!(e.to_string().contains(name), "error does not name {name}: {e}");
    }
    result
}

fn fuzz_inputs() -> Vec<(String, Vec<u8>)> {
    let mut inputs: Vec<(String, Vec<u8>)> = ["pyfor_test.laz", "autzen_trim.laz", "csf_sample.ply"]
        .iter()
        .map(|n| ((*n).to_owned(), std::fs::read(data(n)).expect("readable")))
        .collect();
    let mut c = PointCloud::from_columns(
        (0..500).map(|i| i as f32 * 0.37).collect(),
        (0..500).map(|i| (i as f32 * 0.11).sin() * 40.0).collect(),
        (0..500).map(|i| (i % 17) as f32).collect(),
        Some((0..500).map(|i| (i * 7 % 4000) as f32).collect()),
    )
    .expect("columns");
    c.set_classification((0..500).map(|i| [1, 2, 5][i % 3]).collect()).expect("classes");
    c.set_origin([500_000.0, 4_000_000.0, 0.0]);
    for (name, compressed) in [("written.las", false), ("written.laz", true)] {
        let bytes = write_las_to(&c, Cursor::new(Vec::new()), name, &LasWriteOptions { compressed })
            .expect("writes")
            .into_inner();
        inputs.push((name.to_owned(), bytes));
    }
    let pts: Vec<[f64; 3]> = (0..300).map(|i| [f64::from(i), 2.5, -1.0]).collect();
    for (name, kind) in [("written_ascii.ply", PlyKind::Ascii), ("written_be.ply", PlyKind::Be)] {
        inputs.push((name.to_owned(), ply_bytes(&pts, &vec![9; pts.len()], kind, false)));
    }
    inputs
}

#[test]
fn truncated_files_never_panic_and_errors_name_the_file() {
    for (name, bytes) in fuzz_inputs() {
        // Dense cuts through the header, then spread over the data.
        let mut cuts: Vec<usize> = (0..400.min(bytes.len())).step_by(7).collect();
        cuts.extend((1..24).map(|k| bytes.len() * k / 24));
        cuts.push(bytes.len() - 1);
        let mut errors = 0;
        for cut in cuts {
            let case = format!("{name}@{cut}");
            errors += usize::from(must_not_panic(bytes[..cut].to_vec(), &case).is_err());
        }
        assert!(errors > 0, "{name}: no truncation was noticed");
    }
}

#[test]
fn truncating_a_written_las_reports_truncated_or_claim_errors() {
    let (_, bytes) = fuzz_inputs().into_iter().find(|(n, _)| n == "written.las").expect("input");
    for cut in [300, bytes.len() / 2, bytes.len() - 5] {
        let err = must_not_panic(bytes[..cut].to_vec(), "cut.las").unwrap_err();
        assert!(matches!(err, ReadError::ClaimExceedsFile { .. } | ReadError::Truncated { .. }), "{err}");
    }
}

#[test]
fn mutated_files_never_panic_and_errors_name_the_file() {
    for (k, (name, bytes)) in fuzz_inputs().into_iter().enumerate() {
        for (round, m) in common::corruptions(&bytes, 0x5eed_0000 + k as u64, 24).into_iter().enumerate() {
            let _ = must_not_panic(m, &format!("{name}#{round}"));
        }
    }
}
