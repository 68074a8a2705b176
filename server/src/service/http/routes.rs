//! Route queries over the in-memory graph of a map's current version:
//! `POST /v1/maps/{id}/routes` (one) and `/routes/batch` (many robots,
//! planned in parallel off the runtime). Poses are in the map frame.

use std::time::Instant;

use axum::body::Bytes;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::routing::post;
use orchard_core::graph::{Pose, Side, VehicleKind};
use orchard_core::route::{Goal, Route, RouteQuery};
use serde::Deserialize;

use super::jobs::json_body;
use super::{Api, AppState};
use crate::service::auth::Reader;
use crate::service::error::{AppError, AppJson, AppPath, AppResult};
use crate::service::graphs::GraphEntry;
use crate::service::metrics::Metrics;

/// Most queries in one batch.
pub(super) const MAX_BATCH: usize = 1000;

pub(super) fn routes(api: Api) -> Api {
    api.route("/v1/maps/{id}/routes", post(single)).route("/v1/maps/{id}/routes/batch", post(batch))
}

/// A pose in the map frame.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MapPose {
    x: f64,
    y: f64,
    heading: f64,
}

impl MapPose {
    /// The pose in `g`'s local frame.
    pub(super) fn local(self, g: &orchard_core::graph::NavGraph) -> Pose {
        g.to_local(self.x, self.y, self.heading)
    }
}

/// A tree goal.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct TreeGoal {
    tree_id: u32,
    side: Side,
}

/// Where to go: a pose, or a tree and the side of its row.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GoalBody {
    pose: Option<MapPose>,
    tree: Option<TreeGoal>,
}

impl GoalBody {
    /// The goal in `g`'s local frame.
    pub(super) fn goal(self, g: &orchard_core::graph::NavGraph) -> Result<Goal, AppError> {
        match (self.pose, self.tree) {
            (Some(p), None) => Ok(Goal::Pose(p.local(g))),
            (None, Some(t)) => Ok(Goal::Tree { tree_id: t.tree_id, side: t.side }),
            _ => Err(AppError::Unprocessable("`goal` needs exactly one of `pose` or `tree`".to_owned())),
        }
    }
}

/// One route request.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RouteBody {
    /// Robot id, echoed back (batches).
    #[serde(default)]
    robot: Option<String>,
    start: MapPose,
    goal: GoalBody,
    /// The vehicle the caller drives; must match the graph's.
    #[serde(default)]
    vehicle: Option<VehicleKind>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BatchBody {
    queries: Vec<RouteBody>,
}

fn query(entry: &GraphEntry, body: &RouteBody) -> Result<RouteQuery, AppError> {
    let g = entry.router.graph();
    if let Some(kind) = body.vehicle.filter(|k| *k != g.vehicle.kind) {
        return Err(AppError::Unprocessable(format!(
            "this map's graph is built for a {:?} vehicle, not {kind:?}; re-process with params.graph.vehicle",
            g.vehicle.kind
        )));
    }
    Ok(RouteQuery { start: body.start.local(g), goal: body.goal.goal(g)? })
}

fn route_json(entry: &GraphEntry, route: &Route) -> serde_json::Value {
    let g = entry.router.graph();
    let poses: Vec<_> = route.poses.iter().map(|&p: &Pose| {
        let [x, y, h] = g.to_map(p);
        serde_json::json!({ "x": x, "y": y, "heading": h })
    }).collect();
    serde_json::json!({
        "frame": "map",
        "length_m": route.length_m,
        "time_s": route.time_s,
        "poses": poses,
        "node_ids": route.node_ids,
        "edge_ids": route.edge_ids,
    })
}

/// Plans one query; the search itself is timed into `metrics`.
fn plan(entry: &GraphEntry, body: &RouteBody, metrics: &Metrics) -> Result<serde_json::Value, AppError> {
    let q = query(entry, body)?;
    let started = Instant::now();
    let route = entry.with_buffers(|router, buf| router.route(&q, buf));
    metrics.observe_route_query(route.is_ok(), started.elapsed());
    let route = route.map_err(|e| AppError::Unprocessable(format!("no route: {e}")))?;
    let mut json = route_json(entry, &route);
    json["map_version"] = entry.version.into();
    if let Some(robot) = &body.robot {
        json["robot"] = robot.clone().into();
    }
    Ok(json)
}

pub(super) async fn graph_of(state: &AppState, id: &str) -> AppResult<std::sync::Arc<GraphEntry>> {
    match state.graphs.get_or_load(&state.db, id).await? {
        Some(entry) => Ok(entry),
        None => Err(super::results::current(state, id).await.err().unwrap_or_else(|| AppError::not_found("graph of map", id))),
    }
}

pub(super) fn parse<T: serde::de::DeserializeOwned>(headers: &HeaderMap, body: &Bytes) -> AppResult<T> {
    let value = json_body(headers, body)?;
    serde_json::from_value(value).map_err(|e| AppError::Unprocessable(format!("the route request does not fit: {e}")))
}

async fn single(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> AppResult<AppJson<serde_json::Value>> {
    let body: RouteBody = parse(&headers, &body)?;
    let entry = graph_of(&state, &id).await?;
    plan(&entry, &body, &state.metrics).map(AppJson)
}

async fn batch(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> AppResult<AppJson<serde_json::Value>> {
    let body: BatchBody = parse(&headers, &body)?;
    if body.queries.is_empty() || body.queries.len() > MAX_BATCH {
        return Err(AppError::Unprocessable(format!("a batch has 1 to {MAX_BATCH} queries")));
    }
    let entry = graph_of(&state, &id).await?;
    let version = entry.version;
    let metrics = std::sync::Arc::clone(&state.metrics);
    let results = tokio::task::spawn_blocking(move || plan_all(&entry, &body.queries, &metrics))
        .await
        .map_err(|e| AppError::Internal(anyhow::anyhow!("route batch: {e}")))?;
    let ok = results.iter().filter(|r| r.get("error").is_none()).count();
    Ok(AppJson(serde_json::json!({ "map_version": version, "planned": ok, "results": results })))
}

/// Plans every query, split across the cores.
fn plan_all(entry: &GraphEntry, queries: &[RouteBody], metrics: &Metrics) -> Vec<serde_json::Value> {
    let threads = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let chunk = queries.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = queries
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || {
                    part.iter()
                        .map(|q| match plan(entry, q, metrics) {
                            Ok(route) => serde_json::json!({ "robot": q.robot, "route": route }),
                            Err(e) => serde_json::json!({ "robot": q.robot, "error": e.to_string(), "status": e.status().as_u16() }),
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap_or_default()).collect()
    })
}
