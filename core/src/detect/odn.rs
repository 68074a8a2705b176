//! The 3D-ODN detector as the product runs it: weights loaded and checked,
//! the map cut into local maps and encoded, the network run on batches of
//! tiles, boxes decoded per tile, mapped back to the map and suppressed
//! across overlapping tiles.
//!
//! # Weights file
//! `ORCHODN1`, then the byte length of a JSON header (u32, little endian),
//! the header ([`WeightsHeader`]: format version, network shape, encoding,
//! decoding thresholds, training metrics), the byte length (u64) and FNV-1a
//! 64 hash of the tensor payload, then the payload (burn's burnpack). A
//! missing file, a truncated one, a corrupt one or one for another network
//! shape is refused at load with a sentence that says which.
//!
//! # Across tiles
//! Tiles overlap by a canopy diameter (10 m every 8 m), so a tree near a
//! border is seen twice. Each tile keeps the boxes whose centre lies in it;
//! a box whose centre lies within [`BORDER_MARGIN_M`] of an inner tile edge
//! (one that another tile continues) has its score lowered by
//! [`BORDER_PENALTY`] for ranking, since that tile saw only part of the crown;
//! then one greedy non-maximum suppression over the whole map keeps one box
//! per tree.

use std::path::Path;

use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};
use burn::tensor::Bytes;

use super::head::{decode, nms_ranked};
use super::net::{Odn, OdnConfig, HEAD_CHANNELS, HEAD_STRIDES};
use super::{DetectError, Detection, TreeDetector};
use crate::bev::{encode_map, BevParams, Tile};
use crate::cloud::PointCloud;
use crate::ground::TerrainModel;

/// The header's format tag.
pub const WEIGHTS_FORMAT: &str = "orchard-odn/1";
const MAGIC: &[u8; 8] = b"ORCHODN1";
/// Largest header accepted, bytes.
const MAX_HEADER: usize = 1 << 20;
/// Distance from an inner tile edge within which a box counts as cut, metres.
pub const BORDER_MARGIN_M: f32 = 1.0;
/// Factor on the ranking score of a box cut by an inner tile edge.
pub const BORDER_PENALTY: f32 = 0.8;
/// Tiles per forward pass.
const BATCH: usize = 8;

/// The shipped weights, trained by `orchard train` (README, perception).
static SHIPPED: &[u8] = include_bytes!("../../weights/odn.bin");

/// What the weights file says about itself.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WeightsHeader {
    /// [`WEIGHTS_FORMAT`].
    pub format: String,
    /// Network shape.
    pub config: OdnConfig,
    /// Encoding the network was trained on.
    pub bev: BevParams,
    /// Lowest centre score kept.
    pub threshold: f32,
    /// IoU above which a lower-scoring box is suppressed.
    pub nms_iou: f32,
    /// Training record: command, data, time, per-epoch metrics.
    pub training: serde_json::Value,
}

impl WeightsHeader {
    /// Checks the network shape is buildable and takes the grid the encoding makes.
    fn check_shape(&self) -> Result<(), DetectError> {
        self.config.validate().map_err(|m| DetectError::Weights(format!("network shape: {m}")))?;
        if self.config.cells != self.bev.cells {
            return Err(DetectError::Weights(format!("network takes {} cells, encoding makes {}", self.config.cells, self.bev.cells)));
        }
        Ok(())
    }
}

/// The loaded detector.
#[derive(Debug)]
pub struct OdnDetector {
    model: Odn,
    header: WeightsHeader,
    device: Device,
}

