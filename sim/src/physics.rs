//! rapier3d physics of a differential-drive robot in a world.
//!
//! Frames: world z up; chassis (base_link) x forward, y left, z up, origin on the floor below the axle
//! centre. Bodies: the chassis (dynamic, never sleeps) carrying the hull box and a frictionless caster ball;
//! two wheels (dynamic) on motorised revolute joints about the chassis y axis. The joints are multibody
//! (reduced-coordinate) joints: impulse joints let the wheels creep relative to a chassis at rest
//! (≈ 0.016 rad/s measured at 250 Hz), which encoders would count as travel. Each wheel has two
//! colliders: a ball of the wheel radius that alone touches the floor (a single contact point under the
//! axle, so rolling radius and track are exact) and a cylinder that alone touches the walls. The world
//! mesh minus its floor and ceiling (and anything at or below floor level) is a fixed trimesh; the floor is a large
//! fixed box whose top face is z = 0. Collision groups keep rollers on the floor and hulls on the walls.
//!
//! Wheel slip is real: the tyre–floor contact is Coulomb friction solved by rapier, so accelerations and
//! turns slip by what the solver's friction model lets through.
//!
//! Cost: a step is dominated by the multibody's dynamics (mass matrix `Jᵀ M J`, its LU factorisation,
//! accelerations), recomputed at every solver substep; constraint-solver passes, collision detection and
//! the static trimesh cost little. So a step takes few substeps with several solver passes each, and the
//! clearance query is skipped wherever it cannot lower a running minimum.

use echoslam_numerics::wrap_angle_rad;
use echoslam_robots::RobotModel;
use echoslam_sensors::Pose3;
use echoslam_slam::Pose2;
use echoslam_worlds::{SurfaceKind, World};
use parry3d::math::{Pose as IsoPose, Vector};
use parry3d::query::{self, Ray, RayCast};
use parry3d::shape::{Cuboid, Cylinder, TriMesh};
use rapier3d::glamx::{DQuat, DVec3, Quat};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

mod range_sonar;

/// Physics settings of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Fixed physics step rate in Hz (at least 200).
    pub step_hz: f64,
    /// Coulomb friction coefficient of the tyre–floor contact (rubber on vinyl ≈ 0.8).
    pub wheel_floor_friction: f64,
    /// Coulomb friction coefficient of the robot hull against walls and furniture.
    pub wall_friction: f64,
    /// Velocity gain of each wheel motor in N·m per rad/s (torque = gain × speed error, capped at the
    /// robot's maximum wheel torque).
    pub motor_gain_nm_s_per_rad: f64,
    /// Solver substeps per step (rapier's `num_solver_iterations`), each with eight constraint-solver
    /// passes. Every substep refactors the robot's multibody mass matrix, the bulk of a step's cost.
    pub solver_iterations: u32,
    /// Gravitational acceleration in m/s².
    pub gravity_m_s2: f64,
    /// Maximum range of the simulated range sonars in metres (readings beyond it report this value).
    pub range_max_m: f64,
    /// Half opening angle of a range sonar's cone in degrees (the Pioneer ring's cones are ≈ 15° wide).
    pub range_cone_half_angle_deg: f64,
    /// Rays cast across each range sonar's cone (the shortest hit is the reading).
    pub range_rays: u32,
    /// Search distance of the clearance query in metres; clearances beyond it report this value.
    pub clearance_search_m: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            step_hz: 250.0,
            wheel_floor_friction: 0.8,
            wall_friction: 0.3,
            motor_gain_nm_s_per_rad: 200.0,
            solver_iterations: 1,
            gravity_m_s2: 9.81,
            range_max_m: 5.0,
            range_cone_half_angle_deg: 7.5,
            range_rays: 5,
            clearance_search_m: 0.5,
        }
    }
}

