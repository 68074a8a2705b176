//! What the three heads are taught and how their outputs become boxes:
//! scale assignment, targets, the loss, peak decoding and non-maximum
//! suppression.
//!
//! # Scale assignment
//! A tree goes to every head whose size range holds the longer side of its
//! box (ranges overlap, so a tree near a boundary teaches two heads):
//! stride 4 (0.31 m cells at 10 m / 128) for sides below 3 m, stride 8 for
//! 2.5 to 5.5 m, stride 16 from 4.5 m. Trellis and greenhouse trees, 1 to
//! 2.2 m across and a metre apart, thus live on the finest grid, where two
//! of them never share a cell.
//!
//! # Targets and loss (CenterNet's, per head)
//! - Centre heat map: a Gaussian around the cell holding the box centre,
//!   sigma 0.15 of the box side in cells (at least 0.6); penalty-reduced focal
//!   loss (alpha 2, beta 4).
//! - At the centre cell only: L1 on the centre's offset inside the cell and on
//!   the log of the box sides in metres.
//!
//! Every term is divided by the number of centres over all heads.

use burn::prelude::*;
use burn::tensor::activation::{log_sigmoid, sigmoid};

use super::net::{HEAD_CHANNELS, HEAD_STRIDES};
use super::{BevBox, Detection};

/// Longer-side ranges `[min, max)` in metres per head.
pub const SCALE_RANGES_M: [[f32; 2]; 3] = [[0.0, 3.0], [2.5, 5.5], [4.5, f32::INFINITY]];

/// Targets of one head for a batch, flat in `[batch, channel, row, col]` order.
#[derive(Debug, Clone)]
pub struct HeadTargets {
    /// Cells per side of this head.
    pub cells: usize,
    /// Heat map, `[batch, 1, cells, cells]`.
    pub heat: Vec<f32>,
    /// 1 at centre cells, `[batch, 1, cells, cells]`.
    pub mask: Vec<f32>,
    /// Offset x, offset y, ln side x, ln side y, `[batch, 4, cells, cells]`.
    pub reg: Vec<f32>,
    /// Centres.
    pub positives: usize,
}

/// Builds the three heads' targets for a batch of tiles. `boxes[b]` are
/// tile `b`'s trees in metres from the tile's origin (x along columns, y along
/// rows); only boxes whose centre lies in the tile count.
#[must_use]
pub fn targets(boxes: &[Vec<BevBox>], grid_cells: usize, tile_size_m: f32) -> [HeadTargets; 3] {
    let batch = boxes.len();
    std::array::from_fn(|s| {
        let cells = grid_cells / HEAD_STRIDES[s];
        let cell_m = tile_size_m / cells as f32;
        let plane = cells * cells;
        let mut t = HeadTargets {
            cells,
            heat: vec![0.0; batch * plane],
            mask: vec![0.0; batch * plane],
            reg: vec![0.0; batch * 4 * plane],
            positives: 0,
        };
        for (b, tile_boxes) in boxes.iter().enumerate() {
            for bx in tile_boxes {
                let side = (bx.max[0] - bx.min[0]).max(bx.max[1] - bx.min[1]);
                let [lo, hi] = SCALE_RANGES_M[s];
                if !(side >= lo && side < hi) {
                    continue;
                }
                let (cx, cy) = ((bx.min[0] + bx.max[0]) / 2.0 / cell_m, (bx.min[1] + bx.max[1]) / 2.0 / cell_m);
                if !(cx >= 0.0 && cy >= 0.0 && cx < cells as f32 && cy < cells as f32) {
                    continue;
                }
                #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "checked inside the grid")]
                let (col, row) = (cx as usize, cy as usize);
                let sigma = (0.15 * side / cell_m).max(0.6);
                #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "small positive radius")]
                let radius = (3.0 * sigma).ceil() as usize;
                for r in row.saturating_sub(radius)..(row + radius + 1).min(cells) {
                    for c in col.saturating_sub(radius)..(col + radius + 1).min(cells) {
                        let (dr, dc) = (r as f32 - row as f32, c as f32 - col as f32);
                        let g = (-(dr * dr + dc * dc) / (2.0 * sigma * sigma)).exp();
                        let k = b * plane + r * cells + c;
                        t.heat[k] = t.heat[k].max(g);
                    }
                }
                let k = b * plane + row * cells + col;
                if t.mask[k] == 0.0 {
                    t.positives += 1;
                }
                t.mask[k] = 1.0;
                let base = b * 4 * plane + row * cells + col;
                t.reg[base] = cx - col as f32;
                t.reg[base + plane] = cy - row as f32;
                t.reg[base + 2 * plane] = (bx.max[0] - bx.min[0]).max(0.05).ln();
                t.reg[base + 3 * plane] = (bx.max[1] - bx.min[1]).max(0.05).ln();
            }
        }
        t
    })
}

