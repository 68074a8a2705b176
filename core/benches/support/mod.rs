//! Benchmark inputs shared by the io benches: seeded synthetic clouds written
//! once to a cache folder, and the real files in the repository's `tests/data`.
#![allow(dead_code)]

use std::path::PathBuf;

use orchard_core::io::{write_las, write_pcd, LasWriteOptions, PcdEncoding};
use orchard_core::PointCloud;

/// A file in the repository's real-data folder (`tests/data`).
pub(crate) fn test_data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(rel)
}

/// A seeded cloud of `n` points with intensity, spread over a 100 m x 100 m
/// orchard-sized block (values vary in every bit, so compression and parsing
/// do real work).
pub(crate) fn synthetic_cloud(n: usize) -> PointCloud {
    let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut c = PointCloud::with_capacity(n, true);
    for _ in 0..n {
        c.push([next() * 100.0, next() * 100.0, next() * 6.0], next() * 255.0);
    }
    c
}

/// Path of a cached PCD of `n` synthetic points in `encoding`, written on first use.
pub(crate) fn cached_pcd(n: usize, encoding: PcdEncoding) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/bench-data");
    std::fs::create_dir_all(&dir).expect("cache folder");
    let path = dir.join(format!("synthetic-{n}-{encoding}.pcd"));
    if !path.exists() {
        let tmp = path.with_extension("tmp");
        write_pcd(&synthetic_cloud(n), &tmp, encoding).expect("write bench input");
        std::fs::rename(&tmp, &path).expect("rename bench input");
    }
    path
}

/// Path of a cached LAZ of `n` synthetic points with classes, written on first use.
pub(crate) fn cached_laz(n: usize) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/bench-data");
    std::fs::create_dir_all(&dir).expect("cache folder");
    let path = dir.join(format!("synthetic-{n}.laz"));
    if !path.exists() {
        let mut cloud = synthetic_cloud(n);
        cloud.set_classification((0..n).map(|i| [1, 2, 5][i % 3]).collect()).expect("one class per point");
        let tmp = dir.join(format!("synthetic-{n}.tmp.laz"));
        write_las(&cloud, &tmp, &LasWriteOptions { compressed: true }).expect("write bench input");
        std::fs::rename(&tmp, &path).expect("rename bench input");
    }
    path
}
