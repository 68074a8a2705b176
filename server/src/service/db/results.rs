//! Queries on processed results: `map_versions` and the per-version
//! `trees`, `tree_rows`, `graph_nodes` and `graph_edges`. A version is
//! written in one transaction by [`commit_version`]; until it commits,
//! readers see the previous `maps.current_version`.

use sqlx::{SqliteConnection, SqliteExecutor};

use super::NOW;

/// A version's summary row.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct VersionRow {
    /// The map.
    pub map_id: String,
    /// 1, 2, …
    pub version: i64,
    /// The job that produced it.
    pub job_id: String,
    /// Strong validator (quoted when sent).
    pub etag: String,
    /// Detector name.
    pub detector: String,
    /// Parameters, JSON.
    pub params: String,
    /// Result files, relative to the data folder.
    pub result_dir: String,
    /// Timings and counts, JSON.
    pub report: String,
    /// RFC 3339.
    pub created_at: String,
}

/// A tree as stored and sent: map frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TreeRecord {
    /// Id within the version.
    pub id: u32,
    /// Crown centre in x and y, ground height under it in z.
    pub centre: [f64; 3],
    /// Smallest corner of the 3D box.
    pub min: [f64; 3],
    /// Largest corner of the 3D box.
    pub max: [f64; 3],
    /// Detector confidence.
    pub score: f32,
    /// Height above ground, metres.
    pub height: f32,
    /// Crown diameter, metres.
    pub crown_diameter: f32,
    /// The row it belongs to.
    pub row_id: Option<u32>,
}

/// A row of trees or a graph element with an id, coordinates and its JSON.
#[derive(Debug, Clone)]
pub struct Record {
    /// Id within the version.
    pub id: i64,
    /// Coordinates or node ids (meaning per table).
    pub a: f64,
    /// Coordinates or node ids (meaning per table).
    pub b: f64,
    /// The element as JSON.
    pub data: String,
}

/// Everything a finished run writes.
#[derive(Debug)]
pub struct NewVersion<'a> {
    /// The map.
    pub map_id: &'a str,
    /// The job.
    pub job_id: &'a str,
    /// Validator for the version's documents.
    pub etag: &'a str,
    /// Detector name.
    pub detector: &'a str,
    /// Parameters, JSON.
    pub params: &'a str,
    /// Result folder, relative.
    pub result_dir: &'a str,
    /// Graph, JSON.
    pub graph: &'a str,
    /// Report, JSON.
    pub report: &'a str,
    /// Trees.
    pub trees: &'a [TreeRecord],
    /// Rows: id, unused, unused, JSON.
    pub rows: &'a [Record],
    /// Nodes: id, x, y, JSON.
    pub nodes: &'a [Record],
    /// Edges: id, from, to, JSON.
    pub edges: &'a [Record],
}

