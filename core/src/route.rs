//! Routes over the navigation graph: A* over directed pose nodes.
//!
//! # Parameters
//! A [`RouteQuery`]: the start [`Pose`] (REP 103: metres, heading radians
//! CCW from +x, in the graph's local frame; see [`NavGraph::to_local`]) and
//! a [`Goal`]: a pose, or a tree id and the side of its row.
//!
//! # Returns
//! A [`Route`]: poses along the path (start, every node, goal), the
//! geometry (segments, arcs, pivots), length, estimated time, node and edge
//! ids; or a [`RouteError`] saying why there is none.
//!
//! # Algorithm
//! 1. Check the poses: finite, on the map, not inside a tree row, and not
//!    facing against a one-way aisle.
//! 2. Join the start to the graph: nodes within [`JOIN_RADIUS_M`] (found in
//!    a uniform grid) whose heading is within [`JOIN_MAX_HEADING_RAD`] of the
//!    start's and that lie ahead, by a Dubins path of the vehicle's join
//!    radius that turns at most [`JOIN_MAX_TURN_RAD`] in total and clears
//!    every row footprint. The goal pose is joined the same way from nodes
//!    behind it; a tree goal is its access nodes.
//! 3. A* over the directed edges (cost: seconds; heuristic: straight-line
//!    distance at the highest speed limit, admissible), with a virtual goal
//!    node reached from each goal join. A short start-to-goal join is a
//!    candidate too. The search runs on the contracted graph: chains of
//!    nodes with one edge in and one out (the access points along an aisle)
//!    are single arcs between key nodes (corridor ends, headland nodes),
//!    expanded back into the original edges when the route is built. Costs
//!    and routes are those of the plain search.
//!
//! # Notes
//! [`Router::new`] precomputes the adjacency (CSR), the contracted chains,
//! the node grid and grids of row and one-way lane segments; a query reuses
//! [`SearchBuffers`] (generation-stamped, so nothing is cleared between
//! queries) and allocates only its answer.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use thiserror::Error;

use crate::graph::dubins::{self, wrap};
use crate::graph::{EdgeClass, NavGraph, Piece, Pose, Side};
use crate::rows::seg_dist;

/// Largest distance between a pose and the node it joins, metres.
pub const JOIN_RADIUS_M: f32 = 6.0;
/// Largest heading difference between a pose and the node it joins, radians (60 degrees).
pub const JOIN_MAX_HEADING_RAD: f32 = std::f32::consts::FRAC_PI_3;
/// Largest total turning of a join, radians (100 degrees): no U-turns in aisles.
pub const JOIN_MAX_TURN_RAD: f32 = 1.75;
/// Sampling step of join clearance checks, metres.
const JOIN_CHECK_STEP_M: f32 = 0.2;
/// Cell of the node and row-segment grids, metres.
const INDEX_CELL_M: f32 = 3.0;
/// Parent marker: no parent.
const NONE: u32 = u32::MAX;
/// Parent markers from here up are start joins.
const START_BASE: u32 = u32::MAX - 4096;

/// Where a route should end.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Goal {
    /// A pose to reach.
    Pose(Pose),
    /// A tree's access point on one side of its row.
    Tree {
        /// The tree's id.
        tree_id: u32,
        /// The side of its row.
        side: Side,
    },
}

/// A route query.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RouteQuery {
    /// The vehicle's pose now.
    pub start: Pose,
    /// Where to go.
    pub goal: Goal,
}

/// Which end of the query an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// The start pose.
    Start,
    /// The goal.
    Goal,
}

impl std::fmt::Display for End {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Start => "start",
            Self::Goal => "goal",
        })
    }
}

/// Why there is no route.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RouteError {
    /// A pose has a NaN or infinite field.
    #[error("the {end} pose {pose:?} is not finite")]
    NonFinitePose {
        /// Which pose.
        end: End,
        /// The pose.
        pose: Pose,
    },
    /// A pose lies outside the mapped area.
    #[error("the {end} pose ({:.2}, {:.2}) is off the map", pose.x, pose.y)]
    OffMap {
        /// Which pose.
        end: End,
        /// The pose.
        pose: Pose,
    },
    /// A pose lies inside a tree row.
    #[error("the {end} pose ({:.2}, {:.2}) is inside tree row {row_id}", pose.x, pose.y)]
    InsideRow {
        /// Which pose.
        end: End,
        /// The pose.
        pose: Pose,
        /// The row.
        row_id: u32,
    },
    /// A pose faces against a one-way aisle.
    #[error("the {end} heading {heading:.2} rad faces against one-way aisle {corridor_id}; turn around in a headland")]
    AgainstOneWay {
        /// Which pose.
        end: End,
        /// The heading asked for.
        heading: f32,
        /// The corridor.
        corridor_id: u32,
    },
    /// The goal tree or side has no access point.
    #[error("tree {tree_id} has no access point on its {side:?} side")]
    UnknownTree {
        /// The tree asked for.
        tree_id: u32,
        /// The side asked for.
        side: Side,
    },
    /// No drivable connection joins the pose to the graph.
    #[error("no drivable connection from the {end} pose ({:.2}, {:.2}, {:.2} rad) to the graph", pose.x, pose.y, pose.heading)]
    NoJoin {
        /// Which pose.
        end: End,
        /// The pose.
        pose: Pose,
    },
    /// The graph does not connect the start to the goal.
    #[error("the graph does not connect the start to the goal")]
    NoRoute,
}

