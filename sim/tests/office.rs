//! Whole runs in the bundled office and the other bundled scenarios: collision-free, complete,
//! reproducible across thread counts, trace sharing and the GPU backend against the CPU reference.

use std::ops::ControlFlow;
use std::path::Path;

use echoslam_sensors::gpu::Backend;
use echoslam_sim::runner::{load_robot, load_world, sensor_engine, Feed, RenderBackendUsed, RunSummary, ScenarioRun, StopReason};
use echoslam_sim::scenario::{bundled_names, Scenario, SensorSpec, StopConfig};
use echoslam_slam::{Dataset, EchoBlock};

/// Runs `scenario` into a fresh folder on a pool of `threads` workers; returns the summary and the
/// bytes of the dataset files.
fn run_to_disk(scenario: &Scenario, threads: usize) -> (RunSummary, Vec<u8>, Vec<u8>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("dataset");
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
    let summary = pool.install(|| ScenarioRun::new(scenario).out_dir(&out).run()).expect("run");
    let header = std::fs::read(out.join(echoslam_slam::dataset::HEADER_FILE)).expect("header");
    (summary, header, records(&out))
}

/// The bytes of a dataset's records file (`frames.bin`, or `frames.zst` of a compact one).
fn records(dir: &Path) -> Vec<u8> {
    use echoslam_slam::dataset::{COMPRESSED_FRAMES_FILE, FRAMES_FILE};
    std::fs::read(dir.join(FRAMES_FILE)).or_else(|_| std::fs::read(dir.join(COMPRESSED_FRAMES_FILE))).expect("records")
}

fn check_office_run(scenario: &Scenario, max_s: f64) -> RunSummary {
    let (summary, header, frames) = run_to_disk(scenario, 1);
    println!(
        "office {:?} route: {:.0} s simulated, {} steps, {:.1} m, {:.2} laps, {} frames, min clearance {:.4} m, stop {:?}",
        scenario.controller.route.route, summary.duration_s, summary.physics_steps, summary.distance_m,
        summary.laps_done, summary.frames, summary.min_clearance_m, summary.stop_reason
    );
    assert!(summary.min_clearance_m >= 0.0, "the chassis touched a wall: {}", summary.min_clearance_m);
    assert!(summary.controller_done && summary.stop_reason == StopReason::ControllerDone, "route not completed");
    assert!(summary.duration_s < max_s);
    let (again, header2, frames2) = run_to_disk(scenario, 2);
    assert_eq!(again.frames, summary.frames);
    assert!(header == header2 && frames == frames2, "same seed, different bytes");
    summary
}

/// The default-test variant (≈ 3 simulated minutes): the office's open-plan loop once each way.
#[test]
fn office_open_plan_loop_is_collision_free_complete_and_reproducible() {
    let mut s = Scenario::bundled("office").expect("office");
    s.sensors.clear();
    s.controller.route.route = "open_plan_loop".into();
    s.controller.route.laps = 1;
    s.controller.route.reverse_laps = 1;
    s.controller.route.closing_laps = 0;
    s.stop = StopConfig { duration_s: Some(180.0), ..StopConfig::default() };
    let summary = check_office_run(&s, 180.0);
    assert!((summary.laps_done - 2.0).abs() < 1e-9);
}

/// The 20-minute office run: the main loop three times and once in reverse (≈ 410 m). About a minute
/// in the dev profile on two cores: `cargo test -p echoslam-sim -- --ignored`.
#[test]
#[ignore]
fn office_twenty_minutes_is_collision_free_complete_and_reproducible() {
    let mut s = Scenario::bundled("office").expect("office");
    s.sensors.clear();
    s.controller.route.laps = 3;
    s.controller.route.reverse_laps = 1;
    s.controller.route.closing_laps = 0;
    s.stop = StopConfig { duration_s: Some(1200.0), ..StopConfig::default() };
    let summary = check_office_run(&s, 1200.0);
    assert!((summary.laps_done - 4.0).abs() < 1e-9);
}

