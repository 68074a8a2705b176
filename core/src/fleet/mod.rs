//! Fleet planning: timed, conflict-free routes for several robots at once.
//!
//! # Parameters
//! A [`FleetRequest`]: the robots ([`RobotSpec`]: id, start pose, one or
//! more goals, speed, earliest start, dwell at intermediate goals) and the
//! timed paths of robots already moving ([`MovingPlan`]), which new plans
//! respect. [`FleetParams`]: the separation kept between robots, the cell
//! size of the reservation grid, search limits.
//!
//! # Returns
//! A [`FleetPlan`]: per robot a timed path (poses with times, seconds from
//! now), the waits inserted, its total time and its independent lower bound;
//! and the fleet's makespan, sum of times and waits. Or a [`FleetError`]
//! naming the robots concerned.
//!
//! # Algorithm
//! Prioritised planning with a space-time reservation table, searched by
//! safe-interval path planning (SIPP; Phillips and Likhachev, 2011) on the
//! directed navigation graph.
//! 1. Space: a grid of cells (default [`DEFAULT_CELL_M`]) over the graph. A
//!    robot is a disc of half the separation; every edge knows the cells it
//!    sweeps and, as distance driven and pivot time, when along the edge it
//!    enters and leaves each. A motion with a pivot (a turn on the spot, a
//!    join through one) holds all its cells for its whole duration; in any
//!    other, each run of arcs holds all its cells from the run's start to
//!    its end (the straights before, between and after are passes): one
//!    robot per turn area while it turns there. Cells deep inside a row
//!    are dropped, so robots in neighbouring aisles do not block each other.
//! 2. Where a robot may wait: at its start, at corridor ends (before
//!    entering an aisle or before turning) and at headland points
//!    (turn-around points, Ackermann lane points), never inside an aisle
//!    or a turn. A search step is therefore a *macro*: from
//!    one wait place through the aisle's access points to the next wait
//!    place (or to the goal), driven without stopping. Its earliest free
//!    departure is found by moving the departure past every hold that
//!    overlaps the time the macro spends in a cell, until none does. The
//!    table keeps, per block of 8 x 8 cells, one record per robot's pass
//!    through it or stay in it (sorted by start, so those overlapping a
//!    time are found by binary search), with a bit per cell it holds; a
//!    cell's own times come from its span when a search asks, and a block
//!    nobody is in at those times is skipped whole;
//!    a robot thus never enters an aisle it cannot leave, and a head-on
//!    meeting in a one-way aisle cannot happen.
//! 3. Per robot and goal, A* over (wait place, safe interval) states, the
//!    cost being arrival time and the heuristic the exact time to the goal
//!    ignoring other robots (a backward Dijkstra at the robot's speed). The
//!    final goal must be free for ever after arrival (the robot parks);
//!    intermediate goals for the dwell time.
//! 4. Priorities: Kahn's order on "must go before" from the routes every
//!    robot would drive alone (see `Priorities`). A robot parking on the
//!    stretch into another's goal, which that one cannot drive round, comes
//!    after it (in one aisle, the deepest goal is reached first), and so
//!    does one standing ahead of another in that one's start aisle and
//!    parking on its way (both are then critical, below); one
//!    parking anywhere else on another's way comes after it where the
//!    rules allow, waiting for it to pass rather than sending it round, and
//!    so does one whose way passes another's start, unless it is critical
//!    (its lone arrival within a fifth of the makespan's bound): critical
//!    robots go first wherever the hard rules allow. Ties by longer routes
//!    first. Robots not yet planned hold their starts until they could have
//!    left; a robot planned earlier may drive through such a start after
//!    that, and the later robot must then leave in time.
//! 5. Repair: a robot that finds no plan is planned again with the robots
//!    that park on its way taken out of the table (on the first repair its
//!    way alone, on later ones the way crossing the fewest parked robots),
//!    and with the robot that first drives through its start (on a second
//!    repair of the same robot, every robot that does), and those are
//!    planned again after it,
//!    each keeping its old plan if that still fits round the new one. The
//!    second kind frees a robot queued in its start aisle behind one that
//!    waits outside the aisle's exit, when an earlier robot drives through
//!    its start before it can get out. Every plan in the table stays clear
//!    of the others throughout, since taking plans out only frees space; a
//!    repair that fails puts the plans back. Robots still without a plan
//!    then go before the robots that blocked them (a rule learnt for the
//!    next order), and robots ahead of the first change in the new order
//!    keep their plans. Up to [`FleetParams::max_attempts`] orders.
//! 6. Improvement (large-neighbourhood search on the makespan): once every
//!    robot has a plan, the robot arriving last is searched again against
//!    the others' plans (planned before repairs moved others, it may wait
//!    for robots no longer in its way); if that does not bring it in
//!    earlier, it is planned again first,
//!    with the robots its plan alone would meet taken out; they are
//!    planned again after it (old plans kept where they fit, repairs as in
//!    step 5). A round is kept only if every robot has a plan and the
//!    makespan fell; a round that fails is tried once more with the robots
//!    that then arrived too late or found no plan taken out too, planned
//!    right after the last robot; the first round that fails twice ends
//!    it, and so does [`FleetParams::improve_s`] once
//!    [`FleetParams::improve_states`] search states are spent (a floor of
//!    work, so the first rounds do not depend on the machine's speed).
//!    Robots planned late in a crowded table wait longest, and the last to
//!    arrive is often one a repair planned again late; planned first, it
//!    mostly drives as if alone.
//!
//! # Notes
//! Prioritised planning is fast (each robot is one single-agent search) but
//! incomplete: an instance may have a joint solution that no priority order
//! finds; the error then names the robots left without a plan. Plans are
//! not optimal: the makespan is compared with the lower bound (every robot
//! alone) in [`FleetPlan`]. Conflict-based search would be optimal but
//! grows exponentially with the number of robots sharing an aisle, which
//! in an orchard is the common case. Robots that park for good inside
//! one-way aisles are the hard case for priorities: a robot parked in an
//! aisle closes it to everyone after it. On a crowded block (100 robots on
//! the bench's 1929 trees) robots that must wait long, for an aisle to
//! clear or behind another in their start aisle, have few places to wait
//! clear of others' ways, and the makespan there is 1.2-1.5 times the
//! bound. Ackermann fleets need the graph's headland lanes: without them
//! every route looped through an aisle per three corridors, parked robots
//! closed those loops, and 50 robots got no plan. [`check`] verifies plans
//! independently by simulating them in time.

mod check;
mod search;
mod space;

use std::collections::{HashMap, HashSet};

use thiserror::Error;

use crate::graph::{NodeKind, Pose};
use crate::route::{End, Goal, RouteError, Router};

pub use check::{check, CheckParams, Conflict, ConflictKind, DEFAULT_CHECK_STEP_S, DEFAULT_CHECK_TOLERANCE_M};
use search::{Ctx, Found, Leg, LegEnd, LegStart, Parked, Searcher};
use space::{CellGrid, Sweep, Table};

