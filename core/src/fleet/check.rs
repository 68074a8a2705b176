//! An independent checker of fleet plans: it knows nothing of cells or
//! reservations. It simulates every robot along its timed path (linear
//! between the path's poses, parked at its last pose for ever) and reports
//! every broken rule.
//!
//! Rules:
//! - [`ConflictKind::TooClose`]: two robots closer than the separation
//!   (unless a tree row stands between them).
//! - [`ConflictKind::HeadOn`]: two robots in the same single-lane aisle at
//!   the same time, moving opposite ways.
//! - [`ConflictKind::SharedTurn`]: a robot comes within the separation of
//!   the area another sweeps while it turns (a Dubins headland turn or a
//!   pivot), during that turn: a turn area is held by one robot at a time.
//! - [`ConflictKind::WaitInTurn`]: a robot stops between two turning motions.
//! - [`ConflictKind::WaitInAisle`]: a robot stops inside a single-lane aisle
//!   other than at its start or one of its goals: it entered an aisle
//!   whose way out was not clear.

use std::collections::HashSet;

use crate::graph::{dubins::wrap, Lane, NavGraph};

use super::RobotPlan;

/// Default simulation step, seconds.
pub const DEFAULT_CHECK_STEP_S: f64 = 0.05;
/// Default tolerance on distances, metres.
pub const DEFAULT_CHECK_TOLERANCE_M: f32 = 0.05;
/// How far from a lane's ends its aisle starts, metres: the lane's centre
/// line runs on into the headland, where turn-around approaches cross it.
const AISLE_END_M: f32 = 4.0;
/// Curvature above which a motion counts as a turn, 1/m (radius under 8 m).
const TURN_CURVATURE: f32 = 0.125;

/// Parameters of the checker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckParams {
    /// Least distance between two robots' centres, metres.
    pub separation_m: f32,
    /// Simulation step, seconds. Default: [`DEFAULT_CHECK_STEP_S`].
    pub step_s: f64,
    /// Tolerance on distances, metres. Default: [`DEFAULT_CHECK_TOLERANCE_M`].
    pub tolerance_m: f32,
}

impl CheckParams {
    /// Checks at `separation_m` with the default step and tolerance.
    #[must_use]
    pub fn new(separation_m: f32) -> Self {
        Self { separation_m, step_s: DEFAULT_CHECK_STEP_S, tolerance_m: DEFAULT_CHECK_TOLERANCE_M }
    }
}

/// What rule a conflict breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConflictKind {
    /// Closer than the separation.
    TooClose,
    /// Opposite ways in one single-lane aisle.
    HeadOn,
    /// In a turn area another robot is turning in.
    SharedTurn,
    /// Stopped inside a turn.
    WaitInTurn,
    /// Stopped inside a single-lane aisle away from its start and goals.
    WaitInAisle,
}

/// A broken rule.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Conflict {
    /// The rule.
    pub kind: ConflictKind,
    /// The robots involved.
    pub robots: Vec<String>,
    /// When it starts, seconds.
    pub t_s: f64,
    /// Where, local frame.
    pub at: [f32; 2],
}

/// Position and heading of a plan at time `t`, moving a cursor forward.
fn state_at(plan: &RobotPlan, t: f64, cursor: &mut usize) -> [f32; 3] {
    let p = &plan.path;
    while *cursor + 1 < p.len() && p[*cursor + 1].t <= t {
        *cursor += 1;
    }
    let a = p[*cursor];
    if *cursor + 1 >= p.len() || t <= a.t {
        return [a.x, a.y, a.heading];
    }
    let b = p[*cursor + 1];
    let span = b.t - a.t;
    #[expect(clippy::cast_possible_truncation, reason = "a fraction in [0, 1]")]
    let f = if span > 0.0 { ((t - a.t) / span).clamp(0.0, 1.0) as f32 } else { 1.0 };
    [a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), wrap(a.heading + f * wrap(b.heading - a.heading))]
}

