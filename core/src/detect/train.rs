//! Training 3D-ODN on simulator scenes, on the CPU.
//!
//! # Data (the paper's recipe, widened for the maps users bring)
//! Scenes of the chosen families are generated and scanned, their ground
//! found with the product's CSF, and each scan turned into several
//! *variants*: a random fraction of the points kept (log-uniform from
//! [`TrainParams::min_keep`] to 1, so the density channel sees the 30-fold
//! range between downsampled and raw maps), x and y scaled by one random
//! factor ([`TrainParams::xy_scale`]) and z by another (the paper's scaling
//! augmentation; the terrain model is scaled with them, so heights above
//! ground stay exact). Every variant is cut into local maps and encoded as
//! the detector will see it. Validation scenes come from seeds that training
//! never draws.
//!
//! Row directions: a SLAM map's frame is wherever the robot started, and it
//! usually starts along a row, so rows running close to x or y are the common
//! case in real maps. They are also the hard case for axis-aligned boxes:
//! along such a row the box side is the crown's length along the row, which
//! in a trellis hedge is only told by the spacing of its neighbours, while at
//! a slant each side mixes both extents. Uniform headings gave 16 trellis
//! scenes only two within 10 degrees of an axis, both widely spaced, and the
//! boxes of tightly spaced trellis rows along x or y came out far too long
//! (mIoU 0.54 and 0.76 on two such held-out scenes, against 0.87-0.92 on
//! slanted rows). So [`TrainParams::axis_share`] of the structured and
//! trellis training scenes get rows within 10 degrees of x or y. A family
//! named twice in [`TrainParams::families`] gets twice the scenes (with
//! other seeds).
//!
//! At batch time each tile is flipped and rotated by one of the eight
//! symmetries of the square (a transpose and two flips), image and boxes
//! alike; the three channels are invariant under them.
//!
//! # Optimisation
//! AdamW, a linear warm-up then cosine decay of the learning rate, a wall
//! clock budget that ends training early (the best epoch by validation F1,
//! then mIoU, is what is returned).

use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use rand::{RngExt as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use super::head::{decode, loss, nms, targets};
use super::metrics::evaluate;
use super::net::{Odn, OdnConfig};
use super::odn::{WeightsHeader, WEIGHTS_FORMAT};
use super::{BevBox, DetectError, Detection};
use crate::bev::{encode_map, BevParams};
use crate::cloud::PointCloud;
use crate::ground::{classify_ground, CsfParams, TerrainModel};
use crate::synth::{generate_scene, scan, Family, LidarParams, SceneParams};

/// Training settings. The defaults are the shipped model's.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainParams {
    /// Network shape.
    pub config: OdnConfig,
    /// Encoding.
    pub bev: BevParams,
    /// Families trained on; a family named twice gets twice the scenes.
    pub families: Vec<Family>,
    /// Training scenes per family.
    pub scenes_per_family: usize,
    /// Validation scenes per family (other seeds).
    pub val_scenes_per_family: usize,
    /// Variants (density and scale) per training scene.
    pub variants: usize,
    /// Scene side, metres.
    pub scene_size_m: f32,
    /// Smallest fraction of points a variant keeps.
    pub min_keep: f32,
    /// Range of the x and y scale factor of a variant.
    #[serde(default = "legacy_xy_scale")]
    pub xy_scale: [f32; 2],
    /// Share of the structured and trellis training scenes whose rows run
    /// within 10 degrees of x or y (the rest: any direction).
    #[serde(default)]
    pub axis_share: f32,
    /// Train on at most this many local maps, drawn at random from the
    /// scenes' tiles (`None`: all of them). Comparisons between local-map
    /// sizes use it to give every size the same number of local maps from
    /// the same scenes.
    #[serde(default)]
    pub max_tiles: Option<usize>,
    /// Passes over the training tiles (at most).
    pub epochs: usize,
    /// Tiles per step.
    pub batch: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// Wall-clock budget for the whole run, minutes (data included).
    pub max_minutes: f64,
    /// Seed of every random choice.
    pub seed: u64,
    /// Lowest centre score kept when decoding.
    pub threshold: f32,
    /// IoU of suppression.
    pub nms_iou: f32,
}

/// The x and y scale range of records written before the field existed.
fn legacy_xy_scale() -> [f32; 2] {
    [0.9, 1.1]
}

