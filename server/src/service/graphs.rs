//! The current navigation graph of every map, in memory: route queries and
//! graph downloads read it, never the database. An entry is replaced whole
//! (an `Arc` swap) when a new version commits.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

use sqlx::SqlitePool;

use super::db;
use super::error::AppError;
use super::pipeline::{self, GraphForms};

/// One map's current graph and its serialised forms.
#[derive(Debug)]
pub struct GraphEntry {
    /// Map version it belongs to.
    pub version: i64,
    /// The version's validator.
    pub etag: String,
    /// Forms and the routing graph.
    pub forms: GraphForms,
    /// The fleet planner's index of the graph, built on first use.
    pub fleet: std::sync::OnceLock<Result<orchard_core::fleet::FleetPlanner, orchard_core::fleet::FleetError>>,
}

impl GraphEntry {
    /// The fleet planner for this graph (built once, on first use).
    ///
    /// # Errors
    /// When the graph cannot be prepared.
    pub fn fleet_planner(&self) -> Result<&orchard_core::fleet::FleetPlanner, orchard_core::fleet::FleetError> {
        self.fleet
            .get_or_init(|| orchard_core::fleet::FleetPlanner::new(&self.forms.router, orchard_core::fleet::FleetParams::default()))
            .as_ref()
            .map_err(Clone::clone)
    }
}

impl std::ops::Deref for GraphEntry {
    type Target = GraphForms;
    fn deref(&self) -> &GraphForms {
        &self.forms
    }
}

/// Map id → current graph.
#[derive(Debug, Clone, Default)]
pub struct GraphCache {
    inner: Arc<RwLock<HashMap<String, Arc<GraphEntry>>>>,
}

impl GraphCache {
    /// The cached entry, if any.
    #[must_use]
    pub fn get(&self, map_id: &str) -> Option<Arc<GraphEntry>> {
        self.inner.read().unwrap_or_else(std::sync::PoisonError::into_inner).get(map_id).cloned()
    }

    /// The cached entry, loading it from the database on a miss; `None`
    /// while the map has no version.
    ///
    /// # Errors
    /// Database errors, or a stored graph that no longer parses.
    pub async fn get_or_load(&self, db: &SqlitePool, map_id: &str) -> Result<Option<Arc<GraphEntry>>, AppError> {
        if let Some(entry) = self.get(map_id) {
            return Ok(Some(entry));
        }
        self.refresh(db, map_id).await?;
        Ok(self.get(map_id))
    }

    /// Reloads a map's current graph from the database.
    ///
    /// # Errors
    /// Database errors, or a stored graph that no longer parses.
    pub async fn refresh(&self, db: &SqlitePool, map_id: &str) -> Result<(), AppError> {
        let Some(v) = db::results::current(db, map_id).await? else {
            return Ok(());
        };
        let Some(json) = db::results::graph(db, map_id, v.version).await? else {
            return Ok(());
        };
        let forms = tokio::task::spawn_blocking(move || pipeline::graph_forms(&json))
            .await
            .map_err(|e| AppError::Internal(anyhow::anyhow!("graph task: {e}")))?
            .map_err(|e| AppError::Internal(anyhow::anyhow!("stored graph of {map_id}: {e}")))?;
        let entry = Arc::new(GraphEntry { version: v.version, etag: v.etag, forms, fleet: std::sync::OnceLock::new() });
        let mut map = self.inner.write().unwrap_or_else(std::sync::PoisonError::into_inner);
        if map.get(map_id).is_none_or(|old| old.version <= entry.version) {
            map.insert(map_id.to_owned(), entry);
        }
        Ok(())
    }

    /// Loads every map's current graph (at start).
    ///
    /// # Errors
    /// Database errors.
    pub async fn warm(&self, db: &SqlitePool) -> Result<usize, AppError> {
        let all = db::results::all_current(db).await?;
        for (map_id, _) in &all {
            if let Err(err) = self.refresh(db, map_id).await {
                tracing::warn!(map.id = %map_id, cause = %err, "could not load a graph");
            }
        }
        Ok(all.len())
    }

    /// Forgets a map.
    pub async fn remove(&self, map_id: &str) {
        self.inner.write().unwrap_or_else(std::sync::PoisonError::into_inner).remove(map_id);
    }
}
