use super::*;
use crate::graph::{build, GraphParams, Side, VehicleProfile};
use crate::rows::{find_rows, RowParams, RowTree};

/// `rows` rows of `per_row` trees, 3 m apart along x, rows 5 m apart.
fn block(rows: usize, per_row: usize, profile: VehicleProfile) -> Router {
    block_with(rows, per_row, &GraphParams { vehicle: profile, ..GraphParams::default() })
}

/// [`block`] with any graph parameters.
fn block_with(rows: usize, per_row: usize, params: &GraphParams) -> Router {
    let mut trees = Vec::new();
    for r in 0..rows {
        for k in 0..per_row {
            #[expect(clippy::cast_possible_truncation, clippy::cast_precision_loss, reason = "small test grids")]
            trees.push(RowTree { id: trees.len() as u32, xy: [k as f32 * 3.0, r as f32 * 5.0], crown_diameter_m: 2.5 });
        }
    }
    let rows = find_rows(&trees, None, &RowParams::default()).expect("rows");
    Router::new(build(&rows, &trees, None, [0.0; 3], params).expect("graph"))
}

fn robot(id: &str, start: Pose, goals: Vec<Goal>) -> RobotSpec {
    RobotSpec { id: id.to_owned(), start, goals, speed_mps: None, earliest_start_s: 0.0, dwell_s: 0.0 }
}

/// A pose just behind access node `n`, facing its way.
fn behind(router: &Router, tree: u32, side: Side) -> Pose {
    let p = router.graph().access_nodes(tree, side).next().expect("access node").pose;
    Pose::new(p.x - 0.3 * p.heading.cos(), p.y - 0.3 * p.heading.sin(), p.heading)
}

fn assert_clean(router: &Router, planner: &FleetPlanner, plans: &[RobotPlan]) {
    let conflicts = check(router.graph(), plans, &CheckParams::new(planner.separation_m()));
    assert!(conflicts.is_empty(), "conflicts: {conflicts:#?}");
}

#[test]
fn two_robots_in_one_aisle_keep_their_distance() {
    for profile in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
        let router = block(4, 10, profile);
        let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
        // Both start in corridor 2 (forward, facing +x), `a` a tree behind
        // `b`, and both go to corridor 3 (backward), `b` to the far tree:
        // `a` follows `b` all the way at a safe distance.
        let a = robot("a", behind(&router, 17, Side::Left), vec![Goal::Tree { tree_id: 24, side: Side::Left }]);
        let b = robot("b", behind(&router, 18, Side::Left), vec![Goal::Tree { tree_id: 21, side: Side::Left }]);
        let req = FleetRequest { robots: vec![a, b], moving: Vec::new() };
        let plan = planner.plan(&router, &req).expect("plan");
        assert_eq!(plan.plans.len(), 2);
        assert_clean(&router, &planner, &plan.plans);
        assert!(plan.makespan_s >= plan.lower_bound_makespan_s - 1e-6, "{profile:?}: {} < {}", plan.makespan_s, plan.lower_bound_makespan_s);
        for p in &plan.plans {
            assert!(p.path.windows(2).all(|w| w[1].t >= w[0].t - 1e-9), "{profile:?}: time goes back in {}", p.robot);
            assert!(p.total_time_s >= p.independent_s - 1e-6);
        }
    }
}

#[test]
fn a_plan_fits_round_the_plans_it_was_made_against_and_meets_a_copy_of_itself() {
    let router = block(4, 10, VehicleProfile::differential_drive());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    let a = robot("a", behind(&router, 17, Side::Left), vec![Goal::Tree { tree_id: 24, side: Side::Left }]);
    let b = robot("b", behind(&router, 18, Side::Left), vec![Goal::Tree { tree_id: 21, side: Side::Left }]);
    let empty = Table::new(&planner.grid, &planner.edge_sweeps);
    let ctxs = |r: &RobotSpec, me: u32| Searcher::new(&planner, &router, &empty, me, r).contexts(&planner.legs_of(&router, r).expect("legs").0).expect("contexts");
    let (ctx_a, ctx_b) = (ctxs(&a, 0), ctxs(&b, 1));
    let mut table = Table::new(&planner.grid, &planner.edge_sweeps);
    let plan_b = Searcher::new(&planner, &router, &table, 1, &b).plan(&ctx_b).expect("b");
    plan_b.reserve(&mut table, 1, &planner);
    // b's own holds are its own; to any other robot the same plan is in the way everywhere.
    assert!(plan_b.fits(&table, 1, &planner));
    assert!(!plan_b.fits(&table, 2, &planner));
    assert_eq!(plan_b.meets(&table, 2, &planner), vec![1]);
    // a planned against b fits round it.
    let plan_a = Searcher::new(&planner, &router, &table, 0, &a).plan(&ctx_a).expect("a");
    assert!(plan_a.fits(&table, 0, &planner));
    assert!(plan_a.meets(&table, 0, &planner).is_empty());
    // A deadline before the arrival a can make fails the search; one after it changes nothing.
    let t = plan_a.arrival();
    assert!(Searcher::new(&planner, &router, &table, 0, &a).before(t - 1.0).plan(&ctx_a).is_err());
    let late = Searcher::new(&planner, &router, &table, 0, &a).before(t + 1.0).plan(&ctx_a).expect("a before a later deadline");
    assert!((late.arrival() - t).abs() < 1e-9);
}

