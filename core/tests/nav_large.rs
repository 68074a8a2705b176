//! The navigation graph on large blocks (issue 5): 215 m structured scenes
//! like the route benchmark's (about 1900 trees in about 50 rotated rows
//! whose ends follow the block's edges, vehicles and bins in the headlands).
//!
//! Every access point must reach every other one, for both profiles: the
//! directed graph is strongly connected over its access points.

use std::collections::{BTreeSet, VecDeque};

use orchard_core::graph::{build, GraphParams, NavGraph, NodeKind, VehicleProfile};
use orchard_core::rows::{find_rows, RowMap, RowParams, RowTree};
use orchard_core::semantic::Occupancy;
use orchard_core::synth::{generate_scene, Family, Scene, SceneParams};

/// A 215 m structured block like the benchmark's (`benches/route.rs` uses seed 11).
fn large_scene(seed: u64) -> Scene {
    generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, seed) }).expect("scene")
}

fn row_trees(s: &Scene) -> Vec<RowTree> {
    s.row_trees()
}

/// The simulator's traversable grid at `cell_m`, as an occupancy grid.
fn truth_grid(s: &Scene, cell_m: f32) -> Occupancy {
    s.traversable(cell_m).occupancy().expect("grid")
}

/// Nodes reachable from `from`, following edges forward or backward.
fn reach(g: &NavGraph, from: u32, forward: bool) -> Vec<bool> {
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); g.nodes.len()];
    for e in &g.edges {
        let (a, b) = if forward { (e.from, e.to) } else { (e.to, e.from) };
        adj[a as usize].push(b);
    }
    let mut seen = vec![false; g.nodes.len()];
    seen[from as usize] = true;
    let mut q = VecDeque::from([from]);
    while let Some(u) = q.pop_front() {
        for &v in &adj[u as usize] {
            if !seen[v as usize] {
                seen[v as usize] = true;
                q.push_back(v);
            }
        }
    }
    seen
}

/// Access points not reached from (forward) or not reaching (backward) the
/// first access point, with the corridors they lie in.
fn disconnected(g: &NavGraph) -> (usize, usize, BTreeSet<u32>, usize) {
    let access: Vec<u32> = g.nodes.iter().filter(|n| n.kind == NodeKind::Access).map(|n| n.id).collect();
    let (fwd, bwd) = (reach(g, access[0], true), reach(g, access[0], false));
    let mut corridors = BTreeSet::new();
    let (mut not_reached, mut not_reaching) = (0, 0);
    for &a in &access {
        let (f, b) = (fwd[a as usize], bwd[a as usize]);
        not_reached += usize::from(!f);
        not_reaching += usize::from(!b);
        if !(f && b) {
            corridors.extend(g.nodes[a as usize].corridor_id);
        }
    }
    (not_reached, not_reaching, corridors, access.len())
}

/// What is wrong with the graph of one block for one profile, if anything.
fn problem(s: &Scene, m: &RowMap, grid: &Occupancy, vehicle: VehicleProfile, label: &str) -> Option<String> {
    let g = build(m, &row_trees(s), Some(grid), [0.0; 3], &GraphParams { vehicle, ..GraphParams::default() }).expect("graph");
    let (not_reached, not_reaching, corridors, n) = disconnected(&g);
    (not_reached > 0 || not_reaching > 0).then(|| {
        format!(
            "{label} {:?}: of {n} access points, {not_reached} are not reached from and {not_reaching} do not reach access point 0; \
             corridors {corridors:?} of {}",
            vehicle.kind,
            m.corridors.len(),
        )
    })
}

/// Problems of one block, both profiles.
fn block_problems(seed: u64) -> Vec<String> {
    let s = large_scene(seed);
    let grid = truth_grid(&s, 0.1);
    let m = find_rows(&row_trees(&s), Some(&grid), &RowParams::default()).expect("rows");
    assert!(m.rows.len() >= 30 && s.trees.len() >= 1000, "seed {seed}: {} rows, {} trees: not a large block", m.rows.len(), s.trees.len());
    [VehicleProfile::differential_drive(), VehicleProfile::ackermann()]
        .into_iter()
        .filter_map(|vehicle| problem(&s, &m, &grid, vehicle, &format!("seed {seed}")))
        .collect()
}

/// Checks every block and reports all problems at once.
fn check_blocks(seeds: &[u64]) {
    let problems: Vec<String> = seeds.iter().flat_map(|&seed| block_problems(seed)).collect();
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The benchmark's block: a fragment of one row (trees its tracking
/// stepped over) made a row of its own, rows end far apart at the block's
/// edges, and the headland is cut at a corner.
#[test]
fn every_access_point_reaches_every_other_on_the_bench_block() {
    check_blocks(&[11]);
}

#[test]
fn every_access_point_reaches_every_other_on_more_large_blocks() {
    check_blocks(&[14, 15]);
}

/// Blocks whose rows meet the block's edge at a slant, so corridors end in a
/// shallow wedge of headland: on 12 and 13 a lane runs into the edge past
/// the row beside it (once with its end inside a crown, when the centre line
/// followed a drifting extension of the shorter row); on 21 a bin stands at
/// a corridor's end, so its turn-around point lies off to the side.
#[test]
fn every_access_point_reaches_every_other_on_corner_heavy_blocks() {
    check_blocks(&[12, 13, 21]);
}
