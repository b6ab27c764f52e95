use super::*;

#[test]
fn doc_table_matches_the_serialised_defaults() {
    // Every key the defaults serialise has a doc line, and every doc line names a real key (keys that
    // are unset by default are checked by setting them).
    let mut s = Scenario { start: Some(PoseConfig::default()), ..Scenario::default() };
    s.stop.distance_m = Some(1.0);
    s.stop.laps = Some(1.0);
    s.sampling.every_s = Some(1.0);
    s.kidnaps.push(KidnapConfig {
        at_time_s: Some(1.0),
        at_distance_m: Some(1.0),
        to: Some(PoseConfig::default()),
        by: Some(PoseConfig::default()),
    });
    let table = toml::Table::try_from(&s).expect("serialises");
    let mut paths = Vec::new();
    leaf_paths(&table, "", &mut paths);
    // Kidnap poses are documented as whole tables.
    let paths: Vec<String> = paths
        .into_iter()
        .map(|p| match p.rsplit_once('.') {
            Some((head, _)) if head.ends_with("kidnaps[].to") || head.ends_with("kidnaps[].by") => head.to_string(),
            _ => p,
        })
        .fold(Vec::new(), |mut v, p| {
            if !v.contains(&p) {
                v.push(p);
            }
            v
        });
    for p in &paths {
        assert!(!doc_of(p).is_empty(), "no doc line for {p}");
    }
    for (p, _) in DOCS {
        assert!(paths.iter().any(|q| q == p), "doc line for unknown key {p}");
    }
}

#[test]
fn defaults_dump_lists_every_parameter_and_parses_back() {
    let text = defaults_documented();
    for (path, doc) in DOCS {
        assert!(text.contains(doc), "{path} missing from the dump");
    }
    assert!(text.contains("step_hz = 250.0"));
    // Uncommented, the dump is a valid scenario equal to the defaults.
    let parsed = Scenario::from_toml_str(&text, "dump.toml").expect("dump parses");
    assert_eq!(parsed.physics, PhysicsConfig::default());
    assert_eq!(parsed.controller, ControllerConfig::default());
    assert_eq!(parsed.drift, DriftConfig::default());
    assert_eq!(parsed.sensors, Scenario::default().sensors);
    assert_eq!(parsed.sampling, Scenario::default().sampling);
}

#[test]
fn bundled_scenarios_parse() {
    for name in bundled_names() {
        let s = Scenario::bundled(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(&s.world, name);
    }
    let office = Scenario::bundled("office").expect("office");
    assert!(office.controller.route.reverse_laps > 0);
    assert_eq!(office.sensors.len(), 2);
    assert!(matches!(Scenario::bundled("moon"), Err(ScenarioError::UnknownBundled { .. })));
}

fn err(text: &str) -> String {
    Scenario::from_toml_str(text, "test.toml").expect_err("rejected").to_string()
}

#[test]
fn bad_scenarios_name_the_field() {
    let unknown = err("wrld = \"office\"\n");
    assert!(unknown.contains("unknown field `wrld`") && unknown.contains("line 1"), "{unknown}");
    let nested = err("[physics]\nstep_hz = 250.0\nfriction = 0.1\n");
    assert!(nested.contains("unknown field `friction`") && nested.contains("line 3"), "{nested}");
    let cases = [
        ("[sampling]\nevery_m = 0.0\n", "test.toml: sampling.every_m: must be > 0"),
        ("[sampling]\nevery_m = -1.0\n", "test.toml: sampling.every_m: must be > 0"),
        ("[physics]\nstep_hz = 50.0\n", "test.toml: physics.step_hz: must be in 200"),
        ("[drift]\nbias_factor = -1.0\n", "test.toml: drift.bias_factor:"),
        ("[encoder]\nticks_per_revolution = 0\n", "test.toml: encoder.ticks_per_revolution: must be > 0"),
        ("[controller.route]\nspeed_m_s = 0.0\n", "test.toml: controller.route.speed_m_s: must be > 0"),
        ("[controller]\nkind = \"replay\"\n", "test.toml: controller.replay.file:"),
        ("[motion]\nmax_accel_m_s2 = 0.0\n", "test.toml: motion.max_accel_m_s2:"),
        ("[stop]\nduration_s = nan\n", "test.toml: stop.duration_s: must be > 0"),
        (
            "[controller]\nkind = \"meander\"\n[stop]\nwhen_controller_done = true\nduration_s = 1.0\nlaps = 2.0\n",
            "test.toml: stop.laps:",
        ),
        ("[[kidnaps]]\nat_time_s = 5.0\n", "test.toml: kidnaps[0]: set exactly one of to and by"),
        (
            "[[kidnaps]]\nat_time_s = 5.0\nat_distance_m = 3.0\nby = { yaw_deg = 90.0 }\n",
            "test.toml: kidnaps[0]: set exactly one of at_time_s",
        ),
        (
            "[[sensors]]\npreset = \"x2-radar\"\n[[sensors]]\npreset = \"x2-radar\"\n",
            "test.toml: sensors[1].name: sensor name \"x2-radar\" is used twice",
        ),
        ("world = \"\"\n", "test.toml: world:"),
    ];
    for (text, expected) in cases {
        let e = err(text);
        assert!(e.starts_with(expected), "{text:?}\n  gave: {e}\n  want: {expected}");
    }
    let kind = err("[controller]\nkind = \"teleport\"\n");
    assert!(kind.contains("unknown variant `teleport`"), "{kind}");
    let no_stop = err("[controller]\nkind = \"meander\"\n[stop]\nduration_s = inf\nwhen_controller_done = true\n");
    assert!(no_stop.starts_with("test.toml: stop: no stop condition"), "{no_stop}");
}

#[test]
fn every_run_has_a_time_limit_unless_it_asks_for_none() {
    let stop = |text: &str| Scenario::from_toml_str(text, "t.toml").expect("valid").stop;
    assert_eq!(stop("[stop]\ndistance_m = 5.0\n").duration_s, Some(3600.0));
    assert_eq!(stop("[stop]\ndistance_m = 5.0\nduration_s = inf\n").duration_s, Some(f64::INFINITY));
    let minus = Scenario::from_toml_str("[stop]\nduration_s = -inf\n", "t.toml").expect_err("-inf").to_string();
    assert!(minus.contains("stop.duration_s: must be > 0"), "{minus}");
    let rules = stop("[stop]\ndistance_m = 5.0\nlaps = 2\n").other_rules(ControllerKind::Route);
    assert_eq!(rules, ["stop.distance_m = 5 m", "stop.laps = 2", "the controller's end (stop.when_controller_done)"]);
    assert!(stop("").other_rules(ControllerKind::Meander).is_empty());
}

#[test]
fn a_sampling_table_replaces_the_default_rule() {
    let s = Scenario::from_toml_str("[sampling]\nevery_s = 0.5\n", "t.toml").expect("valid");
    assert_eq!(s.sampling, SamplingConfig { every_m: None, every_s: Some(0.5), every_turn_deg: None });
    assert_eq!(Scenario::from_toml_str("", "t.toml").expect("valid").sampling, default_sampling());
}

#[test]
fn relative_paths_resolve_against_the_scenario_folder() {
    let s = Scenario::from_toml_str("world = \"w.toml\"\n", "/data/runs/a.toml").expect("valid");
    assert_eq!(s.resolve_path(&s.world), PathBuf::from("/data/runs/w.toml"));
    assert_eq!(s.resolve_path("/abs/w.toml"), PathBuf::from("/abs/w.toml"));
}
