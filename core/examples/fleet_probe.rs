//! Fleet probe: plans fleets of robots on the fleet bench's graph (the
//! 215 m block of 1929 trees) for several `random_fleet` seeds, one after
//! the other, and prints per fleet the plan time, the priority orders, the
//! first plan's and the final makespan over its bound, the rounds kept,
//! the sum of times over its bound, the waits and the checker's conflicts.
//! The README's makespans over twelve fleets come from it.
//!
//! `cargo run --release -p orchard-core --example fleet_probe -- diff 100 107,108,109,110,111,112,113,114,115,116,1,2,3`
//!
//! Arguments: `diff` or `ack` (the vehicle), the number of robots, the
//! seeds (comma-separated; default 7 + the number of robots, the bench's).
//! Environment: `IMPROVE` (`improve_s`, default the planner's), `STATES`
//! (`improve_states`, default the planner's), `ATTEMPTS` (most
//! priority orders, default 8), `REPS` (plans per fleet), `NOCHECK` (skip
//! the checker), `TOP` (print the six robots arriving last; with `WAITS`,
//! also their starts, goals and waits over 20 s), `SHOW` (robot ids,
//! comma-separated: print those robots instead of the last six), `CONFLICTS` (print the checker's conflicts), `CELL` (`cell_m`),
//! `SPACING` (the fleet's least spacing, metres; default the planner's
//! least plus 0.1 m), `SUBSET` (robot numbers, comma-separated: plan only
//! those robots of the fleet), `ALONE` (robot ids: print their routes
//! alone, every 40th pose, and stop). With `WAITS`, each robot shown also
//! lists the robots on its way after its longest wait while it waits or
//! drives there, and those that pass near its goal. The time budget is
//! 120 s.

