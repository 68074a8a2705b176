//! One robot's search: SIPP over (wait place, safe interval) states, with
//! macro steps that drive from one wait place to the next without stopping
//! (see the module docs of [`super`]).

use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::sync::Arc;

use crate::graph::{Piece, Pose};
use crate::route::{End, Join, Router, JOIN_RADIUS_M};

use super::space::{self, Sweep, Table};
use super::{FleetPlanner, RobotPlan, RobotSpec, TimedPose, Wait, TIME_MARGIN_S};

/// Most edges in one macro step.
const MAX_MACRO_EDGES: usize = 400;

/// States between two looks at the clock in a search with a stop time.
const STOP_CHECK_STATES: usize = 256;

/// Where a leg starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LegStart {
    /// A free pose (the robot's start, or a pose goal reached before).
    Pose(Pose),
    /// A graph node (a tree goal reached before).
    Node(u32),
}

/// Where a leg ends.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum LegEnd {
    /// A free pose.
    Pose(Pose),
    /// Any of these nodes (a tree's access points on one side).
    Nodes(Vec<u32>),
}

/// One goal of a robot.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Leg {
    pub(super) start: LegStart,
    pub(super) end: LegEnd,
    /// The robot parks at the end of the last leg.
    pub(super) last: bool,
}

/// One motion of a macro step.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    Edge(u32),
    StartJoin(u32),
    GoalJoin(u32),
    Direct,
}

/// What a robot does, in time order.
#[derive(Debug, Clone, PartialEq)]
enum Event {
    /// Standing at a pose (`until` may be infinite: parked).
    Stand { pose: Pose, cells: Vec<u32>, from: f64, until: f64, wait: bool },
    /// Driving `pieces` from `start`, leaving at `depart`.
    Move { start: Pose, pieces: Vec<Piece>, sweep: SweepRef, depart: f64, speed: f32 },
}

#[derive(Debug, Clone, PartialEq)]
enum SweepRef {
    Edge(u32),
    Owned(Sweep),
}

impl SweepRef {
    fn get<'s>(&'s self, planner: &'s FleetPlanner) -> &'s Sweep {
        match self {
            Self::Edge(e) => &planner.edge_sweeps[*e as usize],
            Self::Owned(s) => s,
        }
    }
}

/// Robots by the cells they hold: parked for good (or, for the priority
/// rules, standing at their starts).
pub(super) struct Parked {
    /// One bit per cell of the grid: some robot parks there.
    bits: Vec<u64>,
    at: HashMap<u32, Vec<u32>>,
}

impl Parked {
    /// `parked`: robot ids with the cells they park on.
    pub(super) fn new<'c>(cells: usize, parked: impl IntoIterator<Item = (u32, &'c [u32])>) -> Self {
        let mut bits = vec![0u64; cells.div_ceil(64)];
        let mut at: HashMap<u32, Vec<u32>> = HashMap::new();
        for (robot, cs) in parked {
            for &c in cs {
                bits[c as usize / 64] |= 1 << (c % 64);
                at.entry(c).or_default().push(robot);
            }
        }
        Self { bits, at }
    }

    /// Adds to `out` the robots parked on a cell `sweep` sweeps (each once per call).
    fn on(&self, sweep: &Sweep, out: &mut Vec<u32>) {
        self.on_iter(sweep.spans.iter().map(|sp| sp.cell), out);
    }

    /// Adds to `out` the robots parked on any of `cells` (each once per call).
    pub(super) fn on_cells(&self, cells: &[u32], out: &mut Vec<u32>) {
        self.on_iter(cells.iter().copied(), out);
    }

    fn on_iter(&self, cells: impl Iterator<Item = u32>, out: &mut Vec<u32>) {
        let from = out.len();
        for c in cells {
            if self.bits[c as usize / 64] & (1 << (c % 64)) != 0 {
                for &r in &self.at[&c] {
                    if !out[from..].contains(&r) {
                        out.push(r);
                    }
                }
            }
        }
    }
}

/// A robot's plan before it is written out.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Found {
    events: Vec<Event>,
    goal_arrivals: Vec<f64>,
    goal_poses: Vec<Pose>,
    rate: f32,
    edge_sweeps_len: usize,
}

/// A macro step: motions driven without stopping from one place to the
/// next. Its cells are those of its motions' sweeps, each motion starting
/// at its offset from the departure.
#[derive(Debug)]
struct Macro {
    motions: Vec<Motion>,
    /// Per motion: its start from the departure (seconds) and its speed.
    steps: Vec<(f64, f32)>,
    dest: u32,
    /// It ends at the leg's goal.
    terminal: bool,
    /// Driving time, seconds.
    duration: f64,
}

