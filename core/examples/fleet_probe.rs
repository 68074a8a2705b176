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
//! Environment: `IMPROVE` (`improve_s`, default the planner's), `ATTEMPTS` (most
//! priority orders, default 8), `REPS` (plans per fleet), `NOCHECK` (skip
//! the checker), `TOP` (print the six robots arriving last; with `WAITS`,
//! also their starts, goals and waits over 20 s), `CONFLICTS` (print the checker's conflicts), `CELL` (`cell_m`),
//! `SPACING` (the fleet's least spacing, metres; default the planner's
//! least plus 0.1 m). The time budget is 120 s.

use std::time::Instant;
use orchard_core::fleet::{check, CheckParams, FleetParams, FleetPlanner};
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
    let planner = FleetPlanner::new(&router, FleetParams { time_budget_s: 120.0, max_attempts: attempts, cell_m: env_or("CELL", defaults.cell_m), improve_s: env_or("IMPROVE", defaults.improve_s), ..defaults }).expect("planner");
    let reps: usize = env_or("REPS", 1);
    for seed in seeds {
        let spacing = env_or("SPACING", planner.min_spacing_m() + 0.1);
        let req = random_fleet(&router, spacing, n, seed);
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
                    if std::env::var_os("TOP").is_some() {
                        let mut v: Vec<_> = plan.plans.iter().collect();
                        v.sort_by(|a, b| b.arrival_s.total_cmp(&a.arrival_s));
                        for p in v.iter().take(6) {
                            let pos = plan.order.iter().position(|r| r == &p.robot).expect("every robot is in the order");
                            println!("  {} arrives {:.0} s, alone {:.0} s, waits {:.0} s in {} waits, order {pos}", p.robot, p.arrival_s, p.independent_s, p.wait_s, p.waits.len());
                            if std::env::var_os("WAITS").is_some() {
                                let r = req.robots.iter().find(|r| r.id == p.robot).expect("robot");
                                println!("    start ({:.1}, {:.1}) goal {:?} length {:.0} m", r.start.x, r.start.y, r.goals, p.length_m);
                                for w in p.waits.iter().filter(|w| w.until_s - w.from_s > 20.0) {
                                    println!("    wait at ({:.1}, {:.1}) {:.0}-{:.0} s", w.pose.x, w.pose.y, w.from_s, w.until_s);
                                }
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
