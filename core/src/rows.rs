//! Tree rows, the corridors between them and the headlands at their ends.
//!
//! # Parameters
//! [`RowParams`]: Hough resolution, the inlier band, the smallest row and
//! the largest gap along a row.
//!
//! # Returns
//! A [`RowMap`]: rows ordered across the block (each a polyline oriented
//! along the block's row direction, with its trees in order), the row
//! spacing, corridors between neighbouring rows and outside the outer rows,
//! and both ends of every corridor with the free headland depth measured on
//! the traversability grid.
//!
//! # Algorithm
//! 1. Hough transform of the tree centres over `(theta, rho)`; each tree
//!    votes once per angle. Repeat: take the bin whose window of width
//!    `2 * line_tolerance_m` has the most votes, take the unassigned trees
//!    within the tolerance of that line, keep the longest run whose gaps
//!    are at most `max_gap_m`, and grow it at both ends by tracking (the
//!    next tree ahead along the local direction, within a lateral tolerance
//!    that widens with distance), so curved rows are followed. Remove the
//!    row's trees from the accumulator (subtract their votes) and repeat
//!    until no line has `min_trees_per_row` votes.
//! 2. Rows meeting end to end along the same line are merged (a long gap);
//!    a short row lying on another row between its ends (trees the
//!    tracking stepped over) joins that row.
//! 3. The block's direction is the axial mean of the rows' directions; rows
//!    are oriented along it and ordered by their offset across it. The
//!    spacing is the median distance between neighbouring rows.
//! 4. Row polylines are moving averages of three trees, with the first and
//!    last tree as ends. Corridors run midway between neighbouring rows
//!    (half a spacing outside the outer rows and past the end of the
//!    shorter row), extended past the row ends.
//! 5. At each corridor end, the headland depth is the free run on the
//!    traversability grid beyond the corridor end, outward.
//!
//! # Notes
//! Cost O(trees x angles) per extracted row for the vote update, and
//! O(trees) per tracking step. User-supplied row lines skip step 1:
//! [`rows_from_lines`] assigns each tree to the nearest line.

use thiserror::Error;

use crate::semantic::Occupancy;

/// Default Hough angle step, degrees.
pub const DEFAULT_ANGLE_STEP_DEG: f32 = 0.5;
/// Default Hough distance step, metres.
pub const DEFAULT_RHO_STEP_M: f32 = 0.25;
/// Default half width of the band of trees counted as on a line, metres.
pub const DEFAULT_LINE_TOLERANCE_M: f32 = 0.6;
/// Default smallest number of trees that make a row.
pub const DEFAULT_MIN_TREES_PER_ROW: usize = 4;
/// Default largest gap between neighbouring trees of one row, metres.
pub const DEFAULT_MAX_GAP_M: f32 = 12.0;
/// Default distance corridors run past the last tree of their rows, metres.
pub const DEFAULT_CORRIDOR_OVERHANG_M: f32 = 1.0;
/// Headland depths are measured up to this distance, metres.
pub const HEADLAND_PROBE_M: f32 = 30.0;

/// Parameters of row finding.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RowParams {
    /// Hough angle step, degrees. Default: [`DEFAULT_ANGLE_STEP_DEG`].
    pub angle_step_deg: f32,
    /// Hough distance step, metres. Default: [`DEFAULT_RHO_STEP_M`].
    pub rho_step_m: f32,
    /// Half width of the band of trees on a line, metres. Default: [`DEFAULT_LINE_TOLERANCE_M`].
    pub line_tolerance_m: f32,
    /// Smallest row. Default: [`DEFAULT_MIN_TREES_PER_ROW`].
    pub min_trees_per_row: usize,
    /// Largest gap along a row, metres. Default: [`DEFAULT_MAX_GAP_M`].
    pub max_gap_m: f32,
    /// How far corridors run past their rows' last trees, metres. Default: [`DEFAULT_CORRIDOR_OVERHANG_M`].
    pub corridor_overhang_m: f32,
}

impl Default for RowParams {
    fn default() -> Self {
        Self {
            angle_step_deg: DEFAULT_ANGLE_STEP_DEG,
            rho_step_m: DEFAULT_RHO_STEP_M,
            line_tolerance_m: DEFAULT_LINE_TOLERANCE_M,
            min_trees_per_row: DEFAULT_MIN_TREES_PER_ROW,
            max_gap_m: DEFAULT_MAX_GAP_M,
            corridor_overhang_m: DEFAULT_CORRIDOR_OVERHANG_M,
        }
    }
}

