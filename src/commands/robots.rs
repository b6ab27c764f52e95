//! `echoslam robots list`.

use anyhow::Result;
use clap::Subcommand;
use echoslam_robots::RobotModel;

#[derive(Subcommand)]
pub enum RobotsCommand {
    /// List the bundled robots with their drive geometry, limits and sensor mounts.
    List,
}

pub fn run(command: RobotsCommand) -> Result<()> {
    match command {
        RobotsCommand::List => {
            for name in echoslam_robots::bundled_names() {
                let robot = RobotModel::bundled(name)?;
                println!(
                    "{name}: wheel radius {:.4} m, track {:.3} m, caster {:.3} m behind, mass {:.1} kg, top speed {:.2} m/s",
                    robot.wheel_radius_m,
                    robot.track_m,
                    -robot.caster_xy_m[0],
                    robot.total_mass_kg(),
                    robot.max_speed_m_s()
                );
                for (mount, frame) in &robot.mounts {
                    println!(
                        "    {mount:<16} xyz ({:+.3}, {:+.3}, {:+.3}) m, yaw {:+.1}°",
                        frame.xyz_m[0], frame.xyz_m[1], frame.xyz_m[2], frame.rpy_rad[2].to_degrees()
                    );
                }
            }
            Ok(())
        }
    }
}
