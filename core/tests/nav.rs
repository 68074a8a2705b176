//! Rows, the navigation graph and routes on simulator orchards (issue 5).
//!
//! Rows, graph and route tests use the simulator's truth tree positions and
//! its traversable grid, so detection quality does not matter; one test
//! runs the whole pipeline on a small scanned scene.

use std::collections::{HashMap, HashSet, VecDeque};
use std::f32::consts::PI;

use orchard_core::graph::{build, dubins::wrap, EdgeClass, GraphParams, NavGraph, NodeKind, Piece, Pose, Side, VehicleKind, VehicleProfile};
use orchard_core::pipeline::{process, ProcessParams, Stage};
use orchard_core::route::{End, Goal, Route, RouteError, RouteQuery, Router};
use orchard_core::rows::{find_rows, polyline_dist, rows_from_lines, RowError, RowMap, RowParams, RowTree};
use orchard_core::semantic::Occupancy;
use orchard_core::synth::{generate_scene, scan, Family, LidarParams, Scene, SceneParams};

fn scene(family: Family, seed: u64) -> Scene {
    generate_scene(&SceneParams::new(family, seed)).expect("valid scene")
}

fn row_trees(s: &Scene) -> Vec<RowTree> {
    s.row_trees()
}

/// The simulator's traversable grid as an occupancy grid.
fn truth_grid(s: &Scene) -> Occupancy {
    s.traversable(0.25).occupancy().expect("grid")
}

/// Truth rows with at least `min` trees.
fn truth_rows(s: &Scene, min: usize) -> Vec<&orchard_core::synth::truth::RowTruth> {
    s.rows.iter().filter(|r| r.tree_ids.len() >= min).collect()
}

fn rows_of(s: &Scene) -> RowMap {
    find_rows(&row_trees(s), Some(&truth_grid(s)), &RowParams::default()).expect("rows")
}

/// Every found row matches one truth row: most of its trees, and its line
/// within `tol` metres of the truth line on average.
fn check_rows_match(s: &Scene, m: &RowMap, tol: f32, label: &str) {
    let truth = truth_rows(s, RowParams::default().min_trees_per_row);
    assert_eq!(m.rows.len(), truth.len(), "{label}: {} rows found, truth has {}", m.rows.len(), truth.len());
    let row_of: HashMap<u32, u32> = s.trees.iter().filter_map(|t| t.row.map(|r| (t.id, r))).collect();
    let mut used = HashSet::new();
    for r in &m.rows {
        let mut votes: HashMap<u32, usize> = HashMap::new();
        for t in &r.tree_ids {
            *votes.entry(row_of[t]).or_default() += 1;
        }
        let (&best, &n) = votes.iter().max_by_key(|(_, n)| **n).expect("trees");
        assert!(n * 10 >= r.tree_ids.len() * 9, "{label}: row {} mixes truth rows {votes:?}", r.id);
        assert!(used.insert(best), "{label}: truth row {best} found twice");
        let line = &s.rows[best as usize].polyline;
        let mean = r.polyline.iter().map(|&p| polyline_dist(p, line)).sum::<f32>() / r.polyline.len() as f32;
        assert!(mean < tol, "{label}: row {} is {mean:.2} m from truth row {best} on average", r.id);
    }
}

#[test]
fn rows_are_found_on_every_family_with_rows() {
    for family in [Family::Structured, Family::Trellis, Family::Greenhouse, Family::Upland] {
        for seed in 1..=3 {
            let s = scene(family, seed);
            let m = rows_of(&s);
            check_rows_match(&s, &m, 0.3, &format!("{family} seed {seed}"));
            let spacing = m.spacing_m.expect("spacing");
            let truth = s.layout.row_spacing_m.expect("truth spacing");
            assert!((spacing - truth).abs() < 0.1 * truth, "{family} {seed}: spacing {spacing} vs {truth}");
            // Ordered across the block.
            let n = [-m.direction[1], m.direction[0]];
            let off: Vec<f32> = m.rows.iter().map(|r| r.polyline.iter().map(|p| p[0] * n[0] + p[1] * n[1]).sum::<f32>() / r.polyline.len() as f32).collect();
            assert!(off.windows(2).all(|w| w[0] < w[1]), "{family} {seed}: not ordered {off:?}");
        }
    }
}

