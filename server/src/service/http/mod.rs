//! The REST API: shared state, one module per resource with its handlers,
//! and [`api_router`], the one place their routes are registered (recorded
//! by [`Api`] so the spec test can compare them with `api_spec/openapi.yaml`).

mod conditional;
mod console;
mod fleet;
mod jobs;
mod maps;
mod ops;
mod results;
mod routes;

use std::sync::Arc;
use std::time::Duration;

use axum::routing::{get, MethodRouter};
use axum::Router;
use sqlx::SqlitePool;
use tower_http::compression::predicate::{And, DefaultPredicate, Predicate as _, SizeAbove};
use tower_http::compression::CompressionLayer;
use tower_http::trace::TraceLayer;

use super::auth::{KeyStore, RateLimiter};
use super::config::Config;
use super::error::{log_internal_errors, AppError};
use super::graphs::GraphCache;
use super::metrics::Metrics;
use super::queue::JobQueue;

/// What every handler can reach.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The store.
    pub db: SqlitePool,
    /// Settings.
    pub config: Arc<Config>,
    /// Queue signals.
    pub queue: JobQueue,
    /// Current graphs, in memory, for route queries.
    pub graphs: GraphCache,
    /// API keys.
    pub keys: Arc<KeyStore>,
    /// Per-client rate limit.
    pub limiter: Arc<RateLimiter>,
    /// Prometheus metrics.
    pub metrics: Arc<Metrics>,
}

/// A router that records the paths it serves.
#[derive(Debug)]
pub struct Api {
    router: Router<AppState>,
    paths: Vec<&'static str>,
}

impl Api {
    fn new() -> Self {
        Self { router: Router::new(), paths: Vec::new() }
    }

    fn route(mut self, path: &'static str, methods: MethodRouter<AppState>) -> Self {
        self.paths.push(path);
        let methods = methods.fallback(|method: axum::http::Method| async move {
            AppError::MethodNotAllowed(method.to_string())
        });
        self.router = self.router.route(path, methods);
        self
    }
}

/// Every API route, without middleware or state.
#[must_use]
pub fn api_router() -> Api {
    let api = Api::new().route("/v1/health", get(health));
    let api = maps::routes(api);
    let api = results::routes(api);
    let api = jobs::routes(api);
    let api = ops::routes(api);
    let api = fleet::routes(api);
    routes::routes(api)
}

/// The paths [`api_router`] serves, in OpenAPI form (`/v1/maps/{id}`).
#[must_use]
pub fn served_paths() -> Vec<&'static str> {
    api_router().paths
}

/// The whole application: routes, authentication, compression, tracing,
/// problem+json fallbacks.
pub fn app(state: AppState) -> Router {
    api_router()
        .router
        .merge(console::router())
        .fallback(|uri: axum::http::Uri| async move { AppError::NoRoute(uri.path().to_owned()) })
        .layer(axum::middleware::from_fn_with_state(state.clone(), super::auth::authenticate))
        .layer(axum::middleware::from_fn(log_internal_errors))
        .layer(compression())
        .layer(axum::middleware::from_fn_with_state(Arc::clone(&state.metrics), super::metrics::track_requests))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(ops::request_span)
                .on_response(|r: &axum::http::Response<_>, latency, span: &tracing::Span| ops::record_response(r.status(), latency, span)),
        )
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(axum::http::StatusCode::REQUEST_TIMEOUT, Duration::from_secs(3600)))
        .with_state(state)
}

/// Responses smaller than this many bytes are sent as they are: for a route
/// answer (about 2 KB) compressing costs more CPU than it saves on any link
/// (Brotli was most of the server's time under route load).
pub const COMPRESS_MIN_BYTES: u16 = 8 * 1024;

/// The response compression every route gets: gzip, Brotli or zstd, as the
/// client's `Accept-Encoding` asks, at tower-http's default levels, for
/// bodies of at least [`COMPRESS_MIN_BYTES`] (or of unknown length) that are
/// not images or event streams.
#[must_use]
pub fn compression() -> CompressionLayer<And<DefaultPredicate, SizeAbove>> {
    CompressionLayer::new().compress_when(DefaultPredicate::new().and(SizeAbove::new(COMPRESS_MIN_BYTES)))
}

async fn health() -> axum::Json<serde_json::Value> {
    axum::Json(serde_json::json!({ "status": "ok" }))
}