/// Why rows could not be found.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RowError {
    /// No trees were given.
    #[error("no trees: rows need tree positions (detect them or supply them)")]
    NoTrees,
    /// A tree position is NaN or infinite.
    #[error("tree {index} has a non-finite position {xy:?}")]
    NonFiniteTree {
        /// Index in the input.
        index: usize,
        /// The position.
        xy: [f32; 2],
    },
    /// No row was found: an unstructured orchard.
    #[error("no rows among {trees} trees: the orchard looks unstructured; supply row lines or tree positions")]
    NoRows {
        /// Trees looked at.
        trees: usize,
    },
    /// A parameter or a user line is out of range.
    #[error("parameter `{name}` is {value}, expected {expected}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
}

/// A tree as the row finder sees it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RowTree {
    /// The tree's id.
    pub id: u32,
    /// Trunk position, local frame.
    pub xy: [f32; 2],
    /// Crown diameter, metres.
    pub crown_diameter_m: f32,
}

/// One tree row.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TreeRow {
    /// Row id: its index across the block, from 0.
    pub id: u32,
    /// Centre line from the first to the last tree, along [`RowMap::direction`].
    pub polyline: Vec<[f32; 2]>,
    /// Its trees' ids, in order along the row.
    pub tree_ids: Vec<u32>,
    /// Mean crown diameter of its trees, metres.
    pub mean_crown_m: f32,
}

/// One end of a corridor.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CorridorEnd {
    /// The corridor's end point, past its rows' last trees.
    pub point: [f32; 2],
    /// Heading leaving the corridor here (radians, CCW from +x).
    pub outward: f32,
    /// Free run on the traversability grid beyond `point`, outward, metres.
    pub headland_depth_m: f32,
}

/// A corridor (aisle): between two neighbouring rows, or outside an outer row.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Corridor {
    /// Corridor id: `k` lies between rows `k - 1` and `k`.
    pub id: u32,
    /// Row on its right (looking along the block direction), if any.
    pub right_row: Option<u32>,
    /// Row on its left, if any.
    pub left_row: Option<u32>,
    /// Centre line along the block direction.
    pub centreline: Vec<[f32; 2]>,
    /// Free width between the crowns beside it, metres.
    pub width_m: f32,
    /// Both ends: `[start, end]` along the block direction.
    pub ends: [CorridorEnd; 2],
}

/// Rows, corridors and headlands of one block.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RowMap {
    /// Unit vector along the rows.
    pub direction: [f32; 2],
    /// Rows ordered across the block (left of `direction` is later).
    pub rows: Vec<TreeRow>,
    /// Median distance between neighbouring rows, metres (`None` for one row).
    pub spacing_m: Option<f32>,
    /// `rows.len() + 1` corridors.
    pub corridors: Vec<Corridor>,
    /// Per input tree (same order): its row, or `None`.
    pub tree_rows: Vec<Option<u32>>,
}

fn validate(trees: &[RowTree], p: &RowParams) -> Result<(), RowError> {
    if trees.is_empty() {
        return Err(RowError::NoTrees);
    }
    if let Some(index) = trees.iter().position(|t| !(t.xy[0].is_finite() && t.xy[1].is_finite())) {
        return Err(RowError::NonFiniteTree { index, xy: trees[index].xy });
    }
    let bad = |name, value: f32, expected| Err(RowError::InvalidParameter { name, value: f64::from(value), expected });
    if !(p.angle_step_deg.is_finite() && (0.05..=10.0).contains(&p.angle_step_deg)) {
        return bad("angle_step_deg", p.angle_step_deg, "0.05 to 10 degrees");
    }
    if !(p.rho_step_m.is_finite() && p.rho_step_m >= 0.01) {
        return bad("rho_step_m", p.rho_step_m, "at least 0.01 m");
    }
    if !(p.line_tolerance_m.is_finite() && p.line_tolerance_m >= p.rho_step_m) {
        return bad("line_tolerance_m", p.line_tolerance_m, "at least rho_step_m");
    }
    if !(p.max_gap_m.is_finite() && p.max_gap_m > 0.0) {
        return bad("max_gap_m", p.max_gap_m, "a positive number of metres");
    }
    Ok(())
}