/// A block of `rows` rows drawn here: heading, curve, jitter and missing trees.
fn synthetic(rows: usize, heading: f32, amp: f32, jitter: f32, missing: f32, seed: u64) -> (Vec<RowTree>, Vec<Vec<u32>>) {
    use rand::{RngExt as _, SeedableRng as _};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (s, c) = heading.sin_cos();
    let (mut trees, mut truth) = (Vec::new(), Vec::new());
    for r in 0..rows {
        let mut ids = Vec::new();
        for k in 0..30 {
            if rng.random::<f32>() < missing {
                continue;
            }
            let u = k as f32 * 3.0 + rng.random_range(-jitter..=jitter);
            let v = r as f32 * 5.5 + amp * (u / 90.0 * std::f32::consts::TAU).sin() + rng.random_range(-jitter..=jitter);
            let id = trees.len() as u32;
            trees.push(RowTree { id, xy: [u * c - v * s, u * s + v * c], crown_diameter_m: 3.0 });
            ids.push(id);
        }
        truth.push(ids);
    }
    (trees, truth)
}

#[test]
fn rows_survive_missing_trees_jitter_any_heading_and_curves() {
    for (k, heading_deg) in [0.0f32, 23.0, 47.0, 90.0, 131.0, 179.0].into_iter().enumerate() {
        for (amp, jitter, missing) in [(0.0, 0.0, 0.0), (0.0, 0.25, 0.15), (2.0, 0.15, 0.1)] {
            let (trees, truth) = synthetic(8, heading_deg.to_radians(), amp, jitter, missing, k as u64);
            let m = find_rows(&trees, None, &RowParams::default()).expect("rows");
            let label = format!("heading {heading_deg} amp {amp} jitter {jitter} missing {missing}");
            assert_eq!(m.rows.len(), 8, "{label}");
            for (r, t) in m.rows.iter().zip(&truth) {
                let mut a = r.tree_ids.clone();
                a.sort_unstable();
                // The order across the block may run either way.
                let same = &a == t || m.rows.iter().any(|other| {
                    let mut b = other.tree_ids.clone();
                    b.sort_unstable();
                    &b == t
                });
                assert!(same, "{label}: row {} = {a:?} matches no truth row; truth {truth:?}", r.id);
            }
        }
    }
}

#[test]
fn user_row_lines_build_rows_for_trees_without_a_pattern() {
    // Two short, uneven rows the Hough finder would need more trees for.
    let pts = [[0.0, 0.0], [3.1, 0.2], [6.0, -0.1], [0.0, 6.0], [2.9, 6.3], [6.2, 5.8]];
    let trees: Vec<RowTree> = pts.iter().enumerate().map(|(i, &xy)| RowTree { id: i as u32, xy, crown_diameter_m: 2.0 }).collect();
    assert!(matches!(find_rows(&trees, None, &RowParams::default()), Err(RowError::NoRows { .. })));
    let lines = vec![vec![[-1.0, 0.0], [7.0, 0.0]], vec![[-1.0, 6.0], [7.0, 6.0]]];
    let m = rows_from_lines(&trees, &lines, None, &RowParams::default()).expect("rows");
    assert_eq!(m.rows.len(), 2);
    assert_eq!(m.rows[0].tree_ids, vec![0, 1, 2]);
    let g = build(&m, &trees, None, [0.0; 3], &GraphParams::default()).expect("graph");
    assert_eq!(g.nodes.iter().filter(|n| n.kind == NodeKind::Access).count() % 12, 0);
}

#[test]
fn no_trees_and_nan_trees_are_typed_errors() {
    assert_eq!(find_rows(&[], None, &RowParams::default()), Err(RowError::NoTrees));
    let t = [RowTree { id: 0, xy: [f32::NAN, 0.0], crown_diameter_m: 1.0 }];
    assert!(matches!(find_rows(&t, None, &RowParams::default()), Err(RowError::NonFiniteTree { index: 0, .. })));
}

