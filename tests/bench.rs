//! The SLAM benchmark end to end: the CI split simulates its two short generated floors, runs every
//! default front-end on each, and writes the table, the JSON and the plot; bad arguments fail clearly.

use std::path::Path;
use std::process::{Command, Output};

fn echoslam(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_echoslam")).args(args).current_dir(dir).output().expect("the binary starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn ci_split_scores_every_world_and_front_end_against_odometry() {
    let dir = tempfile::tempdir().unwrap();
    let o = echoslam(&["bench", "slam", "--split", "ci", "--out", "bench"], dir.path());
    assert!(o.status.success(), "bench failed: {}", stderr(&o));
    let out = dir.path().join("bench");
    for file in ["report.md", "runs.json", "ratio.png"] {
        assert!(out.join(file).is_file(), "missing {file}");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("runs.json")).unwrap()).unwrap();
    let runs = json["runs"].as_array().expect("runs");
    // Two floors × one seed × (radar spectrogram, radar raw waveform, sonar cochleogram).
    assert_eq!(runs.len(), 6, "{runs:?}");
    for r in runs {
        let (odometry, map, ratio) =
            (r["odometry_mean_error_m"].as_f64().unwrap(), r["map_mean_error_m"].as_f64().unwrap(), r["map_ratio"].as_f64().unwrap());
        assert!(odometry > 0.0 && map > 0.0, "{r}");
        assert!((ratio - map / odometry).abs() < 1e-9, "the ratio is the map's error over odometry's: {r}");
        // A map without closures is the odometry, its error summed along another order of operations:
        // "worse" means worse by more than rounding (1e-9 relative), as the benchmark scores it.
        assert_eq!(r["success"].as_bool().unwrap(), ratio <= 1.0 + 1e-9 && r["wrong_links"].as_u64().unwrap() == 0, "{r}");
    }
    let summary = json["summary"].as_array().expect("summary");
    assert_eq!(summary.len(), 6);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| floor-301 | radar-spectrogram |"), "{report}");
    // A second bench reuses the simulated datasets and gives the same scores.
    let again = echoslam(&["bench", "slam", "--split", "ci", "--out", "bench"], dir.path());
    assert!(again.status.success(), "{}", stderr(&again));
    let second: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("runs.json")).unwrap()).unwrap();
    let scores = |j: &serde_json::Value| {
        j["runs"].as_array().unwrap().iter().map(|r| (r["map_ratio"].as_f64(), r["closures_accepted"].as_u64())).collect::<Vec<_>>()
    };
    assert_eq!(scores(&json), scores(&second));
}

#[test]
fn bad_bench_arguments_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str); 4] = [
        (&["bench", "slam", "--split", "nope"], "invalid value 'nope'"),
        (&["bench", "slam", "--split", "ci", "--only", "atlantis"], "no world of split ci matches"),
        (&["bench", "slam", "--split", "ci", "--seeds", ""], "--seeds"),
        (&["bench", "slam", "--split", "ci", "--slam", "missing.toml"], "missing.toml"),
    ];
    for (args, needle) in cases {
        let o = echoslam(args, dir.path());
        let err = stderr(&o);
        assert!(!o.status.success() && !err.contains("panicked") && err.contains(needle), "{args:?}: {err}");
    }
    std::fs::write(dir.path().join("typo.toml"), "[loop_closure]\nsequence_lenght = 3\n").unwrap();
    let o = echoslam(&["bench", "slam", "--split", "ci", "--slam", "typo.toml"], dir.path());
    assert!(!o.status.success() && stderr(&o).contains("sequence_lenght"), "{}", stderr(&o));
    std::fs::write(dir.path().join("frontend.toml"), "[frontend]\nkind = \"raw_waveform\"\n").unwrap();
    let o = echoslam(&["bench", "slam", "--split", "ci", "--slam", "frontend.toml"], dir.path());
    assert!(!o.status.success() && stderr(&o).contains("frontend"), "{}", stderr(&o));
}
