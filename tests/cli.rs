//! End-to-end tests of the application binary: a short run writes every result file, bad input gives a
//! clear error and no panic, an interrupted run leaves a readable prefix and a message on rerun.

use std::path::Path;
use std::process::{Command, Output};

fn echoslam(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_echoslam")).args(args).current_dir(dir).output().expect("the binary starts")
}

/// Writes `short.toml` (the short run over `distance_m`) in `dir` and simulates it into `dir/dataset`.
fn simulate_short(dir: &Path, distance_m: f64) {
    std::fs::write(dir.join("short.toml"), SHORT_RUN.replace("distance_m = 8.0", &format!("distance_m = {distance_m:?}"))).unwrap();
    // Full storage: the tests that use it edit frames.bin's records.
    let o = echoslam(&["simulate", "short.toml", "--out", "dataset", "--dataset", "full"], dir);
    assert!(o.status.success(), "simulate failed: {}", stderr(&o));
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A short arena run (sonar only, a few metres) so the whole pipeline runs in seconds.
const SHORT_RUN: &str = r#"
world = "arena"
robot = "pioneer-p3dx"
seed = 3

[controller]
kind = "meander"

[stop]
distance_m = 8.0
duration_s = 120.0

[sampling]
every_m = 0.15

[[sensors]]
name = "sonar"
preset = "batslam-sonar"
"#;

fn assert_clean_failure(o: &Output, needle: &str) {
    let err = stderr(o);
    assert!(!o.status.success(), "expected a failure, got success; stderr: {err}");
    assert!(!err.contains("panicked"), "panicked: {err}");
    assert!(err.contains(needle), "stderr should mention {needle:?}: {err}");
}

#[test]
fn short_run_writes_every_result_and_a_readable_recording() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT_RUN).unwrap();
    let o = echoslam(&["run", "short.toml", "--out", "out"], dir.path());
    assert!(o.status.success(), "run failed: {}", stderr(&o));
    let out = dir.path().join("out");
    for file in ["metrics.json", "report.md", "ground_truth.tum", "odometry.tum", "run-status.json", "dataset/header.json", "dataset/frames.zst"] {
        assert!(out.join(file).is_file(), "missing {file}");
    }
    let metrics: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let slam = metrics["metrics"]["slam"].as_array().expect("slam runs");
    assert_eq!(slam.len(), 1, "one front-end for one sonar");
    let frames = metrics["metrics"]["frames"].as_u64().unwrap();
    assert!(frames >= 40, "8 m at a frame every 15 cm gives about 53 frames, got {frames}");
    // Every image the report links to exists.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let images: Vec<&str> = report.split("](").skip(1).filter_map(|s| s.split(')').next()).filter(|s| s.ends_with(".png")).collect();
    assert!(images.len() >= 5, "report links {} plots", images.len());
    for image in images {
        let bytes = std::fs::read(out.join(image)).unwrap_or_else(|_| panic!("report links missing {image}"));
        assert_eq!(&bytes[1..4], b"PNG", "{image} is not a PNG");
    }
    // The TUM files have one pose per frame.
    let tum = std::fs::read_to_string(out.join("ground_truth.tum")).unwrap();
    assert_eq!(tum.lines().filter(|l| !l.starts_with('#')).count() as u64, frames);
    #[cfg(feature = "rerun")]
    {
        let file = std::fs::File::open(out.join("recording.rrd")).expect("recording.rrd");
        let messages = re_log_encoding::DecoderApp::decode_lazy(std::io::BufReader::new(file))
            .collect::<Result<Vec<_>, _>>()
            .expect("the recording decodes");
        // Store info first, then data chunks (the SDK batches many log calls into one chunk message).
        assert!(format!("{:?}", messages[0]).starts_with("SetStoreInfo"), "the recording starts with its store info");
        let data = messages.iter().filter(|m| format!("{m:?}").starts_with("ArrowMsg")).count();
        assert!(data >= 3, "only {data} data messages in the recording");
        let text = format!("{messages:?}");
        for entity in ["world/mesh", "trajectory/ground_truth", "pose_cells_xy", "experience_map/nodes", "template", "waveforms/sonar"] {
            assert!(text.contains(entity), "the recording has no entity {entity}");
        }
    }
}

