//! Route queries on a 2000-tree orchard graph (p50 / p99 per query), and a
//! baseline: grid A* over the 0.1 m traversability grid for the same
//! start/goal pairs, with the ratio and how often the grid path breaks the
//! rules (crosses a row, ends more than 5 degrees off the goal heading,
//! drives against a one-way aisle).
//!
//! `cargo bench -p orchard-core --bench route`

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use orchard_core::graph::{dubins::wrap, GraphParams, NavGraph, NodeKind, Pose, VehicleProfile};
use orchard_core::route::{Goal, RouteQuery, Router};
use orchard_core::rows::RowParams;
use orchard_core::semantic::{CellState, Occupancy};
use orchard_core::synth::{generate_scene, Family, Scene, SceneParams};
use rand::{RngExt as _, SeedableRng as _};

struct Setup {
    scene: Scene,
    grid: Occupancy,
    router: Router,
    queries: Vec<RouteQuery>,
}

fn setup(vehicle: VehicleProfile) -> Setup {
    let scene = generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, 11) }).expect("scene");
    let nav = scene.truth_nav(0.1, &RowParams::default(), &GraphParams { vehicle, ..GraphParams::default() }).expect("graph");
    let (grid, rows, graph) = (nav.grid, nav.rows, nav.graph);
    let access: Vec<Pose> = graph.nodes.iter().filter(|n| n.kind == NodeKind::Access).map(|n| n.pose).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let queries = (0..500)
        .map(|_| {
            let a = access[rng.random_range(0..access.len())];
            let b = access[rng.random_range(0..access.len())];
            let start = Pose::new(a.x - 0.3 * a.heading.cos(), a.y - 0.3 * a.heading.sin(), a.heading);
            RouteQuery { start, goal: Goal::Pose(b) }
        })
        .collect();
    eprintln!("{} trees, {} rows, {} nodes, {} edges", scene.trees.len(), rows.rows.len(), graph.nodes.len(), graph.edges.len());
    Setup { scene, grid, router: Router::new(graph), queries }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, clippy::cast_precision_loss, reason = "indices")]
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// 8-connected A* over free cells; returns the cell path.
fn grid_astar(grid: &Occupancy, a: [f32; 2], b: [f32; 2]) -> Option<Vec<usize>> {
    let (w, h) = (grid.width(), grid.height());
    let (s, t) = (grid.index(a[0], a[1])?, grid.index(b[0], b[1])?);
    let cells = grid.cells();
    let mut g = vec![f32::INFINITY; w * h];
    let mut parent = vec![usize::MAX; w * h];
    let mut heap = BinaryHeap::new();
    let hxy = |c: usize| {
        let (dx, dy) = ((c % w) as f32 - (t % w) as f32, (c / w) as f32 - (t / w) as f32);
        dx.hypot(dy)
    };
    g[s] = 0.0;
    heap.push(Reverse((hxy(s).to_bits(), s)));
    while let Some(Reverse((_, u))) = heap.pop() {
        if u == t {
            let mut path = vec![t];
            let mut c = t;
            while parent[c] != usize::MAX {
                c = parent[c];
                path.push(c);
            }
            path.reverse();
            return Some(path);
        }
        let (ux, uy) = ((u % w) as i64, (u / w) as i64);
        for (dx, dy, cost) in [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0), (1, 1, std::f32::consts::SQRT_2), (1, -1, std::f32::consts::SQRT_2), (-1, 1, std::f32::consts::SQRT_2), (-1, -1, std::f32::consts::SQRT_2)] {
            let (vx, vy) = (ux + dx, uy + dy);
            if vx < 0 || vy < 0 || vx >= w as i64 || vy >= h as i64 {
                continue;
            }
            let v = vy as usize * w + vx as usize;
            if cells[v] != CellState::Free && v != t {
                continue;
            }
            let c = g[u] + cost;
            if c < g[v] {
                g[v] = c;
                parent[v] = u;
                heap.push(Reverse(((c + hxy(v)).to_bits(), v)));
            }
        }
    }
    None
}

