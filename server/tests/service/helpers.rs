//! `spawn_app()`: the real application on port 0 with a fresh data folder,
//! and request helpers.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use orchard_core::io::{write_pcd_to, PcdEncoding};
use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
use orchard_server::service::{Application, Config};
use serde_json::Value;

/// A running test server.
pub(crate) struct TestApp {
    pub(crate) base: String,
    pub(crate) client: reqwest::Client,
    pub(crate) dir: tempfile::TempDir,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    handle: Option<tokio::task::JoinHandle<anyhow::Result<()>>>,
}

impl TestApp {
    pub(crate) fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    pub(crate) async fn upload(&self, bytes: Vec<u8>) -> reqwest::Response {
        self.client
            .post(self.url("/v1/maps?name=test.pcd"))
            .header("content-type", "application/octet-stream")
            .body(bytes)
            .send()
            .await
            .expect("upload request")
    }

    pub(crate) async fn get_json(&self, path: &str) -> (u16, Value) {
        let r = self.client.get(self.url(path)).send().await.expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Polls a job until it ends; panics after `limit`.
    pub(crate) async fn wait_job(&self, id: &str, limit: Duration) -> Value {
        let t = Instant::now();
        loop {
            let (status, job) = self.get_json(&format!("/v1/jobs/{id}")).await;
            assert_eq!(status, 200, "{job}");
            if matches!(job["state"].as_str(), Some("succeeded" | "failed" | "cancelled")) {
                return job;
            }
            assert!(t.elapsed() < limit, "job {id} did not end in {limit:?}: {job}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    pub(crate) async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(handle) = self.handle.take() {
            let _ = handle.await;
        }
    }
}

/// Starts the application on a free loopback port; `adjust` may change the settings.
pub(crate) async fn spawn_app(adjust: impl FnOnce(&mut Config)) -> TestApp {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut config = Config::for_tests(dir.path().to_path_buf());
    adjust(&mut config);
    let app = Application::build(config).await.expect("application builds");
    let base = format!("http://{}", app.local_addr().expect("bound"));
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let handle = tokio::spawn(app.run_until_stopped(async move {
        let _ = stopped.await;
    }));
    TestApp { base, client: reqwest::Client::new(), dir, stop: Some(stop), handle: Some(handle) }
}

/// A small simulated orchard (structured rows), as binary PCD bytes; made once.
pub(crate) fn small_map() -> &'static [u8] {
    static MAP: OnceLock<Vec<u8>> = OnceLock::new();
    MAP.get_or_init(|| simulated_map(40.0, 7))
}

/// A simulated orchard of `size` metres, binary PCD.
pub(crate) fn simulated_map(size: f32, seed: u64) -> Vec<u8> {
    let scene = generate_scene(&SceneParams { size_m: [size, size], headland_m: 6.0, ..SceneParams::new(Family::Structured, seed) })
        .expect("scene");
    let map = scan(&scene, &LidarParams { scan_spacing_m: 6.0, azimuth_step_deg: 1.0, ..LidarParams::default() }).expect("scan");
    let mut bytes = Vec::new();
    write_pcd_to(&map.cloud, &mut bytes, "map.pcd", PcdEncoding::Binary).expect("pcd");
    bytes
}

/// Asserts a problem+json error with `status`.
pub(crate) async fn assert_problem(response: reqwest::Response, status: u16) -> Value {
    assert_eq!(response.status().as_u16(), status, "{:?}", response.headers());
    let ct = response.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
    assert_eq!(ct, "application/problem+json");
    let body: Value = response.json().await.expect("problem body");
    assert_eq!(body["status"], status);
    assert!(body["detail"].as_str().is_some_and(|d| !d.is_empty()), "{body}");
    assert!(body["type"].as_str().is_some_and(|t| t.starts_with("/problems/")), "{body}");
    body
}