/// The antenna sweep renders every pattern in one simulation per seed, yet each row is what a run of that
/// pattern alone gives: its job file, run on its own, reproduces the row's SLAM errors exactly.
#[test]
fn antenna_sweep_rows_equal_runs_of_their_job_files() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT_RUN.replace("distance_m = 8.0", "distance_m = 3.0")).unwrap();
    let patterns = ["x2-radar-isotropic", "x2-radar-doughnut", "batslam-sonar-monaural"];
    let o = echoslam(&["sweep", "antenna", "short.toml", "--patterns", &patterns.join(","), "--seeds", "2", "--out", "sweep", "--jobs", "jobs"], dir.path());
    assert!(o.status.success(), "sweep failed: {}", stderr(&o));
    let sweep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("sweep/sweep.json")).unwrap()).unwrap();
    let rows = sweep["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 6, "three patterns, two seeds");
    for (i, row) in rows.iter().enumerate() {
        let (seed, pattern) = (i / 3, patterns[i % 3]);
        assert_eq!(row["setting"], pattern);
        assert_eq!(row["seed"], 3 + seed as u64, "the scenario's seed, then the next");
        let job = format!("jobs/antenna-{pattern}-seed{seed}.toml");
        let out = format!("run-{pattern}-{seed}");
        let o = echoslam(&["run", &job, "--out", &out, "--no-rrd"], dir.path());
        assert!(o.status.success(), "run of {job} failed: {}", stderr(&o));
        let metrics: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join(&out).join("metrics.json")).unwrap()).unwrap();
        let runs = metrics["metrics"]["slam"].as_array().expect("slam runs");
        let swept = row["slam"].as_array().expect("row runs");
        assert_eq!(runs.len(), swept.len(), "{pattern}: front-ends");
        for (run, s) in runs.iter().zip(swept) {
            assert_eq!(run["name"], s["name"], "{pattern}: run names");
            assert_eq!(run["trajectory"]["mean_position_error_m"], s["mean_error_m"], "{job} {}: SLAM error", s["name"]);
            let share = &run["template_sharing"]["single_experience_share"];
            assert!(share.is_number() && *share == s["single_experience_share"], "{job} {}: template sharing {share} against {}", s["name"], s["single_experience_share"]);
        }
    }
    // The seeds are replicates: other drift (and noise).
    assert_ne!(rows[0]["odometry_mean_error_m"], rows[3]["odometry_mean_error_m"]);
    let md = std::fs::read_to_string(dir.path().join("sweep/sweep.md")).unwrap();
    assert!(md.contains("Means over 2 seeds") && md.contains("range over seeds"), "{md}");
}

/// The drift sweep's runs read templates made once, yet a run is what a run of its job file gives: the
/// job re-simulates with that drift (the mirrored replicate too), and its errors equal the sweep's.
#[test]
fn drift_sweep_runs_equal_runs_of_their_job_files() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT_RUN.replace("distance_m = 8.0", "distance_m = 4.0")).unwrap();
    let o = echoslam(&["sweep", "drift", "short.toml", "--bias", "0,2", "--seeds", "2", "--out", "sweep", "--jobs", "jobs"], dir.path());
    assert!(o.status.success(), "sweep failed: {}", stderr(&o));
    let sweep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("sweep/sweep.json")).unwrap()).unwrap();
    let runs = sweep["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 4, "2 levels × 2 replicates");
    for run in runs {
        let (b, r) = (run["bias_factor"].as_f64().unwrap(), run["replicate"].as_u64().unwrap());
        assert_eq!(run["mirror_noise"], r == 1, "replicate {r} of a pair");
        let (job, out) = (format!("jobs/drift-b{b}-a1-r{r}.toml"), format!("run-b{b}-r{r}"));
        let o = echoslam(&["run", &job, "--out", &out, "--no-rrd"], dir.path());
        assert!(o.status.success(), "run of {job} failed: {}", stderr(&o));
        let metrics: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join(&out).join("metrics.json")).unwrap()).unwrap();
        assert_eq!(metrics["metrics"]["odometry"]["trajectory"]["mean_position_error_m"], run["odometry_mean_error_m"], "{job}: odometry");
        let slam = metrics["metrics"]["slam"].as_array().expect("slam runs");
        let swept = run["slam"].as_array().expect("swept runs");
        assert_eq!(slam.len(), swept.len());
        for (alone, s) in slam.iter().zip(swept) {
            assert_eq!(alone["name"], s["name"]);
            assert_eq!(alone["trajectory"]["mean_position_error_m"], s["mean_error_m"], "{job} {}: SLAM error", s["name"]);
            assert_eq!(alone["trajectory"]["rmse_position_error_m"], s["ate_m"], "{job} {}: ATE", s["name"]);
        }
    }
    // The two levels drift differently, and so do the two replicates of a pair.
    assert_ne!(runs[0]["odometry_mean_error_m"], runs[2]["odometry_mean_error_m"]);
    assert_ne!(runs[0]["odometry_mean_error_m"], runs[1]["odometry_mean_error_m"]);
    let md = std::fs::read_to_string(dir.path().join("sweep/sweep.md")).unwrap();
    assert!(md.contains("Breakdown") && md.contains("10–90 %"), "{md}");
    assert_eq!(&std::fs::read(dir.path().join("sweep/drift_sweep.png")).unwrap()[1..4], b"PNG");
}

/// A dataset → BatSLAM 2.0 .mat → dataset gives back the sonar's frames and header byte for byte; bad
/// inputs are clear errors that leave nothing behind.
#[test]
fn batslam_mat_round_trip_is_exact_and_bad_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    simulate_short(dir.path(), 3.0);
    let o = echoslam(&["convert", "dataset", "run.mat"], dir.path());
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("echoes stored exactly"));
    let o = echoslam(&["convert", "run.mat", "back"], dir.path());
    assert!(o.status.success(), "import failed: {}", stderr(&o));
    for file in ["frames.bin", "header.json"] {
        assert!(std::fs::read(dir.path().join("dataset").join(file)).unwrap() == std::fs::read(dir.path().join("back").join(file)).unwrap(), "{file} differs");
    }
    std::fs::write(dir.path().join("garbage.mat"), b"MATLAB 5.0 MAT-file, not really").unwrap();
    assert_clean_failure(&echoslam(&["convert", "garbage.mat", "out"], dir.path()), "garbage.mat: not a readable MAT-file");
    assert!(!dir.path().join("out").exists());
    assert_clean_failure(&echoslam(&["convert", "dataset", "other"], dir.path()), "one side must be a BatSLAM 2.0 .mat file");
    assert_clean_failure(&echoslam(&["convert", "dataset", "x.mat", "--sensor", "radar"], dir.path()), "--sensor radar");
    assert!(!dir.path().join("x.mat").exists());
    assert_clean_failure(&echoslam(&["convert", "run.mat", "back"], dir.path()), "back");
}

