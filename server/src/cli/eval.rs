//! `orchard eval ground`: ground-filter accuracy on simulated orchards (every
//! family) and on the ISPRS filter-test samples, ours and, with
//! `--reference`, the reference CSF side by side.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use orchard_core::bev::encode_map;
use orchard_core::detect::{detect_chm_maxima, evaluate, lift_to_3d, BevBox, ChmParams, Detection, DetectionScores, OdnDetector, TreeDetector as _};
use orchard_core::ground::{classify_ground, Confusion, CsfParams};
use orchard_core::io::{read_file, ReadOptions};
use orchard_core::synth::{generate_scene, scan, Family, LidarParams, SceneParams};
use orchard_core::PointCloud;

use super::ground::CsfArgs;

/// What to evaluate.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum EvalCommand {
    /// Ground filter: Type I, Type II and total error, kappa, SER and SAR.
    Ground(EvalGroundArgs),
    /// Tree detection: mIoU, AP, precision, recall and F1 at IoU 0.5 on
    /// held-out simulated orchards of every family, 3D-ODN beside the
    /// canopy-height-model baseline, by density, and on real scans.
    Detect(EvalDetectArgs),
}

/// Arguments of `orchard eval detect`.
#[derive(Debug, clap::Args)]
pub(crate) struct EvalDetectArgs {
    /// Side of each simulated square scene, metres.
    #[arg(long, default_value_t = 50.0)]
    size: f32,
    /// Seeds of the simulated scenes (never used in training: training draws
    /// 7000-7399, validation 500000 and up).
    #[arg(long, value_delimiter = ',', default_value = "1001,1002")]
    seeds: Vec<u64>,
    /// Weights file; default: the weights shipped in the binary.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Fractions of each map's points kept, for the per-density report.
    #[arg(long, value_delimiter = ',', default_value = "1,0.3,0.1,0.04")]
    keep: Vec<f32>,
    /// Also detect trees on the real orchard scans in this folder
    /// (`orchard.pcd`, `orchard_colored.pcd`) and draw them into PNGs in `--out`.
    #[arg(long)]
    real: Option<PathBuf>,
    /// Folder for the pictures of `--real`.
    #[arg(long, default_value = "docs/img")]
    out: PathBuf,
    /// Families to evaluate (comma separated); default all five.
    #[arg(long, value_delimiter = ',')]
    families: Option<Vec<Family>>,
    /// Override the weights' lowest centre score.
    #[arg(long)]
    threshold: Option<f32>,
    /// Override the weights' suppression IoU.
    #[arg(long)]
    nms_iou: Option<f32>,
    /// Write the weights with the decoding overrides above into this file
    /// (tensors unchanged) before evaluating, and their header as readable
    /// JSON beside it (the same name with `.json`), as `orchard train` does.
    #[arg(long)]
    write_weights: Option<PathBuf>,
}

/// Arguments of `orchard eval ground`.
#[derive(Debug, clap::Args)]
pub(crate) struct EvalGroundArgs {
    /// Side of each simulated square scene, metres.
    #[arg(long, default_value_t = 50.0)]
    size: f32,
    /// Seed of the simulated scenes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Folder of ISPRS samples (`sampNN-utm.pcd` with `sampNN_labeled.txt`); none to skip.
    #[arg(long, default_value = "tests/data/isprs")]
    isprs: PathBuf,
    /// Cloth resolution for the airborne ISPRS samples, metres (the CSF paper's).
    #[arg(long, default_value_t = 1.0)]
    isprs_resolution: f64,
    /// Class threshold for the ISPRS samples, metres.
    #[arg(long, default_value_t = 0.5)]
    isprs_threshold: f64,
    /// Also run the reference CSF (python3 with `cloth-simulation-filter`).
    #[arg(long)]
    reference: bool,
    /// Instead of the per-dataset table, sweep the CSF parameters on one
    /// upland scene (the paper's Table 3): cloth resolution 0.1, 0.3 and
    /// 0.5 m by class threshold 0.1 and 0.3 m; SER, SAR and time.
    #[arg(long)]
    table3: bool,
    /// The script that runs the reference.
    #[arg(long, default_value = "tests/reference/csf_reference.py")]
    reference_script: PathBuf,
    /// Parameters for the simulated orchards.
    #[command(flatten)]
    csf: CsfArgs,
}