/// Writes a version and makes it the map's current one. Call inside a
/// transaction; returns the new version number.
///
/// # Errors
/// Database errors (a foreign-key error when the map was deleted meanwhile).
pub async fn commit_version(conn: &mut SqliteConnection, v: &NewVersion<'_>) -> Result<i64, sqlx::Error> {
    let version: i64 = sqlx::query_scalar("SELECT COALESCE(MAX(version), 0) + 1 FROM map_versions WHERE map_id = ?")
        .bind(v.map_id)
        .fetch_one(&mut *conn)
        .await?;
    sqlx::query(&format!(
        "INSERT INTO map_versions (map_id, version, job_id, etag, detector, params, result_dir, graph, report, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, {NOW})"
    ))
    .bind(v.map_id)
    .bind(version)
    .bind(v.job_id)
    .bind(v.etag)
    .bind(v.detector)
    .bind(v.params)
    .bind(v.result_dir)
    .bind(v.graph)
    .bind(v.report)
    .execute(&mut *conn)
    .await?;
    for t in v.trees {
        sqlx::query(
            "INSERT INTO trees (map_id, version, tree_id, x, y, z, min_x, min_y, min_z, max_x, max_y, max_z, score, height, \
             crown_diameter, row_id) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(v.map_id)
        .bind(version)
        .bind(i64::from(t.id))
        .bind(t.centre[0])
        .bind(t.centre[1])
        .bind(t.centre[2])
        .bind(t.min[0])
        .bind(t.min[1])
        .bind(t.min[2])
        .bind(t.max[0])
        .bind(t.max[1])
        .bind(t.max[2])
        .bind(f64::from(t.score))
        .bind(f64::from(t.height))
        .bind(f64::from(t.crown_diameter))
        .bind(t.row_id.map(i64::from))
        .execute(&mut *conn)
        .await?;
    }
    for r in v.rows {
        sqlx::query("INSERT INTO tree_rows (map_id, version, row_id, data) VALUES (?, ?, ?, ?)")
            .bind(v.map_id)
            .bind(version)
            .bind(r.id)
            .bind(&r.data)
            .execute(&mut *conn)
            .await?;
    }
    for n in v.nodes {
        sqlx::query("INSERT INTO graph_nodes (map_id, version, node_id, x, y, data) VALUES (?, ?, ?, ?, ?, ?)")
            .bind(v.map_id)
            .bind(version)
            .bind(n.id)
            .bind(n.a)
            .bind(n.b)
            .bind(&n.data)
            .execute(&mut *conn)
            .await?;
    }
    for e in v.edges {
        #[expect(clippy::cast_possible_truncation, reason = "node ids are stored as exact integers in f64")]
        let (from, to) = (e.a as i64, e.b as i64);
        sqlx::query("INSERT INTO graph_edges (map_id, version, edge_id, from_node, to_node, data) VALUES (?, ?, ?, ?, ?, ?)")
            .bind(v.map_id)
            .bind(version)
            .bind(e.id)
            .bind(from)
            .bind(to)
            .bind(&e.data)
            .execute(&mut *conn)
            .await?;
    }
    sqlx::query("UPDATE maps SET current_version = ? WHERE id = ?").bind(version).bind(v.map_id).execute(&mut *conn).await?;
    Ok(version)
}

const VERSION_COLUMNS: &str = "v.map_id, v.version, v.job_id, v.etag, v.detector, v.params, v.result_dir, v.report, v.created_at";

/// The map's current version, if one has committed.
///
/// # Errors
/// Database errors.
pub async fn current(db: impl SqliteExecutor<'_>, map_id: &str) -> Result<Option<VersionRow>, sqlx::Error> {
    sqlx::query_as(&format!(
        "SELECT {VERSION_COLUMNS} FROM maps m JOIN map_versions v ON v.map_id = m.id AND v.version = m.current_version \
         WHERE m.id = ?"
    ))
    .bind(map_id)
    .fetch_optional(db)
    .await
}

/// Every version of a map, oldest first.
///
/// # Errors
/// Database errors.
pub async fn versions(db: impl SqliteExecutor<'_>, map_id: &str) -> Result<Vec<VersionRow>, sqlx::Error> {
    sqlx::query_as(&format!("SELECT {VERSION_COLUMNS} FROM map_versions v WHERE v.map_id = ? ORDER BY v.version"))
        .bind(map_id)
        .fetch_all(db)
        .await
}

/// A version's trees, by id.
///
/// # Errors
/// Database errors.
pub async fn trees(db: impl SqliteExecutor<'_>, map_id: &str, version: i64) -> Result<Vec<TreeRecord>, sqlx::Error> {
    type TreeTuple = (i64, f64, f64, f64, f64, f64, f64, f64, f64, f64, f64, f64, f64, Option<i64>);
    let rows: Vec<TreeTuple> = sqlx::query_as(
        "SELECT tree_id, x, y, z, min_x, min_y, min_z, max_x, max_y, max_z, score, height, crown_diameter, row_id \
         FROM trees WHERE map_id = ? AND version = ? ORDER BY tree_id",
    )
    .bind(map_id)
    .bind(version)
    .fetch_all(db)
    .await?;
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "stored from u32 and f32 values")]
    let trees = rows
        .into_iter()
        .map(|r| TreeRecord {
            id: r.0 as u32,
            centre: [r.1, r.2, r.3],
            min: [r.4, r.5, r.6],
            max: [r.7, r.8, r.9],
            score: r.10 as f32,
            height: r.11 as f32,
            crown_diameter: r.12 as f32,
            row_id: r.13.map(|v| v as u32),
        })
        .collect();
    Ok(trees)
}

/// A version's rows, as their stored JSON, by id.
///
/// # Errors
/// Database errors.
pub async fn rows(db: impl SqliteExecutor<'_>, map_id: &str, version: i64) -> Result<Vec<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT data FROM tree_rows WHERE map_id = ? AND version = ? ORDER BY row_id")
        .bind(map_id)
        .bind(version)
        .fetch_all(db)
        .await
}

/// Counts of `(trees, rows, nodes, edges)` stored for a version.
///
/// # Errors
/// Database errors.
pub async fn counts(db: impl SqliteExecutor<'_>, map_id: &str, version: i64) -> Result<(i64, i64, i64, i64), sqlx::Error> {
    sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM trees WHERE map_id = ?1 AND version = ?2), \
         (SELECT COUNT(*) FROM tree_rows WHERE map_id = ?1 AND version = ?2), \
         (SELECT COUNT(*) FROM graph_nodes WHERE map_id = ?1 AND version = ?2), \
         (SELECT COUNT(*) FROM graph_edges WHERE map_id = ?1 AND version = ?2)",
    )
    .bind(map_id)
    .bind(version)
    .fetch_one(db)
    .await
}

/// The stored graph JSON of a version.
///
/// # Errors
/// Database errors.
pub async fn graph(db: impl SqliteExecutor<'_>, map_id: &str, version: i64) -> Result<Option<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT graph FROM map_versions WHERE map_id = ? AND version = ?")
        .bind(map_id)
        .bind(version)
        .fetch_optional(db)
        .await
}

/// `(map_id, version)` of every map's current version (to warm the graph cache).
///
/// # Errors
/// Database errors.
pub async fn all_current(db: impl SqliteExecutor<'_>) -> Result<Vec<(String, i64)>, sqlx::Error> {
    sqlx::query_as("SELECT id, current_version FROM maps WHERE current_version IS NOT NULL").fetch_all(db).await
}