/// A run that fails says so in its status, and a rerun keeps its files aside as a failed run, not an
/// interrupted one.
#[test]
fn a_failed_run_is_not_taken_for_an_interrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT_RUN.replace("distance_m = 8.0", "distance_m = 2.0")).unwrap();
    std::fs::write(dir.path().join("not-a-folder"), b"").unwrap();
    // The recording cannot be written: the run fails after its dataset is complete.
    let o = echoslam(&["run", "short.toml", "--out", "out", "--rrd", "not-a-folder/x.rrd"], dir.path());
    assert!(!o.status.success());
    let status: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/run-status.json")).unwrap()).unwrap();
    assert_eq!(status["state"], "failed");
    assert!(status["error"].as_str().unwrap().contains("rerun recording"), "{status}");
    let o = echoslam(&["run", "short.toml", "--out", "out", "--no-rrd"], dir.path());
    assert!(o.status.success(), "rerun failed: {}", stderr(&o));
    assert!(stderr(&o).contains("failed (opening the rerun recording"), "{}", stderr(&o));
    assert!(dir.path().join("out/failed-1/dataset/frames.zst").is_file());
}

/// Job files of a scenario that names its world by a relative path run from any folder.
#[test]
fn job_files_resolve_relative_paths() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let world = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/worlds/data/arena.toml")).unwrap();
    std::fs::write(sub.join("my-arena.toml"), world).unwrap();
    let scenario = SHORT_RUN.replace("distance_m = 8.0", "distance_m = 2.0").replace("world = \"arena\"", "world = \"my-arena.toml\"");
    std::fs::write(sub.join("short.toml"), scenario).unwrap();
    let o = echoslam(&["sweep", "drift", "sub/short.toml", "--bias", "0", "--seeds", "1", "--out", "sweep", "--jobs", "jobs"], dir.path());
    assert!(o.status.success(), "sweep failed: {}", stderr(&o));
    let job = std::fs::read_to_string(dir.path().join("jobs/drift-b0-a1-r0.toml")).unwrap();
    assert!(job.contains(&std::fs::canonicalize(sub.join("my-arena.toml")).unwrap().display().to_string()), "{job}");
    let o = echoslam(&["run", "drift-b0-a1-r0.toml", "--out", "run", "--no-rrd"], &dir.path().join("jobs"));
    assert!(o.status.success(), "the job does not run from its folder: {}", stderr(&o));
}

/// `slam --stream` refuses the options it would ignore.
#[test]
fn slam_stream_refuses_options_it_ignores() {
    let dir = tempfile::tempdir().unwrap();
    assert_clean_failure(&echoslam(&["slam", "-", "--stream", "--out", "x"], dir.path()), "--out x: with --stream");
    std::fs::write(dir.path().join("a.toml"), "").unwrap();
    assert_clean_failure(&echoslam(&["slam", "-", "--stream", "--config", "a.toml", "--config", "a.toml"], dir.path()), "--stream runs one configuration");
}

/// A stream gives one estimate line per frame, then one `finish` line with the finished map: a pose
/// per frame, equal to what `slam` writes as the final map for the same configuration.
#[test]
fn slam_stream_ends_with_the_finished_map() {
    let dir = tempfile::tempdir().unwrap();
    simulate_short(dir.path(), 3.0);
    let header = std::fs::read(dir.path().join("dataset/header.json")).unwrap();
    let mut stream = b"ECHOSLM1".to_vec();
    stream.extend_from_slice(&(header.len() as u64).to_le_bytes());
    stream.extend_from_slice(&header);
    stream.extend_from_slice(&std::fs::read(dir.path().join("dataset/frames.bin")).unwrap());
    std::fs::write(dir.path().join("stream.bin"), stream).unwrap();
    let o = echoslam(&["slam", "stream.bin", "--stream"], dir.path());
    assert!(o.status.success(), "slam --stream failed: {}", stderr(&o));
    let lines: Vec<serde_json::Value> =
        String::from_utf8(o.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let (finish, estimates) = lines.split_last().expect("at least the finish line");
    assert!(estimates.len() > 10, "{} frames", estimates.len());
    assert!(estimates.iter().all(|e| e.get("pose").is_some()), "every line but the last is an estimate");
    let map = finish["finish"]["map_trajectory"].as_array().expect("a finished map");
    assert_eq!(map.len(), estimates.len(), "one finished pose per frame");
    assert!(finish["finish"]["events"].is_array());
    std::fs::write(dir.path().join("default.toml"), "").unwrap();
    let o = echoslam(&["slam", "dataset", "--config", "default.toml", "--out", "batch"], dir.path());
    assert!(o.status.success(), "slam failed: {}", stderr(&o));
    let tum = std::fs::read_to_string(dir.path().join("batch/slam_default_map.tum")).unwrap();
    let rows: Vec<Vec<f64>> = tum
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), map.len());
    for (row, pose) in rows.iter().zip(map) {
        let (x, y) = (pose["x_m"].as_f64().unwrap(), pose["y_m"].as_f64().unwrap());
        assert!((row[1] - x).abs() < 1e-6 && (row[2] - y).abs() < 1e-6, "batch {row:?} against stream {pose}");
    }
}