pub(crate) fn run(cmd: &EvalCommand) -> anyhow::Result<()> {
    match cmd {
        EvalCommand::Ground(args) => eval_ground(args),
        EvalCommand::Detect(args) => eval_detect(args),
    }
}

/// One evaluated scene: what was found and the truth, in the scene's frame.
struct Scored {
    found: Vec<Detection>,
    truth: Vec<BevBox>,
}

/// Scores many scenes as one set: scene `k` is shifted `k x 10 km` along x so
/// boxes only match within their scene.
fn pooled(scenes: &[&Scored]) -> DetectionScores {
    let (mut found, mut truth) = (Vec::new(), Vec::new());
    for (k, s) in scenes.iter().enumerate() {
        let dx = k as f32 * 10_000.0;
        let shift = |b: &BevBox| BevBox { min: [b.min[0] + dx, b.min[1]], max: [b.max[0] + dx, b.max[1]] };
        found.extend(s.found.iter().map(|d| Detection { bev: shift(&d.bev), score: d.score }));
        truth.extend(s.truth.iter().map(shift));
    }
    evaluate(&found, &truth, 0.5)
}

fn subsample(cloud: &PointCloud, keep: f32, seed: u64) -> anyhow::Result<PointCloud> {
    if keep >= 1.0 {
        return Ok(cloud.clone());
    }
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let (mut x, mut y, mut z) = (Vec::new(), Vec::new(), Vec::new());
    for p in cloud.points() {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        if ((state >> 40) as f32 / (1u64 << 24) as f32) < keep {
            x.push(p[0]);
            y.push(p[1]);
            z.push(p[2]);
        }
    }
    Ok(PointCloud::from_columns(x, y, z, None)?)
}

fn print_scores(name: &str, s: &DetectionScores, extra: &str) {
    println!(
        "{name:<28} {:>6} {:>6} | {:>6.3} {:>6.3} {:>6.3} {:>6.3} {:>6.3} {extra}",
        s.truth, s.detections, s.miou, s.ap, s.precision, s.recall, s.f1
    );
}