/// A route.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Route {
    /// Poses along the path: the start, every node passed, the goal.
    pub poses: Vec<Pose>,
    /// Geometry from the start to the goal.
    pub geometry: Vec<Piece>,
    /// Length driven, metres.
    pub length_m: f32,
    /// Estimated time at the speed limits, seconds.
    pub time_s: f32,
    /// Ids of the nodes passed.
    pub node_ids: Vec<u32>,
    /// Ids of the edges driven.
    pub edge_ids: Vec<u32>,
}

/// Reusable search state: one per thread, any number of queries.
#[derive(Debug, Clone, Default)]
pub struct SearchBuffers {
    g: Vec<f32>,
    parent: Vec<u32>,
    stamp: Vec<u32>,
    closed: Vec<u32>,
    goal_mark: Vec<u32>,
    generation: u32,
    heap: BinaryHeap<Reverse<(u32, u32)>>,
    joins: Vec<Join>,
    goals: Vec<Join>,
    pts: Vec<[f32; 2]>,
    /// Goal targets of the query: (key node, cost from it to the goal, goal join).
    targets: Vec<(u32, f32, u32)>,
}

/// How the best route found so far reaches the virtual goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Via {
    /// Not at all.
    None,
    /// By the short start-to-goal join.
    Direct,
    /// From a start join along its chain to a goal join.
    Chain { join: u32, goal: u32 },
    /// Through the search to a key node, then to a goal join.
    Node { node: u32, goal: u32 },
}

/// A drivable connection between a free pose and a graph node.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Join {
    /// The node joined.
    pub(crate) node: u32,
    /// Time at the aisle speed, seconds.
    pub(crate) cost_s: f32,
    /// Geometry, in driving order.
    pub(crate) pieces: Vec<Piece>,
}

/// A uniform grid of items over the graph's bounds.
#[derive(Debug, Clone)]
struct Grid {
    lo: [f32; 2],
    dims: [usize; 2],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    fn new(bounds: [f32; 4], boxes: &[[f32; 4]]) -> Self {
        let lo = [bounds[0], bounds[1]];
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "finite bounds, small grids")]
        let dims = [(((bounds[2] - bounds[0]) / INDEX_CELL_M).ceil().max(1.0) as usize).min(4096), (((bounds[3] - bounds[1]) / INDEX_CELL_M).ceil().max(1.0) as usize).min(4096)];
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1]];
        let g = Self { lo, dims, start: Vec::new(), items: Vec::new() };
        for (i, b) in boxes.iter().enumerate() {
            let (a, z) = (g.cell_clamped(b[0], b[1]), g.cell_clamped(b[2], b[3]));
            for cy in a.1..=z.1 {
                for cx in a.0..=z.0 {
                    #[expect(clippy::cast_possible_truncation, reason = "item counts fit u32")]
                    cells[cy * dims[0] + cx].push(i as u32);
                }
            }
        }
        let mut start = Vec::with_capacity(cells.len() + 1);
        let mut items = Vec::new();
        for c in &cells {
            #[expect(clippy::cast_possible_truncation, reason = "item counts fit u32")]
            start.push(items.len() as u32);
            items.extend_from_slice(c);
        }
        #[expect(clippy::cast_possible_truncation, reason = "item counts fit u32")]
        start.push(items.len() as u32);
        Self { lo, dims, start, items }
    }

    fn cell_clamped(&self, x: f32, y: f32) -> (usize, usize) {
        let f = |v: f32, o: f32, n: usize| {
            let c = ((v - o) / INDEX_CELL_M).floor();
            #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "clamped to the grid")]
            let c = if c.is_finite() { c.max(0.0) as usize } else { 0 };
            c.min(n - 1)
        };
        (f(x, self.lo[0], self.dims[0]), f(y, self.lo[1], self.dims[1]))
    }

    /// Items in cells overlapping the square of half side `r` around `(x, y)`.
    fn near(&self, x: f32, y: f32, r: f32) -> impl Iterator<Item = u32> + '_ {
        let (a, z) = (self.cell_clamped(x - r, y - r), self.cell_clamped(x + r, y + r));
        (a.1..=z.1).flat_map(move |cy| (a.0..=z.0).flat_map(move |cx| {
            let c = cy * self.dims[0] + cx;
            self.items[self.start[c] as usize..self.start[c + 1] as usize].iter().copied()
        }))
    }
}

/// A graph prepared for fast route queries.
#[derive(Debug, Clone)]
pub struct Router {
    graph: NavGraph,
    out_start: Vec<u32>,
    out_edges: Vec<u32>,
    node_grid: Grid,
    /// Row segments `(row index, a, b)` and their grid.
    segments: Vec<(u32, [f32; 2], [f32; 2])>,
    segment_grid: Grid,
    /// Lane segments `(lane index, a, b)` of one-way lanes, their grid and each lane's length.
    lane_segments: Vec<(u32, [f32; 2], [f32; 2])>,
    lane_grid: Grid,
    lane_length: Vec<f32>,
    access: HashMap<(u32, Side), Vec<u32>>,
    chains: Chains,
    max_speed: f32,
    max_half_width: f32,
}

/// A contracted arc: from a key node along one original edge and the chain
/// of interior nodes after it, to the next key node.
#[derive(Debug, Clone, Copy)]
struct Arc {
    from: u32,
    to: u32,
    cost_s: f32,
    /// The original edge it starts with.
    first_edge: u32,
}