/// Default cell of the reservation grid, metres.
pub const DEFAULT_CELL_M: f32 = 0.25;
/// Default gap kept between two robots' pivot circles, metres.
pub const DEFAULT_GAP_M: f32 = 0.5;
/// Default most priority orders tried.
pub const DEFAULT_MAX_ATTEMPTS: u32 = 8;
/// Default most search states per robot and goal.
pub const DEFAULT_MAX_STATES: usize = 200_000;
/// Default most wall-clock time one plan may take, seconds.
pub const DEFAULT_TIME_BUDGET_S: f64 = 30.0;
/// Default time spent lowering the makespan of a plan found once
/// [`DEFAULT_IMPROVE_STATES`] are spent, seconds.
/// Over 21 fleets of 100 Ackermann robots on the fleet bench's block
/// (`fleet_probe ack 100`, seeds 107 and 1-20), 0.3 s gave a median
/// makespan of 1.154 times its bound in a median plan time of 1.23 s, 0.5 s
/// 1.122 in 1.52 s (18 fleets within 25% of the bound either way); on the
/// bench's fleets both budgets kept the same rounds (before the floor of
/// states below).
pub const DEFAULT_IMPROVE_S: f64 = 0.3;
/// Default search states improvement always expands, however long they
/// take. On the fleet bench's fleet of 100 Ackermann robots the makespan
/// needs two rounds to come within 25% of its bound (1.455, then 1.251,
/// then 1.209): on a fast hour four rounds fit 0.3 s, on a slow one, or
/// in a process's first plan, one did. 2000 states keep three (1.201)
/// on any machine, in about 0.3 s on this one. Over 21 fleets of 100
/// robots (`fleet_probe ack 100` and `diff 100`, seeds 107 and 1-20) the
/// median makespans with 0.3 s and this floor were those of 0.3 s alone
/// (Ackermann 1.122, 18 fleets within 25% of the bound, both; differential
/// drive 1.298 and 1.287, 9 and 10 fleets within 25%, rounds after the
/// floor following the clock). A floor alone, without the clock after it,
/// suits neither vehicle: a differential-drive state costs less, and
/// seed 113's first kept round needs over 8000.
pub const DEFAULT_IMPROVE_STATES: usize = 2000;
/// Most rounds of makespan improvement.
const MAX_IMPROVE_ROUNDS: u32 = 64;
/// Least fall in makespan an improvement round must bring, seconds.
const IMPROVE_MIN_S: f64 = 0.5;
/// Improvement stops once the makespan is within this factor of its bound.
const IMPROVE_NEAR: f64 = 1.02;
/// Default planning horizon, seconds.
pub const DEFAULT_HORIZON_S: f64 = 4.0 * 3600.0;
/// Most robots in one request.
pub const MAX_ROBOTS: usize = 500;
/// Most poses in a moving robot's path.
pub const MAX_MOVING_POSES: usize = 100_000;
/// Most goals per robot.
pub const MAX_GOALS: usize = 64;
/// How soon after its earliest start a robot not yet planned is taken to leave, seconds.
const START_SLACK_S: f64 = 1.0;
/// A robot whose lone arrival is at least this share of the latest lone
/// arrival (the makespan's bound) is critical: its slack before the bound
/// is under a fifth of the bound, so it cannot wait long without raising
/// the makespan. See `Priorities`.
const CRITICAL_SHARE: f64 = 0.8;
/// Most repairs of one robot in one priority order (see `FleetPlanner::repair`).
const MAX_REPAIRS: u32 = 3;
/// Why a robot has no plan when the time budget ran out before its search.
const OUT_OF_TIME: &str = "not searched: the time budget ran out";
/// Time margin kept on both sides of every reservation, seconds.
const TIME_MARGIN_S: f64 = 0.1;

/// Parameters of fleet planning.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FleetParams {
    /// Least distance between two robots' centres, metres. Default: twice
    /// the vehicle's pivot radius plus [`DEFAULT_GAP_M`] (`None`).
    pub separation_m: Option<f32>,
    /// Cell of the reservation grid, metres. Default: [`DEFAULT_CELL_M`].
    pub cell_m: f32,
    /// Most priority orders tried. Default: [`DEFAULT_MAX_ATTEMPTS`].
    pub max_attempts: u32,
    /// Most search states per robot and goal. Default: [`DEFAULT_MAX_STATES`].
    pub max_states: usize,
    /// Latest time a plan may reach, seconds. Default: [`DEFAULT_HORIZON_S`].
    pub horizon_s: f64,
    /// Most wall-clock time planning may take, seconds; checked between
    /// single-robot searches and every 256 states within one. Default:
    /// [`DEFAULT_TIME_BUDGET_S`].
    pub time_budget_s: f64,
    /// Wall-clock time spent lowering the makespan once every robot has
    /// a plan, seconds, once `improve_states` are spent (checked between
    /// searches and every 256 states within one; a round it cuts short is
    /// put back; see `FleetPlanner::improve`). Default:
    /// [`DEFAULT_IMPROVE_S`].
    pub improve_s: f64,
    /// Search states lowering the makespan always expands, whatever the
    /// clock says (within `time_budget_s`): the first rounds are then the
    /// same on a busy machine as on an idle one, and `improve_s` only adds
    /// rounds. Both 0 turn improvement off. Default:
    /// [`DEFAULT_IMPROVE_STATES`].
    pub improve_states: usize,
}

impl Default for FleetParams {
    fn default() -> Self {
        Self {
            separation_m: None,
            cell_m: DEFAULT_CELL_M,
            max_attempts: DEFAULT_MAX_ATTEMPTS,
            max_states: DEFAULT_MAX_STATES,
            horizon_s: DEFAULT_HORIZON_S,
            time_budget_s: DEFAULT_TIME_BUDGET_S,
            improve_s: DEFAULT_IMPROVE_S,
            improve_states: DEFAULT_IMPROVE_STATES,
        }
    }
}

/// A pose at a time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimedPose {
    /// x, metres.
    pub x: f32,
    /// y, metres.
    pub y: f32,
    /// Heading, radians CCW from +x.
    pub heading: f32,
    /// Time, seconds from the start of planning.
    pub t: f64,
}

impl TimedPose {
    /// A timed pose.
    #[must_use]
    pub fn new(x: f32, y: f32, heading: f32, t: f64) -> Self {
        Self { x, y, heading, t }
    }

    /// The pose without its time.
    #[must_use]
    pub fn pose(&self) -> Pose {
        Pose::new(self.x, self.y, self.heading)
    }
}

/// One robot to plan for.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotSpec {
    /// The robot's id.
    pub id: String,
    /// Where it is now.
    pub start: Pose,
    /// Where it goes, in order; it parks at the last.
    pub goals: Vec<Goal>,
    /// Its top speed, m/s (the graph's speed limits still apply). `None`: the limits.
    pub speed_mps: Option<f32>,
    /// Earliest time it may leave, seconds from now.
    pub earliest_start_s: f64,
    /// Time it stays at each intermediate goal, seconds.
    pub dwell_s: f64,
}

/// A robot already moving, whose path new plans must respect.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MovingPlan {
    /// The robot's id.
    pub robot: String,
    /// Its timed path; it is taken to stay at the last pose.
    pub path: Vec<TimedPose>,
}

/// What to plan.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FleetRequest {
    /// The robots.
    pub robots: Vec<RobotSpec>,
    /// Robots already moving.
    pub moving: Vec<MovingPlan>,
}

/// A wait inserted into a plan.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wait {
    /// Where.
    pub pose: Pose,
    /// From, seconds.
    pub from_s: f64,
    /// Until, seconds.
    pub until_s: f64,
}

/// One robot's plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotPlan {
    /// The robot's id.
    pub robot: String,
    /// Timed path: poses at nodes, along turns, and at both ends of every wait.
    pub path: Vec<TimedPose>,
    /// Waits inserted (a stop at an intermediate goal is a dwell, not a wait).
    pub waits: Vec<Wait>,
    /// Arrival at each goal, seconds.
    pub goal_arrivals_s: Vec<f64>,
    /// Arrival at the last goal, seconds.
    pub arrival_s: f64,
    /// Arrival minus earliest start, seconds.
    pub total_time_s: f64,
    /// Sum of the waits, seconds.
    pub wait_s: f64,
    /// Length driven, metres.
    pub length_m: f32,
    /// The same robot's time alone on the graph: a lower bound, seconds.
    pub independent_s: f64,
    /// Poses where it may stand still: its start and its goals.
    pub rests: Vec<Pose>,
}

/// Plans for the whole fleet.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FleetPlan {
    /// One per robot, in request order.
    pub plans: Vec<RobotPlan>,
    /// Latest arrival, seconds.
    pub makespan_s: f64,
    /// Sum of total times, seconds.
    pub sum_of_times_s: f64,
    /// Sum of waits, seconds.
    pub total_wait_s: f64,
    /// Makespan if every robot were alone (earliest start plus independent time), seconds.
    pub lower_bound_makespan_s: f64,
    /// Sum of independent times, seconds.
    pub lower_bound_sum_s: f64,
    /// Priority orders tried.
    pub attempts: u32,
    /// The priority order that succeeded (robot ids).
    pub order: Vec<String>,
    /// Makespan of the first complete plan, before improvement, seconds.
    pub first_makespan_s: f64,
    /// Improvement rounds kept (each lowered the makespan).
    pub improve_rounds: u32,
}

/// A robot and what is wrong with it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotIssue {
    /// The robot's id.
    pub robot: String,
    /// What is wrong.
    pub reason: String,
}

