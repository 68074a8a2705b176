//! Fleet plans over HTTP: several robots on a processed map get timed,
//! conflict-free plans; bad fleets get a 422 that names the robots.

use std::time::Duration;

use serde_json::{json, Value};

use crate::helpers::{assert_problem, small_map, spawn_app};

/// Map-frame pose of a graph node.
fn pose(node: &Value, origin: &[Value]) -> Value {
    let p = &node["pose"];
    json!({ "x": p["x"].as_f64().unwrap_or(0.0) + origin[0].as_f64().unwrap_or(0.0),
            "y": p["y"].as_f64().unwrap_or(0.0) + origin[1].as_f64().unwrap_or(0.0),
            "heading": p["heading"] })
}

/// Nodes of `kind` at least `gap` metres from each other.
fn spread<'a>(nodes: &'a [Value], kind: &str, gap: f64) -> Vec<&'a Value> {
    let mut out: Vec<&Value> = Vec::new();
    for n in nodes.iter().filter(|n| n["kind"] == kind) {
        let xy = |v: &Value| (v["pose"]["x"].as_f64().unwrap_or(0.0), v["pose"]["y"].as_f64().unwrap_or(0.0));
        let (x, y) = xy(n);
        if out.iter().all(|o| {
            let (ox, oy) = xy(o);
            (ox - x).hypot(oy - y) >= gap
        }) {
            out.push(n);
        }
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fleet_gets_timed_plans_and_bad_fleets_name_their_robots() {
    // Arrange: a processed map
    let app = spawn_app(|_| {}).await;
    let up: Value = app.upload(small_map().to_vec()).await.json().await.expect("json");
    let (map_id, job_id) = (up["map_id"].as_str().expect("map").to_owned(), up["job_id"].as_str().expect("job").to_owned());
    let job = app.wait_job(&job_id, Duration::from_secs(120)).await;
    assert_eq!(job["state"], "succeeded", "{job}");
    let (_, graph) = app.get_json(&format!("/v1/maps/{map_id}/graph")).await;
    let nodes = graph["nodes"].as_array().expect("nodes").clone();
    let origin = graph["origin"].as_array().expect("origin").clone();
    let starts = spread(&nodes, "corridor_end", 4.0);
    let goals = spread(&nodes, "access", 4.0);
    assert!(starts.len() >= 3 && goals.len() >= 3, "{} starts, {} goals", starts.len(), goals.len());
    let url = app.url(&format!("/v1/maps/{map_id}/fleet-plans"));

    // Three robots, each with a start and a goal the route endpoint connects
    let mut robots: Vec<Value> = Vec::new();
    let mut used_goals = Vec::new();
    for s in &starts {
        for (k, g) in goals.iter().enumerate() {
            if robots.len() >= 3 || used_goals.contains(&k) {
                continue;
            }
            let goal = json!({ "tree": { "tree_id": g["tree_id"], "side": g["side"] } });
            let q = json!({ "start": pose(s, &origin), "goal": goal });
            let r = app.client.post(app.url(&format!("/v1/maps/{map_id}/routes"))).json(&q).send().await.expect("route");
            if r.status().as_u16() == 200 {
                robots.push(json!({ "id": format!("robot-{}", robots.len()), "start": pose(s, &origin), "goal": goal }));
                used_goals.push(k);
                break;
            }
        }
    }
    assert_eq!(robots.len(), 3, "three routable robots");

    // Act
    let r = app.client.post(&url).json(&json!({ "robots": robots })).send().await.expect("fleet");

    // Assert: a plan per robot, times forward, makespan at or above its bound
    let status = r.status().as_u16();
    let plan: Value = r.json().await.expect("json");
    assert_eq!(status, 200, "{plan}");
    let plans = plan["plans"].as_array().expect("plans");
    assert_eq!(plans.len(), 3, "{plan}");
    for p in plans {
        let path = p["path"].as_array().expect("path");
        assert!(path.len() >= 2, "{p}");
        let times: Vec<f64> = path.iter().map(|q| q["t"].as_f64().expect("t")).collect();
        assert!(times.windows(2).all(|w| w[1] >= w[0] - 1e-9), "{times:?}");
        let (total, alone) = (p["total_time_s"].as_f64().expect("total_time_s"), p["independent_s"].as_f64().expect("independent_s"));
        assert!(total >= alone - 1e-6 && alone > 0.0, "{p}");
    }
    let (makespan, bound) = (plan["makespan_s"].as_f64().expect("makespan"), plan["lower_bound_makespan_s"].as_f64().expect("bound"));
    assert!(makespan >= bound - 1e-6 && bound > 0.0, "{makespan} vs {bound}");
    // Improvement rounds only ever lower the first plan's makespan.
    let first = plan["first_makespan_s"].as_f64().expect("first makespan");
    assert!(makespan <= first + 1e-6, "{makespan} after improvement, {first} before");
    assert!(plan["improve_rounds"].as_u64().is_some(), "{plan}");
    assert_eq!(plan["frame"], "map");

    // Two robots on one spot: 422 naming both
    let same = json!({ "robots": [
        { "id": "alpha", "start": pose(starts[0], &origin), "goal": { "tree": { "tree_id": goals[0]["tree_id"], "side": goals[0]["side"] } } },
        { "id": "beta", "start": pose(starts[0], &origin), "goal": { "tree": { "tree_id": goals[1]["tree_id"], "side": goals[1]["side"] } } } ] });
    let r = app.client.post(&url).json(&same).send().await.expect("same start");
    let detail = assert_problem(r, 422).await["detail"].as_str().unwrap_or("").to_owned();
    assert!(detail.contains("alpha") && detail.contains("beta"), "{detail}");

    // A tree that does not exist: 422 naming the robot
    let unknown = json!({ "robots": [{ "id": "gamma", "start": pose(starts[0], &origin), "goal": { "tree": { "tree_id": 999_999, "side": "left" } } }] });
    let detail = assert_problem(app.client.post(&url).json(&unknown).send().await.expect("unknown"), 422).await["detail"].as_str().unwrap_or("").to_owned();
    assert!(detail.contains("gamma") && detail.contains("999999"), "{detail}");

    // Malformed JSON: 400
    let r = app.client.post(&url).header("content-type", "application/json").body("{\"robots\": [").send().await.expect("bad json");
    assert_problem(r, 400).await;
    app.stop().await;
}
