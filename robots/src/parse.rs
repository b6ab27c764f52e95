//! URDF text → validated [`RobotModel`]: the link tree, the wheels, chassis, caster, lumped body inertia
//! and the sensor mounts.

use std::collections::{BTreeMap, HashMap, VecDeque};

use urdf_rs::{Geometry, Joint, JointType, Link, Pose};

use echoslam_numerics::se3::{matrix_product, rpy_from_rotation, transpose, Pose3};
use echoslam_numerics::Vec3;
use crate::{
    BodyInertial, Inertial, MountFrame, RobotDescription, RobotError, RobotModel, LEFT_WHEEL_JOINT,
    RIGHT_WHEEL_JOINT,
};

const BASE_LINK: &str = "base_link";
const CHASSIS_LINK: &str = "chassis";
const CASTER_LINK: &str = "caster";

/// How far a wheel or the caster may be from touching the floor, or the wheels from being coaxial and
/// centred on base_link, metres.
const CONTACT_TOLERANCE_M: f64 = 1e-3;
/// Largest |sin| of the angle between axes that must be parallel (wheel axis and y, cylinder and joint).
const AXIS_TOLERANCE: f64 = 1e-6;
/// Largest difference between the two wheel radii, metres (the model has one radius).
const RADIUS_MATCH_TOLERANCE_M: f64 = 1e-9;

/// A link's frame relative to base_link and whether it is fixed to base_link.
#[derive(Clone, Copy)]
struct LinkPose {
    transform: Pose3,
    /// True when every joint from base_link to this link is `fixed`.
    rigid: bool,
}

/// One parse: the source name for errors and the indexed URDF.
struct Parser<'a> {
    source: &'a str,
    links: HashMap<&'a str, &'a Link>,
    joints: HashMap<&'a str, &'a Joint>,
    poses: HashMap<&'a str, LinkPose>,
}

struct Wheel {
    centre_m: [f64; 3],
    radius_m: f64,
    width_m: f64,
    inertial: Inertial,
    effort_nm: f64,
    velocity_rad_s: f64,
}

/// The chassis box (half extents and centre in base_link, metres) and the chassis link's inertial with
/// its centre of mass in base_link.
struct Chassis {
    half_extents_m: [f64; 3],
    offset_m: [f64; 3],
    inertial: Inertial,
    com_m: [f64; 3],
}

pub(crate) fn robot_description(text: &str, source: &str) -> Result<RobotDescription, RobotError> {
    // urdf-rs wraps two XML parsers; guard against a panic on pathological input so callers always
    // get an error value.
    let parsed = std::panic::catch_unwind(|| urdf_rs::read_from_string(text));
    let robot = match parsed {
        Ok(Ok(robot)) => robot,
        Ok(Err(e)) => {
            return Err(RobotError::Malformed {
                source_name: source.to_string(),
                message: e.to_string(),
            })
        }
        Err(_) => {
            return Err(RobotError::Malformed {
                source_name: source.to_string(),
                message: "the URDF parser failed on this input".to_string(),
            })
        }
    };
    let parser = Parser::new(&robot, source)?;
    parser.model(&robot)
}