#[test]
fn a_crowded_block_conflicts_when_planned_independently_and_not_jointly() {
    let router = block(6, 12, VehicleProfile::differential_drive());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    // Ten robots spread over the aisles, each sent to a tree across the block.
    let starts = [(1, Side::Right), (4, Side::Right), (8, Side::Right), (13, Side::Left), (17, Side::Left), (21, Side::Left), (38, Side::Right), (42, Side::Right), (50, Side::Left), (55, Side::Left)];
    let goals = [(60, Side::Left), (66, Side::Right), (30, Side::Left), (2, Side::Left), (45, Side::Right), (10, Side::Right), (26, Side::Right), (70, Side::Left), (6, Side::Right), (34, Side::Left)];
    let robots: Vec<RobotSpec> = starts
        .iter()
        .zip(goals)
        .enumerate()
        .map(|(k, (&(t, s), (gt, gs)))| robot(&format!("r{k}"), behind(&router, t, s), vec![Goal::Tree { tree_id: gt, side: gs }]))
        .collect();
    let req = FleetRequest { robots, moving: Vec::new() };
    let alone = planner.independent(&router, &req).expect("independent");
    let conflicts = check(router.graph(), &alone, &CheckParams::new(planner.separation_m()));
    assert!(!conflicts.is_empty(), "independent routes on a crowded block should conflict");
    let plan = planner.plan(&router, &req).expect("fleet plan");
    assert_clean(&router, &planner, &plan.plans);
    assert!(plan.makespan_s <= 1.5 * plan.lower_bound_makespan_s, "makespan {} vs bound {}", plan.makespan_s, plan.lower_bound_makespan_s);
}

#[test]
fn a_planner_plans_a_request_the_same_after_planning_others() {
    // A planner keeps its last reservation table for the next plan: what
    // the last plan held must not leak into the next.
    let router = block(6, 12, VehicleProfile::differential_drive());
    // Rounds until one fails, whatever the machine's speed.
    let planner = FleetPlanner::new(&router, FleetParams { improve_s: 600.0, ..FleetParams::default() }).expect("planner");
    let robots: Vec<RobotSpec> = [(1, 60), (4, 66), (8, 30), (13, 2), (17, 45), (21, 10)]
        .iter()
        .enumerate()
        .map(|(k, &(t, g))| robot(&format!("r{k}"), behind(&router, t, Side::Right), vec![Goal::Tree { tree_id: g, side: Side::Left }]))
        .collect();
    let req = FleetRequest { robots: robots.clone(), moving: Vec::new() };
    let first = planner.plan(&router, &req).expect("plan");
    // Another request in between: fewer robots, one of them already moving.
    let moving = MovingPlan { robot: "m".to_owned(), path: first.plans[0].path.clone() };
    let other = FleetRequest { robots: robots[3..].to_vec(), moving: vec![moving] };
    let between = planner.plan(&router, &other).expect("plan");
    assert_clean(&router, &planner, &between.plans);
    let again = planner.plan(&router, &req).expect("plan");
    assert_eq!(again, first);
    // And the same as a planner that never planned before.
    let fresh = FleetPlanner::new(&router, FleetParams { improve_s: 600.0, ..FleetParams::default() }).expect("planner");
    assert_eq!(fresh.plan(&router, &req).expect("plan"), first);
}