/// Why the fleet could not be planned.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FleetError {
    /// The request is malformed.
    #[error("{0}")]
    Invalid(String),
    /// Robots' requests are wrong (bad poses, unknown trees, unreachable goals).
    #[error("{}", describe(.0))]
    Robots(Vec<RobotIssue>),
    /// Two robots start closer than the separation.
    #[error("robots `{a}` and `{b}` start {distance_m:.2} m apart; starts must be at least {separation_m:.2} m apart (the separation robots keep, plus the planning grid's resolution)")]
    SameStart {
        /// One robot.
        a: String,
        /// The other.
        b: String,
        /// Their distance, metres.
        distance_m: f32,
        /// The separation, metres.
        separation_m: f32,
    },
    /// Two robots end closer than the separation.
    #[error("robots `{a}` and `{b}` end {distance_m:.2} m apart, closer than the {separation_m:.2} m two parked robots need; one must park elsewhere")]
    SameGoal {
        /// One robot.
        a: String,
        /// The other.
        b: String,
        /// Their distance, metres.
        distance_m: f32,
        /// The separation, metres.
        separation_m: f32,
    },
    /// More robots than the orchard has places to stand.
    #[error("{robots} robots, but this orchard's graph has room for {capacity} standing {separation_m:.2} m apart")]
    TooManyRobots {
        /// Robots asked for.
        robots: usize,
        /// Places.
        capacity: usize,
        /// The separation, metres.
        separation_m: f32,
    },
    /// No priority order gave these robots a plan.
    #[error("no conflict-free plan found after {attempts} priority orders; in the last: {}", describe(.robots))]
    NoPlan {
        /// The robots left without a plan in the last order tried, and why.
        robots: Vec<RobotIssue>,
        /// Orders tried.
        attempts: u32,
    },
    /// Planning ran out of its time budget.
    #[error("planning stopped when its time budget of {budget_s} s ran out, in priority order {attempts}; robots without a plan then: {}", describe(.robots))]
    OutOfTime {
        /// The robots without a plan when time ran out.
        robots: Vec<RobotIssue>,
        /// Orders tried.
        attempts: u32,
        /// The budget, seconds.
        budget_s: f64,
    },
}

/// The first few issues in words (all of them are in the error's fields).
fn describe(v: &[RobotIssue]) -> String {
    const SHOWN: usize = 8;
    let mut s = v.iter().take(SHOWN).map(|i| format!("robot `{}`: {}", i.robot, i.reason)).collect::<Vec<_>>().join("; ");
    if v.len() > SHOWN {
        s.push_str(&format!("; and {} more robots", v.len() - SHOWN));
    }
    s
}

impl FleetError {
    /// The robots the error is about.
    #[must_use]
    pub fn robots(&self) -> Vec<String> {
        match self {
            Self::Invalid(_) | Self::TooManyRobots { .. } => Vec::new(),
            Self::Robots(v) | Self::NoPlan { robots: v, .. } | Self::OutOfTime { robots: v, .. } => v.iter().map(|i| i.robot.clone()).collect(),
            Self::SameStart { a, b, .. } | Self::SameGoal { a, b, .. } => vec![a.clone(), b.clone()],
        }
    }
}

/// A graph prepared for fleet planning: the cell grid and every edge's and
/// node's cells. Build once per graph, plan any number of requests.
#[derive(Debug, Clone)]
pub struct FleetPlanner {
    params: FleetParams,
    separation: f32,
    grid: CellGrid,
    edge_sweeps: std::sync::Arc<[Sweep]>,
    node_cells: Vec<Vec<u32>>,
    in_start: Vec<u32>,
    in_edges: Vec<u32>,
    capacity: usize,
    scratch: Scratch,
}

/// The reservation table of a planner's last plan, kept for the next.
/// Filling a fresh table's memory (page faults) and freeing it were about
/// an eighth of planning 20 robots; a kept table is overwritten instead. One
/// table is kept; plans that run at the same time as another make their own.
#[derive(Debug, Default)]
struct Scratch(std::sync::Mutex<Option<Table>>);

impl Clone for Scratch {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl Scratch {
    fn take(&self) -> Option<Table> {
        self.0.lock().ok()?.take()
    }

    fn keep(&self, table: Table) {
        if let Ok(mut kept) = self.0.lock() {
            *kept = Some(table);
        }
    }
}

impl FleetPlanner {
    /// Prepares `router`'s graph.
    ///
    /// # Errors
    /// [`FleetError::Invalid`] for parameters out of range.
    pub fn new(router: &Router, params: FleetParams) -> Result<Self, FleetError> {
        let g = router.graph();
        let v = g.vehicle;
        let separation = params.separation_m.unwrap_or(2.0 * v.pivot_radius_m() + DEFAULT_GAP_M);
        if !(separation.is_finite() && (0.3..=50.0).contains(&separation)) {
            return Err(FleetError::Invalid(format!("separation_m is {separation}, expected 0.3 to 50 metres")));
        }
        if !(params.cell_m.is_finite() && (0.1..=5.0).contains(&params.cell_m)) {
            return Err(FleetError::Invalid(format!("cell_m is {}, expected 0.1 to 5 metres", params.cell_m)));
        }
        if !(params.horizon_s.is_finite() && params.horizon_s > 0.0 && params.time_budget_s.is_finite() && params.time_budget_s > 0.0) || params.max_attempts == 0 || params.max_states == 0 {
            return Err(FleetError::Invalid("horizon_s, time_budget_s, max_attempts and max_states must be positive".to_owned()));
        }
        if !(params.improve_s.is_finite() && params.improve_s >= 0.0) {
            return Err(FleetError::Invalid(format!("improve_s is {}, expected 0 or more seconds", params.improve_s)));
        }
        let grid = CellGrid::new(g, params.cell_m, separation);
        let edge_sweeps = g.edges.iter().map(|e| Sweep::of(&grid, &e.geometry, v.pivot_rate_rad_s)).collect();
        let node_cells = g.nodes.iter().map(|n| grid.disc_cells([n.pose.x, n.pose.y])).collect();
        let n = g.nodes.len();
        let mut in_start = vec![0u32; n + 1];
        for e in &g.edges {
            in_start[e.to as usize + 1] += 1;
        }
        for i in 0..n {
            in_start[i + 1] += in_start[i];
        }
        let mut fill = in_start.clone();
        let mut in_edges = vec![0u32; g.edges.len()];
        for (i, e) in g.edges.iter().enumerate() {
            let f = &mut fill[e.to as usize];
            #[expect(clippy::cast_possible_truncation, reason = "edge counts fit u32")]
            let idx = i as u32;
            in_edges[*f as usize] = idx;
            *f += 1;
        }
        // Places to stand: graph nodes thinned to one per spacing.
        let separation_for_capacity = separation + space::SAMPLE_STEP_M + params.cell_m * std::f32::consts::SQRT_2;
        let mut kept: Vec<[f32; 2]> = Vec::new();
        let mut buckets: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        let key = |p: [f32; 2]| {
            #[expect(clippy::cast_possible_truncation, reason = "bucket indices of finite coordinates")]
            let k = ((p[0] / separation_for_capacity).floor() as i64, (p[1] / separation_for_capacity).floor() as i64);
            k
        };
        for nd in &g.nodes {
            let p = [nd.pose.x, nd.pose.y];
            let (kx, ky) = key(p);
            let near = (kx - 1..=kx + 1).flat_map(|x| (ky - 1..=ky + 1).map(move |y| (x, y))).any(|k| {
                buckets.get(&k).is_some_and(|v| v.iter().any(|&i| (kept[i][0] - p[0]).hypot(kept[i][1] - p[1]) < separation_for_capacity))
            });
            if !near {
                buckets.entry((kx, ky)).or_default().push(kept.len());
                kept.push(p);
            }
        }
        Ok(Self { params, separation, grid, edge_sweeps, node_cells, in_start, in_edges, capacity: kept.len(), scratch: Scratch::default() })
    }

    /// The separation kept between robots, metres.
    #[must_use]
    pub fn separation_m(&self) -> f32 {
        self.separation
    }

    /// Least distance between two robots' starts or final goals, metres:
    /// the separation plus the reservation grid's resolution (a robot's
    /// disc is rounded out to whole cells, and to the sampling step along
    /// edges).
    #[must_use]
    pub fn min_spacing_m(&self) -> f32 {
        self.separation + space::SAMPLE_STEP_M + self.params.cell_m * std::f32::consts::SQRT_2
    }

