//! The SQLite store: connection setup and migrations here, one module of
//! plain async query functions per resource. Functions take any executor
//! (`&SqlitePool` or `&mut *transaction`); callers own transactions.

pub mod jobs;
pub mod keys;
pub mod maps;
pub mod results;

use std::path::Path;
use std::str::FromStr as _;
use std::time::Duration;

use sqlx::migrate::Migrator;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::SqlitePool;

/// The migrations in the repository's top-level `migrations/` folder.
pub static MIGRATOR: Migrator = sqlx::migrate!("../migrations");

/// Current time as stored in the database (RFC 3339, UTC, milliseconds).
pub(crate) const NOW: &str = "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')";

/// Opens (creating if missing) the database at `path` in WAL mode with
/// foreign keys on, and applies pending migrations.
///
/// # Errors
/// When the file cannot be opened or a migration fails.
pub async fn connect(path: &Path) -> Result<SqlitePool, sqlx::Error> {
    let url = format!("sqlite://{}", path.display());
    let options = SqliteConnectOptions::from_str(&url)?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10));
    let pool = SqlitePoolOptions::new().max_connections(8).connect_with(options).await?;
    MIGRATOR.run(&pool).await?;
    Ok(pool)
}

/// Checks that the database answers a query.
///
/// # Errors
/// Database errors.
pub async fn ping(db: &SqlitePool) -> Result<(), sqlx::Error> {
    sqlx::query("SELECT 1").execute(db).await.map(|_| ())
}

/// Versions of the repository's migrations that the database has not
/// applied successfully (empty when it is up to date).
///
/// # Errors
/// Database errors, such as a missing migrations table.
pub async fn missing_migrations(db: &SqlitePool) -> Result<Vec<i64>, sqlx::Error> {
    let applied: Vec<i64> = sqlx::query_scalar("SELECT version FROM _sqlx_migrations WHERE success = 1").fetch_all(db).await?;
    Ok(MIGRATOR
        .iter()
        .filter(|m| !m.migration_type.is_down_migration() && !applied.contains(&m.version))
        .map(|m| m.version)
        .collect())
}

/// Whether `err` is a violation of a UNIQUE or PRIMARY KEY constraint.
pub(crate) fn is_unique_violation(err: &sqlx::Error) -> bool {
    matches!(err, sqlx::Error::Database(db) if db.is_unique_violation())
}
