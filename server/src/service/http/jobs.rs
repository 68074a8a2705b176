//! `/v1/jobs`: state, progress events (SSE), cancel; and re-processing a
//! map with other parameters (`POST /v1/maps/{id}/jobs`).

use std::convert::Infallible;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse as _, Response};
use axum::routing::{get, post};
use futures_util::Stream;
use tokio::sync::broadcast::error::RecvError;

use super::{Api, AppState};
use crate::service::auth::{Manager, Reader};
use crate::service::db;
use crate::service::db::jobs::JobRow;
use crate::service::error::{AppError, AppJson, AppPath, AppResult};
use crate::service::pipeline;

pub(super) fn routes(api: Api) -> Api {
    api.route("/v1/jobs/{id}", get(show))
        .route("/v1/jobs/{id}/events", get(events))
        .route("/v1/jobs/{id}/cancel", post(cancel))
        .route("/v1/maps/{id}/jobs", post(reprocess))
}

/// A job as the API shows it.
pub(super) fn job_json(job: &JobRow) -> serde_json::Value {
    serde_json::json!({
        "id": job.id,
        "map_id": job.map_id,
        "state": job.state,
        "stage": job.stage,
        "progress": job.progress,
        "timings": serde_json::from_str::<serde_json::Value>(&job.timings).unwrap_or_default(),
        "error": job.error,
        "cancel_requested": job.cancel_requested,
        "attempts": job.attempts,
        "version": job.version,
        "params": serde_json::from_str::<serde_json::Value>(&job.params).unwrap_or_default(),
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
    })
}

async fn find(state: &AppState, id: &str) -> AppResult<JobRow> {
    db::jobs::get(&state.db, id).await?.ok_or_else(|| AppError::not_found("job", id))
}

async fn show(State(state): State<AppState>, _: Reader, AppPath(id): AppPath<String>) -> AppResult<AppJson<serde_json::Value>> {
    Ok(AppJson(job_json(&find(&state, &id).await?)))
}

struct Watch {
    db: sqlx::SqlitePool,
    id: String,
    rx: tokio::sync::broadcast::Receiver<crate::service::queue::JobEvent>,
    last: Option<(String, Option<String>, f64)>,
    done: bool,
}

/// Server-sent events: a `progress` event whenever the job changes, then
/// one `done` event when it ends.
async fn events(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
) -> AppResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    find(&state, &id).await?;
    let watch = Watch { db: state.db.clone(), id, rx: state.queue.subscribe(), last: None, done: false };
    let stream = futures_util::stream::unfold(watch, |mut w| async move {
        if w.done {
            return None;
        }
        loop {
            let job = db::jobs::get(&w.db, &w.id).await.ok().flatten()?;
            let snapshot = (job.state.clone(), job.stage.clone(), job.progress);
            if w.last.as_ref() != Some(&snapshot) {
                w.last = Some(snapshot);
                w.done = job.is_terminal();
                let event = Event::default()
                    .event(if w.done { "done" } else { "progress" })
                    .data(job_json(&job).to_string());
                return Some((Ok(event), w));
            }
            let wait = async {
                loop {
                    match w.rx.recv().await {
                        Ok(e) if e.job_id == w.id => break,
                        Ok(_) => {}
                        Err(RecvError::Lagged(_) | RecvError::Closed) => break,
                    }
                }
            };
            let _ = tokio::time::timeout(Duration::from_secs(2), wait).await;
        }
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

async fn cancel(State(state): State<AppState>, _: Manager, AppPath(id): AppPath<String>) -> AppResult<Response> {
    let before = db::jobs::request_cancel(&state.db, &id).await?.ok_or_else(|| AppError::not_found("job", &id))?;
    match before.as_str() {
        "queued" | "running" => {
            state.queue.cancel_running(&id);
            state.queue.publish(&id);
            let job = find(&state, &id).await?;
            let status = if before == "queued" { StatusCode::OK } else { StatusCode::ACCEPTED };
            Ok((status, axum::Json(job_json(&job))).into_response())
        }
        done => Err(AppError::Conflict(format!("job {id} has already ended ({done}); nothing to cancel"))),
    }
}

/// Parses an optional JSON body (empty means `{}`), with problem+json errors.
pub(super) fn json_body(headers: &HeaderMap, body: &Bytes) -> AppResult<serde_json::Value> {
    if body.iter().all(u8::is_ascii_whitespace) {
        return Ok(serde_json::json!({}));
    }
    let ct = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    if !ct.trim_start().to_ascii_lowercase().starts_with("application/json") {
        return Err(AppError::UnsupportedMediaType("send the body as `application/json`".to_owned()));
    }
    serde_json::from_slice(body).map_err(|e| AppError::BadRequest(format!("the body is not valid JSON: {e}")))
}

/// Queues a new run of a map. Body (optional): `{"params": {...}}` with
/// pipeline parameters; missing ones take their defaults.
async fn reprocess(
    State(state): State<AppState>,
    _: Manager,
    AppPath(map_id): AppPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> AppResult<Response> {
    let body = json_body(&headers, &body)?;
    let params = match body.get("params") {
        None | Some(serde_json::Value::Null) => serde_json::json!({}),
        Some(p) => p.clone(),
    };
    if !body.is_object() {
        return Err(AppError::Unprocessable("the body must be a JSON object such as {\"params\": {}}".to_owned()));
    }
    pipeline::validate_params(&params).map_err(AppError::Unprocessable)?;
    let job = enqueue(&state, &map_id, &params.to_string(), None).await?;
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, format!("/v1/jobs/{}", job.id))], axum::Json(job_json(&job))).into_response())
}

/// Queues a job for `map_id` unless one is already queued or running (409)
/// or the queue is full (503).
pub(super) async fn enqueue(state: &AppState, map_id: &str, params: &str, trees: Option<&str>) -> AppResult<JobRow> {
    db::maps::get(&state.db, map_id).await?.ok_or_else(|| AppError::not_found("map", map_id))?;
    if let Some(active) = db::jobs::active_for_map(&state.db, map_id).await? {
        return Err(AppError::Conflict(format!(
            "map {map_id} already has job {} {}; wait for it or cancel it first",
            active.id, active.state
        )));
    }
    super::maps::ensure_queue_room(state).await?;
    let id = uuid::Uuid::new_v4().to_string();
    db::jobs::insert(&state.db, &id, map_id, params, trees).await?;
    state.queue.wake();
    find(state, &id).await
}