impl TrainParams {
    /// Checks the data settings the random draws depend on.
    ///
    /// # Errors
    /// A message naming the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let [lo, hi] = self.xy_scale;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(format!("xy_scale {:?}: must be two finite factors, 0 < low <= high", self.xy_scale));
        }
        if !(self.min_keep > 0.0 && self.min_keep <= 1.0) {
            return Err(format!("min_keep {}: must be within (0, 1]", self.min_keep));
        }
        if !(0.0..=1.0).contains(&self.axis_share) {
            return Err(format!("axis_share {}: must be within [0, 1]", self.axis_share));
        }
        if self.max_tiles == Some(0) {
            return Err("max_tiles 0: must be at least 1 (or unset for every tile)".into());
        }
        if self.families.is_empty() || self.scenes_per_family == 0 {
            return Err("no training scenes: name a family and at least one scene per family".into());
        }
        Ok(())
    }
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            config: OdnConfig::default(),
            bev: BevParams::default(),
            families: vec![Family::Structured, Family::Trellis, Family::Trellis, Family::Upland, Family::Unstructured],
            scenes_per_family: 13,
            val_scenes_per_family: 3,
            variants: 2,
            scene_size_m: 40.0,
            min_keep: 0.05,
            xy_scale: [0.8, 1.2],
            axis_share: 0.5,
            max_tiles: None,
            epochs: 9,
            batch: 16,
            lr: 2e-3,
            max_minutes: 55.0,
            seed: 7,
            threshold: 0.3,
            nms_iou: 0.45,
        }
    }
}

/// Seeds of validation scenes start here; training seeds stay below it.
pub const VALIDATION_SEED_BASE: u64 = 500_000;

/// One encoded local map and its trees.
#[derive(Debug, Clone)]
pub struct Sample {
    /// `3 x R x R`, channel-major.
    pub image: Vec<f32>,
    /// Trees whose centre lies in the tile, metres from the tile's origin.
    pub boxes: Vec<BevBox>,
    /// The scene's family.
    pub family: Family,
    /// Points per square metre of the variant's map.
    pub density: f32,
}

/// What training reports as it goes.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum TrainEvent {
    /// A scene was generated and encoded.
    Scene {
        /// Scenes done.
        done: usize,
        /// Scenes in all.
        total: usize,
        /// Tiles so far.
        tiles: usize,
    },
    /// A training step finished.
    Step {
        /// Epoch, from 1.
        epoch: usize,
        /// Step within the epoch, from 1.
        step: usize,
        /// Steps per epoch.
        steps: usize,
        /// This batch's loss.
        loss: f32,
    },
    /// An epoch finished and was validated.
    Epoch(EpochRecord),
}

/// One epoch's record.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EpochRecord {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f32,
    /// Validation mIoU over tiles.
    pub val_miou: f32,
    /// Validation F1 at IoU 0.5.
    pub val_f1: f32,
    /// Seconds since the run began.
    pub elapsed_s: f64,
}

/// Scales a terrain model with its cloud.
fn scaled_terrain(t: &TerrainModel, s: f32, sz: f32) -> Option<TerrainModel> {
    let o = t.origin();
    let z = t.heights().iter().map(|v| v * sz).collect();
    TerrainModel::from_grid([o[0] * f64::from(s), o[1] * f64::from(s)], t.resolution() * f64::from(s), t.width(), t.height(), z)
}

