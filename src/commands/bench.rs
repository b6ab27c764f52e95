//! `echoslam bench slam`: the multi-world SLAM benchmark. Every world of a split (bundled worlds and
//! floors from the world generator, of varying size, corridor width and clutter, each with a route that
//! revisits its places forward and in reverse) × seeds × every default front-end; each run scored
//! against ground truth. Splits are disjoint: SLAM defaults are chosen on `train` and reported on `test`.
//!
//! Datasets are simulated once into `OUT/datasets/` and reused while their scenario is unchanged, so a
//! second bench with other SLAM parameters (`--slam FILE`) runs the SLAM alone.

use crate::evaluation::{self, Metrics};
use crate::output;
use crate::report::plots;
use crate::run_file::{default_slam_runs, RunFile};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use echoslam_slam::pipeline::SlamConfig;
use echoslam_worlds::GridFloorConfig;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum BenchCommand {
    /// SLAM against odometry on many worlds, seeds and front-ends, with a train / test split.
    Slam(SlamBenchArgs),
    /// Whole office runs of 1, 2, 5 and 10 km: wall time, peak memory and SLAM cost per frame.
    Long(crate::commands::bench_long::LongBenchArgs),
}

#[derive(Args)]
pub struct SlamBenchArgs {
    /// Which worlds: `train` (generated floors that defaults are chosen on), `test` (the bundled worlds
    /// and other generated floors, for reporting), `ci` (two short generated floors).
    #[arg(long, default_value = "test")]
    pub split: Split,
    /// Run seeds, comma-separated (default: 11,12,13,14 for train, 1,2,3 for test, 1 for ci). The seed drives
    /// drift, sensor noise and controllers; a generated floor's layout has its own seed.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
    /// Only the worlds whose name contains one of these, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Generated floors to run instead of the split's own, by layout seed: comma-separated seeds or
    /// inclusive ranges (`107-118,150`). A larger training set for choosing parameters, or floors of
    /// your own choice; the split's bundled worlds stay.
    #[arg(long, value_delimiter = ',', value_parser = parse_floor_seeds)]
    pub floors: Option<Vec<Vec<u64>>>,
    /// SLAM parameters merged key by key onto every run's config (a TOML file of `SlamConfig` keys
    /// such as `[loop_closure]`; the front-end stays each run's own).
    #[arg(long)]
    pub slam: Option<PathBuf>,
    /// Results folder (default: results/bench-slam-SPLIT).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Delete each simulated dataset once its runs are scored (saves disk; the next bench re-simulates).
    #[arg(long)]
    pub drop_datasets: bool,
}

/// A benchmark split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Test,
    Ci,
}

impl Split {
    fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
            Split::Ci => "ci",
        }
    }

    fn default_seeds(self) -> Vec<u64> {
        match self {
            Split::Train => vec![11, 12, 13, 14],
            Split::Test => vec![1, 2, 3],
            Split::Ci => vec![1],
        }
    }
}

/// One world of a split.
#[derive(Clone, Debug)]
pub struct BenchWorld {
    pub name: String,
    pub source: WorldSource,
}