fn graph_of(s: &Scene, vehicle: VehicleProfile) -> (NavGraph, RowMap) {
    let grid = truth_grid(s);
    let m = find_rows(&row_trees(s), Some(&grid), &RowParams::default()).expect("rows");
    let g = build(&m, &row_trees(s), Some(&grid), [0.0; 3], &GraphParams { vehicle, ..GraphParams::default() }).expect("graph");
    (g, m)
}

fn reachable(g: &NavGraph, from: u32) -> Vec<bool> {
    let mut out: Vec<Vec<u32>> = vec![Vec::new(); g.nodes.len()];
    for e in &g.edges {
        out[e.from as usize].push(e.to);
    }
    let mut seen = vec![false; g.nodes.len()];
    let mut q = VecDeque::from([from]);
    seen[from as usize] = true;
    while let Some(u) = q.pop_front() {
        for &v in &out[u as usize] {
            if !seen[v as usize] {
                seen[v as usize] = true;
                q.push_back(v);
            }
        }
    }
    seen
}

#[test]
fn graph_invariants_hold_for_both_profiles() {
    for family in [Family::Structured, Family::Greenhouse, Family::Trellis] {
        for vehicle in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
            let s = scene(family, 2);
            let (g, m) = graph_of(&s, vehicle);
            let label = format!("{family} {:?}", vehicle.kind);
            // Two access points per tree in a row, one per side, per lane.
            for r in &m.rows {
                for &t in &r.tree_ids {
                    for side in [Side::Left, Side::Right] {
                        assert!(g.access_nodes(t, side).count() >= 1, "{label}: tree {t} has no {side:?} access point");
                    }
                }
            }
            // Ids are unique across nodes and edges; edges join existing nodes.
            let n = g.nodes.len() as u32;
            for (i, e) in g.edges.iter().enumerate() {
                assert_eq!(e.id, n + i as u32);
                assert!(e.from < n && e.to < n);
                assert!(e.length_m >= 0.0 && e.cost_s > 0.0 || e.length_m == 0.0, "{label}: edge {e:?}");
                let (a, b) = (g.nodes[e.from as usize], g.nodes[e.to as usize]);
                if e.class == EdgeClass::Aisle {
                    assert_eq!(a.corridor_id, b.corridor_id, "{label}: aisle edge leaves its corridor");
                    let d = [b.pose.x - a.pose.x, b.pose.y - a.pose.y];
                    let l = d[0].hypot(d[1]);
                    if l > 0.3 {
                        assert!((d[0] * a.pose.heading.cos() + d[1] * a.pose.heading.sin()) / l > 0.8, "{label}: aisle edge against its heading");
                    }
                }
                for p in &e.geometry {
                    if let Piece::Pivot { .. } = p {
                        assert_eq!(vehicle.kind, VehicleKind::DifferentialDrive, "{label}: Ackermann pivots");
                        assert!(e.class == EdgeClass::Turn && a.kind == NodeKind::TurnAround, "{label}: pivot away from a turn-around point");
                    }
                }
            }
            // Corridors beside each row run opposite ways (or two ways): every row has a loop.
            for r in &m.rows {
                let (right, left) = (&g.lanes[r.id as usize], &g.lanes[r.id as usize + 1]);
                assert!((right.forward && left.backward) || (right.backward && left.forward), "{label}: row {} has no loop", r.id);
            }
            // Every access point reaches every other.
            let access: Vec<u32> = g.nodes.iter().filter(|n| n.kind == NodeKind::Access).map(|n| n.id).collect();
            let seen = reachable(&g, access[0]);
            let missed = access.iter().filter(|&&a| !seen[a as usize]).count();
            assert_eq!(missed, 0, "{label}: {missed} of {} access points unreachable", access.len());
            // The GeoJSON has every node and edge with the fields Nav2 reads.
            let json = g.to_geojson();
            let f = json["features"].as_array().expect("features");
            assert_eq!(f.len(), g.nodes.len() + g.edges.len());
            assert!(f[0]["properties"]["metadata"]["heading"].is_number() && f[0]["properties"]["metadata"]["kind"].is_string());
            let e = &f[g.nodes.len()]["properties"];
            assert!(e["startid"].is_number() && e["endid"].is_number() && e["cost"].is_number() && e["metadata"]["class"].is_string() && e["metadata"]["speed"].is_number());
        }
    }
}

