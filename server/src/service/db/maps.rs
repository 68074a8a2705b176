//! Queries on `maps`: uploaded clouds, one row per distinct content.

use sqlx::SqliteExecutor;

use super::NOW;

/// A stored map.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct MapRow {
    /// UUID.
    pub id: String,
    /// Name given at upload (file name by default).
    pub name: String,
    /// Hex SHA-256 of the uploaded bytes.
    pub sha256: String,
    /// Upload size, bytes.
    pub size_bytes: i64,
    /// `pcd`, `las` or `ply`.
    pub format: String,
    /// The uploaded cloud, relative to the data folder.
    pub blob_path: String,
    /// JSON object given at upload.
    pub metadata: String,
    /// Latest committed version, if any.
    pub current_version: Option<i64>,
    /// RFC 3339.
    pub created_at: String,
}

const COLUMNS: &str = "id, name, sha256, size_bytes, format, blob_path, metadata, current_version, created_at";

/// A map to insert.
#[derive(Debug)]
pub struct NewMap<'a> {
    /// UUID.
    pub id: &'a str,
    /// Display name.
    pub name: &'a str,
    /// Hex SHA-256.
    pub sha256: &'a str,
    /// Bytes.
    pub size_bytes: i64,
    /// Format kind.
    pub format: &'a str,
    /// Relative blob path.
    pub blob_path: &'a str,
    /// JSON object.
    pub metadata: &'a str,
}

/// Inserts a map.
///
/// # Errors
/// A unique violation when a map with the same SHA-256 exists.
pub async fn insert(db: impl SqliteExecutor<'_>, map: &NewMap<'_>) -> Result<(), sqlx::Error> {
    sqlx::query(&format!(
        "INSERT INTO maps (id, name, sha256, size_bytes, format, blob_path, metadata, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, {NOW})"
    ))
    .bind(map.id)
    .bind(map.name)
    .bind(map.sha256)
    .bind(map.size_bytes)
    .bind(map.format)
    .bind(map.blob_path)
    .bind(map.metadata)
    .execute(db)
    .await?;
    Ok(())
}

/// The map with this id.
///
/// # Errors
/// Database errors.
pub async fn get(db: impl SqliteExecutor<'_>, id: &str) -> Result<Option<MapRow>, sqlx::Error> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM maps WHERE id = ?")).bind(id).fetch_optional(db).await
}

/// The map with this content hash.
///
/// # Errors
/// Database errors.
pub async fn find_by_sha256(db: impl SqliteExecutor<'_>, sha256: &str) -> Result<Option<MapRow>, sqlx::Error> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM maps WHERE sha256 = ?")).bind(sha256).fetch_optional(db).await
}

/// Maps, newest first.
///
/// # Errors
/// Database errors.
pub async fn list(db: impl SqliteExecutor<'_>, limit: i64, offset: i64) -> Result<Vec<MapRow>, sqlx::Error> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM maps ORDER BY created_at DESC, id LIMIT ? OFFSET ?"))
        .bind(limit)
        .bind(offset)
        .fetch_all(db)
        .await
}

/// Deletes a map and, by cascade, its versions, results and jobs. Returns
/// whether it existed.
///
/// # Errors
/// Database errors.
pub async fn delete(db: impl SqliteExecutor<'_>, id: &str) -> Result<bool, sqlx::Error> {
    Ok(sqlx::query("DELETE FROM maps WHERE id = ?").bind(id).execute(db).await?.rows_affected() > 0)
}

/// The job recorded for an `Idempotency-Key`, with the content hash it was used for.
///
/// # Errors
/// Database errors.
pub async fn idempotency_lookup(
    db: impl SqliteExecutor<'_>,
    key: &str,
) -> Result<Option<(String, String, String)>, sqlx::Error> {
    sqlx::query_as("SELECT sha256, map_id, job_id FROM idempotency_keys WHERE key = ?").bind(key).fetch_optional(db).await
}

/// Records what an `Idempotency-Key` produced (first writer wins).
///
/// # Errors
/// Database errors.
pub async fn idempotency_record(
    db: impl SqliteExecutor<'_>,
    key: &str,
    sha256: &str,
    map_id: &str,
    job_id: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query(&format!(
        "INSERT OR IGNORE INTO idempotency_keys (key, sha256, map_id, job_id, created_at) VALUES (?, ?, ?, ?, {NOW})"
    ))
    .bind(key)
    .bind(sha256)
    .bind(map_id)
    .bind(job_id)
    .execute(db)
    .await?;
    Ok(())
}
