//! The 3D-ODN network: a ResNet-style backbone whose C3, C4 and C5 feature
//! maps feed a PANet, with a one-stage, anchor-free detection head at each of
//! the three scales.
//!
//! # Shape
//! Input `[batch, 3, R, R]` (the [`crate::bev`] pseudo-image, `R` = 128 by
//! default). A two-convolution stem brings it to stride 4; stage C3 keeps
//! stride 4, C4 and C5 halve it each (strides 8 and 16). The PANet runs a
//! top-down pass (C5 to C3, nearest upsampling and addition) and a bottom-up
//! pass (stride-2 convolutions and addition), giving P3, P4 and P5 of `neck`
//! channels. Each head predicts, per cell, [`HEAD_CHANNELS`] values:
//! 0. the tree-centre logit (a heat map, as in CenterNet);
//! 1. and 2. the centre's offset inside the cell along x and y (0 to 1);
//! 3. and 4. the natural log of the box's side along x and y, in metres.
//!
//! Heads do not share weights: each scale answers for the trees whose size
//! suits it (see [`super::head`]).
//!
//! # Depth
//! [`OdnConfig::blocks`] sets the basic blocks per stage: `[2, 2, 2]` is the
//! ResNet-18 class (its last three stages), `[3, 4, 6]` the ResNet-34 class.
//! The shipped default is chosen by measurement (README, perception section).

use burn::module::Param;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;

/// Values each head predicts per cell.
pub const HEAD_CHANNELS: usize = 5;

/// Strides of the three heads relative to the input grid.
pub const HEAD_STRIDES: [usize; 3] = [4, 8, 16];

/// The network's shape. Stored beside the weights so a weights file for
/// another configuration is refused at load.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct OdnConfig {
    /// Input cells per side (must be a multiple of 16).
    pub cells: usize,
    /// Stem output channels.
    pub stem: usize,
    /// Channels of stages C3, C4, C5.
    pub widths: [usize; 3],
    /// Basic blocks in stages C3, C4, C5.
    pub blocks: [usize; 3],
    /// PANet channels.
    pub neck: usize,
}

impl Default for OdnConfig {
    fn default() -> Self {
        Self { cells: 128, stem: 24, widths: [32, 64, 128], blocks: [2, 2, 2], neck: 48 }
    }
}

impl OdnConfig {
    /// A short name: `r{blocks}-w{widths}-n{neck}`.
    #[must_use]
    pub fn name(&self) -> String {
        format!(
            "r{}{}{}-w{}.{}.{}-n{}",
            self.blocks[0], self.blocks[1], self.blocks[2], self.widths[0], self.widths[1], self.widths[2], self.neck
        )
    }

    /// Checks the shape is one the network can be built with.
    ///
    /// # Errors
    /// A sentence naming the bad field.
    pub fn validate(&self) -> Result<(), String> {
        if self.cells == 0 || !self.cells.is_multiple_of(16) || self.cells > 1024 {
            return Err(format!("cells is {}, expected a multiple of 16 up to 1024", self.cells));
        }
        let all = [self.stem, self.widths[0], self.widths[1], self.widths[2], self.neck];
        if all.iter().any(|&c| c == 0 || c > 1024) {
            return Err(format!("channel counts {all:?} must be within 1..=1024"));
        }
        if self.blocks.iter().any(|&b| b == 0 || b > 16) {
            return Err(format!("blocks {:?} must be within 1..=16", self.blocks));
        }
        Ok(())
    }
}

fn conv(cin: usize, cout: usize, k: usize, stride: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([cin, cout], [k, k])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(k / 2, k / 2, k / 2, k / 2))
        .with_bias(false)
        .init(device)
}

/// Convolution, batch norm, ReLU.
#[derive(Module, Debug)]
struct ConvBn {
    conv: Conv2d,
    bn: BatchNorm,
}

impl ConvBn {
    fn new(cin: usize, cout: usize, k: usize, stride: usize, device: &Device) -> Self {
        Self { conv: conv(cin, cout, k, stride, device), bn: BatchNormConfig::new(cout).init(device) }
    }
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        relu(self.bn.forward(self.conv.forward(x)))
    }
}

/// A ResNet basic block: two 3 x 3 convolutions and a shortcut (1 x 1 with
/// stride when the shape changes).
#[derive(Module, Debug)]
struct BasicBlock {
    conv1: Conv2d,
    bn1: BatchNorm,
    conv2: Conv2d,
    bn2: BatchNorm,
    down: Option<ConvBnLinear>,
}

/// Convolution and batch norm without activation (a shortcut projection).
#[derive(Module, Debug)]
struct ConvBnLinear {
    conv: Conv2d,
    bn: BatchNorm,
}

