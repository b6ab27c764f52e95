//! The scenario's documented defaults: one doc line per key, printed beside the default values
//! (`echoslam config --defaults`).

use super::*;

/// One doc line per key path (`table.key`; `sensors[].key` for list entries). The values come from
/// `Scenario::default()` serialised, so they cannot go stale; a test checks that this table and the
/// serialised keys match exactly.
pub(super) const DOCS: &[(&str, &str)] = &[
    ("world", "World: a bundled name (office, lab, corridor-loop, arena, hall) or a path to a world TOML file."),
    ("robot", "Robot: a bundled name (pioneer-p3dx, patrolbot) or a path to a URDF file."),
    ("seed", "Seed of every random draw of the run (drift, controllers, sensor noise)."),
    ("start.x_m", "Start x, metres (unset table: the route start, its first point facing the second)."),
    ("start.y_m", "Start y, metres."),
    ("start.yaw_deg", "Start heading, degrees counter-clockwise from +x."),
    ("controller.kind", "Controller: \"route\", \"wall_follower\", \"explorer\", \"meander\" or \"replay\"."),
    ("controller.route.route", "Route to follow (empty: the world's first route)."),
    ("controller.route.laps", "Laps in the route's direction (a lap of an open route is one traversal)."),
    ("controller.route.reverse_laps", "Laps in the opposite direction, after the forward laps."),
    ("controller.route.closing_laps", "Laps in the route's direction again, after the reverse laps."),
    ("controller.route.speed_m_s", "Cruise speed, m/s."),
    ("controller.route.look_ahead_m", "Pure-pursuit look-ahead distance, m."),
    ("controller.route.goal_tolerance_m", "Distance from a leg's end at which it counts as reached, m."),
    ("controller.route.turn_in_place_deg", "Heading error above which the robot turns in place, degrees."),
    ("controller.wall_follower.side", "Side the wall is kept on: \"left\" or \"right\"."),
    ("controller.wall_follower.distance_m", "Wall distance to hold, m."),
    ("controller.wall_follower.speed_m_s", "Cruise speed, m/s."),
    ("controller.wall_follower.gain_rad_s_per_m", "Steering gain, rad/s per m of distance error."),
    ("controller.wall_follower.angle_gain_rad_s_per_rad", "Steering gain on the wall angle, rad/s per rad."),
    ("controller.wall_follower.front_stop_m", "Obstacle ahead closer than this: turn away in place, m."),
    ("controller.wall_follower.range_mounts", "Range sonar mounts used."),
    ("controller.explorer.speed_m_s", "Cruise speed, m/s."),
    ("controller.explorer.look_ahead_m", "Pure-pursuit look-ahead distance, m."),
    ("controller.explorer.merge_distance_m", "Route waypoints closer than this are one graph node, m."),
    ("controller.explorer.turn_in_place_deg", "Heading error above which the robot turns in place, degrees."),
    ("controller.explorer.turn_back_probability", "Probability of turning back at a node that is not a dead end."),
    ("controller.meander.speed_m_s", "Cruise speed, m/s."),
    ("controller.meander.yaw_rate_sigma_deg_s", "Standard deviation of the random yaw rate, degrees/s."),
    ("controller.meander.yaw_rate_time_constant_s", "Correlation time of the random yaw rate, s."),
    ("controller.meander.avoid_distance_m", "Obstacles closer than this bend the path away, m."),
    ("controller.meander.stop_distance_m", "Obstacles ahead closer than this: stop and turn in place, m."),
    ("controller.meander.range_mounts", "Range sonar mounts used for obstacle avoidance."),
    ("controller.replay.file", "Velocity-command CSV t_s,v_m_s,omega_rad_s (relative to the scenario's folder)."),
    ("motion.max_speed_m_s", "Maximum forward speed, m/s."),
    ("motion.max_yaw_rate_deg_s", "Maximum yaw rate, degrees/s."),
    ("motion.max_accel_m_s2", "Maximum forward acceleration and deceleration, m/s²."),
    ("motion.max_yaw_accel_deg_s2", "Maximum yaw acceleration, degrees/s²."),
    ("motion.control_hz", "Controller and range-sonar rate, Hz."),
    ("stop.duration_s", "Stop after this simulated time, s (a [stop] table replaces the whole rule)."),
    ("stop.distance_m", "Stop after driving this far, m (unset: no limit)."),
    ("stop.laps", "Stop after this many route laps (unset: no limit)."),
    ("stop.when_controller_done", "Stop when the controller is done (route plan completed, command file ended)."),
    ("watchdog.stuck_after_s", "Simulated time without progress after which the run stops with an error, s (inf: never)."),
    ("watchdog.min_progress_m", "Distance driven that counts as progress for the watchdog, m."),
    ("dataset.storage", "`compact` (int16 ADC codes, zstd chunks in frames.zst; lossless) or `full` (float32 frames.bin)."),
    ("dataset.disk_reserve_gb", "Free disk space the dataset leaves, GB: writing into it stops the run with an error (0: never)."),
    ("sampling.every_m", "A frame every this many metres driven (a [sampling] table replaces the whole rule)."),
    ("sampling.every_s", "A frame every this many seconds (unset: off)."),
    ("sampling.every_turn_deg", "A frame after the heading turned this many degrees (unset: off)."),
    ("encoder.ticks_per_revolution", "Encoder ticks per wheel revolution (P3-DX: 500 lines × 19.7:1 = 9850)."),
    ("drift.forward_sigma_m_per_sqrt_m", "Forward random-walk noise, m per √m (BatSLAM 2.0: 0.03)."),
    ("drift.lateral_sigma_m_per_sqrt_m", "Lateral random-walk noise, m per √m (BatSLAM 2.0: 0.01)."),
    ("drift.heading_sigma_deg_per_sqrt_m", "Heading random-walk noise, degrees per √m (BatSLAM 2.0: 1.0)."),
    ("drift.heading_bias_deg_per_m", "Heading bias at bias_factor 1, degrees per m (BatSLAM 2.0: 0.6)."),
    ("drift.forward_scale_error", "Forward scale error at bias_factor 1, fraction (BatSLAM 2.0: 0.02)."),
    ("drift.bias_factor", "Bias factor b × every systematic term: 0 calibrated, 0.25 residual, 1 uncalibrated."),
    ("drift.noise_factor", "Noise factor × every random term (random walk σ, slip rate): 1 as configured, 0 none."),
    ("drift.mirror_noise", "Negate every random-walk draw (the seed's antithetic mirror; sweeps pair seeds so)."),
    ("drift.turn_equivalent_radius_m", "Metres of travel one radian of turn counts as for the random walk, m."),
    ("drift.left_wheel_radius_error", "Relative error of the left wheel radius odometry assumes at b = 1."),
    ("drift.right_wheel_radius_error", "Relative error of the right wheel radius odometry assumes at b = 1."),
    ("drift.track_error", "Relative error of the track odometry assumes at b = 1."),
    ("drift.slip_rate_per_m", "Slip bursts per metre travelled at noise factor 1 (0: none)."),
    ("drift.slip_duration_m", "Length of one slip burst, m travelled."),
    ("drift.slip_fraction", "Fraction of a slipping wheel's rolling that does not move the robot, [0, 1)."),
    ("physics.step_hz", "Fixed physics step rate, Hz (≥ 200)."),
    ("physics.wheel_floor_friction", "Tyre–floor Coulomb friction coefficient."),
    ("physics.wall_friction", "Hull–wall Coulomb friction coefficient."),
    (
        "physics.motor_gain_nm_s_per_rad",
        "Wheel motor velocity gain, N·m per rad/s (capped at the robot's torque limit).",
    ),
    ("physics.solver_iterations", "Solver substeps per physics step, each with 8 constraint-solver passes."),
    ("physics.gravity_m_s2", "Gravitational acceleration, m/s²."),
    ("physics.range_max_m", "Maximum range of the range sonars, m."),
    ("physics.range_cone_half_angle_deg", "Half opening angle of a range sonar's cone, degrees."),
    ("physics.range_rays", "Rays cast across each range sonar's cone."),
    ("physics.clearance_search_m", "Search distance of the clearance query, m."),
    ("sensors[].name", "Sensor name in the dataset (empty: the preset's name)."),
    ("sensors[].preset", "Sensor preset (x2-radar, p4-radar, batslam-sonar, ...) or a sensor TOML file."),
    ("sensors[].emitter_mount", "Robot mount of the emitter (empty: the preset's)."),
    ("sensors[].receiver_mounts", "Robot mounts of the receivers in order (empty: the preset's)."),
    ("sensors[].overrides", "Sensor configuration fields to change, merged key by key onto the preset."),
    ("kidnaps[].at_time_s", "Kidnap at this simulated time, s (or at_distance_m)."),
    ("kidnaps[].at_distance_m", "Kidnap after driving this far, m (or at_time_s)."),
    ("kidnaps[].to", "Put the robot down at this pose { x_m, y_m, yaw_deg } (or by)."),
    ("kidnaps[].by", "Move the robot by this body-frame displacement { x_m, y_m, yaw_deg } (or to)."),
];