fn cross(o: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn segments_cross(p: [f32; 2], q: [f32; 2], a: [f32; 2], b: [f32; 2]) -> bool {
    let (d1, d2) = (cross(a, b, p), cross(a, b, q));
    let (d3, d4) = (cross(p, q, a), cross(p, q, b));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Whether a tree row's centre line lies between `p` and `q`.
fn row_between(graph: &NavGraph, p: [f32; 2], q: [f32; 2]) -> bool {
    graph.rows.iter().any(|r| r.polyline.windows(2).any(|w| segments_cross(p, q, w[0], w[1])))
}

/// A single-lane aisle and its box.
struct Aisle<'a> {
    lane: &'a Lane,
    length: f32,
    bbox: [f32; 4],
}

fn aisles(graph: &NavGraph) -> Vec<Aisle<'_>> {
    graph
        .lanes
        .iter()
        .filter(|l| l.forward != l.backward && l.centreline.len() >= 2)
        .map(|lane| {
            let g = lane.half_width_m + 0.5;
            let mut bbox = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
            for p in &lane.centreline {
                bbox = [bbox[0].min(p[0] - g), bbox[1].min(p[1] - g), bbox[2].max(p[0] + g), bbox[3].max(p[1] + g)];
            }
            let length = lane.centreline.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
            Aisle { lane, length, bbox }
        })
        .collect()
}