/// Generates, scans and encodes one scene into samples (`variants` of them,
/// the first at full density and unit scale when `augment` is false).
///
/// # Errors
/// When the simulator, the ground filter or the encoder refuses.
#[expect(clippy::too_many_arguments, reason = "one call site per use, named arguments read clearly")]
pub fn scene_samples(
    family: Family,
    seed: u64,
    row_heading_deg: Option<f32>,
    size_m: f32,
    variants: usize,
    augment: Option<(f32, [f32; 2])>,
    bev: &BevParams,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Sample>, DetectError> {
    let err = |e: String| DetectError::Weights(format!("training data ({family} seed {seed}): {e}"));
    let scene = generate_scene(&SceneParams { size_m: [size_m, size_m], row_heading_deg, ..SceneParams::new(family, seed) }).map_err(|e| err(e.to_string()))?;
    let voxel = if augment.is_some() { [0.03, 0.05, 0.1][rng.random_range(0..3)] } else { 0.05 };
    let lidar = LidarParams { voxel_m: Some(voxel), ..LidarParams::default() };
    let map = scan(&scene, &lidar).map_err(|e| err(e.to_string()))?;
    let ground = classify_ground(&map.cloud, &CsfParams::default()).map_err(|e| err(e.to_string()))?;
    let mut out = Vec::new();
    for v in 0..variants.max(1) {
        let (keep, s, sz) = match augment {
            Some((min_keep, xy)) if v > 0 => {
                let keep = (rng.random_range(min_keep.ln()..=0.0_f32)).exp();
                (keep, rng.random_range(xy[0]..=xy[1]), rng.random_range(0.85..=1.15_f32))
            }
            _ => (1.0, 1.0, 1.0),
        };
        let (xs, ys, zs) = (map.cloud.x(), map.cloud.y(), map.cloud.z());
        let (mut x, mut y, mut z) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..xs.len() {
            if keep >= 1.0 || rng.random::<f32>() < keep {
                x.push(xs[i] * s);
                y.push(ys[i] * s);
                z.push(zs[i] * sz);
            }
        }
        let cloud = PointCloud::from_columns(x, y, z, None).map_err(|e| err(e.to_string()))?;
        let Some(terrain) = scaled_terrain(&ground.terrain, s, sz) else { continue };
        #[expect(clippy::cast_precision_loss, reason = "point counts")]
        let density = cloud.len() as f32 / (size_m * size_m * s * s);
        let trees: Vec<BevBox> = map
            .truth
            .trees
            .iter()
            .map(|t| BevBox { min: [t.bev_box.min[0] * s, t.bev_box.min[1] * s], max: [t.bev_box.max[0] * s, t.bev_box.max[1] * s] })
            .collect();
        for (tile, grid) in encode_map(&cloud, Some(&terrain), bev)? {
            let boxes = trees
                .iter()
                .filter(|b| tile.contains((b.min[0] + b.max[0]) / 2.0, (b.min[1] + b.max[1]) / 2.0))
                .map(|b| BevBox {
                    min: [b.min[0] - tile.origin[0], b.min[1] - tile.origin[1]],
                    max: [b.max[0] - tile.origin[0], b.max[1] - tile.origin[1]],
                })
                .collect();
            out.push(Sample { image: grid.data().to_vec(), boxes, family, density });
        }
    }
    Ok(out)
}

/// One of the eight symmetries of the square applied to a tile: `t` bit 0
/// flips x, bit 1 flips y, bit 2 swaps x and y (applied last).
fn transform(sample: &Sample, t: u8, cells: usize, size_m: f32, image: &mut [f32]) -> Vec<BevBox> {
    let plane = cells * cells;
    let (fx, fy, tr) = (t & 1 != 0, t & 2 != 0, t & 4 != 0);
    for ch in 0..3 {
        let src = &sample.image[ch * plane..(ch + 1) * plane];
        let dst = &mut image[ch * plane..(ch + 1) * plane];
        for r in 0..cells {
            for c in 0..cells {
                let (mut x, mut y) = (c, r);
                if fx {
                    x = cells - 1 - x;
                }
                if fy {
                    y = cells - 1 - y;
                }
                if tr {
                    std::mem::swap(&mut x, &mut y);
                }
                dst[y * cells + x] = src[r * cells + c];
            }
        }
    }
    sample
        .boxes
        .iter()
        .map(|b| {
            let mut xs = [b.min[0], b.max[0]];
            let mut ys = [b.min[1], b.max[1]];
            if fx {
                xs = [size_m - xs[1], size_m - xs[0]];
            }
            if fy {
                ys = [size_m - ys[1], size_m - ys[0]];
            }
            if tr {
                std::mem::swap(&mut xs, &mut ys);
            }
            BevBox { min: [xs[0], ys[0]], max: [xs[1], ys[1]] }
        })
        .collect()
}

/// Scores detections on many tiles at once: tile `k` is shifted `k x 1 km`
/// along x, so one [`evaluate`] call matches within tiles only.
#[must_use]
pub fn evaluate_tiles(found: &[Vec<Detection>], truth: &[Vec<BevBox>]) -> super::DetectionScores {
    let shift = |k: usize| k as f32 * 1000.0;
    let mut all_found = Vec::new();
    let mut all_truth = Vec::new();
    for (k, (f, t)) in found.iter().zip(truth).enumerate() {
        all_found.extend(f.iter().map(|d| {
            let mut d = *d;
            d.bev.min[0] += shift(k);
            d.bev.max[0] += shift(k);
            d
        }));
        all_truth.extend(t.iter().map(|b| BevBox { min: [b.min[0] + shift(k), b.min[1]], max: [b.max[0] + shift(k), b.max[1]] }));
    }
    evaluate(&all_found, &all_truth, 0.5)
}

/// Runs `model` (in validation mode, on the plain device) on samples and
/// decodes each tile.
#[must_use]
pub fn detect_samples(model: &Odn, samples: &[Sample], config: &OdnConfig, bev: &BevParams, threshold: f32, nms_iou: f32, device: &Device) -> Vec<Vec<Detection>> {
    let r = config.cells;
    let mut out = Vec::with_capacity(samples.len());
    for chunk in samples.chunks(16) {
        let flat: Vec<f32> = chunk.iter().flat_map(|s| s.image.iter().copied()).collect();
        let x = Tensor::<4>::from_data(TensorData::new(flat, [chunk.len(), 3, r, r]), device);
        let heads = model.forward(x);
        let per_head: Vec<Vec<f32>> = heads.into_iter().map(|t| t.into_data().try_to_vec::<f32>().unwrap_or_default()).collect();
        for b in 0..chunk.len() {
            let slices: Vec<&[f32]> = (0..3)
                .map(|s| {
                    let n = per_head[s].len() / chunk.len();
                    &per_head[s][b * n..(b + 1) * n]
                })
                .collect();
            out.push(nms(decode([slices[0], slices[1], slices[2]], r, bev.tile_size_m, threshold), nms_iou));
        }
    }
    out
}

/// Trains a network. `report` hears every scene, step and epoch.
///
/// # Errors
/// When the data cannot be made or the configuration is invalid.
pub fn train(params: &TrainParams, report: &mut dyn FnMut(&TrainEvent)) -> Result<(Odn, WeightsHeader), DetectError> {
    params.config.validate().map_err(DetectError::Weights)?;
    params.validate().map_err(DetectError::Weights)?;
    if params.config.cells != params.bev.cells {
        return Err(DetectError::Weights(format!("network takes {} cells, encoding makes {}", params.config.cells, params.bev.cells)));
    }
    let start = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let total = params.families.len() * (params.scenes_per_family + params.val_scenes_per_family);
    let (mut train_set, mut val_set) = (Vec::new(), Vec::new());
    let mut done = 0;
    let augment = Some((params.min_keep, params.xy_scale));
    for (fi, &family) in params.families.iter().enumerate() {
        for k in 0..params.scenes_per_family {
            let seed = params.seed * 1000 + (fi * 100 + k) as u64;
            #[expect(clippy::cast_precision_loss, reason = "scene counts")]
            let near_axis = matches!(family, Family::Structured | Family::Trellis) && (k as f32 + 0.5) < params.axis_share * params.scenes_per_family as f32;
            let heading = near_axis.then(|| if rng.random_bool(0.5) { 0.0 } else { 90.0 } + rng.random_range(-10.0..=10.0_f32));
            train_set.extend(scene_samples(family, seed, heading, params.scene_size_m, params.variants, augment, &params.bev, &mut rng)?);
            done += 1;
            report(&TrainEvent::Scene { done, total, tiles: train_set.len() + val_set.len() });
        }
        for k in 0..params.val_scenes_per_family {
            let seed = VALIDATION_SEED_BASE + (fi * 100 + k) as u64;
            val_set.extend(scene_samples(family, seed, None, params.scene_size_m, 1, None, &params.bev, &mut rng)?);
            done += 1;
            report(&TrainEvent::Scene { done, total, tiles: train_set.len() + val_set.len() });
        }
    }
    if let Some(cap) = params.max_tiles.filter(|&cap| cap < train_set.len()) {
        // A random subset, the same for every run with this seed and data.
        for i in (1..train_set.len()).rev() {
            train_set.swap(i, rng.random_range(0..=i));
        }
        train_set.truncate(cap);
    }
    let data_s = start.elapsed().as_secs_f64();

    let plain = Device::flex();
    let device = plain.clone().autodiff();
    let mut model = Odn::new(&params.config, &device);
    let mut optim = AdamWConfig::new().with_weight_decay(1e-4).init();
    let r = params.config.cells;
    let steps = train_set.len().div_ceil(params.batch.max(1));
    let total_steps = (steps * params.epochs).max(1);
    let warmup = (total_steps / 20).max(1);
    let mut best: Option<(Odn, EpochRecord)> = None;
    let mut history = Vec::new();
    let mut order: Vec<usize> = (0..train_set.len()).collect();
    let mut global = 0usize;
    let mut image = vec![0.0_f32; 3 * r * r];
    'epochs: for epoch in 1..=params.epochs {
        for i in (1..order.len()).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let mut loss_sum = 0.0_f64;
        let mut loss_n = 0usize;
        for (step, batch) in order.chunks(params.batch.max(1)).enumerate() {
            let mut flat = Vec::with_capacity(batch.len() * 3 * r * r);
            let mut boxes = Vec::with_capacity(batch.len());
            for &i in batch {
                let t: u8 = rng.random_range(0..8);
                boxes.push(transform(&train_set[i], t, r, params.bev.tile_size_m, &mut image));
                flat.extend_from_slice(&image);
            }
            let x = Tensor::<4>::from_data(TensorData::new(flat, [batch.len(), 3, r, r]), &device);
            let t = targets(&boxes, r, params.bev.tile_size_m);
            let l = loss(model.forward(x), &t, &device);
            let value = l.clone().into_data().try_to_vec::<f32>().ok().and_then(|v| v.first().copied()).unwrap_or(f32::NAN);
            let grads = GradientsParams::from_grads(l.backward(), &model);
            #[expect(clippy::cast_precision_loss, reason = "step counts")]
            let lr = if global < warmup {
                params.lr * (global + 1) as f64 / warmup as f64
            } else {
                let p = (global - warmup) as f64 / (total_steps - warmup).max(1) as f64;
                params.lr * 0.5 * (1.0 + (std::f64::consts::PI * p).cos()) + 1e-5
            };
            model = optim.step(lr, model, grads);
            global += 1;
            if value.is_finite() {
                loss_sum += f64::from(value);
                loss_n += 1;
            }
            report(&TrainEvent::Step { epoch, step: step + 1, steps, loss: value });
            if start.elapsed().as_secs_f64() > params.max_minutes * 60.0 {
                // Out of time: validate what we have and stop.
                let rec = validate(&model, &val_set, params, &plain, epoch, loss_sum, loss_n, start);
                report(&TrainEvent::Epoch(rec.clone()));
                history.push(rec.clone());
                if best.as_ref().is_none_or(|(_, b)| better(&rec, b)) {
                    best = Some((model.valid(), rec));
                }
                break 'epochs;
            }
        }
        let rec = validate(&model, &val_set, params, &plain, epoch, loss_sum, loss_n, start);
        report(&TrainEvent::Epoch(rec.clone()));
        history.push(rec.clone());
        if best.as_ref().is_none_or(|(_, b)| better(&rec, b)) {
            best = Some((model.valid(), rec));
        }
    }
    let Some((model, best_rec)) = best else { return Err(DetectError::Weights("no epoch ran".into())) };
    let header = WeightsHeader {
        format: WEIGHTS_FORMAT.into(),
        config: params.config.clone(),
        bev: params.bev,
        threshold: params.threshold,
        nms_iou: params.nms_iou,
        training: serde_json::json!({
            "params": params,
            "train_tiles": train_set.len(),
            "val_tiles": val_set.len(),
            "data_seconds": data_s,
            "total_seconds": start.elapsed().as_secs_f64(),
            "best_epoch": best_rec,
            "epochs": history,
        }),
    };
    Ok((model, header))
}