/// Sizes that a setting multiplies into an allocation are checked against the memory budget first: an
/// error naming the field and the size, no out-of-memory abort.
#[test]
fn absurd_sizes_are_refused_before_they_are_allocated() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| std::fs::write(dir.path().join(name), text).unwrap();
    write("window.toml", "preset = \"batslam-sonar\"\nrange_window = { max_m = 1e6 }\n");
    assert_clean_failure(&echoslam(&["echo", "--sensor", "window.toml", "--out", "x"], dir.path()), "range_window.max_m");
    write("fs.toml", "preset = \"batslam-sonar\"\nfs_hz = 1e15\n");
    assert_clean_failure(&echoslam(&["echo", "--sensor", "fs.toml", "--out", "x"], dir.path()), "memory budget");
    simulate_short(dir.path(), 1.0);
    write("coch.toml", "[frontend]\nkind = \"sonar_cochleogram\"\nsensor = \"sonar\"\nchannels = 1000000\ntime_bins = 20000\n");
    assert_clean_failure(&echoslam(&["slam", "dataset", "--config", "coch.toml", "--out", "x"], dir.path()), "frontend.channels: 1024 templates");
    // The budget is configurable: a tiny one refuses the default sonar too.
    let o = Command::new(env!("CARGO_BIN_EXE_echoslam"))
        .args(["echo", "--sensor", "batslam-sonar", "--out", "x"])
        .env("ECHOSLAM_MAX_MEMORY", "1M")
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_clean_failure(&o, "memory budget 1.0 MiB");
    assert!(!dir.path().join("x").exists());
}

/// A route plan is made as it is driven: 10⁹ laps start at once and run until the stop rule.
#[test]
fn a_billion_laps_run_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = "world = \"office\"\n[controller]\nkind = \"route\"\n[controller.route]\nroute = \"main_loop\"\nlaps = 1000000000\n\
                    [stop]\nduration_s = 3.0\n[[sensors]]\npreset = \"batslam-sonar\"\n";
    std::fs::write(dir.path().join("laps.toml"), scenario).unwrap();
    let o = echoslam(&["simulate", "laps.toml", "--out", "dataset"], dir.path());
    assert!(o.status.success(), "simulate failed: {}", stderr(&o));
    let note = "note: the run ended at its time limit (stop.duration_s = 3 s) before the controller's end (stop.when_controller_done) was met";
    assert!(stderr(&o).contains(note), "{}", stderr(&o));
    let closed: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("dataset/closed.json")).unwrap()).unwrap();
    assert!(closed["frames"].as_u64().unwrap() > 0, "{closed}");
}

/// A run that would fill the disk stops at the dataset's disk reserve, naming the setting, with its run
/// status saying so.
#[test]
fn a_run_stops_before_it_fills_the_disk() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), format!("{SHORT_RUN}\n[dataset]\ndisk_reserve_gb = 1e9\n")).unwrap();
    let o = echoslam(&["run", "short.toml", "--out", "out", "--no-rrd"], dir.path());
    assert_clean_failure(&o, "GB reserve `dataset.disk_reserve_gb` keeps free");
    let status = std::fs::read_to_string(dir.path().join("out/run-status.json")).unwrap();
    assert!(status.contains("\"failed\"") && status.contains("disk_reserve_gb"), "{status}");
    std::fs::write(dir.path().join("bad.toml"), format!("{SHORT_RUN}\n[dataset]\ndisk_reserve_gb = -1\n")).unwrap();
    assert_clean_failure(&echoslam(&["simulate", "bad.toml", "--out", "x"], dir.path()), "dataset.disk_reserve_gb: must be finite and ≥ 0");
}

/// A robot that makes no progress stops the run with an error naming where it is, instead of running
/// on with a stop rule it can never meet.
#[test]
fn a_stuck_robot_stops_the_run_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("still.csv"), "t_s,v_m_s,omega_rad_s\n0,0,0\n1000,0,0\n").unwrap();
    let scenario = "world = \"arena\"\n[controller]\nkind = \"replay\"\n[controller.replay]\nfile = \"still.csv\"\n\
                    [stop]\ndistance_m = 5.0\n[watchdog]\nstuck_after_s = 5.0\n[[sensors]]\npreset = \"batslam-sonar\"\n";
    std::fs::write(dir.path().join("still.toml"), scenario).unwrap();
    let o = echoslam(&["simulate", "still.toml", "--out", "dataset"], dir.path());
    assert_clean_failure(&o, "watchdog.stuck_after_s: the robot drove 0.000 m in the last 5 s");
    assert!(stderr(&o).contains("is stuck at ("), "{}", stderr(&o));
}

