//! Reading a map's current version: trees, rows, the navigation graph
//! (JSON, compact, GeoJSON), the occupancy map and the classified cloud;
//! and `PUT /trees`, which replaces detection with the user's trees and
//! rebuilds everything after it.

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse as _, Response};
use axum::routing::get;
use serde::Deserialize;

use super::conditional::{etag, respond};
use super::jobs::{enqueue, job_json, json_body};
use super::{Api, AppState};
use crate::service::auth::{Manager, Reader};
use crate::service::db;
use crate::service::db::results::VersionRow;
use crate::service::error::{AppError, AppPath, AppQuery, AppResult};
use crate::service::pipeline::UserTree;

pub(super) fn routes(api: Api) -> Api {
    api.route("/v1/maps/{id}/trees", get(trees).put(put_trees))
        .route("/v1/maps/{id}/rows", get(rows))
        .route("/v1/maps/{id}/graph", get(graph))
        .route("/v1/maps/{id}/graph.geojson", get(graph_geojson))
        .route("/v1/maps/{id}/occupancy", get(occupancy))
        .route("/v1/maps/{id}/classified.las", get(classified))
        .route("/v1/maps/{id}/recording.rrd", get(recording))
}

/// The current version of a map: 404 for no map, 409 while none has committed.
pub(super) async fn current(state: &AppState, id: &str) -> AppResult<VersionRow> {
    if let Some(v) = db::results::current(&state.db, id).await? {
        return Ok(v);
    }
    if db::maps::get(&state.db, id).await?.is_none() {
        return Err(AppError::not_found("map", id));
    }
    let job = db::jobs::latest_for_map(&state.db, id).await?;
    let why = job.map_or_else(|| "no job".to_owned(), |j| format!("job {} is {}", j.id, j.state));
    Err(AppError::Conflict(format!("map {id} has no processed version yet ({why})")))
}

async fn trees(State(state): State<AppState>, _: Reader, AppPath(id): AppPath<String>, headers: HeaderMap) -> AppResult<Response> {
    let v = current(&state, &id).await?;
    let trees = db::results::trees(&state.db, &id, v.version).await?;
    let body = serde_json::json!({ "map_id": id, "version": v.version, "frame": "map", "detector": v.detector, "trees": trees });
    Ok(respond(&headers, &etag(&v.etag, "trees"), "application/json", body.to_string()))
}

async fn rows(State(state): State<AppState>, _: Reader, AppPath(id): AppPath<String>, headers: HeaderMap) -> AppResult<Response> {
    let v = current(&state, &id).await?;
    let rows: Vec<serde_json::Value> =
        db::results::rows(&state.db, &id, v.version).await?.iter().filter_map(|r| serde_json::from_str(r).ok()).collect();
    let report: serde_json::Value = serde_json::from_str(&v.report).unwrap_or_default();
    let row_map = &report["row_map"];
    let body = serde_json::json!({
        "map_id": id,
        "version": v.version,
        "frame": "map",
        "direction": row_map["direction"],
        "spacing_m": row_map["spacing_m"],
        "rows": rows,
        "corridors": row_map["corridors"],
    });
    Ok(respond(&headers, &etag(&v.etag, "rows"), "application/json", body.to_string()))
}

#[derive(Debug, Deserialize)]
struct GraphQuery {
    /// `full` (default) or `compact`.
    form: Option<String>,
}

async fn graph(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    AppQuery(q): AppQuery<GraphQuery>,
    headers: HeaderMap,
) -> AppResult<Response> {
    let entry = state.graphs.get_or_load(&state.db, &id).await?;
    let Some(entry) = entry else {
        return current(&state, &id).await.map(|_| StatusCode::CONFLICT.into_response());
    };
    match q.form.as_deref().unwrap_or("full") {
        "full" => Ok(respond(&headers, &etag(&entry.etag, "graph"), "application/json", entry.json.clone())),
        "compact" => Ok(respond(&headers, &etag(&entry.etag, "graph-compact"), "application/json", entry.compact.clone())),
        other => Err(AppError::BadRequest(format!("`form` is `full` or `compact`, not `{other}`"))),
    }
}

async fn graph_geojson(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    headers: HeaderMap,
) -> AppResult<Response> {
    let Some(entry) = state.graphs.get_or_load(&state.db, &id).await? else {
        return current(&state, &id).await.map(|_| StatusCode::CONFLICT.into_response());
    };
    Ok(respond(&headers, &etag(&entry.etag, "geojson"), "application/geo+json", entry.geojson.clone()))
}

#[derive(Debug, Deserialize)]
struct OccupancyQuery {
    /// `pgm` (default) or `yaml`.
    format: Option<String>,
}