/// Finds rows among `trees` (see the module docs) and lays out corridors
/// and headlands; `grid` measures headland depths (pass `None` to skip).
///
/// # Errors
/// [`RowError::NoTrees`], [`RowError::NonFiniteTree`], [`RowError::NoRows`],
/// [`RowError::InvalidParameter`].
pub fn find_rows(trees: &[RowTree], grid: Option<&Occupancy>, params: &RowParams) -> Result<RowMap, RowError> {
    validate(trees, params)?;
    let groups = hough_rows(trees, params);
    let mut groups = merge_collinear(trees, groups, params);
    attach_stragglers(trees, &mut groups, params);
    absorb_fragments(trees, &mut groups, params);
    if groups.is_empty() {
        return Err(RowError::NoRows { trees: trees.len() });
    }
    Ok(assemble(trees, groups, grid, params))
}

/// Builds rows from user-supplied row lines: each tree joins the nearest
/// line within half the distance to the next line (or `max_gap_m / 2` for
/// a single line).
///
/// # Errors
/// As [`find_rows`]; a line with fewer than two points or non-finite points
/// is [`RowError::InvalidParameter`].
pub fn rows_from_lines(trees: &[RowTree], lines: &[Vec<[f32; 2]>], grid: Option<&Occupancy>, params: &RowParams) -> Result<RowMap, RowError> {
    validate(trees, params)?;
    for l in lines {
        if l.len() < 2 || !l.iter().flatten().all(|v| v.is_finite()) {
            #[expect(clippy::cast_precision_loss, reason = "a count in a message")]
            return Err(RowError::InvalidParameter { name: "row line", value: l.len() as f64, expected: "at least two finite points" });
        }
    }
    if lines.is_empty() {
        return Err(RowError::NoRows { trees: trees.len() });
    }
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); lines.len()];
    for (i, t) in trees.iter().enumerate() {
        let mut d: Vec<(f32, usize)> = lines.iter().enumerate().map(|(k, l)| (polyline_dist(t.xy, l), k)).collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        let limit = d.get(1).map_or(0.5 * params.max_gap_m, |second| 0.5 * (d[0].0 + second.0));
        if d[0].0 <= limit.min(0.5 * params.max_gap_m) {
            groups[d[0].1].push(i);
        }
    }
    groups.retain(|g| g.len() >= 2);
    if groups.is_empty() {
        return Err(RowError::NoRows { trees: trees.len() });
    }
    Ok(assemble(trees, groups, grid, params))
}

/// Step 1: iterative Hough with tracking. Returns groups of tree indices.
fn hough_rows(trees: &[RowTree], p: &RowParams) -> Vec<Vec<usize>> {
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "angle step validated")]
    let n_theta = ((180.0 / p.angle_step_deg).round() as usize).max(1);
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for t in trees {
        for k in 0..2 {
            lo[k] = lo[k].min(t.xy[k]);
            hi[k] = hi[k].max(t.xy[k]);
        }
    }
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let r_max = 0.5 * (hi[0] - lo[0]).hypot(hi[1] - lo[1]) + 1.0;
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "finite, validated sizes")]
    let n_rho = ((2.0 * r_max / p.rho_step_m).ceil() as usize).max(1) + 1;
    #[expect(clippy::cast_precision_loss, reason = "bin counts are small")]
    let trig: Vec<(f32, f32)> = (0..n_theta).map(|k| (k as f32 * std::f32::consts::PI / n_theta as f32).sin_cos()).collect();
    let rho_bin = |t: &RowTree, k: usize| -> usize {
        let (s, c) = trig[k];
        let rho = (t.xy[0] - centre[0]) * c + (t.xy[1] - centre[1]) * s;
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "rho lies within [-r_max, r_max]")]
        let b = ((rho + r_max) / p.rho_step_m) as usize;
        b.min(n_rho - 1)
    };
    let mut acc = vec![0i32; n_theta * n_rho];
    let vote = |acc: &mut [i32], t: &RowTree, w: i32| {
        for k in 0..n_theta {
            acc[k * n_rho + rho_bin(t, k)] += w;
        }
    };
    for t in trees {
        vote(&mut acc, t, 1);
    }
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "tolerance validated")]
    let win = ((p.line_tolerance_m / p.rho_step_m).round() as usize).max(1);
    let mut assigned = vec![false; trees.len()];
    let mut groups = Vec::new();
    let min_votes = i32::try_from(p.min_trees_per_row.max(2)).unwrap_or(i32::MAX);
    for _ in 0..trees.len() {
        let Some((k, b, votes)) = strongest(&acc, n_theta, n_rho, win) else { break };
        if votes < min_votes {
            break;
        }
        let (s, c) = trig[k];
        #[expect(clippy::cast_precision_loss, reason = "bin indices are small")]
        let rho = (b as f32 + 0.5 * (win as f32)) * p.rho_step_m - r_max;
        let dir = [-s, c];
        let on_line: Vec<usize> = (0..trees.len())
            .filter(|&i| !assigned[i] && ((trees[i].xy[0] - centre[0]) * c + (trees[i].xy[1] - centre[1]) * s - rho).abs() <= p.line_tolerance_m)
            .collect();
        let mut run = longest_run(trees, &on_line, dir, p.max_gap_m);
        if run.len() < 2 {
            // Nothing usable on the strongest line: retire its voters so the loop moves on.
            for &i in &on_line {
                assigned[i] = true;
                vote(&mut acc, &trees[i], -1);
            }
            continue;
        }
        for &i in &run {
            assigned[i] = true;
        }
        track(trees, &mut run, &mut assigned, p);
        for &i in &run {
            vote(&mut acc, &trees[i], -1);
        }
        if run.len() >= p.min_trees_per_row {
            groups.push(run);
        }
    }
    groups
}

