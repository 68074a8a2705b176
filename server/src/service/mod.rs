//! The map service (`orchard serve`).
//!
//! # Layout
//! - [`config`]: settings, each a flag and an environment variable.
//! - [`db`]: the SQLite store (WAL, migrations from `migrations/`).
//! - [`upload`]: streaming uploads to disk, hashing and validating them.
//! - [`queue`]: the persistent job queue's in-memory side and the workers.
//! - [`pipeline`]: the adapter to `orchard-core`'s processing.
//! - [`graphs`]: current graphs in memory, for routes and downloads.
//! - [`auth`]: API keys, roles, the loopback rule and the rate limit.
//! - [`http`]: the REST API; [`error`]: problem+json errors.
//! - [`metrics`]: Prometheus metrics (`GET /metrics`).
//!
//! [`Application::build`] opens the store, re-queues jobs whose process
//! died, binds the listener (port 0 works: [`Application::port`]) and starts
//! the workers; [`Application::run_until_stopped`] serves until the
//! shutdown future resolves, then stops the workers at a checkpoint.

pub mod auth;
pub mod config;
pub mod db;
pub mod error;
pub mod graphs;
pub mod http;
pub mod metrics;
pub mod pipeline;
pub mod priority;
pub mod queue;
pub mod upload;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use tokio::net::TcpListener;

pub use config::Config;

/// A built, bound, not yet serving application.
#[derive(Debug)]
pub struct Application {
    listener: TcpListener,
    state: http::AppState,
    workers: usize,
}

impl Application {
    /// Opens the data folder and database, re-queues interrupted jobs, loads
    /// keys and graphs, and binds the listener.
    ///
    /// # Errors
    /// When the folder, the database or the address cannot be used.
    pub async fn build(config: Config) -> anyhow::Result<Self> {
        for sub in ["tmp", "blobs", "results"] {
            let dir = config.data_dir.join(sub);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        clean_tmp(&config.data_dir.join("tmp"));
        let db_path = config.database_path();
        let db = db::connect(&db_path).await.with_context(|| format!("opening the database {}", db_path.display()))?;
        let requeued = db::jobs::requeue_running(&db).await?;
        if requeued > 0 {
            tracing::warn!(jobs = requeued, "re-queued jobs that were running when the service last stopped");
        }
        let keys = Arc::new(auth::KeyStore::load(&db).await?);
        let graphs = graphs::GraphCache::default();
        let loaded = graphs.warm(&db).await.map_err(|e| anyhow::anyhow!("loading graphs: {e}"))?;
        let listener = TcpListener::bind(config.bind).await.with_context(|| format!("binding {}", config.bind))?;
        let workers = config.worker_count();
        priority::init_pipeline_pool(config.job_priority);
        let key_count = keys.count().await;
        let state = http::AppState {
            db,
            limiter: Arc::new(auth::RateLimiter::new(config.rate_limit)),
            config: Arc::new(config),
            queue: queue::JobQueue::new(),
            graphs,
            keys,
            metrics: Arc::new(metrics::Metrics::new()?),
        };
        let addr = listener.local_addr()?;
        tracing::info!(%addr, data = %state.config.data_dir.display(), workers, graphs = loaded, "orchard map service listening");
        if key_count == 0 {
            tracing::warn!(
                "no API keys exist: only clients on this machine (loopback) are accepted; \
                 create keys with `orchard keys create --role manager|robot|dashboard`"
            );
        } else {
            tracing::info!(keys = key_count, "API keys required (Authorization: Bearer KEY)");
        }
        Ok(Self { listener, state, workers })
    }

    /// The bound address.
    ///
    /// # Errors
    /// When the socket cannot report it.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// The bound port.
    #[must_use]
    pub fn port(&self) -> u16 {
        self.local_addr().map_or(0, |a| a.port())
    }

    /// Serves until `shutdown` resolves, then stops taking work, lets running
    /// stages reach a checkpoint (their jobs go back to the queue) within the
    /// grace period, and closes the database.
    ///
    /// # Errors
    /// When serving fails.
    pub async fn run_until_stopped(self, shutdown: impl Future<Output = ()> + Send + 'static) -> anyhow::Result<()> {
        let state = self.state;
        let mut handles = Vec::new();
        for index in 0..self.workers {
            let worker = queue::Worker {
                index,
                db: state.db.clone(),
                config: Arc::clone(&state.config),
                queue: state.queue.clone(),
                graphs: state.graphs.clone(),
                metrics: Arc::clone(&state.metrics),
            };
            handles.push(worker.spawn());
        }
        state.queue.wake();
        let app = http::app(state.clone()).into_make_service_with_connect_info::<SocketAddr>();
        let served = axum::serve(self.listener, app).with_graceful_shutdown(shutdown).await;
        tracing::info!("shutting down: no new jobs; running stages stop at their next checkpoint");
        state.queue.stop();
        let grace = Duration::from_secs(state.config.shutdown_grace_secs);
        if tokio::time::timeout(grace, futures_util::future::join_all(handles)).await.is_err() {
            tracing::warn!("a stage did not reach a checkpoint in time; its job is re-queued at the next start");
        }
        state.db.close().await;
        served.context("serving")
    }
}

/// Removes uploads a previous process left half-written.
fn clean_tmp(dir: &std::path::Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
}