    /// How many robots the graph has room for, standing a separation apart.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Whether a robot may wait at node `n`: corridor ends and headland
    /// points (differential drive's turn-around points, the points of an
    /// Ackermann headland lane, which every path passes straight).
    fn wait_node(router: &Router, n: u32) -> bool {
        matches!(router.graph().nodes[n as usize].kind, NodeKind::CorridorEnd | NodeKind::TurnAround)
    }

    /// Checks the request and turns each robot into legs.
    fn prepare(&self, router: &Router, req: &FleetRequest) -> Result<Vec<Vec<Leg>>, FleetError> {
        if req.robots.is_empty() {
            return Err(FleetError::Invalid("no robots to plan for".to_owned()));
        }
        if req.robots.len() > MAX_ROBOTS {
            return Err(FleetError::Invalid(format!("{} robots in one request; at most {MAX_ROBOTS}", req.robots.len())));
        }
        let mut seen = HashMap::new();
        for r in &req.robots {
            if seen.insert(r.id.as_str(), ()).is_some() {
                return Err(FleetError::Invalid(format!("robot id `{}` appears twice", r.id)));
            }
        }
        if req.robots.len() > self.capacity {
            return Err(FleetError::TooManyRobots { robots: req.robots.len(), capacity: self.capacity, separation_m: self.min_spacing_m() });
        }
        let mut issues = Vec::new();
        let mut legs_all = Vec::with_capacity(req.robots.len());
        let mut finals = Vec::with_capacity(req.robots.len());
        for r in &req.robots {
            match self.legs_of(router, r) {
                Ok((legs, last)) => {
                    legs_all.push(legs);
                    finals.push(last);
                }
                Err(reason) => {
                    issues.push(RobotIssue { robot: r.id.clone(), reason });
                    legs_all.push(Vec::new());
                    finals.push(r.start);
                }
            }
        }
        if !issues.is_empty() {
            return Err(FleetError::Robots(issues));
        }
        let sep = self.min_spacing_m() - 1e-3;
        for i in 0..req.robots.len() {
            for j in i + 1..req.robots.len() {
                let (a, b) = (&req.robots[i], &req.robots[j]);
                let d = (a.start.x - b.start.x).hypot(a.start.y - b.start.y);
                if d < sep {
                    return Err(FleetError::SameStart { a: a.id.clone(), b: b.id.clone(), distance_m: d, separation_m: self.min_spacing_m() });
                }
                let d = (finals[i].x - finals[j].x).hypot(finals[i].y - finals[j].y);
                if d < sep {
                    return Err(FleetError::SameGoal { a: a.id.clone(), b: b.id.clone(), distance_m: d, separation_m: self.min_spacing_m() });
                }
            }
        }
        Ok(legs_all)
    }

    /// A robot's legs and its final pose, or what is wrong with it.
    fn legs_of(&self, router: &Router, r: &RobotSpec) -> Result<(Vec<Leg>, Pose), String> {
        let g = router.graph();
        if r.goals.is_empty() {
            return Err("no goals".to_owned());
        }
        if r.goals.len() > MAX_GOALS {
            return Err(format!("{} goals; at most {MAX_GOALS}", r.goals.len()));
        }
        let speed = r.speed_mps.unwrap_or(f32::INFINITY);
        if speed.is_nan() || speed <= 0.05 {
            return Err(format!("speed_mps is {speed}, expected more than 0.05 m/s"));
        }
        for (name, v) in [("earliest_start_s", r.earliest_start_s), ("dwell_s", r.dwell_s)] {
            if !(v.is_finite() && v >= 0.0 && v < self.params.horizon_s) {
                return Err(format!("{name} is {v}, expected 0 to {} seconds", self.params.horizon_s));
            }
        }
        router.check_pose(End::Start, r.start).map_err(|e| e.to_string())?;
        let mut legs = Vec::new();
        let mut from = LegStart::Pose(r.start);
        let mut last = r.start;
        for (k, goal) in r.goals.iter().enumerate() {
            let end = match *goal {
                Goal::Pose(p) => {
                    router.check_pose(End::Goal, p).map_err(|e| format!("goal {k}: {e}"))?;
                    last = p;
                    LegEnd::Pose(p)
                }
                Goal::Tree { tree_id, side } => {
                    let nodes = router.access(tree_id, side).ok_or_else(|| format!("goal {k}: {}", RouteError::UnknownTree { tree_id, side }))?;
                    last = g.nodes[nodes[0] as usize].pose;
                    LegEnd::Nodes(nodes.to_vec())
                }
            };
            let next = match &end {
                LegEnd::Pose(p) => LegStart::Pose(*p),
                LegEnd::Nodes(n) => LegStart::Node(n[0]),
            };
            legs.push(Leg { start: from, end, last: k + 1 == r.goals.len() });
            from = next;
        }
        Ok((legs, last))
    }

    /// Plans every robot alone, ignoring the others: the lower bound, and
    /// what independent routes would do (they conflict; see [`check`]).
    ///
    /// # Errors
    /// As [`FleetPlanner::plan`], for bad requests and unreachable goals.
    pub fn independent(&self, router: &Router, req: &FleetRequest) -> Result<Vec<RobotPlan>, FleetError> {
        let legs = self.prepare(router, req)?;
        Ok(self.contexts_alone(router, req, &legs)?.1.into_iter().map(|a| a.plan).collect())
    }