#[test]
fn robots_driving_opposite_ways_along_a_headland_pass_on_two_lanes() {
    // `north` leaves corridor 2 at the east headland for corridor 5, `south`
    // leaves corridor 4 for corridor 1: their headland stretches overlap,
    // opposite ways. On one lane one must wait until the other is through;
    // on two they pass.
    let mut extra = Vec::new();
    for lanes in [1u8, 2] {
        let router = block_with(6, 12, &GraphParams { headland_lanes: lanes, ..GraphParams::default() });
        let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
        let north = robot("north", behind(&router, 22, Side::Left), vec![Goal::Tree { tree_id: 58, side: Side::Left }]);
        let south = robot("south", behind(&router, 46, Side::Left), vec![Goal::Tree { tree_id: 10, side: Side::Left }]);
        let req = FleetRequest { robots: vec![north, south], moving: Vec::new() };
        if lanes == 1 {
            let alone = planner.independent(&router, &req).expect("independent");
            assert!(!check(router.graph(), &alone, &CheckParams::new(planner.separation_m())).is_empty(), "one lane: alone, the two should meet head-on");
        }
        let plan = planner.plan(&router, &req).expect("plan");
        assert_clean(&router, &planner, &plan.plans);
        extra.push(plan.makespan_s - plan.lower_bound_makespan_s);
    }
    assert!(extra[1] < 3.0, "two lanes: {:.1} s over the bound", extra[1]);
    assert!(extra[0] > extra[1] + 5.0, "one lane {:.1} s over the bound, two {:.1} s", extra[0], extra[1]);
}

#[test]
fn a_robot_standing_on_the_way_moves_first() {
    let router = block(4, 10, VehicleProfile::differential_drive());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    // `blocker` stands in corridor 1; `late` must drive past it to tree 21.
    let blocker = robot("blocker", behind(&router, 16, Side::Left), vec![Goal::Tree { tree_id: 36, side: Side::Right }]);
    let late = robot("late", behind(&router, 19, Side::Left), vec![Goal::Tree { tree_id: 11, side: Side::Left }]);
    let req = FleetRequest { robots: vec![late, blocker], moving: Vec::new() };
    let plan = planner.plan(&router, &req).expect("plan");
    assert_clean(&router, &planner, &plan.plans);
}

#[test]
fn goal_sequences_and_moving_robots_are_respected() {
    let router = block(4, 10, VehicleProfile::differential_drive());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    let mut first = robot("first", behind(&router, 18, Side::Left), vec![Goal::Tree { tree_id: 14, side: Side::Left }, Goal::Tree { tree_id: 33, side: Side::Right }]);
    first.dwell_s = 5.0;
    let one = planner.plan(&router, &FleetRequest { robots: vec![first], moving: Vec::new() }).expect("first plan");
    assert_eq!(one.plans[0].goal_arrivals_s.len(), 2);
    assert!(one.plans[0].goal_arrivals_s[1] > one.plans[0].goal_arrivals_s[0] + 5.0);
    let moving = vec![MovingPlan { robot: "first".to_owned(), path: one.plans[0].path.clone() }];
    // `second` starts a tree behind `first` in the same aisle and ends where `first` drove by.
    let second = robot("second", behind(&router, 17, Side::Left), vec![Goal::Tree { tree_id: 12, side: Side::Left }]);
    let two = planner.plan(&router, &FleetRequest { robots: vec![second], moving }).expect("second plan");
    let mut all = one.plans.clone();
    all.extend(two.plans);
    assert_clean(&router, &planner, &all);
}