impl<'a> Parser<'a> {
    fn new(robot: &'a urdf_rs::Robot, source: &'a str) -> Result<Parser<'a>, RobotError> {
        let mut links = HashMap::new();
        for link in &robot.links {
            if links.insert(link.name.as_str(), link).is_some() {
                return Err(RobotError::DuplicateLink {
                    source_name: source.to_string(),
                    link: link.name.clone(),
                });
            }
        }
        let mut joints = HashMap::new();
        for joint in &robot.joints {
            if joints.insert(joint.name.as_str(), joint).is_some() {
                return Err(RobotError::Invalid {
                    source_name: source.to_string(),
                    element: format!("joint[{}]", joint.name),
                    message: "joint is defined twice".to_string(),
                });
            }
        }
        let mut parser = Parser {
            source,
            links,
            joints,
            poses: HashMap::new(),
        };
        if !parser.links.contains_key(BASE_LINK) {
            return Err(parser.missing_link(BASE_LINK));
        }
        parser.poses = parser.link_poses(robot)?;
        Ok(parser)
    }

    fn invalid(&self, element: impl Into<String>, message: impl Into<String>) -> RobotError {
        RobotError::Invalid {
            source_name: self.source.to_string(),
            element: element.into(),
            message: message.into(),
        }
    }

    fn missing_link(&self, link: &str) -> RobotError {
        RobotError::MissingLink {
            source_name: self.source.to_string(),
            link: link.to_string(),
        }
    }

    /// Frames of every link at zero joint angles, by a breadth-first walk from base_link.
    fn link_poses(
        &self,
        robot: &'a urdf_rs::Robot,
    ) -> Result<HashMap<&'a str, LinkPose>, RobotError> {
        let mut children: HashMap<&str, Vec<&Joint>> = HashMap::new();
        let mut has_parent: HashMap<&str, &str> = HashMap::new();
        for joint in &robot.joints {
            for link in [&joint.parent.link, &joint.child.link] {
                if !self.links.contains_key(link.as_str()) {
                    return Err(RobotError::UnknownLink {
                        source_name: self.source.to_string(),
                        joint: joint.name.clone(),
                        link: link.clone(),
                    });
                }
            }
            let child = joint.child.link.as_str();
            if child == BASE_LINK || has_parent.insert(child, joint.name.as_str()).is_some() {
                return Err(RobotError::NotATree {
                    source_name: self.source.to_string(),
                    link: child.to_string(),
                });
            }
            children
                .entry(joint.parent.link.as_str())
                .or_default()
                .push(joint);
        }

        let mut poses = HashMap::new();
        poses.insert(
            BASE_LINK,
            LinkPose {
                transform: Pose3::IDENTITY,
                rigid: true,
            },
        );
        let mut queue = VecDeque::from([BASE_LINK]);
        while let Some(parent) = queue.pop_front() {
            let parent_pose = poses[parent];
            for joint in children.get(parent).map(Vec::as_slice).unwrap_or_default() {
                let origin = self.pose(&joint.origin, &format!("joint[{}]/origin", joint.name))?;
                let child = joint.child.link.as_str();
                poses.insert(
                    child,
                    LinkPose {
                        transform: parent_pose.transform.compose(&origin),
                        rigid: parent_pose.rigid && joint.joint_type == JointType::Fixed,
                    },
                );
                queue.push_back(child);
            }
        }
        if let Some(link) = robot
            .links
            .iter()
            .find(|l| !poses.contains_key(l.name.as_str()))
        {
            return Err(RobotError::Disconnected {
                source_name: self.source.to_string(),
                link: link.name.clone(),
            });
        }
        Ok(poses)
    }

    /// A URDF origin as a transform, after checking its numbers are finite.
    fn pose(&self, pose: &Pose, element: &str) -> Result<Pose3, RobotError> {
        if pose
            .xyz
            .iter()
            .chain(pose.rpy.iter())
            .any(|v| !v.is_finite())
        {
            return Err(self.invalid(
                element,
                format!(
                    "xyz {:?} and rpy {:?} must be finite",
                    pose.xyz.0, pose.rpy.0
                ),
            ));
        }
        Ok(Pose3::from_xyz_rpy(pose.xyz.0, pose.rpy.0))
    }

    fn link(&self, name: &str) -> Result<&'a Link, RobotError> {
        self.links
            .get(name)
            .copied()
            .ok_or_else(|| self.missing_link(name))
    }

    fn link_pose(&self, name: &str) -> LinkPose {
        // Every link has a pose: `link_poses` fails on disconnected links.
        self.poses.get(name).copied().unwrap_or(LinkPose {
            transform: Pose3::IDENTITY,
            rigid: false,
        })
    }

    fn require_rigid(&self, link: &str) -> Result<(), RobotError> {
        if self.link_pose(link).rigid {
            Ok(())
        } else {
            Err(self.invalid(
                format!("link[{link}]"),
                "must be attached to base_link by fixed joints only",
            ))
        }
    }

    fn model(&self, robot: &urdf_rs::Robot) -> Result<RobotDescription, RobotError> {
        let left = self.wheel(LEFT_WHEEL_JOINT)?;
        let right = self.wheel(RIGHT_WHEEL_JOINT)?;
        if (left.radius_m - right.radius_m).abs() > RADIUS_MATCH_TOLERANCE_M {
            return Err(self.invalid(
                format!("joint[{RIGHT_WHEEL_JOINT}]"),
                format!(
                    "wheel radius {} m differs from the left wheel's {} m",
                    right.radius_m, left.radius_m
                ),
            ));
        }
        let track_m = left.centre_m[1] - right.centre_m[1];
        if !(track_m.is_finite() && track_m > 0.0) {
            return Err(RobotError::Track {
                source_name: self.source.to_string(),
                track_m,
            });
        }
        let element =
            format!("joint[{LEFT_WHEEL_JOINT}]/origin, joint[{RIGHT_WHEEL_JOINT}]/origin");
        if (left.centre_m[0] - right.centre_m[0]).abs() > CONTACT_TOLERANCE_M
            || (left.centre_m[2] - right.centre_m[2]).abs() > CONTACT_TOLERANCE_M
        {
            return Err(self.invalid(
                element,
                format!(
                    "wheels must be coaxial: centres {:?} and {:?}",
                    left.centre_m, right.centre_m
                ),
            ));
        }
        let axle_mid = [
            0.5 * (left.centre_m[0] + right.centre_m[0]),
            0.5 * (left.centre_m[1] + right.centre_m[1]),
        ];
        if axle_mid[0].abs() > CONTACT_TOLERANCE_M || axle_mid[1].abs() > CONTACT_TOLERANCE_M {
            return Err(self.invalid(
                element,
                format!("base_link must lie under the axle midpoint, which is at (x, y) = {axle_mid:?} m"),
            ));
        }
        let axle_height_m = 0.5 * (left.centre_m[2] + right.centre_m[2]);
        if (axle_height_m - left.radius_m).abs() > CONTACT_TOLERANCE_M {
            return Err(self.invalid(
                element,
                format!("axle height {axle_height_m} m must equal the wheel radius {} m (wheels on the floor)", left.radius_m),
            ));
        }

        let Chassis {
            half_extents_m: chassis_half_extents_m,
            offset_m: chassis_offset_m,
            inertial: chassis,
            com_m: chassis_com_m,
        } = self.chassis()?;
        let (caster_radius_m, caster_xy_m) = self.caster()?;
        let body = self.body_inertial(robot)?;
        let mounts = self.mounts(robot);
        let name = if robot.name.trim().is_empty() {
            self.source.to_string()
        } else {
            robot.name.clone()
        };

        let model = RobotModel {
            name,
            wheel_radius_m: left.radius_m,
            wheel_width_m: left.width_m,
            track_m,
            axle_height_m,
            chassis_half_extents_m,
            chassis_offset_m,
            chassis,
            wheel: left.inertial,
            caster_radius_m,
            caster_xy_m,
            max_wheel_torque_nm: left.effort_nm.min(right.effort_nm),
            max_wheel_speed_rad_s: left.velocity_rad_s.min(right.velocity_rad_s),
            mounts,
        };
        Ok(RobotDescription {
            model,
            body,
            chassis_com_m,
            wheel_centres_m: [left.centre_m, right.centre_m],
            right_wheel: right.inertial,
        })
    }

    fn wheel(&self, joint_name: &str) -> Result<Wheel, RobotError> {
        let joint =
            self.joints
                .get(joint_name)
                .copied()
                .ok_or_else(|| RobotError::MissingJoint {
                    source_name: self.source.to_string(),
                    joint: joint_name.to_string(),
                })?;
        if joint.joint_type != JointType::Continuous {
            return Err(RobotError::WrongJointType {
                source_name: self.source.to_string(),
                joint: joint_name.to_string(),
                expected: "continuous".to_string(),
                found: format!("{:?}", joint.joint_type).to_lowercase(),
            });
        }
        self.require_rigid(&joint.parent.link)?;
        let limit = &joint.limit;
        if limit.effort == 0.0 && limit.velocity == 0.0 {
            return Err(RobotError::MissingLimit {
                source_name: self.source.to_string(),
                joint: joint_name.to_string(),
            });
        }
        let effort_nm = positive(
            self,
            &format!("joint[{joint_name}]/limit@effort"),
            limit.effort,
        )?;
        let velocity_rad_s = positive(
            self,
            &format!("joint[{joint_name}]/limit@velocity"),
            limit.velocity,
        )?;

        let link_name = joint.child.link.as_str();
        let link = self.link(link_name)?;
        let pose = self.link_pose(link_name).transform;

        let axis = joint.axis.xyz.0;
        let axis_norm = Vec3(axis).norm();
        if !(axis_norm.is_finite() && axis_norm > 0.0) {
            return Err(self.invalid(
                format!("joint[{joint_name}]/axis"),
                format!("axis {axis:?} must be a finite non-zero vector"),
            ));
        }
        let axis_base = pose.to_world_direction([
            axis[0] / axis_norm,
            axis[1] / axis_norm,
            axis[2] / axis_norm,
        ]);
        if 1.0 - axis_base[1].abs() > AXIS_TOLERANCE {
            return Err(self.invalid(
                format!("joint[{joint_name}]/axis"),
                format!("a differential-drive wheel turns about base_link's y axis; this axis is {axis_base:?} in base_link"),
            ));
        }

        let (element, geometry, origin) = shape(link, |g| matches!(g, Geometry::Cylinder { .. }))
            .ok_or_else(|| RobotError::MissingShape {
            source_name: self.source.to_string(),
            link: link_name.to_string(),
            shape: "cylinder".to_string(),
        })?;
        let Geometry::Cylinder { radius, length } = *geometry else {
            return Err(self.invalid(format!("link[{link_name}]"), "expected a cylinder"));
        };
        let radius_m = positive(
            self,
            &format!("link[{link_name}]/{element}/cylinder@radius"),
            radius,
        )?;
        let width_m = positive(
            self,
            &format!("link[{link_name}]/{element}/cylinder@length"),
            length,
        )?;
        let shape_pose =
            pose.compose(&self.pose(origin, &format!("link[{link_name}]/{element}/origin"))?);
        if 1.0 - Vec3(shape_pose.to_world_direction([0.0, 0.0, 1.0])).dot(Vec3(axis_base)).abs() > AXIS_TOLERANCE {
            return Err(self.invalid(
                format!("link[{link_name}]/{element}/origin"),
                "the cylinder's axis (its z axis) must be along the wheel joint axis",
            ));
        }
        let (inertial, _) = self.inertial(link_name, link)?.ok_or_else(|| {
            self.invalid(
                format!("link[{link_name}]/inertial"),
                "a wheel needs an inertial with mass > 0",
            )
        })?;
        Ok(Wheel {
            centre_m: shape_pose.position_m,
            radius_m,
            width_m,
            inertial,
            effort_nm,
            velocity_rad_s,
        })
    }

    fn chassis(&self) -> Result<Chassis, RobotError> {
        let link = self.link(CHASSIS_LINK)?;
        self.require_rigid(CHASSIS_LINK)?;
        let (element, geometry, origin) = shape(link, |g| matches!(g, Geometry::Box { .. }))
            .ok_or_else(|| RobotError::MissingShape {
                source_name: self.source.to_string(),
                link: CHASSIS_LINK.to_string(),
                shape: "box".to_string(),
            })?;
        let Geometry::Box { size } = geometry else {
            return Err(self.invalid(format!("link[{CHASSIS_LINK}]"), "expected a box"));
        };
        let mut half_extents_m = [0.0; 3];
        for (k, half) in half_extents_m.iter_mut().enumerate() {
            *half = 0.5
                * positive(
                    self,
                    &format!("link[{CHASSIS_LINK}]/{element}/box@size"),
                    size[k],
                )?;
        }
        let origin_element = format!("link[{CHASSIS_LINK}]/{element}/origin");
        let box_pose = self
            .link_pose(CHASSIS_LINK)
            .transform
            .compose(&self.pose(origin, &origin_element)?);
        if !is_unrotated(&box_pose, 1e-9) {
            return Err(self.invalid(
                origin_element,
                "the chassis box must be aligned with base_link (no net rotation)",
            ));
        }
        let (inertial, com_m) = self.inertial(CHASSIS_LINK, link)?.ok_or_else(|| {
            self.invalid(
                format!("link[{CHASSIS_LINK}]/inertial"),
                "the chassis needs an inertial with mass > 0",
            )
        })?;
        Ok(Chassis {
            half_extents_m,
            offset_m: box_pose.position_m,
            inertial,
            com_m,
        })
    }

    fn caster(&self) -> Result<(f64, [f64; 2]), RobotError> {
        let link = self.link(CASTER_LINK)?;
        self.require_rigid(CASTER_LINK)?;
        let (element, geometry, origin) = shape(link, |g| matches!(g, Geometry::Sphere { .. }))
            .ok_or_else(|| RobotError::MissingShape {
                source_name: self.source.to_string(),
                link: CASTER_LINK.to_string(),
                shape: "sphere".to_string(),
            })?;
        let Geometry::Sphere { radius } = *geometry else {
            return Err(self.invalid(format!("link[{CASTER_LINK}]"), "expected a sphere"));
        };
        let radius_m = positive(
            self,
            &format!("link[{CASTER_LINK}]/{element}/sphere@radius"),
            radius,
        )?;
        let origin_element = format!("link[{CASTER_LINK}]/{element}/origin");
        let centre = self
            .link_pose(CASTER_LINK)
            .transform
            .compose(&self.pose(origin, &origin_element)?)
            .position_m;
        if (centre[2] - radius_m).abs() > CONTACT_TOLERANCE_M {
            return Err(self.invalid(
                format!("joint to link[{CASTER_LINK}]/origin"),
                format!("caster centre height {} m must equal its radius {radius_m} m (touching the floor)", centre[2]),
            ));
        }
        Ok((radius_m, [centre[0], centre[1]]))
    }

    /// A link's inertial, validated; `None` when the link has none (mass and inertia all zero).
    /// A link's inertial and its centre of mass in base_link, validated; `None` when the link has none
    /// (mass and inertia all zero).
    fn inertial(
        &self,
        link_name: &str,
        link: &Link,
    ) -> Result<Option<(Inertial, [f64; 3])>, RobotError> {
        Ok(self
            .inertial_tensor(link_name, link)?
            .map(|(mass_kg, com_m, _, diag)| {
                (
                    Inertial {
                        mass_kg,
                        inertia_diag_kg_m2: diag,
                    },
                    com_m,
                )
            }))
    }

    /// Mass, centre of mass in base_link, full tensor in base_link axes, and the diagonal as written.
    #[allow(clippy::type_complexity)]
    fn inertial_tensor(
        &self,
        link_name: &str,
        link: &Link,
    ) -> Result<Option<(f64, [f64; 3], [[f64; 3]; 3], [f64; 3])>, RobotError> {
        let inertial = &link.inertial;
        let i = &inertial.inertia;
        let element = format!("link[{link_name}]/inertial");
        let mass = inertial.mass.value;
        let values = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
        if !mass.is_finite() || mass < 0.0 {
            return Err(self.invalid(
                format!("{element}/mass"),
                format!("mass must be finite and > 0, got {mass}"),
            ));
        }
        if mass == 0.0 {
            if values.iter().all(|v| *v == 0.0) {
                return Ok(None);
            }
            return Err(self.invalid(
                format!("{element}/mass"),
                "mass must be > 0 when an inertia is given",
            ));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(self.invalid(
                format!("{element}/inertia"),
                format!("inertia {values:?} must be finite"),
            ));
        }
        let diag = [i.ixx, i.iyy, i.izz];
        if diag.iter().any(|v| *v <= 0.0) {
            return Err(self.invalid(
                format!("{element}/inertia"),
                format!("ixx, iyy, izz must be > 0, got {diag:?}"),
            ));
        }
        // Principal moments of a real body obey the triangle inequality (each ≤ sum of the other two).
        let slack = 1e-9 * (diag[0] + diag[1] + diag[2]);
        if diag[0] > diag[1] + diag[2] + slack
            || diag[1] > diag[0] + diag[2] + slack
            || diag[2] > diag[0] + diag[1] + slack
        {
            return Err(self.invalid(
                format!("{element}/inertia"),
                format!("moments {diag:?} break the triangle inequality (no real body has them)"),
            ));
        }
        let frame = self
            .link_pose(link_name)
            .transform
            .compose(&self.pose(&inertial.origin, &format!("{element}/origin"))?);
        let local = [
            [i.ixx, i.ixy, i.ixz],
            [i.ixy, i.iyy, i.iyz],
            [i.ixz, i.iyz, i.izz],
        ];
        let rotation = frame.rotation_matrix();
        let in_base = matrix_product(&matrix_product(&rotation, &local), &transpose(&rotation));
        Ok(Some((mass, frame.position_m, in_base, diag)))
    }

    /// Every link fixed to base_link, lumped: total mass, centre of mass, and the parallel-axis sum of the
    /// inertia tensors about that centre.
    fn body_inertial(&self, robot: &urdf_rs::Robot) -> Result<BodyInertial, RobotError> {
        let mut parts = Vec::new();
        for link in robot.links.iter().filter(|l| self.link_pose(&l.name).rigid) {
            if let Some((mass, com, tensor, _)) = self.inertial_tensor(&link.name, link)? {
                parts.push((mass, com, tensor));
            }
        }
        let mass_kg: f64 = parts.iter().map(|p| p.0).sum();
        let mut com_m = [0.0; 3];
        for (mass, com, _) in &parts {
            for k in 0..3 {
                com_m[k] += mass * com[k] / mass_kg;
            }
        }
        let mut inertia_kg_m2 = [[0.0; 3]; 3];
        for (mass, com, tensor) in &parts {
            let d = [com[0] - com_m[0], com[1] - com_m[1], com[2] - com_m[2]];
            let d2 = Vec3(d).dot(Vec3(d));
            for r in 0..3 {
                for c in 0..3 {
                    let kronecker = if r == c { 1.0 } else { 0.0 };
                    inertia_kg_m2[r][c] += tensor[r][c] + mass * (d2 * kronecker - d[r] * d[c]);
                }
            }
        }
        Ok(BodyInertial {
            mass_kg,
            com_m,
            inertia_kg_m2,
        })
    }

    /// Links fixed to base_link without collision geometry, by name.
    fn mounts(&self, robot: &urdf_rs::Robot) -> BTreeMap<String, MountFrame> {
        robot
            .links
            .iter()
            .filter(|l| {
                l.name != BASE_LINK && l.collision.is_empty() && self.link_pose(&l.name).rigid
            })
            .map(|l| {
                let t = self.link_pose(&l.name).transform;
                (
                    l.name.clone(),
                    MountFrame {
                        xyz_m: t.position_m,
                        rpy_rad: rpy_from_rotation(&t.rotation_matrix()),
                    },
                )
            })
            .collect()
    }
}

/// True when the pose's rotation is the identity within `tolerance` per matrix element.
fn is_unrotated(pose: &Pose3, tolerance: f64) -> bool {
    let r = pose.rotation_matrix();
    (0..3).all(|i| (0..3).all(|j| (r[i][j] - f64::from(u8::from(i == j))).abs() <= tolerance))
}

/// The first collision shape matching `is_kind`, else the first such visual shape.
fn shape(
    link: &Link,
    is_kind: impl Fn(&Geometry) -> bool,
) -> Option<(&'static str, &Geometry, &Pose)> {
    link.collision
        .iter()
        .find(|c| is_kind(&c.geometry))
        .map(|c| ("collision", &c.geometry, &c.origin))
        .or_else(|| {
            link.visual
                .iter()
                .find(|v| is_kind(&v.geometry))
                .map(|v| ("visual", &v.geometry, &v.origin))
        })
}

fn positive(parser: &Parser, element: &str, value: f64) -> Result<f64, RobotError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(parser.invalid(element, format!("must be finite and > 0, got {value}")))
    }
}
