//! `/v1/maps`: upload (raw body or multipart), list, show, delete.

use std::collections::HashMap;

use axum::extract::{FromRequest as _, Multipart, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::TryStreamExt as _;
use serde::Deserialize;

use super::{Api, AppState};
use crate::service::auth::{Manager, Reader};
use crate::service::db;
use crate::service::db::maps::{MapRow, NewMap};
use crate::service::error::{AppError, AppJson, AppPath, AppQuery, AppResult};
use crate::service::upload::{self, TempUpload};

pub(super) fn routes(api: Api) -> Api {
    api.route(
        "/v1/maps",
        get(list).post(upload).layer(axum::extract::DefaultBodyLimit::disable()),
    )
    .route("/v1/maps/{id}", get(show).delete(remove))
}

/// Query parameters of a raw upload.
#[derive(Debug, Deserialize)]
struct UploadQuery {
    /// Display name; default: "map".
    name: Option<String>,
    /// Free-form JSON object, as a string.
    metadata: Option<String>,
}

/// A map as the API shows it.
pub(super) fn map_json(map: &MapRow, latest_job: Option<&str>) -> serde_json::Value {
    serde_json::json!({
        "id": map.id,
        "name": map.name,
        "sha256": map.sha256,
        "size_bytes": map.size_bytes,
        "format": map.format,
        "metadata": serde_json::from_str::<serde_json::Value>(&map.metadata).unwrap_or_default(),
        "current_version": map.current_version,
        "latest_job_id": latest_job,
        "created_at": map.created_at,
    })
}

#[tracing::instrument(skip_all, err(Debug))]
async fn upload(
    State(state): State<AppState>,
    _: Manager,
    AppQuery(query): AppQuery<UploadQuery>,
    request: Request,
) -> AppResult<Response> {
    ensure_queue_room(&state).await?;
    let limit = state.config.max_upload_bytes;
    let declared = request.headers().get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit) {
        return Err(AppError::PayloadTooLarge { limit });
    }
    let idempotency_key = header_string(request.headers(), "idempotency-key")?;
    let tmp_dir = state.config.data_dir.join("tmp");
    let content_type = header_string(request.headers(), header::CONTENT_TYPE.as_str())?.unwrap_or_default();
    let mime = content_type.split(';').next().unwrap_or("").trim().to_ascii_lowercase();
    let (temp, name, metadata) = match mime.as_str() {
        "multipart/form-data" => read_multipart(request, &tmp_dir, limit).await?,
        "" | "application/octet-stream" => {
            let body = request.into_body().into_data_stream();
            let temp = upload::stream_to_temp(body, &tmp_dir, limit).await?;
            (temp, query.name, query.metadata)
        }
        other => {
            return Err(AppError::UnsupportedMediaType(format!(
                "uploads are `application/octet-stream` (the file as the body) or `multipart/form-data` \
                 (a `file` field), not `{other}`"
            )));
        }
    };
    let metadata = parse_metadata(metadata.as_deref())?;
    let name = name.filter(|n| !n.trim().is_empty()).unwrap_or_else(|| "map".to_owned());
    if name.len() > 255 {
        return Err(AppError::BadRequest("the name is longer than 255 bytes".to_owned()));
    }
    let earlier = match &idempotency_key {
        Some(key) => db::maps::idempotency_lookup(&state.db, key).await?,
        None => None,
    };
    if let Some((sha, map_id, job_id)) = earlier {
        if sha != temp.sha256 {
            return Err(AppError::Unprocessable(
                "this Idempotency-Key was already used for different content; use a new key for a new file".into(),
            ));
        }
        return accepted(&state, StatusCode::OK, &map_id, &job_id).await;
    }
    let kind = validate(&state, &temp, &name).await?;
    let (status, map_id, job_id) = store(&state, temp, &name, &metadata, kind).await?;
    if let Some(key) = &idempotency_key {
        db::maps::idempotency_record(&state.db, key, &sha_of(&state, &map_id).await?, &map_id, &job_id).await?;
    }
    state.queue.wake();
    accepted(&state, status, &map_id, &job_id).await
}

async fn sha_of(state: &AppState, map_id: &str) -> AppResult<String> {
    Ok(db::maps::get(&state.db, map_id).await?.map(|m| m.sha256).unwrap_or_default())
}