#[test]
fn bad_fleets_name_the_robots() {
    let router = block(4, 10, VehicleProfile::differential_drive());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    let s = behind(&router, 15, Side::Left);
    let same = FleetRequest { robots: vec![robot("a", s, vec![Goal::Tree { tree_id: 2, side: Side::Left }]), robot("b", Pose::new(s.x + 0.2, s.y, s.heading), vec![Goal::Tree { tree_id: 3, side: Side::Left }])], moving: Vec::new() };
    let e = planner.plan(&router, &same).expect_err("same start");
    assert!(matches!(e, FleetError::SameStart { .. }) && e.robots() == ["a", "b"], "{e}");
    let unknown = FleetRequest { robots: vec![robot("c", s, vec![Goal::Tree { tree_id: 999, side: Side::Left }])], moving: Vec::new() };
    let e = planner.plan(&router, &unknown).expect_err("unknown tree");
    assert_eq!(e.robots(), ["c"], "{e}");
    assert!(e.to_string().contains("999"), "{e}");
    let t = behind(&router, 28, Side::Right);
    let clash = FleetRequest { robots: vec![robot("d", s, vec![Goal::Tree { tree_id: 2, side: Side::Left }]), robot("e", t, vec![Goal::Tree { tree_id: 2, side: Side::Left }])], moving: Vec::new() };
    let e = planner.plan(&router, &clash).expect_err("same goal");
    assert!(matches!(e, FleetError::SameGoal { .. }) && e.robots() == ["d", "e"], "{e}");
    let many: Vec<RobotSpec> = (0..=planner.capacity()).map(|k| robot(&format!("m{k}"), s, vec![Goal::Tree { tree_id: 2, side: Side::Left }])).collect();
    let e = planner.plan(&router, &FleetRequest { robots: many, moving: Vec::new() }).expect_err("too many");
    assert!(matches!(e, FleetError::TooManyRobots { .. }), "{e}");
    let hasty = FleetPlanner::new(&router, FleetParams { time_budget_s: 1e-9, ..FleetParams::default() }).expect("planner");
    let two = FleetRequest { robots: vec![robot("f", s, vec![Goal::Tree { tree_id: 2, side: Side::Left }]), robot("g", t, vec![Goal::Tree { tree_id: 3, side: Side::Left }])], moving: Vec::new() };
    let e = hasty.plan(&router, &two).expect_err("no time");
    assert!(matches!(e, FleetError::OutOfTime { .. }) && e.robots() == ["f", "g"], "{e}");
    assert!(e.to_string().contains("time budget"), "{e}");
    // Budgets past what a clock can hold are no budget at all, not a panic.
    let patient = FleetPlanner::new(&router, FleetParams { time_budget_s: 1e300, improve_s: 1e300, ..FleetParams::default() }).expect("planner");
    assert_eq!(patient.plan(&router, &two).expect("plan").plans.len(), 2);
    assert!(FleetPlanner::new(&router, FleetParams { time_budget_s: f64::NAN, ..FleetParams::default() }).is_err());
}

/// A simulated orchard's graph, built from its true trees and free space.
fn simulated(size: f32, seed: u64, vehicle: VehicleProfile) -> Router {
    use crate::synth::{generate_scene, Family, SceneParams};
    let scene = generate_scene(&SceneParams { size_m: [size, size], headland_m: 6.0, ..SceneParams::new(Family::Structured, seed) }).expect("scene");
    Router::new(scene.truth_nav(0.1, &RowParams::default(), &GraphParams { vehicle, ..GraphParams::default() }).expect("graph").graph)
}

/// From every node that is not an access point, to a spread of tree goals:
/// wherever the router finds a route, a robot alone gets a plan as fast.
fn alone_matches_router(router: &Router, label: &str) {
    let planner = FleetPlanner::new(router, FleetParams::default()).expect("planner");
    let g = router.graph();
    let mut buf = router.buffers();
    let goals: Vec<(u32, Side)> = g.nodes.iter().filter(|n| n.kind == NodeKind::Access).step_by(7).filter_map(|n| Some((n.tree_id?, n.side?))).take(6).collect();
    let mut checked = 0;
    for (k, start) in g.nodes.iter().filter(|n| n.kind != NodeKind::Access).enumerate() {
        for &(tree_id, side) in &goals {
            let goal = Goal::Tree { tree_id, side };
            let q = crate::route::RouteQuery { start: start.pose, goal };
            let Ok(route) = router.route(&q, &mut buf) else { continue };
            let req = FleetRequest { robots: vec![robot(&format!("n{k}"), start.pose, vec![goal])], moving: Vec::new() };
            let alone = planner.independent(router, &req).unwrap_or_else(|e| panic!("{label}: from node {} ({:?}) to tree {tree_id} {side:?}: {e}", start.id, start.kind));
            let t = f64::from(route.time_s);
            assert!((alone[0].total_time_s - t).abs() < 0.25 * t + 2.0, "{label}: {} vs router {t}", alone[0].total_time_s);
            checked += 1;
        }
    }
    assert!(checked > 20, "{label}: only {checked} routes checked");
}

#[test]
fn a_robot_alone_reaches_every_goal_the_router_reaches() {
    for profile in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
        alone_matches_router(&block(4, 10, profile), &format!("block {profile:?}"));
        alone_matches_router(&simulated(40.0, 7, profile), &format!("simulated {profile:?}"));
    }
}