/// Headland segments between neighbouring turn-around points (the edges
/// along a headland: no corridor of their own), as (from, to) points.
fn along_headland(g: &NavGraph) -> Vec<([f32; 2], [f32; 2])> {
    along_headland_by_corridor(g).into_iter().map(|(_, s)| s).collect()
}

/// [`along_headland`] with the corridors of the two ends' turn-around points.
fn along_headland_by_corridor(g: &NavGraph) -> Vec<((Option<u32>, Option<u32>), ([f32; 2], [f32; 2]))> {
    g.edges
        .iter()
        .filter(|e| e.class == EdgeClass::Headland && e.corridor_id.is_none())
        .map(|e| {
            let (a, b) = (g.nodes[e.from as usize], g.nodes[e.to as usize]);
            ((a.corridor_id, b.corridor_id), ([a.pose.x, a.pose.y], [b.pose.x, b.pose.y]))
        })
        .collect()
}

fn point_segment(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let t = (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / (d[0] * d[0] + d[1] * d[1]).max(1e-9)).clamp(0.0, 1.0);
    (p[0] - a[0] - t * d[0]).hypot(p[1] - a[1] - t * d[1])
}

#[test]
fn a_deep_headland_gets_a_lane_each_way_and_a_shallow_one_keeps_one() {
    let vehicle = VehicleProfile::differential_drive();
    let gap = 2.0 * vehicle.pivot_radius_m() + orchard_core::graph::HEADLAND_LANE_GAP_M;
    let mid = |s: &([f32; 2], [f32; 2])| [0.5 * (s.0[0] + s.1[0]), 0.5 * (s.0[1] + s.1[1])];
    // For each stretch between two corridors' turn-around points, the way
    // back between the same two (the nearer, if both ends of the block have
    // one): how far apart the two lie, and on which side (positive: left).
    let spacing = |segs: &[((Option<u32>, Option<u32>), ([f32; 2], [f32; 2]))]| -> Vec<f32> {
        segs.iter()
            .map(|(c, s)| {
                let m = mid(s);
                let back = segs
                    .iter()
                    .filter(|(o, _)| o.0 == c.1 && o.1 == c.0)
                    .map(|(_, o)| o)
                    .min_by(|a, b| {
                        let (ma, mb) = (mid(a), mid(b));
                        (ma[0] - m[0]).hypot(ma[1] - m[1]).total_cmp(&(mb[0] - m[0]).hypot(mb[1] - m[1]))
                    })
                    .unwrap_or_else(|| panic!("no way back along {s:?}"));
                let apart = [point_segment(s.0, back.0, back.1), point_segment(s.1, back.0, back.1), point_segment(back.0, s.0, s.1), point_segment(back.1, s.0, s.1)].into_iter().fold(f32::INFINITY, f32::min);
                let (d, q) = ([s.1[0] - s.0[0], s.1[1] - s.0[1]], mid(back));
                let left = d[0] * (q[1] - m[1]) - d[1] * (q[0] - m[0]);
                if left < 0.0 { -apart } else { apart }
            })
            .collect()
    };
    // The default 7 m headland: two one-way lanes a vehicle pass apart, the
    // other way always on the left (right-hand traffic); one lane asked for,
    // both ways share one line.
    let s = scene(Family::Structured, 2);
    let grid = truth_grid(&s);
    let m = find_rows(&row_trees(&s), Some(&grid), &RowParams::default()).expect("rows");
    for lanes in [2u8, 1] {
        let g = build(&m, &row_trees(&s), Some(&grid), [0.0; 3], &GraphParams { vehicle, headland_lanes: lanes, ..GraphParams::default() }).expect("graph");
        let segs = along_headland_by_corridor(&g);
        assert!(segs.len() >= 2 * (m.corridors.len() - 1), "{lanes} lanes: {} headland segments for {} corridors", segs.len(), m.corridors.len());
        // A stretch has two lanes (the way back on the left, a lane apart)
        // or one (both ways on one line): an obstacle in the headland, or
        // rows ending too close to the block's edge, keep one lane there.
        let mut two = 0;
        for ((_, seg), apart) in segs.iter().zip(spacing(&segs)) {
            let is_two = apart > 0.8 * gap;
            assert!(is_two || apart.abs() < 0.05, "{lanes} lanes: segment {seg:?} has the way back {apart:.2} m to its left, expected 0 or about {gap:.2}");
            two += usize::from(is_two);
        }
        eprintln!("{lanes} lanes: {two} of {} headland segments have a lane of their own", segs.len());
        if lanes == 2 {
            assert!(2 * two >= segs.len(), "two lanes on only {two} of {} headland segments", segs.len());
        } else {
            assert_eq!(two, 0);
        }
        let seen = reachable(&g, g.nodes.iter().find(|n| n.kind == NodeKind::Access).expect("access").id);
        let lost: Vec<_> = g.nodes.iter().filter(|n| !seen[n.id as usize]).map(|n| (n.kind, n.pose.x, n.pose.y, n.pose.heading)).collect();
        assert!(lost.is_empty(), "{lanes} lanes: {} nodes unreachable: {lost:?}", lost.len());
    }
    // A 4 m headland has no room for a second lane: one line both ways.
    let shallow = generate_scene(&SceneParams { headland_m: 4.0, ..SceneParams::new(Family::Structured, 2) }).expect("scene");
    let (g, _) = graph_of(&shallow, vehicle);
    let segs = along_headland(&g);
    assert!(!segs.is_empty());
    assert!(segs.iter().all(|s| along_headland(&g).iter().any(|o| o.0 == s.1 && o.1 == s.0)), "a 4 m headland got two lanes");
    // Neither 0 nor 3 lanes.
    for lanes in [0u8, 3] {
        let e = build(&m, &row_trees(&s), Some(&grid), [0.0; 3], &GraphParams { vehicle, headland_lanes: lanes, ..GraphParams::default() }).expect_err("lanes");
        assert!(e.to_string().contains("headland_lanes"), "{e}");
    }
}