/// Per-leg context: joins, the heuristic, and the macros found so far
/// (they depend on the leg and the robot's speed, never on other robots,
/// so a leg's context serves every priority order).
pub(super) struct Ctx {
    start_place: u32,
    start_pose: Pose,
    start_cells: Vec<u32>,
    goal_pose: Option<Pose>,
    goal_cells: Vec<u32>,
    goal_nodes: Vec<u32>,
    start_joins: Vec<(Join, Sweep)>,
    goal_joins: Vec<(Join, Sweep)>,
    goal_join_at: HashMap<u32, Vec<u32>>,
    direct: Option<(Vec<Piece>, Sweep)>,
    h: Vec<f64>,
    last: bool,
    macros: RefCell<HashMap<u32, Arc<[Macro]>>>,
}

#[derive(Debug, Clone, Copy)]
struct State {
    place: u32,
    iv: u32,
    g: f64,
    parent: u32,
    depart: f64,
    mac: u32,
    terminal: bool,
}

/// One robot's searches against a reservation table.
pub(super) struct Searcher<'a> {
    fp: &'a FleetPlanner,
    router: &'a Router,
    table: &'a Table,
    me: u32,
    spec: &'a RobotSpec,
    speed: f32,
    n: u32,
    busy: Vec<(f64, f64)>,
    /// Arrivals later than this are not wanted: states that cannot reach
    /// the goal before it are dropped.
    deadline: f64,
    /// Wall-clock time at which the search gives up (none: never).
    stop: Option<std::time::Instant>,
    /// States searches must expand before `then` may stop them (shared
    /// with the searches before and after this one), and the later stop
    /// time: see [`Searcher::working`].
    floor: Option<(&'a std::cell::Cell<usize>, Option<std::time::Instant>)>,
}

impl<'a> Searcher<'a> {
    pub(super) fn new(fp: &'a FleetPlanner, router: &'a Router, table: &'a Table, me: u32, spec: &'a RobotSpec) -> Self {
        #[expect(clippy::cast_possible_truncation, reason = "node counts fit u32")]
        let n = router.graph().nodes.len() as u32;
        Self { fp, router, table, me, spec, speed: spec.speed_mps.unwrap_or(f32::INFINITY), n, busy: Vec::new(), deadline: f64::INFINITY, stop: None, floor: None }
    }

    /// The same searcher, wanting arrivals at the last goal before
    /// `deadline` only (a plan arriving later fails). Searches that
    /// cannot make it then end early instead of exploring every state.
    pub(super) fn before(mut self, deadline: f64) -> Self {
        self.deadline = deadline;
        self
    }

    /// The same searcher, giving up at wall-clock time `stop` (checked at
    /// the first state and every [`STOP_CHECK_STATES`] states after it): a
    /// search that cannot succeed may otherwise explore every state it can
    /// reach, for seconds.
    pub(super) fn until(mut self, stop: Option<std::time::Instant>) -> Self {
        self.stop = stop;
        self
    }

    /// The same searcher, also giving up at wall-clock time `then`, but
    /// only once the states in `work` are spent: each state it expands
    /// takes one, and searches before and after it share them. A floor of
    /// work, unlike a clock, is the same however busy the machine is.
    pub(super) fn working(mut self, work: &'a std::cell::Cell<usize>, then: Option<std::time::Instant>) -> Self {
        self.floor = Some((work, then));
        self
    }

    fn s_place(&self) -> u32 {
        self.n
    }

    fn g_place(&self) -> u32 {
        self.n + 1
    }

    fn edge_speed(&self, e: u32) -> f32 {
        self.router.graph().edges[e as usize].speed_mps.min(self.speed)
    }

    fn join_speed(&self) -> f32 {
        self.router.graph().vehicle.aisle_speed_mps.min(self.speed)
    }

    /// The contexts of a robot's legs.
    pub(super) fn contexts(&self, legs: &[Leg]) -> Result<Vec<Ctx>, String> {
        legs.iter().map(|leg| self.context(leg)).collect()
    }

