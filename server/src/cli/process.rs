//! `orchard process MAP --out DIR`: the whole pipeline on one map.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};
use orchard_core::detect::default_detector;
use orchard_core::graph::VehicleProfile;
use orchard_core::io::{read_file, ReadOptions};
use orchard_core::pipeline::{process, ProcessOutput, ProcessParams, Stage, UserTree};
use orchard_core::route::{Goal, RouteQuery, Router};
use orchard_server::recording::{self, Layers, Options, TreeBox};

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
    /// Also write a Rerun recording of the results to FILE (a build with
    /// `--features rerun`; open it with the viewer of rerun 0.36).
    #[arg(long, value_name = "FILE")]
    rrd: Option<PathBuf>,
    /// Put the whole cloud in the recording (default: at most 500,000 points).
    #[arg(long, requires = "rrd")]
    rrd_full: bool,
    /// A route to draw in the recording, map frame, heading in radians:
    /// `X,Y,HEADING:X,Y,HEADING` (start:goal). May be repeated.
    #[arg(long, requires = "rrd", value_name = "START:GOAL")]
    rrd_route: Vec<String>,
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

/// A `X,Y,HEADING:X,Y,HEADING` route request (map frame).
fn parse_route(text: &str) -> anyhow::Result<[[f64; 3]; 2]> {
    let pose = |p: &str| -> Option<[f64; 3]> {
        let v: Vec<f64> = p.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().ok()?;
        <[f64; 3]>::try_from(v).ok().filter(|v| v.iter().all(|x| x.is_finite()))
    };
    let parsed = text.split_once(':').and_then(|(a, b)| Some([pose(a)?, pose(b)?]));
    parsed.with_context(|| format!("--rrd-route `{text}`: expected X,Y,HEADING:X,Y,HEADING (map frame, radians)"))
}

/// Writes the Rerun recording of `out`, with the routes asked for.
fn write_recording(args: &ProcessArgs, cloud: &orchard_core::PointCloud, out: &ProcessOutput, path: &Path) -> anyhow::Result<()> {
    let t = Instant::now();
    let router = Router::new(out.graph.clone());
    let mut buffers = router.buffers();
    let mut routes = Vec::new();
    for text in &args.rrd_route {
        let [s, g] = parse_route(text)?;
        let query = RouteQuery { start: out.graph.to_local(s[0], s[1], s[2]), goal: Goal::Pose(out.graph.to_local(g[0], g[1], g[2])) };
        routes.push(router.route(&query, &mut buffers).with_context(|| format!("--rrd-route `{text}`"))?);
    }
    let trees: Vec<TreeBox> = out.trees.iter().map(|t| TreeBox { id: t.id, min: t.min, max: t.max }).collect();
    let layers = Layers { cloud, classes: &out.classes, trees: &trees, graph: &out.graph, routes: &routes };
    let rec = recording::encode(&layers, &Options::full_cloud(args.rrd_full))?;
    std::fs::write(path, &rec.bytes).with_context(|| format!("writing {}", path.display()))?;
    println!(
        "recording   {:.3} s: {} ({} points, one in {}; {:.1} MB)",
        t.elapsed().as_secs_f64(),
        path.display(),
        rec.points,
        rec.stride,
        rec.bytes.len() as f64 / 1e6,
    );
    Ok(())
}

pub(crate) fn run(args: &ProcessArgs) -> anyhow::Result<()> {
    if args.rrd.is_some() && !recording::ENABLED {
        anyhow::bail!(recording::NO_RERUN_SUPPORT);
    }
    for text in &args.rrd_route {
        parse_route(text)?;
    }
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
    if let Some(path) = &args.rrd {
        write_recording(args, &cloud, &out, path)?;
    }
    println!("total       {:.3} s", t0.elapsed().as_secs_f64());
    println!("wrote       {}", args.out.display());
    Ok(())
}