/// The aisle `p` is inside (at least `end_margin` from both ends) and the
/// direction along it.
fn aisle_at(aisles: &[Aisle<'_>], p: [f32; 2], end_margin: f32) -> Option<(usize, f32)> {
    aisles.iter().enumerate().find_map(|(k, a)| {
        if p[0] < a.bbox[0] || p[0] > a.bbox[2] || p[1] < a.bbox[1] || p[1] > a.bbox[3] {
            return None;
        }
        let (s, foot) = crate::graph::build_project(&a.lane.centreline, p);
        let inside = (p[0] - foot[0]).hypot(p[1] - foot[1]) <= a.lane.half_width_m + 0.3 && s > end_margin && s < a.length - end_margin;
        inside.then(|| (k, crate::graph::build_tangent(&a.lane.centreline, s)))
    })
}

/// A maneuver: consecutive turning motions of one robot.
struct Maneuver {
    robot: usize,
    t0: f64,
    t1: f64,
    swept: Vec<[f32; 2]>,
    bbox: [f32; 4],
}

fn is_turning(a: &super::TimedPose, b: &super::TimedPose) -> bool {
    let dh = wrap(b.heading - a.heading).abs();
    let len = (b.x - a.x).hypot(b.y - a.y);
    dh > 0.02 && (len < 1e-3 || dh / len > TURN_CURVATURE)
}

fn is_still(a: &super::TimedPose, b: &super::TimedPose) -> bool {
    b.t - a.t > 0.05 && (b.x - a.x).hypot(b.y - a.y) < 1e-3 && wrap(b.heading - a.heading).abs() < 1e-3
}

/// Checks `plans` on `graph`; returns every conflict found (empty: the plans keep every rule).
#[must_use]
#[expect(clippy::too_many_lines, reason = "one rule after another, each short")]
pub fn check(graph: &NavGraph, plans: &[RobotPlan], params: &CheckParams) -> Vec<Conflict> {
    let mut out = Vec::new();
    let aisles = aisles(graph);
    let sep = params.separation_m - params.tolerance_m;
    // Waits inside turns and inside aisles; maneuvers.
    let mut maneuvers = Vec::new();
    for (i, plan) in plans.iter().enumerate() {
        let p = &plan.path;
        let mut current: Option<Maneuver> = None;
        for k in 0..p.len().saturating_sub(1) {
            let (a, b) = (&p[k], &p[k + 1]);
            if is_still(a, b) {
                let turning_before = (0..k).rev().map(|j| (&p[j], &p[j + 1])).find(|(x, y)| !is_still(x, y) && (y.t - x.t) > 0.0).is_some_and(|(x, y)| is_turning(x, y));
                let turning_after = (k + 1..p.len() - 1).map(|j| (&p[j], &p[j + 1])).find(|(x, y)| !is_still(x, y) && (y.t - x.t) > 0.0).is_some_and(|(x, y)| is_turning(x, y));
                if turning_before && turning_after {
                    out.push(Conflict { kind: ConflictKind::WaitInTurn, robots: vec![plan.robot.clone()], t_s: a.t, at: [a.x, a.y] });
                }
                let at_rest = plan.rests.iter().any(|r| (r.x - a.x).hypot(r.y - a.y) < 0.3);
                if !at_rest && aisle_at(&aisles, [a.x, a.y], AISLE_END_M).is_some() {
                    out.push(Conflict { kind: ConflictKind::WaitInAisle, robots: vec![plan.robot.clone()], t_s: a.t, at: [a.x, a.y] });
                }
            }
            if is_turning(a, b) {
                let m = current.get_or_insert_with(|| Maneuver { robot: i, t0: a.t, t1: a.t, swept: vec![[a.x, a.y]], bbox: [a.x, a.y, a.x, a.y] });
                m.t1 = b.t;
                m.swept.push([b.x, b.y]);
                m.bbox = [m.bbox[0].min(b.x), m.bbox[1].min(b.y), m.bbox[2].max(b.x), m.bbox[3].max(b.y)];
            } else if let Some(m) = current.take() {
                maneuvers.push(m);
            }
        }
        if let Some(m) = current.take() {
            maneuvers.push(m);
        }
    }
    // Simulation.
    let end = plans.iter().filter_map(|p| p.path.last().map(|l| l.t)).fold(0.0, f64::max) + 1.0;
    let mut cursors = vec![0usize; plans.len()];
    let mut ahead = vec![0usize; plans.len()];
    let mut close: HashSet<(usize, usize)> = HashSet::new();
    let mut head_on: HashSet<(usize, usize)> = HashSet::new();
    let mut shared: HashSet<(usize, usize)> = HashSet::new();
    let mut pos = vec![[0.0f32; 3]; plans.len()];
    let mut lane = vec![None; plans.len()];
    let mut t = 0.0;
    while t <= end {
        for (i, plan) in plans.iter().enumerate() {
            pos[i] = state_at(plan, t, &mut cursors[i]);
            let next = state_at(plan, t + params.step_s, &mut ahead[i]);
            let v = [next[0] - pos[i][0], next[1] - pos[i][1]];
            lane[i] = if v[0].hypot(v[1]) > 1e-4 {
                aisle_at(&aisles, [pos[i][0], pos[i][1]], AISLE_END_M).map(|(k, tan)| (k, (v[0] * tan.cos() + v[1] * tan.sin()).signum()))
            } else {
                None
            };
        }
        let mut now_close = HashSet::new();
        let mut now_head_on = HashSet::new();
        for i in 0..plans.len() {
            for j in i + 1..plans.len() {
                let (a, b) = ([pos[i][0], pos[i][1]], [pos[j][0], pos[j][1]]);
                let d = (a[0] - b[0]).hypot(a[1] - b[1]);
                if d < sep && !row_between(graph, a, b) {
                    now_close.insert((i, j));
                    if !close.contains(&(i, j)) {
                        out.push(Conflict { kind: ConflictKind::TooClose, robots: vec![plans[i].robot.clone(), plans[j].robot.clone()], t_s: t, at: a });
                    }
                }
                if let (Some((ka, sa)), Some((kb, sb))) = (lane[i], lane[j])
                    && ka == kb
                    && sa * sb < 0.0
                {
                    now_head_on.insert((i, j));
                    if !head_on.contains(&(i, j)) {
                        out.push(Conflict { kind: ConflictKind::HeadOn, robots: vec![plans[i].robot.clone(), plans[j].robot.clone()], t_s: t, at: a });
                    }
                }
            }
        }
        close = now_close;
        head_on = now_head_on;
        t += params.step_s;
    }
    // Turn areas.
    for (mi, m) in maneuvers.iter().enumerate() {
        for (j, plan) in plans.iter().enumerate() {
            if j == m.robot || shared.contains(&(mi, j)) {
                continue;
            }
            let mut cursor = 0;
            let mut t = m.t0;
            while t <= m.t1 {
                let p = state_at(plan, t, &mut cursor);
                let inside_box = p[0] >= m.bbox[0] - sep && p[0] <= m.bbox[2] + sep && p[1] >= m.bbox[1] - sep && p[1] <= m.bbox[3] + sep;
                if inside_box {
                    let q = [p[0], p[1]];
                    let hit = m.swept.iter().find(|s| (s[0] - q[0]).hypot(s[1] - q[1]) < sep && !row_between(graph, **s, q));
                    if let Some(s) = hit {
                        shared.insert((mi, j));
                        out.push(Conflict { kind: ConflictKind::SharedTurn, robots: vec![plans[m.robot].robot.clone(), plan.robot.clone()], t_s: t, at: *s });
                        break;
                    }
                }
                t += params.step_s;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    //! One rule at a time on a hand-made block: two rows along x at y = 0
    //! and y = 6, one single-lane aisle between them (centre y = 3, driven
    //! towards +x only), headlands beyond x = 0 and x = 40. Each rule has a
    //! plan that must break it and a near miss that must not.
    use std::f32::consts::FRAC_PI_2;

    use super::*;
    use crate::fleet::TimedPose;
    use crate::graph::{Pose, RowFootprint, VehicleProfile};

    const SEPARATION_M: f32 = 2.0;

    fn block() -> NavGraph {
        let row = |id, y| RowFootprint { id, polyline: vec![[0.0, y], [40.0, y]], half_width_m: 0.8 };
        let lane = Lane { corridor_id: 0, centreline: vec![[0.0, 3.0], [40.0, 3.0]], half_width_m: 1.2, forward: true, backward: false };
        NavGraph {
            origin: [0.0; 3],
            vehicle: VehicleProfile::differential_drive(),
            direction: [1.0, 0.0],
            nodes: Vec::new(),
            edges: Vec::new(),
            rows: vec![row(0, 0.0), row(1, 6.0)],
            lanes: vec![lane],
            bounds: [-20.0, -20.0, 60.0, 30.0],
        }
    }

    /// A plan through `poses` (x, y, heading, t), resting only at its ends.
    fn plan(robot: &str, poses: &[(f32, f32, f32, f64)]) -> RobotPlan {
        let path: Vec<TimedPose> = poses.iter().map(|&(x, y, h, t)| TimedPose::new(x, y, h, t)).collect();
        let (first, last) = (path[0], path[path.len() - 1]);
        RobotPlan {
            robot: robot.to_owned(),
            waits: Vec::new(),
            goal_arrivals_s: vec![last.t],
            arrival_s: last.t,
            total_time_s: last.t - first.t,
            wait_s: 0.0,
            length_m: 0.0,
            independent_s: last.t - first.t,
            rests: vec![Pose::new(first.x, first.y, first.heading), Pose::new(last.x, last.y, last.heading)],
            path,
        }
    }

    fn kinds(plans: &[RobotPlan]) -> Vec<ConflictKind> {
        check(&block(), plans, &CheckParams::new(SEPARATION_M)).into_iter().map(|c| c.kind).collect()
    }

    #[test]
    fn robots_closer_than_the_separation_are_too_close_unless_a_row_stands_between() {
        let parked = |id, x, y| plan(id, &[(x, y, 0.0, 0.0), (x, y, 0.0, 10.0)]);
        assert_eq!(kinds(&[parked("a", -10.0, 3.0), parked("b", -10.0, 4.5)]), vec![ConflictKind::TooClose]);
        assert!(kinds(&[parked("a", -10.0, 3.0), parked("b", -10.0, 5.5)]).is_empty());
        // 1.2 m apart, but on either side of the row at y = 6.
        assert!(kinds(&[parked("a", 20.0, 5.4), parked("b", 20.0, 6.6)]).is_empty());
    }

    #[test]
    fn opposite_ways_in_one_single_lane_aisle_is_head_on() {
        let east = plan("east", &[(-2.0, 3.0, 0.0, 0.0), (42.0, 3.0, 0.0, 44.0)]);
        let west = plan("west", &[(42.0, 3.0, std::f32::consts::PI, 0.0), (-2.0, 3.0, std::f32::consts::PI, 44.0)]);
        let found = kinds(&[east.clone(), west]);
        assert!(found.contains(&ConflictKind::HeadOn), "{found:?}");
        // The same way, 10 m apart: nothing.
        let follower = plan("follower", &[(-12.0, 3.0, 0.0, 0.0), (32.0, 3.0, 0.0, 44.0)]);
        assert!(kinds(&[east, follower]).is_empty());
    }

    #[test]
    fn coming_near_a_robot_while_it_turns_shares_its_turn_area() {
        // "a" pivots at (-5, 10) from t = 0 to 4, then drives to (-5, 30).
        let a = plan("a", &[(-5.0, 10.0, 0.0, 0.0), (-5.0, 10.0, FRAC_PI_2, 4.0), (-5.0, 30.0, FRAC_PI_2, 24.0)]);
        // "b" crosses the pivot point at t = 2, during the pivot ...
        let during = plan("b", &[(-25.0, 10.0, 0.0, -18.0), (15.0, 10.0, 0.0, 22.0)]);
        let found = kinds(&[a.clone(), during]);
        assert!(found.contains(&ConflictKind::SharedTurn), "{found:?}");
        // ... or at t = 14, long after it, when "a" is 10 m up the headland.
        let after = plan("b", &[(-25.0, 10.0, 0.0, -6.0), (15.0, 10.0, 0.0, 34.0)]);
        assert!(kinds(&[a, after]).is_empty());
    }

    #[test]
    fn stopping_between_two_turning_motions_is_a_wait_in_a_turn() {
        // Quarter circles of radius 2 m around (-10, 12), sampled every 15 degrees.
        let arc = |from: f32, to: f32, t0: f64| -> Vec<(f32, f32, f32, f64)> {
            (0..=6)
                .map(|k| {
                    let a = from + (to - from) * k as f32 / 6.0;
                    (-10.0 + 2.0 * a.cos(), 12.0 + 2.0 * a.sin(), a + FRAC_PI_2, t0 + f64::from(k) * 0.5)
                })
                .collect()
        };
        let mut stop = arc(-FRAC_PI_2, 0.0, 0.0);
        stop.extend(arc(0.0, FRAC_PI_2, 8.0)); // 5 s still at the joint
        assert_eq!(kinds(&[plan("a", &stop)]), vec![ConflictKind::WaitInTurn]);
        let mut smooth = arc(-FRAC_PI_2, 0.0, 0.0);
        smooth.extend(arc(0.0, FRAC_PI_2, 3.0).into_iter().skip(1));
        assert!(kinds(&[plan("a", &smooth)]).is_empty());
    }

    #[test]
    fn stopping_inside_an_aisle_away_from_the_goal_is_a_wait_in_the_aisle() {
        let stop = plan("a", &[(-2.0, 3.0, 0.0, 0.0), (20.0, 3.0, 0.0, 22.0), (20.0, 3.0, 0.0, 30.0), (42.0, 3.0, 0.0, 52.0)]);
        assert_eq!(kinds(&[stop]), vec![ConflictKind::WaitInAisle]);
        // Stopping at its goal in the aisle is what a goal is for.
        let goal = plan("a", &[(-2.0, 3.0, 0.0, 0.0), (20.0, 3.0, 0.0, 22.0), (20.0, 3.0, 0.0, 30.0)]);
        assert!(kinds(&[goal]).is_empty());
    }
}