    /// Per robot, the contexts of its legs and its plan alone on an empty
    /// table, with the cells that plan touches. Robots are independent
    /// here, so they run in parallel (feature `parallel`).
    fn contexts_alone(&self, router: &Router, req: &FleetRequest, legs: &[Vec<Leg>]) -> Result<(Vec<Vec<Ctx>>, Vec<Alone>), FleetError> {
        let table = Table::new(&self.grid, &self.edge_sweeps);
        let one = |(i, r): (usize, &RobotSpec)| -> Result<(Vec<Ctx>, Result<Alone, String>), String> {
            #[expect(clippy::cast_possible_truncation, reason = "at most MAX_ROBOTS")]
            let me = i as u32;
            let mut searcher = Searcher::new(self, router, &table, me, r);
            let ctxs = searcher.contexts(&legs[i])?;
            let alone = searcher.plan(&ctxs).map(|p| {
                let (route, (exit, enter), park) = (p.cells(self), p.fixed_cells(self, router), p.parked_cells().to_vec());
                let mut start = self.grid.disc_cells([r.start.x, r.start.y]);
                start.sort_unstable();
                let found = p.clone();
                let mut plan = p.into_plan(r, 0.0);
                plan.independent_s = plan.total_time_s;
                Alone { plan, found, route, exit, enter, park, start }
            });
            Ok((ctxs, alone))
        };
        #[cfg(feature = "parallel")]
        let results: Vec<_> = {
            use rayon::prelude::*;
            req.robots.par_iter().enumerate().map(one).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let results: Vec<_> = req.robots.iter().enumerate().map(one).collect();
        // Robots without contexts (no connection, unreachable goals) are
        // reported first; then robots no search could plan alone.
        let issue = |r: &RobotSpec, reason: &String| RobotIssue { robot: r.id.clone(), reason: reason.clone() };
        let bad: Vec<RobotIssue> = results.iter().zip(&req.robots).filter_map(|(x, r)| x.as_ref().err().map(|e| issue(r, e))).collect();
        if !bad.is_empty() {
            return Err(FleetError::Robots(bad));
        }
        let bad: Vec<RobotIssue> = results.iter().zip(&req.robots).filter_map(|(x, r)| x.as_ref().ok()?.1.as_ref().err().map(|e| issue(r, e))).collect();
        if !bad.is_empty() {
            return Err(FleetError::Robots(bad));
        }
        Ok(results.into_iter().filter_map(|x| x.ok().and_then(|(c, a)| Some((c, a.ok()?)))).unzip())
    }

    /// Plans the fleet.
    ///
    /// `router` must be the one this planner was built from.
    ///
    /// # Errors
    /// [`FleetError`]: a malformed request, robots whose poses or goals are
    /// wrong or unreachable, starts or final goals closer than the
    /// separation, more robots than the graph holds, or robots no priority
    /// order could plan.
    pub fn plan(&self, router: &Router, req: &FleetRequest) -> Result<FleetPlan, FleetError> {
        if router.graph().nodes.len() != self.node_cells.len() || router.graph().edges.len() != self.edge_sweeps.len() {
            return Err(FleetError::Invalid("the fleet planner was prepared for another graph".to_owned()));
        }
        let began = std::time::Instant::now();
        let legs = self.prepare(router, req)?;
        let (ctxs, alone) = self.contexts_alone(router, req, &legs)?;
        let n = req.robots.len();
        if req.moving.len() > MAX_ROBOTS {
            return Err(FleetError::Invalid(format!("{} moving robots; at most {MAX_ROBOTS}", req.moving.len())));
        }
        let mut base = Table::new(&self.grid, &self.edge_sweeps);
        #[expect(clippy::cast_possible_truncation, reason = "at most MAX_ROBOTS")]
        let moving_id = |k: usize| (n + k) as u32;
        for (k, m) in req.moving.iter().enumerate() {
            self.reserve_moving(&mut base, m, moving_id(k))?;
        }
        // Robots not yet planned hold their starts until they could have
        // left; a robot planned first may drive through a later one's start
        // after that, and the later one must then leave in time (its
        // start's safe interval ends there).
        let start_cells: Vec<Vec<u32>> = req.robots.iter().map(|r| self.grid.disc_cells([r.start.x, r.start.y])).collect();
        for (i, cells) in start_cells.iter().enumerate() {
            #[expect(clippy::cast_possible_truncation, reason = "at most MAX_ROBOTS")]
            let me = i as u32;
            let until = self.vacated_by(router, &req.robots[i]);
            base.stand(cells, 0.0, until, me);
        }
        let stop = std::time::Duration::try_from_secs_f64(self.params.time_budget_s).ok().and_then(|d| began.checked_add(d));
        let inputs = Inputs { router, req, ctxs: &ctxs, alone: &alone, start_cells: &start_cells, stop, work: std::cell::Cell::new(0), soft: std::cell::Cell::new(None) };
        let mut table = self.scratch.take().unwrap_or_else(|| base.clone());
        let plan = self.orders(&inputs, &base, &mut table);
        self.scratch.keep(table);
        plan
    }

    /// Plans in priority orders, each from `base` copied into `table`,
    /// until one order plans every robot.
    fn orders(&self, inputs: &Inputs<'_>, base: &Table, table: &mut Table) -> Result<FleetPlan, FleetError> {
        let out_of_time = || stopped(inputs.stop, None);
        let (router, req, ctxs, alone, start_cells) = (inputs.router, inputs.req, inputs.ctxs, inputs.alone, inputs.start_cells);
        let n = req.robots.len();
        let mut prio = Priorities::new(alone, self.grid.len());
        let mut order = prio.order();
        let mut tried: HashSet<Vec<usize>> = HashSet::new();
        // The previous order and its plans: robots in the common prefix of
        // two orders get the same plans, so they are kept.
        let mut prev: Option<(Vec<usize>, Vec<Option<Found>>)> = None;
        let mut attempts = 0;
        loop {
            attempts += 1;
            tried.insert(order.clone());
            table.copy_from(base);
            let (mut kept, keep) = match prev.take() {
                Some((o, f)) => {
                    let keep = o.iter().zip(&order).take_while(|&(a, b)| a == b && f[*a].is_some()).count();
                    (f, keep)
                }
                None => (Vec::new(), 0),
            };
            let mut found: Vec<Option<Found>> = vec![None; n];
            let mut failed = Vec::new();
            for (k, &i) in order.iter().enumerate() {
                let r = &req.robots[i];
                #[expect(clippy::cast_possible_truncation, reason = "at most MAX_ROBOTS")]
                let me = i as u32;
                let result = match kept.get_mut(i).and_then(Option::take).filter(|_| k < keep) {
                    Some(f) => Ok(f),
                    None if out_of_time() => Err(OUT_OF_TIME.to_owned()),
                    None => Searcher::new(self, router, table, me, r).until(inputs.stop).plan(&ctxs[i]),
                };
                match result {
                    Ok(f) => self.put_in(start_cells, table, &mut found, i, f),
                    Err(reason) => failed.push((i, reason)),
                }
            }
            let mut planned: Vec<usize> = order.iter().copied().filter(|&i| found[i].is_some()).collect();
            failed = self.repair(inputs, table, &mut found, &mut planned, failed, f64::INFINITY, &out_of_time);
            if failed.is_empty() {
                let first_makespan_s = latest_arrival(&found);
                let rounds = self.improve(inputs, table, &mut found, &mut planned);
                let plans: Vec<RobotPlan> = found.into_iter().zip(&req.robots).zip(alone).filter_map(|((f, r), a)| Some(f?.into_plan(r, a.plan.total_time_s))).collect();
                let mut plan = summarise(plans, req, attempts, planned.iter().map(|&i| req.robots[i].id.clone()).collect());
                (plan.first_makespan_s, plan.improve_rounds) = (first_makespan_s, rounds);
                return Ok(plan);
            }
            let issues = |failed: Vec<(usize, String)>| failed.into_iter().map(|(i, reason)| RobotIssue { robot: req.robots[i].id.clone(), reason }).collect();
            if out_of_time() {
                return Err(FleetError::OutOfTime { robots: issues(failed), attempts, budget_s: self.params.time_budget_s });
            }
            if attempts >= self.params.max_attempts {
                return Err(FleetError::NoPlan { robots: issues(failed), attempts });
            }
            for &(j, _) in &failed {
                prio.learn(j, &order, &found, alone);
            }
            let mut next = prio.order();
            if tried.contains(&next) {
                // Nothing new was learnt: the failed robots go first.
                let first: Vec<usize> = failed.iter().map(|f| f.0).collect();
                next = first.iter().copied().chain(order.iter().copied().filter(|i| !first.contains(i))).collect();
            }
            prev = Some((std::mem::replace(&mut order, next), found));
        }
    }

    /// Takes the plans of `robots` out of the table; each then holds its
    /// start again, as a robot not yet planned does.
    fn take_out(&self, inputs: &Inputs<'_>, table: &mut Table, found: &mut [Option<Found>], robots: &[usize]) -> Vec<(usize, Found)> {
        let taken: Vec<(usize, Found)> = robots.iter().filter_map(|&i| Some((i, found[i].take()?))).collect();
        for (i, f) in &taken {
            table.release(&f.cells(self), robot_id(*i));
            let until = self.vacated_by(inputs.router, &inputs.req.robots[*i]);
            table.stand(&inputs.start_cells[*i], 0.0, until, robot_id(*i));
        }
        taken
    }

    /// Puts robot `i`'s plan `f` in the table (its start is no longer held
    /// beyond the plan).
    fn put_in(&self, start_cells: &[Vec<u32>], table: &mut Table, found: &mut [Option<Found>], i: usize, f: Found) {
        table.release(&start_cells[i], robot_id(i));
        f.reserve(table, robot_id(i), self);
        found[i] = Some(f);
    }

    /// Robot `i`, taken out while others were planned, planned again: its
    /// old plan if that still fits round theirs (which saves a search and
    /// keeps its arrival), else a new search.
    fn again(&self, inputs: &Inputs<'_>, table: &Table, i: usize, old: Found, deadline: f64) -> Result<Found, String> {
        if old.fits(table, robot_id(i), self) {
            Ok(old)
        } else {
            self.search(inputs, table, i, deadline)
        }
    }

    /// Robot `i` searched against `table`, arriving before `deadline`.
    fn search(&self, inputs: &Inputs<'_>, table: &Table, i: usize, deadline: f64) -> Result<Found, String> {
        Searcher::new(self, inputs.router, table, robot_id(i), &inputs.req.robots[i])
            .before(deadline)
            .until(inputs.stop)
            .working(&inputs.work, inputs.soft.get())
            .plan(&inputs.ctxs[i])
    }

    /// Repairs after a pass: each robot that found no plan is planned with
    /// the robots that park on its way alone taken out of the table (on
    /// its later repairs, those that park on the way that crosses the
    /// fewest parked robots: once the robots its way alone crosses have
    /// been taken out and planned again, they or others often park on it
    /// again, where another way is clear of all but a few), and
    /// the robots that drive through its start (the first to do so on the
    /// first repair, all of them on later ones: taking all at once
    /// replans many robots, and the first alone is usually enough), and
    /// those are planned again after it (in their order). Every plan in the
    /// table stays clear of every other throughout: taking a plan out only
    /// frees space, and each search respects everything in the table. A
    /// repair that fails puts the plans back as they were. Each robot is
    /// repaired at most [`MAX_REPAIRS`] times. Returns the robots still
    /// without a plan.
    #[expect(clippy::too_many_arguments, reason = "private; the planner's state for one order")]
    fn repair(
        &self,
        inputs: &Inputs<'_>,
        table: &mut Table,
        found: &mut [Option<Found>],
        planned: &mut Vec<usize>,
        failed: Vec<(usize, String)>,
        deadline: f64,
        out_of_time: &dyn Fn() -> bool,
    ) -> Vec<(usize, String)> {
        let (alone, start_cells) = (inputs.alone, inputs.start_cells);
        let n = inputs.req.robots.len();
        let mut tries = vec![0u32; n];
        let mut queue: std::collections::VecDeque<(usize, String)> = failed.into();
        let mut left = Vec::new();
        while let Some((j, reason)) = queue.pop_front() {
            tries[j] += 1;
            if tries[j] > MAX_REPAIRS || out_of_time() {
                left.push((j, reason));
                continue;
            }
            let mut blockers: Vec<usize> = if tries[j] == 1 {
                planned.iter().copied().filter(|&i| found[i].as_ref().is_some_and(|f| touches(f.parked_cells(), &alone[j].route))).collect()
            } else {
                let parked = Parked::new(self.grid.len(), planned.iter().filter_map(|&i| Some((robot_id(i), found[i].as_ref()?.parked_cells()))));
                let searcher = Searcher::new(self, inputs.router, table, robot_id(j), &inputs.req.robots[j]);
                searcher.parked_on_clearest_way(&inputs.ctxs[j], &parked).into_iter().map(|r| r as usize).collect()
            };
            let mut passers: Vec<(f64, usize)> = planned.iter().filter_map(|&i| Some((found[i].as_ref()?.first_pass(self, &alone[j].start)?, i))).collect();
            passers.sort_by(|a, b| a.0.total_cmp(&b.0));
            let take = if tries[j] == 1 { 1 } else { passers.len() };
            for &(_, i) in passers.iter().take(take) {
                if !blockers.contains(&i) {
                    blockers.push(i);
                }
            }
            if blockers.is_empty() {
                left.push((j, reason));
                continue;
            }
            let taken = self.take_out(inputs, table, found, &blockers);
            match self.search(inputs, table, j, deadline) {
                Ok(f) => {
                    self.put_in(start_cells, table, found, j, f);
                    planned.retain(|i| !blockers.contains(i));
                    planned.push(j);
                    for (i, old) in taken {
                        match self.again(inputs, table, i, old, deadline) {
                            Ok(f) => {
                                self.put_in(start_cells, table, found, i, f);
                                planned.push(i);
                            }
                            Err(reason) => queue.push_back((i, reason)),
                        }
                    }
                }
                Err(reason) => {
                    for (i, f) in taken {
                        self.put_in(start_cells, table, found, i, f);
                    }
                    queue.push_back((j, reason));
                }
            }
        }
        left
    }

    /// Improves a complete plan's makespan, one large-neighbourhood step a
    /// round: the robot arriving last is planned again first, with the
    /// robots its plan alone would meet taken out of the table; those are
    /// planned again after it (in their order, keeping their plans where
    /// they still fit), and any that then find no plan are repaired as in
    /// [`FleetPlanner::repair`]. The round is kept if every robot has a
    /// plan and the makespan fell by [`IMPROVE_MIN_S`]; otherwise the
    /// plans are put back as they were and the round is tried once more,
    /// with the robots that arrived too late or found no plan taken out as
    /// well and planned right after the last robot. If that fails too,
    /// improvement stops (only the last robot can lower the makespan).
    /// Every plan in the table stays clear of the others throughout.
    fn improve(&self, inputs: &Inputs<'_>, table: &mut Table, found: &mut Vec<Option<Found>>, planned: &mut Vec<usize>) -> u32 {
        let alone = inputs.alone;
        // No robot arrives before it would alone; the last of those is a
        // bound no round can pass.
        let bound = alone.iter().map(|a| a.found.arrival()).fold(0.0, f64::max);
        // The time budget's end, and once the improvement's states are
        // spent, its own: checked between searches, and by searches
        // themselves; a round either cuts short is put back.
        let end = std::time::Duration::try_from_secs_f64(self.params.improve_s).ok().and_then(|d| std::time::Instant::now().checked_add(d));
        inputs.soft.set(end);
        inputs.work.set(self.params.improve_states);
        let over = || stopped(inputs.stop, Some((&inputs.work, inputs.soft.get())));
        let kept = self.improve_rounds(inputs, table, found, planned, bound, &over);
        inputs.soft.set(None);
        inputs.work.set(0);
        kept
    }

    /// The rounds of [`FleetPlanner::improve`], until `over` or no round
    /// is kept; returns the rounds kept.
    fn improve_rounds(&self, inputs: &Inputs<'_>, table: &mut Table, found: &mut Vec<Option<Found>>, planned: &mut Vec<usize>, bound: f64, over: &dyn Fn() -> bool) -> u32 {
        let alone = inputs.alone;
        let n = found.len();
        let arrival = |f: &Option<Found>| f.as_ref().map_or(0.0, Found::arrival);
        let mut kept = 0;
        for _ in 0..MAX_IMPROVE_ROUNDS {
            if over() {
                return kept;
            }
            let Some(last) = (0..n).max_by(|&a, &b| arrival(&found[a]).total_cmp(&arrival(&found[b]))) else {
                return kept;
            };
            let before = arrival(&found[last]);
            if before <= bound * IMPROVE_NEAR {
                return kept;
            }
            // Every robot planned again must arrive before this, or the
            // round is lost anyway.
            let deadline = before - IMPROVE_MIN_S;
            // Alone first: planned before later repairs moved others, its
            // plan may wait for robots no longer in its way.
            if self.try_round(inputs, table, found, planned, &[last], deadline, &over).is_ok() {
                kept += 1;
                continue;
            }
            let met = alone[last].found.meets(table, robot_id(last), self);
            let mut group = vec![last];
            group.extend(planned.iter().copied().filter(|&i| i != last && met.binary_search(&robot_id(i)).is_ok()));
            let mut tried = self.try_round(inputs, table, found, planned, &group, deadline, &over);
            // A second try takes out the robots that then arrived too late
            // or found no plan as well, and plans them right after the last
            // robot: squeezed by its new plan, they now go before the
            // robots it meets.
            if let Err(late) = &tried
                && !late.is_empty()
                && !over()
            {
                let mut second = vec![last];
                second.extend(late.iter().copied());
                second.extend(group[1..].iter().copied().filter(|i| !late.contains(i)));
                tried = self.try_round(inputs, table, found, planned, &second, deadline, &over);
            }
            if tried.is_err() {
                return kept;
            }
            kept += 1;
        }
        kept
    }

    /// One try of an improvement round: the robots of `group` (the last
    /// robot first) taken out and planned again after one another, each
    /// to arrive by `deadline`: the last robot searched again, the others
    /// keeping their plans where they fit, and repaired if they find none.
    /// Kept if every robot has a plan arriving by `deadline`; otherwise the
    /// plans are put back as they were (only the plans that changed are
    /// released and reserved again; a copy of the table costs more than
    /// the round), and the robots other than the last that arrived too
    /// late or found no plan are returned.
    #[expect(clippy::too_many_arguments, reason = "private; the planner's state for one round")]
    fn try_round(
        &self,
        inputs: &Inputs<'_>,
        table: &mut Table,
        found: &mut Vec<Option<Found>>,
        planned: &mut Vec<usize>,
        group: &[usize],
        deadline: f64,
        over: &dyn Fn() -> bool,
    ) -> Result<(), Vec<usize>> {
        let start_cells = inputs.start_cells;
        let n = found.len();
        let saved = (found.clone(), planned.clone());
        let taken = self.take_out(inputs, table, found, group);
        planned.retain(|i| !group.contains(i));
        let mut failed = Vec::new();
        for (k, (i, old)) in taken.into_iter().enumerate() {
            // The last robot is searched again (its old plan fits, by
            // definition); the others keep theirs where they can.
            let again = if over() {
                Err(OUT_OF_TIME.to_owned())
            } else if k == 0 {
                self.search(inputs, table, i, deadline)
            } else {
                self.again(inputs, table, i, old, deadline)
            };
            match again {
                Ok(f) => {
                    self.put_in(start_cells, table, found, i, f);
                    planned.push(i);
                }
                Err(reason) => failed.push((i, reason)),
            }
        }
        let left = if failed.is_empty() { failed } else { self.repair(inputs, table, found, planned, failed, deadline, over) };
        if left.is_empty() && latest_arrival(found) <= deadline {
            return Ok(());
        }
        let late: Vec<usize> = (0..n).filter(|&i| i != group[0] && found[i].as_ref().is_none_or(|f| f.arrival() > deadline)).collect();
        let changed: Vec<usize> = (0..n).filter(|&i| found[i] != saved.0[i]).collect();
        for &i in &changed {
            if let Some(f) = &found[i] {
                table.release(&f.cells(self), robot_id(i));
            }
            table.release(&start_cells[i], robot_id(i));
        }
        (*found, *planned) = saved;
        for &i in &changed {
            if let Some(f) = &found[i] {
                f.reserve(table, robot_id(i), self);
            }
        }
        Err(late)
    }

    /// When a robot that leaves its start within [`START_SLACK_S`] of its
    /// earliest start has cleared its start cells (driving a separation
    /// and two cells at aisle speed, plus a half turn of pivoting).
    fn vacated_by(&self, router: &Router, r: &RobotSpec) -> f64 {
        let v = router.graph().vehicle;
        let speed = v.aisle_speed_mps.min(r.speed_mps.unwrap_or(f32::INFINITY));
        let drive = (self.separation + 2.0 * self.params.cell_m) / speed + std::f32::consts::PI / v.pivot_rate_rad_s;
        r.earliest_start_s + START_SLACK_S + f64::from(drive)
    }

    /// Reservations of a moving robot's path: every stretch between two of
    /// its poses holds the cells swept, for the stretch's time span; it
    /// stays at its last pose.
    fn reserve_moving(&self, table: &mut Table, m: &MovingPlan, id: u32) -> Result<(), FleetError> {
        if m.path.len() > MAX_MOVING_POSES {
            return Err(FleetError::Invalid(format!("moving robot `{}` has {} path poses; at most {MAX_MOVING_POSES}", m.robot, m.path.len())));
        }
        if m.path.is_empty() {
            return Err(FleetError::Invalid(format!("moving robot `{}` has an empty path", m.robot)));
        }
        for w in m.path.windows(2) {
            let (a, b) = (w[0], w[1]);
            if !(a.t.is_finite() && b.t.is_finite() && b.t >= a.t) {
                return Err(FleetError::Invalid(format!("moving robot `{}`: path times must be finite and not decrease", m.robot)));
            }
        }
        if m.path.iter().any(|p| !p.pose().is_finite()) {
            return Err(FleetError::Invalid(format!("moving robot `{}`: a path pose is not finite", m.robot)));
        }
        let mut span: HashMap<u32, (f64, f64)> = HashMap::new();
        for w in m.path.windows(2) {
            let (a, b) = (w[0], w[1]);
            let d = (b.x - a.x).hypot(b.y - a.y);
            #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "bounded steps")]
            let steps = ((d / space::SAMPLE_STEP_M).ceil() as usize).clamp(1, 10_000);
            span.clear();
            for k in 0..=steps {
                #[expect(clippy::cast_precision_loss, reason = "small counts")]
                let f = k as f32 / steps as f32;
                let t = a.t + f64::from(f) * (b.t - a.t);
                self.grid.disc([a.x + f * (b.x - a.x), a.y + f * (b.y - a.y)], |c| {
                    let e = span.entry(c).or_insert((t, t));
                    e.1 = t;
                });
            }
            for (&c, &(t0, t1)) in &span {
                table.reserve(c, t0, t1, id);
            }
        }
        let last = m.path[m.path.len() - 1];
        table.stand(&self.grid.disc_cells([last.x, last.y]), last.t, f64::INFINITY, id);
        Ok(())
    }

}

/// What one request fixes for its repairs and improvement rounds: the
/// request, each robot's leg contexts, lone plan and start cells.
struct Inputs<'a> {
    router: &'a Router,
    req: &'a FleetRequest,
    ctxs: &'a [Vec<Ctx>],
    alone: &'a [Alone],
    start_cells: &'a [Vec<u32>],
    /// When searches give up: the time budget's end.
    stop: Option<std::time::Instant>,
    /// Search states improvement must still expand before `soft` may
    /// stop it.
    work: std::cell::Cell<usize>,
    /// The improvement's end, once its states are spent (none outside it).
    soft: std::cell::Cell<Option<std::time::Instant>>,
}

/// Whether searches should stop now: at `hard`, or, given a floor of
/// states and a later stop, at that stop once the states are spent.
fn stopped(hard: Option<std::time::Instant>, floor: Option<(&std::cell::Cell<usize>, Option<std::time::Instant>)>) -> bool {
    let soft = floor.and_then(|(work, then)| then.filter(|_| work.get() == 0));
    let now = std::time::Instant::now();
    hard.into_iter().chain(soft).any(|at| now >= at)
}

/// The latest arrival of the plans found (0 if none): their makespan.
fn latest_arrival(found: &[Option<Found>]) -> f64 {
    found.iter().flatten().map(Found::arrival).fold(0.0, f64::max)
}

/// A robot's id in the reservation table: its index in the request.
fn robot_id(i: usize) -> u32 {
    #[expect(clippy::cast_possible_truncation, reason = "at most MAX_ROBOTS")]
    let me = i as u32;
    me
}

/// Whether any of `cells` lies on `way` (sorted cells).
fn touches(cells: &[u32], way: &[u32]) -> bool {
    cells.iter().any(|c| way.binary_search(c).is_ok())
}

/// A robot planned alone: its plan, and the cells of its way (sorted):
/// all of them, those it cannot drive round (see [`Found::must_cells`]),
/// and where it parks.
struct Alone {
    plan: RobotPlan,
    found: Found,
    route: Vec<u32>,
    exit: Vec<u32>,
    enter: Vec<u32>,
    park: Vec<u32>,
    start: Vec<u32>,
}

/// "Must go before" between robots, from which priority orders are made.
///
/// - Hard: a robot parking on the stretch into another's goal (from its
///   last wait place on, which it cannot drive round) comes after it, or
///   that one could never pass.
/// - Soft, followed where the hard rules allow: a robot parking anywhere
///   else on another's way comes after it, so it waits for the other to
///   pass instead of sending it round; a robot whose way passes another's
///   start, beyond its own start aisle, comes after that one (which has
///   left by then). On the fleet bench's block with two-lane headlands,
///   four random fleets of 100 differential-drive robots: makespan
///   1.46-1.79 times its bound with one fleet left without a plan when the
///   first rule was kept to the other's start aisle and the second was not
///   there; 1.11-1.47 with every fleet planned with these rules (measured
///   before the repair took out robots driving through a start). Also
///   putting a robot standing ahead of another in its start aisle after
///   that one planned three of the four, and left one of four 20-robot
///   Ackermann fleets without a plan.
/// - Pinned pairs, hard: a robot standing ahead of another in that one's
///   start aisle (on its way out) and parking further on its way comes
///   after it, and both are critical (below). The one behind cannot pass
///   the one ahead in a one-way aisle, nor pass its goal once it parks:
///   the one ahead must drive out first, let it by (waiting off its way or
///   looping round) and come back. Planned late, in a crowded table, it
///   found no such way: on the fleet bench's Ackermann block such pairs
///   left robots without a plan in the first order (robots 27 and 29 of
///   the bench's fleet, whose repairs took each other out in turn), or
///   queued the one behind at its start for 392 s (robots 67 and 19, then
///   the makespan). Over 21 fleets of 100 Ackermann robots (`fleet_probe
///   ack 100`, seeds 107 and 1-20, default budget) the median makespan
///   fell from 1.254 to 1.122 times its bound and fleets within 25% of
///   it went from 10 to 18 (median plan time 1.51 and 1.52 s), with this
///   rule and the improvement's first step (a search of the last robot
///   alone); the rule without making the pair critical left two of
///   eleven fleets without a plan, and as a soft rule one. Over the same
///   seeds with differential drive: median 1.233 to 1.220, 11 fleets
///   within 25% both times.
/// - Learnt: when a robot finds no plan, it goes before each robot planned
///   ahead of it that parks on its way alone; robots with no such blocker
///   gain rank instead.
/// - Critical robots (lone arrival at least [`CRITICAL_SHARE`] of the
///   latest) go before the robots that are not, wherever the hard and
///   learnt rules allow, breaking the soft rules that would put them after
///   those: a soft rule makes a robot wait for others to pass, which a
///   robot with a long route cannot afford. Between critical robots the
///   soft rules hold. Over thirty
///   fleets of 100 differential-drive robots on the fleet bench's block
///   (`fleet_probe`, seeds 1-30, default budget), the median makespan fell
///   from 1.274 to 1.229 times its bound and fleets within 25% of it went
///   from 11 to 16 (20 fleets better, 8 worse); the sum of times rose from
///   1.454 to 1.502 times its bound. Over 24 fleets of 20 Ackermann robots
///   the first plans' median makespan fell from 1.082 to 1.000 times the
///   bound. Letting critical robots break only the rules about passing
///   starts, or only those about parking on ways, did worse (1.292 and
///   1.406 on the thirty, with fleets left without a plan).
///
/// Otherwise robots standing on others' ways add no rule: a robot planned
/// later must leave its start before an earlier one drives through it.
struct Priorities {
    /// `after[j]`: robots that must come after `j` (hard and learnt).
    after: Vec<Vec<usize>>,
    /// `soft_after[j]`: robots that should come after `j`.
    soft_after: Vec<Vec<usize>>,
    /// Times a robot failed with no blocker to blame.
    bumps: Vec<u32>,
    /// Independent times, as order keys.
    time: Vec<i64>,
    /// Robots whose independent arrival is near the makespan bound.
    critical: Vec<bool>,
}

impl Priorities {
    /// The rules from every robot's lone plan (`cells`: the grid's cells).
    fn new(alone: &[Alone], cells: usize) -> Self {
        let n = alone.len();
        // Who parks, or starts, on each robot's ways: one pass over each
        // way against an index of the parkings and starts, instead of a
        // binary search per pair of robots and cell.
        let parks = Parked::new(cells, alone.iter().enumerate().map(|(i, a)| (robot_id(i), a.park.as_slice())));
        let starts = Parked::new(cells, alone.iter().enumerate().map(|(i, a)| (robot_id(i), a.start.as_slice())));
        let on = |index: &Parked, way: &[u32]| {
            let mut v = Vec::new();
            index.on_cells(way, &mut v);
            v
        };
        let parked_on_enter: Vec<Vec<u32>> = alone.iter().map(|b| on(&parks, &b.enter)).collect();
        let parked_on_route: Vec<Vec<u32>> = alone.iter().map(|b| on(&parks, &b.route)).collect();
        let starting_on_route: Vec<Vec<u32>> = alone.iter().map(|a| on(&starts, &a.route)).collect();
        let starting_on_exit: Vec<Vec<u32>> = alone.iter().map(|a| on(&starts, &a.exit)).collect();
        let (mut after, mut soft_after) = (vec![Vec::new(); n], vec![Vec::new(); n]);
        let mut pinned = vec![false; n];
        for i in 0..n {
            let id = robot_id(i);
            // i's way passes j's start beyond i's own start aisle.
            let passes = |j: usize| starting_on_route[i].contains(&robot_id(j)) && !starting_on_exit[i].contains(&robot_id(j));
            for j in (0..n).filter(|&j| j != i) {
                // i parks on the stretch into j's goal, or on j's way while
                // standing ahead of j in j's start aisle: hard (the second
                // also makes both critical); on j's way otherwise, or i
                // passes j's start: soft.
                let on_way = parked_on_route[j].contains(&id);
                if parked_on_enter[j].contains(&id) {
                    after[j].push(i);
                } else if on_way && starting_on_exit[j].contains(&id) {
                    after[j].push(i);
                    (pinned[i], pinned[j]) = (true, true);
                } else if on_way || passes(j) {
                    soft_after[j].push(i);
                }
            }
        }
        let times: Vec<f64> = alone.iter().map(|a| a.plan.total_time_s).collect();
        let arrivals: Vec<f64> = alone.iter().map(|a| a.found.arrival()).collect();
        let mut rules = Self::with_rules(after, soft_after, &times, &arrivals);
        for (c, p) in rules.critical.iter_mut().zip(pinned) {
            *c |= p;
        }
        rules
    }