impl BasicBlock {
    fn new(cin: usize, cout: usize, stride: usize, device: &Device) -> Self {
        let down = (stride != 1 || cin != cout)
            .then(|| ConvBnLinear { conv: conv(cin, cout, 1, stride, device), bn: BatchNormConfig::new(cout).init(device) });
        Self {
            conv1: conv(cin, cout, 3, stride, device),
            bn1: BatchNormConfig::new(cout).init(device),
            conv2: conv(cout, cout, 3, 1, device),
            bn2: BatchNormConfig::new(cout).init(device),
            down,
        }
    }
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let shortcut = match &self.down {
            Some(d) => d.bn.forward(d.conv.forward(x.clone())),
            None => x.clone(),
        };
        let y = relu(self.bn1.forward(self.conv1.forward(x)));
        let y = self.bn2.forward(self.conv2.forward(y));
        relu(y + shortcut)
    }
}

/// One detection head: a 3 x 3 convolution with ReLU, then a 1 x 1 to the
/// outputs.
#[derive(Module, Debug)]
struct Head {
    hidden: ConvBn,
    out: Conv2d,
}

impl Head {
    fn new(neck: usize, device: &Device) -> Self {
        let mut out = Conv2dConfig::new([neck, HEAD_CHANNELS], [1, 1]).init(device);
        // Start the centre logit at a prior of 0.1 (CenterNet's -2.19), so the
        // focal loss does not begin by shouting "tree" everywhere; offsets at
        // the cell centre (0.5) and sides near 2.5 m (ln = 0.9).
        let bias = Tensor::<1>::from_floats([-2.19_f32, 0.5, 0.5, 0.9, 0.9], device);
        out.bias = Some(Param::from_tensor(bias));
        Self { hidden: ConvBn::new(neck, neck, 3, 1, device), out }
    }
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.out.forward(self.hidden.forward(x))
    }
}

/// The network. Build with [`Odn::new`], run with [`Odn::forward`].
#[derive(Module, Debug)]
pub struct Odn {
    stem1: ConvBn,
    stem2: ConvBn,
    c3: Vec<BasicBlock>,
    c4: Vec<BasicBlock>,
    c5: Vec<BasicBlock>,
    lat3: ConvBn,
    lat4: ConvBn,
    lat5: ConvBn,
    td4: ConvBn,
    td3: ConvBn,
    bu3: ConvBn,
    bu4: ConvBn,
    out4: ConvBn,
    out5: ConvBn,
    heads: Vec<Head>,
}

fn stage(cin: usize, cout: usize, blocks: usize, stride: usize, device: &Device) -> Vec<BasicBlock> {
    (0..blocks).map(|i| if i == 0 { BasicBlock::new(cin, cout, stride, device) } else { BasicBlock::new(cout, cout, 1, device) }).collect()
}

/// Nearest-neighbour upsampling by 2 (a broadcast, no arithmetic).
fn up2(x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    x.reshape([b, c, h, 1, w, 1]).expand([b, c, h, 2, w, 2]).reshape([b, c, h * 2, w * 2])
}

impl Odn {
    /// A freshly initialised network of shape `config` (validate it first).
    #[must_use]
    pub fn new(config: &OdnConfig, device: &Device) -> Self {
        let [w3, w4, w5] = config.widths;
        let n = config.neck;
        Self {
            stem1: ConvBn::new(3, config.stem, 3, 2, device),
            stem2: ConvBn::new(config.stem, w3, 3, 2, device),
            c3: stage(w3, w3, config.blocks[0], 1, device),
            c4: stage(w3, w4, config.blocks[1], 2, device),
            c5: stage(w4, w5, config.blocks[2], 2, device),
            lat3: ConvBn::new(w3, n, 1, 1, device),
            lat4: ConvBn::new(w4, n, 1, 1, device),
            lat5: ConvBn::new(w5, n, 1, 1, device),
            td4: ConvBn::new(n, n, 3, 1, device),
            td3: ConvBn::new(n, n, 3, 1, device),
            bu3: ConvBn::new(n, n, 3, 2, device),
            bu4: ConvBn::new(n, n, 3, 2, device),
            out4: ConvBn::new(n, n, 3, 1, device),
            out5: ConvBn::new(n, n, 3, 1, device),
            heads: (0..3).map(|_| Head::new(n, device)).collect(),
        }
    }

    /// Raw head outputs at strides 4, 8 and 16: `[batch, HEAD_CHANNELS, R/s, R/s]` each.
    pub fn forward(&self, x: Tensor<4>) -> [Tensor<4>; 3] {
        let x = self.stem2.forward(self.stem1.forward(x));
        let c3 = self.c3.iter().fold(x, |x, b| b.forward(x));
        let c4 = self.c4.iter().fold(c3.clone(), |x, b| b.forward(x));
        let c5 = self.c5.iter().fold(c4.clone(), |x, b| b.forward(x));
        // Top-down.
        let p5 = self.lat5.forward(c5);
        let p4 = self.td4.forward(self.lat4.forward(c4) + up2(p5.clone()));
        let p3 = self.td3.forward(self.lat3.forward(c3) + up2(p4.clone()));
        // Bottom-up.
        let n4 = self.out4.forward(p4 + self.bu3.forward(p3.clone()));
        let n5 = self.out5.forward(p5 + self.bu4.forward(n4.clone()));
        [self.heads[0].forward(p3), self.heads[1].forward(n4), self.heads[2].forward(n5)]
    }
}