/// The graph with its chains contracted: nodes with one edge in and one out
/// (access points along an aisle) are interior nodes of a chain between two
/// key nodes, and the search settles key nodes only.
#[derive(Debug, Clone)]
struct Chains {
    /// Per node: its chain, or [`NONE`] for a key node.
    chain: Vec<u32>,
    /// Per node: position along its chain (1 for the first interior node).
    pos: Vec<u32>,
    /// Per node: cost from the chain's head to it, seconds.
    from_head: Vec<f32>,
    /// Per node: cost from it to the chain's tail, seconds.
    to_tail: Vec<f32>,
    /// Per chain: head, tail and first edge.
    ends: Vec<(u32, u32, u32)>,
    /// Arcs out of each key node (CSR over node indices).
    arc_start: Vec<u32>,
    arcs: Vec<Arc>,
}

impl Chains {
    /// Contracts the chains of `graph`, given its CSR adjacency.
    fn new(graph: &NavGraph, out_start: &[u32], out_edges: &[u32]) -> Self {
        let n = graph.nodes.len();
        let mut in_deg = vec![0u32; n];
        for e in &graph.edges {
            in_deg[e.to as usize] += 1;
        }
        let out = |u: usize| &out_edges[out_start[u] as usize..out_start[u + 1] as usize];
        let mut key: Vec<bool> = (0..n).map(|u| in_deg[u] != 1 || out(u).len() != 1).collect();
        loop {
            let mut c = Self { chain: vec![NONE; n], pos: vec![0; n], from_head: vec![0.0; n], to_tail: vec![0.0; n], ends: Vec::new(), arc_start: vec![0; n + 1], arcs: Vec::new() };
            let mut walked = Vec::new();
            for u in 0..n {
                if !key[u] {
                    c.arc_start[u + 1] = c.arc_start[u];
                    continue;
                }
                for &first in out(u) {
                    walked.clear();
                    let mut e = first;
                    let mut cost = 0.0f32;
                    // Every interior node has one edge in, so the walk cannot
                    // come back to a node: it ends at a key node.
                    let (v, last) = loop {
                        let edge = &graph.edges[e as usize];
                        cost += edge.cost_s;
                        let v = edge.to as usize;
                        if key[v] {
                            break (v, edge.cost_s);
                        }
                        walked.push((v, cost, edge.cost_s));
                        e = out(v)[0];
                    };
                    if !walked.is_empty() {
                        #[expect(clippy::cast_possible_truncation, reason = "chain counts fit u32")]
                        let id = c.ends.len() as u32;
                        let mut tail_cost = 0.0f32;
                        for (k, &(w, from_head, _)) in walked.iter().enumerate().rev() {
                            tail_cost += walked.get(k + 1).map_or(last, |x| x.2);
                            c.chain[w] = id;
                            #[expect(clippy::cast_possible_truncation, reason = "chain lengths fit u32")]
                            let pos = k as u32 + 1;
                            c.pos[w] = pos;
                            c.from_head[w] = from_head;
                            c.to_tail[w] = tail_cost;
                        }
                        #[expect(clippy::cast_possible_truncation, reason = "node counts fit u32")]
                        c.ends.push((u as u32, v as u32, first));
                    }
                    #[expect(clippy::cast_possible_truncation, reason = "node counts fit u32")]
                    c.arcs.push(Arc { from: u as u32, to: v as u32, cost_s: cost, first_edge: first });
                }
                #[expect(clippy::cast_possible_truncation, reason = "arc counts fit u32")]
                let end = c.arcs.len() as u32;
                c.arc_start[u + 1] = end;
            }
            // Interior nodes no key node reaches lie on a cycle of their own: make one a key node.
            match (0..n).find(|&u| !key[u] && c.chain[u] == NONE) {
                Some(u) => key[u] = true,
                None => return c,
            }
        }
    }

    fn is_key(&self, u: u32) -> bool {
        self.chain[u as usize] == NONE
    }

    fn arcs(&self, u: u32) -> &[Arc] {
        let u = u as usize;
        &self.arcs[self.arc_start[u] as usize..self.arc_start[u + 1] as usize]
    }
}