/// The corridors whose aisles a route drives along.
fn aisles_of(g: &NavGraph, route: &Route) -> HashSet<u32> {
    route.edge_ids.iter().map(|&id| &g.edges[(id as usize) - g.nodes.len()]).filter(|e| e.class == EdgeClass::Aisle).filter_map(|e| e.corridor_id).collect()
}

#[test]
fn an_ackermann_vehicle_crosses_the_block_along_the_headland() {
    let vehicle = VehicleProfile::ackermann();
    for seed in [1, 2] {
        let s = scene(Family::Structured, seed);
        let (g, m) = graph_of(&s, vehicle);
        let label = format!("structured {seed}");
        // Lanes along both headlands: a headland edge between the points of
        // neighbouring corridors, both ways, at nearly every corridor.
        let along = g.edges.iter().filter(|e| e.class == EdgeClass::Headland).count();
        assert!(along >= 2 * 2 * (m.corridors.len() - 1) * 3 / 4, "{label}: {along} headland edges for {} corridors", m.corridors.len());
        // A lane point is passed straight: every path to or from one runs
        // straight there, so no vehicle turns through it.
        for e in &g.edges {
            let straight = |p: Option<&Piece>| matches!(p, Some(l @ Piece::Line { .. }) if l.length() >= 0.45);
            if g.nodes[e.to as usize].kind == NodeKind::TurnAround {
                assert!(straight(e.geometry.last()), "{label}: edge {} turns into its lane point", e.id);
            }
            if g.nodes[e.from as usize].kind == NodeKind::TurnAround {
                assert!(straight(e.geometry.first()), "{label}: edge {} turns out of its lane point", e.id);
            }
        }
        // From a tree in the first row to one in the last, and back, either
        // side of each: the start's aisle, one more to change ends of the
        // block, the goal's, and at most one detour (an obstacle in the
        // headland cuts a lane). Weaving round the rows through aisles, as
        // without lanes, takes an aisle per three corridors crossed: seven
        // or more here.
        let router = Router::new(g.clone());
        let mut buf = router.buffers();
        let (first, last) = (&m.rows[0], &m.rows[m.rows.len() - 1]);
        for (from, to) in [(first, last), (last, first)] {
            for (sa, sb) in [(Side::Left, Side::Left), (Side::Left, Side::Right), (Side::Right, Side::Left), (Side::Right, Side::Right)] {
                let a = access(&g, from.tree_ids[from.tree_ids.len() / 2], sa);
                let goal = access(&g, to.tree_ids[to.tree_ids.len() / 2], sb);
                let start = Pose::new(a.x - 0.5 * a.heading.cos(), a.y - 0.5 * a.heading.sin(), a.heading);
                let case = format!("{label}: row {} {sa:?} to row {} {sb:?}", from.id, to.id);
                let route = router.route(&RouteQuery { start, goal: Goal::Pose(goal) }, &mut buf).unwrap_or_else(|e| panic!("{case}: {e}"));
                check_route(&s, &route, start, goal, &case);
                let aisles = aisles_of(&g, &route);
                assert!(aisles.len() <= 4, "{case}: drives {} aisles {aisles:?}, {:.0} m", aisles.len(), route.length_m);
            }
        }
    }
}