pub(super) fn doc_of(path: &str) -> &'static str {
    DOCS.iter().find(|(p, _)| *p == path).map_or("", |(_, d)| d)
}

/// Every leaf key path of a TOML table (`a.b.c`; entries of arrays of tables as `name[].key`).
pub(super) fn leaf_paths(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (key, value) in table {
        let path = echoslam_numerics::input::field_path(prefix, key);
        match value {
            toml::Value::Table(t) if !path.ends_with("overrides") => leaf_paths(t, &path, out),
            toml::Value::Array(items) if items.first().is_some_and(toml::Value::is_table) => {
                let mut seen = Vec::new();
                for item in items {
                    if let toml::Value::Table(t) = item {
                        leaf_paths(t, &format!("{path}[]"), &mut seen);
                    }
                }
                for p in seen {
                    if !out.contains(&p) {
                        out.push(p);
                    }
                }
            }
            _ => out.push(path),
        }
    }
}

/// Every scenario parameter with its default, unit (in its name and doc) and doc line, as commented TOML
/// (what `echoslam config --defaults` prints). Generated from `Scenario::default()` and the doc table.
pub fn defaults_documented() -> String {
    let defaults = Scenario::default();
    let table = toml::Table::try_from(&defaults).expect("the default scenario serialises");
    let mut out = String::from(
        "# echoslam scenario: every parameter with its default. Every key is optional; a file states only what\n\
         # differs. Units are in the key names (_m metres, _s seconds, _deg degrees, _hz hertz, _m_s m/s).\n\n",
    );
    let line = |out: &mut String, key: &str, value: &str, doc: &str| {
        let text = format!("{key} = {value}");
        out.push_str(&format!("{text:<44} # {doc}\n"));
    };
    let unset = |out: &mut String, key: &str, doc: &str| {
        out.push_str(&format!("{:<44} # {doc}\n", format!("# {key} = (unset)")));
    };
    let render = |v: &toml::Value| v.to_string();

    // Top-level scalars.
    for key in ["world", "robot", "seed"] {
        line(&mut out, key, &render(&table[key]), doc_of(key));
    }
    // Tables in a fixed order, nested tables after their scalars.
    fn emit(out: &mut String, name: &str, t: &toml::Table, docs: &dyn Fn(&str) -> &'static str) {
        out.push_str(&format!("\n[{name}]\n"));
        let mut nested = Vec::new();
        for (key, value) in t {
            match value {
                toml::Value::Table(sub) => nested.push((key.clone(), sub.clone())),
                _ => {
                    let text = format!("{key} = {value}");
                    out.push_str(&format!("{text:<44} # {}\n", docs(&format!("{name}.{key}"))));
                }
            }
        }
        for (key, sub) in nested {
            emit(out, &format!("{name}.{key}"), &sub, docs);
        }
    }
    out.push_str("\n# [start] (unset: the route start)\n");
    for key in ["x_m", "y_m", "yaw_deg"] {
        unset(&mut out, &format!("start.{key}"), doc_of(&format!("start.{key}")));
    }
    for name in ["controller", "motion", "stop", "sampling", "encoder", "drift", "physics", "watchdog", "dataset"] {
        let t = table.get(name).and_then(toml::Value::as_table).cloned().unwrap_or_default();
        emit(&mut out, name, &t, &doc_of);
        // Keys left unset by default.
        let mut present = Vec::new();
        leaf_paths(&t, name, &mut present);
        for (path, doc) in DOCS.iter().filter(|(p, _)| p.starts_with(&format!("{name}.")) && !p.contains("[]")) {
            if !present.iter().any(|p| p == path) {
                unset(&mut out, path.rsplit('.').next().unwrap_or(path), doc);
            }
        }
    }
    for sensor in &defaults.sensors {
        out.push_str("\n[[sensors]]\n");
        line(&mut out, "name", &toml::Value::String(sensor.name.clone()).to_string(), doc_of("sensors[].name"));
        line(&mut out, "preset", &toml::Value::String(sensor.preset.clone()).to_string(), doc_of("sensors[].preset"));
        line(&mut out, "emitter_mount", "\"\"", doc_of("sensors[].emitter_mount"));
        line(&mut out, "receiver_mounts", "[]", doc_of("sensors[].receiver_mounts"));
        line(&mut out, "overrides", "{}", doc_of("sensors[].overrides"));
    }
    out.push_str("\n# [[kidnaps]] (none by default)\n");
    for key in ["at_time_s", "at_distance_m", "to", "by"] {
        unset(&mut out, key, doc_of(&format!("kidnaps[].{key}")));
    }
    out
}