/// The Hough bin with the most votes in a window of `win` rho bins.
fn strongest(acc: &[i32], n_theta: usize, n_rho: usize, win: usize) -> Option<(usize, usize, i32)> {
    let mut best: Option<(usize, usize, i32)> = None;
    for k in 0..n_theta {
        let row = &acc[k * n_rho..(k + 1) * n_rho];
        let mut sum: i32 = row.iter().take(win).sum();
        for b in 0..n_rho.saturating_sub(win) + 1 {
            if best.is_none_or(|(_, _, v)| sum > v) {
                best = Some((k, b, sum));
            }
            if b + win < n_rho {
                sum += row[b + win] - row[b];
            }
        }
    }
    best
}

fn dot(a: [f32; 2], b: [f32; 2]) -> f32 {
    a[0] * b[0] + a[1] * b[1]
}

fn sub(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// The longest run of `idx` sorted along `dir` whose gaps are at most `max_gap`.
fn longest_run(trees: &[RowTree], idx: &[usize], dir: [f32; 2], max_gap: f32) -> Vec<usize> {
    let mut sorted = idx.to_vec();
    sorted.sort_by(|&a, &b| dot(trees[a].xy, dir).total_cmp(&dot(trees[b].xy, dir)));
    let (mut best, mut start) = ((0, 0), 0);
    for i in 1..=sorted.len() {
        let split = i == sorted.len() || dot(sub(trees[sorted[i]].xy, trees[sorted[i - 1]].xy), dir) > max_gap;
        if split {
            if i - start > best.1 - best.0 {
                best = (start, i);
            }
            start = i;
        }
    }
    sorted[best.0..best.1].to_vec()
}

/// Local direction at the end of `run` (last up to five trees), unit.
fn end_direction(trees: &[RowTree], run: &[usize]) -> [f32; 2] {
    let n = run.len();
    let k = n.min(5);
    let (a, b) = (trees[run[n - k]].xy, trees[run[n - 1]].xy);
    let d = sub(b, a);
    let len = d[0].hypot(d[1]).max(1e-6);
    [d[0] / len, d[1] / len]
}

/// Median distance between neighbouring trees of `run` (in order).
fn median_step(trees: &[RowTree], run: &[usize]) -> f32 {
    let steps: Vec<f32> = run.windows(2).map(|w| {
        let d = sub(trees[w[1]].xy, trees[w[0]].xy);
        d[0].hypot(d[1])
    }).collect();
    median(steps).unwrap_or(0.0)
}

/// Grows `run` at both ends by tracking the next tree ahead; the largest
/// gap is `max_gap_m` or 4.5 tree steps, whichever is longer.
fn track(trees: &[RowTree], run: &mut Vec<usize>, assigned: &mut [bool], p: &RowParams) {
    for _end in 0..2 {
        loop {
            let dir = end_direction(trees, run);
            let Some(&last) = run.last() else { break };
            let e = trees[last].xy;
            let max_gap = p.max_gap_m.max(4.5 * median_step(trees, run));
            let mut best: Option<(f32, usize)> = None;
            for (i, t) in trees.iter().enumerate() {
                if assigned[i] {
                    continue;
                }
                let d = sub(t.xy, e);
                let along = dot(d, dir);
                let lateral = (d[0] * dir[1] - d[1] * dir[0]).abs();
                if along > 0.05 && along <= max_gap && lateral <= p.line_tolerance_m + 0.12 * along {
                    let score = along + 3.0 * lateral;
                    if best.is_none_or(|(s, _)| score < s) {
                        best = Some((score, i));
                    }
                }
            }
            let Some((_, i)) = best else { break };
            assigned[i] = true;
            run.push(i);
        }
        run.reverse();
    }
}

/// Step 2: merge rows that continue each other along one line.
fn merge_collinear(trees: &[RowTree], mut groups: Vec<Vec<usize>>, p: &RowParams) -> Vec<Vec<usize>> {
    let mut merged = true;
    while merged {
        merged = false;
        'outer: for a in 0..groups.len() {
            for b in 0..groups.len() {
                if a == b {
                    continue;
                }
                let (ga, gb) = (&groups[a], &groups[b]);
                let dir = end_direction(trees, ga);
                let (Some(&ea), Some(&sb)) = (ga.last(), gb.first()) else { continue };
                let d = sub(trees[sb].xy, trees[ea].xy);
                let along = dot(d, dir);
                let lateral = (d[0] * dir[1] - d[1] * dir[0]).abs();
                let dir_b = end_direction(trees, &gb.iter().rev().copied().collect::<Vec<_>>());
                let aligned = dot(dir, [-dir_b[0], -dir_b[1]]) > 0.95;
                if along > 0.0 && along <= 3.0 * p.max_gap_m && lateral <= p.line_tolerance_m + 0.05 * along && aligned {
                    let tail = groups.remove(b);
                    let a = if b < a { a - 1 } else { a };
                    groups[a].extend(tail);
                    merged = true;
                    break 'outer;
                }
            }
        }
    }
    groups
}

