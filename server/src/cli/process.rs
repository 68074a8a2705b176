//! `orchard process MAP --out DIR`: the whole pipeline on one map.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};
use orchard_core::detect::default_detector;
use orchard_core::graph::VehicleProfile;
use orchard_core::io::{read_file, ReadOptions};
use orchard_core::pipeline::{process, ProcessParams, Stage, UserTree};

/// Vehicle profile names on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum Vehicle {
    /// Differential drive: pivots at turn-around points in open headland.
    Diff,
    /// Ackermann: minimum turning radius, Dubins headland turns.
    Ackermann,
}

/// Arguments of `orchard process`.
#[derive(Debug, clap::Args)]
pub(crate) struct ProcessArgs {
    /// The map (PCD, LAS/LAZ or PLY).
    map: PathBuf,
    /// Output folder: classified.las, occupancy.pgm/.yaml, trees.json,
    /// graph.geojson, report.json.
    #[arg(long)]
    out: PathBuf,
    /// Pipeline parameters as JSON (any subset of the defaults; see `ProcessParams`).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Vehicle profile of the navigation graph.
    #[arg(long, value_enum, default_value_t = Vehicle::Diff)]
    vehicle: Vehicle,
    /// Minimum turning radius of an Ackermann vehicle, metres.
    #[arg(long)]
    turning_radius: Option<f32>,
    /// Tree positions to use instead of detection (map frame): JSON
    /// `[[x, y], ...]` or `[{"xy": [x, y], "crown_diameter_m": d}, ...]`.
    #[arg(long)]
    trees: Option<PathBuf>,
    /// Row lines to use instead of the row finder (map frame): JSON
    /// `[[[x, y], [x, y], ...], ...]`, one polyline per row.
    #[arg(long)]
    rows: Option<PathBuf>,
    /// No progress bar (for logs).
    #[arg(long)]
    quiet: bool,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

fn read_trees(path: &Path) -> anyhow::Result<Vec<UserTree>> {
    #[derive(serde::Deserialize)]
    #[serde(untagged)]
    enum Entry {
        Xy([f64; 2]),
        Tree(UserTree),
    }
    let entries: Vec<Entry> = read_json(path)?;
    Ok(entries.into_iter().map(|e| match e {
        Entry::Xy(xy) => UserTree { xy, crown_diameter_m: 2.0 },
        Entry::Tree(t) => t,
    }).collect())
}

fn params(args: &ProcessArgs) -> anyhow::Result<ProcessParams> {
    let mut p: ProcessParams = match &args.params {
        Some(f) => read_json(f)?,
        None => ProcessParams::default(),
    };
    p.graph.vehicle = match args.vehicle {
        Vehicle::Diff => VehicleProfile { kind: orchard_core::graph::VehicleKind::DifferentialDrive, ..p.graph.vehicle },
        Vehicle::Ackermann => VehicleProfile { kind: orchard_core::graph::VehicleKind::Ackermann, ..p.graph.vehicle },
    };
    if let Some(r) = args.turning_radius {
        p.graph.vehicle.min_turning_radius_m = r;
    }
    if let Some(f) = &args.trees {
        p.user_trees = Some(read_trees(f)?);
    }
    if let Some(f) = &args.rows {
        p.user_row_lines = Some(read_json(f)?);
    }
    Ok(p)
}

pub(crate) fn run(args: &ProcessArgs) -> anyhow::Result<()> {
    let params = params(args)?;
    let t0 = Instant::now();
    let cloud = read_file(&args.map, &ReadOptions::default())?.cloud;
    let read_s = t0.elapsed().as_secs_f64();
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(Stage::ALL.len() as u64) };
    bar.set_style(ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    let progress = |stage: Stage, fraction: f32| {
        if fraction <= 0.0 {
            bar.set_message(stage.name());
        } else if fraction >= 1.0 {
            bar.inc(1);
        }
        true
    };
    let detector = default_detector();
    let out = process(&cloud, &params, detector.as_ref(), &progress)?;
    bar.finish_and_clear();
    let t1 = Instant::now();
    out.write_dir(&cloud, &args.out)?;
    let write_s = t1.elapsed().as_secs_f64();
    println!("points      {}", cloud.len());
    println!("detector    {}", out.detector);
    println!("trees       {}", out.trees.len());
    println!("rows        {} (spacing {})", out.rows.rows.len(), out.rows.spacing_m.map_or("-".to_owned(), |s| format!("{s:.2} m")));
    println!("graph       {} nodes, {} edges ({:?})", out.graph.nodes.len(), out.graph.edges.len(), out.graph.vehicle.kind);
    println!("read        {read_s:.3} s");
    for (stage, s) in &out.timings {
        println!("{:<11} {s:.3} s", stage.name());
    }
    println!("write       {write_s:.3} s");
    println!("total       {:.3} s", t0.elapsed().as_secs_f64());
    println!("wrote       {}", args.out.display());
    Ok(())
}