    /// From the rules (`after[j]`, `soft_after[j]`: the robots that must,
    /// or should, come after `j`) and every robot's independent time and
    /// arrival.
    fn with_rules(after: Vec<Vec<usize>>, soft_after: Vec<Vec<usize>>, times: &[f64], arrivals: &[f64]) -> Self {
        let bound = arrivals.iter().copied().fold(0.0, f64::max);
        Self {
            after,
            soft_after,
            bumps: vec![0; times.len()],
            time: times.iter().map(|&t| ordered(t)).collect(),
            critical: arrivals.iter().map(|&a| a >= CRITICAL_SHARE * bound).collect(),
        }
    }

    /// Robot `j` found no plan in `order`: it goes before the robots
    /// planned ahead of it that park on its way.
    fn learn(&mut self, j: usize, order: &[usize], found: &[Option<Found>], alone: &[Alone]) {
        let mut blamed = false;
        for &i in order.iter().take_while(|&&i| i != j) {
            if found[i].as_ref().is_some_and(|f| touches(f.parked_cells(), &alone[j].route)) && !self.after[j].contains(&i) {
                self.after[j].push(i);
                blamed = true;
            }
        }
        if !blamed {
            self.bumps[j] += 1;
        }
    }

    /// Kahn's order on the hard and learnt rules. Among robots free to go,
    /// critical robots first, then the fewest soft rules broken, then the
    /// most often bumped, then the longer independent time; a cycle is
    /// broken at the robot with the fewest rules left against it.
    fn order(&self) -> Vec<usize> {
        let n = self.after.len();
        let mut indeg = vec![0usize; n];
        let mut soft = vec![0usize; n];
        for v in &self.after {
            for &i in v {
                indeg[i] += 1;
            }
        }
        for v in &self.soft_after {
            for &i in v {
                soft[i] += 1;
            }
        }
        let key = |i: usize, indeg: &[usize], soft: &[usize]| (indeg[i], !self.critical[i], soft[i], std::cmp::Reverse(self.bumps[i]), std::cmp::Reverse(self.time[i]), i);
        let mut done = vec![false; n];
        let mut order = Vec::with_capacity(n);
        while order.len() < n {
            let Some(i) = (0..n).filter(|&i| !done[i]).min_by_key(|&i| key(i, &indeg, &soft)) else { break };
            done[i] = true;
            order.push(i);
            for &k in &self.after[i] {
                indeg[k] = indeg[k].saturating_sub(1);
            }
            for &k in &self.soft_after[i] {
                soft[k] = soft[k].saturating_sub(1);
            }
        }
        order
    }
}

/// A total order key for finite times.
fn ordered(t: f64) -> i64 {
    #[expect(clippy::cast_possible_truncation, reason = "times are bounded by the horizon")]
    let k = (t * 1000.0) as i64;
    k
}

fn summarise(plans: Vec<RobotPlan>, req: &FleetRequest, attempts: u32, order: Vec<String>) -> FleetPlan {
    let makespan_s = plans.iter().map(|p| p.arrival_s).fold(0.0, f64::max);
    let sum_of_times_s = plans.iter().map(|p| p.total_time_s).sum();
    let total_wait_s = plans.iter().map(|p| p.wait_s).sum();
    let lower_bound_makespan_s = plans.iter().zip(&req.robots).map(|(p, r)| r.earliest_start_s + p.independent_s).fold(0.0, f64::max);
    let lower_bound_sum_s = plans.iter().map(|p| p.independent_s).sum();
    FleetPlan { plans, makespan_s, sum_of_times_s, total_wait_s, lower_bound_makespan_s, lower_bound_sum_s, attempts, order, first_makespan_s: makespan_s, improve_rounds: 0 }
}

#[cfg(test)]
mod tests;
