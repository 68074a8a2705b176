//! Queries on `api_keys`. Only SHA-256 hashes of keys are stored: keys are
//! 256 random bits, so a fast hash is enough (no password stretching needed).

use sqlx::SqliteExecutor;

use super::NOW;

/// Inserts a key's hash with its role.
///
/// # Errors
/// Database errors.
pub async fn insert(db: impl SqliteExecutor<'_>, id: &str, hash: &str, role: &str, label: &str) -> Result<(), sqlx::Error> {
    sqlx::query(&format!("INSERT INTO api_keys (id, hash, role, label, created_at) VALUES (?, ?, ?, ?, {NOW})"))
        .bind(id)
        .bind(hash)
        .bind(role)
        .bind(label)
        .execute(db)
        .await?;
    Ok(())
}

/// Every key as `(id, hash, role)`.
///
/// # Errors
/// Database errors.
pub async fn all(db: impl SqliteExecutor<'_>) -> Result<Vec<(String, String, String)>, sqlx::Error> {
    sqlx::query_as("SELECT id, hash, role FROM api_keys").fetch_all(db).await
}
