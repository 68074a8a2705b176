//! Operations: liveness and readiness probes, Prometheus metrics that move
//! with the traffic and the queue (and are right after a restart), and the
//! `orchard healthcheck` command the Docker image uses.

use std::collections::BTreeMap;
use std::time::Duration;

use serde_json::{json, Value};

use crate::helpers::{assert_problem, small_map, spawn_app, TestApp};

/// Samples of a Prometheus text page, keyed by name and sorted labels.
type Samples = BTreeMap<(String, Vec<(String, String)>), f64>;

/// Parses the text format strictly: every line that is not blank or a
/// comment must be `name{label="value",...} value` or `name value`.
fn parse_prometheus(text: &str) -> Samples {
    let mut samples = Samples::new();
    for line in text.lines().filter(|l| !l.trim().is_empty() && !l.starts_with('#')) {
        let name_end = line.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == ':')).unwrap_or(line.len());
        let name = &line[..name_end];
        assert!(!name.is_empty() && !name.starts_with(|c: char| c.is_ascii_digit()), "bad metric name in {line:?}");
        let mut rest = &line[name_end..];
        let mut labels = Vec::new();
        if let Some(inner) = rest.strip_prefix('{') {
            rest = inner;
            loop {
                if let Some(after) = rest.strip_prefix('}') {
                    rest = after;
                    break;
                }
                let eq = rest.find('=').unwrap_or_else(|| panic!("label without '=' in {line:?}"));
                let key = &rest[..eq];
                assert!(!key.is_empty() && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'), "bad label name in {line:?}");
                rest = rest[eq + 1..].strip_prefix('"').unwrap_or_else(|| panic!("unquoted label value in {line:?}"));
                let (mut value, mut escaped, mut end) = (String::new(), false, None);
                for (i, c) in rest.char_indices() {
                    match c {
                        _ if escaped => {
                            value.push(if c == 'n' { '\n' } else { c });
                            escaped = false;
                        }
                        '\\' => escaped = true,
                        '"' => {
                            end = Some(i);
                            break;
                        }
                        c => value.push(c),
                    }
                }
                let end = end.unwrap_or_else(|| panic!("unterminated label value in {line:?}"));
                labels.push((key.to_owned(), value));
                rest = &rest[end + 1..];
                rest = rest.strip_prefix(',').unwrap_or(rest);
            }
        }
        let value = rest.strip_prefix(' ').unwrap_or_else(|| panic!("no space before the value in {line:?}"));
        let value: f64 = value.trim_end().parse().unwrap_or_else(|_| panic!("bad value in {line:?}"));
        labels.sort();
        samples.insert((name.to_owned(), labels), value);
    }
    samples
}

/// The sample `name` with exactly `labels`, or 0 when absent.
fn sample(samples: &Samples, name: &str, labels: &[(&str, &str)]) -> f64 {
    let mut key: Vec<(String, String)> = labels.iter().map(|(k, v)| ((*k).to_owned(), (*v).to_owned())).collect();
    key.sort();
    samples.get(&(name.to_owned(), key)).copied().unwrap_or(0.0)
}

/// The sum of every sample named `name`.
fn total(samples: &Samples, name: &str) -> f64 {
    samples.iter().filter(|((n, _), _)| n == name).map(|(_, v)| v).sum()
}

async fn scrape(app: &TestApp) -> Samples {
    let r = app.client.get(app.url("/metrics")).send().await.expect("metrics");
    assert_eq!(r.status().as_u16(), 200);
    let ct = r.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
    assert_eq!(ct, "text/plain; version=0.0.4");
    parse_prometheus(&r.text().await.expect("metrics text"))
}

#[tokio::test]
async fn healthz_and_readyz_answer_200_on_a_running_app() {
    // Arrange
    let app = spawn_app(|_| {}).await;

    // Act
    let (live, alive) = app.get_json("/healthz").await;
    let (ready, readiness) = app.get_json("/readyz").await;

    // Assert
    assert_eq!((live, &alive), (200, &json!({ "status": "ok" })));
    assert_eq!(ready, 200, "{readiness}");
    assert_eq!(readiness["checks"], json!({ "database": "ok", "migrations": "ok", "workers": "ok" }));
    app.stop().await;
}

#[tokio::test]
async fn readyz_is_503_and_names_the_migrations_when_one_is_missing() {
    // Arrange: forget the applied migrations behind the running server's back
    let app = spawn_app(|_| {}).await;
    let db = sqlx::SqlitePool::connect(&format!("sqlite://{}", app.dir.path().join("orchard.db").display())).await.expect("db");
    sqlx::query("DELETE FROM _sqlx_migrations").execute(&db).await.expect("delete");
    db.close().await;

    // Act
    let r = app.client.get(app.url("/readyz")).send().await.expect("readyz");

    // Assert
    let problem = assert_problem(r, 503).await;
    assert!(problem["detail"].as_str().is_some_and(|d| d.contains("migrations")), "{problem}");
    assert_ne!(problem["checks"]["migrations"], "ok", "{problem}");
    assert_eq!(problem["checks"]["database"], "ok", "{problem}");
    assert_eq!(problem["checks"]["workers"], "ok", "{problem}");
    app.stop().await;
}