/// `run --out DIR` writes only into its own folders: a folder of someone else's files is refused unless
/// forced, and a rerun replaces exactly what the finished run wrote, nothing beside it.
#[test]
fn run_never_replaces_files_it_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT_RUN.replace("distance_m = 8.0", "distance_m = 1.0")).unwrap();
    std::fs::create_dir(dir.path().join("mine")).unwrap();
    std::fs::write(dir.path().join("mine/report.md"), "my notes").unwrap();
    assert_clean_failure(&echoslam(&["run", "short.toml", "--out", "mine", "--no-rrd"], dir.path()), "not an echoslam run's results (e.g. report.md)");
    assert_eq!(std::fs::read_to_string(dir.path().join("mine/report.md")).unwrap(), "my notes");
    let o = echoslam(&["run", "short.toml", "--out", "out", "--no-rrd"], dir.path());
    assert!(o.status.success(), "run failed: {}", stderr(&o));
    std::fs::write(dir.path().join("out/notes.txt"), "keep").unwrap();
    std::fs::write(dir.path().join("out/dataset/notes.txt"), "keep").unwrap();
    let o = echoslam(&["run", "short.toml", "--out", "out", "--no-rrd"], dir.path());
    assert!(o.status.success(), "rerun failed: {}", stderr(&o));
    for kept in ["out/notes.txt", "out/dataset/notes.txt"] {
        assert_eq!(std::fs::read_to_string(dir.path().join(kept)).unwrap(), "keep", "{kept}");
    }
    let status: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/run-status.json")).unwrap()).unwrap();
    let files: Vec<&str> = status["files"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
    assert!(files.contains(&"dataset/frames.zst") && files.contains(&"metrics.json") && !files.contains(&"notes.txt"), "{files:?}");
    let o = echoslam(&["run", "short.toml", "--out", "mine", "--no-rrd", "--force"], dir.path());
    assert!(o.status.success(), "forced run failed: {}", stderr(&o));
}

/// Datasets too short to evaluate say so; absurd drift factors are refused.
#[test]
fn short_datasets_and_absurd_drift_are_named() {
    let dir = tempfile::tempdir().unwrap();
    simulate_short(dir.path(), 1.0);
    let header: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("dataset/header.json")).unwrap()).unwrap();
    let record = header["record_layout"]["record_bytes"].as_u64().unwrap() as usize;
    let frames = std::fs::read(dir.path().join("dataset/frames.bin")).unwrap();
    for n in [0usize, 1] {
        let d = dir.path().join(format!("d{n}"));
        std::fs::create_dir(&d).unwrap();
        std::fs::copy(dir.path().join("dataset/header.json"), d.join("header.json")).unwrap();
        std::fs::write(d.join("frames.bin"), &frames[..n * record]).unwrap();
    }
    assert_clean_failure(&echoslam(&["slam", "d0", "--out", "s0"], dir.path()), "no frames");
    let o = echoslam(&["slam", "d1", "--out", "s1"], dir.path());
    assert!(o.status.success(), "slam on 1 frame failed: {}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("the dataset has 1 frame"));
    assert_clean_failure(&echoslam(&["drift", "dataset", "--bias", "1e300", "--out", "x"], dir.path()), "drift.bias_factor: must be ≤ 100, got 1e300");
    assert!(!dir.path().join("x").exists());
}

#[test]
fn an_unclosed_dataset_is_scored_with_a_warning_and_a_changed_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    simulate_short(dir.path(), 3.0);
    let unclosed = dir.path().join("unclosed");
    std::fs::create_dir(&unclosed).unwrap();
    for file in ["header.json", "frames.bin"] {
        std::fs::copy(dir.path().join("dataset").join(file), unclosed.join(file)).unwrap();
    }
    let o = echoslam(&["slam", "unclosed", "--out", "s1"], dir.path());
    assert!(o.status.success(), "slam on an unclosed dataset failed: {}", stderr(&o));
    assert!(stderr(&o).contains("warning: unclosed: dataset was not closed"), "{}", stderr(&o));
    // One bit of the first sonar sample of frame 0: the record stays valid, its checksum does not.
    let header: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("dataset/header.json")).unwrap()).unwrap();
    let fields = header["record_layout"]["fields"].as_array().unwrap();
    let echo = fields.iter().find(|f| f["name"].as_str().unwrap().contains("sonar")).expect("a sonar field");
    let offset = echo["offset"].as_u64().unwrap() as usize;
    let path = dir.path().join("dataset/frames.bin");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[offset] ^= 1;
    std::fs::write(&path, &bytes).unwrap();
    assert_clean_failure(&echoslam(&["slam", "dataset", "--out", "s2"], dir.path()), "frames 0–");
    assert_clean_failure(&echoslam(&["slam", "dataset", "--out", "s3"], dir.path()), "checksum");
}

#[test]
fn folders_named_like_bundled_worlds_presets_and_scenarios_do_not_hide_them() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["arena", "batslam-sonar-monaural", "office"] {
        std::fs::create_dir(dir.path().join(name)).unwrap();
    }
    let o = echoslam(&["echo", "--world", "arena", "--pose", "2,2,0", "--sensor", "batslam-sonar-monaural", "--out", "e"], dir.path());
    assert!(o.status.success(), "echo with shadowing folders failed: {}", stderr(&o));
    assert!(dir.path().join("e/paths.csv").is_file());
    // A folder that names no bundled scenario is refused as neither, not read as a file.
    assert_clean_failure(&echoslam(&["simulate", "arena/", "--out", "d"], dir.path()), "is neither a file nor a bundled scenario");
}