/// Step 2 also: trees left over past a long gap (too few for a row of
/// their own) join the row whose end they continue.
fn attach_stragglers(trees: &[RowTree], groups: &mut [Vec<usize>], p: &RowParams) {
    let mut taken = vec![false; trees.len()];
    for g in groups.iter() {
        for &i in g {
            taken[i] = true;
        }
    }
    let mut changed = true;
    while changed {
        changed = false;
        for g in groups.iter_mut() {
            for _end in 0..2 {
                let dir = end_direction(trees, g);
                let Some(&last) = g.last() else { continue };
                let e = trees[last].xy;
                let best = (0..trees.len())
                    .filter(|&i| !taken[i])
                    .filter_map(|i| {
                        let d = sub(trees[i].xy, e);
                        let along = dot(d, dir);
                        let lateral = (d[0] * dir[1] - d[1] * dir[0]).abs();
                        (along > 0.05 && along <= 3.0 * p.max_gap_m && lateral <= p.line_tolerance_m + 0.05 * along).then_some((along, i))
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                if let Some((_, i)) = best {
                    taken[i] = true;
                    g.push(i);
                    changed = true;
                }
                g.reverse();
            }
        }
    }
}

/// Step 2 also: a short group lying on another row, between that row's
/// ends (trees the row's tracking stepped over), joins that row.
fn absorb_fragments(trees: &[RowTree], groups: &mut Vec<Vec<usize>>, p: &RowParams) {
    let tol = 1.5 * p.line_tolerance_m;
    let mut k = 0;
    while k < groups.len() {
        let host = (0..groups.len()).filter(|&h| h != k && groups[h].len() > groups[k].len()).find(|&h| {
            let line: Vec<[f32; 2]> = groups[h].iter().map(|&i| trees[i].xy).collect();
            let total: f32 = line.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
            groups[k].iter().all(|&i| {
                let (s, foot) = crate::graph::build_project(&line, trees[i].xy);
                let d = (trees[i].xy[0] - foot[0]).hypot(trees[i].xy[1] - foot[1]);
                d <= tol && s > 1e-3 && s < total - 1e-3
            })
        });
        let Some(h) = host else {
            k += 1;
            continue;
        };
        let frag = groups.remove(k);
        let h = if h > k { h - 1 } else { h };
        let g = &mut groups[h];
        g.extend(frag);
        let (Some(&a), Some(&b)) = (g.first(), g.last()) else { continue };
        let dir = sub(trees[b].xy, trees[a].xy);
        g.sort_by(|&x, &y| dot(trees[x].xy, dir).total_cmp(&dot(trees[y].xy, dir)));
        k = 0;
    }
}

/// Steps 3 to 5: orient, order, fit polylines, lay out corridors.
fn assemble(trees: &[RowTree], mut groups: Vec<Vec<usize>>, grid: Option<&Occupancy>, p: &RowParams) -> RowMap {
    // Axial mean direction (doubled angles).
    let (mut sx, mut sy) = (0.0f32, 0.0f32);
    for g in &groups {
        let (Some(&a), Some(&b)) = (g.first(), g.last()) else { continue };
        let d = sub(trees[b].xy, trees[a].xy);
        let ang = 2.0 * d[1].atan2(d[0]);
        let w = d[0].hypot(d[1]);
        sx += w * ang.cos();
        sy += w * ang.sin();
    }
    let ang = 0.5 * sy.atan2(sx);
    let dir = [ang.cos(), ang.sin()];
    let normal = [-dir[1], dir[0]];
    for g in &mut groups {
        g.sort_by(|&a, &b| dot(trees[a].xy, dir).total_cmp(&dot(trees[b].xy, dir)));
    }
    #[expect(clippy::cast_precision_loss, reason = "tree counts")]
    let offset = |g: &Vec<usize>| g.iter().map(|&i| dot(trees[i].xy, normal)).sum::<f32>() / g.len() as f32;
    groups.sort_by(|a, b| offset(a).total_cmp(&offset(b)));
    let mut tree_rows = vec![None; trees.len()];
    let rows: Vec<TreeRow> = groups
        .iter()
        .enumerate()
        .map(|(k, g)| {
            #[expect(clippy::cast_possible_truncation, reason = "row counts fit u32")]
            let id = k as u32;
            for &i in g {
                tree_rows[i] = Some(id);
            }
            #[expect(clippy::cast_precision_loss, reason = "tree counts")]
            let mean_crown_m = g.iter().map(|&i| trees[i].crown_diameter_m).sum::<f32>() / g.len() as f32;
            TreeRow { id, polyline: smooth(g.iter().map(|&i| trees[i].xy).collect()), tree_ids: g.iter().map(|&i| trees[i].id).collect(), mean_crown_m }
        })
        .collect();
    let gaps: Vec<f32> = rows.windows(2).map(|w| row_distance(&w[0].polyline, &w[1].polyline)).collect();
    let spacing_m = median(gaps.clone());
    let corridors = corridors(&rows, &gaps, spacing_m, dir, grid, p);
    RowMap { direction: dir, rows, spacing_m, corridors, tree_rows }
}

/// Moving average of three with the ends kept.
fn smooth(pts: Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    if pts.len() < 3 {
        return pts;
    }
    let n = pts.len();
    let mut out = Vec::with_capacity(n);
    out.push(pts[0]);
    for i in 1..n - 1 {
        out.push([(pts[i - 1][0] + pts[i][0] + pts[i + 1][0]) / 3.0, (pts[i - 1][1] + pts[i][1] + pts[i + 1][1]) / 3.0]);
    }
    out.push(pts[n - 1]);
    out
}

fn median(mut v: Vec<f32>) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[v.len() / 2])
}