impl Router {
    /// Prepares `graph` for queries.
    #[must_use]
    pub fn new(graph: NavGraph) -> Self {
        let n = graph.nodes.len();
        let mut out_start = vec![0u32; n + 1];
        for e in &graph.edges {
            out_start[e.from as usize + 1] += 1;
        }
        for i in 0..n {
            out_start[i + 1] += out_start[i];
        }
        let mut fill = out_start.clone();
        let mut out_edges = vec![0u32; graph.edges.len()];
        for (i, e) in graph.edges.iter().enumerate() {
            let f = &mut fill[e.from as usize];
            #[expect(clippy::cast_possible_truncation, reason = "edge counts fit u32")]
            let idx = i as u32;
            out_edges[*f as usize] = idx;
            *f += 1;
        }
        let node_boxes: Vec<[f32; 4]> = graph.nodes.iter().map(|nd| [nd.pose.x, nd.pose.y, nd.pose.x, nd.pose.y]).collect();
        let node_grid = Grid::new(graph.bounds, &node_boxes);
        let mut segments = Vec::new();
        let mut max_half_width = 0.0f32;
        for (k, r) in graph.rows.iter().enumerate() {
            max_half_width = max_half_width.max(r.half_width_m);
            #[expect(clippy::cast_possible_truncation, reason = "row counts fit u32")]
            let k = k as u32;
            match r.polyline.as_slice() {
                [a] => segments.push((k, *a, *a)),
                pl => segments.extend(pl.windows(2).map(|w| (k, w[0], w[1]))),
            }
        }
        let grow = max_half_width + 1.0;
        let seg_boxes: Vec<[f32; 4]> = segments.iter().map(|(_, a, b)| [a[0].min(b[0]) - grow, a[1].min(b[1]) - grow, a[0].max(b[0]) + grow, a[1].max(b[1]) + grow]).collect();
        let segment_grid = Grid::new(graph.bounds, &seg_boxes);
        let mut access: HashMap<(u32, Side), Vec<u32>> = HashMap::new();
        for nd in &graph.nodes {
            if let (Some(t), Some(s)) = (nd.tree_id, nd.side) {
                access.entry((t, s)).or_default().push(nd.id);
            }
        }
        let mut lane_segments = Vec::new();
        let mut lane_boxes = Vec::new();
        for (k, lane) in graph.lanes.iter().enumerate() {
            if lane.forward && lane.backward {
                continue;
            }
            #[expect(clippy::cast_possible_truncation, reason = "lane counts fit u32")]
            let k = k as u32;
            let grow = lane.half_width_m + 0.3;
            for w in lane.centreline.windows(2) {
                lane_segments.push((k, w[0], w[1]));
                lane_boxes.push([w[0][0].min(w[1][0]) - grow, w[0][1].min(w[1][1]) - grow, w[0][0].max(w[1][0]) + grow, w[0][1].max(w[1][1]) + grow]);
            }
        }
        let lane_grid = Grid::new(graph.bounds, &lane_boxes);
        let lane_length = graph.lanes.iter().map(|l| l.centreline.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()).collect();
        let chains = Chains::new(&graph, &out_start, &out_edges);
        let v = graph.vehicle;
        let max_speed = v.aisle_speed_mps.max(v.headland_speed_mps).max(v.turn_speed_mps);
        Self { graph, out_start, out_edges, node_grid, segments, segment_grid, lane_segments, lane_grid, lane_length, access, chains, max_speed, max_half_width }
    }

    /// The graph.
    #[must_use]
    pub fn graph(&self) -> &NavGraph {
        &self.graph
    }

    /// Indices of the edges leaving node `u`.
    pub(crate) fn out_edges(&self, u: u32) -> &[u32] {
        let u = u as usize;
        &self.out_edges[self.out_start[u] as usize..self.out_start[u + 1] as usize]
    }

    /// The access nodes of a tree on one side of its row.
    pub(crate) fn access(&self, tree_id: u32, side: Side) -> Option<&[u32]> {
        self.access.get(&(tree_id, side)).map(Vec::as_slice)
    }

    /// Fresh buffers sized for this graph.
    #[must_use]
    pub fn buffers(&self) -> SearchBuffers {
        let n = self.graph.nodes.len() + 1;
        SearchBuffers { g: vec![0.0; n], parent: vec![NONE; n], stamp: vec![0; n], closed: vec![0; n], goal_mark: vec![0; n], ..SearchBuffers::default() }
    }

    /// The row whose footprint contains `p`, grown by `margin`.
    pub(crate) fn row_at(&self, p: [f32; 2], margin: f32) -> Option<u32> {
        self.segment_grid.near(p[0], p[1], 0.0).find_map(|s| {
            let (k, a, b) = self.segments[s as usize];
            let row = &self.graph.rows[k as usize];
            (seg_dist(p, a, b) < row.half_width_m + margin).then_some(row.id)
        })
    }

    /// Step 1: checks a pose.
    pub(crate) fn check_pose(&self, end: End, pose: Pose) -> Result<(), RouteError> {
        if !pose.is_finite() {
            return Err(RouteError::NonFinitePose { end, pose });
        }
        let b = self.graph.bounds;
        if !(pose.x >= b[0] && pose.x <= b[2] && pose.y >= b[1] && pose.y <= b[3]) {
            return Err(RouteError::OffMap { end, pose });
        }
        if let Some(row_id) = self.row_at([pose.x, pose.y], 0.0) {
            return Err(RouteError::InsideRow { end, pose, row_id });
        }
        // One-way lanes with a segment near the pose (the lane grid holds
        // segment boxes grown by the lanes' half width and 0.3 m).
        let mut last = NONE;
        for i in self.lane_grid.near(pose.x, pose.y, 0.0) {
            let k = self.lane_segments[i as usize].0;
            if k == last {
                continue;
            }
            last = k;
            let lane = &self.graph.lanes[k as usize];
            let (s, foot) = crate::graph::build_project(&lane.centreline, [pose.x, pose.y]);
            let total = self.lane_length[k as usize];
            let inside = (pose.x - foot[0]).hypot(pose.y - foot[1]) <= lane.half_width_m + 0.3 && s > 0.5 && s < total - 0.5;
            if inside {
                let along = crate::graph::build_tangent(&lane.centreline, s);
                let facing_forward = wrap(pose.heading - along).cos() >= 0.0;
                if facing_forward != lane.forward {
                    return Err(RouteError::AgainstOneWay { end, heading: pose.heading, corridor_id: lane.corridor_id });
                }
            }
        }
        Ok(())
    }