impl PhysicsConfig {
    /// Checks every field; `prefix` is the path of this table in the scenario (e.g. `physics`).
    pub fn validate(&self, prefix: &str) -> Result<(), PhysicsError> {
        let bad = |field: &str, message: &str| {
            Err(PhysicsError::Config { field: format!("{prefix}.{field}"), message: message.to_string() })
        };
        if !(self.step_hz >= 200.0 && self.step_hz <= 10_000.0) {
            return bad("step_hz", "must be in 200..=10000 Hz");
        }
        if !(self.wheel_floor_friction > 0.0 && self.wheel_floor_friction <= 5.0) {
            return bad("wheel_floor_friction", "must be in (0, 5]");
        }
        if !(self.wall_friction >= 0.0 && self.wall_friction <= 5.0) {
            return bad("wall_friction", "must be in [0, 5]");
        }
        if !(self.motor_gain_nm_s_per_rad > 0.0 && self.motor_gain_nm_s_per_rad.is_finite()) {
            return bad("motor_gain_nm_s_per_rad", "must be > 0");
        }
        if !(1..=100).contains(&self.solver_iterations) {
            return bad("solver_iterations", "must be in 1..=100");
        }
        if !(self.gravity_m_s2 > 0.0 && self.gravity_m_s2 < 100.0) {
            return bad("gravity_m_s2", "must be in (0, 100)");
        }
        if !(self.range_max_m > 0.0 && self.range_max_m.is_finite()) {
            return bad("range_max_m", "must be > 0");
        }
        if !(self.range_cone_half_angle_deg >= 0.0 && self.range_cone_half_angle_deg < 90.0) {
            return bad("range_cone_half_angle_deg", "must be in [0, 90)");
        }
        if !(1..=64).contains(&self.range_rays) {
            return bad("range_rays", "must be in 1..=64");
        }
        if !(self.clearance_search_m > 0.0 && self.clearance_search_m.is_finite()) {
            return bad("clearance_search_m", "must be > 0");
        }
        Ok(())
    }
}

/// Errors building or querying the physics world.
#[derive(Debug, thiserror::Error)]
pub enum PhysicsError {
    #[error("{field}: {message}")]
    Config { field: String, message: String },
    #[error("robot {robot}: {field}: {message}")]
    Robot { robot: String, field: String, message: String },
    #[error("world {world}: {message}")]
    World { world: String, message: String },
    #[error("robot has no mount named {name:?} (known: {known})")]
    UnknownMount { name: String, known: String },
}

const FLOOR: Group = Group::GROUP_1;
const WALLS: Group = Group::GROUP_2;
const ROLLERS: Group = Group::GROUP_3;
const HULL: Group = Group::GROUP_4;

/// Triangles whose three vertices lie at or below this height (m) are floor, never walls.
const FLOOR_LEVEL_M: f32 = 1e-3;

/// The robot in its world, stepped at a fixed rate.
pub struct RobotPhysics {
    world: PhysicsWorld,
    chassis: RigidBodyHandle,
    wheels: [RigidBodyHandle; 2],
    joints: [MultibodyJointHandle; 2],
    robot: RobotModel,
    config: PhysicsConfig,
    dt_s: f64,
    time_s: f64,
    steps: u64,
    /// Unwrapped wheel joint angles (left, right), radians, forward rolling positive.
    wheel_angles_rad: [f64; 2],
    last_twist_rad: [f64; 2],
    wheel_targets_rad_s: [f64; 2],
    /// World solids as one parry mesh for clearance and range queries (None when the world has none).
    solids: Option<TriMesh>,
    hull_shape: Cuboid,
    hull_offset: Vector,
    wheel_shape: Cylinder,
    /// Radius in metres of a sphere about the chassis origin holding the hull and both wheels.
    reach_m: f64,
    /// The last clearance evaluated by [`RobotPhysics::clearance_if_below_m`] and the chassis pose then.
    last_clearance: Option<(f64, DVec3, DQuat)>,
}

/// Constraint-solver passes per substep (rapier's `num_internal_pgs_iterations`). Passes are cheap next to
/// a substep (which refactors the multibody mass matrix): 1 substep × 8 passes costs about a fifth of
/// 8 substeps × 1 pass with the same kinematics (straight line and circle within 0.06 % of the unicycle
/// model) and less yaw slip (0.03 % instead of 0.33 % on a 20 m loop).
const SOLVER_PASSES_PER_SUBSTEP: usize = 8;

