//! Fleet planning on a 2000-tree orchard graph: 20 and 100 robots, each
//! starting in an aisle and sent to a random tree. Prints, per instance,
//! the makespan against its lower bound (every robot alone), the sum of
//! times against the sum of independent times, the waits, and what the
//! independent checker finds in the joint plans and in independent routes.
//! Where improvement rounds lowered the makespan, `N_robots_first_plan`
//! times the same request without them.
//!
//! `cargo bench -p orchard-core --bench fleet`
//!
//! `FLEET_ONLY=ackermann/20` (any part of `vehicle/robots` or
//! `vehicle/prepare`) sets up and times only the instances it names:
//! setting up the others (each 100-robot instance plans, checks its plan
//! and its independent routes before it is timed) takes longer than
//! timing one.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use orchard_core::fleet::{check, CheckParams, FleetParams, FleetPlanner};
use orchard_core::graph::{GraphParams, VehicleProfile};
use orchard_core::route::Router;
use orchard_core::rows::RowParams;
use orchard_core::synth::{generate_scene, random_fleet, Family, SceneParams};

fn router(vehicle: VehicleProfile) -> Router {
    let scene = generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, 11) }).expect("scene");
    let nav = scene.truth_nav(0.1, &RowParams::default(), &GraphParams { vehicle, ..GraphParams::default() }).expect("graph");
    eprintln!("{} trees, {} rows, {} nodes, {} edges", scene.trees.len(), nav.rows.rows.len(), nav.graph.nodes.len(), nav.graph.edges.len());
    Router::new(nav.graph)
}

fn bench(c: &mut Criterion) {
    let only = std::env::var("FLEET_ONLY").ok();
    let wanted = |instance: &str| only.as_deref().is_none_or(|o| instance.contains(o));
    for (name, vehicle) in [("diff", VehicleProfile::differential_drive()), ("ackermann", VehicleProfile::ackermann())] {
        let router = router(vehicle);
        let planner = FleetPlanner::new(&router, FleetParams::default()).expect("planner");
        eprintln!("{name}: capacity {} robots at {:.2} m", planner.capacity(), planner.separation_m());
        let mut group = c.benchmark_group(format!("fleet/{name}"));
        group.sample_size(10);
        for n in [20usize, 100] {
            if !wanted(&format!("{name}/{n}")) {
                continue;
            }
            let req = random_fleet(&router, planner.min_spacing_m() + 0.1, n, 7 + n as u64);
            let plan = match planner.plan(&router, &req) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("{name} {n} robots: no plan: {e}");
                    continue;
                }
            };
            let conflicts = check(router.graph(), &plan.plans, &CheckParams::new(planner.separation_m()));
            for c in conflicts.iter().take(5) {
                eprintln!("  conflict {:?} {:?} at t {:.1} s ({:.1}, {:.1})", c.kind, c.robots, c.t_s, c.at[0], c.at[1]);
                if std::env::var_os("FLEET_DEBUG").is_some() {
                    for r in &c.robots {
                        let p = plan.plans.iter().find(|p| &p.robot == r).expect("plan");
                        let near: Vec<_> = p.path.iter().filter(|q| (q.t - c.t_s).abs() < 4.0).map(|q| format!("({:.1},{:.1},{:.2}@{:.1})", q.x, q.y, q.heading, q.t)).collect();
                        eprintln!("    {r}: {}", near.join(" "));
                    }
                }
            }
            let alone = planner.independent(&router, &req).expect("independent");
            let alone_conflicts = check(router.graph(), &alone, &CheckParams::new(planner.separation_m()));
            eprintln!(
                "{name} {n} robots: makespan {:.1} s vs bound {:.1} s (ratio {:.3}; first plan {:.3}, {} rounds kept), sum {:.1} s vs {:.1} s (ratio {:.3}), waits {:.1} s, {} orders; checker: {} conflicts in the plan, {} in independent routes",
                plan.makespan_s,
                plan.lower_bound_makespan_s,
                plan.makespan_s / plan.lower_bound_makespan_s,
                plan.first_makespan_s / plan.lower_bound_makespan_s,
                plan.improve_rounds,
                plan.sum_of_times_s,
                plan.lower_bound_sum_s,
                plan.sum_of_times_s / plan.lower_bound_sum_s,
                plan.total_wait_s,
                plan.attempts,
                conflicts.len(),
                alone_conflicts.len(),
            );
            group.bench_function(format!("{n}_robots"), |b| b.iter(|| black_box(planner.plan(&router, &req).expect("plan"))));
            if plan.improve_rounds > 0 {
                // The same request without improvement rounds: the time to the first plan.
                let first = FleetPlanner::new(&router, FleetParams { improve_s: 0.0, improve_states: 0, ..FleetParams::default() }).expect("planner");
                group.bench_function(format!("{n}_robots_first_plan"), |b| b.iter(|| black_box(first.plan(&router, &req).expect("plan"))));
            }
        }
        if !wanted(&format!("{name}/prepare")) {
            continue;
        }
        group.bench_function("prepare", |b| b.iter(|| black_box(FleetPlanner::new(&router, FleetParams::default()).expect("planner"))));
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
