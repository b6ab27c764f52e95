//! Differential-drive robot models read from URDF files (urdf-rs): drive geometry (wheel radius, track,
//! caster), masses and inertias, motor torque and speed limits, and named sensor mount frames.
//!
//! Main type: [`RobotModel`], built by [`RobotModel::from_urdf_str`], [`RobotModel::load`] or
//! [`RobotModel::bundled`] (the robots in `robots/data/`: see [`bundled_names`]);
//! [`RobotDescription`] adds the full mass properties (every rigidly attached link lumped into one body,
//! centres of mass, the right wheel). Must never depend on physics, sensors or SLAM.
//!
//! # URDF conventions
//! - `base_link` is the root; it lies on the floor under the midpoint of the drive axle (x forward,
//!   y left, z up).
//! - `left_wheel_joint` and `right_wheel_joint` are `continuous` joints with a `<limit effort velocity>`
//!   tag; their child links carry a cylinder (collision, else visual) whose axis is the joint axis, which
//!   must be along y. The wheels must be coaxial, touch the floor (axle height = radius) and sit
//!   symmetrically about base_link.
//! - `chassis` is a link fixed to base_link with an axis-aligned box and an inertial; `caster` is a link
//!   fixed to base_link with a sphere that touches the floor.
//! - Every other link that is fixed to base_link (through any chain of fixed joints) and has no collision
//!   geometry is a sensor mount (`radar_tx`, `sonar_emitter`, `ear_left`, ...); its frame's x axis is the
//!   sensor's boresight.

mod error;
mod parse;

pub use error::RobotError;

use std::collections::BTreeMap;
use std::path::Path;

/// A rigid transform of a mount relative to the chassis (base_link) frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MountFrame {
    /// Translation in metres (x forward, y left, z up) from base_link's origin.
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw in radians (URDF convention, fixed axes X-Y-Z).
    pub rpy_rad: [f64; 3],
}

impl MountFrame {
    /// Unit quaternion (w, x, y, z) that rotates mount-frame vectors into base_link:
    /// q = q_z(yaw) · q_y(pitch) · q_x(roll).
    pub fn quaternion_wxyz(&self) -> [f64; 4] {
        echoslam_numerics::se3::quaternion_wxyz_from_rpy(self.rpy_rad)
    }

    /// Rotation matrix (row-major) from the mount frame to base_link: Rz(yaw) · Ry(pitch) · Rx(roll).
    pub fn rotation_matrix(&self) -> [[f64; 3]; 3] {
        echoslam_numerics::se3::rotation_from_rpy(self.rpy_rad)
    }

    /// The mount's boresight (its x axis) as a unit vector in base_link.
    pub fn boresight(&self) -> [f64; 3] {
        let r = self.rotation_matrix();
        [r[0][0], r[1][0], r[2][0]]
    }

    /// A point given in the mount frame (metres), expressed in base_link (metres).
    pub fn transform_point(&self, point_m: [f64; 3]) -> [f64; 3] {
        echoslam_numerics::Pose3::from_xyz_rpy(self.xyz_m, self.rpy_rad).to_world_point(point_m)
    }
}

/// An inertial body: mass and principal moments.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Inertial {
    pub mass_kg: f64,
    /// Diagonal of the inertia tensor (ixx, iyy, izz) in kg·m², in the link's `<inertial>` frame as
    /// written in the URDF (the bundled robots have no off-diagonal terms).
    pub inertia_diag_kg_m2: [f64; 3],
}

/// Everything rigidly fixed to base_link (chassis, caster, mast, sensors) lumped into one rigid body.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyInertial {
    /// Total mass of the rigidly attached links, kg.
    pub mass_kg: f64,
    /// Centre of mass relative to base_link, metres.
    pub com_m: [f64; 3],
    /// Full inertia tensor about `com_m`, in base_link axes, kg·m² (parallel-axis sum of the links).
    pub inertia_kg_m2: [[f64; 3]; 3],
}

/// The full mass properties of a URDF beyond the drive model: centres of mass, the right wheel, and
/// every rigidly attached link lumped into one body (the mast of a PatrolBot matters for tipping).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotDescription {
    /// The drive model.
    pub model: RobotModel,
    /// Chassis, caster, mast and every other link fixed to base_link, lumped (wheels excluded).
    pub body: BodyInertial,
    /// Centre of mass of the `chassis` link relative to base_link, metres.
    pub chassis_com_m: [f64; 3],
    /// Centres of the wheels (left, right) relative to base_link, metres.
    pub wheel_centres_m: [[f64; 3]; 2],
    /// The right wheel's inertial (`model.wheel` is the left one).
    pub right_wheel: Inertial,
}

impl RobotDescription {
    /// Parses and validates URDF text; `source_name` (a file name) is quoted in every error.
    pub fn from_urdf_str(text: &str, source_name: &str) -> Result<RobotDescription, RobotError> {
        parse::robot_description(text, source_name)
    }