#[test]
fn echo_refuses_sensor_heights_under_the_floor_or_over_the_ceiling() {
    let dir = tempfile::tempdir().unwrap();
    let under = echoslam(&["echo", "--world", "arena", "--pose", "2,2,0,-0.5", "--out", "e"], dir.path());
    assert_clean_failure(&under, "the emitter is at z = -0.5 m, outside world arena's free height (floor 0 m, ceiling 2.5 m)");
    assert_clean_failure(&echoslam(&["echo", "--world", "arena", "--pose", "2,2,0,9", "--out", "e"], dir.path()), "ceiling 2.5 m");
    assert!(!dir.path().join("e").exists(), "nothing is written for a refused pose");
}

#[test]
fn a_sensor_mount_over_the_ceiling_is_refused_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let low = r#"
name = "crawlspace"
height_m = 0.12
floor_material = "concrete"
bounds_m = [-0.5, -0.5, 4.5, 4.5]

[[walls]]
name = "room"
points = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]
closed = true
height_m = 0.12
thickness_m = 0.1
material = "concrete"
"#;
    std::fs::write(dir.path().join("crawlspace.toml"), low).unwrap();
    let scenario = SHORT_RUN.replace(r#"world = "arena""#, r#"world = "crawlspace.toml""#).replace("[controller]", "[start]\nx_m = 2.0\ny_m = 2.0\n\n[controller]");
    std::fs::write(dir.path().join("low.toml"), scenario).unwrap();
    let o = echoslam(&["simulate", "low.toml", "--out", "d"], dir.path());
    assert_clean_failure(&o, "outside world crawlspace's free height (floor 0 m, ceiling 0.12 m)");
    assert!(stderr(&o).contains("sensors[0]"), "{}", stderr(&o));
}

/// Bad drift-sweep arguments are refused before anything is simulated, naming the flag.
#[test]
fn bad_drift_sweep_arguments_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (&["--bias", "0,-1"][..], "--bias"),
        (&["--bias", "1,0.5"][..], "increasing"),
        (&["--noise", "nan"][..], "--noise"),
        (&["--seeds", "0"][..], "--seeds"),
        (&["--fail-above-m", "0"][..], "--fail-above-m"),
    ] {
        let mut all = vec!["sweep", "drift", "office", "--out", "never"];
        all.extend_from_slice(args);
        assert_clean_failure(&echoslam(&all, dir.path()), needle);
        assert!(!dir.path().join("never").exists(), "{args:?} made a results folder");
    }
}

/// Runs of `slam` that share a front-end read one set of templates, and each gives what it gives alone.
#[test]
fn slam_runs_sharing_a_front_end_equal_their_runs_alone() {
    let dir = tempfile::tempdir().unwrap();
    simulate_short(dir.path(), 4.0);
    std::fs::write(dir.path().join("a.toml"), "").unwrap();
    std::fs::write(dir.path().join("b.toml"), "[experience_map]\nlocal_match_tolerance_m = inf\nlocal_match_tolerance_deg = inf\n[views.matcher]\nkind = \"euclidean\"\nadaptive_threshold = 2.0\n").unwrap();
    let o = echoslam(&["slam", "dataset", "--config", "a.toml", "--config", "b.toml", "--out", "both"], dir.path());
    assert!(o.status.success(), "slam failed: {}", stderr(&o));
    for name in ["a", "b"] {
        let o = echoslam(&["slam", "dataset", "--config", &format!("{name}.toml"), "--out", name], dir.path());
        assert!(o.status.success(), "slam {name} failed: {}", stderr(&o));
        for file in [format!("slam_{name}_map.tum"), format!("slam_{name}.tum")] {
            let together = std::fs::read(dir.path().join("both").join(&file)).unwrap();
            let alone = std::fs::read(dir.path().join(name).join(&file)).unwrap();
            assert!(together.len() > 100 && together == alone, "{file} differs");
        }
    }
    let a = std::fs::read(dir.path().join("both/slam_a_map.tum")).unwrap();
    let b = std::fs::read(dir.path().join("both/slam_b_map.tum")).unwrap();
    assert_ne!(a, b, "the two configurations map differently");
}

