//! The main flow: upload a simulated orchard, wait for its job, read every
//! result, fetch the graph twice (304), plan routes, re-process, delete.

use std::time::Duration;

use serde_json::{json, Value};

use crate::helpers::{assert_problem, small_map, spawn_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_uploaded_map_is_processed_and_its_results_and_routes_are_served() {
    // Arrange
    let app = spawn_app(|_| {}).await;

    // Act: upload, then the same bytes again
    let first = app.upload(small_map().to_vec()).await;
    assert_eq!(first.status().as_u16(), 202);
    assert!(first.headers().get("location").is_some());
    let first: Value = first.json().await.expect("json");
    let (map_id, job_id) = (first["map_id"].as_str().expect("map id").to_owned(), first["job_id"].as_str().expect("job").to_owned());
    let again = app.upload(small_map().to_vec()).await;
    assert_eq!(again.status().as_u16(), 200);
    let again: Value = again.json().await.expect("json");

    // Assert: same content, same map
    assert_eq!(again["map_id"], map_id.as_str());
    assert_eq!(again["duplicate"], true);
    let job = app.wait_job(&job_id, Duration::from_secs(120)).await;
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["version"], 1);
    let stages: Vec<_> = job["timings"].as_array().expect("timings").iter().filter_map(|t| t["stage"].as_str()).collect();
    for s in ["read", "ground", "detect", "semantic", "rows", "graph", "write"] {
        assert!(stages.contains(&s), "{stages:?}");
    }

    let (status, trees) = app.get_json(&format!("/v1/maps/{map_id}/trees")).await;
    assert_eq!(status, 200);
    let trees = trees["trees"].as_array().expect("trees").clone();
    assert!(trees.len() >= 4, "{} trees", trees.len());
    let (status, rows) = app.get_json(&format!("/v1/maps/{map_id}/rows")).await;
    assert_eq!(status, 200);
    assert!(!rows["rows"].as_array().expect("rows").is_empty(), "{rows}");
    let (status, graph) = app.get_json(&format!("/v1/maps/{map_id}/graph")).await;
    assert_eq!(status, 200);
    let nodes = graph["nodes"].as_array().expect("nodes").clone();
    assert!(!nodes.is_empty() && !graph["edges"].as_array().expect("edges").is_empty());
    let (status, compact) = app.get_json(&format!("/v1/maps/{map_id}/graph?form=compact")).await;
    assert_eq!(status, 200);
    assert_eq!(compact["nodes"].as_array().map(Vec::len), Some(nodes.len()));
    let (status, map) = app.get_json(&format!("/v1/maps/{map_id}")).await;
    assert_eq!(status, 200);
    assert_eq!(map["counts"]["trees"].as_u64(), Some(trees.len() as u64));

    // GeoJSON with ETag, then 304 for a robot that already has it
    let url = app.url(&format!("/v1/maps/{map_id}/graph.geojson"));
    let r = app.client.get(&url).header("accept-encoding", "gzip").send().await.expect("geojson");
    assert_eq!(r.status().as_u16(), 200);
    let etag = r.headers().get("etag").expect("etag").to_str().expect("text").to_owned();
    assert!(etag.starts_with('"'));
    assert_eq!(r.headers().get("content-encoding").and_then(|v| v.to_str().ok()), Some("gzip"));
    let plain = app.client.get(&url).send().await.expect("geojson, uncompressed");
    assert_eq!(plain.headers().get("etag").and_then(|v| v.to_str().ok()), Some(etag.as_str()));
    let geo: Value = plain.json().await.expect("geojson body");
    assert_eq!(geo["type"], "FeatureCollection");
    let r = app.client.get(&url).header("if-none-match", &etag).send().await.expect("conditional");
    assert_eq!(r.status().as_u16(), 304);
    assert_eq!(r.headers().get("etag").and_then(|v| v.to_str().ok()), Some(etag.as_str()));

    // Files
    let pgm = app.client.get(app.url(&format!("/v1/maps/{map_id}/occupancy"))).send().await.expect("pgm");
    assert_eq!(pgm.status().as_u16(), 200);
    assert!(pgm.bytes().await.expect("bytes").starts_with(b"P5"));
    let yaml = app.client.get(app.url(&format!("/v1/maps/{map_id}/occupancy?format=yaml"))).send().await.expect("yaml");
    assert!(yaml.text().await.expect("text").contains("resolution"));
    let las = app.client.get(app.url(&format!("/v1/maps/{map_id}/classified.las"))).send().await.expect("las");
    assert!(las.bytes().await.expect("bytes").starts_with(b"LASF"));

    // Progress events of the finished job end with `done`
    let sse = app.client.get(app.url(&format!("/v1/jobs/{job_id}/events"))).send().await.expect("sse");
    assert_eq!(sse.status().as_u16(), 200);
    let text = tokio::time::timeout(Duration::from_secs(10), sse.text()).await.expect("stream ends").expect("text");
    assert!(text.contains("event: done") && text.contains("succeeded"), "{text}");

    // Routes: from each corridor end to a tree's access side until one plans
    let access = nodes.iter().find(|n| n["kind"] == "access").expect("an access node");
    let goal = json!({ "tree": { "tree_id": access["tree_id"], "side": access["side"] } });
    let starts: Vec<Value> = nodes.iter().filter(|n| n["kind"] == "corridor_end").map(|n| n["pose"].clone()).collect();
    let origin = graph["origin"].as_array().expect("origin").clone();
    let to_map = |p: &Value| {
        json!({ "x": p["x"].as_f64().unwrap_or(0.0) + origin[0].as_f64().unwrap_or(0.0),
                "y": p["y"].as_f64().unwrap_or(0.0) + origin[1].as_f64().unwrap_or(0.0),
                "heading": p["heading"] })
    };
    let queries: Vec<Value> = starts.iter().enumerate().map(|(i, s)| json!({ "robot": format!("r{i}"), "start": to_map(s), "goal": goal })).collect();
    let mut planned = 0;
    for q in &queries {
        let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/routes"))).json(q).send().await.expect("route");
        match r.status().as_u16() {
            200 => {
                let route: Value = r.json().await.expect("route json");
                assert!(route["length_m"].as_f64().is_some_and(|l| l > 0.0), "{route}");
                assert!(route["poses"].as_array().is_some_and(|p| p.len() >= 2));
                planned += 1;
            }
            _ => {
                assert_problem(r, 422).await;
            }
        }
    }
    assert!(planned > 0, "no corridor end reached tree {}", access["tree_id"]);
    let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/routes/batch"))).json(&json!({ "queries": queries })).send().await.expect("batch");
    assert_eq!(r.status().as_u16(), 200);
    let batch: Value = r.json().await.expect("batch json");
    assert_eq!(batch["results"].as_array().map(Vec::len), Some(queries.len()));
    assert_eq!(batch["planned"], planned);

    // Re-process: a second job while one is active is a conflict; cancel it
    let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/jobs"))).json(&json!({ "params": { "csf": { "cloth_resolution_m": 0.5 } } })).send().await.expect("reprocess");
    assert_eq!(r.status().as_u16(), 202);
    let second: Value = r.json().await.expect("job");
    let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/jobs"))).send().await.expect("reprocess again");
    assert_problem(r, 409).await;
    let r = app.client.post(app.url(&format!("/v1/jobs/{}/cancel", second["id"].as_str().expect("id")))).send().await.expect("cancel");
    assert!(matches!(r.status().as_u16(), 200 | 202));
    let ended = app.wait_job(second["id"].as_str().expect("id"), Duration::from_secs(120)).await;
    assert!(matches!(ended["state"].as_str(), Some("cancelled" | "succeeded")), "{ended}");

    // Delete
    let r = app.client.delete(app.url(&format!("/v1/maps/{map_id}"))).send().await.expect("delete");
    assert_eq!(r.status().as_u16(), 204);
    let r = app.client.get(app.url(&format!("/v1/maps/{map_id}/graph"))).send().await.expect("gone");
    assert_problem(r, 404).await;
    app.stop().await;
}

#[tokio::test]
async fn a_multipart_upload_with_an_idempotency_key_is_retry_safe() {
    let app = spawn_app(|c| c.workers = 1).await;
    let form = || {
        reqwest::multipart::Form::new()
            .text("name", "field.pcd")
            .part("file", reqwest::multipart::Part::bytes(small_map().to_vec()).file_name("field.pcd"))
    };
    let send = || app.client.post(app.url("/v1/maps")).header("idempotency-key", "k-1").multipart(form()).send();
    let a = send().await.expect("first");
    assert_eq!(a.status().as_u16(), 202);
    let a: Value = a.json().await.expect("json");
    assert_eq!(a["map"]["name"], "field.pcd");
    let b = send().await.expect("retry");
    assert_eq!(b.status().as_u16(), 200);
    let b: Value = b.json().await.expect("json");
    assert_eq!(a["map_id"], b["map_id"]);
    assert_eq!(a["job_id"], b["job_id"]);
    let (_, list) = app.get_json("/v1/maps").await;
    assert_eq!(list["maps"].as_array().map(Vec::len), Some(1));
    app.stop().await;
}