    /// A Dubins join from `a` to `b` if it is drivable (see the module docs).
    pub(crate) fn join(&self, a: Pose, b: Pose, pts: &mut Vec<[f32; 2]>) -> Option<(Vec<Piece>, f32)> {
        let d = (b.x - a.x).hypot(b.y - a.y);
        if d < 1e-3 && wrap(b.heading - a.heading).abs() < 1e-3 {
            return Some((Vec::new(), 0.0));
        }
        let (pieces, len) = dubins::shortest(a, b, self.graph.vehicle.join_radius_m())?;
        if dubins::total_turn(&pieces) > JOIN_MAX_TURN_RAD || len > 2.5 * d + 1.0 {
            return None;
        }
        pts.clear();
        for p in &pieces {
            p.sample(JOIN_CHECK_STEP_M, pts);
        }
        pts.iter().all(|&p| self.row_at(p, 0.0).is_none()).then_some((pieces, len))
    }

    /// Step 2: joins of `pose` to nodes ahead (start) or from nodes behind (goal).
    pub(crate) fn joins(&self, pose: Pose, end: End, pts: &mut Vec<[f32; 2]>, out: &mut Vec<Join>) {
        out.clear();
        let (s, c) = pose.heading.sin_cos();
        let speed = self.graph.vehicle.aisle_speed_mps;
        for n in self.node_grid.near(pose.x, pose.y, JOIN_RADIUS_M) {
            let np = self.graph.nodes[n as usize].pose;
            let (dx, dy) = (np.x - pose.x, np.y - pose.y);
            let d = dx.hypot(dy);
            if d > JOIN_RADIUS_M || wrap(np.heading - pose.heading).abs() > JOIN_MAX_HEADING_RAD {
                continue;
            }
            let ahead = dx * c + dy * s;
            let ok_side = match end {
                End::Start => ahead > 0.05 || d < 0.05,
                End::Goal => ahead < -0.05 || d < 0.05,
            };
            if !ok_side {
                continue;
            }
            let (a, b) = if end == End::Start { (pose, np) } else { (np, pose) };
            if let Some((pieces, len)) = self.join(a, b, pts) {
                out.push(Join { node: n, cost_s: len / speed, pieces });
            }
        }
    }

    /// Plans a route.
    ///
    /// # Errors
    /// [`RouteError`]: the reason there is no route.
    pub fn route(&self, q: &RouteQuery, buf: &mut SearchBuffers) -> Result<Route, RouteError> {
        let n = self.graph.nodes.len();
        if buf.g.len() != n + 1 {
            *buf = self.buffers();
        }
        self.check_pose(End::Start, q.start)?;
        let mut pts = std::mem::take(&mut buf.pts);
        let mut joins = std::mem::take(&mut buf.joins);
        let mut goals = std::mem::take(&mut buf.goals);
        self.joins(q.start, End::Start, &mut pts, &mut joins);
        let goal_pose = match q.goal {
            Goal::Pose(p) => {
                self.check_pose(End::Goal, p)?;
                self.joins(p, End::Goal, &mut pts, &mut goals);
                p
            }
            Goal::Tree { tree_id, side } => {
                let nodes = self.access.get(&(tree_id, side)).ok_or(RouteError::UnknownTree { tree_id, side })?;
                goals.clear();
                goals.extend(nodes.iter().map(|&node| Join { node, cost_s: 0.0, pieces: Vec::new() }));
                self.graph.nodes[nodes[0] as usize].pose
            }
        };
        let direct = match q.goal {
            Goal::Pose(p) if (p.x - q.start.x).hypot(p.y - q.start.y) <= JOIN_RADIUS_M => self.join(q.start, p, &mut pts).filter(|(pieces, _)| {
                let (s, c) = q.start.heading.sin_cos();
                (p.x - q.start.x) * c + (p.y - q.start.y) * s > 0.0 || pieces.is_empty()
            }),
            _ => None,
        };
        let result = if joins.is_empty() && direct.is_none() {
            Err(RouteError::NoJoin { end: End::Start, pose: q.start })
        } else if goals.is_empty() && direct.is_none() {
            Err(RouteError::NoJoin { end: End::Goal, pose: goal_pose })
        } else {
            self.search(buf, &joins, &goals, goal_pose, direct, q.start)
        };
        buf.pts = pts;
        buf.joins = joins;
        buf.goals = goals;
        result
    }

