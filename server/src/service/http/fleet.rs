//! Fleet plans: `POST /v1/maps/{id}/fleet-plans` plans several robots at
//! once on a map's current graph, so that they never meet head-on, share a
//! turn area or block each other's aisle (see `orchard_core::fleet`).
//! Poses are in the map frame; times are seconds from the request.

use axum::body::Bytes;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::routing::post;
use orchard_core::fleet::{FleetError, FleetPlan, FleetRequest, MovingPlan, RobotSpec, TimedPose};
use orchard_core::graph::{NavGraph, Pose, VehicleKind};
use serde::Deserialize;

use super::routes::{graph_of, parse, GoalBody, MapPose};
use super::{Api, AppState};
use crate::service::auth::Reader;
use crate::service::error::{AppError, AppJson, AppPath, AppResult};

pub(super) fn routes(api: Api) -> Api {
    api.route("/v1/maps/{id}/fleet-plans", post(plan))
}

/// One robot to plan for.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotBody {
    id: String,
    start: MapPose,
    /// One goal, or use `goals` for a sequence.
    #[serde(default)]
    goal: Option<GoalBody>,
    #[serde(default)]
    goals: Vec<GoalBody>,
    #[serde(default)]
    speed_mps: Option<f32>,
    #[serde(default)]
    earliest_start_s: f64,
    #[serde(default)]
    dwell_s: f64,
}

/// A timed pose in the map frame.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct TimedBody {
    x: f64,
    y: f64,
    heading: f64,
    t: f64,
}

/// A robot already moving.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct MovingBody {
    robot: String,
    path: Vec<TimedBody>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FleetBody {
    robots: Vec<RobotBody>,
    #[serde(default)]
    moving: Vec<MovingBody>,
    /// The vehicle the fleet drives; must match the graph's.
    #[serde(default)]
    vehicle: Option<VehicleKind>,
}

fn request(g: &NavGraph, body: FleetBody) -> Result<FleetRequest, AppError> {
    if let Some(kind) = body.vehicle.filter(|k| *k != g.vehicle.kind) {
        return Err(AppError::Unprocessable(format!(
            "this map's graph is built for a {:?} vehicle, not {kind:?}; re-process with params.graph.vehicle",
            g.vehicle.kind
        )));
    }
    let mut robots = Vec::with_capacity(body.robots.len());
    for r in body.robots {
        let mut goals = Vec::new();
        for gb in r.goal.into_iter().chain(r.goals) {
            goals.push(gb.goal(g).map_err(|e| AppError::Unprocessable(format!("robot `{}`: {e}", r.id)))?);
        }
        robots.push(RobotSpec { id: r.id, start: r.start.local(g), goals, speed_mps: r.speed_mps, earliest_start_s: r.earliest_start_s, dwell_s: r.dwell_s });
    }
    let moving = body
        .moving
        .into_iter()
        .map(|m| {
            let path = m.path.iter().map(|p| {
                let l = g.to_local(p.x, p.y, p.heading);
                TimedPose::new(l.x, l.y, l.heading, p.t)
            });
            MovingPlan { robot: m.robot, path: path.collect() }
        })
        .collect();
    Ok(FleetRequest { robots, moving })
}

fn map_pose(g: &NavGraph, p: Pose) -> serde_json::Value {
    let [x, y, h] = g.to_map(p);
    serde_json::json!({ "x": x, "y": y, "heading": h })
}

fn plan_json(g: &NavGraph, plan: &FleetPlan, version: i64, separation: f32) -> serde_json::Value {
    let plans: Vec<_> = plan
        .plans
        .iter()
        .map(|p| {
            let path: Vec<_> = p.path.iter().map(|tp| {
                let mut v = map_pose(g, tp.pose());
                v["t"] = tp.t.into();
                v
            }).collect();
            let waits: Vec<_> = p.waits.iter().map(|w| {
                let mut v = map_pose(g, w.pose);
                v["from_s"] = w.from_s.into();
                v["until_s"] = w.until_s.into();
                v
            }).collect();
            serde_json::json!({
                "robot": p.robot,
                "path": path,
                "waits": waits,
                "goal_arrivals_s": p.goal_arrivals_s,
                "arrival_s": p.arrival_s,
                "total_time_s": p.total_time_s,
                "wait_s": p.wait_s,
                "length_m": p.length_m,
                "independent_s": p.independent_s,
            })
        })
        .collect();
    let ratio = if plan.lower_bound_makespan_s > 0.0 { plan.makespan_s / plan.lower_bound_makespan_s } else { 1.0 };
    serde_json::json!({
        "map_version": version,
        "frame": "map",
        "separation_m": separation,
        "makespan_s": plan.makespan_s,
        "sum_of_times_s": plan.sum_of_times_s,
        "total_wait_s": plan.total_wait_s,
        "lower_bound_makespan_s": plan.lower_bound_makespan_s,
        "lower_bound_sum_s": plan.lower_bound_sum_s,
        "makespan_ratio": ratio,
        "attempts": plan.attempts,
        "first_makespan_s": plan.first_makespan_s,
        "improve_rounds": plan.improve_rounds,
        "order": plan.order,
        "plans": plans,
    })
}

fn fleet_error(e: &FleetError) -> AppError {
    AppError::Unprocessable(format!("no fleet plan: {e}"))
}

async fn plan(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> AppResult<AppJson<serde_json::Value>> {
    let body: FleetBody = parse(&headers, &body)?;
    let entry = graph_of(&state, &id).await?;
    tokio::task::spawn_blocking(move || {
        let g = entry.forms.router.graph();
        let req = request(g, body)?;
        let planner = entry.fleet_planner().map_err(|e| fleet_error(&e))?;
        let plan = planner.plan(&entry.forms.router, &req).map_err(|e| fleet_error(&e))?;
        Ok(AppJson(plan_json(g, &plan, entry.version, planner.separation_m())))
    })
    .await
    .map_err(|e| AppError::Internal(anyhow::anyhow!("fleet plan task: {e}")))?
}