async fn occupancy(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    AppQuery(q): AppQuery<OccupancyQuery>,
    headers: HeaderMap,
) -> AppResult<Response> {
    let v = current(&state, &id).await?;
    let (file, content_type) = match q.format.as_deref().unwrap_or("pgm") {
        "pgm" => ("occupancy.pgm", "image/x-portable-graymap"),
        "yaml" => ("occupancy.yaml", "application/yaml"),
        other => return Err(AppError::BadRequest(format!("`format` is `pgm` or `yaml`, not `{other}`"))),
    };
    let bytes = read_result(&state, &v, file).await?;
    Ok(respond(&headers, &etag(&v.etag, file), content_type, bytes))
}

async fn classified(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    headers: HeaderMap,
) -> AppResult<Response> {
    let v = current(&state, &id).await?;
    let path = state.config.data_dir.join(&v.result_dir).join("classified.las");
    let file = tokio::fs::File::open(&path).await.map_err(|e| missing_file(e, "classified.las"))?;
    let body = Body::from_stream(tokio_util::io::ReaderStream::with_capacity(file, 1 << 20));
    Ok(respond(&headers, &etag(&v.etag, "las"), "application/vnd.las", body))
}

#[derive(Debug, Deserialize)]
struct RecordingQuery {
    /// The whole cloud instead of at most `recording::DEFAULT_MAX_POINTS` points.
    full: Option<bool>,
}

/// A Rerun recording of the current version (501 in builds without the
/// `rerun` feature). Built from the version's files on a blocking thread.
async fn recording(
    State(state): State<AppState>,
    _: Reader,
    AppPath(id): AppPath<String>,
    AppQuery(q): AppQuery<RecordingQuery>,
    headers: HeaderMap,
) -> AppResult<Response> {
    use crate::recording::{self, Options, RecordingError};
    if !recording::ENABLED {
        return Err(AppError::NotImplemented(recording::NO_RERUN_SUPPORT.to_owned()));
    }
    let Some(entry) = state.graphs.get_or_load(&state.db, &id).await? else {
        return current(&state, &id).await.map(|_| StatusCode::CONFLICT.into_response());
    };
    let full = q.full.unwrap_or(false);
    let tag = etag(&entry.etag, if full { "rrd-full" } else { "rrd" });
    let not_modified = respond(&headers, &tag, "application/octet-stream", Body::empty());
    if not_modified.status() == StatusCode::NOT_MODIFIED {
        return Ok(not_modified);
    }
    let v = current(&state, &id).await?;
    let dir = state.config.data_dir.join(&v.result_dir);
    let max_read = state.config.max_points;
    let built = tokio::task::spawn_blocking(move || recording::encode_stored(&dir, entry.router.graph(), &Options::full_cloud(full), max_read))
        .await
        .map_err(|e| AppError::Internal(anyhow::anyhow!("recording task: {e}")))?;
    let rec = built.map_err(|e| match e {
        RecordingError::NotBuilt => AppError::NotImplemented(e.to_string()),
        RecordingError::Missing(_) => AppError::NotFound(e.to_string()),
        other => AppError::Internal(anyhow::anyhow!(other)),
    })?;
    let mut response = respond(&headers, &tag, "application/octet-stream", rec.bytes);
    if let Ok(value) = header::HeaderValue::from_str(&format!("attachment; filename=\"{id}.rrd\"")) {
        response.headers_mut().insert(header::CONTENT_DISPOSITION, value);
    }
    Ok(response)
}

async fn read_result(state: &AppState, v: &VersionRow, file: &str) -> AppResult<Bytes> {
    let path = state.config.data_dir.join(&v.result_dir).join(file);
    tokio::fs::read(&path).await.map(Bytes::from).map_err(|e| missing_file(e, file))
}

fn missing_file(err: std::io::Error, file: &str) -> AppError {
    if err.kind() == std::io::ErrorKind::NotFound {
        AppError::NotFound(format!("this version has no {file}"))
    } else {
        err.into()
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PutTrees {
    trees: Vec<UserTree>,
}

/// Replaces the detected trees with the caller's and queues a run that
/// rebuilds rows and graph from them (for orchards the detector gets wrong).
async fn put_trees(
    State(state): State<AppState>,
    _: Manager,
    AppPath(id): AppPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> AppResult<Response> {
    let value = json_body(&headers, &body)?;
    let put: PutTrees = serde_json::from_value(value)
        .map_err(|e| AppError::Unprocessable(format!("expected {{\"trees\": [{{\"x\", \"y\", \"crown_diameter\"}}]}}: {e}")))?;
    for (i, t) in put.trees.iter().enumerate() {
        t.check().map_err(|why| AppError::Unprocessable(format!("trees[{i}]: {why}")))?;
    }
    if put.trees.is_empty() {
        return Err(AppError::Unprocessable("`trees` is empty: give at least one tree".to_owned()));
    }
    let params = db::jobs::latest_for_map(&state.db, &id).await?.map_or_else(|| "{}".to_owned(), |j| j.params);
    let trees = serde_json::to_string(&put.trees).map_err(|e| AppError::Internal(e.into()))?;
    let job = enqueue(&state, &id, &params, Some(&trees)).await?;
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, format!("/v1/jobs/{}", job.id))], axum::Json(job_json(&job))).into_response())
}