/// Every bundled scenario loads its world, robot and sensors and drives for 20 s without touching a
/// wall.
#[test]
fn bundled_scenarios_run() {
    for name in bundled_names() {
        let mut s = Scenario::bundled(name).expect("bundled");
        let world = load_world(&s).expect("world");
        let robot = load_robot(&s).expect("robot");
        for i in 0..s.sensors.len() {
            sensor_engine(&s, i, &robot).unwrap_or_else(|e| panic!("{name}: sensor {i}: {e}"));
        }
        s.sensors.clear();
        s.stop = StopConfig { duration_s: Some(20.0), ..StopConfig::default() };
        let r = ScenarioRun::new(&s).world(&world).robot(&robot).run().unwrap_or_else(|e| panic!("{name}: {e}"));
        println!(
            "{name}: {:.1} m in 20 s, {} frames, min clearance {:.3} m",
            r.distance_m, r.frames, r.min_clearance_m
        );
        assert!(r.distance_m > 2.0, "{name}: the robot barely moved ({} m)", r.distance_m);
        assert!(r.min_clearance_m >= 0.0, "{name}: touched a wall");
    }
}

/// Sensors that differ only in their antennas share each frame's trace, and each renders exactly what
/// it renders alone; a sensor with other receivers (the monaural sonar) traces for itself.
#[test]
fn sensors_sharing_a_trace_render_what_they_render_alone() {
    let mut s = Scenario::bundled("office").expect("office");
    s.stop = StopConfig { duration_s: Some(3.0), ..StopConfig::default() };
    let presets = ["x2-radar", "x2-radar-doughnut", "batslam-sonar", "batslam-sonar-monaural", "batslam-sonar-isotropic-ears"];
    // A lower order keeps the test quick; the seed is stated, as the sensors' indices differ below.
    let spec = |preset: &str| SensorSpec {
        preset: preset.into(),
        overrides: toml::from_str("seed = 5\npaths = { max_order = 2 }\nrange_window = { max_m = 5.0 }").expect("toml"),
        ..Default::default()
    };
    s.sensors = presets.iter().map(|p| spec(p)).collect();
    let world = load_world(&s).expect("world");
    let robot = load_robot(&s).expect("robot");
    let engines: Vec<_> = (0..s.sensors.len()).map(|i| sensor_engine(&s, i, &robot).expect("sensor")).collect();
    let (radar, doughnut, sonar, monaural) = (&engines[0], &engines[1], &engines[2], &engines[3]);
    // Their floors differ with their antennas: the run widens the first one's trace for the others.
    assert!(radar.can_trace_for(doughnut) && sonar.can_trace_for(&engines[4]));
    assert!(!radar.traces_like(doughnut) && radar.floor().is_some());
    assert!(!radar.can_trace_for(sonar) && !sonar.can_trace_for(monaural));
    let together = ScenarioRun::new(&s).world(&world).robot(&robot).run().expect("run").dataset.expect("dataset");
    assert!(together.frames.len() >= 5, "{} frames", together.frames.len());
    for (i, preset) in presets.iter().enumerate() {
        let mut alone_scenario = s.clone();
        alone_scenario.sensors = vec![spec(preset)];
        let alone = ScenarioRun::new(&alone_scenario).world(&world).robot(&robot).run().expect("run").dataset.expect("dataset");
        assert_eq!(alone.frames.len(), together.frames.len());
        for (a, t) in alone.frames.iter().zip(&together.frames) {
            assert!(a.echoes[0].data.iter().any(|v| *v != 0.0), "{preset}: frame {} silent", a.index);
            let bits = |b: &EchoBlock| b.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert!(bits(&a.echoes[0]) == bits(&t.echoes[i]), "{preset}: frame {} differs", a.index);
        }
    }
}