fn eval_detect(args: &EvalDetectArgs) -> anyhow::Result<()> {
    let odn = match &args.weights {
        Some(p) => OdnDetector::load(p)?,
        None => OdnDetector::shipped().context("the shipped detector weights")?,
    }
    .with_decoding(args.threshold, args.nms_iou);
    if let Some(path) = &args.write_weights {
        let json_path = super::train::write_weights(path, &odn.to_bytes()?, odn.header())?;
        println!("wrote {} and {} (threshold {}, suppression IoU {})", path.display(), json_path.display(), odn.header().threshold, odn.header().nms_iou);
    }
    let bev = odn.header().bev;
    println!("detector 3d-odn {} (local map {} m, {} cells, stride {} m); baseline chm-maxima", odn.header().config.name(), bev.tile_size_m, bev.cells, bev.stride_m);
    println!("{:<28} {:>6} {:>6} | {:>6} {:>6} {:>6} {:>6} {:>6} ms per local map (features, total)", "family / detector", "trees", "found", "mIoU", "AP50", "P50", "R50", "F1");
    // (family, keep, density, scored) for the density report.
    let mut by_density: Vec<(Family, f32, Scored)> = Vec::new();
    let mut every_family: Vec<Scored> = Vec::new();
    let families = args.families.clone().unwrap_or_else(|| Family::ALL.to_vec());
    for &family in &families {
        let (mut odn_full, mut chm_full) = (Vec::new(), Vec::new());
        let (mut feat_s, mut total_s, mut tiles_n) = (0.0, 0.0, 0usize);
        for &seed in &args.seeds {
            let scene = generate_scene(&SceneParams { size_m: [args.size, args.size], ..SceneParams::new(family, seed) })?;
            let map = scan(&scene, &LidarParams::default())?;
            let truth: Vec<BevBox> = map.truth.trees.iter().map(|t| BevBox { min: t.bev_box.min, max: t.bev_box.max }).collect();
            for &keep in &args.keep {
                let cloud = subsample(&map.cloud, keep, seed)?;
                let terrain = classify_ground(&cloud, &CsfParams::default())?.terrain;
                let t = Instant::now();
                let encoded = encode_map(&cloud, Some(&terrain), &bev)?;
                let f = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let found = odn.detect(&cloud, &terrain)?;
                let d = t.elapsed().as_secs_f64();
                let density = cloud.len() as f32 / (args.size * args.size);
                if keep >= 1.0 {
                    feat_s += f;
                    total_s += d;
                    tiles_n += encoded.len();
                    odn_full.push(Scored { found: found.clone(), truth: truth.clone() });
                    chm_full.push(Scored { found: detect_chm_maxima(&cloud, &terrain, &ChmParams::default()), truth: truth.clone() });
                }
                by_density.push((family, density, Scored { found, truth: truth.clone() }));
            }
        }
        let per_tile = |s: f64| 1000.0 * s / tiles_n.max(1) as f64;
        let held_out = if odn.header().training["params"]["families"].as_array().is_some_and(|a| !a.iter().any(|v| v.as_str() == Some(family.name()))) { " (family held out from training)" } else { "" };
        print_scores(&format!("{family} / 3d-odn"), &pooled(&odn_full.iter().collect::<Vec<_>>()), &format!("{:.1}, {:.1}{held_out}", per_tile(feat_s), per_tile(total_s)));
        print_scores(&format!("{family} / chm-maxima"), &pooled(&chm_full.iter().collect::<Vec<_>>()), "");
        every_family.extend(odn_full);
    }
    if families.len() > 1 {
        print_scores("all families / 3d-odn", &pooled(&every_family.iter().collect::<Vec<_>>()), "every tree pooled");
    }
    println!();
    println!("3d-odn by point density (points per m2 of map), all families pooled");
    let bands: [(f32, f32); 4] = [(0.0, 300.0), (300.0, 1000.0), (1000.0, 3000.0), (3000.0, f32::INFINITY)];
    for (lo, hi) in bands {
        let in_band: Vec<&Scored> = by_density.iter().filter(|(_, d, _)| *d >= lo && *d < hi).map(|(_, _, s)| s).collect();
        if in_band.is_empty() {
            continue;
        }
        let name = if hi.is_finite() { format!("{lo:.0}-{hi:.0} pts/m2") } else { format!(">= {lo:.0} pts/m2") };
        print_scores(&name, &pooled(&in_band), &format!("{} scenes", in_band.len()));
    }
    if let Some(dir) = &args.real {
        println!();
        for name in ["orchard.pcd", "orchard_colored.pcd"] {
            let path = dir.join(name);
            let cloud = read_file(&path, &ReadOptions::default()).with_context(|| format!("reading {}", path.display()))?.cloud;
            let ground = classify_ground(&cloud, &CsfParams::default())?;
            let found = odn.detect(&cloud, &ground.terrain)?;
            let trees = lift_to_3d(&cloud, &ground.terrain, &found);
            let mean_h = trees.iter().map(|t| t.height).sum::<f32>() / trees.len().max(1) as f32;
            let mean_d = trees.iter().map(|t| t.crown_diameter).sum::<f32>() / trees.len().max(1) as f32;
            std::fs::create_dir_all(&args.out)?;
            let png = args.out.join(format!("detect-{}.png", name.trim_end_matches(".pcd")));
            draw_detections(&cloud, &ground.is_ground, &found, &png)?;
            println!("{name}: {} points, {} trees, mean height {mean_h:.2} m, mean crown {mean_d:.2} m; picture {}", cloud.len(), trees.len(), png.display());
        }
    }
    Ok(())
}

