//! Queries on `jobs`: the persistent queue. A claim is one `UPDATE …
//! RETURNING` (SQLite has one writer at a time, so two workers never get
//! the same job).

use sqlx::SqliteExecutor;

use super::NOW;

/// A job as stored.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct JobRow {
    /// UUID.
    pub id: String,
    /// The map it processes.
    pub map_id: String,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    pub state: String,
    /// Pipeline parameters, JSON.
    pub params: String,
    /// User-supplied trees (JSON array), replacing detection.
    pub trees: Option<String>,
    /// Stage running or last reached.
    pub stage: Option<String>,
    /// Progress of the whole run, 0 to 1.
    pub progress: f64,
    /// `[{stage, seconds}]`, JSON.
    pub timings: String,
    /// Why it failed.
    pub error: Option<String>,
    /// Set by a cancel request while running.
    pub cancel_requested: bool,
    /// How many times a worker claimed it.
    pub attempts: i64,
    /// The map version it produced.
    pub version: Option<i64>,
    /// RFC 3339.
    pub created_at: String,
    /// RFC 3339.
    pub started_at: Option<String>,
    /// RFC 3339.
    pub finished_at: Option<String>,
}

impl JobRow {
    /// Whether the job will not change any more.
    #[must_use]
    pub fn is_terminal(&self) -> bool {
        matches!(self.state.as_str(), "succeeded" | "failed" | "cancelled")
    }
}

const COLUMNS: &str = "id, map_id, state, params, trees, stage, progress, timings, error, cancel_requested, \
                       attempts, version, created_at, started_at, finished_at";

/// Queues a job.
///
/// # Errors
/// Database errors.
pub async fn insert(
    db: impl SqliteExecutor<'_>,
    id: &str,
    map_id: &str,
    params: &str,
    trees: Option<&str>,
) -> Result<(), sqlx::Error> {
    sqlx::query(&format!(
        "INSERT INTO jobs (id, map_id, state, params, trees, created_at) VALUES (?, ?, 'queued', ?, ?, {NOW})"
    ))
    .bind(id)
    .bind(map_id)
    .bind(params)
    .bind(trees)
    .execute(db)
    .await?;
    Ok(())
}

/// Jobs waiting for a worker.
///
/// # Errors
/// Database errors.
pub async fn count_queued(db: impl SqliteExecutor<'_>) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE state = 'queued'").fetch_one(db).await
}

/// How many jobs are in each state (states without a job are left out).
///
/// # Errors
/// Database errors.
pub async fn count_by_state(db: impl SqliteExecutor<'_>) -> Result<Vec<(String, i64)>, sqlx::Error> {
    sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state").fetch_all(db).await
}

/// The job with this id.
///
/// # Errors
/// Database errors.
pub async fn get(db: impl SqliteExecutor<'_>, id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM jobs WHERE id = ?")).bind(id).fetch_optional(db).await
}

/// The newest job of a map.
///
/// # Errors
/// Database errors.
pub async fn latest_for_map(db: impl SqliteExecutor<'_>, map_id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM jobs WHERE map_id = ? ORDER BY seq DESC LIMIT 1"))
        .bind(map_id)
        .fetch_optional(db)
        .await
}

/// A queued or running job of a map, if any.
///
/// # Errors
/// Database errors.
pub async fn active_for_map(db: impl SqliteExecutor<'_>, map_id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM jobs WHERE map_id = ? AND state IN ('queued', 'running') ORDER BY seq LIMIT 1"
    ))
    .bind(map_id)
    .fetch_optional(db)
    .await
}

/// Claims the oldest queued job for a worker, atomically.
///
/// # Errors
/// Database errors.
pub async fn claim(db: impl SqliteExecutor<'_>) -> Result<Option<JobRow>, sqlx::Error> {
    sqlx::query_as(&format!(
        "UPDATE jobs SET state = 'running', attempts = attempts + 1, started_at = {NOW}, stage = NULL, progress = 0 \
         WHERE seq = (SELECT seq FROM jobs WHERE state = 'queued' ORDER BY seq LIMIT 1) AND state = 'queued' \
         RETURNING {COLUMNS}"
    ))
    .fetch_optional(db)
    .await
}

/// Puts every `running` job back in the queue (at start: their process died).
///
/// # Errors
/// Database errors.
pub async fn requeue_running(db: impl SqliteExecutor<'_>) -> Result<u64, sqlx::Error> {
    Ok(sqlx::query("UPDATE jobs SET state = 'queued', stage = NULL, progress = 0 WHERE state = 'running'")
        .execute(db)
        .await?
        .rows_affected())
}

/// Puts one running job back in the queue (shutdown reached it mid-run).
///
/// # Errors
/// Database errors.
pub async fn requeue(db: impl SqliteExecutor<'_>, id: &str) -> Result<(), sqlx::Error> {
    sqlx::query("UPDATE jobs SET state = 'queued', stage = NULL, progress = 0 WHERE id = ? AND state = 'running'")
        .bind(id)
        .execute(db)
        .await?;
    Ok(())
}

/// Records progress of a running job.
///
/// # Errors
/// Database errors.
pub async fn set_progress(
    db: impl SqliteExecutor<'_>,
    id: &str,
    stage: &str,
    progress: f64,
    timings: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query("UPDATE jobs SET stage = ?, progress = ?, timings = ? WHERE id = ? AND state = 'running'")
        .bind(stage)
        .bind(progress)
        .bind(timings)
        .bind(id)
        .execute(db)
        .await?;
    Ok(())
}

/// Ends a job as `failed` or `cancelled` with a message.
///
/// # Errors
/// Database errors.
pub async fn finish(db: impl SqliteExecutor<'_>, id: &str, state: &str, error: Option<&str>) -> Result<(), sqlx::Error> {
    sqlx::query(&format!(
        "UPDATE jobs SET state = ?, error = ?, finished_at = {NOW} WHERE id = ? AND state IN ('queued', 'running')"
    ))
    .bind(state)
    .bind(error)
    .bind(id)
    .execute(db)
    .await?;
    Ok(())
}

/// Marks a job `succeeded` with the version it produced (inside the
/// transaction that commits the version).
///
/// # Errors
/// Database errors.
pub async fn succeed(db: impl SqliteExecutor<'_>, id: &str, version: i64, timings: &str) -> Result<u64, sqlx::Error> {
    Ok(sqlx::query(&format!(
        "UPDATE jobs SET state = 'succeeded', version = ?, timings = ?, progress = 1, error = NULL, \
         finished_at = {NOW} WHERE id = ? AND state = 'running'"
    ))
    .bind(version)
    .bind(timings)
    .bind(id)
    .execute(db)
    .await?
    .rows_affected())
}

/// Cancels a job: a queued one at once, a running one by flag (its worker
/// stops at the next checkpoint). Returns the state it was in.
///
/// # Errors
/// Database errors.
pub async fn request_cancel(db: impl SqliteExecutor<'_> + Copy, id: &str) -> Result<Option<String>, sqlx::Error> {
    let state: Option<String> = sqlx::query_scalar("SELECT state FROM jobs WHERE id = ?").bind(id).fetch_optional(db).await?;
    match state.as_deref() {
        Some("queued") => finish(db, id, "cancelled", Some("cancelled before it started")).await?,
        Some("running") => {
            sqlx::query("UPDATE jobs SET cancel_requested = 1 WHERE id = ?").bind(id).execute(db).await?;
        }
        _ => {}
    }
    Ok(state)
}