#[test]
fn a_hundred_robots_parking_in_one_way_aisles_get_a_conflict_free_plan() {
    // 100 robots on a 1929-tree block (the fleet bench's instance), each
    // parking for good at a tree in a one-way aisle: a
    // robot parked early blocks its aisle for every robot behind it, so the
    // order and the repairs decide whether a plan exists at all.
    use crate::synth::{generate_scene, Family, SceneParams};
    let scene = generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, 11) }).expect("scene");
    let router = Router::new(scene.truth_nav(0.1, &RowParams::default(), &GraphParams::default()).expect("graph").graph);
    // Speed is the bench's business: a generous budget, so a busy test
    // machine cannot fail this test. Seed 107 is the bench's fleet; its
    // first order succeeds. In seed
    // 110 two robots queued behind others in their start aisles must leave
    // before an earlier robot drives through their starts; no order found
    // a plan until the repair took that robot out as well. Seeds 110 and
    // 113 show improvement rounds that are kept. The improvement
    // budget is generous too, so its rounds end only when one fails or the
    // makespan nears its bound: the same rounds on every machine.
    let planner = FleetPlanner::new(&router, FleetParams { time_budget_s: 600.0, improve_s: 600.0, ..FleetParams::default() }).expect("planner");
    for seed in [107, 110, 113] {
        let req = crate::synth::random_fleet(&router, planner.min_spacing_m() + 0.1, 100, seed);
        assert_eq!(req.robots.len(), 100);
        let plan = planner.plan(&router, &req).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert_eq!(plan.plans.len(), 100);
        assert_clean(&router, &planner, &plan.plans);
        let (makespan, first, bound) = (plan.makespan_s, plan.first_makespan_s, plan.lower_bound_makespan_s);
        let rounds = plan.improve_rounds;
        if seed == 107 {
            assert_eq!(plan.attempts, 1, "seed {seed}: the first order's repairs should find the plan");
            // 1.201 times the bound at the first plan (1.233 before pairs
            // in one start aisle were pinned, 1.532 before critical robots
            // went first), 1.143 after the rounds.
            assert!(makespan < 1.25 * bound, "seed {seed}: makespan {makespan:.0} s, bound {bound:.0} s");
            let alone = planner.independent(&router, &req).expect("independent");
            assert!(!check(router.graph(), &alone, &CheckParams::new(planner.separation_m())).is_empty(), "independent routes of 100 robots should conflict");
        }
        if seed == 110 {
            // From 1.424 times the bound to 1.278.
            assert!(rounds >= 1 && makespan < first - 100.0, "seed {seed}: {rounds} rounds, makespan {makespan:.0} s from {first:.0} s");
        }
        if seed == 113 {
            // From 1.234 times the bound to 1.078 in 5 rounds.
            assert!(makespan < first - 60.0 && makespan < 1.2 * bound, "seed {seed}: makespan {makespan:.0} s from {first:.0} s, bound {bound:.0} s after {rounds} rounds");
        }
    }
}