/// The GPU backend records the same run as the CPU reference: identical poses and odometry, echoes
/// within 1e-3 relative RMS per channel (the batch synthesis' stated agreement). Where no GPU can be had
/// `Auto` renders on the CPU, bit for bit, and says why; `Gpu` is then an error naming the backend.
#[test]
fn gpu_backend_matches_the_cpu_reference_or_falls_back_with_a_reason() {
    let mut s = Scenario::bundled("office").expect("office");
    s.stop = StopConfig { duration_s: Some(4.0), ..StopConfig::default() };
    for sensor in &mut s.sensors {
        sensor.overrides = toml::from_str("paths = { max_order = 2 }\nrange_window = { max_m = 5.0 }").expect("toml");
    }
    let world = load_world(&s).expect("world");
    let robot = load_robot(&s).expect("robot");
    let run = |backend| ScenarioRun::new(&s).world(&world).robot(&robot).backend(backend).run();
    let cpu = run(Backend::Cpu).expect("cpu run");
    assert_eq!(cpu.render_backend, RenderBackendUsed { backend: Backend::Cpu, note: None });
    let auto = run(Backend::Auto).expect("auto never fails for want of a GPU");
    let (a, b) = (cpu.dataset.expect("in memory"), auto.dataset.expect("in memory"));
    assert!(a.frames.len() > 8, "{} frames", a.frames.len());
    let note = auto.render_backend.note.clone().unwrap_or_default();
    match auto.render_backend.backend {
        Backend::Cpu => {
            println!("SKIPPED GPU comparison: {note}");
            assert!(note.contains("CPU"), "the fallback says where it renders: {note:?}");
            assert!(a.frames == b.frames, "the CPU fallback is the CPU reference");
            if std::env::var("ECHOSLAM_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("ECHOSLAM_REQUIRE_GPU=1 but no GPU rendered: {note}");
            }
            let err = run(Backend::Gpu).expect_err("no GPU: the gpu backend must fail");
            assert!(err.to_string().contains("gpu"), "{err}");
        }
        used => {
            assert_eq!(used, Backend::Gpu);
            let mut worst = 0.0f64;
            for (fa, fb) in a.frames.iter().zip(&b.frames) {
                assert_eq!((fa.ground_truth, fa.odometry), (fb.ground_truth, fb.odometry), "frame {}", fa.index);
                for (ea, eb) in fa.echoes.iter().zip(&fb.echoes) {
                    for (ca, cb) in ea.data.chunks(ea.samples).zip(eb.data.chunks(eb.samples)) {
                        let energy: f64 = ca.iter().map(|&v| f64::from(v).powi(2)).sum();
                        let error: f64 = ca.iter().zip(cb).map(|(&x, &y)| f64::from(x - y).powi(2)).sum();
                        if energy > 0.0 {
                            worst = worst.max((error / energy).sqrt());
                        }
                    }
                }
            }
            println!("GPU ({note}) against CPU: worst channel relative RMS {worst:.2e}");
            assert!(worst <= 1e-3, "GPU echoes differ from the CPU reference by {worst:.2e} relative RMS");
        }
    }
}

/// Echo rendering in parallel batches writes the same bytes on 1 and 3 threads; another seed differs.
#[test]
fn echo_datasets_are_byte_identical_across_thread_counts() {
    let mut s = Scenario::bundled("office").expect("office");
    s.stop = StopConfig { duration_s: Some(12.0), ..StopConfig::default() };
    // Cheaper sensors than the presets (first-order paths, 4 m window): determinism, not fidelity.
    for sensor in &mut s.sensors {
        let cheap: toml::Table =
            toml::from_str("paths = { max_order = 1 }\nrange_window = { max_m = 4.0 }").expect("toml");
        sensor.overrides = cheap;
    }
    let (a, header_a, frames_a) = run_to_disk(&s, 1);
    let (_, header_b, frames_b) = run_to_disk(&s, 3);
    assert!(a.frames > 30, "{} frames", a.frames);
    assert!(frames_a.len() > 1_000_000, "echoes are in the frames: {} bytes", frames_a.len());
    assert_eq!(header_a, header_b);
    assert!(frames_a == frames_b, "1 and 3 threads wrote different frames");
    s.seed += 1;
    let (_, _, frames_c) = run_to_disk(&s, 2);
    assert!(frames_a != frames_c, "another seed gave the same frames");
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("d");
    s.seed -= 1;
    ScenarioRun::new(&s).out_dir(&out).run().expect("run");
    let dataset = echoslam_slam::Dataset::load(&out).expect("readable dataset");
    assert_eq!(records(&out), frames_a);
    s.seed += 1;
    assert_eq!(dataset.header.sensors.len(), 2);
    assert_eq!(dataset.header.provenance["seed"], serde_json::json!(s.seed - 1));
    let radar = &dataset.frames[5].echoes[0];
    assert!(radar.data.iter().any(|&x| x != 0.0), "radar echoes are empty");
    // Handed over as it is written: the same bytes on disk, and in memory what reading them gives.
    s.seed -= 1;
    let kept_out = dir.path().join("kept");
    let (world, robot) = (load_world(&s).expect("world"), load_robot(&s).expect("robot"));
    let (mut header, mut frames) = (None, Vec::new());
    let mut feed = |fed: Feed| {
        match fed {
            Feed::Header(h) => header = Some(h.clone()),
            Feed::Frame(f) => frames.push(f),
        }
        ControlFlow::Continue(())
    };
    ScenarioRun::new(&s).world(&world).robot(&robot).out_dir(&kept_out).feed(&mut feed).run().expect("run");
    assert_eq!(records(&kept_out), frames_a);
    let fed = Dataset { header: header.expect("header handed over"), frames };
    assert!(fed == dataset, "the dataset handed over differs from the one read back");
}