/// Where the geometry ends, driven from `start`.
fn end_pose(route: &Route, start: Pose) -> Pose {
    route.geometry.iter().fold(start, |p, piece| piece.end_pose(p.heading))
}

fn seg_cross(a: [f32; 2], b: [f32; 2], c: [f32; 2], d: [f32; 2]) -> bool {
    let o = |p: [f32; 2], q: [f32; 2], r: [f32; 2]| (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
    let (d1, d2, d3, d4) = (o(c, d, a), o(c, d, b), o(a, b, c), o(a, b, d));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// The rules every route must keep, against the simulator's truth.
fn check_route(s: &Scene, route: &Route, start: Pose, goal: Pose, label: &str) {
    let mut pts = Vec::new();
    for p in &route.geometry {
        p.sample(0.1, &mut pts);
    }
    // Never across a tree row (the truth centre line, gaps included).
    for r in &s.rows {
        for w in r.polyline.windows(2) {
            for q in pts.windows(2) {
                assert!(!seg_cross(q[0], q[1], w[0], w[1]), "{label}: crosses row {} near {:?}", r.id, q[0]);
            }
        }
    }
    // Never through a trunk.
    for t in &s.trees {
        for p in &pts {
            assert!((p[0] - t.trunk[0]).hypot(p[1] - t.trunk[1]) > 0.5, "{label}: drives through tree {} at {p:?}", t.id);
        }
    }
    // Never pivots inside an aisle: a pivot's foot on the nearest row is one of the row's ends.
    for p in &route.geometry {
        if let Piece::Pivot { at, .. } = p {
            let r = s.rows.iter().min_by(|a, b| polyline_dist(*at, &a.polyline).total_cmp(&polyline_dist(*at, &b.polyline))).expect("rows");
            let (first, last) = (r.polyline[0], r.polyline[r.polyline.len() - 1]);
            let to_end = polyline_dist(*at, &[first]).min(polyline_dist(*at, &[last]));
            assert!(to_end <= polyline_dist(*at, &r.polyline) + 0.05, "{label}: pivot at {at:?} beside row {}", r.id);
        }
    }
    // Starts at the start and ends within 0.1 m and 5 degrees of the goal.
    let e = end_pose(route, start);
    assert!((e.x - goal.x).hypot(e.y - goal.y) < 0.1, "{label}: ends at {e:?}, goal {goal:?}");
    assert!(wrap(e.heading - goal.heading).abs() < 5f32.to_radians(), "{label}: ends heading {}, goal {}", e.heading, goal.heading);
    assert!(route.length_m > 0.0 && route.time_s > 0.0);
    assert_eq!(route.edge_ids.len() + 1, route.node_ids.len().max(1));
}

/// The access pose of `tree` on `side` whose lane heading is closest to `heading`.
fn access(g: &NavGraph, tree: u32, side: Side) -> Pose {
    g.access_nodes(tree, side).next().expect("access point").pose
}

#[test]
fn the_papers_three_route_cases_for_both_profiles() {
    for family in [Family::Structured, Family::Greenhouse] {
        for vehicle in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
            let s = scene(family, 1);
            let (g, m) = graph_of(&s, vehicle);
            let router = Router::new(g.clone());
            let mut buf = router.buffers();
            let mid = m.rows.len() / 2;
            let row = &m.rows[mid];
            let t0 = row.tree_ids[row.tree_ids.len() / 3];
            // Start: 0.5 m before tree t0's right access point, along its lane.
            let a = access(&g, t0, Side::Right);
            let start = Pose::new(a.x - 0.5 * a.heading.cos(), a.y - 0.5 * a.heading.sin(), a.heading);
            let far_row = &m.rows[(mid + 2).min(m.rows.len() - 1)];
            let far = far_row.tree_ids[far_row.tree_ids.len() / 2];
            let near = row.tree_ids[row.tree_ids.len() / 3 + 1];
            let cases = [
                // (1) same heading: two rows over, the lane that runs the start's way.
                ("same heading", access(&g, far, Side::Right)),
                // (2) opposite heading: two rows over, the lane running the other way.
                ("opposite heading", access(&g, far, Side::Left)),
                // (3) close by but opposite: the next tree, across its row.
                ("close by, opposite", access(&g, near, Side::Left)),
            ];
            for (name, goal) in cases {
                let label = format!("{family} {:?} {name}", vehicle.kind);
                let q = RouteQuery { start, goal: Goal::Pose(goal) };
                let route = router.route(&q, &mut buf).unwrap_or_else(|e| panic!("{label}: {e}"));
                check_route(&s, &route, start, goal, &label);
            }
            // A tree goal by id and side ends on its access point.
            let q = RouteQuery { start, goal: Goal::Tree { tree_id: far, side: Side::Left } };
            let route = router.route(&q, &mut buf).expect("tree goal");
            check_route(&s, &route, start, access(&g, far, Side::Left), &format!("{family} {:?} tree goal", vehicle.kind));
        }
    }
}

#[test]
fn bad_route_queries_get_typed_reasons() {
    let s = scene(Family::Structured, 1);
    let (g, m) = graph_of(&s, VehicleProfile::differential_drive());
    let router = Router::new(g.clone());
    let mut buf = router.buffers();
    let row = &m.rows[m.rows.len() / 2];
    let t = row.tree_ids[row.tree_ids.len() / 2];
    let a = access(&g, t, Side::Right);
    let start = a;
    let tree = s.trees[t as usize].trunk;
    type Check = fn(&RouteError) -> bool;
    let cases: Vec<(Goal, Check)> = vec![
        (Goal::Pose(Pose::new(tree[0], tree[1], 0.0)), |e| matches!(e, RouteError::InsideRow { end: End::Goal, .. })),
        (Goal::Pose(Pose::new(f32::NAN, 1.0, 0.0)), |e| matches!(e, RouteError::NonFinitePose { end: End::Goal, .. })),
        (Goal::Pose(Pose::new(a.x, a.y, f32::INFINITY)), |e| matches!(e, RouteError::NonFinitePose { .. })),
        (Goal::Pose(Pose::new(1.0e4, 0.0, 0.0)), |e| matches!(e, RouteError::OffMap { .. })),
        (Goal::Tree { tree_id: 999_999, side: Side::Left }, |e| matches!(e, RouteError::UnknownTree { .. })),
    ];
    for (goal, ok) in cases {
        let err = router.route(&RouteQuery { start, goal }, &mut buf).expect_err("must fail");
        assert!(ok(&err), "{goal:?}: {err}");
    }
    // Facing against a one-way aisle, at the start and at the goal.
    if let Some(lane) = g.lanes.iter().find(|l| l.forward != l.backward) {
        let c = lane.corridor_id;
        let n = g.nodes.iter().find(|n| n.kind == NodeKind::Access && n.corridor_id == Some(c)).expect("node");
        let against = Pose::new(n.pose.x, n.pose.y, n.pose.heading + PI);
        let err = router.route(&RouteQuery { start: against, goal: Goal::Pose(a) }, &mut buf).expect_err("against");
        assert!(matches!(err, RouteError::AgainstOneWay { end: End::Start, corridor_id, .. } if corridor_id == c), "{err}");
        let err = router.route(&RouteQuery { start, goal: Goal::Pose(against) }, &mut buf).expect_err("against");
        assert!(matches!(err, RouteError::AgainstOneWay { end: End::Goal, .. }), "{err}");
    } else {
        panic!("no one-way lane in a structured orchard");
    }
}

#[test]
fn whole_pipeline_on_a_small_scanned_orchard() {
    let p = SceneParams { size_m: [60.0, 60.0], headland_m: 6.0, ..SceneParams::new(Family::Structured, 3) };
    let sc = generate_scene(&p).expect("scene");
    let map = scan(&sc, &LidarParams { scan_spacing_m: 3.0, azimuth_step_deg: 0.6, ..LidarParams::default() }).expect("scan");
    let stages = std::sync::Mutex::new(Vec::new());
    let progress = |s: Stage, f: f32| {
        stages.lock().expect("lock").push((s, f));
        true
    };
    let out = process(&map.cloud, &ProcessParams::default(), orchard_core::detect::default_detector().as_ref(), &progress).expect("pipeline");
    assert_eq!(out.classes.len(), map.cloud.len());
    assert_eq!(out.timings.iter().map(|t| t.0).collect::<Vec<_>>(), Stage::ALL.to_vec());
    // Every stage reports 0 first and 1 last, never going back in between;
    // the long stages (ground, detection) report in between too.
    let calls = stages.lock().expect("lock").clone();
    for stage in Stage::ALL {
        let f: Vec<f32> = calls.iter().filter(|c| c.0 == stage).map(|c| c.1).collect();
        assert!(f.first() == Some(&0.0) && f.last() == Some(&1.0), "{stage:?}: {f:?}");
        assert!(f.windows(2).all(|w| w[0] <= w[1]), "{stage:?} goes back: {f:?}");
    }
    assert!(calls.len() > 2 * Stage::ALL.len(), "only {} progress calls", calls.len());
    // Classes agree with the truth on most points.
    let truth = map.asprs_classes();
    let agree = out.classes.iter().zip(&truth).filter(|(a, b)| a == b).count();
    assert!(agree * 10 > truth.len() * 8, "classes agree on {agree} of {}", truth.len());
    let want = truth_rows(&sc, 4).len();
    assert!(out.rows.rows.len().abs_diff(want) <= 1, "{} rows, truth {want}", out.rows.rows.len());
    assert!(!out.graph.edges.is_empty());
    let dir = tempfile::tempdir().expect("tmp");
    let written = out.write_dir(&map.cloud, dir.path()).expect("write");
    for name in ["classified.las", "occupancy.pgm", "occupancy.yaml", "trees.json", "graph.geojson", "report.json"] {
        assert!(written.files.iter().any(|f| f.ends_with(name)), "{name} missing");
        assert!(std::fs::metadata(dir.path().join(name)).expect(name).len() > 0);
    }
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("report.json")).expect("report")).expect("json");
    assert!(report["timings_s"]["ground"].is_number() && report["timings_s"]["graph"].is_number());
    let trees: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("trees.json")).expect("trees")).expect("json");
    assert_eq!(trees["trees"].as_array().map(Vec::len), Some(out.trees.len()));
    assert_eq!(trees["trees"][0]["box"]["min"].as_array().map(Vec::len), Some(3));
    let back = orchard_core::io::read_file(dir.path().join("classified.las"), &Default::default()).expect("las");
    assert_eq!(back.cloud.classification(), Some(out.classes.as_slice()));
    // Cancelling names the stage.
    let cancel = |s: Stage, _f: f32| s != Stage::Semantic;
    let err = process(&map.cloud, &ProcessParams::default(), orchard_core::detect::default_detector().as_ref(), &cancel).expect_err("cancelled");
    assert_eq!(err.stage(), Stage::Semantic);
}