#[test]
fn a_hundred_ackermann_robots_get_a_conflict_free_plan_along_the_headland_lanes() {
    // The fleet bench's block and fleets for Ackermann robots, which cannot
    // turn on the spot: they leave an aisle onto a headland lane and turn
    // off it into another. Before the lanes every route looped through
    // an aisle per three corridors crossed, robots parked in aisles closed
    // those loops, and no order found a plan for 100 (nor for 50).
    use crate::synth::{generate_scene, Family, SceneParams};
    let scene = generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, 11) }).expect("scene");
    let params = GraphParams { vehicle: VehicleProfile::ackermann(), ..GraphParams::default() };
    let router = Router::new(scene.truth_nav(0.1, &RowParams::default(), &params).expect("graph").graph);
    let planner = FleetPlanner::new(&router, FleetParams { time_budget_s: 600.0, improve_s: 600.0, ..FleetParams::default() }).expect("planner");
    // Seed 107 is the bench's fleet: its first order plans it.
    let seed = 107;
    let req = crate::synth::random_fleet(&router, planner.min_spacing_m() + 0.1, 100, seed);
    assert_eq!(req.robots.len(), 100);
    let plan = planner.plan(&router, &req).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    assert_eq!(plan.plans.len(), 100);
    assert_clean(&router, &planner, &plan.plans);
    let (makespan, bound) = (plan.makespan_s, plan.lower_bound_makespan_s);
    // The first plan 1.455 times the bound; improvement rounds bring it to
    // 1.08 (robot-19's queue in its start aisle goes with the first round).
    assert!(plan.first_makespan_s < 1.5 * bound, "seed {seed}: first makespan {:.0} s, bound {bound:.0} s", plan.first_makespan_s);
    assert!(makespan <= 1.25 * bound, "seed {seed}: makespan {makespan:.0} s, bound {bound:.0} s");
    assert_eq!(plan.attempts, 1, "seed {seed}: the first order's repairs should find the plan");
    // Improvement spends its states whatever the clock says: with no
    // time for it at all, the default states keep the first rounds
    // (three, to 1.201 times the bound) on any machine; with no states
    // either, it keeps none.
    let budget = |states| FleetPlanner::new(&router, FleetParams { time_budget_s: 600.0, improve_s: 0.0, improve_states: states, ..FleetParams::default() }).expect("planner");
    let none = budget(0).plan(&router, &req).expect("plan");
    assert_eq!((none.improve_rounds, none.makespan_s), (0, plan.first_makespan_s));
    let floor = budget(DEFAULT_IMPROVE_STATES).plan(&router, &req).expect("plan");
    let rounds = (floor.improve_rounds, plan.improve_rounds);
    assert!(rounds.0 >= 1 && rounds.0 < rounds.1, "{rounds:?} rounds with the default states and unlimited");
    assert!(floor.makespan_s <= 1.25 * bound && floor.makespan_s >= makespan, "makespan {:.0} s with the default states, {makespan:.0} s unlimited", floor.makespan_s);
    assert_clean(&router, &planner, &floor.plans);
    let alone = planner.independent(&router, &req).expect("independent");
    assert!(!check(router.graph(), &alone, &CheckParams::new(planner.separation_m())).is_empty(), "independent routes of 100 robots should conflict");
}

#[test]
fn cell_lists_sort_the_same_through_the_bitmap() {
    use rand::{RngExt as _, SeedableRng as _};
    let router = block(4, 10, VehicleProfile::differential_drive());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    let n = u32::try_from(planner.grid.len()).expect("small grid");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    // Below and above the size where the bitmap takes over, with repeats
    // and the grid's first and last cells.
    for len in [0, 10, 4095, 4096, 20_000] {
        let mut cells: Vec<u32> = (0..len).map(|_| rng.random_range(0..n)).collect();
        if len > 0 {
            cells.extend([0, n - 1, cells[0]]);
        }
        let mut want = cells.clone();
        want.sort_unstable();
        want.dedup();
        planner.grid.sort_cells(&mut cells);
        assert_eq!(cells, want, "{len} cells");
    }
}

#[test]
fn a_repair_takes_out_only_the_parked_robots_no_way_drives_round() {
    // Ackermann robots loop through other aisles to reach a goal, so a
    // robot parked in one of those aisles can be driven round (through
    // another), while one parked on the stretch into the goal cannot.
    let router = block(4, 10, VehicleProfile::ackermann());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    let g = router.graph();
    // Sent to a tree behind it in its own lane: it loops round a row.
    let start = behind(&router, 1, Side::Left);
    let req = FleetRequest { robots: vec![robot("a", start, vec![Goal::Tree { tree_id: 6, side: Side::Left }])], moving: Vec::new() };
    let legs = planner.prepare(&router, &req).expect("legs");
    let (ctxs, alone) = planner.contexts_alone(&router, &req, &legs).expect("alone");
    let route = &alone[0].route;
    let on_route = |n: &crate::graph::Node| planner.node_cells[n.id as usize].iter().all(|c| route.binary_search(c).is_ok());
    let goal_node = g.access_nodes(6, Side::Left).find(|n| on_route(n)).expect("the route ends at an access point of the goal");
    let start_corridor = goal_node.corridor_id;
    let far = |n: &crate::graph::Node, p: Pose| (n.pose.x - p.x).hypot(n.pose.y - p.y) > 6.0;
    // In the goal's lane, before the goal: every way into the goal passes it.
    let into_goal = g.nodes.iter().find(|n| n.kind == NodeKind::Access && n.corridor_id == goal_node.corridor_id && on_route(n) && far(n, goal_node.pose) && far(n, start) && (n.pose.x - goal_node.pose.x) * goal_node.pose.heading.cos() + (n.pose.y - goal_node.pose.y) * goal_node.pose.heading.sin() < 0.0);
    let into_goal = into_goal.expect("an access point before the goal in its lane");
    // In an aisle the route only drives through.
    let through = g.nodes.iter().find(|n| n.kind == NodeKind::Access && n.corridor_id != goal_node.corridor_id && n.corridor_id != start_corridor && on_route(n));
    let through = through.expect("the route drives through another aisle");
    let table = Table::new(&planner.grid, &planner.edge_sweeps);
    let searcher = Searcher::new(&planner, &router, &table, 0, &req.robots[0]);
    let cells = |n: &crate::graph::Node| planner.node_cells[n.id as usize].clone();
    let (a, b) = (cells(into_goal), cells(through));
    let parked = |v: &[(u32, &[u32])]| Parked::new(planner.grid.len(), v.iter().copied());
    assert!(searcher.parked_on_clearest_way(&ctxs[0], &parked(&[])).is_empty());
    assert_eq!(searcher.parked_on_clearest_way(&ctxs[0], &parked(&[(7, &b)])), Vec::<u32>::new(), "a robot parked in an aisle driven through is driven round");
    assert_eq!(searcher.parked_on_clearest_way(&ctxs[0], &parked(&[(7, &b), (9, &a)])), vec![9], "a robot parked before the goal in its lane must be taken out");
}