/// Natural frequency in Hz of contacts against fixed bodies (floor, walls); rapier's default is 60 Hz.
/// The tyre's soft-contact deflection under the robot's weight shortens the rolling radius: 0.08 mm
/// (0.08 % of the radius) at 60 Hz, 0.02 mm at 120 Hz.
const STATIC_CONTACT_HZ: f32 = 120.0;

/// Slack in metres added to the clearance bound for rounding in the f32 geometry queries.
const CLEARANCE_BOUND_SLACK_M: f64 = 1e-4;

impl RobotPhysics {
    /// Builds the physics world with the robot standing level at `start` (ground-truth frame).
    pub fn new(world: &World, robot: &RobotModel, config: &PhysicsConfig, start: Pose2) -> Result<Self, PhysicsError> {
        config.validate("physics")?;
        validate_robot(robot)?;
        let mut pw = PhysicsWorld::new();
        pw.gravity = Vector::new(0.0, 0.0, -config.gravity_m_s2 as f32);
        pw.integration_parameters.dt = (1.0 / config.step_hz) as f32;
        pw.integration_parameters.num_solver_iterations = config.solver_iterations as usize;
        pw.integration_parameters.num_internal_pgs_iterations = SOLVER_PASSES_PER_SUBSTEP;
        pw.integration_parameters.static_contact_softness.natural_frequency = STATIC_CONTACT_HZ;
        // Recycled contacts keep their points fixed on a rolling wheel, which then torques it: off.
        pw.integration_parameters.contact_recycling = false;
        pw.integration_parameters.warmstart_joints = true;
        // One Coulomb cone per contact point; the default simplified model adds a "twist" constraint that
        // resists a wheel's spin about the contact normal, which a turning robot's wheels must do.
        pw.integration_parameters.friction_model = FrictionModel::Coulomb;

        // World solids.
        let (vertices, indices) = solid_triangles(world);
        let solids = if indices.is_empty() {
            None
        } else {
            let mesh = TriMesh::new(vertices.clone(), indices.clone())
                .map_err(|e| PhysicsError::World { world: world.name.clone(), message: format!("wall mesh: {e}") })?;
            let collider = ColliderBuilder::trimesh(vertices, indices)
                .map_err(|e| PhysicsError::World { world: world.name.clone(), message: format!("wall mesh: {e}") })?
                .friction(config.wall_friction as f32)
                .collision_groups(InteractionGroups::new(WALLS, HULL, InteractionTestMode::And));
            pw.colliders.insert(collider);
            Some(mesh)
        };

        // Floor: a box 1 m thick whose top face is z = 0, larger than the world by 100 m each way.
        let aabb = world.mesh.local_aabb();
        let centre = 0.5 * (aabb.mins + aabb.maxs);
        let half = 0.5 * (aabb.maxs - aabb.mins) + Vector::splat(100.0);
        pw.colliders.insert(
            ColliderBuilder::cuboid(half.x, half.y, 0.5)
                .translation(Vector::new(centre.x, centre.y, -0.5))
                .friction(config.wheel_floor_friction as f32)
                .collision_groups(InteractionGroups::new(FLOOR, ROLLERS, InteractionTestMode::And)),
        );

        // Chassis with hull and caster.
        let chassis_pose = level_pose(start);
        let hull_offset = vec3(robot.chassis_offset_m);
        let com = hull_offset;
        let chassis = pw.bodies.insert(
            RigidBodyBuilder::dynamic().pose(chassis_pose).can_sleep(false).additional_mass_properties(
                MassProperties::new(com, robot.chassis.mass_kg as f32, vec3(robot.chassis.inertia_diag_kg_m2)),
            ),
        );
        let he = robot.chassis_half_extents_m;
        let hull_shape = Cuboid::new(vec3(he));
        pw.colliders.insert_with_parent(
            ColliderBuilder::cuboid(he[0] as f32, he[1] as f32, he[2] as f32)
                .translation(hull_offset)
                .density(0.0)
                .friction(config.wall_friction as f32)
                .collision_groups(InteractionGroups::new(HULL, WALLS, InteractionTestMode::And)),
            chassis,
            &mut pw.bodies,
        );
        let caster_radius = robot.caster_radius_m as f32;
        pw.colliders.insert_with_parent(
            ColliderBuilder::ball(caster_radius)
                .translation(Vector::new(robot.caster_xy_m[0] as f32, robot.caster_xy_m[1] as f32, caster_radius))
                .density(0.0)
                .friction(0.0)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .collision_groups(InteractionGroups::new(ROLLERS, FLOOR, InteractionTestMode::And)),
            chassis,
            &mut pw.bodies,
        );

        // Wheels (left at +y, right at −y) on motorised revolute joints about the chassis y axis.
        let radius = robot.wheel_radius_m as f32;
        let half_width = 0.5 * robot.wheel_width_m as f32;
        let wheel_inertia = wheel_inertia(robot);
        let mut wheels = [RigidBodyHandle::invalid(); 2];
        let mut joints = [MultibodyJointHandle::invalid(); 2];
        for (i, side) in [1.0f32, -1.0].into_iter().enumerate() {
            let anchor = Vector::new(0.0, side * 0.5 * robot.track_m as f32, robot.axle_height_m as f32);
            let wheel = pw.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(chassis_pose * IsoPose::from_translation(anchor))
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        Vector::ZERO,
                        robot.wheel.mass_kg as f32,
                        wheel_inertia,
                    )),
            );
            pw.colliders.insert_with_parent(
                ColliderBuilder::ball(radius)
                    .density(0.0)
                    .friction(config.wheel_floor_friction as f32)
                    .collision_groups(InteractionGroups::new(ROLLERS, FLOOR, InteractionTestMode::And)),
                wheel,
                &mut pw.bodies,
            );
            pw.colliders.insert_with_parent(
                ColliderBuilder::cylinder(half_width, radius)
                    .density(0.0)
                    .friction(config.wall_friction as f32)
                    .collision_groups(InteractionGroups::new(HULL, WALLS, InteractionTestMode::And)),
                wheel,
                &mut pw.bodies,
            );
            let joint = RevoluteJointBuilder::new(Vector::Y)
                .local_anchor1(anchor)
                .local_anchor2(Vector::ZERO)
                .contacts_enabled(false)
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, config.motor_gain_nm_s_per_rad as f32)
                .motor_max_force(robot.max_wheel_torque_nm as f32);
            joints[i] = pw.multibody_joints.insert(chassis, wheel, joint, true).ok_or_else(|| PhysicsError::Robot {
                robot: robot.name.clone(),
                field: "wheels".to_string(),
                message: "the wheel joints do not form a tree".to_string(),
            })?;
            wheels[i] = wheel;
        }

        let hull_reach = (hull_offset.as_dvec3().abs() + vec3(he).as_dvec3()).length();
        let wheel_reach = DVec3::new(0.0, 0.5 * robot.track_m + half_width as f64, robot.axle_height_m).length()
            + robot.wheel_radius_m;
        Ok(RobotPhysics {
            world: pw,
            chassis,
            wheels,
            joints,
            robot: robot.clone(),
            config: config.clone(),
            dt_s: 1.0 / config.step_hz,
            time_s: 0.0,
            steps: 0,
            wheel_angles_rad: [0.0; 2],
            last_twist_rad: [0.0; 2],
            wheel_targets_rad_s: [0.0; 2],
            solids,
            hull_shape,
            hull_offset,
            wheel_shape: Cylinder::new(half_width, radius),
            reach_m: hull_reach.max(wheel_reach),
            last_clearance: None,
        })
    }

    /// The fixed step in seconds.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Simulated time in seconds (steps × dt).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The robot model the physics was built from.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// Commands the wheel motors' target speeds in rad/s (forward rolling positive), clamped to the
    /// robot's maximum wheel speed. NaN commands are treated as 0.
    pub fn set_wheel_speeds(&mut self, left_rad_s: f64, right_rad_s: f64) {
        let limit = self.robot.max_wheel_speed_rad_s;
        let clean = |w: f64| if w.is_finite() { w.clamp(-limit, limit) } else { 0.0 };
        let targets = [clean(left_rad_s), clean(right_rad_s)];
        if targets == self.wheel_targets_rad_s {
            return;
        }
        self.wheel_targets_rad_s = targets;
        let gain = self.config.motor_gain_nm_s_per_rad as f32;
        for (joint, target) in self.joints.iter().zip(targets) {
            if let Some(link) =
                self.world.multibody_joints.get_mut(*joint).and_then(|(multibody, link)| multibody.link_mut(link))
            {
                link.joint.data.set_motor_velocity(JointAxis::AngX, target as f32, gain);
            }
        }
    }

    /// Advances the world by one fixed step and integrates the wheel angles.
    pub fn step(&mut self) {
        self.world.step();
        self.unwind_wheel_joints();
        self.steps += 1;
        self.time_s = self.steps as f64 * self.dt_s;
        let twists = self.wheel_twists();
        for ((angle, twist), last) in self.wheel_angles_rad.iter_mut().zip(twists).zip(self.last_twist_rad) {
            *angle += wrap_angle_rad(twist - last);
        }
        self.last_twist_rad = twists;
    }

    /// Takes whole turns off each wheel joint's angle once it passes ±π. rapier integrates a revolute
    /// joint's angle in f32 without bound and poses the wheel from it, so the wheel's pose, hence the
    /// encoders, would lose resolution as the robot drives: a P3-DX wheel passes 16 384 rad after 1.6 km,
    /// where f32 steps by 2⁻⁹ rad, several per cent of a step's rolling, and the odometry would drift by
    /// more than the drift model says. Within ±π the angle resolves 2.4·10⁻⁷ rad. The wheel's pose is
    /// the same after a whole turn and the joint has no limit, so nothing else sees the change.
    fn unwind_wheel_joints(&mut self) {
        use std::f32::consts::{PI, TAU};
        for joint in &self.joints {
            let Some(link) = self.world.multibody_joints.get_mut(*joint).and_then(|(multibody, link)| multibody.link_mut(link)) else {
                continue;
            };
            // The joint's one free coordinate, its rotation about its own x axis (the axle).
            let angle = link.joint.coords()[3];
            if angle.abs() > PI {
                link.joint.apply_displacement(&[-(angle / TAU).round() * TAU]);
            }
        }
    }

    /// Rotation of each wheel relative to the chassis about the axle (+y), radians in (−2π, 2π].
    fn wheel_twists(&self) -> [f64; 2] {
        let chassis = dquat(*self.world.bodies[self.chassis].rotation());
        let mut out = [0.0; 2];
        for (i, w) in self.wheels.iter().enumerate() {
            let rel = chassis.inverse() * dquat(*self.world.bodies[*w].rotation());
            out[i] = 2.0 * rel.y.atan2(rel.w);
        }
        out
    }

    /// Ground-truth planar pose of base_link: position of the chassis origin, heading of its x axis.
    pub fn chassis_pose(&self) -> Pose2 {
        let body = &self.world.bodies[self.chassis];
        let t = body.translation();
        let q = dquat(*body.rotation());
        let forward = q * DVec3::X;
        Pose2 { x_m: t.x as f64, y_m: t.y as f64, yaw_rad: forward.y.atan2(forward.x) }
    }

    /// Height of the chassis origin above the floor, metres (≈ 0 while all wheels touch the floor).
    pub fn chassis_height_m(&self) -> f64 {
        self.world.bodies[self.chassis].translation().z as f64
    }

    /// Forward speed (m/s) and yaw rate (rad/s) of the chassis.
    pub fn chassis_velocity(&self) -> (f64, f64) {
        let body = &self.world.bodies[self.chassis];
        let q = dquat(*body.rotation());
        let v = body.linvel();
        let forward = q * DVec3::X;
        (v.x as f64 * forward.x + v.y as f64 * forward.y, body.angvel().z as f64)
    }

    /// Integrated wheel joint angles (left, right) in radians since the start, forward rolling positive.
    pub fn wheel_angles(&self) -> [f64; 2] {
        self.wheel_angles_rad
    }

    /// Full 3-D pose of base_link in the world (pitch and roll included).
    fn chassis_pose3(&self) -> (DVec3, DQuat) {
        let body = &self.world.bodies[self.chassis];
        let t = body.translation();
        (DVec3::new(t.x as f64, t.y as f64, t.z as f64), dquat(*body.rotation()))
    }

    /// World pose of the sensor mount `name` (robot mount frame composed with the chassis pose).
    pub fn mount_pose(&self, name: &str) -> Result<Pose3, PhysicsError> {
        let frame = self.robot.mounts.get(name).ok_or_else(|| PhysicsError::UnknownMount {
            name: name.to_string(),
            known: self.robot.mounts.keys().cloned().collect::<Vec<_>>().join(", "),
        })?;
        let (t, q) = self.chassis_pose3();
        let [roll, pitch, yaw] = frame.rpy_rad;
        let local_q = DQuat::from_rotation_z(yaw) * DQuat::from_rotation_y(pitch) * DQuat::from_rotation_x(roll);
        let p = t + q * DVec3::from_array(frame.xyz_m);
        let r = (q * local_q).normalize();
        Ok(Pose3 { position_m: p.to_array(), rotation_wxyz: [r.w, r.x, r.y, r.z] })
    }

    /// Moves the robot, level and at rest, to `pose` (a kidnap). Wheel angles keep their values, so
    /// encoders do not see the move.
    pub fn teleport(&mut self, pose: Pose2) {
        let chassis_pose = level_pose(pose);
        let old = self.world.bodies[self.chassis].position().rotation;
        let anchors: Vec<(Vector, Quat)> = self
            .wheels
            .iter()
            .zip([1.0f32, -1.0])
            .map(|(w, side)| {
                let rel = old.inverse() * self.world.bodies[*w].rotation();
                (Vector::new(0.0, side * 0.5 * self.robot.track_m as f32, self.robot.axle_height_m as f32), rel)
            })
            .collect();
        self.last_clearance = None;
        let chassis = &mut self.world.bodies[self.chassis];
        chassis.set_position(chassis_pose, true);
        chassis.set_linvel(Vector::ZERO, true);
        chassis.set_angvel(Vector::ZERO, true);
        for (w, (anchor, rel)) in self.wheels.iter().zip(anchors) {
            let body = &mut self.world.bodies[*w];
            let mut p = chassis_pose * IsoPose::from_translation(anchor);
            p.rotation = chassis_pose.rotation * rel;
            body.set_position(p, true);
            body.set_linvel(Vector::ZERO, true);
            body.set_angvel(Vector::ZERO, true);
        }
    }

    /// Smallest signed distance in metres between the robot's hull or wheels and the world's solids
    /// (negative = penetration depth), capped at `physics.clearance_search_m`.
    pub fn clearance_m(&self) -> f64 {
        let (t, q) = self.chassis_pose3();
        let chassis = IsoPose::from_parts(t.as_vec3(), q.as_quat());
        let wheel_poses: Vec<IsoPose> = self.wheels.iter().map(|w| *self.world.bodies[*w].position()).collect();
        self.clearance_at(chassis, &wheel_poses)
    }

    /// [`RobotPhysics::clearance_m`] where it could be below `floor_m`, else `None`, without a query.
    ///
    /// Signed distance moves by at most the largest displacement of any point of the robot. Hull and
    /// wheel cylinders are rigid with the chassis (a wheel's spin about its own axis leaves its cylinder
    /// in place), so from the chassis pose at the last evaluated clearance `c₀` to now, with translation
    /// `Δt` and rotation angle `Δθ`, the clearance is at least `c₀ − |Δt| − reach · Δθ`. When that bound
    /// exceeds `floor_m` the query is skipped: a running minimum kept with this call equals one kept by
    /// querying every step.
    pub fn clearance_if_below_m(&mut self, floor_m: f64) -> Option<f64> {
        let (t, q) = self.chassis_pose3();
        if let Some((c0, t0, q0)) = self.last_clearance {
            let turn = q0.inverse() * q;
            let angle_rad = 2.0 * turn.w.abs().min(1.0).acos();
            let bound = c0 - (t - t0).length() - self.reach_m * angle_rad - CLEARANCE_BOUND_SLACK_M;
            if bound > floor_m {
                return None;
            }
        }
        let c = self.clearance_m();
        self.last_clearance = Some((c, t, q));
        Some(c)
    }

    /// Clearance of the robot if it stood level at `pose` (used to check kidnap targets).
    pub fn clearance_at_pose_m(&self, pose: Pose2) -> f64 {
        let chassis = level_pose(pose);
        let wheel_poses: Vec<IsoPose> = [1.0f32, -1.0]
            .iter()
            .map(|side| {
                chassis
                    * IsoPose::from_translation(Vector::new(
                        0.0,
                        side * 0.5 * self.robot.track_m as f32,
                        self.robot.axle_height_m as f32,
                    ))
            })
            .collect();
        self.clearance_at(chassis, &wheel_poses)
    }

    fn clearance_at(&self, chassis: IsoPose, wheels: &[IsoPose]) -> f64 {
        let search = self.config.clearance_search_m;
        let Some(solids) = &self.solids else { return search };
        let identity = IsoPose::IDENTITY;
        let hull_pose = chassis * IsoPose::from_translation(self.hull_offset);
        let mut best = search;
        let mut probe = |pose: &IsoPose, shape: &dyn parry3d::shape::Shape| {
            if let Ok(Some(c)) = query::contact(pose, shape, &identity, solids, search as f32) {
                best = best.min(c.dist as f64);
            }
        };
        probe(&hull_pose, &self.hull_shape);
        for w in wheels {
            probe(w, &self.wheel_shape);
        }
        best
    }
}

