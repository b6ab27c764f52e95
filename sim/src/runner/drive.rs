//! The physics thread: drives the robot, reads the encoders and the drift model, and hands each frame
//! (odometry, ground truth, mount poses) on to be rendered.

use super::*;

/// What the physics thread owns for the run.
pub(super) struct DriveState<'w> {
    /// The world, for checking kidnap targets against its bounds.
    pub(super) world: &'w World,
    pub(super) physics: RobotPhysics,
    pub(super) controller: Box<dyn Controller>,
    pub(super) limiter: DriveLimiter,
    pub(super) drift: DriftModel,
    pub(super) start: Pose2,
    pub(super) start_clearance: f64,
}

/// A recorded frame on its way to rendering (no echoes yet; its `mount_poses` are the world poses of the
/// header's mounts, in header order), with the progress report to give when it arrives.
pub(super) struct Recorded {
    pub(super) frame: Frame,
    pub(super) progress: Option<Progress>,
}

/// Steps physics, controller and odometry until a stop condition holds, sending every recorded frame (in
/// index order) to `out`. Returns the summary without the dataset; stops early, without error, when the
/// receiving side has hung up (its own error is then the run's).
pub(super) fn drive_and_record(
    scenario: &Scenario,
    state: DriveState<'_>,
    encoder: &Encoder,
    geometry: &DiffDriveGeometry,
    mounts: &[String],
    out: SyncSender<Recorded>,
) -> Result<RunSummary, SimError> {
    let DriveState { world, mut physics, mut controller, mut limiter, mut drift, start, start_clearance } = state;
    let range_mounts: Vec<String> = controller.range_mounts().to_vec();
    let dt = physics.dt_s();
    let control_every = ((scenario.physics.step_hz / scenario.motion.control_hz).round() as u64).max(1);
    let mut command = Default::default();
    let mut distance_m = 0.0;
    let mut last_pose = physics.chassis_pose();
    let mut min_clearance = start_clearance.min(scenario.physics.clearance_search_m);
    let mut last_ticks = [0i64; 2];
    let mut since_frame = (0.0f64, 0.0f64, 0.0f64); // (distance, time, |turn|)
    let mut kidnaps: Vec<(usize, bool)> = (0..scenario.kidnaps.len()).map(|i| (i, false)).collect();
    let mut kidnaps_done = 0;
    let mut summary = RunSummary {
        frames: 0,
        physics_steps: 0,
        duration_s: 0.0,
        distance_m: 0.0,
        min_clearance_m: 0.0,
        laps_done: 0.0,
        controller_done: false,
        stop_reason: StopReason::Duration,
        kidnaps_done: 0,
        ground_truth: Vec::new(),
        odometry_poses: Vec::new(),
        frame_times_s: Vec::new(),
        dataset: None,
        render_backend: RenderBackendUsed::default(),
    };
    let mut dead_reckoned = start;
    let stop = &scenario.stop;
    // A run that ends with its controller is as far as the controller's task, where that is known.
    let fraction = |t: f64, d: f64, laps: f64, controller_done: Option<f64>| {
        let mut f: f64 = if stop.when_controller_done { controller_done.unwrap_or(0.0) } else { 0.0 };
        if let Some(x) = stop.duration_s {
            f = f.max(t / x);
        }
        if let Some(x) = stop.distance_m {
            f = f.max(d / x);
        }
        if let Some(x) = stop.laps {
            f = f.max(laps / x);
        }
        f.min(1.0)
    };

    // Records a frame; false when the receiving side has hung up.
    let record = |physics: &RobotPhysics,
                  drift: &mut DriftModel,
                  last_ticks: &mut [i64; 2],
                  summary: &mut RunSummary,
                  dead_reckoned: &mut Pose2,
                  progress: Option<Progress>|
     -> Result<bool, SimError> {
        let ticks = encoder.ticks_pair(physics.wheel_angles())?;
        let delta = [ticks[0] - last_ticks[0], ticks[1] - last_ticks[1]];
        *last_ticks = ticks;
        let odometry: Odometry = drift.odometry_from_ticks(delta, geometry);
        *dead_reckoned = dead_reckoned.moved_by(&odometry);
        let gt = physics.chassis_pose();
        let mount_poses: Vec<Pose3> = mounts.iter().map(|m| physics.mount_pose(m)).collect::<Result<_, _>>()?;
        let index = summary.frames;
        summary.frames += 1;
        summary.ground_truth.push(gt);
        summary.odometry_poses.push(*dead_reckoned);
        summary.frame_times_s.push(physics.time_s());
        let frame = Frame {
            index,
            time_s: physics.time_s(),
            odometry,
            wheel_ticks: Some(ticks),
            ground_truth: Some(gt),
            mount_poses,
            echoes: Vec::new(),
        };
        Ok(out.send(Recorded { frame, progress }).is_ok())
    };

    // Frame 0 at rest at the start.
    if !record(&physics, &mut drift, &mut last_ticks, &mut summary, &mut dead_reckoned, None)? {
        return Ok(summary);
    }
    let mut step: u64 = 0;
    // The watchdog's last progress: (time, distance driven).
    let mut progressed = (0.0f64, 0.0f64);
    let stop_reason = loop {
        let t = physics.time_s();
        if distance_m - progressed.1 >= scenario.watchdog.min_progress_m {
            progressed = (t, distance_m);
        } else if t - progressed.0 > scenario.watchdog.stuck_after_s {
            let here = physics.chassis_pose();
            return Err(field_error(
                scenario,
                "watchdog.stuck_after_s",
                format!(
                    "the robot drove {:.3} m in the last {:.0} s of simulated time (t = {t:.1} s) and is stuck at ({:.2}, {:.2}), \
                     {:.3} m from the nearest solid",
                    distance_m - progressed.1,
                    t - progressed.0,
                    here.x_m,
                    here.y_m,
                    physics.clearance_at_pose_m(here)
                ),
            ));
        }
        // Stop conditions, checked between steps.
        if let Some(x) = stop.duration_s {
            if t >= x - 0.5 * dt {
                break StopReason::Duration;
            }
        }
        if let Some(x) = stop.distance_m {
            if distance_m >= x {
                break StopReason::Distance;
            }
        }
        if let Some(x) = stop.laps {
            if controller.laps_done() >= x {
                break StopReason::Laps;
            }
        }
        if stop.when_controller_done && controller.finished() {
            break StopReason::ControllerDone;
        }

        // Kidnaps whose moment has come, in file order.
        for (i, done) in kidnaps.iter_mut() {
            let k = &scenario.kidnaps[*i];
            let due = k.at_time_s.is_some_and(|x| t >= x) || k.at_distance_m.is_some_and(|x| distance_m >= x);
            if *done || !due {
                continue;
            }
            *done = true;
            let here = physics.chassis_pose();
            let target = match (k.to, k.by) {
                (Some(to), _) => to.to_pose2(),
                (None, Some(by)) => {
                    here.moved_by(&Odometry { dx_m: by.x_m, dy_m: by.y_m, dyaw_rad: by.yaw_deg.to_radians() })
                }
                (None, None) => here,
            };
            // Overlap with a solid is the physics' own check, below: it knows the robot's footprint.
            if let Some(problem) = world.outside_bounds(target.x_m, target.y_m) {
                return Err(field_error(scenario, &format!("kidnaps[{i}]"), format!("target {problem}")));
            }
            let clearance = physics.clearance_at_pose_m(target);
            if clearance < 0.0 {
                return Err(field_error(
                    scenario,
                    &format!("kidnaps[{i}]"),
                    format!("target ({:.3}, {:.3}) overlaps a solid by {:.3} m", target.x_m, target.y_m, -clearance),
                ));
            }
            physics.teleport(target);
            limiter.reset();
            controller.teleported(target);
            last_pose = target;
            kidnaps_done += 1;
        }

        if step.is_multiple_of(control_every) {
            let ranges = physics.range_scan(&range_mounts)?;
            let observation = Observation { time_s: t, pose: physics.chassis_pose(), distance_m, ranges_m: &ranges };
            command = controller.command(&observation);
        }
        let (left, right) = limiter.wheel_speeds(command, dt);
        physics.set_wheel_speeds(left, right);
        physics.step();
        step += 1;

        let pose = physics.chassis_pose();
        let moved = (pose.x_m - last_pose.x_m).hypot(pose.y_m - last_pose.y_m);
        let turned = wrap_angle_rad(pose.yaw_rad - last_pose.yaw_rad).abs();
        last_pose = pose;
        distance_m += moved;
        since_frame = (since_frame.0 + moved, since_frame.1 + dt, since_frame.2 + turned);
        // The clearance query runs only where it could lower the running minimum: the same minimum as a
        // query every step.
        if let Some(c) = physics.clearance_if_below_m(min_clearance) {
            min_clearance = min_clearance.min(c);
        }

        let s = &scenario.sampling;
        let due = s.every_m.is_some_and(|x| since_frame.0 >= x)
            || s.every_s.is_some_and(|x| since_frame.1 >= x - 0.5 * dt)
            || s.every_turn_deg.is_some_and(|x| since_frame.2 >= x.to_radians());
        if due {
            since_frame = (0.0, 0.0, 0.0);
            let laps = controller.laps_done();
            let report = Progress {
                time_s: physics.time_s(),
                distance_m,
                frames: summary.frames + 1,
                laps_done: laps,
                fraction: fraction(physics.time_s(), distance_m, laps, controller.fraction_done()),
            };
            if !record(&physics, &mut drift, &mut last_ticks, &mut summary, &mut dead_reckoned, Some(report))? {
                return Ok(summary);
            }
        }
    };
    summary.physics_steps = step;
    summary.duration_s = physics.time_s();
    summary.distance_m = distance_m;
    summary.min_clearance_m = min_clearance;
    summary.laps_done = controller.laps_done();
    summary.controller_done = controller.finished();
    summary.stop_reason = stop_reason;
    summary.kidnaps_done = kidnaps_done;
    Ok(summary)
}
