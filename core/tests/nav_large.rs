//! The navigation graph on a large block (issue 5): the route benchmark's
//! 215 m structured scene, about 1900 trees in about 50 rotated rows whose
//! ends follow the block's edges, with vehicles and bins in the headlands.
//!
//! Every access point must reach every other one, for both profiles: the
//! directed graph is strongly connected over its access points.

use std::collections::{BTreeSet, VecDeque};

use orchard_core::graph::{build, GraphParams, NavGraph, NodeKind, VehicleProfile};
use orchard_core::rows::{find_rows, RowMap, RowParams, RowTree};
use orchard_core::semantic::{CellState, Occupancy};
use orchard_core::synth::{generate_scene, Family, Scene, SceneParams};

/// The benchmark's block (`benches/route.rs`): same size, family and seed.
fn bench_scene() -> Scene {
    generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, 11) }).expect("scene")
}

fn row_trees(s: &Scene) -> Vec<RowTree> {
    s.trees.iter().map(|t| RowTree { id: t.id, xy: t.trunk, crown_diameter_m: t.crown_diameter_m }).collect()
}

/// The simulator's traversable grid at `cell_m`, as an occupancy grid.
fn truth_grid(s: &Scene, cell_m: f32) -> Occupancy {
    let t = s.traversable(cell_m);
    let g = &t.grid;
    let cells = t.cells.iter().flat_map(|r| r.bytes().map(|b| if b == b'1' { CellState::Free } else { CellState::Occupied })).collect();
    Occupancy::from_cells(g.origin, g.cell_m, g.cols, g.rows, cells, Vec::new()).expect("grid")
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

fn check(s: &Scene, m: &RowMap, grid: &Occupancy, vehicle: VehicleProfile, label: &str) {
    let g = build(m, &row_trees(s), Some(grid), [0.0; 3], &GraphParams { vehicle, ..GraphParams::default() }).expect("graph");
    let (not_reached, not_reaching, corridors, n) = disconnected(&g);
    assert!(
        not_reached == 0 && not_reaching == 0,
        "{label} {:?}: of {n} access points, {not_reached} are not reached from and {not_reaching} do not reach access point 0; \
         corridors {corridors:?} of {}",
        vehicle.kind,
        m.corridors.len(),
    );
}

#[test]
fn every_access_point_reaches_every_other_on_the_bench_block() {
    let s = bench_scene();
    let grid = truth_grid(&s, 0.1);
    let m = find_rows(&row_trees(&s), Some(&grid), &RowParams::default()).expect("rows");
    assert!(m.rows.len() >= 40 && s.trees.len() >= 1500, "{} rows, {} trees: not the large block", m.rows.len(), s.trees.len());
    for vehicle in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
        check(&s, &m, &grid, vehicle, "bench block");
    }
}

#[test]
fn zz_diag() {
    let s = bench_scene();
    let grid = truth_grid(&s, 0.1);
    let m = find_rows(&row_trees(&s), Some(&grid), &RowParams::default()).expect("rows");
    eprintln!("rect bounds {:?} dir {:?} rows {} corridors {}", grid.bounds(), m.direction, m.rows.len(), m.corridors.len());
    for vehicle in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
        let g = build(&m, &row_trees(&s), Some(&grid), [0.0; 3], &GraphParams { vehicle, ..GraphParams::default() }).expect("graph");
        let (a, b, c, n) = disconnected(&g);
        eprintln!("{:?}: {a} {b} of {n}, corridors {c:?}", vehicle.kind);
        let mut outd = vec![0; g.nodes.len()];
        let mut ind = vec![0; g.nodes.len()];
        for e in &g.edges {
            outd[e.from as usize] += 1;
            ind[e.to as usize] += 1;
        }
        for nd in g.nodes.iter().filter(|n| n.kind == NodeKind::CorridorEnd) {
            let k = nd.corridor_id.unwrap() as usize;
            let c = &m.corridors[k];
            if outd[nd.id as usize] == 0 || ind[nd.id as usize] == 0 {
                let e = if (c.ends[0].point[0] - nd.pose.x).hypot(c.ends[0].point[1] - nd.pose.y) < 0.01 { 0 } else { 1 };
                let tps = g.nodes.iter().filter(|t| t.kind == NodeKind::TurnAround && t.corridor_id == Some(k as u32) && (t.pose.x - nd.pose.x).hypot(t.pose.y - nd.pose.y) < 30.0).count();
                let rowends: Vec<_> = [c.right_row, c.left_row].into_iter().flatten().map(|r| { let pl = &m.rows[r as usize].polyline; if e == 0 { pl[0] } else { pl[pl.len() - 1] } }).collect();
                eprintln!("  corr {k} end {e} at ({:.1},{:.1}) out {} in {} width {:.2} depth {:.2} tps {tps} row ends {rowends:?}", nd.pose.x, nd.pose.y, outd[nd.id as usize], ind[nd.id as usize], c.width_m, c.ends[e].headland_depth_m);
            }
        }
    }
}
