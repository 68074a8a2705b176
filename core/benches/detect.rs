//! 3D-ODN speed. Targets (perception issue): feature encoding at most 10 ms
//! and prediction at most 40 ms single-threaded per 10 m / 128 x 128 local map
//! (the paper: 168 ms and 27 ms on its GPU); a 1-hectare map detected in
//! under 10 s on 2 cores.
//!
//! - `table1/{S}m_{R}/features` and `.../predict`: the paper's Table 1 grid
//!   (local map 5, 10, 20 m x 64, 128, 256 cells) on the densest local map of
//!   a simulated structured orchard; prediction on one thread. The network's
//!   weights do not change its speed, so each cell of the table runs a freshly
//!   initialised network of the shipped shape at that grid size.
//! - `depth/{blocks}/predict`: the backbone's depth at 10 m / 128 cells
//!   (basic blocks per stage C3, C4, C5: 1-1-1, the shipped 2-2-2 of the
//!   ResNet-18 class, and 3-4-6 of the ResNet-34 class), one thread.
//! - `detect/1ha`: the shipped detector on a 100 m x 100 m simulated orchard
//!   (encoding, network on both cores, decoding and suppression across tiles).
//!
//! `cargo bench -p orchard-core --bench detect`

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use orchard_core::bev::{encode_tile, tiles, BevParams};
use orchard_core::detect::net::Odn;
use orchard_core::detect::odn::{WeightsHeader, WEIGHTS_FORMAT};
use orchard_core::detect::{OdnConfig, OdnDetector, TreeDetector};
use orchard_core::ground::{classify_ground, CsfParams, TerrainModel};
use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
use orchard_core::PointCloud;

fn detector(size_m: f32, cells: usize) -> OdnDetector {
    detector_with(size_m, OdnConfig { cells, ..OdnConfig::default() })
}

fn detector_with(size_m: f32, config: OdnConfig) -> OdnDetector {
    let cells = config.cells;
    let bev = BevParams { tile_size_m: size_m, stride_m: size_m * 0.8, cells, ..BevParams::default() };
    let model = Odn::new(&config, &burn::tensor::Device::flex());
    let header = WeightsHeader { format: WEIGHTS_FORMAT.into(), config, bev, threshold: 0.3, nms_iou: 0.3, training: serde_json::Value::Null };
    OdnDetector::from_model(&model, header).expect("valid shape")
}

/// A 40 m structured orchard scanned, its terrain, and a one-thread pool
/// for prediction.
fn small_orchard() -> (PointCloud, TerrainModel, rayon::ThreadPool) {
    let scene = generate_scene(&SceneParams { size_m: [40.0, 40.0], ..SceneParams::new(Family::Structured, 1) }).expect("scene");
    let cloud = scan(&scene, &LidarParams::default()).expect("scan").cloud;
    let terrain = classify_ground(&cloud, &CsfParams::default()).expect("ground").terrain;
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    (cloud, terrain, one)
}

fn table1(c: &mut Criterion) {
    let (cloud, terrain, one) = small_orchard();
    let mut group = c.benchmark_group("table1");
    group.sample_size(10);
    for size in [5.0_f32, 10.0, 20.0] {
        for cells in [64usize, 128, 256] {
            let det = detector(size, cells);
            let params = det.header().bev;
            let all = tiles(&cloud, &params).expect("tiles");
            let dense = all
                .iter()
                .max_by_key(|t| cloud.points().filter(|p| t.contains(p[0], p[1])).count())
                .copied()
                .expect("a tile");
            // Only the tile's own points, as `encode_map` hands each tile
            // after binning (the binning is O(points) once per map).
            let keep: Vec<usize> = (0..cloud.len()).filter(|&i| dense.contains(cloud.x()[i], cloud.y()[i])).collect();
            let local = PointCloud::from_columns(
                keep.iter().map(|&i| cloud.x()[i]).collect(),
                keep.iter().map(|&i| cloud.y()[i]).collect(),
                keep.iter().map(|&i| cloud.z()[i]).collect(),
                None,
            )
            .expect("crop");
            group.bench_function(format!("{size}m_{cells}/features/{}_points", local.len()), |b| {
                b.iter(|| black_box(encode_tile(black_box(&local), Some(&terrain), &dense, &params).expect("encodes")));
            });
            let grid = encode_tile(&local, Some(&terrain), &dense, &params).expect("encodes");
            group.bench_function(format!("{size}m_{cells}/predict"), |b| {
                b.iter(|| one.install(|| black_box(det.predict(&[black_box(grid.data())]))));
            });
        }
    }
    group.finish();
}

fn depth(c: &mut Criterion) {
    let (cloud, terrain, one) = small_orchard();
    let mut group = c.benchmark_group("depth");
    group.sample_size(10);
    for blocks in [[1, 1, 1], [2, 2, 2], [3, 4, 6]] {
        let det = detector_with(10.0, OdnConfig { blocks, ..OdnConfig::default() });
        let params = det.header().bev;
        let tile = tiles(&cloud, &params).expect("tiles")[0];
        let grid = encode_tile(&cloud, Some(&terrain), &tile, &params).expect("encodes");
        group.bench_function(format!("{}-{}-{}/predict", blocks[0], blocks[1], blocks[2]), |b| {
            b.iter(|| one.install(|| black_box(det.predict(&[black_box(grid.data())]))));
        });
    }
    group.finish();
}

fn hectare(c: &mut Criterion) {
    let Ok(det) = OdnDetector::shipped() else {
        eprintln!("detect/1ha skipped: no shipped weights (run `orchard train`)");
        return;
    };
    let scene = generate_scene(&SceneParams::new(Family::Structured, 1)).expect("scene");
    let cloud = scan(&scene, &LidarParams::default()).expect("scan").cloud;
    let terrain = classify_ground(&cloud, &CsfParams::default()).expect("ground").terrain;
    let mut group = c.benchmark_group("detect");
    group.sample_size(10);
    group.bench_function(format!("1ha/{}_points", cloud.len()), |b| {
        b.iter(|| black_box(det.detect(black_box(&cloud), &terrain).expect("detects")));
    });
    group.finish();
}

criterion_group!(benches, table1, depth, hectare);
criterion_main!(benches);