#[derive(Clone, Debug)]
pub enum WorldSource {
    /// A bundled scenario, run as bundled with the bench's seed.
    Bundled(&'static str),
    /// A generated floor and the laps driven round its outer corridor.
    Floor { floor: GridFloorConfig, laps: u32, reverse_laps: u32, closing_laps: u32 },
}

/// Layout seeds of the generated floors of each split (disjoint).
const TRAIN_FLOOR_SEEDS: std::ops::RangeInclusive<u64> = 101..=106;
const TEST_FLOOR_SEEDS: std::ops::RangeInclusive<u64> = 201..=210;
const CI_FLOOR_SEEDS: std::ops::RangeInclusive<u64> = 301..=302;

/// splitmix64: the floor parameters as a pure function of the floor seed.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A generated floor whose size, corridor width, room size and clutter follow from `seed`: 1–3 rows and
/// 2–4 columns of rooms (one row: a long self-similar ring of parallel corridors), rooms 3–5 m,
/// corridors 1.2–2.4 m, three floors in four furnished.
pub fn generated_floor(seed: u64, short: bool) -> BenchWorld {
    let mut state = seed;
    let mut draw = || {
        state = mix(state);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let rows = if short { 1 } else { 1 + (draw() * 3.0) as u32 };
    let cols = if short { 2 } else { 2 + (draw() * 3.0) as u32 };
    let room_size_m = (30.0 + (draw() * 20.0).round()) / 10.0;
    let corridor_width_m = (12.0 + (draw() * 12.0).round()) / 10.0;
    let furnish = draw() < 0.75;
    let floor = GridFloorConfig {
        name: format!("floor-{seed}"),
        rows,
        cols,
        room_size_m,
        corridor_width_m,
        furnish,
        seed,
        ..GridFloorConfig::default()
    };
    let (laps, reverse_laps, closing_laps) = if short { (2, 1, 0) } else { (2, 1, 1) };
    BenchWorld { name: floor.name.clone(), source: WorldSource::Floor { floor, laps, reverse_laps, closing_laps } }
}

/// Most generated floors one bench takes through `--floors`.
const MAX_FLOORS: usize = 1000;

/// One item of `--floors`: a layout seed or an inclusive range `A-B` of them.
fn parse_floor_seeds(item: &str) -> Result<Vec<u64>, String> {
    let seed = |s: &str| s.trim().parse::<u64>().map_err(|_| format!("{s:?} is not a floor seed (a whole number ≥ 0)"));
    let (first, last) = match item.split_once('-') {
        Some((a, b)) => (seed(a)?, seed(b)?),
        None => (seed(item)?, seed(item)?),
    };
    if first > last {
        return Err(format!("{item:?}: a range runs from the smaller seed to the larger"));
    }
    if last - first >= MAX_FLOORS as u64 {
        return Err(format!("{item:?}: at most {MAX_FLOORS} floors"));
    }
    Ok((first..=last).collect())
}

/// The worlds of a split, with `floors` (layout seeds) in place of its generated floors when given.
fn split_worlds_with(split: Split, floors: Option<&[u64]>) -> Vec<BenchWorld> {
    let mut worlds = split_worlds(split);
    if let Some(floors) = floors {
        worlds.retain(|w| matches!(w.source, WorldSource::Bundled(_)));
        worlds.extend(floors.iter().map(|&s| generated_floor(s, split == Split::Ci)));
    }
    worlds
}

/// The worlds of a split.
pub fn split_worlds(split: Split) -> Vec<BenchWorld> {
    match split {
        Split::Train => TRAIN_FLOOR_SEEDS.map(|s| generated_floor(s, false)).collect(),
        Split::Test => echoslam_sim::scenario::bundled_names()
            .iter()
            .map(|&n| BenchWorld { name: n.to_string(), source: WorldSource::Bundled(n) })
            .chain(TEST_FLOOR_SEEDS.map(|s| generated_floor(s, false)))
            .collect(),
        Split::Ci => CI_FLOOR_SEEDS.map(|s| generated_floor(s, true)).collect(),
    }
}

/// The scenario TOML of one bench run, and the world file it needs (generated floors).
fn scenario_text(world: &BenchWorld, seed: u64) -> Result<(String, Option<String>)> {
    match &world.source {
        WorldSource::Bundled(name) => {
            let text = echoslam_sim::scenario::Scenario::bundled_text(name)
                .with_context(|| format!("no bundled scenario {name}"))?;
            let mut table: toml::Table = toml::from_str(text)?;
            table.insert("seed".into(), toml::Value::Integer(seed as i64));
            Ok((toml::to_string(&table)?, None))
        }
        WorldSource::Floor { floor, laps, reverse_laps, closing_laps } => {
            let spec = floor.to_spec().map_err(|e| anyhow::anyhow!("floor {}: {e}", floor.name))?;
            let world_text = toml::to_string(&spec).context("writing the generated floor as TOML")?;
            let text = format!(
                "# {name}: a generated floor ({rows} × {cols} rooms of {room} m, corridors {corridor} m, \
                 furnished: {furnish}), its outer corridor driven {laps} + {reverse_laps} reverse + {closing_laps} laps.\n\
                 world = \"{name}.world.toml\"\nrobot = \"pioneer-p3dx\"\nseed = {seed}\n\n\
                 [controller]\nkind = \"route\"\n\n[controller.route]\nroute = \"ring\"\nlaps = {laps}\n\
                 reverse_laps = {reverse_laps}\nclosing_laps = {closing_laps}\nspeed_m_s = 0.4\n\n\
                 [stop]\nduration_s = 3600.0\nwhen_controller_done = true\n\n\
                 [sampling]\nevery_m = 0.15\nevery_turn_deg = 10.0\n\n\
                 [drift]\nbias_factor = 0.25\nnoise_factor = 1.0\nleft_wheel_radius_error = 0.008\ntrack_error = 0.02\nslip_rate_per_m = 0.01\n\n\
                 [[sensors]]\nname = \"radar\"\npreset = \"x2-radar\"\n\n[[sensors]]\nname = \"sonar\"\npreset = \"batslam-sonar\"\n",
                name = floor.name,
                rows = floor.rows,
                cols = floor.cols,
                room = floor.room_size_m,
                corridor = floor.corridor_width_m,
                furnish = floor.furnish,
            );
            Ok((text, Some(world_text)))
        }
    }
}

/// Merges `overrides` onto `base` key by key (tables recursively, other values replaced).
fn merge(base: &mut toml::Table, overrides: &toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

/// Reads a `--slam` file: a table of SLAM parameters without a front-end.
fn read_overrides(path: &Path) -> Result<toml::Table> {
    let text = echoslam_numerics::input::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let table: toml::Table = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    if table.contains_key("frontend") {
        bail!("{}: frontend: the bench runs every default front-end; leave `frontend` out", path.display());
    }
    // Check the keys against a default config now, so a typo fails before any simulation.
    apply_overrides(&SlamConfig::default(), &table).with_context(|| format!("{}", path.display()))?;
    Ok(table)
}

fn apply_overrides(config: &SlamConfig, overrides: &toml::Table) -> Result<SlamConfig> {
    let mut table = toml::Table::try_from(config)?;
    merge(&mut table, overrides);
    let merged: SlamConfig = toml::Value::Table(table).try_into()?;
    merged.validate()?;
    Ok(merged)
}

/// One SLAM run of the bench, scored.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRun {
    pub world: String,
    pub seed: u64,
    pub frontend: String,
    pub frames: usize,
    pub distance_m: f64,
    pub odometry_mean_error_m: f64,
    pub map_mean_error_m: f64,
    /// Final map's mean position error ÷ odometry's.
    pub map_ratio: f64,
    /// Online estimate's mean position error ÷ odometry's.
    pub online_ratio: f64,
    pub closures_accepted: usize,
    /// Loop links of the final map that join places more than 0.6 m or 26° apart in truth.
    pub wrong_links: usize,
    pub closures_rejected: usize,
    pub ms_per_frame: f64,
    /// No worse than odometry and no wrong link in the final map.
    pub success: bool,
}

/// Ratios within this of 1 are a map equal to odometry: a map without a closure is the odometry, but
/// its error is summed along another path of floating-point operations (differences of 1e-15 are seen).
const SAME_AS_ODOMETRY: f64 = 1e-9;

/// A ratio above 1 (beyond rounding; or none: no odometry error to compare with) is a run worse than
/// odometry.
fn worse_than_odometry(ratio: f64) -> bool {
    !(ratio <= 1.0 + SAME_AS_ODOMETRY)
}

fn bench_runs(world: &str, seed: u64, metrics: &Metrics) -> Vec<BenchRun> {
    let odometry = metrics.odometry.trajectory.mean_position_error_m;
    metrics
        .slam
        .iter()
        .map(|(name, s)| {
            let loops = s.loop_closures.as_ref();
            let map_ratio = s.error_ratio_to_odometry.unwrap_or(f64::NAN);
            let wrong_links = loops.map_or(0, |l| l.incorrect);
            BenchRun {
                world: world.to_string(),
                seed,
                frontend: name.clone(),
                frames: metrics.frames,
                distance_m: metrics.distance_m,
                odometry_mean_error_m: odometry,
                map_mean_error_m: s.trajectory.mean_position_error_m,
                map_ratio,
                online_ratio: s.online_error_ratio_to_odometry.unwrap_or(f64::NAN),
                closures_accepted: loops.map_or(0, |l| l.links),
                wrong_links,
                closures_rejected: s.loop_closures_rejected,
                ms_per_frame: s.ms_per_frame.unwrap_or(f64::NAN),
                success: !worse_than_odometry(map_ratio) && wrong_links == 0,
            }
        })
        .collect()
}

/// Per world and front-end, over the seeds.
#[derive(Clone, Debug, Serialize)]
pub struct BenchSummary {
    pub world: String,
    pub frontend: String,
    pub runs: usize,
    pub median_map_ratio: f64,
    pub worst_map_ratio: f64,
    pub median_online_ratio: f64,
    pub wrong_links: usize,
    pub closures_accepted: usize,
    pub closures_rejected: usize,
    pub success_rate: f64,
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) }
}