/// A bird's-eye picture: ground grey, other points green by height, boxes yellow.
fn draw_detections(cloud: &PointCloud, is_ground: &[bool], found: &[Detection], path: &Path) -> anyhow::Result<()> {
    let Some(b) = cloud.bounds() else { anyhow::bail!("empty cloud") };
    let mpp = (b.size()[0].max(b.size()[1]) / 1200.0).max(0.02);
    let (w, h) = ((b.size()[0] / mpp) as usize + 1, (b.size()[1] / mpp) as usize + 1);
    let mut rgb = vec![20u8; w * h * 3];
    let px = |x: f32, y: f32| -> Option<usize> {
        let (c, r) = ((x - b.min[0]) / mpp, (b.max[1] - y) / mpp);
        (c >= 0.0 && r >= 0.0 && (c as usize) < w && (r as usize) < h).then(|| r as usize * w + c as usize)
    };
    let zr = (b.max[2] - b.min[2]).max(1e-3);
    for (i, p) in cloud.points().enumerate() {
        if let Some(k) = px(p[0], p[1]) {
            let f = ((p[2] - b.min[2]) / zr).clamp(0.0, 1.0);
            let c = if is_ground.get(i).copied().unwrap_or(false) { [110, 100, 90] } else { [(40.0 + 120.0 * f) as u8, (110.0 + 145.0 * f) as u8, 60] };
            rgb[3 * k..3 * k + 3].copy_from_slice(&c);
        }
    }
    for d in found {
        let (x0, y0, x1, y1) = (d.bev.min[0], d.bev.min[1], d.bev.max[0], d.bev.max[1]);
        let n = (((x1 - x0) + (y1 - y0)) * 2.0 / (0.5 * mpp)).ceil() as usize;
        for s in 0..=n {
            let t = s as f32 / n.max(1) as f32 * 4.0;
            let (x, y) = match t as u32 {
                0 => (x0 + (x1 - x0) * t, y0),
                1 => (x1, y0 + (y1 - y0) * (t - 1.0)),
                2 => (x1 - (x1 - x0) * (t - 2.0), y1),
                _ => (x0, y1 - (y1 - y0) * (t - 3.0).min(1.0)),
            };
            if let Some(k) = px(x, y) {
                rgb[3 * k..3 * k + 3].copy_from_slice(&[255, 220, 0]);
            }
        }
    }
    let file = std::io::BufWriter::new(std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?);
    let mut enc = png::Encoder::new(file, w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&rgb)?;
    Ok(())
}

/// The paper's Table 3 on the upland family: six parameter rows.
fn table3(args: &EvalGroundArgs) -> anyhow::Result<()> {
    let scene = generate_scene(&SceneParams { size_m: [args.size, args.size], ..SceneParams::new(Family::Upland, args.seed) })?;
    let map = scan(&scene, &LidarParams::default())?;
    let truth: Vec<bool> = map.labels.iter().map(|&l| l == 1).collect();
    println!("upland scene {0} m x {0} m, seed {1}, {2} points; rigidness {3}, slope smoothing {4}", args.size, args.seed, map.cloud.len(), args.csf.params().rigidness, args.csf.params().slope_smoothing);
    println!("{:>6} {:>6} | {:>7} {:>7} {:>8}{}", "res m", "thr m", "SER%", "SAR%", "time s", if args.reference { " | reference: SER% SAR% time s | agreement%" } else { "" });
    for res in [0.1, 0.3, 0.5] {
        for thr in [0.1, 0.3] {
            let params = CsfParams { cloth_resolution_m: res, class_threshold_m: thr, ..args.csf.params() };
            let t = Instant::now();
            let ours = classify_ground(&map.cloud, &params)?;
            let secs = t.elapsed().as_secs_f64();
            let c = Confusion::from_masks(&truth, &ours.is_ground);
            print!("{res:>6} {thr:>6} | {:>7.2} {:>7.2} {secs:>8.3}", 100.0 * c.ser(), 100.0 * c.sar());
            if args.reference {
                let (theirs, ref_secs) = reference(&args.reference_script, &map.cloud, &params)?;
                let r = Confusion::from_masks(&truth, &theirs);
                let same = ours.is_ground.iter().zip(&theirs).filter(|(a, b)| a == b).count();
                print!(" | {:>7.2} {:>7.2} {ref_secs:>8.3} | {:.3}", 100.0 * r.ser(), 100.0 * r.sar(), 100.0 * same as f64 / map.cloud.len() as f64);
            }
            println!();
        }
    }
    Ok(())
}