    /// One of the robots shipped in `robots/data/` (see [`bundled_names`]).
    pub fn bundled(name: &str) -> Result<RobotDescription, RobotError> {
        let text = RobotModel::bundled_urdf(name).ok_or_else(|| RobotError::UnknownRobot {
            name: name.to_string(),
            available: BUNDLED_NAMES.join(", "),
        })?;
        Self::from_urdf_str(text, &format!("robots/data/{name}.urdf"))
    }

    /// Mass of the whole robot (body and both wheels), kg.
    pub fn total_mass_kg(&self) -> f64 {
        self.body.mass_kg + self.model.wheel.mass_kg + self.right_wheel.mass_kg
    }
}

/// A differential-drive robot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotModel {
    pub name: String,
    pub wheel_radius_m: f64,
    pub wheel_width_m: f64,
    /// Distance between the two wheel contact points, metres.
    pub track_m: f64,
    /// Height of the wheel axle above the floor, metres (equals the wheel radius on a flat floor).
    pub axle_height_m: f64,
    /// Chassis box half extents (x, y, z) in metres, centred at `chassis_offset_m` from base_link.
    pub chassis_half_extents_m: [f64; 3],
    pub chassis_offset_m: [f64; 3],
    /// The `chassis` link's own inertial (see [`RobotDescription::body`] for everything fixed to it).
    pub chassis: Inertial,
    /// The left wheel's inertial (see [`RobotDescription::right_wheel`] for the right one).
    pub wheel: Inertial,
    /// Caster sphere radius and its contact position (x, y) relative to base_link.
    pub caster_radius_m: f64,
    pub caster_xy_m: [f64; 2],
    /// Wheel joint limits from the URDF `limit` tag (the smaller of the two wheels).
    pub max_wheel_torque_nm: f64,
    pub max_wheel_speed_rad_s: f64,
    /// Named sensor mounts relative to base_link (base_link is on the floor-projected axle centre).
    pub mounts: BTreeMap<String, MountFrame>,
}

/// Name of the left drive wheel joint every robot must have.
pub const LEFT_WHEEL_JOINT: &str = "left_wheel_joint";
/// Name of the right drive wheel joint every robot must have.
pub const RIGHT_WHEEL_JOINT: &str = "right_wheel_joint";

const BUNDLED: [(&str, &str); 2] = [
    ("pioneer-p3dx", include_str!("../data/pioneer-p3dx.urdf")),
    ("patrolbot", include_str!("../data/patrolbot.urdf")),
];

const BUNDLED_NAMES: [&str; 2] = [BUNDLED[0].0, BUNDLED[1].0];

/// Names accepted by [`RobotModel::bundled`].
pub fn bundled_names() -> &'static [&'static str] {
    &BUNDLED_NAMES
}

impl RobotModel {
    /// Parses and validates URDF text; `source_name` (a file name) is quoted in every error.
    pub fn from_urdf_str(text: &str, source_name: &str) -> Result<RobotModel, RobotError> {
        parse::robot_description(text, source_name).map(|d| d.model)
    }

    /// Reads and validates a URDF file.
    pub fn load(path: impl AsRef<Path>) -> Result<RobotModel, RobotError> {
        let path = path.as_ref();
        let text = echoslam_numerics::input::read_to_string(path.as_ref()).map_err(|source| RobotError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_urdf_str(&text, &path.display().to_string())
    }

    /// One of the robots shipped in `robots/data/` (see [`bundled_names`]).
    pub fn bundled(name: &str) -> Result<RobotModel, RobotError> {
        let (_, text) =
            BUNDLED
                .iter()
                .find(|(n, _)| *n == name)
                .ok_or_else(|| RobotError::UnknownRobot {
                    name: name.to_string(),
                    available: BUNDLED_NAMES.join(", "),
                })?;
        Self::from_urdf_str(text, &format!("robots/data/{name}.urdf"))
    }

    /// The URDF text of a bundled robot, for users who want to copy and edit it.
    pub fn bundled_urdf(name: &str) -> Option<&'static str> {
        BUNDLED
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, text)| *text)
    }

    /// A named sensor mount.
    pub fn mount(&self, name: &str) -> Result<&MountFrame, RobotError> {
        self.mounts
            .get(name)
            .ok_or_else(|| RobotError::UnknownMount {
                robot: self.name.clone(),
                mount: name.to_string(),
                available: self.mounts.keys().cloned().collect::<Vec<_>>().join(", "),
            })
    }

    /// Top forward speed, m/s: wheel speed limit × wheel radius.
    pub fn max_speed_m_s(&self) -> f64 {
        self.max_wheel_speed_rad_s * self.wheel_radius_m
    }

    /// Top turn rate in place, rad/s: both wheels at the speed limit in opposite directions.
    pub fn max_turn_rate_rad_s(&self) -> f64 {
        2.0 * self.max_speed_m_s() / self.track_m
    }

    /// Mass of the chassis and both wheels, kg (the left wheel's mass counted twice). For the mast,
    /// caster and sensors too, see [`RobotDescription::total_mass_kg`].
    pub fn total_mass_kg(&self) -> f64 {
        self.chassis.mass_kg + 2.0 * self.wheel.mass_kg
    }
}

#[cfg(test)]
mod tests;