#[test]
fn critical_robots_break_soft_rules_but_not_hard_ones() {
    // Robot 1 parks on robot 0's way (a soft rule: it should come after
    // robot 0). Robot 2 has the shortest route and no rules.
    let soft = vec![vec![1], vec![], vec![]];
    let none = || vec![Vec::new(); 3];
    // Robot 2 alone is critical; robots 0 and 1 are not, and the soft rule
    // holds although robot 1's route is the longer.
    let p = Priorities::with_rules(none(), soft.clone(), &[200.0, 250.0, 500.0], &[200.0, 250.0, 500.0]);
    assert_eq!(p.order(), vec![2, 0, 1]);
    // Robot 1's route is the longest and robot 0's within a fifth of it:
    // between two critical robots the soft rule holds.
    let p = Priorities::with_rules(none(), soft.clone(), &[450.0, 500.0, 100.0], &[450.0, 500.0, 100.0]);
    assert_eq!(p.order(), vec![0, 1, 2]);
    // Robot 1 critical, robot 0 not: robot 1 breaks the soft rule and goes
    // before every other robot.
    let p = Priorities::with_rules(none(), soft, &[350.0, 500.0, 360.0], &[350.0, 500.0, 360.0]);
    assert_eq!(p.order(), vec![1, 2, 0]);
    // A hard rule (robot 1 parks on the stretch into robot 0's goal) still
    // holds for a critical robot, which then goes next.
    let p = Priorities::with_rules(vec![vec![1], vec![], vec![]], none(), &[370.0, 500.0, 360.0], &[370.0, 500.0, 360.0]);
    assert_eq!(p.order(), vec![0, 1, 2]);
}