pub fn summarise(runs: &[BenchRun]) -> Vec<BenchSummary> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in runs {
        let key = (r.world.clone(), r.frontend.clone());
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    keys.into_iter()
        .map(|(world, frontend)| {
            let group: Vec<&BenchRun> = runs.iter().filter(|r| r.world == world && r.frontend == frontend).collect();
            let mut map: Vec<f64> = group.iter().map(|r| r.map_ratio).collect();
            let mut online: Vec<f64> = group.iter().map(|r| r.online_ratio).collect();
            BenchSummary {
                runs: group.len(),
                median_map_ratio: median(&mut map),
                worst_map_ratio: map.iter().cloned().fold(f64::NAN, f64::max),
                median_online_ratio: median(&mut online),
                wrong_links: group.iter().map(|r| r.wrong_links).sum(),
                closures_accepted: group.iter().map(|r| r.closures_accepted).sum(),
                closures_rejected: group.iter().map(|r| r.closures_rejected).sum(),
                success_rate: group.iter().filter(|r| r.success).count() as f64 / group.len().max(1) as f64,
                world,
                frontend,
            }
        })
        .collect()
}

/// The Markdown report: the totals, then one row per world and front-end.
pub fn markdown(split: Split, seeds: &[u64], runs: &[BenchRun], summary: &[BenchSummary]) -> String {
    let mut s = String::new();
    let worse = runs.iter().filter(|r| worse_than_odometry(r.map_ratio)).count();
    let wrong = runs.iter().filter(|r| r.wrong_links > 0).count();
    let successes = runs.iter().filter(|r| r.success).count();
    let mut all: Vec<f64> = runs.iter().map(|r| r.map_ratio).collect();
    let _ = writeln!(s, "# SLAM benchmark, split `{}`, seeds {:?}\n", split.name(), seeds);
    let _ = writeln!(
        s,
        "{} runs: {} end worse than odometry, {} carry a wrong link in the final map, {} succeed \
         (no worse than odometry, no wrong link). Median final map ÷ odometry over all runs: {:.3}.\n",
        runs.len(),
        worse,
        wrong,
        successes,
        median(&mut all)
    );
    let _ = writeln!(
        s,
        "| World | Front-end | Runs | Final map ÷ odometry, median (worst) | Online ÷ odometry, median | Closures accepted (wrong) | Rejected | Success |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|");
    for r in summary {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} ({:.3}) | {:.3} | {} ({}) | {} | {:.0} % |",
            r.world,
            r.frontend,
            r.runs,
            r.median_map_ratio,
            r.worst_map_ratio,
            r.median_online_ratio,
            r.closures_accepted,
            r.wrong_links,
            r.closures_rejected,
            100.0 * r.success_rate
        );
    }
    let _ = writeln!(s, "\n![final map ÷ odometry](ratio.png)\n\nEvery run: `runs.json`; per world and seed: `runs/*/` (metrics.json, TUM trajectories, maps, events).");
    s
}