fn better(a: &EpochRecord, b: &EpochRecord) -> bool {
    (a.val_f1, a.val_miou) > (b.val_f1, b.val_miou)
}

#[expect(clippy::too_many_arguments, reason = "private helper of train")]
fn validate(model: &Odn, val: &[Sample], p: &TrainParams, plain: &Device, epoch: usize, loss_sum: f64, loss_n: usize, start: Instant) -> EpochRecord {
    let m = model.valid();
    let found = detect_samples(&m, val, &p.config, &p.bev, p.threshold, p.nms_iou, plain);
    let truth: Vec<Vec<BevBox>> = val.iter().map(|s| s.boxes.clone()).collect();
    let s = evaluate_tiles(&found, &truth);
    #[expect(clippy::cast_possible_truncation, clippy::cast_precision_loss, reason = "a mean for the log")]
    let loss = (loss_sum / loss_n.max(1) as f64) as f32;
    EpochRecord { epoch, loss, val_miou: s.miou, val_f1: s.f1, elapsed_s: start.elapsed().as_secs_f64() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eight_symmetries_move_pixels_and_boxes_together() {
        // A single lit pixel inside a box stays inside the transformed box.
        let cells = 16;
        let size = 10.0;
        let mut image = vec![0.0; 3 * cells * cells];
        let (r, c) = (3, 11);
        image[r * cells + c] = 1.0;
        let cell = size / cells as f32;
        let b = BevBox { min: [c as f32 * cell, r as f32 * cell], max: [(c + 1) as f32 * cell, (r + 1) as f32 * cell] };
        let sample = Sample { image, boxes: vec![b], family: Family::Structured, density: 1.0 };
        let mut out = vec![0.0; 3 * cells * cells];
        for t in 0..8 {
            let boxes = transform(&sample, t, cells, size, &mut out);
            let k = out.iter().position(|&v| v == 1.0).expect("pixel moved, not lost");
            let (rr, cc) = (k / cells, k % cells);
            let (x, y) = ((cc as f32 + 0.5) * cell, (rr as f32 + 0.5) * cell);
            let nb = boxes[0];
            assert!(x > nb.min[0] && x < nb.max[0] && y > nb.min[1] && y < nb.max[1], "t={t}: pixel ({x},{y}) outside {nb:?}");
        }
    }

    #[test]
    fn bad_data_settings_are_refused_before_any_work() {
        assert!(TrainParams::default().validate().is_ok());
        for bad in [
            TrainParams { xy_scale: [1.2, 0.8], ..TrainParams::default() },
            TrainParams { xy_scale: [0.0, 1.0], ..TrainParams::default() },
            TrainParams { xy_scale: [f32::NAN, 1.0], ..TrainParams::default() },
            TrainParams { axis_share: 1.5, ..TrainParams::default() },
            TrainParams { min_keep: 0.0, ..TrainParams::default() },
            TrainParams { families: Vec::new(), ..TrainParams::default() },
            TrainParams { max_tiles: Some(0), ..TrainParams::default() },
        ] {
            let Err(err) = train(&bad, &mut |_| {}) else { panic!("{bad:?} was accepted") };
            assert!(matches!(err, DetectError::Weights(_)), "{err}");
        }
    }

    #[test]
    fn max_tiles_caps_the_local_maps_trained_on() {
        // One 30 m scene cut into 5 m maps sliding 3 m (81 tiles), a tiny
        // network: the cap leaves 3 tiles, so one epoch is 2 steps of 2.
        let p = TrainParams {
            config: OdnConfig { cells: 32, stem: 4, widths: [4, 4, 4], blocks: [1, 1, 1], neck: 4 },
            bev: BevParams { tile_size_m: 5.0, stride_m: 3.0, cells: 32, ..BevParams::default() },
            families: vec![Family::Structured],
            scenes_per_family: 1,
            val_scenes_per_family: 1,
            variants: 1,
            scene_size_m: 30.0,
            max_tiles: Some(3),
            epochs: 1,
            batch: 2,
            ..TrainParams::default()
        };
        let (mut scene_tiles, mut steps) = (0, Vec::new());
        let (_, header) = train(&p, &mut |e| match e {
            TrainEvent::Scene { done: 1, tiles, .. } => scene_tiles = *tiles,
            TrainEvent::Step { step, steps: n, .. } => steps.push((*step, *n)),
            _ => {}
        })
        .expect("tiny run");
        assert!(scene_tiles > 3, "the scene gave only {scene_tiles} tiles");
        assert_eq!(header.training["train_tiles"], 3);
        assert_eq!(steps, [(1, 2), (2, 2)]);
    }

    #[test]
    fn records_without_the_new_fields_read_as_what_they_trained_with() {
        let mut v = serde_json::to_value(TrainParams::default()).expect("serialise");
        let o = v.as_object_mut().expect("object");
        o.remove("xy_scale");
        o.remove("axis_share");
        o.remove("max_tiles");
        let p: TrainParams = serde_json::from_value(v).expect("old record");
        assert_eq!((p.xy_scale, p.axis_share, p.max_tiles), ([0.9, 1.1], 0.0, None));
    }
}