#[test]
fn interrupted_run_keeps_a_readable_prefix_and_says_so_on_rerun() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT_RUN).unwrap();
    let o = echoslam(&["simulate", "short.toml", "--out", "out/dataset", "--dataset", "full"], dir.path());
    assert!(o.status.success(), "simulate failed: {}", stderr(&o));
    // Cut the last record in half, as a kill during a write would (before the dataset is closed), and
    // mark the run as interrupted.
    std::fs::remove_file(dir.path().join("out/dataset/closed.json")).unwrap();
    let frames = dir.path().join("out/dataset/frames.bin");
    let len = std::fs::metadata(&frames).unwrap().len();
    let file = std::fs::OpenOptions::new().write(true).open(&frames).unwrap();
    file.set_len(len - 1000).unwrap();
    std::fs::write(dir.path().join("out/run-status.json"), r#"{"state":"simulating"}"#).unwrap();
    // SLAM runs on the prefix and says a partial frame was ignored.
    let o = echoslam(&["slam", "out/dataset", "--out", "slam"], dir.path());
    assert!(o.status.success(), "slam on the prefix failed: {}", stderr(&o));
    assert!(stderr(&o).contains("partial"), "no notice of the partial frame: {}", stderr(&o));
    assert!(dir.path().join("slam/metrics.json").is_file());
    // A rerun moves the interrupted files aside (nothing lost) and says where.
    let o = echoslam(&["run", "short.toml", "--out", "out", "--no-rrd"], dir.path());
    assert!(o.status.success(), "rerun failed: {}", stderr(&o));
    assert!(stderr(&o).contains("interrupted"), "no message about the interrupted run: {}", stderr(&o));
    assert!(dir.path().join("out/interrupted-1/dataset/frames.bin").is_file());
    // Running a finished run again replaces it.
    let first = std::fs::read(dir.path().join("out/dataset/frames.zst")).unwrap();
    let o = echoslam(&["run", "short.toml", "--out", "out", "--no-rrd"], dir.path());
    assert!(o.status.success(), "a run over a finished one failed: {}", stderr(&o));
    assert!(stderr(&o).contains("replacing the finished run"), "no message about the replaced run: {}", stderr(&o));
    assert_eq!(std::fs::read(dir.path().join("out/dataset/frames.zst")).unwrap(), first, "the same dataset again");
    // A run with bad input fails before it touches the finished run.
    std::fs::write(dir.path().join("bad.toml"), SHORT_RUN.replace(r#"world = "arena""#, r#"world = "no-such-world.toml""#)).unwrap();
    assert_clean_failure(&echoslam(&["run", "bad.toml", "--out", "out", "--no-rrd"], dir.path()), "no-such-world");
    assert_eq!(std::fs::read(dir.path().join("out/dataset/frames.zst")).unwrap(), first, "the finished run is kept");
}

#[test]
fn bad_input_gives_clear_errors_without_panics() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    std::fs::write(p.join("typo.toml"), SHORT_RUN.replace("[stop]", "[stop]\ndistanse_m = 3.0")).unwrap();
    assert_clean_failure(&echoslam(&["run", "typo.toml"], p), "distanse_m");
    std::fs::write(p.join("neg.toml"), SHORT_RUN.replace("every_m = 0.15", "every_m = -1.0")).unwrap();
    assert_clean_failure(&echoslam(&["run", "neg.toml"], p), "every_m");
    assert_clean_failure(&echoslam(&["run", "no-such-scenario"], p), "no-such-scenario");
    assert_clean_failure(&echoslam(&["echo", "--world", "nowhere"], p), "nowhere");
    assert_clean_failure(&echoslam(&["echo", "--sensor", "sonar9000"], p), "sonar9000");
    assert_clean_failure(&echoslam(&["echo", "--pose", "1,x,0"], p), "--pose");
    assert_clean_failure(&echoslam(&["echo", "--world", "office", "--pose=-50,0,0"], p), "outside world");
    assert_clean_failure(&echoslam(&["echo", "--world", "office", "--pose=0.05,0.05,0"], p), "inside a solid");
    assert_clean_failure(&echoslam(&["slam", "missing-dataset"], p), "missing-dataset");
    std::fs::create_dir_all(p.join("bad-dataset")).unwrap();
    std::fs::write(p.join("bad-dataset/header.json"), "{ not json").unwrap();
    std::fs::write(p.join("bad-dataset/frames.bin"), b"").unwrap();
    assert_clean_failure(&echoslam(&["slam", "bad-dataset"], p), "header.json");
    std::fs::write(p.join("world.toml"), "name = \"w\"\nheight_m = 3.0\n[[walls]]\npoints = [[0.0, 0.0], [4.0, 0.0]]\nthickness_m = -0.1\nheight_m = 2.5\nmaterial = \"concrete\"\n").unwrap();
    assert_clean_failure(&echoslam(&["worlds", "show", "world.toml"], p), "thickness_m");
}

#[test]
fn config_defaults_lists_every_section_with_units() {
    let dir = tempfile::tempdir().unwrap();
    let o = echoslam(&["config", "--defaults"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    for section in ["[controller", "[stop]", "[sampling]", "[drift]", "[physics]", "[[sensors]]", "frontend"] {
        assert!(text.contains(section), "config --defaults lacks {section}");
    }
    assert!(text.contains("bias_factor"));
}

/// `--dataset`: compact and full datasets give the same SLAM bit for bit, compact in under half the bytes;
/// `none` keeps the results without a dataset; `simulate --dataset none` is refused.
#[test]
fn dataset_storage_choices_give_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT_RUN.replace("distance_m = 8.0", "distance_m = 3.0")).unwrap();
    for choice in ["full", "compact", "none"] {
        let o = echoslam(&["run", "short.toml", "--out", choice, "--no-rrd", "--dataset", choice], dir.path());
        assert!(o.status.success(), "run --dataset {choice} failed: {}", stderr(&o));
    }
    let size = |p: &str| std::fs::metadata(dir.path().join(p)).unwrap().len();
    let (full, compact) = (size("full/dataset/frames.bin"), size("compact/dataset/frames.zst"));
    assert!(2 * compact < full, "compact {compact} bytes against full {full}");
    assert!(!dir.path().join("none/dataset").exists());
    for file in ["slam_sonar-cochleogram.tum", "slam_sonar-cochleogram_map.tum", "ground_truth.tum", "events_sonar-cochleogram.jsonl"] {
        let read = |run: &str| std::fs::read(dir.path().join(run).join(file)).unwrap();
        assert_eq!(read("full"), read("compact"), "{file}: full and compact differ");
        assert_eq!(read("full"), read("none"), "{file}: full and none differ");
    }
    // The compact dataset reads back for SLAM afterwards.
    let o = echoslam(&["slam", "compact/dataset", "--out", "again"], dir.path());
    assert!(o.status.success(), "slam on the compact dataset failed: {}", stderr(&o));
    assert_clean_failure(&echoslam(&["simulate", "short.toml", "--out", "x", "--dataset", "none"], dir.path()), "--dataset none");
    assert!(!dir.path().join("x").exists());
}

/// A dataset → ROS 2 bag (MCAP) → dataset gives back every frame bit for bit (compact and full alike);
/// a bag that is not ours needs a topic map; bad inputs are clear errors that leave nothing behind.
#[test]
fn ros2_bag_round_trip_is_exact_and_foreign_bags_need_a_topic_map() {
    let dir = tempfile::tempdir().unwrap();
    simulate_short(dir.path(), 3.0);
    let o = echoslam(&["simulate", "short.toml", "--out", "compact", "--dataset", "compact"], dir.path());
    assert!(o.status.success(), "simulate failed: {}", stderr(&o));
    for dataset in ["dataset", "compact"] {
        let bag = format!("{dataset}.mcap");
        let back = format!("{dataset}-back");
        let o = echoslam(&["convert", dataset, &bag], dir.path());
        assert!(o.status.success(), "export failed: {}", stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains("/odom"), "{}", String::from_utf8_lossy(&o.stdout));
        let o = echoslam(&["convert", &bag, &back], dir.path());
        assert!(o.status.success(), "import failed: {}", stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains("exactly"));
        let names: &[&str] = if dataset == "dataset" { &["header.json", "frames.bin", "closed.json"] } else { &["header.json", "frames.zst", "closed.json"] };
        for file in names {
            let read = |d: &str| std::fs::read(dir.path().join(d).join(file)).unwrap();
            assert!(read(dataset) == read(&back), "{dataset}: {file} differs after the round trip");
        }
        assert_clean_failure(&echoslam(&["convert", dataset, &bag], dir.path()), "already exists");
    }
    std::fs::write(dir.path().join("garbage.mcap"), b"\x89MCAP0\r\nnot really").unwrap();
    assert_clean_failure(&echoslam(&["convert", "garbage.mcap", "out"], dir.path()), "garbage.mcap");
    assert!(!dir.path().join("out").exists());
    assert_clean_failure(&echoslam(&["convert", "dataset.mcap", "x.mat"], dir.path()), "one side must be a dataset folder");
    assert_clean_failure(&echoslam(&["convert", "dataset", "y.mcap", "--topics", "t.toml"], dir.path()), "--topics");
    std::fs::write(dir.path().join("bad.toml"), "[[sensors]]\nname = \"s\"\ntopic = \"/s\"\nkind = \"sonar\"\nfs_hz = -1.0\n").unwrap();
    assert_clean_failure(&echoslam(&["convert", "dataset.mcap", "z", "--topics", "bad.toml"], dir.path()), "sensors[0].fs_hz");
}

/// Damaged bags (mutated as the fuzz targets mutate their seeds: bits flipped, spans cut or repeated,
/// tokens inserted) convert or fail with a message: never a panic, never a partial dataset left where
/// the conversion failed.
#[test]
fn damaged_ros2_bags_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    simulate_short(dir.path(), 1.0);
    let o = echoslam(&["convert", "dataset", "run.mcap"], dir.path());
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    let bag = std::fs::read(dir.path().join("run.mcap")).unwrap();
    for (k, damaged) in echoslam_fuzzing::mutations(&bag, 40, 7).enumerate() {
        std::fs::write(dir.path().join("damaged.mcap"), &damaged).unwrap();
        let out = format!("out{k}");
        let o = echoslam(&["convert", "damaged.mcap", &out], dir.path());
        let err = stderr(&o);
        assert!(!err.contains("panicked") && o.status.code().is_some_and(|c| c == 0 || c == 1), "mutation {k}: {err}");
        if !o.status.success() {
            assert!(!err.is_empty(), "mutation {k} failed without a message");
            assert!(!dir.path().join(&out).exists(), "mutation {k} left {out} behind");
        }
    }
}

