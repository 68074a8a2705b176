//! Every error the API names, each from a real bad request, as problem+json.

use serde_json::json;

use crate::helpers::{assert_problem, small_map, spawn_app};

const CLAIMS_TOO_MUCH: &[u8] =
    b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1000\nHEIGHT 1\nPOINTS 1000\nDATA binary\n\0\0\0\0\0\0\0\0\0\0\0\0";

#[tokio::test]
async fn bad_requests_get_400_404_409_413_415_and_422() {
    let app = spawn_app(|_| {}).await;

    // 400: malformed parameters and bodies
    assert_problem(app.client.get(app.url("/v1/maps?limit=many")).send().await.expect("req"), 400).await;
    assert_problem(app.upload(Vec::new()).await, 400).await;
    // 404: unknown ids and routes
    assert_problem(app.client.get(app.url("/v1/maps/no-such-map")).send().await.expect("req"), 404).await;
    assert_problem(app.client.get(app.url("/v1/jobs/no-such-job")).send().await.expect("req"), 404).await;
    assert_problem(app.client.get(app.url("/v2/anything")).send().await.expect("req"), 404).await;
    // 413: over the limit, declared or streamed without a length
    let small = spawn_app(|c| c.max_upload_bytes = 1000).await;
    assert_problem(small.upload(vec![b'x'; 4000]).await, 413).await;
    let chunks: Vec<Result<Vec<u8>, std::io::Error>> = (0..8).map(|_| Ok(vec![b'#'; 500])).collect();
    let r = small
        .client
        .post(small.url("/v1/maps"))
        .header("content-type", "application/octet-stream")
        .body(reqwest::Body::wrap_stream(futures_util::stream::iter(chunks)))
        .send()
        .await
        .expect("req");
    assert_problem(r, 413).await;
    small.stop().await;
    // 415: not a point cloud, or a body type uploads do not take
    assert_problem(app.upload(b"hello, this is not a cloud".to_vec()).await, 415).await;
    let r = app.client.post(app.url("/v1/maps")).json(&json!({ "file": "x" })).send().await.expect("req");
    assert_problem(r, 415).await;
    // 422: a PCD whose header claims more points than it holds
    assert_problem(app.upload(CLAIMS_TOO_MUCH.to_vec()).await, 422).await;

    // 409: results of a map whose first job has not committed; a second job while one is active
    let r = app.upload(small_map().to_vec()).await;
    assert_eq!(r.status().as_u16(), 202);
    let up: serde_json::Value = r.json().await.expect("json");
    let map_id = up["map_id"].as_str().expect("id");
    assert_problem(app.client.get(app.url(&format!("/v1/maps/{map_id}/trees"))).send().await.expect("req"), 409).await;
    assert_problem(app.client.post(app.url(&format!("/v1/maps/{map_id}/jobs"))).send().await.expect("req"), 409).await;
    // 422: parameters of the wrong type, a route request missing its goal
    let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/jobs"))).json(&json!({ "params": { "csf": { "rigidness": "stiff" } } })).send().await.expect("req");
    assert_problem(r, 422).await;
    let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/routes"))).json(&json!({ "start": { "x": 0, "y": 0, "heading": 0 } })).send().await.expect("req");
    assert_problem(r, 422).await;
    // 400: a body that is not JSON
    let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/routes"))).header("content-type", "application/json").body("{not json").send().await.expect("req");
    assert_problem(r, 400).await;
    // 409: cancelling a job that has ended
    let job_id = up["job_id"].as_str().expect("job");
    let r = app.client.post(app.url(&format!("/v1/jobs/{job_id}/cancel"))).send().await.expect("cancel");
    assert!(matches!(r.status().as_u16(), 200 | 202));
    app.wait_job(job_id, std::time::Duration::from_secs(120)).await;
    assert_problem(app.client.post(app.url(&format!("/v1/jobs/{job_id}/cancel"))).send().await.expect("req"), 409).await;
    app.stop().await;
}

#[tokio::test]
async fn keys_and_roles_give_401_and_403() {
    let app = spawn_app(|_| {}).await;
    let db = orchard_server::service::db::connect(&app.dir.path().join("orchard.db")).await.expect("db");
    let robot = orchard_server::service::auth::create_key(&db, orchard_server::service::auth::Role::Robot, "test").await.expect("key");
    let manager = orchard_server::service::auth::create_key(&db, orchard_server::service::auth::Role::Manager, "test").await.expect("key");
    // Keys are picked up within the refresh interval.
    tokio::time::sleep(std::time::Duration::from_millis(5200)).await;

    assert_problem(app.client.get(app.url("/v1/maps")).send().await.expect("req"), 401).await;
    assert_problem(app.client.get(app.url("/v1/maps")).bearer_auth("orch_wrong").send().await.expect("req"), 401).await;
    let r = app.client.get(app.url("/v1/maps")).bearer_auth(&robot).send().await.expect("req");
    assert_eq!(r.status().as_u16(), 200);
    let r = app.client.post(app.url("/v1/maps")).bearer_auth(&robot).body(small_map().to_vec()).send().await.expect("req");
    assert_problem(r, 403).await;
    let r = app.client.get(app.url("/v1/maps")).header("x-api-key", &manager).send().await.expect("req");
    assert_eq!(r.status().as_u16(), 200);
    app.stop().await;
}

#[tokio::test]
async fn a_full_queue_answers_503_and_a_busy_client_429() {
    let full = spawn_app(|c| c.queue_capacity = 0).await;
    let r = full.upload(small_map().to_vec()).await;
    assert!(r.headers().get("retry-after").is_some());
    assert_problem(r, 503).await;
    full.stop().await;

    let limited = spawn_app(|c| c.rate_limit = 3).await;
    let mut statuses = Vec::new();
    for _ in 0..6 {
        let r = limited.client.get(limited.url("/v1/maps")).send().await.expect("req");
        statuses.push(r.status().as_u16());
        if r.status().as_u16() == 429 {
            assert!(r.headers().get("retry-after").is_some());
            assert_problem(r, 429).await;
        }
    }
    assert_eq!(&statuses[..3], &[200, 200, 200]);
    assert!(statuses.contains(&429), "{statuses:?}");
    limited.stop().await;
}