fn seg_cross(a: [f32; 2], b: [f32; 2], c: [f32; 2], d: [f32; 2]) -> bool {
    let o = |p: [f32; 2], q: [f32; 2], r: [f32; 2]| (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
    o(c, d, a) * o(c, d, b) < 0.0 && o(a, b, c) * o(a, b, d) < 0.0
}

/// Whether a grid path breaks the rules a graph route keeps.
fn grid_path_breaks_rules(s: &Setup, graph: &NavGraph, path: &[usize], goal: Pose) -> bool {
    let (w, r, o) = (s.grid.width(), s.grid.resolution(), s.grid.origin());
    let pts: Vec<[f32; 2]> = path.iter().map(|&c| [o[0] + ((c % w) as f32 + 0.5) * r, o[1] + ((c / w) as f32 + 0.5) * r]).collect();
    let crosses = s.scene.rows.iter().any(|row| row.polyline.windows(2).any(|l| pts.windows(2).any(|q| seg_cross(q[0], q[1], l[0], l[1]))));
    let n = pts.len();
    let heading_off = n >= 6 && {
        let (a, b) = (pts[n - 6], pts[n - 1]);
        wrap((b[1] - a[1]).atan2(b[0] - a[0]) - goal.heading).abs() > 5f32.to_radians()
    };
    // Against a one-way aisle: a step inside a one-way lane running the wrong way.
    let against = graph.lanes.iter().filter(|l| l.forward != l.backward).any(|lane| {
        pts.windows(6).step_by(6).any(|q| {
            let (a, b) = (q[0], q[5]);
            let d = orchard_core::rows::polyline_dist(a, &lane.centreline);
            if d > 0.3 {
                return false;
            }
            let along = (b[0] - a[0]) * graph.direction[0] + (b[1] - a[1]) * graph.direction[1];
            (along > 0.3 && !lane.forward) || (along < -0.3 && !lane.backward)
        })
    });
    crosses || heading_off || against
}

fn bench(c: &mut Criterion) {
    for (name, vehicle) in [("diff_drive", VehicleProfile::differential_drive()), ("ackermann", VehicleProfile::ackermann())] {
        let s = setup(vehicle);
        let mut buf = s.router.buffers();
        // Per-query latency over all pairs, several passes.
        let mut times = Vec::new();
        let mut ok = 0;
        let mut reasons = std::collections::BTreeMap::new();
        for _ in 0..5 {
            for q in &s.queries {
                let t = Instant::now();
                let r = s.router.route(black_box(q), &mut buf);
                times.push(t.elapsed().as_secs_f64() * 1e6);
                ok += usize::from(r.is_ok());
                if let Err(e) = r {
                    *reasons.entry(format!("{e:?}").split([' ', '{', '(']).next().unwrap_or("").to_owned()).or_insert(0usize) += 1;
                }
            }
        }
        println!("route {name}: refusals by reason (5 passes) {reasons:?}");
        let (p50, p99) = (percentile(&mut times, 0.5), percentile(&mut times, 0.99));
        println!("route {name}: {} queries, {} answered, p50 {p50:.1} us, p99 {p99:.1} us", times.len(), ok / 5);
        // Baseline: grid A* on the first 40 pairs.
        let mut grid_times = Vec::new();
        let mut broken = 0;
        let mut found = 0;
        for q in s.queries.iter().take(40) {
            let Goal::Pose(goal) = q.goal else { continue };
            let t = Instant::now();
            let path = grid_astar(&s.grid, [q.start.x, q.start.y], [goal.x, goal.y]);
            grid_times.push(t.elapsed().as_secs_f64() * 1e6);
            if let Some(p) = path {
                found += 1;
                broken += usize::from(grid_path_breaks_rules(&s, s.router.graph(), &p, goal));
            }
        }
        let g50 = percentile(&mut grid_times, 0.5);
        println!("grid A* {name} (0.1 m): p50 {g50:.0} us = {:.0}x the graph route; {broken} of {found} grid paths break the rules", g50 / p50);
        let mut i = 0;
        c.bench_function(&format!("route_query_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % s.queries.len();
                black_box(s.router.route(&s.queries[i], &mut buf).is_ok())
            });
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