/// Results of one world and seed: its dataset (simulated or reused) scored under every SLAM run.
fn bench_one(out: &Path, world: &BenchWorld, seed: u64, overrides: Option<&toml::Table>, drop_dataset: bool) -> Result<Vec<BenchRun>> {
    let id = format!("{}-s{seed}", world.name);
    let dir = out.join("datasets").join(&id);
    output::create_dir(&dir)?;
    let (text, world_text) = scenario_text(world, seed)?;
    if let Some(world_text) = world_text {
        output::write_atomic(&dir.join(format!("{}.world.toml", world.name)), world_text.as_bytes())?;
    }
    let scenario_path = dir.join("scenario.toml");
    let dataset_dir = dir.join("dataset");
    let marker = dir.join("simulated.toml");
    // A dataset without its closing record (from an interrupted run, or older than checksums) is made again.
    let reusable = std::fs::read_to_string(&marker).is_ok_and(|t| t == text)
        && dataset_dir.join(echoslam_slam::dataset::CLOSED_FILE).exists();
    output::write_atomic(&scenario_path, text.as_bytes())?;
    let run_file = RunFile::load(&scenario_path.to_string_lossy()).with_context(|| format!("bench run {id}"))?;
    let run_file = RunFile { name: id.clone(), ..run_file };
    if !reusable {
        if dataset_dir.exists() {
            std::fs::remove_dir_all(&dataset_dir).with_context(|| format!("removing {}", dataset_dir.display()))?;
        }
        let _ = std::fs::remove_file(&marker);
        crate::commands::run::simulate(&run_file, &dataset_dir, echoslam_sensors::gpu::Backend::Cpu)?;
        output::write_atomic(&marker, text.as_bytes())?;
    }
    let configs: Vec<(String, SlamConfig)> = default_slam_runs(&run_file.scenario)?
        .into_iter()
        .map(|(name, config)| match overrides {
            Some(o) => apply_overrides(&config, o).map(|c| (name, c)),
            None => Ok((name, config)),
        })
        .collect::<Result<_>>()?;
    // Each run reads the frames as it goes: memory holds templates, maps and the frames' motion.
    let (runs, dataset) = crate::commands::slam::run_all_streamed(&configs, &dataset_dir).with_context(|| format!("bench run {id}"))?;
    let metrics = evaluation::evaluate(&dataset, &runs).with_context(|| format!("bench run {id}"))?;
    let run_dir = out.join("runs").join(&id);
    output::create_dir(&run_dir)?;
    output::write_json(&run_dir.join("metrics.json"), &metrics)?;
    output::write_tum(&run_dir.join("ground_truth.tum"), &evaluation::ground_truth(&dataset)?)?;
    output::write_tum(&run_dir.join("odometry.tum"), &evaluation::odometry_trajectory(&dataset))?;
    for run in &runs {
        output::write_slam_run(&run_dir, run)?;
        output::write_tum(&run_dir.join(format!("slam_{}_map.tum", run.name)), &evaluation::map_trajectory(run))?;
    }
    drop(dataset);
    if drop_dataset {
        std::fs::remove_dir_all(&dataset_dir).with_context(|| format!("removing {}", dataset_dir.display()))?;
        let _ = std::fs::remove_file(&marker);
    }
    let rows = bench_runs(&world.name, seed, &metrics);
    for r in &rows {
        eprintln!(
            "{id} {}: final map ÷ odometry {:.3}, online {:.3}, closures {} ({} wrong), rejected {}",
            r.frontend, r.map_ratio, r.online_ratio, r.closures_accepted, r.wrong_links, r.closures_rejected
        );
    }
    Ok(rows)
}