/// World triangles that are solids for the robot: everything except floor and ceiling triangles (and
/// anything lying at or below floor level).
fn solid_triangles(world: &World) -> (Vec<Vector>, Vec<[u32; 3]>) {
    let vertices = world.mesh.vertices().to_vec();
    let indices = world
        .mesh
        .indices()
        .iter()
        .enumerate()
        .filter(|(t, _)| !matches!(world.triangle_kind.get(*t), Some(SurfaceKind::Floor | SurfaceKind::Ceiling)))
        .filter(|(_, tri)| tri.iter().any(|&i| vertices[i as usize].z > FLOOR_LEVEL_M))
        .map(|(_, tri)| *tri)
        .collect();
    (vertices, indices)
}

fn validate_robot(robot: &RobotModel) -> Result<(), PhysicsError> {
    let positive = [
        ("wheel_radius_m", robot.wheel_radius_m),
        ("wheel_width_m", robot.wheel_width_m),
        ("track_m", robot.track_m),
        ("axle_height_m", robot.axle_height_m),
        ("chassis.mass_kg", robot.chassis.mass_kg),
        ("wheel.mass_kg", robot.wheel.mass_kg),
        ("caster_radius_m", robot.caster_radius_m),
        ("max_wheel_torque_nm", robot.max_wheel_torque_nm),
        ("max_wheel_speed_rad_s", robot.max_wheel_speed_rad_s),
    ];
    for (field, value) in positive {
        if !(value > 0.0 && value.is_finite()) {
            return Err(PhysicsError::Robot {
                robot: robot.name.clone(),
                field: field.to_string(),
                message: format!("must be > 0 (is {value})"),
            });
        }
    }
    for (i, &h) in robot.chassis_half_extents_m.iter().enumerate() {
        if !(h > 0.0 && h.is_finite()) {
            return Err(PhysicsError::Robot {
                robot: robot.name.clone(),
                field: format!("chassis_half_extents_m[{i}]"),
                message: format!("must be > 0 (is {h})"),
            });
        }
    }
    Ok(())
}

/// Principal inertia of a wheel: the model's diagonal when it is given, otherwise a solid cylinder's.
fn wheel_inertia(robot: &RobotModel) -> Vector {
    let given = robot.wheel.inertia_diag_kg_m2;
    if given.iter().all(|&i| i > 0.0 && i.is_finite()) {
        return vec3(given);
    }
    let (m, r, w) = (robot.wheel.mass_kg, robot.wheel_radius_m, robot.wheel_width_m);
    let side = m * (3.0 * r * r + w * w) / 12.0;
    Vector::new(side as f32, (0.5 * m * r * r) as f32, side as f32)
}

fn level_pose(p: Pose2) -> IsoPose {
    IsoPose::from_parts(Vector::new(p.x_m as f32, p.y_m as f32, 0.0), Quat::from_rotation_z(p.yaw_rad as f32))
}

fn vec3(a: [f64; 3]) -> Vector {
    Vector::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

fn dquat(q: Quat) -> DQuat {
    q.as_dquat()
}

#[cfg(test)]
mod tests;
