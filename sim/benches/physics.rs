//! Physics real-time factor: one simulated second (250 steps at the default 250 Hz) of the Pioneer
//! driving a gentle arc in the bundled office, on one core. Real-time factor = 1 s / measured time.

use criterion::{criterion_group, criterion_main, Criterion};
use echoslam_robots::RobotModel;
use echoslam_sim::physics::{PhysicsConfig, RobotPhysics};
use echoslam_sim::scenario::Scenario;
use echoslam_slam::Pose2;
use echoslam_worlds::World;

fn physics_step(c: &mut Criterion) {
    let world = World::bundled("office").expect("bundled office");
    let robot = RobotModel::bundled("pioneer-p3dx").expect("bundled robot");
    let start = Pose2 { x_m: 1.5, y_m: 6.5, yaw_rad: 0.0 };
    let config = PhysicsConfig::default();
    let mut group = c.benchmark_group("physics");
    group.bench_function("office_1_simulated_second", |b| {
        let mut sim = RobotPhysics::new(&world, &robot, &config, start).expect("physics");
        b.iter(|| {
            // Stay in the corridor: drive 0.4 m/s back and forth.
            if sim.chassis_pose().x_m > 12.0 {
                sim.teleport(start);
            }
            sim.set_wheel_speeds(4.0, 4.1);
            for _ in 0..250 {
                sim.step();
            }
        })
    });
    group.bench_function("office_1_simulated_second_with_clearance", |b| {
        let mut sim = RobotPhysics::new(&world, &robot, &config, start).expect("physics");
        b.iter(|| {
            if sim.chassis_pose().x_m > 12.0 {
                sim.teleport(start);
            }
            sim.set_wheel_speeds(4.0, 4.1);
            let mut c = f64::MAX;
            for _ in 0..250 {
                sim.step();
                c = c.min(sim.clearance_m());
            }
            c
        })
    });
    group.finish();

    // The whole runner without echo sensors: 20 simulated seconds of the office scenario.
    let mut scenario = Scenario::bundled("office").expect("office scenario");
    scenario.sensors.clear();
    scenario.stop.duration_s = Some(20.0);
    let mut group = c.benchmark_group("runner");
    group.sample_size(10);
    group.bench_function("office_20_simulated_seconds_no_sensors", |b| {
        b.iter(|| echoslam_sim::runner::run_scenario_in(&scenario, &world, &robot, None, &mut |_| {}).expect("run"))
    });
    group.finish();
}

criterion_group!(benches, physics_step);
criterion_main!(benches);