pub fn run(command: BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Slam(args) => slam_bench(args),
        BenchCommand::Long(args) => crate::commands::bench_long::run(args),
    }
}

fn slam_bench(args: SlamBenchArgs) -> Result<()> {
    let seeds = args.seeds.clone().unwrap_or_else(|| args.split.default_seeds());
    if seeds.is_empty() {
        bail!("--seeds: give at least one seed");
    }
    if seeds.iter().any(|&s| s > i64::MAX as u64) {
        bail!("--seeds: seeds must be ≤ {}", i64::MAX);
    }
    let floors: Option<Vec<u64>> = args.floors.as_ref().map(|items| {
        let mut seeds: Vec<u64> = items.iter().flatten().copied().collect();
        seeds.sort_unstable();
        seeds.dedup();
        seeds
    });
    if floors.as_ref().is_some_and(|f| f.len() > MAX_FLOORS) {
        bail!("--floors: at most {MAX_FLOORS} floors");
    }
    let mut worlds = split_worlds_with(args.split, floors.as_deref());
    if !args.only.is_empty() {
        worlds.retain(|w| args.only.iter().any(|o| w.name.contains(o.as_str())));
        if worlds.is_empty() {
            let names: Vec<String> = split_worlds_with(args.split, floors.as_deref()).into_iter().map(|w| w.name).collect();
            bail!("--only {:?}: no world of split {} matches (its worlds: {})", args.only, args.split.name(), names.join(", "));
        }
    }
    let overrides = args.slam.as_deref().map(read_overrides).transpose()?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("bench-slam-{}", args.split.name())));
    output::create_dir(&out)?;
    let jobs: Vec<(&BenchWorld, u64)> = worlds.iter().flat_map(|w| seeds.iter().map(move |&s| (w, s))).collect();
    eprintln!("bench slam, split {}: {} worlds × {} seeds → {}", args.split.name(), worlds.len(), seeds.len(), out.display());
    let results: Vec<Vec<BenchRun>> = jobs
        .par_iter()
        .map(|&(w, s)| bench_one(&out, w, s, overrides.as_ref(), args.drop_datasets))
        .collect::<Result<_>>()?;
    let runs: Vec<BenchRun> = results.into_iter().flatten().collect();
    let summary = summarise(&runs);
    output::write_json(&out.join("runs.json"), &serde_json::json!({ "split": args.split, "seeds": seeds, "runs": runs, "summary": summary }))?;
    let report = markdown(args.split, &seeds, &runs, &summary);
    output::write_atomic(&out.join("report.md"), report.as_bytes())?;
    let labels: Vec<String> = summary.iter().map(|r| format!("{} {}", r.world, r.frontend)).collect();
    let values: Vec<f64> = summary.iter().map(|r| r.median_map_ratio).collect();
    plots::bars(&out.join("ratio.png"), "Final map ÷ odometry (median over seeds)", "world, front-end", "ratio", &labels, &values)?;
    println!("{report}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_not_worse_than_odometry_but_any_real_excess_or_no_ratio_is() {
        assert!(!worse_than_odometry(1.0 + 5e-15), "a map without a closure, summed another way");
        assert!(!worse_than_odometry(0.5));
        assert!(worse_than_odometry(1.0 + 1e-6));
        assert!(worse_than_odometry(f64::NAN), "no odometry error to compare with");
        let split_seeds = Split::Train.default_seeds();
        assert!(split_seeds.iter().all(|s| !Split::Test.default_seeds().contains(s)), "{split_seeds:?}");
    }

    #[test]
    fn splits_are_disjoint_and_floors_deterministic() {
        let train: Vec<String> = split_worlds(Split::Train).into_iter().map(|w| w.name).collect();
        let test: Vec<String> = split_worlds(Split::Test).into_iter().map(|w| w.name).collect();
        let ci: Vec<String> = split_worlds(Split::Ci).into_iter().map(|w| w.name).collect();
        assert!(train.iter().all(|n| !test.contains(n) && !ci.contains(n)));
        assert!(test.iter().all(|n| !ci.contains(n)));
        assert!(test.len() >= 15, "{test:?}");
        let (a, b) = (generated_floor(205, false), generated_floor(205, false));
        assert_eq!(format!("{:?}", a.source), format!("{:?}", b.source));
        for w in split_worlds(Split::Train).iter().chain(&split_worlds(Split::Test)) {
            if let WorldSource::Floor { floor, .. } = &w.source {
                floor.validate().unwrap_or_else(|e| panic!("{}: {e}", w.name));
            }
        }
    }

    #[test]
    fn floor_seeds_take_ranges_and_refuse_what_is_not_one() {
        assert_eq!(parse_floor_seeds("107-110"), Ok(vec![107, 108, 109, 110]));
        assert_eq!(parse_floor_seeds(" 150"), Ok(vec![150]));
        for (bad, says) in [("110-107", "smaller"), ("x", "not a floor seed"), ("-3", "not a floor seed"), ("0-5000", "at most")] {
            let err = parse_floor_seeds(bad).unwrap_err();
            assert!(err.contains(says), "{bad}: {err}");
        }
        let worlds = split_worlds_with(Split::Test, Some(&[150, 151]));
        let names: Vec<&str> = worlds.iter().map(|w| w.name.as_str()).collect();
        assert!(names.contains(&"office") && names.contains(&"floor-150") && !names.contains(&"floor-201"), "{names:?}");
        assert_eq!(split_worlds_with(Split::Train, Some(&[107])).len(), 1);
    }

    #[test]
    fn overrides_merge_and_bad_keys_name_the_field() {
        let o: toml::Table = toml::from_str("[loop_closure]\nsequence_length = 7\n").unwrap();
        let merged = apply_overrides(&SlamConfig::default(), &o).unwrap();
        assert_eq!(merged.loop_closure.sequence_length, 7);
        assert_eq!(merged.pose_cells, SlamConfig::default().pose_cells);
        let typo: toml::Table = toml::from_str("[loop_closure]\nsequence_lenght = 7\n").unwrap();
        let err = format!("{:#}", apply_overrides(&SlamConfig::default(), &typo).unwrap_err());
        assert!(err.contains("sequence_lenght"), "{err}");
        let bad: toml::Table = toml::from_str("[loop_closure]\nsequence_length = 0\n").unwrap();
        let err = format!("{:#}", apply_overrides(&SlamConfig::default(), &bad).unwrap_err());
        assert!(err.contains("loop_closure.sequence_length"), "{err}");
    }
}