#[tokio::test]
async fn metrics_parse_as_prometheus_text_and_count_requests_by_route() {
    // Arrange
    let app = spawn_app(|_| {}).await;
    let before = scrape(&app).await;
    let labels = [("route", "/v1/maps"), ("method", "GET"), ("status", "2xx")];
    let missing = [("route", "/v1/maps/{id}"), ("method", "GET"), ("status", "4xx")];

    // Act
    for _ in 0..3 {
        assert_eq!(app.get_json("/v1/maps").await.0, 200);
    }
    assert_eq!(app.get_json("/v1/maps/00000000-0000-0000-0000-000000000000").await.0, 404);
    let after = scrape(&app).await;

    // Assert
    let requests = "orchard_http_requests_total";
    assert_eq!(sample(&after, requests, &labels) - sample(&before, requests, &labels), 3.0);
    assert_eq!(sample(&after, requests, &missing) - sample(&before, requests, &missing), 1.0);
    let latency = "orchard_http_request_duration_seconds_count";
    assert_eq!(sample(&after, latency, &labels) - sample(&before, latency, &labels), 3.0);
    assert_eq!(sample(&after, "orchard_workers_running", &[]), 1.0);
    assert_eq!(sample(&after, "orchard_queue_depth", &[]), 0.0);
    app.stop().await;
}

#[tokio::test]
async fn metrics_show_jobs_stages_and_route_queries_and_job_counts_survive_a_restart() {
    // Arrange: a processed map, in a data folder that outlives the first server
    let data = tempfile::tempdir().expect("data dir");
    let app = spawn_app(|c| c.data_dir = data.path().to_path_buf()).await;
    let up = app.upload(small_map().to_vec()).await;
    assert_eq!(up.status().as_u16(), 202);
    let up: Value = up.json().await.expect("json");
    let (map_id, job_id) = (up["map_id"].as_str().expect("map id").to_owned(), up["job_id"].as_str().expect("job id").to_owned());
    let job = app.wait_job(&job_id, Duration::from_secs(120)).await;
    assert_eq!(job["state"], "succeeded", "{job}");
    let before = scrape(&app).await;

    // Act: one route query, from a corridor end to a tree
    let (_, graph) = app.get_json(&format!("/v1/maps/{map_id}/graph")).await;
    let nodes = graph["nodes"].as_array().expect("nodes");
    let access = nodes.iter().find(|n| n["kind"] == "access").expect("an access node");
    let start = nodes.iter().find(|n| n["kind"] == "corridor_end").expect("a corridor end")["pose"].clone();
    let origin = graph["origin"].as_array().expect("origin");
    let at = |i: usize, key: &str| start[key].as_f64().unwrap_or(0.0) + origin[i].as_f64().unwrap_or(0.0);
    let query = json!({
        "start": { "x": at(0, "x"), "y": at(1, "y"), "heading": start["heading"] },
        "goal": { "tree": { "tree_id": access["tree_id"], "side": access["side"] } },
    });
    let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/routes"))).json(&query).send().await.expect("route");
    assert!(matches!(r.status().as_u16(), 200 | 422), "{}", r.status());
    let after = scrape(&app).await;

    // Assert: the job, its stages and the query are counted
    assert_eq!(sample(&after, "orchard_jobs", &[("state", "succeeded")]), 1.0);
    assert_eq!(sample(&after, "orchard_jobs", &[("state", "queued")]), 0.0);
    assert_eq!(sample(&after, "orchard_queue_depth", &[]), 0.0);
    for stage in ["read", "ground", "detect", "semantic", "rows", "graph", "write"] {
        let count = sample(&after, "orchard_pipeline_stage_duration_seconds_count", &[("stage", stage)]);
        assert_eq!(count, 1.0, "stage {stage}");
    }
    let queries = "orchard_route_query_duration_seconds_count";
    assert_eq!(total(&after, queries) - total(&before, queries), 1.0);
    let route = [("route", "/v1/maps/{id}/routes"), ("method", "POST")];
    let routed = ["2xx", "4xx"].iter().map(|s| sample(&after, "orchard_http_requests_total", &[route[0], route[1], ("status", s)])).sum::<f64>();
    assert_eq!(routed, 1.0);

    // Act and assert: a new process on the same data reads the job counts from the database
    app.stop().await;
    let again = spawn_app(|c| c.data_dir = data.path().to_path_buf()).await;
    let restarted = scrape(&again).await;
    assert_eq!(sample(&restarted, "orchard_jobs", &[("state", "succeeded")]), 1.0);
    assert_eq!(total(&restarted, "orchard_pipeline_stage_duration_seconds_count"), 0.0);
    again.stop().await;
}

#[tokio::test]
async fn the_healthcheck_command_succeeds_on_a_live_server_and_fails_without_one() {
    // Arrange
    let app = spawn_app(|_| {}).await;
    let bind = app.base.trim_start_matches("http://").to_owned();
    let closed = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("free port").to_string();

    // Act: off the runtime thread, which serves the app meanwhile
    let run = |addr: String| {
        tokio::task::spawn_blocking(move || {
            std::process::Command::new(env!("CARGO_BIN_EXE_orchard"))
                .args(["healthcheck", "--bind", &addr, "--timeout-secs", "5"])
                .env("RUST_LOG", "warn")
                .output()
                .expect("orchard healthcheck runs")
        })
    };
    let live = run(bind).await.expect("join");
    let dead = run(closed).await.expect("join");

    // Assert
    assert!(live.status.success(), "{}", String::from_utf8_lossy(&live.stderr));
    assert!(String::from_utf8_lossy(&live.stdout).contains("200"));
    assert!(!dead.status.success());
    app.stop().await;
}
