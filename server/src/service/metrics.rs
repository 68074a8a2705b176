//! The service's Prometheus metrics, served as text at `GET /metrics`.
//!
//! One [`Metrics`] per application (its own registry, no global state, so
//! tests running several servers in one process do not mix their counts):
//!
//! | metric | kind | labels |
//! |---|---|---|
//! | `orchard_http_requests_total` | counter | `route` (the matched route, `unmatched` otherwise), `method`, `status` (`2xx`, `4xx`, ...) |
//! | `orchard_http_request_duration_seconds` | histogram | same |
//! | `orchard_queue_depth` | gauge | jobs waiting for a worker |
//! | `orchard_jobs` | gauge | `state` (`queued`, `running`, `succeeded`, `failed`, `cancelled`) |
//! | `orchard_workers_running` | gauge | worker tasks alive |
//! | `orchard_pipeline_stage_duration_seconds` | histogram | `stage` (`read`, `ground`, ..., `write`) |
//! | `orchard_route_query_duration_seconds` | histogram | `outcome` (`ok`, `no_route`) |
//!
//! Counters and histograms live in memory (they restart at zero with the
//! process, as Prometheus expects); the queue and job gauges are read from
//! the database at every scrape, so they are right after a restart.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::{MatchedPath, Request, State};
use axum::http::{Method, StatusCode};
use axum::middleware::Next;
use axum::response::Response;
use prometheus::{HistogramOpts, HistogramVec, IntCounterVec, IntGauge, IntGaugeVec, Opts, Registry, TextEncoder};

/// The content type of [`Metrics::render`]'s text.
pub const CONTENT_TYPE: &str = prometheus::TEXT_FORMAT;

/// Every job state, as stored in the `jobs` table.
pub const JOB_STATES: [&str; 5] = ["queued", "running", "succeeded", "failed", "cancelled"];

/// Stages the job timings name: reading, the core pipeline's stages, writing.
const STAGES: [&str; 7] = ["read", "ground", "detect", "semantic", "rows", "graph", "write"];

/// Request latency buckets, seconds: a millisecond to a minute (uploads).
const HTTP_BUCKETS: [f64; 15] = [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0];
/// Stage duration buckets, seconds: 10 ms to 10 minutes.
const STAGE_BUCKETS: [f64; 14] = [0.01, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0];
/// Route query buckets, seconds: 25 µs to half a second.
const ROUTE_BUCKETS: [f64; 13] =
    [0.000_025, 0.000_05, 0.000_1, 0.000_25, 0.000_5, 0.001, 0.002_5, 0.005, 0.01, 0.025, 0.05, 0.1, 0.5];

/// The registry and handles to every metric.
#[derive(Clone)]
pub struct Metrics {
    registry: Registry,
    http_requests: IntCounterVec,
    http_duration: HistogramVec,
    queue_depth: IntGauge,
    jobs: IntGaugeVec,
    workers: IntGauge,
    stage_duration: HistogramVec,
    route_query: HistogramVec,
}

impl std::fmt::Debug for Metrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Metrics").finish_non_exhaustive()
    }
}

impl Metrics {
    /// A registry with every metric registered (labelled series known in
    /// advance start at zero).
    ///
    /// # Errors
    /// When a metric's description is invalid (a bug).
    pub fn new() -> Result<Self, prometheus::Error> {
        let registry = Registry::new();
        let http_requests = IntCounterVec::new(
            Opts::new("orchard_http_requests_total", "HTTP requests answered, by matched route, method and status class."),
            &["route", "method", "status"],
        )?;
        let http_duration = HistogramVec::new(
            HistogramOpts::new("orchard_http_request_duration_seconds", "Time to answer an HTTP request (until the response head), seconds.")
                .buckets(HTTP_BUCKETS.to_vec()),
            &["route", "method", "status"],
        )?;
        let queue_depth = IntGauge::new("orchard_queue_depth", "Jobs waiting in the queue for a worker.")?;
        let jobs = IntGaugeVec::new(Opts::new("orchard_jobs", "Jobs in the database, by state."), &["state"])?;
        let workers = IntGauge::new("orchard_workers_running", "Pipeline worker tasks running.")?;
        let stage_duration = HistogramVec::new(
            HistogramOpts::new("orchard_pipeline_stage_duration_seconds", "Duration of each pipeline stage of succeeded jobs, seconds.")
                .buckets(STAGE_BUCKETS.to_vec()),
            &["stage"],
        )?;
        let route_query = HistogramVec::new(
            HistogramOpts::new("orchard_route_query_duration_seconds", "Time to plan one route query on the in-memory graph, seconds.")
                .buckets(ROUTE_BUCKETS.to_vec()),
            &["outcome"],
        )?;
        registry.register(Box::new(http_requests.clone()))?;
        registry.register(Box::new(http_duration.clone()))?;
        registry.register(Box::new(queue_depth.clone()))?;
        registry.register(Box::new(jobs.clone()))?;
        registry.register(Box::new(workers.clone()))?;
        registry.register(Box::new(stage_duration.clone()))?;
        registry.register(Box::new(route_query.clone()))?;
        for state in JOB_STATES {
            jobs.with_label_values(&[state]).set(0);
        }
        for stage in STAGES {
            let _ = stage_duration.with_label_values(&[stage]);
        }
        for outcome in ["ok", "no_route"] {
            let _ = route_query.with_label_values(&[outcome]);
        }
        Ok(Self { registry, http_requests, http_duration, queue_depth, jobs, workers, stage_duration, route_query })
    }