use std::time::Instant;
use orchard_core::fleet::{check, CheckParams, FleetParams, FleetPlanner, TimedPose};
use orchard_core::graph::{GraphParams, VehicleProfile};
use orchard_core::route::Router;
use orchard_core::rows::RowParams;
use orchard_core::synth::{generate_scene, random_fleet, Family, SceneParams};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let vehicle = if args.get(1).map(String::as_str) == Some("ack") { VehicleProfile::ackermann() } else { VehicleProfile::differential_drive() };
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let seeds: Vec<u64> = args.get(3).map(|s| s.split(',').map(|x| x.parse().expect("seeds: comma-separated integers")).collect()).unwrap_or(vec![7 + n as u64]);
    let attempts: u32 = env_or("ATTEMPTS", 8);
    let scene = generate_scene(&SceneParams { size_m: [215.0, 215.0], ..SceneParams::new(Family::Structured, 11) }).expect("scene");
    let nav = scene.truth_nav(0.1, &RowParams::default(), &GraphParams { vehicle, ..GraphParams::default() }).expect("graph");
    let router = Router::new(nav.graph);
    let defaults = FleetParams::default();
    let planner = FleetPlanner::new(&router, FleetParams { time_budget_s: 120.0, max_attempts: attempts, cell_m: env_or("CELL", defaults.cell_m), improve_s: env_or("IMPROVE", defaults.improve_s), improve_states: env_or("STATES", defaults.improve_states), ..defaults }).expect("planner");
    let reps: usize = env_or("REPS", 1);
    let spacing = env_or("SPACING", planner.min_spacing_m() + 0.1);
    if let Ok(ids) = std::env::var("ALONE") {
        let req = random_fleet(&router, spacing, n, seeds[0]);
        let ind = planner.independent(&router, &req).expect("independent");
        for p in ind.iter().filter(|p| ids.split(',').any(|s| s == p.robot)) {
            let pts: Vec<String> = p.path.iter().step_by(40).map(|s| format!("({:.0},{:.0} {:.0}s)", s.x, s.y, s.t)).collect();
            println!("{} alone {:.0} s: {}", p.robot, p.total_time_s, pts.join(" "));
        }
        return;
    }
    for seed in seeds {
        let mut req = random_fleet(&router, spacing, n, seed);
        if let Ok(sub) = std::env::var("SUBSET") {
            let keep: Vec<String> = sub.split(',').map(|s| format!("robot-{s}")).collect();
            req.robots.retain(|r| keep.contains(&r.id));
        }
        for _ in 0..reps {
            let t = Instant::now();
            match planner.plan(&router, &req) {
                Ok(plan) => {
                    let el = t.elapsed().as_secs_f64();
                    let conflicts = if std::env::var_os("NOCHECK").is_some() { Vec::new() } else { check(router.graph(), &plan.plans, &CheckParams::new(planner.separation_m())) };
                    if std::env::var_os("CONFLICTS").is_some() {
                        for c in &conflicts {
                            println!("  conflict {:?} {:?} at {:.1} s ({:.1}, {:.1})", c.kind, c.robots, c.t_s, c.at[0], c.at[1]);
                        }
                    }
                    if std::env::var_os("TOP").is_some() || std::env::var_os("SHOW").is_some() {
                        let mut v: Vec<_> = plan.plans.iter().collect();
                        v.sort_by(|a, b| b.arrival_s.total_cmp(&a.arrival_s));
                        let show = std::env::var("SHOW").unwrap_or_default();
                        let shown: Vec<_> = if show.is_empty() { v.into_iter().take(6).collect() } else { v.into_iter().filter(|p| show.split(',').any(|s| s == p.robot)).collect() };
                        for p in shown {
                            let pos = plan.order.iter().position(|r| r == &p.robot).expect("every robot is in the order");
                            println!("  {} arrives {:.0} s, alone {:.0} s, waits {:.0} s in {} waits, order {pos}", p.robot, p.arrival_s, p.independent_s, p.wait_s, p.waits.len());
                            if std::env::var_os("WAITS").is_some() {
                                let r = req.robots.iter().find(|r| r.id == p.robot).expect("robot");
                                println!("    start ({:.1}, {:.1}) goal {:?} length {:.0} m", r.start.x, r.start.y, r.goals, p.length_m);
                                for w in p.waits.iter().filter(|w| w.until_s - w.from_s > 20.0) {
                                    println!("    wait at ({:.1}, {:.1}) {:.0}-{:.0} s", w.pose.x, w.pose.y, w.from_s, w.until_s);
                                }
                                // The other robots with poses `near`, from their first to their last.
                                let others_near = |what: &str, near: &dyn Fn(&TimedPose) -> bool| {
                                    for q in plan.plans.iter().filter(|q| q.robot != p.robot) {
                                        let times: Vec<f64> = q.path.iter().filter(|s| near(s)).map(|s| s.t).collect();
                                        if let (Some(a), Some(b)) = (times.first(), times.last()) {
                                            println!("    {} {what} {a:.0}-{b:.0} s", q.robot);
                                        }
                                    }
                                };
                                let close = |a: &TimedPose, b: &TimedPose, d: f32| (a.x - b.x).hypot(a.y - b.y) < d;
                                // Who is on its way after its longest wait, while it waits or drives there.
                                if let Some(w) = p.waits.iter().max_by(|a, b| (a.until_s - a.from_s).total_cmp(&(b.until_s - b.from_s))) {
                                    let after: Vec<_> = p.path.iter().filter(|s| s.t >= w.until_s).collect();
                                    let d = planner.separation_m() + 0.5;
                                    others_near("on its way after its longest wait", &|s| s.t >= w.from_s && s.t <= p.arrival_s && after.iter().any(|a| close(s, a, d)));
                                }
                                // Who passes near its goal.
                                let goal = p.path.last().expect("a path");
                                others_near("near its goal", &|s| close(s, goal, planner.separation_m()));
                            }
                        }
                        println!("  bound {:.0}", plan.lower_bound_makespan_s);
                    }
                    println!("n {n} seed {seed}: {:.3} s, {} orders, first {:.3} rounds {}, makespan ratio {:.3}, sum ratio {:.3}, waits {:.0} s, conflicts {}", el, plan.attempts, plan.first_makespan_s / plan.lower_bound_makespan_s, plan.improve_rounds, plan.makespan_s / plan.lower_bound_makespan_s, plan.sum_of_times_s / plan.lower_bound_sum_s, plan.total_wait_s, conflicts.len());
                }
                Err(e) => println!("n {n} seed {seed}: no plan after {:.3} s: {e}", t.elapsed().as_secs_f64()),
            }
        }
    }
}

/// The environment variable `name` parsed, or `default` if unset or unparsable.
fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}