/// The loss of one batch: the heads' outputs against their targets.
#[must_use]
pub fn loss(outputs: [Tensor<4>; 3], targets: &[HeadTargets; 3], device: &Device) -> Tensor<1> {
    let positives: usize = targets.iter().map(|t| t.positives).sum();
    #[expect(clippy::cast_precision_loss, reason = "counts are small")]
    let norm = positives.max(1) as f32;
    let mut total: Option<Tensor<1>> = None;
    for (out, t) in outputs.into_iter().zip(targets) {
        let [batch, _, h, w] = out.dims();
        let heat = Tensor::<4>::from_data(TensorData::new(t.heat.clone(), [batch, 1, h, w]), device);
        let mask = Tensor::<4>::from_data(TensorData::new(t.mask.clone(), [batch, 1, h, w]), device);
        let reg_t = Tensor::<4>::from_data(TensorData::new(t.reg.clone(), [batch, 4, h, w]), device);
        let logit = out.clone().narrow(1, 0, 1);
        let reg = out.narrow(1, 1, 4);
        let p = sigmoid(logit.clone()).clamp(1e-4, 1.0 - 1e-4);
        let one_minus_p = p.clone().neg().add_scalar(1.0);
        let pos = log_sigmoid(logit.clone()) * one_minus_p.powi_scalar(2) * mask.clone();
        let neg_weight = heat.neg().add_scalar(1.0).powi_scalar(4) * mask.clone().neg().add_scalar(1.0);
        let neg = log_sigmoid(logit.neg()) * p.powi_scalar(2) * neg_weight;
        let heat_loss = (pos + neg).sum().neg();
        let reg_loss = ((reg - reg_t).abs() * mask).sum();
        let l = (heat_loss + reg_loss).div_scalar(norm);
        total = Some(match total {
            Some(acc) => acc + l,
            None => l,
        });
    }
    total.unwrap_or_else(|| Tensor::zeros([1], device))
}

/// Decodes one tile's head outputs into boxes in metres from the tile origin.
///
/// `outputs[s]` holds this tile's `HEAD_CHANNELS x cells x cells` values of
/// head `s`. A cell is a detection when its score is at least `threshold`
/// and no neighbour in its 3 x 3 window scores higher.
#[must_use]
pub fn decode(outputs: [&[f32]; 3], grid_cells: usize, tile_size_m: f32, threshold: f32) -> Vec<Detection> {
    let mut found = Vec::new();
    for (s, out) in outputs.iter().enumerate() {
        let cells = grid_cells / HEAD_STRIDES[s];
        let plane = cells * cells;
        if out.len() != HEAD_CHANNELS * plane {
            continue;
        }
        let cell_m = tile_size_m / cells as f32;
        let score = |r: usize, c: usize| 1.0 / (1.0 + (-out[r * cells + c]).exp());
        for r in 0..cells {
            for c in 0..cells {
                let v = score(r, c);
                if v < threshold {
                    continue;
                }
                let mut peak = true;
                'window: for rr in r.saturating_sub(1)..(r + 2).min(cells) {
                    for cc in c.saturating_sub(1)..(c + 2).min(cells) {
                        let u = score(rr, cc);
                        // Ties go to the first cell in row order.
                        if u > v || (u == v && (rr, cc) < (r, c)) {
                            peak = false;
                            break 'window;
                        }
                    }
                }
                if !peak {
                    continue;
                }
                let k = r * cells + c;
                let cx = (c as f32 + out[plane + k].clamp(0.0, 1.0)) * cell_m;
                let cy = (r as f32 + out[2 * plane + k].clamp(0.0, 1.0)) * cell_m;
                let (wx, wy) = (out[3 * plane + k].clamp(-3.0, 3.0).exp(), out[4 * plane + k].clamp(-3.0, 3.0).exp());
                found.push(Detection {
                    bev: BevBox { min: [cx - wx / 2.0, cy - wy / 2.0], max: [cx + wx / 2.0, cy + wy / 2.0] },
                    score: v,
                });
            }
        }
    }
    found
}

