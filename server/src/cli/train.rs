//! `orchard train`: trains the 3D-ODN tree detector on simulator scenes and
//! writes the weights (with their configuration and metrics inside) plus a
//! JSON copy of the training record beside them.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use orchard_core::detect::odn::{encode_weights, WeightsHeader};
use orchard_core::detect::train::{train, TrainEvent, TrainParams};
use orchard_core::synth::Family;

/// The canopy diameter the default stride leaves as overlap, metres.
const CANOPY_M: f32 = 2.0;

/// Arguments of `orchard train`. Defaults are the shipped model's.
#[derive(Debug, Args)]
pub(crate) struct TrainArgs {
    /// Where to write the weights.
    #[arg(long, default_value = "core/weights/odn.bin")]
    out: PathBuf,
    /// Families to train on (comma separated; a family named twice gets twice
    /// the scenes). Default: the shipped recipe's, structured, trellis twice,
    /// upland and unstructured (greenhouse is held out).
    #[arg(long, value_delimiter = ',')]
    families: Option<Vec<Family>>,
    /// Training scenes per family.
    #[arg(long, default_value_t = TrainParams::default().scenes_per_family)]
    scenes: usize,
    /// Validation scenes per family.
    #[arg(long, default_value_t = TrainParams::default().val_scenes_per_family)]
    val_scenes: usize,
    /// Density and scale variants per training scene.
    #[arg(long, default_value_t = TrainParams::default().variants)]
    variants: usize,
    /// Scene side, metres.
    #[arg(long, default_value_t = TrainParams::default().scene_size_m)]
    scene_size: f32,
    /// Share of structured and trellis training scenes with rows within 10
    /// degrees of x or y (as in SLAM maps started along a row).
    #[arg(long, default_value_t = TrainParams::default().axis_share)]
    axis_share: f32,
    /// Train on at most this many local maps, drawn at random (default: all).
    #[arg(long)]
    max_tiles: Option<usize>,
    /// Local-map side, metres.
    #[arg(long, default_value_t = TrainParams::default().bev.tile_size_m)]
    tile_size: f32,
    /// Distance between local maps, metres (default: the side less a 2 m
    /// canopy, as the paper slides its 10 m maps by 8 m).
    #[arg(long)]
    stride: Option<f32>,
    /// Grid cells per local-map side (a multiple of 16).
    #[arg(long, default_value_t = TrainParams::default().bev.cells)]
    cells: usize,
    /// Fewest points for a non-empty pillar.
    #[arg(long, default_value_t = TrainParams::default().bev.min_points)]
    min_points: u32,
    /// Epochs at most.
    #[arg(long, default_value_t = TrainParams::default().epochs)]
    epochs: usize,
    /// Tiles per step.
    #[arg(long, default_value_t = TrainParams::default().batch)]
    batch: usize,
    /// Peak learning rate.
    #[arg(long, default_value_t = TrainParams::default().lr)]
    lr: f64,
    /// Wall-clock budget, minutes, data generation included.
    #[arg(long, default_value_t = TrainParams::default().max_minutes)]
    minutes: f64,
    /// Basic blocks in stages C3, C4, C5 (e.g. 2,2,2 for the ResNet-18 class).
    #[arg(long, value_parser = parse_three)]
    blocks: Option<[usize; 3]>,
    /// Channels of stages C3, C4, C5 (e.g. 32,64,128).
    #[arg(long, value_parser = parse_three)]
    widths: Option<[usize; 3]>,
    /// PANet channels.
    #[arg(long)]
    neck: Option<usize>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = TrainParams::default().seed)]
    seed: u64,
}