/// Distance from a point to a segment.
#[must_use]
pub fn seg_dist(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 0.0 { (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
    (p[0] - q[0]).hypot(p[1] - q[1])
}

/// Distance from a point to a polyline (a single point counts as a polyline).
#[must_use]
pub fn polyline_dist(p: [f32; 2], line: &[[f32; 2]]) -> f32 {
    match line {
        [] => f32::INFINITY,
        [a] => (p[0] - a[0]).hypot(p[1] - a[1]),
        _ => line.windows(2).map(|w| seg_dist(p, w[0], w[1])).fold(f32::INFINITY, f32::min),
    }
}

/// Distance from a point to a polyline extended at both ends along its end
/// segments (a single point counts as a point).
fn extended_dist(p: [f32; 2], line: &[[f32; 2]]) -> f32 {
    let n = line.len();
    if n < 2 {
        return polyline_dist(p, line);
    }
    let mut best = f32::INFINITY;
    for (i, w) in line.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let ab = sub(b, a);
        let l2 = dot(ab, ab);
        let mut t = if l2 > 0.0 { dot(sub(p, a), ab) / l2 } else { 0.0 };
        if i > 0 {
            t = t.max(0.0);
        }
        if i + 2 < n {
            t = t.min(1.0);
        }
        let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
        best = best.min((p[0] - q[0]).hypot(p[1] - q[1]));
    }
    best
}

/// Whether `p` lies past either end of `line` (beyond the perpendicular at
/// the end vertex, along the end segment).
fn past_ends(p: [f32; 2], line: &[[f32; 2]]) -> bool {
    let n = line.len();
    if n < 2 {
        return false;
    }
    dot(sub(p, line[0]), sub(line[0], line[1])) > 0.0 || dot(sub(p, line[n - 1]), sub(line[n - 1], line[n - 2])) > 0.0
}

/// Median over `a`'s vertices of the distance to `b`, where they overlap.
fn row_distance(a: &[[f32; 2]], b: &[[f32; 2]]) -> f32 {
    let mut d: Vec<f32> = a.iter().map(|&p| polyline_dist(p, b)).collect();
    d.extend(b.iter().map(|&p| polyline_dist(p, a)));
    d.sort_by(f32::total_cmp);
    // The smallest half: vertices beside the other row, not past its end.
    d[d.len() / 4]
}

/// The point offset from `p` by `d` along `n`.
fn offset(p: [f32; 2], n: [f32; 2], d: f32) -> [f32; 2] {
    [p[0] + n[0] * d, p[1] + n[1] * d]
}

/// Unit normal (left) of `line` near vertex `i`.
fn normal_at(line: &[[f32; 2]], i: usize, fallback: [f32; 2]) -> [f32; 2] {
    let (a, b) = (line[i.saturating_sub(1)], line[(i + 1).min(line.len() - 1)]);
    let d = sub(b, a);
    let l = d[0].hypot(d[1]);
    if l < 1e-6 { fallback } else { [-d[1] / l, d[0] / l] }
}

fn corridors(rows: &[TreeRow], gaps: &[f32], spacing: Option<f32>, dir: [f32; 2], grid: Option<&Occupancy>, p: &RowParams) -> Vec<Corridor> {
    let normal = [-dir[1], dir[0]];
    let half = 0.5 * spacing.unwrap_or(4.0);
    let mut out = Vec::with_capacity(rows.len() + 1);
    for k in 0..=rows.len() {
        let right = k.checked_sub(1).map(|r| &rows[r]);
        let left = rows.get(k);
        let mut pts: Vec<[f32; 2]> = Vec::new();
        // Each bounding row's vertices, moved halfway to the other row (or half a spacing out).
        for (row, other, sign) in [(right, left, 1.0f32), (left, right, -1.0)] {
            let Some(row) = row else { continue };
            for (i, &v) in row.polyline.iter().enumerate() {
                let n = normal_at(&row.polyline, i, normal);
                let n = [n[0] * sign, n[1] * sign];
                // Halfway across to the other row beside it; past the other
                // row's ends, half a row spacing out. (Not midway to the other
                // row's line extended: rows curve, so a long extension drifts
                // towards this row and would put the centre line in its crowns.)
                let d = other.map_or(half, |o| {
                    let d = extended_dist(v, &o.polyline);
                    if d < 3.0 * half && !past_ends(v, &o.polyline) { 0.5 * d } else { half }
                });
                pts.push(offset(v, n, d));
            }
        }
        pts.sort_by(|a, b| dot(*a, dir).total_cmp(&dot(*b, dir)));
        let mut centreline = thin(&pts, 1.0);
        let (Some(&first), Some(&last)) = (centreline.first(), centreline.last()) else { continue };
        let start = offset(first, dir, -p.corridor_overhang_m);
        let end = offset(last, dir, p.corridor_overhang_m);
        centreline.insert(0, start);
        centreline.push(end);
        let crowns = 0.5 * (right.map_or(0.0, |r| r.mean_crown_m) + left.map_or(0.0, |r| r.mean_crown_m));
        let between = match (k.checked_sub(1).and_then(|r| gaps.get(r)), left.is_some() && right.is_some()) {
            (Some(&g), true) => g,
            _ => 2.0 * half,
        };
        let width_m = (between - crowns).max(0.0);
        let head = |pt: [f32; 2], out_dir: [f32; 2]| {
            let outward = out_dir[1].atan2(out_dir[0]);
            CorridorEnd { point: pt, outward, headland_depth_m: grid.map_or(HEADLAND_PROBE_M, |g| g.free_run(pt[0], pt[1], outward, HEADLAND_PROBE_M)) }
        };
        let d0 = unit(sub(centreline[0], centreline[1.min(centreline.len() - 1)]), [-dir[0], -dir[1]]);
        let n = centreline.len();
        let d1 = unit(sub(centreline[n - 1], centreline[n.saturating_sub(2)]), dir);
        let ends = [head(start, d0), head(end, d1)];
        #[expect(clippy::cast_possible_truncation, reason = "row counts fit u32")]
        out.push(Corridor { id: k as u32, right_row: right.map(|r| r.id), left_row: left.map(|r| r.id), centreline, width_m, ends });
    }
    out
}

fn unit(d: [f32; 2], fallback: [f32; 2]) -> [f32; 2] {
    let l = d[0].hypot(d[1]);
    if l < 1e-6 { fallback } else { [d[0] / l, d[1] / l] }
}

/// Keeps points at least `step` apart along the sequence, averaging clusters.
fn thin(pts: &[[f32; 2]], step: f32) -> Vec<[f32; 2]> {
    let mut out: Vec<[f32; 2]> = Vec::new();
    let mut acc = ([0.0f32; 2], 0.0f32);
    for &p in pts {
        if acc.1 > 0.0 {
            let m = [acc.0[0] / acc.1, acc.0[1] / acc.1];
            if (p[0] - m[0]).hypot(p[1] - m[1]) >= step {
                out.push(m);
                acc = ([0.0; 2], 0.0);
            }
        }
        acc.0[0] += p[0];
        acc.0[1] += p[1];
        acc.1 += 1.0;
    }
    if acc.1 > 0.0 {
        out.push([acc.0[0] / acc.1, acc.0[1] / acc.1]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_trees(rows: usize, per_row: usize, spacing: f32, along: f32, heading: f32) -> Vec<RowTree> {
        let (s, c) = heading.sin_cos();
        let mut out = Vec::new();
        for r in 0..rows {
            for k in 0..per_row {
                let (u, v) = (k as f32 * along, r as f32 * spacing);
                out.push(RowTree { id: out.len() as u32, xy: [u * c - v * s, u * s + v * c], crown_diameter_m: 2.0 });
            }
        }
        out
    }

    #[test]
    fn no_trees_is_an_error() {
        assert_eq!(find_rows(&[], None, &RowParams::default()), Err(RowError::NoTrees));
    }

    #[test]
    fn a_regular_grid_gives_its_rows_in_order() {
        let trees = grid_trees(5, 12, 5.0, 3.0, 0.3);
        let m = find_rows(&trees, None, &RowParams::default()).expect("rows");
        assert_eq!(m.rows.len(), 5);
        assert!((m.spacing_m.expect("spacing") - 5.0).abs() < 0.05);
        assert_eq!(m.corridors.len(), 6);
        for (k, r) in m.rows.iter().enumerate() {
            assert_eq!(r.tree_ids.len(), 12);
            assert!(r.tree_ids.iter().all(|&id| id as usize / 12 == k), "row {k}: {:?}", r.tree_ids);
        }
    }

    #[test]
    fn scattered_trees_have_no_rows() {
        let trees: Vec<RowTree> = [[0.0, 0.0], [7.3, 2.1], [3.3, 9.7], [12.0, 4.4], [1.1, 15.0], [9.9, 13.2]]
            .iter()
            .enumerate()
            .map(|(i, &xy)| RowTree { id: i as u32, xy, crown_diameter_m: 2.0 })
            .collect();
        assert_eq!(find_rows(&trees, None, &RowParams::default()), Err(RowError::NoRows { trees: 6 }));
    }
}
