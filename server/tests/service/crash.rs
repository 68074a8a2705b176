//! Kill -9 in the middle of a job, start again: the job finishes, the upload
//! is intact, and no half-written version ever shows.

use std::time::{Duration, Instant};

use serde_json::Value;

use crate::helpers::simulated_map;
use crate::process::{free_port, ServerProcess};

async fn job(client: &reqwest::Client, base: &str, id: &str) -> Value {
    client.get(format!("{base}/v1/jobs/{id}")).send().await.expect("job").json().await.expect("json")
}

#[tokio::test]
async fn a_job_killed_mid_run_is_requeued_and_finishes_after_restart() {
    let dir = tempfile::tempdir().expect("dir");
    let client = reqwest::Client::new();
    let port = free_port();
    let map = simulated_map(60.0, 11);

    // Arrange: upload, wait until the job runs past its first stage
    let mut server = ServerProcess::start(dir.path(), port, &[]).await;
    let up: Value = client
        .post(format!("{}/v1/maps?name=crash.pcd", server.base))
        .body(map.clone())
        .send()
        .await
        .expect("upload")
        .json()
        .await
        .expect("json");
    let (map_id, job_id) = (up["map_id"].as_str().expect("map").to_owned(), up["job_id"].as_str().expect("job").to_owned());
    let t = Instant::now();
    loop {
        let j = job(&client, &server.base, &job_id).await;
        if j["state"] == "running" && j["stage"].as_str().is_some_and(|s| s != "read") {
            break;
        }
        assert!(j["state"] != "succeeded", "the job finished before it could be killed: {j}");
        assert!(t.elapsed() < Duration::from_secs(60), "job never ran: {j}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }

    // Act: kill -9, restart on the same data folder
    server.restart().await;

    // Assert: no version is visible before the re-run commits, and then exactly one
    let first: Value = client.get(format!("{}/v1/maps/{map_id}", server.base)).send().await.expect("map").json().await.expect("json");
    assert!(first["versions"].as_array().is_some_and(|v| v.len() <= 1), "{first}");
    let t = Instant::now();
    let done = loop {
        let j = job(&client, &server.base, &job_id).await;
        if matches!(j["state"].as_str(), Some("succeeded" | "failed" | "cancelled")) {
            break j;
        }
        if j["state"] == "queued" || j["state"] == "running" {
            let m: Value = client.get(format!("{}/v1/maps/{map_id}", server.base)).send().await.expect("map").json().await.expect("json");
            assert!(m["current_version"].is_null(), "a version is visible before its job committed: {m}");
        }
        assert!(t.elapsed() < Duration::from_secs(120), "job did not finish after restart: {j}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(done["state"], "succeeded", "{done}");
    assert!(done["attempts"].as_i64().is_some_and(|a| a >= 2), "{done}");
    let m: Value = client.get(format!("{}/v1/maps/{map_id}", server.base)).send().await.expect("map").json().await.expect("json");
    assert_eq!(m["versions"].as_array().map(Vec::len), Some(1), "{m}");
    assert_eq!(m["size_bytes"].as_u64(), Some(map.len() as u64));
    let trees: Value = client.get(format!("{}/v1/maps/{map_id}/trees", server.base)).send().await.expect("trees").json().await.expect("json");
    let listed = trees["trees"].as_array().map(Vec::len).expect("the trees answer lists trees");
    let counted = m["counts"]["trees"].as_u64().expect("the map counts its trees");
    assert!(listed > 0, "no trees after the re-run: {trees}");
    assert_eq!(listed as u64, counted, "{m}");
    // The upload is intact: the same bytes are recognised as the same map.
    let again = client.post(format!("{}/v1/maps", server.base)).body(map).send().await.expect("again");
    assert_eq!(again.status().as_u16(), 200);
    server.kill();
}