pub(crate) fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let mut p = TrainParams {
        families: args.families.clone().unwrap_or_else(|| TrainParams::default().families),
        scenes_per_family: args.scenes,
        val_scenes_per_family: args.val_scenes,
        variants: args.variants,
        scene_size_m: args.scene_size,
        axis_share: args.axis_share,
        max_tiles: args.max_tiles,
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        max_minutes: args.minutes,
        seed: args.seed,
        ..TrainParams::default()
    };
    p.bev.tile_size_m = args.tile_size;
    p.bev.stride_m = args.stride.unwrap_or(args.tile_size - CANOPY_M);
    p.bev.cells = args.cells;
    p.config.cells = args.cells;
    p.bev.min_points = args.min_points;
    if let Some(b) = args.blocks {
        p.config.blocks = b;
    }
    if let Some(w) = args.widths {
        p.config.widths = w;
    }
    if let Some(n) = args.neck {
        p.config.neck = n;
    }
    eprintln!("training 3D-ODN {} on {} for at most {} epochs / {:.0} min", p.config.name(), family_list(&p.families), p.epochs, p.max_minutes);
    let start = Instant::now();
    let mut last_print = Instant::now();
    let mut stderr = std::io::stderr();
    let (model, mut header) = train(&p, &mut |e| match e {
        TrainEvent::Scene { done, total, tiles } => {
            let _ = write!(stderr, "\rdata  {done}/{total} scenes, {tiles} tiles, {:.0} s   ", start.elapsed().as_secs_f64());
            if done == total {
                let _ = writeln!(stderr);
            }
        }
        TrainEvent::Step { epoch, step, steps, loss } => {
            if last_print.elapsed().as_millis() > 500 || step == steps {
                last_print = Instant::now();
                let bar = progress_bar(*step, *steps, 30);
                let _ = write!(stderr, "\repoch {epoch:>3} [{bar}] {step}/{steps} loss {loss:.3}  {:.0} s   ", start.elapsed().as_secs_f64());
            }
        }
        TrainEvent::Epoch(r) => {
            let _ = writeln!(stderr, "\repoch {:>3} loss {:.4}  val mIoU {:.3}  val F1 {:.3}  at {:.0} s{:40}", r.epoch, r.loss, r.val_miou, r.val_f1, r.elapsed_s, "");
        }
    })?;
    let command: Vec<String> = std::env::args().collect();
    if let Some(obj) = header.training.as_object_mut() {
        obj.insert("command".into(), serde_json::json!(command.join(" ")));
    }
    let bytes = encode_weights(&model, &header)?;
    let json_path = write_weights(&args.out, &bytes, &header)?;
    println!(
        "wrote {} ({:.1} MB) and {} after {:.1} min",
        args.out.display(),
        bytes.len() as f64 / 1e6,
        json_path.display(),
        start.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// Three comma-separated counts, one per stage: `2,2,2`.
fn parse_three(s: &str) -> Result<[usize; 3], String> {
    let v: Vec<usize> = s.split(',').map(|x| x.trim().parse::<usize>().map_err(|e| format!("`{x}` is not a count: {e}"))).collect::<Result<_, _>>()?;
    <[usize; 3]>::try_from(v).map_err(|v| format!("expected three counts (stages C3, C4, C5), e.g. 2,2,2; got {}", v.len()))
}

fn family_list(f: &[Family]) -> String {
    f.iter().map(|f| f.name()).collect::<Vec<_>>().join(", ")
}

fn progress_bar(done: usize, total: usize, width: usize) -> String {
    let filled = (done * width).checked_div(total).unwrap_or(width).min(width);
    format!("{}{}", "#".repeat(filled), "-".repeat(width - filled))
}


/// Writes encoded weights to `out` (through a temporary file, so a reader
/// never sees half a file) and their header as readable JSON beside it
/// (`out` with `.json`); returns the JSON's path.
pub(super) fn write_weights(out: &Path, bytes: &[u8], header: &WeightsHeader) -> anyhow::Result<PathBuf> {
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).ok();
    }
    let tmp = out.with_extension("bin.tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, out).with_context(|| format!("renaming to {}", out.display()))?;
    let json_path = out.with_extension("json");
    std::fs::write(&json_path, serde_json::to_vec_pretty(header)?).with_context(|| format!("writing {}", json_path.display()))?;
    Ok(json_path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser as _;

    #[derive(Debug, clap::Parser)]
    struct Cli {
        #[command(flatten)]
        args: TrainArgs,
    }

    #[test]
    fn stage_lists_take_three_comma_separated_counts() {
        let parse = |extra: &[&str]| Cli::try_parse_from(["train"].iter().chain(extra)).map(|c| (c.args.blocks, c.args.widths));
        assert_eq!(parse(&[]).ok(), Some((None, None)));
        assert_eq!(parse(&["--blocks", "3,4,6", "--widths", "16,32,64"]).ok(), Some((Some([3, 4, 6]), Some([16, 32, 64]))));
        let err = parse(&["--blocks", "2,2"]).expect_err("two stages").to_string();
        assert!(err.contains("expected three counts"), "{err}");
        assert!(parse(&["--blocks", "2,x,2"]).is_err());
        assert!(parse(&["--blocks", "2", "2", "2"]).is_err());
    }
}