#[test]
fn a_robot_ahead_in_the_start_aisle_parking_on_the_way_of_the_one_behind_lets_it_out_first() {
    // Ackermann robots in corridor 2 (one way, +x): `ahead` parks a few
    // trees on, on the way out of `behind`, which goes to corridor 3. The
    // one behind cannot pass the one ahead in the aisle, and once the one
    // ahead parks it cannot get out: so it goes first, and the one ahead
    // drives out and round, back to its goal after the other has passed.
    // Both are planned early (critical), while the table leaves room for
    // that loop; on the bench's Ackermann block three fleets in four had
    // such a pair, and the one ahead found no way round when planned late.
    let router = block(4, 10, VehicleProfile::ackermann());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    let ahead = robot("ahead", behind(&router, 15, Side::Left), vec![Goal::Tree { tree_id: 18, side: Side::Left }]);
    let back = robot("behind", behind(&router, 12, Side::Left), vec![Goal::Tree { tree_id: 24, side: Side::Left }]);
    // A third robot with a long round of goals, clear of the aisle: alone,
    // it would be the only critical robot.
    let round = [(2, Side::Right), (38, Side::Left), (5, Side::Right), (33, Side::Left), (2, Side::Right)];
    let far = robot("far", behind(&router, 31, Side::Right), round.iter().map(|&(tree_id, side)| Goal::Tree { tree_id, side }).collect());
    let req = FleetRequest { robots: vec![ahead, back, far], moving: Vec::new() };
    let legs = planner.prepare(&router, &req).expect("legs");
    let (_, alone) = planner.contexts_alone(&router, &req, &legs).expect("alone");
    assert!(alone[2].plan.total_time_s > 1.25 * alone[0].plan.total_time_s.max(alone[1].plan.total_time_s), "the third robot's route should be the longest by far: {:?}", alone.iter().map(|a| a.plan.total_time_s).collect::<Vec<_>>());
    let p = Priorities::new(&alone, planner.grid.len());
    assert_eq!(p.after[1], vec![0], "the robot ahead must come after the one behind");
    assert!(p.after[0].is_empty() && p.after[2].is_empty());
    assert_eq!(p.critical, vec![true, true, true], "the pair is planned early, with the critical robots");
    let plan = planner.plan(&router, &req).expect("plan");
    assert_clean(&router, &planner, &plan.plans);
    let pos = |id: &str| plan.order.iter().position(|r| r == id).expect("in the order");
    assert!(pos("behind") < pos("ahead"), "order {:?}", plan.order);
    // The robot ahead loops round: its way is longer than alone.
    let ahead_plan = &plan.plans[0];
    assert!(ahead_plan.length_m > alone[0].plan.length_m + 20.0, "ahead drove {:.0} m, {:.0} m alone", ahead_plan.length_m, alone[0].plan.length_m);
}

/// One Ackermann robot's search across a small block, alone: its graph,
/// planner, spec, empty table and leg contexts.
fn across_the_block() -> (Router, FleetPlanner, RobotSpec, Table, Vec<Ctx>) {
    let router = block(4, 10, VehicleProfile::ackermann());
    let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
    let r = robot("far", behind(&router, 1, Side::Left), vec![Goal::Tree { tree_id: 37, side: Side::Right }]);
    let table = Table::new(&planner.grid, &planner.edge_sweeps);
    let ctxs = Searcher::new(&planner, &router, &table, 0, &r).contexts(&planner.legs_of(&router, &r).expect("legs").0).expect("contexts");
    (router, planner, r, table, ctxs)
}

#[test]
fn a_search_past_its_stop_time_gives_up_and_one_without_finds_the_way() {
    // A search looks at the clock at its first state and every 256 after
    // it: with its stop time already past, it gives up at once instead of
    // running to its end past the budget.
    let (router, planner, r, table, ctxs) = across_the_block();
    let found = Searcher::new(&planner, &router, &table, 0, &r).until(None).plan(&ctxs);
    assert!(found.is_ok(), "{found:?}");
    let stopped = Searcher::new(&planner, &router, &table, 0, &r).until(Some(std::time::Instant::now())).plan(&ctxs);
    assert!(stopped.as_ref().is_err_and(|e| e.contains("time budget")), "{:?}", stopped.map(|f| f.arrival()));
}

#[test]
fn a_search_ends_at_its_later_stop_only_once_its_states_are_spent() {
    // Improvement always spends its states, whatever the clock, so the
    // same request gets the same first rounds on a busy machine and an
    // idle one: each search takes its states from the count it shares
    // with the others, and only once none are left does the
    // improvement's end stop it.
    use std::cell::Cell;
    let (router, planner, r, table, ctxs) = across_the_block();
    let past = Some(std::time::Instant::now());
    let plenty = Cell::new(1_000_000);
    let found = Searcher::new(&planner, &router, &table, 0, &r).working(&plenty, past).plan(&ctxs).expect("states left: the past stop does not count yet");
    let used = 1_000_000 - plenty.get();
    assert!(used > 2, "a route across the block expands more than two states, took {used}");
    let none = Cell::new(0);
    let stopped = Searcher::new(&planner, &router, &table, 0, &r).working(&none, past).plan(&ctxs);
    assert!(stopped.as_ref().is_err_and(|e| e.contains("time budget")), "{:?}", stopped.map(|f| f.arrival()));
    // Without a later stop it runs to its end, and the count stays at 0.
    let few = Cell::new(1);
    let again = Searcher::new(&planner, &router, &table, 0, &r).working(&few, None).plan(&ctxs).expect("a plan");
    assert_eq!((again.arrival(), few.get()), (found.arrival(), 0));
}
