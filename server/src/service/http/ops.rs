//! Operations: `GET /healthz` (alive), `GET /readyz` (database, migrations,
//! workers), `GET /metrics` (Prometheus text), and the request span and its
//! closing log line for the trace layer.
//!
//! These routes need no role: on a server with keys anyone may call them; on
//! one without keys, loopback clients only, like every route.

use std::time::Duration;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse as _, Response};
use axum::routing::get;
use tracing::field::Empty;
use tracing::{Level, Span};

use super::{Api, AppState};
use crate::service::db;
use crate::service::error::{AppError, AppResult, PROBLEM_JSON};
use crate::service::metrics::CONTENT_TYPE;

/// How long readiness waits for the database.
const DB_CHECK_TIMEOUT: Duration = Duration::from_secs(2);

/// Routes polled by probes and scrapers, logged at DEBUG so they do not
/// drown the log.
const QUIET_ROUTES: [&str; 4] = ["/healthz", "/readyz", "/metrics", "/v1/health"];

pub(super) fn routes(api: Api) -> Api {
    api.route("/healthz", get(healthz)).route("/readyz", get(readyz)).route("/metrics", get(metrics))
}

/// Alive: answers while the process serves.
async fn healthz() -> axum::Json<serde_json::Value> {
    axum::Json(serde_json::json!({ "status": "ok" }))
}

/// Ready: 200 when every check passes, otherwise 503 naming the failed ones.
async fn readyz(State(state): State<AppState>) -> Response {
    let checks = [
        ("database", check_database(&state).await),
        ("migrations", check_migrations(&state).await),
        ("workers", check_workers(&state)),
    ];
    let report: serde_json::Map<String, serde_json::Value> = checks
        .iter()
        .map(|(name, result)| ((*name).to_owned(), result.as_ref().err().map_or_else(|| "ok".into(), |e| e.clone().into())))
        .collect();
    let failed: Vec<String> = checks.iter().filter_map(|(name, r)| r.as_ref().err().map(|e| format!("{name}: {e}"))).collect();
    if failed.is_empty() {
        return axum::Json(serde_json::json!({ "status": "ready", "checks": report })).into_response();
    }
    let status = StatusCode::SERVICE_UNAVAILABLE;
    let body = serde_json::json!({
        "type": "/problems/not-ready",
        "title": status.canonical_reason().unwrap_or("Service Unavailable"),
        "status": status.as_u16(),
        "detail": format!("not ready: {}", failed.join("; ")),
        "checks": report,
    });
    (status, [(header::CONTENT_TYPE, PROBLEM_JSON)], body.to_string()).into_response()
}

async fn check_database(state: &AppState) -> Result<(), String> {
    match tokio::time::timeout(DB_CHECK_TIMEOUT, db::ping(&state.db)).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(format!("the database does not answer: {e}")),
        Err(_) => Err(format!("the database did not answer within {} s", DB_CHECK_TIMEOUT.as_secs())),
    }
}

async fn check_migrations(state: &AppState) -> Result<(), String> {
    match tokio::time::timeout(DB_CHECK_TIMEOUT, db::missing_migrations(&state.db)).await {
        Ok(Ok(missing)) if missing.is_empty() => Ok(()),
        Ok(Ok(missing)) => Err(format!("migrations not applied: {missing:?}")),
        Ok(Err(e)) => Err(format!("cannot read the applied migrations: {e}")),
        Err(_) => Err("the migrations table did not answer in time".to_owned()),
    }
}

fn check_workers(state: &AppState) -> Result<(), String> {
    if state.queue.is_stopping() {
        return Err("the service is shutting down".to_owned());
    }
    let (running, expected) = (state.queue.running_workers(), state.config.worker_count());
    if running < expected {
        return Err(format!("{running} of {expected} workers running"));
    }
    Ok(())
}

/// Every metric; the job gauges are read from the database first.
async fn metrics(State(state): State<AppState>) -> AppResult<Response> {
    let counts = db::jobs::count_by_state(&state.db).await?;
    state.metrics.set_jobs(&counts);
    state.metrics.set_workers(state.queue.running_workers());
    let text = state.metrics.render().map_err(|e| AppError::Internal(anyhow::anyhow!("rendering metrics: {e}")))?;
    Ok(([(header::CONTENT_TYPE, CONTENT_TYPE)], text).into_response())
}

/// The span of one request: method and matched route (the pattern, not the
/// raw path, so the field stays low-cardinality); status and latency are
/// recorded by [`record_response`]. INFO, or DEBUG for probe routes.
pub(super) fn request_span(request: &Request) -> Span {
    let route = request.extensions().get::<MatchedPath>().map_or("unmatched", MatchedPath::as_str);
    let method = request.method();
    if QUIET_ROUTES.contains(&route) {
        tracing::debug_span!("request", %method, route, status = Empty, latency_ms = Empty)
    } else {
        tracing::info_span!("request", %method, route, status = Empty, latency_ms = Empty)
    }
}

/// Records the status and latency on the request's span and logs the end
/// of the request at the span's level.
pub(super) fn record_response(status: StatusCode, latency: Duration, span: &Span) {
    span.record("status", status.as_u16());
    span.record("latency_ms", (latency.as_secs_f64() * 1e6).round() / 1e3);
    if span.metadata().is_some_and(|m| *m.level() == Level::INFO) {
        tracing::info!(parent: span, "request finished");
    } else {
        tracing::debug!(parent: span, "request finished");
    }
}