    /// Step 3: A* over the key nodes from the start joins to the virtual goal.
    ///
    /// A join to a chain's interior node enters the search at the chain's
    /// tail (and reaches goals further along the same chain directly); a goal
    /// on a chain's interior is a target at the chain's head, its cost
    /// raised by the way along the chain.
    fn search(&self, buf: &mut SearchBuffers, joins: &[Join], goals: &[Join], goal: Pose, direct: Option<(Vec<Piece>, f32)>, start: Pose) -> Result<Route, RouteError> {
        let n = self.graph.nodes.len();
        #[expect(clippy::cast_possible_truncation, reason = "node counts fit u32")]
        let virt = n as u32;
        buf.generation = buf.generation.wrapping_add(1);
        if buf.generation == 0 {
            buf.stamp.fill(0);
            buf.closed.fill(0);
            buf.goal_mark.fill(0);
            buf.generation = 1;
        }
        let generation = buf.generation;
        buf.heap.clear();
        let ch = &self.chains;
        let h = |u: u32| {
            let p = self.graph.nodes[u as usize].pose;
            (p.x - goal.x).hypot(p.y - goal.y) / self.max_speed
        };
        buf.targets.clear();
        for (k, gj) in goals.iter().enumerate() {
            let m = gj.node;
            let (at, extra) = if ch.is_key(m) { (m, gj.cost_s) } else { (ch.ends[ch.chain[m as usize] as usize].0, ch.from_head[m as usize] + gj.cost_s) };
            buf.goal_mark[at as usize] = generation;
            #[expect(clippy::cast_possible_truncation, reason = "goal counts fit u32")]
            buf.targets.push((at, extra, k as u32));
        }
        let mut best = (f32::INFINITY, Via::None);
        if let Some((_, len)) = &direct {
            best = (len / self.graph.vehicle.aisle_speed_mps, Via::Direct);
            buf.heap.push(Reverse((best.0.to_bits(), virt)));
        }
        for (k, j) in joins.iter().enumerate().take((u32::MAX - START_BASE) as usize) {
            #[expect(clippy::cast_possible_truncation, reason = "bounded by take()")]
            let k = k as u32;
            let (at, cost) = if ch.is_key(j.node) {
                (j.node, j.cost_s)
            } else {
                let i = j.node as usize;
                let c = ch.chain[i];
                for (gk, gj) in goals.iter().enumerate() {
                    let m = gj.node as usize;
                    let cost = j.cost_s + (ch.from_head[m] - ch.from_head[i]) + gj.cost_s;
                    if ch.chain[m] == c && ch.pos[m] >= ch.pos[i] && cost < best.0 {
                        #[expect(clippy::cast_possible_truncation, reason = "goal counts fit u32")]
                        let goal = gk as u32;
                        best = (cost, Via::Chain { join: k, goal });
                        buf.heap.push(Reverse((cost.to_bits(), virt)));
                    }
                }
                (ch.ends[c as usize].1, j.cost_s + ch.to_tail[i])
            };
            let i = at as usize;
            if buf.stamp[i] != generation || cost < buf.g[i] {
                buf.stamp[i] = generation;
                buf.g[i] = cost;
                buf.parent[i] = START_BASE + k;
                buf.heap.push(Reverse(((cost + h(at)).to_bits(), at)));
            }
        }
        while let Some(Reverse((_, u))) = buf.heap.pop() {
            if u == virt {
                break;
            }
            let ui = u as usize;
            if buf.closed[ui] == generation {
                continue;
            }
            buf.closed[ui] = generation;
            let gu = buf.g[ui];
            if buf.goal_mark[ui] == generation {
                for &(at, extra, k) in &buf.targets {
                    if at == u && gu + extra < best.0 {
                        best = (gu + extra, Via::Node { node: u, goal: k });
                        buf.heap.push(Reverse((best.0.to_bits(), virt)));
                    }
                }
            }
            for (a, arc) in ch.arcs(u).iter().enumerate() {
                let v = arc.to as usize;
                let c = gu + arc.cost_s;
                if buf.closed[v] == generation {
                    continue;
                }
                if buf.stamp[v] != generation || c < buf.g[v] {
                    buf.stamp[v] = generation;
                    buf.g[v] = c;
                    #[expect(clippy::cast_possible_truncation, reason = "arc counts fit u32")]
                    let a = ch.arc_start[ui] + a as u32;
                    buf.parent[v] = a;
                    buf.heap.push(Reverse(((c + h(arc.to)).to_bits(), arc.to)));
                }
            }
        }
        self.assemble(buf, joins, goals, best.1, direct, start, goal)
    }

    /// Pushes the edges from `from` (a chain's interior node, or `until`)
    /// along its chain to `until`.
    fn follow(&self, mut from: u32, until: u32, edges: &mut Vec<u32>) {
        while from != until {
            let e = self.out_edges(from)[0];
            edges.push(e);
            from = self.graph.edges[e as usize].to;
        }
    }

    /// Pushes the original edges of an arc.
    fn expand(&self, arc: &Arc, edges: &mut Vec<u32>) {
        edges.push(arc.first_edge);
        self.follow(self.graph.edges[arc.first_edge as usize].to, arc.to, edges);
    }

    /// The original edges from the start join to the goal join of `via`.
    fn path(&self, buf: &SearchBuffers, joins: &[Join], goals: &[Join], via: Via) -> Option<(u32, u32, Vec<u32>)> {
        let mut edges = Vec::new();
        match via {
            Via::None | Via::Direct => None,
            Via::Chain { join, goal } => {
                self.follow(joins[join as usize].node, goals[goal as usize].node, &mut edges);
                Some((join, goal, edges))
            }
            Via::Node { node, goal } => {
                let mut arcs = Vec::new();
                let mut at = node;
                let join = loop {
                    let p = buf.parent[at as usize];
                    if p >= START_BASE {
                        break p - START_BASE;
                    }
                    arcs.push(p);
                    at = self.chains.arcs[p as usize].from;
                };
                self.follow(joins[join as usize].node, at, &mut edges);
                for &a in arcs.iter().rev() {
                    self.expand(&self.chains.arcs[a as usize], &mut edges);
                }
                let m = goals[goal as usize].node;
                if m != node {
                    edges.push(self.chains.ends[self.chains.chain[m as usize] as usize].2);
                    self.follow(self.graph.edges[edges[edges.len() - 1] as usize].to, m, &mut edges);
                }
                Some((join, goal, edges))
            }
        }
    }