fn fnv1a(bytes: &[u8]) -> u64 {
    // FNV-1a: a checksum for truncation and bit rot, not for security, so a
    // dependency for it is not worth it.
    bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Serialises a network and its header into the weights file format.
///
/// # Errors
/// When burn cannot collect the tensors.
pub fn encode_weights(model: &Odn, header: &WeightsHeader) -> Result<Vec<u8>, DetectError> {
    let mut store = BurnpackStore::from_bytes(None);
    model.save_into(&mut store).map_err(|e| DetectError::Weights(format!("cannot collect the tensors: {e}")))?;
    let payload = store.get_bytes().map_err(|e| DetectError::Weights(format!("cannot collect the tensors: {e}")))?;
    let json = serde_json::to_vec(header).map_err(|e| DetectError::Weights(e.to_string()))?;
    let mut out = Vec::with_capacity(payload.len() + json.len() + 32);
    out.extend_from_slice(MAGIC);
    #[expect(clippy::cast_possible_truncation, reason = "headers are far below 4 GiB")]
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&fnv1a(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

impl OdnDetector {
    /// The weights shipped in the binary.
    ///
    /// # Errors
    /// Only if the shipped file is broken (a build problem).
    pub fn shipped() -> Result<Self, DetectError> {
        Self::from_bytes(SHIPPED)
    }

    /// Loads a weights file.
    ///
    /// # Errors
    /// [`DetectError::Weights`] naming the file and what is wrong with it.
    pub fn load(path: &Path) -> Result<Self, DetectError> {
        let bytes = std::fs::read(path).map_err(|e| DetectError::Weights(format!("cannot read {}: {e}", path.display())))?;
        Self::from_bytes(&bytes).map_err(|e| match e {
            DetectError::Weights(m) => DetectError::Weights(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// Parses weights from memory.
    ///
    /// # Errors
    /// [`DetectError::Weights`] saying what is wrong.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DetectError> {
        let bad = |m: String| DetectError::Weights(m);
        if bytes.len() < 12 || &bytes[..8] != MAGIC {
            return Err(bad("not an orchard-map detector weights file (no ORCHODN1 tag at byte 0)".into()));
        }
        let json_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
        if json_len > MAX_HEADER || 12 + json_len + 16 > bytes.len() {
            return Err(bad(format!("truncated: the header claims {json_len} bytes but the file has {}", bytes.len())));
        }
        let header: WeightsHeader = serde_json::from_slice(&bytes[12..12 + json_len]).map_err(|e| bad(format!("header at byte 12: {e}")))?;
        if header.format != WEIGHTS_FORMAT {
            return Err(bad(format!("format {:?}, this build reads {WEIGHTS_FORMAT:?}", header.format)));
        }
        header.check_shape()?;
        let at = 12 + json_len;
        let mut word = [0u8; 8];
        word.copy_from_slice(&bytes[at..at + 8]);
        let payload_len = u64::from_le_bytes(word);
        word.copy_from_slice(&bytes[at + 8..at + 16]);
        let hash = u64::from_le_bytes(word);
        let payload = &bytes[at + 16..];
        if payload.len() as u64 != payload_len {
            return Err(bad(format!("truncated: {payload_len} bytes of tensors announced, {} present", payload.len())));
        }
        if fnv1a(payload) != hash {
            return Err(bad("corrupt: the tensor payload's checksum does not match".into()));
        }
        let device = Device::flex();
        let mut model = Odn::new(&header.config, &device);
        let mut store = BurnpackStore::from_bytes(Some(Bytes::from_bytes_vec(payload.to_vec())));
        let applied = model.load_from(&mut store).map_err(|e| bad(format!("tensors: {e}")))?;
        if !applied.errors.is_empty() || !applied.missing.is_empty() {
            return Err(bad(format!(
                "tensors do not fit the network {}: {} errors, {} missing (first: {:?})",
                header.config.name(),
                applied.errors.len(),
                applied.missing.len(),
                applied.errors.first().map(|e| format!("{e:?}")).or_else(|| applied.missing.first().map(|m| m.0.clone()))
            )));
        }
        Ok(Self { model: model.valid(), header, device })
    }

    /// A detector from a network in memory (just trained, or freshly
    /// initialised for speed measurements, where weights do not matter).
    ///
    /// # Errors
    /// When the header's shape and encoding disagree.
    pub fn from_model(model: &Odn, header: WeightsHeader) -> Result<Self, DetectError> {
        header.check_shape()?;
        Ok(Self { model: model.valid(), header, device: Device::flex() })
    }

    /// The same network with other decoding settings (`None` keeps the
    /// weights' own): the lowest centre score kept and the suppression IoU.
    #[must_use]
    pub fn with_decoding(mut self, threshold: Option<f32>, nms_iou: Option<f32>) -> Self {
        if let Some(t) = threshold.filter(|t| (0.0..1.0).contains(t)) {
            self.header.threshold = t;
        }
        if let Some(n) = nms_iou.filter(|n| (0.0..=1.0).contains(n)) {
            self.header.nms_iou = n;
        }
        self
    }

    /// The weights file for this detector (its tensors and current header).
    ///
    /// # Errors
    /// When burn cannot collect the tensors.
    pub fn to_bytes(&self) -> Result<Vec<u8>, DetectError> {
        encode_weights(&self.model, &self.header)
    }

    /// The header read from the weights.
    #[must_use]
    pub fn header(&self) -> &WeightsHeader {
        &self.header
    }

    /// Runs the network on encoded tiles (`3 x R x R` each, channel-major)
    /// and returns each tile's raw head outputs.
    #[must_use]
    pub fn predict(&self, images: &[&[f32]]) -> Vec<[Vec<f32>; 3]> {
        self.predict_with_progress(images, &|_| true).unwrap_or_default()
    }

    /// [`OdnDetector::predict`], calling `progress` with the share of tiles
    /// done after every batch; `None` when it returned false.
    fn predict_with_progress(&self, images: &[&[f32]], progress: &dyn Fn(f32) -> bool) -> Option<Vec<[Vec<f32>; 3]>> {
        let r = self.header.config.cells;
        let mut out = Vec::with_capacity(images.len());
        for chunk in images.chunks(BATCH) {
            let mut flat = Vec::with_capacity(chunk.len() * 3 * r * r);
            for img in chunk {
                flat.extend_from_slice(img);
            }
            let x = Tensor::<4>::from_data(TensorData::new(flat, [chunk.len(), 3, r, r]), &self.device);
            let heads = self.model.forward(x);
            let per_head: Vec<Vec<f32>> = heads.into_iter().map(|t| t.into_data().try_to_vec::<f32>().unwrap_or_default()).collect();
            for b in 0..chunk.len() {
                out.push(std::array::from_fn(|s| {
                    let cells = r / HEAD_STRIDES[s];
                    let n = HEAD_CHANNELS * cells * cells;
                    per_head[s].get(b * n..(b + 1) * n).map(<[f32]>::to_vec).unwrap_or_default()
                }));
            }
            #[expect(clippy::cast_precision_loss, reason = "a fraction for display")]
            let done = out.len() as f32 / images.len() as f32;
            if !progress(done) {
                return None;
            }
        }
        Some(out)
    }

    /// Detections in one tile, metres from the tile's origin.
    #[must_use]
    pub fn detect_tile(&self, image: &[f32]) -> Vec<Detection> {
        let outs = self.predict(&[image]);
        outs.first().map_or_else(Vec::new, |o| {
            decode([&o[0], &o[1], &o[2]], self.header.config.cells, self.header.bev.tile_size_m, self.header.threshold)
        })
    }

    /// Boxes of every tile mapped back to the map, before suppression across
    /// tiles, with their ranking scores (lowered for boxes cut by an inner edge).
    fn map_detections(&self, tiles: &[Tile], outputs: &[[Vec<f32>; 3]], extent: [usize; 2]) -> (Vec<Detection>, Vec<f32>) {
        let h = &self.header;
        let (mut all, mut rank) = (Vec::new(), Vec::new());
        for (tile, o) in tiles.iter().zip(outputs) {
            for mut d in decode([&o[0], &o[1], &o[2]], h.config.cells, h.bev.tile_size_m, h.threshold) {
                let (cx, cy) = ((d.bev.min[0] + d.bev.max[0]) / 2.0, (d.bev.min[1] + d.bev.max[1]) / 2.0);
                let s = tile.size_m;
                let inner_cut = (tile.index[0] > 0 && cx < BORDER_MARGIN_M)
                    || (tile.index[0] + 1 < extent[0] && cx > s - BORDER_MARGIN_M)
                    || (tile.index[1] > 0 && cy < BORDER_MARGIN_M)
                    || (tile.index[1] + 1 < extent[1] && cy > s - BORDER_MARGIN_M);
                rank.push(if inner_cut { d.score * BORDER_PENALTY } else { d.score });
                for k in 0..2 {
                    d.bev.min[k] += tile.origin[k];
                    d.bev.max[k] += tile.origin[k];
                }
                all.push(d);
            }
        }
        (all, rank)
    }
}

impl TreeDetector for OdnDetector {
    fn name(&self) -> &'static str {
        "3d-odn"
    }

    fn detect(&self, cloud: &PointCloud, terrain: &TerrainModel) -> Result<Vec<Detection>, DetectError> {
        self.detect_with_progress(cloud, terrain, &|_| true)
    }

    /// Reports the share of tiles run through the network after every batch
    /// of them (the encoding before and the suppression after are quick).
    fn detect_with_progress(
        &self,
        cloud: &PointCloud,
        terrain: &TerrainModel,
        progress: &dyn Fn(f32) -> bool,
    ) -> Result<Vec<Detection>, DetectError> {
        let encoded = encode_map(cloud, Some(terrain), &self.header.bev)?;
        if encoded.is_empty() {
            return Ok(Vec::new());
        }
        let tiles: Vec<Tile> = encoded.iter().map(|(t, _)| *t).collect();
        let extent = [tiles.iter().map(|t| t.index[0]).max().unwrap_or(0) + 1, tiles.iter().map(|t| t.index[1]).max().unwrap_or(0) + 1];
        // Batches run one after another; burn spreads each batch's
        // convolutions over the cores.
        let images: Vec<&[f32]> = encoded.iter().map(|(_, g)| g.data()).collect();
        let outputs = self.predict_with_progress(&images, progress).ok_or(DetectError::Cancelled)?;
        let (all, rank) = self.map_detections(&tiles, &outputs, extent);
        Ok(nms_ranked(&all, &rank, self.header.nms_iou).into_iter().map(|i| all[i]).collect())
    }
}