pub(super) async fn ensure_queue_room(state: &AppState) -> AppResult<()> {
    let queued = db::jobs::count_queued(&state.db).await?;
    if queued >= i64::from(state.config.queue_capacity) {
        return Err(AppError::Unavailable {
            detail: format!("the processing queue is full ({queued} jobs waiting); retry later"),
            retry_after: crate::service::config::DEFAULT_RETRY_AFTER_SECS,
        });
    }
    Ok(())
}

fn header_string(headers: &HeaderMap, name: &str) -> AppResult<Option<String>> {
    headers
        .get(name)
        .map(|v| v.to_str().map(str::to_owned).map_err(|_| AppError::BadRequest(format!("header {name} is not text"))))
        .transpose()
}

fn parse_metadata(raw: Option<&str>) -> AppResult<String> {
    let Some(raw) = raw.filter(|r| !r.trim().is_empty()) else {
        return Ok("{}".to_owned());
    };
    match serde_json::from_str::<serde_json::Value>(raw) {
        Ok(v @ serde_json::Value::Object(_)) => Ok(v.to_string()),
        _ => Err(AppError::BadRequest("`metadata` must be a JSON object".to_owned())),
    }
}

async fn read_multipart(request: Request, tmp_dir: &std::path::Path, limit: u64) -> AppResult<(TempUpload, Option<String>, Option<String>)> {
    let mut form = Multipart::from_request(request, &())
        .await
        .map_err(|e| AppError::BadRequest(format!("multipart body: {}", e.body_text())))?;
    let (mut temp, mut name, mut metadata) = (None, None, None);
    while let Some(field) = form.next_field().await.map_err(|e| AppError::BadRequest(format!("multipart body: {e}")))? {
        match field.name().unwrap_or("") {
            "file" => {
                if name.is_none() {
                    name = field.file_name().map(str::to_owned);
                }
                let stream = field.map_err(|e| e.to_string());
                temp = Some(upload::stream_to_temp(stream, tmp_dir, limit).await?);
            }
            "name" => name = Some(field.text().await.map_err(|e| AppError::BadRequest(e.to_string()))?),
            "metadata" => metadata = Some(field.text().await.map_err(|e| AppError::BadRequest(e.to_string()))?),
            _ => {}
        }
    }
    let temp = temp.ok_or_else(|| AppError::BadRequest("the form has no `file` field with the point cloud".to_owned()))?;
    Ok((temp, name, metadata))
}

async fn validate(state: &AppState, temp: &TempUpload, name: &str) -> AppResult<orchard_core::io::FormatKind> {
    let (path, name, size) = (temp.path().to_owned(), name.to_owned(), temp.size);
    let (full, max_points) = (state.config.full_validation_bytes, state.config.max_points);
    let validated = tokio::task::spawn_blocking(move || upload::validate(&path, &name, size, full, max_points))
        .await
        .map_err(|e| AppError::Internal(anyhow::anyhow!("validation task: {e}")))??;
    Ok(validated.kind)
}

/// Stores a validated upload: the same content returns the existing map;
/// a new one gets its blob, map row and first job in one transaction.
async fn store(
    state: &AppState,
    temp: TempUpload,
    name: &str,
    metadata: &str,
    kind: orchard_core::io::FormatKind,
) -> AppResult<(StatusCode, String, String)> {
    if let Some(existing) = existing_map(state, &temp.sha256).await? {
        return Ok(existing);
    }
    let format = upload::kind_name(kind);
    let blob_rel = format!("blobs/{}.{format}", temp.sha256);
    let (map_id, job_id) = (uuid::Uuid::new_v4().to_string(), uuid::Uuid::new_v4().to_string());
    let size = i64::try_from(temp.size).unwrap_or(i64::MAX);
    let sha = temp.sha256.clone();
    temp.persist(&state.config.data_dir.join(&blob_rel))?;
    let mut tx = state.db.begin().await?;
    let new = NewMap { id: &map_id, name, sha256: &sha, size_bytes: size, format, blob_path: &blob_rel, metadata };
    match db::maps::insert(&mut *tx, &new).await {
        Err(e) if db::is_unique_violation(&e) => {
            drop(tx);
            return existing_map(state, &sha).await?.ok_or_else(|| AppError::Internal(anyhow::anyhow!("map vanished")));
        }
        other => other?,
    }
    db::jobs::insert(&mut *tx, &job_id, &map_id, "{}", None).await?;
    // Without this the map and its job are dropped together.
    tx.commit().await?;
    tracing::info!(map.id = %map_id, job.id = %job_id, bytes = size, format, "map uploaded");
    Ok((StatusCode::ACCEPTED, map_id, job_id))
}