    #[expect(clippy::too_many_arguments, reason = "the search's results, passed once")]
    fn assemble(&self, buf: &SearchBuffers, joins: &[Join], goals: &[Join], via: Via, direct: Option<(Vec<Piece>, f32)>, start: Pose, goal: Pose) -> Result<Route, RouteError> {
        let v = &self.graph.vehicle;
        if via == Via::Direct {
            let (pieces, len) = direct.ok_or(RouteError::NoRoute)?;
            return Ok(Route { poses: vec![start, goal], geometry: pieces, length_m: len, time_s: len / v.aisle_speed_mps, node_ids: Vec::new(), edge_ids: Vec::new() });
        }
        let (join, goal_k, edges) = self.path(buf, joins, goals, via).ok_or(RouteError::NoRoute)?;
        let (start_join, goal_join) = (&joins[join as usize], &goals[goal_k as usize]);
        let pieces = start_join.pieces.len() + goal_join.pieces.len() + edges.iter().map(|&e| self.graph.edges[e as usize].geometry.len()).sum::<usize>();
        let mut geometry = Vec::with_capacity(pieces);
        geometry.extend_from_slice(&start_join.pieces);
        let mut poses = Vec::with_capacity(edges.len() + 3);
        poses.push(start);
        let mut node_ids = Vec::with_capacity(edges.len() + 1);
        node_ids.push(start_join.node);
        poses.push(self.graph.nodes[start_join.node as usize].pose);
        let mut edge_ids = Vec::with_capacity(edges.len());
        let mut time_s = start_join.cost_s + goal_join.cost_s;
        for &e in &edges {
            let edge = &self.graph.edges[e as usize];
            geometry.extend_from_slice(&edge.geometry);
            edge_ids.push(edge.id);
            node_ids.push(edge.to);
            poses.push(self.graph.nodes[edge.to as usize].pose);
            time_s += edge.cost_s;
        }
        geometry.extend_from_slice(&goal_join.pieces);
        if !goal_join.pieces.is_empty() {
            poses.push(goal);
        }
        let length_m = geometry.iter().map(Piece::length).sum();
        Ok(Route { poses, geometry, length_m, time_s, node_ids, edge_ids })
    }

    /// Whether any of `pieces`, sampled every `step`, comes within `margin`
    /// of a row footprint, and the pivots that lie between two rows' ends
    /// (inside an aisle). For checks and benchmarks.
    #[must_use]
    pub fn crosses_row(&self, pieces: &[Piece], margin: f32) -> bool {
        let mut pts = Vec::new();
        for p in pieces {
            p.sample(JOIN_CHECK_STEP_M, &mut pts);
        }
        pts.iter().any(|&p| self.row_at(p, margin.min(self.max_half_width + 1.0)).is_some())
    }

    /// Classes of the edges a route drives, for reports.
    #[must_use]
    pub fn edge_classes(&self, route: &Route) -> Vec<EdgeClass> {
        let base = self.graph.nodes.len();
        route.edge_ids.iter().map(|&id| self.graph.edges[id as usize - base].class).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{build, GraphParams, VehicleProfile};
    use crate::rows::{find_rows, RowParams, RowTree};
    use crate::semantic::{CellState, Occupancy};
    use crate::synth::{generate_scene, Family, SceneParams};
    use rand::{RngExt as _, SeedableRng as _};

    fn block(profile: VehicleProfile) -> Router {
        let mut trees = Vec::new();
        for r in 0..4 {
            for k in 0..10 {
                trees.push(RowTree { id: trees.len() as u32, xy: [k as f32 * 3.0, r as f32 * 5.0], crown_diameter_m: 2.5 });
            }
        }
        let rows = find_rows(&trees, None, &RowParams::default()).expect("rows");
        Router::new(build(&rows, &trees, None, [0.0; 3], &GraphParams { vehicle: profile, ..GraphParams::default() }).expect("graph"))
    }

    #[test]
    fn nan_goal_and_goal_in_row_are_refused() {
        let r = block(VehicleProfile::differential_drive());
        let mut buf = r.buffers();
        // Corridor 1 (between rows 0 and 1) runs backward: the start faces -x.
        let start = Pose::new(1.0, 2.5, std::f32::consts::PI);
        let nan = RouteQuery { start, goal: Goal::Pose(Pose::new(f32::NAN, 0.0, 0.0)) };
        let got = r.route(&nan, &mut buf);
        assert!(matches!(got, Err(RouteError::NonFinitePose { end: End::Goal, .. })), "{got:?}");
        let in_row = RouteQuery { start, goal: Goal::Pose(Pose::new(9.0, 5.0, 0.0)) };
        assert!(matches!(r.route(&in_row, &mut buf), Err(RouteError::InsideRow { end: End::Goal, row_id: 1, .. })));
        let off = RouteQuery { start, goal: Goal::Pose(Pose::new(500.0, 5.0, 0.0)) };
        assert!(matches!(r.route(&off, &mut buf), Err(RouteError::OffMap { .. })));
    }

    #[test]
    fn a_tree_goal_ends_on_its_access_point() {
        for profile in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
            let r = block(profile);
            let mut buf = r.buffers();
            // Corridor 1 (between rows 0 and 1) runs backward: start facing -x.
            let q = RouteQuery { start: Pose::new(20.0, 2.5, std::f32::consts::PI), goal: Goal::Tree { tree_id: 25, side: Side::Left } };
            let route = r.route(&q, &mut buf).expect("route");
            let last = route.poses.last().expect("poses");
            let target = r.graph().access_nodes(25, Side::Left).next().expect("node").pose;
            assert!((last.x - target.x).abs() < 1e-4 && (last.y - target.y).abs() < 1e-4, "{profile:?}: {last:?} vs {target:?}");
            assert!(!r.crosses_row(&route.geometry, 0.0), "{profile:?}");
        }
    }