    /// Counts one answered request.
    pub fn observe_request(&self, route: &str, method: &Method, status: StatusCode, elapsed: Duration) {
        let labels = [route, method_label(method), status_class(status)];
        self.http_requests.with_label_values(&labels).inc();
        self.http_duration.with_label_values(&labels).observe(elapsed.as_secs_f64());
    }

    /// Records the stage timings (`(stage, seconds)`) of a succeeded job.
    pub fn observe_stages(&self, timings: &[(String, f64)]) {
        for (stage, seconds) in timings {
            self.stage_duration.with_label_values(&[stage.as_str()]).observe(*seconds);
        }
    }

    /// Records one route query; `routed` is false when no route was found.
    pub fn observe_route_query(&self, routed: bool, elapsed: Duration) {
        let outcome = if routed { "ok" } else { "no_route" };
        self.route_query.with_label_values(&[outcome]).observe(elapsed.as_secs_f64());
    }

    /// Sets the job gauges from `(state, count)` rows; states without a row are 0.
    pub fn set_jobs(&self, counts: &[(String, i64)]) {
        let count = |state: &str| counts.iter().find(|(s, _)| s == state).map_or(0, |(_, n)| *n);
        for state in JOB_STATES {
            self.jobs.with_label_values(&[state]).set(count(state));
        }
        self.queue_depth.set(count("queued"));
    }

    /// Sets the number of worker tasks running.
    pub fn set_workers(&self, running: usize) {
        self.workers.set(i64::try_from(running).unwrap_or(i64::MAX));
    }

    /// Every metric in the Prometheus text format ([`CONTENT_TYPE`]).
    ///
    /// # Errors
    /// When a metric cannot be encoded (a bug).
    pub fn render(&self) -> Result<String, prometheus::Error> {
        let mut text = String::new();
        TextEncoder::new().encode_utf8(&self.registry.gather(), &mut text)?;
        Ok(text)
    }
}

/// Standard methods by name; anything else as `other`, so a client cannot
/// grow the label set.
fn method_label(method: &Method) -> &'static str {
    match *method {
        Method::GET => "GET",
        Method::POST => "POST",
        Method::PUT => "PUT",
        Method::DELETE => "DELETE",
        Method::PATCH => "PATCH",
        Method::HEAD => "HEAD",
        Method::OPTIONS => "OPTIONS",
        _ => "other",
    }
}

fn status_class(status: StatusCode) -> &'static str {
    match status.as_u16() / 100 {
        1 => "1xx",
        2 => "2xx",
        3 => "3xx",
        4 => "4xx",
        _ => "5xx",
    }
}

/// Middleware: counts and times every request by its matched route (the
/// route pattern, not the raw path, so the label stays low-cardinality).
pub async fn track_requests(State(metrics): State<Arc<Metrics>>, request: Request, next: Next) -> Response {
    let started = Instant::now();
    let method = request.method().clone();
    let route = request.extensions().get::<MatchedPath>().map(|p| p.as_str().to_owned());
    let response = next.run(request).await;
    metrics.observe_request(route.as_deref().unwrap_or("unmatched"), &method, response.status(), started.elapsed());
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fresh_registry_renders_every_metric_family() {
        let metrics = Metrics::new().expect("metrics");
        let text = metrics.render().expect("text");
        for name in ["orchard_jobs", "orchard_queue_depth", "orchard_workers_running", "orchard_pipeline_stage_duration_seconds"] {
            assert!(text.contains(&format!("# TYPE {name} ")), "{name} missing in\n{text}");
        }
    }

    #[test]
    fn requests_are_counted_by_route_method_and_status_class() {
        let metrics = Metrics::new().expect("metrics");
        metrics.observe_request("/v1/maps", &Method::GET, StatusCode::OK, Duration::from_millis(3));
        metrics.observe_request("/v1/maps", &Method::GET, StatusCode::NO_CONTENT, Duration::from_millis(3));
        let text = metrics.render().expect("text");
        assert!(text.contains(r#"orchard_http_requests_total{method="GET",route="/v1/maps",status="2xx"} 2"#), "{text}");
    }

    #[test]
    fn job_gauges_count_missing_states_as_zero() {
        let metrics = Metrics::new().expect("metrics");
        metrics.set_jobs(&[("queued".to_owned(), 3), ("succeeded".to_owned(), 1)]);
        let text = metrics.render().expect("text");
        assert!(text.contains("orchard_queue_depth 3"), "{text}");
        assert!(text.contains(r#"orchard_jobs{state="failed"} 0"#), "{text}");
        assert!(text.contains(r#"orchard_jobs{state="succeeded"} 1"#), "{text}");
    }
}