    /// The robots parked on the way to the goals that crosses the fewest
    /// of them (of those, the quickest), leg by leg, everything else in the
    /// table aside: the robots a repair must take out for some way to be
    /// open. A robot's way alone may cross many parked robots where a
    /// longer one crosses one or none; taking out fewer leaves fewer to
    /// plan again.
    pub(super) fn parked_on_clearest_way(&self, ctxs: &[Ctx], parked: &Parked) -> Vec<u32> {
        // A parked robot crossed costs more than any way's driving time.
        const PARKED_COST_S: f64 = 1e6;
        let places = self.n as usize + 2;
        let mut out = Vec::new();
        let mut on = Vec::new();
        let mut motions = Vec::new();
        for ctx in ctxs {
            let mut dist = vec![f64::INFINITY; places];
            let mut via: Vec<Option<(u32, Motion)>> = vec![None; places];
            let mut heap = BinaryHeap::new();
            dist[ctx.start_place as usize] = 0.0;
            heap.push(Reverse((super::ordered(0.0), ctx.start_place)));
            let mut goal = None;
            while let Some(Reverse((f, u))) = heap.pop() {
                if f > super::ordered(dist[u as usize]) {
                    continue;
                }
                if self.is_goal(ctx, u) {
                    goal = Some(u);
                    break;
                }
                self.motions_from(ctx, u, &mut motions);
                for &m in &motions {
                    let (sw, v, to) = self.motion(ctx, m);
                    on.clear();
                    parked.on(sw, &mut on);
                    #[expect(clippy::cast_precision_loss, reason = "few robots")]
                    let c = dist[u as usize] + on.len() as f64 * PARKED_COST_S + sw.duration(v);
                    if c < dist[to as usize] {
                        dist[to as usize] = c;
                        via[to as usize] = Some((u, m));
                        heap.push(Reverse((super::ordered(c), to)));
                    }
                }
            }
            let mut at = goal;
            while let Some((from, m)) = at.and_then(|x| via[x as usize]) {
                parked.on(self.motion(ctx, m).0, &mut out);
                at = Some(from);
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Plans all legs in turn.
    pub(super) fn plan(&mut self, ctxs: &[Ctx]) -> Result<Found, String> {
        let mut events = Vec::new();
        let mut arrivals = Vec::new();
        let mut poses = Vec::new();
        let mut t = self.spec.earliest_start_s;
        let mut from = 0.0;
        for (k, ctx) in ctxs.iter().enumerate() {
            let (mut evs, arrival, pose) = self.search(ctx, from, t).map_err(|e| format!("goal {k}: {e}"))?;
            events.append(&mut evs);
            arrivals.push(arrival);
            poses.push(pose);
            from = arrival + if ctx.last { 0.0 } else { self.spec.dwell_s };
            t = from;
        }
        Ok(Found { events, goal_arrivals: arrivals, goal_poses: poses, rate: self.router.graph().vehicle.pivot_rate_rad_s, edge_sweeps_len: self.fp.edge_sweeps.len() })
    }

    fn context(&self, leg: &Leg) -> Result<Ctx, String> {
        let g = self.router.graph();
        let grid = &self.fp.grid;
        let rate = g.vehicle.pivot_rate_rad_s;
        let mut pts = Vec::new();
        let (start_place, start_pose, start_cells, start_joins) = match leg.start {
            LegStart::Pose(p) => {
                let mut joins = Vec::new();
                self.router.joins(p, End::Start, &mut pts, &mut joins);
                let joins = joins.into_iter().map(|j| {
                    let sw = Sweep::of(grid, &j.pieces, rate);
                    (j, sw)
                }).collect();
                (self.s_place(), p, grid.disc_cells([p.x, p.y]), joins)
            }
            LegStart::Node(n) => (n, g.nodes[n as usize].pose, self.fp.node_cells[n as usize].clone(), Vec::new()),
        };
        let (goal_pose, goal_cells, goal_nodes, goal_joins, direct) = match &leg.end {
            LegEnd::Pose(p) => {
                let mut joins = Vec::new();
                self.router.joins(*p, End::Goal, &mut pts, &mut joins);
                let joins: Vec<(Join, Sweep)> = joins.into_iter().map(|j| {
                    let sw = Sweep::of(grid, &j.pieces, rate);
                    (j, sw)
                }).collect();
                let direct = match leg.start {
                    LegStart::Pose(s) if (p.x - s.x).hypot(p.y - s.y) <= JOIN_RADIUS_M => self.router.join(s, *p, &mut pts).filter(|(pieces, _)| {
                        let (sn, c) = s.heading.sin_cos();
                        (p.x - s.x) * c + (p.y - s.y) * sn > 0.0 || pieces.is_empty()
                    }).map(|(pieces, _)| {
                        let sw = Sweep::of(grid, &pieces, rate);
                        (pieces, sw)
                    }),
                    _ => None,
                };
                (Some(*p), grid.disc_cells([p.x, p.y]), Vec::new(), joins, direct)
            }
            LegEnd::Nodes(n) => (None, Vec::new(), n.clone(), Vec::new(), None),
        };
        if matches!(leg.start, LegStart::Pose(_)) && start_joins.is_empty() && direct.is_none() {
            return Err(format!("no drivable connection from ({:.2}, {:.2}) to the graph", start_pose.x, start_pose.y));
        }
        if goal_pose.is_some() && goal_joins.is_empty() && direct.is_none() {
            return Err("no drivable connection from the graph to the goal pose".to_owned());
        }
        let mut goal_join_at: HashMap<u32, Vec<u32>> = HashMap::new();
        for (k, (j, _)) in goal_joins.iter().enumerate() {
            #[expect(clippy::cast_possible_truncation, reason = "few joins")]
            goal_join_at.entry(j.node).or_default().push(k as u32);
        }
        let mut ctx = Ctx {
            start_place,
            start_pose,
            start_cells,
            goal_pose,
            goal_cells,
            goal_nodes,
            start_joins,
            goal_joins,
            goal_join_at,
            direct,
            h: Vec::new(),
            last: leg.last,
            macros: RefCell::new(HashMap::new()),
        };
        ctx.h = self.heuristic(&ctx);
        let reachable = match leg.start {
            LegStart::Pose(_) => ctx.start_joins.iter().any(|(j, _)| ctx.h[j.node as usize].is_finite()) || ctx.direct.is_some(),
            LegStart::Node(n) => ctx.h[n as usize].is_finite(),
        };
        if !reachable {
            return Err("the graph does not connect the start to the goal".to_owned());
        }
        Ok(ctx)
    }

    /// Exact time from every node to the goal, alone on the graph.
    fn heuristic(&self, ctx: &Ctx) -> Vec<f64> {
        let g = self.router.graph();
        let mut h = vec![f64::INFINITY; g.nodes.len()];
        let mut heap = BinaryHeap::new();
        for &n in &ctx.goal_nodes {
            h[n as usize] = 0.0;
            heap.push(Reverse((super::ordered(0.0), n)));
        }
        for (j, sw) in &ctx.goal_joins {
            let c = sw.duration(self.join_speed());
            if c < h[j.node as usize] {
                h[j.node as usize] = c;
                heap.push(Reverse((super::ordered(c), j.node)));
            }
        }
        while let Some(Reverse((_, u))) = heap.pop() {
            let hu = h[u as usize];
            let ui = u as usize;
            for &e in &self.fp.in_edges[self.fp.in_start[ui] as usize..self.fp.in_start[ui + 1] as usize] {
                let edge = &g.edges[e as usize];
                let c = hu + self.fp.edge_sweeps[e as usize].duration(self.edge_speed(e));
                if c < h[edge.from as usize] - 1e-9 {
                    h[edge.from as usize] = c;
                    heap.push(Reverse((super::ordered(c), edge.from)));
                }
            }
        }
        h
    }

    fn place_cells<'c>(&'c self, ctx: &'c Ctx, place: u32) -> &'c [u32] {
        if place == ctx.start_place {
            &ctx.start_cells
        } else if place == self.g_place() {
            &ctx.goal_cells
        } else {
            &self.fp.node_cells[place as usize]
        }
    }

    fn place_pose(&self, ctx: &Ctx, place: u32) -> Pose {
        if place == ctx.start_place {
            ctx.start_pose
        } else if place == self.g_place() {
            ctx.goal_pose.unwrap_or(ctx.start_pose)
        } else {
            self.router.graph().nodes[place as usize].pose
        }
    }

    fn wait_ok(&self, ctx: &Ctx, place: u32) -> bool {
        place == ctx.start_place || (place < self.n && FleetPlanner::wait_node(self.router, place))
    }

    fn h_of(&self, ctx: &Ctx, place: u32) -> f64 {
        if place == self.g_place() {
            0.0
        } else if place < self.n {
            ctx.h[place as usize]
        } else {
            0.0
        }
    }

    /// The motion's sweep, speed, and end place.
    fn motion<'c>(&'c self, ctx: &'c Ctx, m: Motion) -> (&'c Sweep, f32, u32) {
        let g = self.router.graph();
        match m {
            Motion::Edge(e) => (&self.fp.edge_sweeps[e as usize], self.edge_speed(e), g.edges[e as usize].to),
            Motion::StartJoin(k) => {
                let (j, sw) = &ctx.start_joins[k as usize];
                (sw, self.join_speed(), j.node)
            }
            Motion::GoalJoin(k) => (&ctx.goal_joins[k as usize].1, self.join_speed(), self.g_place()),
            Motion::Direct => (ctx.direct.as_ref().map(|d| &d.1).unwrap_or(&ctx.goal_joins[0].1), self.join_speed(), self.g_place()),
        }
    }

    /// Motions leaving `x` (a place or a node passed through).
    fn motions_from(&self, ctx: &Ctx, x: u32, out: &mut Vec<Motion>) {
        out.clear();
        if x == self.s_place() && ctx.start_place == x {
            #[expect(clippy::cast_possible_truncation, reason = "few joins")]
            out.extend((0..ctx.start_joins.len()).map(|k| Motion::StartJoin(k as u32)));
            if ctx.direct.is_some() {
                out.push(Motion::Direct);
            }
            return;
        }
        if x >= self.n {
            return;
        }
        out.extend(self.router.out_edges(x).iter().map(|&e| Motion::Edge(e)));
        if let Some(ks) = ctx.goal_join_at.get(&x) {
            out.extend(ks.iter().map(|&k| Motion::GoalJoin(k)));
        }
    }

    fn is_goal(&self, ctx: &Ctx, x: u32) -> bool {
        x == self.g_place() || ctx.goal_nodes.contains(&x)
    }

    /// Free intervals of a place's cells.
    fn intervals(&mut self, ctx: &Ctx, place: u32, cache: &mut HashMap<u32, Vec<(f64, f64)>>) -> Vec<(f64, f64)> {
        if let Some(v) = cache.get(&place) {
            return v.clone();
        }
        let cells = self.place_cells(ctx, place).to_vec();
        let mut busy = std::mem::take(&mut self.busy);
        let v = self.table.free_intervals(&cells, self.me, TIME_MARGIN_S, &mut busy);
        self.busy = busy;
        cache.insert(place, v.clone());
        v
    }

    /// Earliest departure in `[t, latest]` for which the macro `mac`
    /// (ending, if `park` is given, by standing at its destination for that
    /// long) meets no other robot.
    fn earliest(&mut self, ctx: &Ctx, mac: &Macro, park: Option<f64>, t: f64, latest: f64) -> Option<f64> {
        if self.table.is_empty() {
            return (t <= latest && t.is_finite()).then_some(t);
        }
        let total = mac.duration;
        let park_cells = park.map_or(&[][..], |_| self.place_cells(ctx, mac.dest));
        let stay = park.unwrap_or(0.0);
        let (table, me) = (self.table, self.me);
        // Departure `d` is blocked by a hold on a cell entered at `d + a` and
        // left at `d + b` (margins added) if they overlap; the departure then
        // moves to where that hold no longer overlaps, and every departure
        // in between is blocked by it too. Repeat until nothing blocks.
        let mut d = t;
        // Moves `d` past a hold ending at `end` on a cell entered `a` after
        // departure. Strictly later only: rounding may leave the window
        // touching the hold it was moved past.
        let past = |d: &mut f64, a: f64, end: Option<f64>| match end {
            Some(end) if end - a + TIME_MARGIN_S > *d => {
                *d = end - a + TIME_MARGIN_S;
                true
            }
            _ => false,
        };
        let mut recs = Vec::new();
        loop {
            let mut moved = false;
            for (&m, &(tau, v)) in mac.motions.iter().zip(&mac.steps) {
                let (sw, _, _) = self.motion(ctx, m);
                let mut from = 0;
                for g in &sw.groups {
                    let spans = &sw.spans[from..g.end as usize];
                    from = g.end as usize;
                    if !table.block_held(g.block) {
                        continue;
                    }
                    // The records that may be in the way of the group's
                    // cells, found once for all of them. A departure moved
                    // on leaves them short, but then the whole macro is
                    // checked again.
                    let (a, b) = sw.window(g, v);
                    table.block_records(g.block, me, d + tau + a - TIME_MARGIN_S, d + tau + b + TIME_MARGIN_S, &mut recs);
                    if recs.is_empty() {
                        continue;
                    }
                    for sp in spans {
                        let (a, b) = sw.times(sp, v);
                        let (a, b) = (tau + a, tau + b);
                        let end = table.latest_among(&recs, sp.cell, d + a - TIME_MARGIN_S, d + b + TIME_MARGIN_S);
                        moved |= past(&mut d, a, end);
                        if !(d <= latest && d.is_finite()) {
                            return None;
                        }
                    }
                }
            }
            for &c in park_cells {
                let end = table.latest_overlap(c, me, d + total - TIME_MARGIN_S, d + total + stay + TIME_MARGIN_S);
                moved |= past(&mut d, total, end);
                if !(d <= latest && d.is_finite()) {
                    return None;
                }
            }
            if !moved {
                return (d <= latest && d.is_finite()).then_some(d);
            }
        }
    }

    /// The macros leaving `place`: depth-first through places where the
    /// robot may not stop, to the next wait place or the goal. Found once
    /// per leg and place.
    fn macros(&self, ctx: &Ctx, place: u32) -> Arc<[Macro]> {
        if let Some(m) = ctx.macros.borrow().get(&place) {
            return Arc::clone(m);
        }
        let mut found: Vec<Macro> = Vec::new();
        let mut path: Vec<Motion> = Vec::new();
        let mut stack: Vec<(u32, usize)> = Vec::new();
        let mut outs: Vec<Vec<Motion>> = vec![Vec::new()];
        self.motions_from(ctx, place, &mut outs[0]);
        stack.push((place, 0));
        while let Some(depth) = stack.len().checked_sub(1) {
            let k = stack[depth].1;
            if k >= outs[depth].len() {
                stack.pop();
                path.pop();
                continue;
            }
            let m = outs[depth][k];
            stack[depth].1 += 1;
            let (_, _, x) = self.motion(ctx, m);
            if x < self.n && !ctx.h[x as usize].is_finite() {
                continue;
            }
            path.push(m);
            if self.is_goal(ctx, x) {
                found.push(self.make_macro(ctx, &path, x, true));
            }
            let stop = x >= self.n || self.wait_ok(ctx, x);
            if stop && x < self.n {
                found.push(self.make_macro(ctx, &path, x, false));
            }
            if stop || path.len() >= MAX_MACRO_EDGES {
                path.pop();
                continue;
            }
            if outs.len() <= depth + 1 {
                outs.push(Vec::new());
            }
            let mut next = std::mem::take(&mut outs[depth + 1]);
            self.motions_from(ctx, x, &mut next);
            outs[depth + 1] = next;
            stack.push((x, 0));
        }
        let found: Arc<[Macro]> = found.into();
        ctx.macros.borrow_mut().insert(place, Arc::clone(&found));
        found
    }

    fn make_macro(&self, ctx: &Ctx, motions: &[Motion], dest: u32, terminal: bool) -> Macro {
        let mut steps = Vec::with_capacity(motions.len());
        let mut tau = 0.0;
        for &m in motions {
            let (sw, v, _) = self.motion(ctx, m);
            steps.push((tau, v));
            tau += sw.duration(v);
        }
        Macro { motions: motions.to_vec(), steps, dest, terminal, duration: tau }
    }

    /// SIPP from the leg's start (standing there since `since`, free to
    /// leave from `t`) to its end. Returns the events and the arrival.
    fn search(&mut self, ctx: &Ctx, since: f64, t: f64) -> Result<(Vec<Event>, f64, Pose), String> {
        let horizon = self.fp.params.horizon_s;
        let mut cache: HashMap<u32, Vec<(f64, f64)>> = HashMap::new();
        let start_iv = self.intervals(ctx, ctx.start_place, &mut cache);
        let Some(iv0) = start_iv.iter().position(|&(lo, hi)| lo <= since + 1e-9 && hi >= t) else {
            return Err("another robot holds the start at that time".to_owned());
        };
        let mut states: Vec<State> = Vec::new();
        let mut macros: Vec<(Arc<[Macro]>, usize)> = Vec::new();
        let mut best: HashMap<(u32, u32), f64> = HashMap::new();
        let mut open: BinaryHeap<Reverse<(i64, u32)>> = BinaryHeap::new();
        #[expect(clippy::cast_possible_truncation, reason = "bounded by max_states")]
        let push = |states: &mut Vec<State>, open: &mut BinaryHeap<Reverse<(i64, u32)>>, s: State, h: f64| {
            open.push(Reverse((super::ordered(s.g + h), states.len() as u32)));
            states.push(s);
        };
        push(&mut states, &mut open, State { place: ctx.start_place, iv: iv0 as u32, g: t, parent: u32::MAX, depart: 0.0, mac: u32::MAX, terminal: false }, 0.0);
        let mut found = None;
        // A lower bound on the arrival at the leg's goal is one on the
        // last goal's too.
        let cutoff = if self.deadline.is_finite() { super::ordered(self.deadline) } else { i64::MAX };
        let mut pops = 0usize;
        while let Some(Reverse((f, si))) = open.pop() {
            if f >= cutoff {
                return Err(format!("no conflict-free way to the goal before {:.1} s", self.deadline));
            }
            let s = states[si as usize];
            if s.terminal {
                found = Some(si);
                break;
            }
            if best.get(&(s.place, s.iv)).is_some_and(|&g| g < s.g - 1e-9) {
                continue;
            }
            if states.len() > self.fp.params.max_states {
                return Err(format!("search gave up after {} states", self.fp.params.max_states));
            }
            // At the first state and every STOP_CHECK_STATES after it.
            if pops.is_multiple_of(STOP_CHECK_STATES) && super::stopped(self.stop, self.floor) {
                return Err(super::OUT_OF_TIME.to_owned());
            }
            if let Some((work, _)) = self.floor {
                work.set(work.get().saturating_sub(1));
            }
            pops += 1;
            let ivs = self.intervals(ctx, s.place, &mut cache);
            let hi = ivs.get(s.iv as usize).map_or(s.g, |iv| iv.1);
            let latest = if self.wait_ok(ctx, s.place) { hi.min(horizon) } else { s.g };
            let macs = self.macros(ctx, s.place);
            for (k, mac) in macs.iter().enumerate() {
                let (dest, dur) = (mac.dest, mac.duration);
                if mac.terminal {
                    let stay = if ctx.last { f64::INFINITY } else { self.spec.dwell_s };
                    if let Some(td) = self.earliest(ctx, mac, Some(stay), s.g, latest) {
                        #[expect(clippy::cast_possible_truncation, reason = "bounded by max_states")]
                        let mac_id = macros.len() as u32;
                        macros.push((Arc::clone(&macs), k));
                        push(&mut states, &mut open, State { place: dest, iv: u32::MAX, g: td + dur, parent: si, depart: td, mac: mac_id, terminal: true }, 0.0);
                    }
                    continue;
                }
                let dest_ivs = self.intervals(ctx, dest, &mut cache);
                let mut tmin = s.g;
                while tmin <= latest {
                    let Some(td) = self.earliest(ctx, mac, None, tmin, latest) else { break };
                    let arrive = td + dur;
                    let Some(j) = dest_ivs.iter().position(|&(lo, hi)| lo <= arrive + 1e-6 && arrive < hi) else { break };
                    #[expect(clippy::cast_possible_truncation, reason = "interval counts are small")]
                    let key = (dest, j as u32);
                    if best.get(&key).is_none_or(|&g| arrive < g - 1e-9) {
                        best.insert(key, arrive);
                        #[expect(clippy::cast_possible_truncation, reason = "bounded by max_states")]
                        let mac_id = macros.len() as u32;
                        macros.push((Arc::clone(&macs), k));
                        let h = self.h_of(ctx, dest);
                        push(&mut states, &mut open, State { place: dest, iv: key.1, g: arrive, parent: si, depart: td, mac: mac_id, terminal: false }, h);
                    }
                    if !self.wait_ok(ctx, s.place) || !dest_ivs[j].1.is_finite() {
                        break;
                    }
                    tmin = dest_ivs[j].1 - dur + 1e-6;
                }
            }
        }
        let Some(goal) = found else {
            return Err("no conflict-free way to the goal".to_owned());
        };
        Ok(self.events(ctx, &states, &macros, goal, since, t))
    }

    /// Turns the state chain ending at `goal` into events.
    fn events(&self, ctx: &Ctx, states: &[State], macros: &[(Arc<[Macro]>, usize)], goal: u32, since: f64, t: f64) -> (Vec<Event>, f64, Pose) {
        let mut chain = Vec::new();
        let mut i = goal;
        while i != u32::MAX {
            chain.push(i);
            i = states[i as usize].parent;
        }
        chain.reverse();
        let g = self.router.graph();
        let mut events = Vec::new();
        let mut at = ctx.start_place;
        let mut arrived = since;
        let mut free_from = t;
        for &si in &chain[1..] {
            let s = states[si as usize];
            let pose = self.place_pose(ctx, at);
            let cells = self.place_cells(ctx, at).to_vec();
            if free_from > arrived + 1e-9 {
                events.push(Event::Stand { pose, cells: cells.clone(), from: arrived, until: free_from, wait: false });
            }
            if s.depart > free_from + 1e-9 {
                events.push(Event::Stand { pose, cells, from: free_from, until: s.depart, wait: true });
            }
            let mut depart = s.depart;
            let mut from_pose = pose;
            let (set, k) = &macros[s.mac as usize];
            for &m in &set[*k].motions {
                let (sw, v, to) = self.motion(ctx, m);
                let (pieces, sweep) = match m {
                    Motion::Edge(e) => (g.edges[e as usize].geometry.clone(), SweepRef::Edge(e)),
                    Motion::StartJoin(k) => (ctx.start_joins[k as usize].0.pieces.clone(), SweepRef::Owned(sw.clone())),
                    Motion::GoalJoin(k) => (ctx.goal_joins[k as usize].0.pieces.clone(), SweepRef::Owned(sw.clone())),
                    Motion::Direct => (ctx.direct.as_ref().map(|d| d.0.clone()).unwrap_or_default(), SweepRef::Owned(sw.clone())),
                };
                events.push(Event::Move { start: from_pose, pieces, sweep, depart, speed: v });
                depart += sw.duration(v);
                from_pose = self.place_pose(ctx, to);
            }
            at = s.place;
            arrived = s.g;
            free_from = s.g;
        }
        let stay = if ctx.last { f64::INFINITY } else { arrived + self.spec.dwell_s };
        let end = self.place_pose(ctx, at);
        events.push(Event::Stand { pose: end, cells: self.place_cells(ctx, at).to_vec(), from: arrived, until: stay, wait: false });
        (events, arrived, end)
    }
}

impl Found {
    /// Every cell the plan touches, sorted.
    pub(super) fn cells(&self, planner: &FleetPlanner) -> Vec<u32> {
        let mut v = Vec::new();
        for ev in &self.events {
            match ev {
                Event::Stand { cells, .. } => v.extend_from_slice(cells),
                Event::Move { .. } => Self::swept(ev, planner, &mut v),
            }
        }
        planner.grid.sort_cells(&mut v);
        v
    }

    /// Adds the cells a move sweeps to `v` (none for standing).
    fn swept(ev: &Event, planner: &FleetPlanner, v: &mut Vec<u32>) {
        if let Event::Move { sweep, .. } = ev {
            v.extend(sweep.get(planner).spans.iter().map(|s| s.cell));
        }
    }

    /// The cells of the two stretches a robot cannot drive round, each
    /// sorted: from its start to the first place it may wait (out of its
    /// start's aisle), and from the last such place to its final goal (into
    /// the goal's aisle).
    pub(super) fn fixed_cells(&self, planner: &FleetPlanner, router: &Router) -> (Vec<u32>, Vec<u32>) {
        let g = router.graph();
        let edge_of = |ev: &Event| match ev {
            Event::Move { sweep: SweepRef::Edge(e), .. } => Some(&g.edges[*e as usize]),
            _ => None,
        };
        let (mut exit, mut enter) = (Vec::new(), Vec::new());
        for ev in &self.events {
            Self::swept(ev, planner, &mut exit);
            if edge_of(ev).is_some_and(|e| FleetPlanner::wait_node(router, e.to)) {
                break;
            }
        }
        for ev in self.events.iter().rev() {
            Self::swept(ev, planner, &mut enter);
            if edge_of(ev).is_some_and(|e| FleetPlanner::wait_node(router, e.from)) {
                break;
            }
        }
        for v in [&mut exit, &mut enter] {
            planner.grid.sort_cells(v);
        }
        (exit, enter)
    }

    /// When the plan first drives into any of `cells` (sorted): the
    /// departure of the first move that sweeps one, a bound from below.
    /// `None` if no move does. Only a sweep's runs in the blocks of `cells`
    /// are looked at (a robot's start is a few blocks; its plan crosses
    /// thousands).
    pub(super) fn first_pass(&self, planner: &FleetPlanner, cells: &[u32]) -> Option<f64> {
        let mut blocks: Vec<u32> = cells.iter().map(|&c| planner.grid.block_of(c)).collect();
        blocks.sort_unstable();
        blocks.dedup();
        self.events.iter().find_map(|ev| {
            let Event::Move { depart, sweep, .. } = ev else { return None };
            let sw = sweep.get(planner);
            let mut from = 0;
            let hit = sw.groups.iter().any(|g| {
                let run = &sw.spans[from..g.end as usize];
                from = g.end as usize;
                blocks.binary_search(&g.block).is_ok() && run.iter().any(|sp| cells.binary_search(&sp.cell).is_ok())
            });
            hit.then_some(*depart)
        })
    }

    /// Calls `f` with every cell the plan holds and the window it holds it
    /// (margins not added), until `f` returns false; whether it never did.
    fn holds_all(&self, planner: &FleetPlanner, mut f: impl FnMut(u32, f64, f64) -> bool) -> bool {
        self.events.iter().all(|ev| match ev {
            Event::Stand { cells, from, until, .. } => cells.iter().all(|&c| f(c, *from, *until)),
            Event::Move { sweep, depart, speed, .. } => {
                let sw = sweep.get(planner);
                sw.spans.iter().all(|sp| {
                    let (a, b) = sw.times(sp, *speed);
                    f(sp.cell, depart + a, depart + b)
                })
            }
        })
    }

    /// Whether the plan meets nobody in `table` (holds of `me` aside): a
    /// plan made before others were taken out and planned again may still
    /// fit, and keeping it saves a search and keeps its arrival.
    pub(super) fn fits(&self, table: &Table, me: u32, planner: &FleetPlanner) -> bool {
        self.holds_all(planner, |c, t0, t1| table.latest_overlap(c, me, t0 - TIME_MARGIN_S, t1 + TIME_MARGIN_S).is_none())
    }

    /// The robots in `table` (`me` aside) this plan would meet, sorted.
    pub(super) fn meets(&self, table: &Table, me: u32, planner: &FleetPlanner) -> Vec<u32> {
        let mut out = Vec::new();
        self.holds_all(planner, |c, t0, t1| {
            table.overlapping(c, me, t0 - TIME_MARGIN_S, t1 + TIME_MARGIN_S, &mut out);
            if out.len() > 4096 {
                out.sort_unstable();
                out.dedup();
            }
            true
        });
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Arrival at the last goal, seconds.
    pub(super) fn arrival(&self) -> f64 {
        self.goal_arrivals.last().copied().unwrap_or(0.0)
    }

    /// The cells where the robot parks for good (none if it does not).
    pub(super) fn parked_cells(&self) -> &[u32] {
        match self.events.last() {
            Some(Event::Stand { cells, until, .. }) if until.is_infinite() => cells,
            _ => &[],
        }
    }

    /// Writes the plan into the reservation table.
    pub(super) fn reserve(&self, table: &mut Table, me: u32, planner: &FleetPlanner) {
        debug_assert_eq!(self.edge_sweeps_len, planner.edge_sweeps.len());
        for ev in &self.events {
            match ev {
                Event::Stand { cells, from, until, .. } => table.stand(cells, *from, *until, me),
                Event::Move { sweep, depart, speed, .. } => {
                    let edge = match sweep {
                        SweepRef::Edge(e) => Some(*e),
                        SweepRef::Owned(_) => None,
                    };
                    table.pass(sweep.get(planner), edge, *depart, *speed, me);
                }
            }
        }
    }

    /// The plan as the caller sees it.
    pub(super) fn into_plan(self, spec: &RobotSpec, independent_s: f64) -> RobotPlan {
        let mut path = vec![TimedPose::new(spec.start.x, spec.start.y, spec.start.heading, 0.0)];
        let mut waits = Vec::new();
        let mut length_m = 0.0;
        for ev in &self.events {
            match ev {
                Event::Stand { pose, from, until, wait, .. } => {
                    if until.is_finite() && until > from {
                        let last = path.last().copied();
                        if last.is_none_or(|l| l.t < *from - 1e-9) {
                            path.push(TimedPose::new(pose.x, pose.y, pose.heading, *from));
                        }
                        path.push(TimedPose::new(pose.x, pose.y, pose.heading, *until));
                    }
                    if *wait {
                        waits.push(Wait { pose: *pose, from_s: *from, until_s: *until });
                    }
                }
                Event::Move { start, pieces, depart, speed, .. } => {
                    space::timed_samples(*start, pieces, *depart, *speed, self.rate, &mut path);
                    length_m += pieces.iter().map(Piece::length).sum::<f32>();
                }
            }
        }
        let arrival_s = self.goal_arrivals.last().copied().unwrap_or(0.0);
        let wait_s = waits.iter().map(|w| w.until_s - w.from_s).sum();
        RobotPlan {
            robot: spec.id.clone(),
            path,
            waits,
            goal_arrivals_s: self.goal_arrivals,
            arrival_s,
            total_time_s: arrival_s - spec.earliest_start_s,
            wait_s,
            length_m,
            independent_s,
            rests: std::iter::once(spec.start).chain(self.goal_poses.iter().copied()).collect(),
        }
    }
}