fn eval_ground(args: &EvalGroundArgs) -> anyhow::Result<()> {
    if args.table3 {
        return table3(args);
    }
    let mut cases: Vec<(String, PointCloud, Vec<bool>, CsfParams)> = Vec::new();
    for family in Family::ALL {
        let scene = generate_scene(&SceneParams { size_m: [args.size, args.size], ..SceneParams::new(family, args.seed) })?;
        let map = scan(&scene, &LidarParams::default())?;
        // Truth: only bare ground is ground; weeds count as objects, as low
        // vegetation does in the ISPRS test.
        let truth = map.labels.iter().map(|&l| l == 1).collect();
        cases.push((format!("sim/{family}"), map.cloud, truth, args.csf.params()));
    }
    if args.isprs.as_os_str() != "none" {
        let airborne = CsfParams { cloth_resolution_m: args.isprs_resolution, class_threshold_m: args.isprs_threshold, rigidness: 2, ..args.csf.params() };
        for (name, cloud, truth) in isprs_samples(&args.isprs)? {
            cases.push((name, cloud, truth, airborne));
        }
    }
    println!(
        "{:<16} {:>9} {:>7} | {:>7} {:>7} {:>7} {:>6} {:>7} {:>7} {:>8}{}",
        "dataset", "points", "res m", "TypeI%", "TypeII%", "Total%", "kappa", "SER%", "SAR%", "time s",
        if args.reference { " | reference: TypeI% TypeII% Total% kappa SER% SAR% time s, agreement%" } else { "" }
    );
    for (name, cloud, truth, params) in &cases {
        let t = Instant::now();
        let ours = classify_ground(cloud, params)?;
        let secs = t.elapsed().as_secs_f64();
        let c = Confusion::from_masks(truth, &ours.is_ground);
        print!("{name:<16} {:>9} {:>7} | {}  {secs:>7.2}", cloud.len(), params.cloth_resolution_m, row(&c));
        if args.reference {
            let (theirs, ref_secs) = reference(&args.reference_script, cloud, params)?;
            let r = Confusion::from_masks(truth, &theirs);
            let same = ours.is_ground.iter().zip(&theirs).filter(|(a, b)| a == b).count();
            print!(" | {}  {ref_secs:>7.2}, {:.3}", row(&r), 100.0 * same as f64 / cloud.len() as f64);
        }
        println!();
    }
    Ok(())
}

fn row(c: &Confusion) -> String {
    format!(
        "{:>7.2} {:>7.2} {:>7.2} {:>6.3} {:>7.2} {:>7.2}",
        100.0 * c.type_i(),
        100.0 * c.type_ii(),
        100.0 * c.total(),
        c.kappa(),
        100.0 * c.ser(),
        100.0 * c.sar()
    )
}

/// Each ISPRS sample's cloud and its ground truth (label 0 in the labelled text, in point order).
fn isprs_samples(dir: &Path) -> anyhow::Result<Vec<(String, PointCloud, Vec<bool>)>> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter_map(|n| n.strip_suffix("-utm.pcd").map(str::to_owned))
        .collect();
    names.sort();
    let mut out = Vec::with_capacity(names.len());
    for n in names {
        let cloud = read_file(dir.join(format!("{n}-utm.pcd")), &ReadOptions::default())?.cloud;
        let labels_path = dir.join(format!("{n}_labeled.txt"));
        let text = std::fs::read_to_string(&labels_path).with_context(|| format!("cannot read {}", labels_path.display()))?;
        let truth: Vec<bool> = text
            .lines()
            .enumerate()
            .map(|(i, l)| match l.split_whitespace().nth(3) {
                Some("0") => Ok(true),
                Some("1") => Ok(false),
                other => anyhow::bail!("{}: line {}: label {other:?}, expected 0 or 1", labels_path.display(), i + 1),
            })
            .collect::<anyhow::Result<_>>()?;
        anyhow::ensure!(truth.len() == cloud.len(), "{}: {} labels for {} points", labels_path.display(), truth.len(), cloud.len());
        out.push((format!("isprs/{n}"), cloud, truth));
    }
    Ok(out)
}

#[path = "../../../tests/reference/csf_reference.rs"]
mod csf_reference;

/// Runs the reference (single-threaded: with threads its output varies from run to run).
fn reference(script: &Path, cloud: &PointCloud, p: &CsfParams) -> anyhow::Result<(Vec<bool>, f64)> {
    csf_reference::run_reference(script, cloud, p).map_err(anyhow::Error::msg)
}
