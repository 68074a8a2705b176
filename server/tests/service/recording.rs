//! `GET /v1/maps/{id}/recording.rrd`: a Rerun recording of the current
//! version with the `rerun` feature, 501 with a clear message without it.

use crate::helpers::{assert_problem, spawn_app};

#[cfg(not(feature = "rerun"))]
#[tokio::test]
async fn without_the_feature_the_recording_answers_501_saying_how_to_build_one() {
    // Arrange
    let app = spawn_app(|_| {}).await;

    // Act
    let r = app.client.get(app.url("/v1/maps/00000000-0000-0000-0000-000000000000/recording.rrd")).send().await.expect("request");

    // Assert
    let body = assert_problem(r, 501).await;
    assert_eq!(body["detail"], orchard_server::recording::NO_RERUN_SUPPORT);
    assert_eq!(body["type"], "/problems/not-implemented");
    app.stop().await;
}

#[cfg(feature = "rerun")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_processed_map_has_a_recording_matching_its_results() {
    use std::time::Duration;

    use orchard_server::recording::{contents, DEFAULT_MAX_POINTS};
    use serde_json::Value;

    use crate::helpers::small_map;

    // Arrange
    let app = spawn_app(|_| {}).await;
    let unknown = app.client.get(app.url("/v1/maps/00000000-0000-0000-0000-000000000000/recording.rrd")).send().await.expect("request");
    assert_problem(unknown, 404).await;
    let up: Value = app.upload(small_map().to_vec()).await.json().await.expect("json");
    let (map_id, job_id) = (up["map_id"].as_str().expect("map"), up["job_id"].as_str().expect("job"));
    let job = app.wait_job(job_id, Duration::from_secs(180)).await;
    assert_eq!(job["state"], "succeeded", "{job}");

    // Act
    let url = app.url(&format!("/v1/maps/{map_id}/recording.rrd"));
    let r = app.client.get(&url).send().await.expect("recording");

    // Assert
    assert_eq!(r.status().as_u16(), 200);
    assert_eq!(r.headers().get("content-type").and_then(|v| v.to_str().ok()), Some("application/octet-stream"));
    let etag = r.headers().get("etag").and_then(|v| v.to_str().ok()).expect("etag").to_owned();
    let bytes = r.bytes().await.expect("body");
    let c = contents(&bytes).expect("reads back");
    println!("served recording: {} bytes; entities {c:?}", bytes.len());
    let (_, trees) = app.get_json(&format!("/v1/maps/{map_id}/trees")).await;
    let (_, graph) = app.get_json(&format!("/v1/maps/{map_id}/graph")).await;
    assert_eq!(c.get("map/trees").copied(), trees["trees"].as_array().map(Vec::len));
    assert_eq!(c.get("graph/nodes").copied(), graph["nodes"].as_array().map(Vec::len));
    let edges: usize = ["aisle", "headland", "turn"].iter().map(|k| c.get(&format!("graph/edges/{k}")).copied().unwrap_or(0)).sum();
    assert_eq!(Some(edges), graph["edges"].as_array().map(Vec::len));
    let cloud: usize = ["ground", "tree", "other"].iter().map(|k| c.get(&format!("map/cloud/{k}")).copied().unwrap_or(0)).sum();
    assert!(cloud > 0 && cloud <= DEFAULT_MAX_POINTS, "{cloud}");
    let again = app.client.get(&url).header("if-none-match", &etag).send().await.expect("conditional");
    assert_eq!(again.status().as_u16(), 304);
    let full = app.client.get(format!("{url}?full=true")).send().await.expect("full");
    assert_eq!(full.status().as_u16(), 200);
    let bad = app.client.get(format!("{url}?full=maybe")).send().await.expect("bad");
    assert_problem(bad, 400).await;
    app.stop().await;
}