/// A scenario's sensor can be a sensor file (named by its stem in the dataset), and `sweep antenna`
/// takes sensor files beside presets; a missing one is named.
#[test]
fn sensor_files_stand_in_for_presets() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("ears")).unwrap();
    std::fs::write(dir.path().join("ears/wide-ear.toml"), "preset = \"batslam-sonar\"\nfs_hz = 300000.0\n").unwrap();
    let scenario = SHORT_RUN.replace("distance_m = 8.0", "distance_m = 1.0").replace("name = \"sonar\"\npreset = \"batslam-sonar\"", "preset = \"ears/wide-ear.toml\"");
    std::fs::write(dir.path().join("file.toml"), scenario).unwrap();
    let o = echoslam(&["simulate", "file.toml", "--out", "d"], dir.path());
    assert!(o.status.success(), "simulate failed: {}", stderr(&o));
    let header: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("d/header.json")).unwrap()).unwrap();
    assert_eq!(header["sensors"][0]["name"], "wide-ear");
    assert_eq!(header["sensors"][0]["fs_hz"], 300000.0);
    assert_clean_failure(
        &echoslam(&["sweep", "antenna", "file.toml", "--patterns", "batslam-sonar,nosuch.toml", "--out", "s"], dir.path()),
        "nosuch.toml",
    );
}
