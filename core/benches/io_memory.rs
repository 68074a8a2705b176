//! Peak heap while reading, as a multiple of the decoded cloud's size
//! (target: within 1.3x). Uses dhat's heap statistics, so it is a
//! measurement of bytes, not of time.
//!
//! `cargo bench -p orchard-core --bench io_memory`

mod support;

use orchard_core::io::{read_file, PcdEncoding, ReadOptions};

#[global_allocator]
static ALLOC: dhat::Alloc = dhat::Alloc;

fn main() {
    // Inputs are written (and cached) before profiling starts.
    let inputs = [
        ("binary PCD, 10M points", support::cached_pcd(10_000_000, PcdEncoding::Binary)),
        ("binary_compressed PCD, 2M points", support::cached_pcd(2_000_000, PcdEncoding::BinaryCompressed)),
        ("ascii PCD, 1M points", support::cached_pcd(1_000_000, PcdEncoding::Ascii)),
        ("LAZ, 5M synthetic points", support::cached_laz(5_000_000)),
        ("LAZ, pyfor_test (217k points)", support::test_data("las/pyfor_test.laz")),
        ("LAZ, autzen_trim (110k points)", support::test_data("las/autzen_trim.laz")),
    ];
    println!("{:<36} {:>12} {:>12} {:>7}", "input", "decoded MB", "peak MB", "ratio");
    for (label, path) in inputs {
        let profiler = dhat::Profiler::builder().testing().build();
        let before = dhat::HeapStats::get();
        let loaded = read_file(&path, &ReadOptions::default()).expect("readable");
        let stats = dhat::HeapStats::get();
        let decoded = loaded.cloud.heap_bytes() as f64;
        let peak = (stats.max_bytes - before.curr_bytes) as f64;
        println!("{label:<36} {:>12.1} {:>12.1} {:>6.2}x", decoded / 1e6, peak / 1e6, peak / decoded);
        drop(loaded);
        drop(profiler);
    }
}