/// Greedy non-maximum suppression: keeps the best-scoring box and drops every
/// other whose IoU with a kept box exceeds `iou_threshold`. Returns the kept
/// boxes in descending score.
#[must_use]
pub fn nms(detections: Vec<Detection>, iou_threshold: f32) -> Vec<Detection> {
    let rank: Vec<f32> = detections.iter().map(|d| d.score).collect();
    nms_ranked(&detections, &rank, iou_threshold).into_iter().map(|i| detections[i]).collect()
}

/// [`nms`] ranking by `rank[i]` instead of each box's own score; returns
/// the indices kept, best first. Boxes with a non-finite coordinate or rank
/// are dropped. A uniform grid of kept boxes makes it O(n log n) for
/// crown-sized boxes rather than O(n^2).
#[must_use]
pub fn nms_ranked(detections: &[Detection], rank: &[f32], iou_threshold: f32) -> Vec<usize> {
    const CELL: f32 = 4.0;
    let mut order: Vec<usize> = (0..detections.len().min(rank.len()))
        .filter(|&i| detections[i].bev.min.iter().chain(&detections[i].bev.max).all(|v| v.is_finite()) && rank[i].is_finite())
        .collect();
    order.sort_by(|&a, &b| rank[b].total_cmp(&rank[a]));
    let key = |x: f32, y: f32| {
        #[expect(clippy::cast_possible_truncation, reason = "finite coordinates, floor to grid")]
        ((x / CELL).floor() as i64, (y / CELL).floor() as i64)
    };
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = std::collections::HashMap::new();
    let mut kept: Vec<usize> = Vec::new();
    for i in order {
        let d = &detections[i];
        let (a, b) = (key(d.bev.min[0], d.bev.min[1]), key(d.bev.max[0], d.bev.max[1]));
        // Kept boxes are filed by centre; a box reaching this one has its
        // centre within one cell of this one's extent (boxes under 4 m).
        let clash = (a.0 - 2..=b.0 + 2).any(|gx| {
            (a.1 - 2..=b.1 + 2).any(|gy| {
                grid.get(&(gx, gy)).is_some_and(|ids| ids.iter().any(|&k| detections[k].bev.iou(&d.bev) > iou_threshold))
            })
        });
        if clash {
            continue;
        }
        let centre = key((d.bev.min[0] + d.bev.max[0]) / 2.0, (d.bev.min[1] + d.bev.max[1]) / 2.0);
        grid.entry(centre).or_default().push(i);
        kept.push(i);
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_then_decode_round_trip_boxes_of_every_scale() {
        // Ideal head outputs built from the targets decode to the same boxes.
        let boxes = vec![
            BevBox { min: [1.0, 1.2], max: [2.6, 2.9] },  // 1.7 m: stride 4
            BevBox { min: [4.0, 5.0], max: [8.0, 8.5] },  // 4 m: stride 8
            BevBox { min: [0.5, 4.0], max: [5.5, 9.0] },  // 5 m: strides 8 and 16
        ];
        let t = targets(std::slice::from_ref(&boxes), 128, 10.0);
        assert_eq!(t.iter().map(|h| h.positives).collect::<Vec<_>>(), vec![1, 2, 1]);
        let outs: Vec<Vec<f32>> = t
            .iter()
            .map(|h| {
                let plane = h.cells * h.cells;
                let mut o = vec![0.0; HEAD_CHANNELS * plane];
                for k in 0..plane {
                    // Logit: +10 at centres, -10 elsewhere.
                    o[k] = if h.mask[k] > 0.0 { 10.0 } else { -10.0 };
                    for c in 0..4 {
                        o[(c + 1) * plane + k] = h.reg[c * plane + k];
                    }
                }
                o
            })
            .collect();
        let found = nms(decode([&outs[0], &outs[1], &outs[2]], 128, 10.0, 0.5), 0.5);
        assert_eq!(found.len(), 3, "{found:?}");
        for b in &boxes {
            let best = found.iter().map(|d| d.bev.iou(b)).fold(0.0, f32::max);
            assert!(best > 0.99, "box {b:?} decoded at IoU {best}");
        }
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes_and_all_disjoint_ones() {
        let d = |x: f32, s: f32| Detection { bev: BevBox::around(x, 0.0, 2.0), score: s };
        let kept = nms(vec![d(0.0, 0.5), d(0.2, 0.9), d(5.0, 0.3), d(f32::NAN, 1.0)], 0.3);
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0].score, 0.9);
        assert_eq!(kept[1].score, 0.3);
    }
}
