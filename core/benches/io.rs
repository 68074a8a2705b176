//! Reading speed: binary PCD (target 300 MB/s or more on 10 million points),
//! `binary_compressed` and ascii PCD, and LAZ through our reader against the
//! `las` crate on its own.
//!
//! `cargo bench -p orchard-core --bench io`

mod support;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use orchard_core::io::{read_file, PcdEncoding, ReadOptions};

fn pcd(c: &mut Criterion) {
    let mut group = c.benchmark_group("read_pcd");
    group.sample_size(10);
    for (n, encoding) in [
        (10_000_000, PcdEncoding::Binary),
        (2_000_000, PcdEncoding::BinaryCompressed),
        (1_000_000, PcdEncoding::Ascii),
    ] {
        let path = support::cached_pcd(n, encoding);
        let bytes = std::fs::metadata(&path).expect("bench input").len();
        group.throughput(Throughput::Bytes(bytes));
        group.bench_function(format!("{encoding}/{n}"), |b| {
            b.iter(|| black_box(read_file(black_box(&path), &ReadOptions::default()).expect("readable")));
        });
    }
    group.finish();
}

fn laz(c: &mut Criterion) {
    let path = support::test_data("las/pyfor_test.laz");
    let mut group = c.benchmark_group("read_laz");
    group.sample_size(10);
    group.throughput(Throughput::Elements(217_222));
    group.bench_function("orchard_core/pyfor_test", |b| {
        b.iter(|| black_box(read_file(black_box(&path), &ReadOptions::default()).expect("readable")));
    });
    // The las crate alone: decompress every point and touch its coordinates.
    group.bench_function("las_crate/pyfor_test", |b| {
        b.iter(|| {
            let mut reader = las::Reader::from_path(black_box(&path)).expect("readable");
            let data = reader.read_all().expect("readable");
            let mut sum = 0.0;
            for p in data.points() {
                let p = p.expect("valid point");
                sum += p.x + p.y + p.z;
            }
            black_box(sum)
        });
    });
    group.finish();
}

criterion_group!(benches, pcd, laz);
criterion_main!(benches);