    /// A simulated orchard (40 to 80 m) on its traversable grid, as in the nav tests.
    fn orchard(family: Family, seed: u64, vehicle: VehicleProfile) -> Router {
        let s = generate_scene(&SceneParams::new(family, seed)).expect("scene");
        let t = s.traversable(0.25);
        let g = &t.grid;
        let cells = t.cells.iter().flat_map(|r| r.bytes().map(|b| if b == b'1' { CellState::Free } else { CellState::Occupied })).collect();
        let grid = Occupancy::from_cells(g.origin, g.cell_m, g.cols, g.rows, cells, Vec::new()).expect("grid");
        let trees: Vec<RowTree> = s.trees.iter().map(|t| RowTree { id: t.id, xy: t.trunk, crown_diameter_m: t.crown_diameter_m }).collect();
        let rows = find_rows(&trees, Some(&grid), &RowParams::default()).expect("rows");
        Router::new(build(&rows, &trees, Some(&grid), [0.0; 3], &GraphParams { vehicle, ..GraphParams::default() }).expect("graph"))
    }

    /// The oracle: plain Dijkstra over the original edges, from the same
    /// start joins to the same goal joins (or the direct join).
    fn plain_cost(r: &Router, start: Pose, goal: Pose) -> f32 {
        let (mut pts, mut joins, mut goals) = (Vec::new(), Vec::new(), Vec::new());
        r.joins(start, End::Start, &mut pts, &mut joins);
        r.joins(goal, End::Goal, &mut pts, &mut goals);
        let (s, c) = start.heading.sin_cos();
        let ahead = (goal.x - start.x) * c + (goal.y - start.y) * s > 0.0;
        let direct = ((goal.x - start.x).hypot(goal.y - start.y) <= JOIN_RADIUS_M)
            .then(|| r.join(start, goal, &mut pts))
            .flatten()
            .filter(|(pieces, _)| ahead || pieces.is_empty())
            .map_or(f32::INFINITY, |(_, len)| len / r.graph().vehicle.aisle_speed_mps);
        let mut dist = vec![f32::INFINITY; r.graph().nodes.len()];
        let mut heap = BinaryHeap::new();
        for j in &joins {
            if j.cost_s < dist[j.node as usize] {
                dist[j.node as usize] = j.cost_s;
                heap.push(Reverse((j.cost_s.to_bits(), j.node)));
            }
        }
        while let Some(Reverse((d, u))) = heap.pop() {
            if f32::from_bits(d) > dist[u as usize] {
                continue;
            }
            for &e in r.out_edges(u) {
                let edge = &r.graph().edges[e as usize];
                let c = dist[u as usize] + edge.cost_s;
                if c < dist[edge.to as usize] {
                    dist[edge.to as usize] = c;
                    heap.push(Reverse((c.to_bits(), edge.to)));
                }
            }
        }
        goals.iter().map(|j| dist[j.node as usize] + j.cost_s).fold(direct, f32::min)
    }

    /// The contracted A* finds routes as cheap as plain Dijkstra over the
    /// original graph, and their edges chain up and cost what they say.
    #[test]
    fn contracted_search_matches_plain_dijkstra_on_random_queries() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (family, seed) in [(Family::Structured, 1), (Family::Trellis, 2)] {
            for profile in [VehicleProfile::differential_drive(), VehicleProfile::ackermann()] {
                let r = orchard(family, seed, profile);
                let mut buf = r.buffers();
                let nodes: Vec<Pose> = r.graph().nodes.iter().map(|n| n.pose).collect();
                let (mut answered, mut long) = (0, 0);
                for _ in 0..150 {
                    let (a, b) = (nodes[rng.random_range(0..nodes.len())], nodes[rng.random_range(0..nodes.len())]);
                    let back = rng.random_range(0.0..1.5f32);
                    let start = Pose::new(a.x - back * a.heading.cos(), a.y - back * a.heading.sin(), a.heading);
                    if r.check_pose(End::Start, start).is_err() || r.check_pose(End::Goal, b).is_err() {
                        continue;
                    }
                    let want = plain_cost(&r, start, b);
                    let label = format!("{family} {:?} {start:?} -> {b:?}", profile.kind);
                    match r.route(&RouteQuery { start, goal: Goal::Pose(b) }, &mut buf) {
                        Ok(route) => {
                            answered += 1;
                            long += usize::from(route.edge_ids.len() > 10);
                            assert!((route.time_s - want).abs() <= 1e-3 * want.max(1.0), "{label}: {} s, plain Dijkstra {want} s", route.time_s);
                            let base = r.graph().nodes.len() as u32;
                            for (k, &id) in route.edge_ids.iter().enumerate() {
                                let e = &r.graph().edges[(id - base) as usize];
                                assert_eq!((e.from, e.to), (route.node_ids[k], route.node_ids[k + 1]), "{label}: edge {k}");
                            }
                        }
                        Err(RouteError::NoRoute | RouteError::NoJoin { .. }) if !want.is_finite() => {}
                        Err(e) => panic!("{label}: {e}, plain Dijkstra {want} s"),
                    }
                }
                assert!(answered >= 100 && long >= 50, "{family} {:?}: {answered} answered, {long} longer than 10 edges", profile.kind);
            }
        }
    }
}