async fn existing_map(state: &AppState, sha: &str) -> AppResult<Option<(StatusCode, String, String)>> {
    let Some(map) = db::maps::find_by_sha256(&state.db, sha).await? else {
        return Ok(None);
    };
    let job = db::jobs::latest_for_map(&state.db, &map.id).await?.map(|j| j.id).unwrap_or_default();
    Ok(Some((StatusCode::OK, map.id, job)))
}

async fn accepted(state: &AppState, status: StatusCode, map_id: &str, job_id: &str) -> AppResult<Response> {
    let map = db::maps::get(&state.db, map_id).await?.ok_or_else(|| AppError::not_found("map", map_id))?;
    let body = serde_json::json!({
        "map_id": map_id,
        "job_id": job_id,
        "duplicate": status == StatusCode::OK,
        "map": map_json(&map, Some(job_id)),
    });
    let location = format!("/v1/jobs/{job_id}");
    Ok((status, [(header::LOCATION, location)], axum::Json(body)).into_response())
}

#[derive(Debug, Deserialize)]
struct ListQuery {
    limit: Option<i64>,
    offset: Option<i64>,
}

async fn list(State(state): State<AppState>, _: Reader, AppQuery(q): AppQuery<ListQuery>) -> AppResult<AppJson<serde_json::Value>> {
    let limit = q.limit.unwrap_or(100);
    let offset = q.offset.unwrap_or(0);
    if !(1..=1000).contains(&limit) || offset < 0 {
        return Err(AppError::BadRequest("`limit` is 1 to 1000 and `offset` at least 0".to_owned()));
    }
    let maps = db::maps::list(&state.db, limit, offset).await?;
    let items: Vec<_> = maps.iter().map(|m| map_json(m, None)).collect();
    Ok(AppJson(serde_json::json!({ "maps": items, "limit": limit, "offset": offset })))
}

async fn show(State(state): State<AppState>, _: Reader, AppPath(id): AppPath<String>) -> AppResult<AppJson<serde_json::Value>> {
    let map = db::maps::get(&state.db, &id).await?.ok_or_else(|| AppError::not_found("map", &id))?;
    let latest = db::jobs::latest_for_map(&state.db, &id).await?;
    let mut body = map_json(&map, latest.as_ref().map(|j| j.id.as_str()));
    let versions: Vec<_> = db::results::versions(&state.db, &id)
        .await?
        .into_iter()
        .map(|v| serde_json::json!({ "version": v.version, "job_id": v.job_id, "detector": v.detector, "created_at": v.created_at }))
        .collect();
    body["versions"] = serde_json::Value::Array(versions);
    if let Some(v) = map.current_version {
        let (trees, rows, nodes, edges) = db::results::counts(&state.db, &id, v).await?;
        body["counts"] = serde_json::json!({ "trees": trees, "rows": rows, "graph_nodes": nodes, "graph_edges": edges });
    }
    Ok(AppJson(body))
}

async fn remove(State(state): State<AppState>, _: Manager, AppPath(id): AppPath<String>) -> AppResult<StatusCode> {
    let map = db::maps::get(&state.db, &id).await?.ok_or_else(|| AppError::not_found("map", &id))?;
    if let Some(job) = db::jobs::active_for_map(&state.db, &id).await? {
        state.queue.cancel_running(&job.id);
    }
    let dirs: HashMap<_, _> =
        db::results::versions(&state.db, &id).await?.into_iter().map(|v| (v.version, v.result_dir)).collect();
    db::maps::delete(&state.db, &id).await?;
    state.graphs.remove(&id).await;
    let data = state.config.data_dir.clone();
    for dir in dirs.values() {
        let _ = tokio::fs::remove_dir_all(data.join(dir)).await;
    }
    let _ = tokio::fs::remove_file(data.join(&map.blob_path)).await;
    tracing::info!(map.id = %id, "map deleted");
    Ok(StatusCode::NO_CONTENT)
}
