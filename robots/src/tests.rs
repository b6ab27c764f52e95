//! Tests of the bundled robots against the numbers written in their URDFs, and of every validation error.

use super::*;

const PIONEER: &str = include_str!("../data/pioneer-p3dx.urdf");
const TOL: f64 = 1e-9;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOL
}

fn assert_vec(actual: &[f64], expected: &[f64]) {
    assert_eq!(actual.len(), expected.len());
    for (a, e) in actual.iter().zip(expected) {
        assert!(close(*a, *e), "{actual:?} vs {expected:?}");
    }
}

/// Pioneer text with `from` replaced by `to` (the first `n` occurrences); the edit must apply.
fn pioneer_with(from: &str, to: &str, n: usize) -> String {
    assert!(
        PIONEER.matches(from).count() >= n,
        "`{from}` is not in the Pioneer URDF {n} times"
    );
    PIONEER.replacen(from, to, n)
}

fn parse(text: &str) -> Result<RobotModel, RobotError> {
    RobotModel::from_urdf_str(text, "test.urdf")
}

const ECHO_MOUNTS: [&str; 5] = [
    "radar_tx",
    "radar_rx",
    "sonar_emitter",
    "ear_left",
    "ear_right",
];
const RING_YAW_DEG: [f64; 8] = [90.0, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0];

fn assert_ring_headings(robot: &RobotModel) {
    for (k, yaw_deg) in RING_YAW_DEG.iter().enumerate() {
        let mount = robot
            .mount(&format!("range_sonar_{k}"))
            .expect("ring sonar");
        assert_vec(&mount.rpy_rad, &[0.0, 0.0, yaw_deg.to_radians()]);
    }
}

#[test]
fn pioneer_has_the_numbers_of_its_urdf() {
    let p = RobotModel::bundled("pioneer-p3dx").expect("bundled Pioneer parses");
    assert_eq!(p.name, "pioneer-p3dx");
    assert!(close(p.wheel_radius_m, 0.0975));
    assert!(close(p.wheel_width_m, 0.047));
    assert!(close(p.track_m, 0.33));
    assert!(close(p.axle_height_m, 0.0975));
    assert_vec(&p.chassis_half_extents_m, &[0.21, 0.13, 0.085]);
    assert_vec(&p.chassis_offset_m, &[-0.03, 0.0, 0.145]);
    assert!(close(p.chassis.mass_kg, 9.0));
    assert_vec(&p.chassis.inertia_diag_kg_m2, &[0.072375, 0.153975, 0.183]);
    assert!(close(p.wheel.mass_kg, 0.5));
    assert_vec(
        &p.wheel.inertia_diag_kg_m2,
        &[0.00128032291667, 0.0023765625, 0.00128032291667],
    );
    assert!(close(p.caster_radius_m, 0.0375));
    assert_vec(&p.caster_xy_m, &[-0.19, 0.0]);
    assert!(close(p.max_wheel_torque_nm, 4.0));
    assert!(close(p.max_wheel_speed_rad_s, 12.3));
    assert!(close(p.max_speed_m_s(), 12.3 * 0.0975));
    assert!(close(p.max_turn_rate_rad_s(), 2.0 * 12.3 * 0.0975 / 0.33));
    assert!(close(p.total_mass_kg(), 9.0 + 2.0 * 0.5));
    // Composed fixed chains: chassis → radar; mast → emitter → ears.
    assert_vec(
        &p.mount("radar_tx").expect("mount").xyz_m,
        &[0.15, 0.03, 0.30],
    );
    assert_vec(
        &p.mount("radar_rx").expect("mount").xyz_m,
        &[0.15, -0.03, 0.30],
    );
    assert_vec(
        &p.mount("sonar_emitter").expect("mount").xyz_m,
        &[0.03, 0.0, 0.50],
    );
    assert_vec(
        &p.mount("ear_left").expect("mount").xyz_m,
        &[0.03, 0.018, 0.50],
    );
    assert_vec(
        &p.mount("ear_right").expect("mount").xyz_m,
        &[0.03, -0.018, 0.50],
    );
    assert_vec(
        &p.mount("range_sonar_0").expect("mount").xyz_m,
        &[0.069, 0.136, 0.21],
    );
    assert_vec(
        &p.mount("range_sonar_7").expect("mount").xyz_m,
        &[0.069, -0.136, 0.21],
    );
    assert_ring_headings(&p);
    for name in ECHO_MOUNTS {
        assert_vec(&p.mount(name).expect("mount").rpy_rad, &[0.0, 0.0, 0.0]);
    }
    // Bodies with collision geometry are not mounts: exactly the 5 echo mounts and the 8 ring sonars.
    assert_eq!(
        p.mounts.len(),
        13,
        "{:?}",
        p.mounts.keys().collect::<Vec<_>>()
    );
}

#[test]
fn patrolbot_has_the_numbers_of_its_urdf() {
    let p = RobotModel::bundled("patrolbot").expect("bundled PatrolBot parses");
    assert_eq!(p.name, "patrolbot");
    assert!(close(p.wheel_radius_m, 0.095));
    assert!(close(p.wheel_width_m, 0.05));
    assert!(close(p.track_m, 0.41));
    assert!(close(p.axle_height_m, 0.095));
    assert_vec(&p.chassis_half_extents_m, &[0.295, 0.17, 0.15]);
    assert_vec(&p.chassis_offset_m, &[-0.05, 0.0, 0.22]);
    assert!(close(p.chassis.mass_kg, 40.0));
    assert_vec(
        &p.chassis.inertia_diag_kg_m2,
        &[0.685333333333, 1.46033333333, 1.54566666667],
    );
    assert!(close(p.wheel.mass_kg, 1.0));
    assert_vec(
        &p.wheel.inertia_diag_kg_m2,
        &[0.00246458333333, 0.0045125, 0.00246458333333],
    );
    assert!(close(p.caster_radius_m, 0.04));
    assert_vec(&p.caster_xy_m, &[-0.24, 0.0]);
    assert!(close(p.max_wheel_torque_nm, 8.0));
    assert!(close(p.max_wheel_speed_rad_s, 18.9));
    assert!(close(p.max_speed_m_s(), 18.9 * 0.095));
    // The radar sits 1.15 m above the floor (Takeuchi, Elfes and Roberts).
    assert_vec(
        &p.mount("radar_tx").expect("mount").xyz_m,
        &[0.05, 0.03, 1.15],
    );
    assert_vec(
        &p.mount("radar_rx").expect("mount").xyz_m,
        &[0.05, -0.03, 1.15],
    );
    assert_vec(
        &p.mount("sonar_emitter").expect("mount").xyz_m,
        &[0.05, 0.0, 0.50],
    );
    assert_vec(
        &p.mount("ear_left").expect("mount").xyz_m,
        &[0.05, 0.018, 0.50],
    );
    assert_ring_headings(&p);
    assert_eq!(p.mounts.len(), 13);
}

#[test]
fn every_bundled_name_loads_and_unknown_names_are_refused() {
    assert_eq!(bundled_names(), &["pioneer-p3dx", "patrolbot"]);
    for name in bundled_names() {
        let robot = RobotModel::bundled(name).expect("bundled robot parses");
        assert_eq!(&robot.name, name);
        assert!(RobotModel::bundled_urdf(name).is_some());
    }
    assert!(RobotDescription::bundled("roomba").is_err());
    let err = RobotModel::bundled("roomba").expect_err("not bundled");
    assert!(
        matches!(&err, RobotError::UnknownRobot { name, .. } if name == "roomba"),
        "{err}"
    );
    assert!(err.to_string().contains("pioneer-p3dx"), "{err}");
}

#[test]
fn load_reads_a_file_and_names_a_missing_one() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/pioneer-p3dx.urdf");
    let loaded = RobotModel::load(path).expect("file loads");
    assert_eq!(
        loaded,
        RobotModel::bundled("pioneer-p3dx").expect("bundled")
    );
    let err = RobotModel::load("/nonexistent/robot.urdf").expect_err("no such file");
    assert!(matches!(err, RobotError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/robot.urdf"), "{err}");
}

#[test]
fn bundled_inertias_are_the_closed_forms_of_their_shapes() {
    // Solid box m(b² + c²)/12 …, solid cylinder about its axis m r²/2 and across m(3r² + h²)/12.
    for name in bundled_names() {
        let p = RobotModel::bundled(name).expect("bundled");
        let [a, b, c] = p.chassis_half_extents_m.map(|h| 2.0 * h);
        let m = p.chassis.mass_kg;
        let expected = [
            m * (b * b + c * c) / 12.0,
            m * (a * a + c * c) / 12.0,
            m * (a * a + b * b) / 12.0,
        ];
        for (actual, expected) in p.chassis.inertia_diag_kg_m2.iter().zip(expected) {
            assert!(
                (actual - expected).abs() / expected < 1e-9,
                "{name} chassis {actual} vs {expected}"
            );
        }
        let (r, h, m) = (p.wheel_radius_m, p.wheel_width_m, p.wheel.mass_kg);
        let expected = [
            m * (3.0 * r * r + h * h) / 12.0,
            m * r * r / 2.0,
            m * (3.0 * r * r + h * h) / 12.0,
        ];
        for (actual, expected) in p.wheel.inertia_diag_kg_m2.iter().zip(expected) {
            assert!(
                (actual - expected).abs() / expected < 1e-9,
                "{name} wheel {actual} vs {expected}"
            );
        }
    }
}

#[test]
fn body_inertia_is_the_parallel_axis_sum_of_the_rigid_links() {
    let p = RobotDescription::bundled("pioneer-p3dx").expect("bundled");
    assert_vec(&p.chassis_com_m, &[-0.03, 0.0, 0.145]);
    assert_vec(&p.wheel_centres_m[0], &[0.0, 0.165, 0.0975]);
    assert_vec(&p.wheel_centres_m[1], &[0.0, -0.165, 0.0975]);
    assert_eq!(p.right_wheel, p.model.wheel);
    assert!(close(p.total_mass_kg(), 9.0 + 0.2 + 0.4 + 2.0 * 0.5));
    // Chassis 9 kg at (−0.03, 0, 0.145), caster 0.2 kg at (−0.19, 0, 0.0375), mast 0.4 kg at (0, 0, 0.37).
    let parts = [
        (9.0, [-0.03, 0.0, 0.145], [0.072375, 0.153975, 0.183]),
        (0.2, [-0.19, 0.0, 0.0375], [0.0001125; 3]),
        (
            0.4,
            [0.0, 0.0, 0.37],
            [0.00266666666667, 0.00266666666667, 0.000106666666667],
        ),
    ];
    let mass: f64 = parts.iter().map(|p| p.0).sum();
    assert!(close(p.body.mass_kg, 9.6));
    let com: Vec<f64> = (0..3)
        .map(|k| parts.iter().map(|p| p.0 * p.1[k]).sum::<f64>() / mass)
        .collect();
    assert_vec(&p.body.com_m, &com);
    let izz: f64 = parts
        .iter()
        .map(|(m, c, i)| i[2] + m * ((c[0] - com[0]).powi(2) + (c[1] - com[1]).powi(2)))
        .sum();
    let ixz: f64 = parts
        .iter()
        .map(|(m, c, _)| -m * (c[0] - com[0]) * (c[2] - com[2]))
        .sum();
    assert!(
        close(p.body.inertia_kg_m2[2][2], izz),
        "{} vs {izz}",
        p.body.inertia_kg_m2[2][2]
    );
    assert!(close(p.body.inertia_kg_m2[0][2], ixz) && close(p.body.inertia_kg_m2[2][0], ixz));
    assert!(close(p.body.inertia_kg_m2[0][1], 0.0));
}

/// A minimal valid robot with a rotated sensor chain, for composition tests.
fn rotated_chain_robot() -> String {
    PIONEER.replace(
        "</robot>",
        r#"
  <link name="turret"/>
  <joint name="turret_joint" type="fixed">
    <parent link="base_link"/><child link="turret"/>
    <origin xyz="0.1 0.0 0.4" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="tilted_antenna"/>
  <joint name="tilted_antenna_joint" type="fixed">
    <parent link="turret"/><child link="tilted_antenna"/>
    <origin xyz="0.2 0.0 0.0" rpy="0 0.5 0"/>
  </joint>
</robot>"#,
    )
}

#[test]
fn mount_frames_compose_rotations_along_the_fixed_chain() {
    let robot = parse(&rotated_chain_robot()).expect("valid");
    // Turret yawed 90°: its +x (where the antenna is 0.2 m out) is base +y.
    let antenna = robot.mount("tilted_antenna").expect("mount");
    assert_vec(&antenna.xyz_m, &[0.1, 0.2, 0.4]);
    assert_vec(&antenna.rpy_rad, &[0.0, 0.5, std::f64::consts::FRAC_PI_2]);
    // Boresight: pitched 0.5 rad down (URDF pitch about y turns +x toward −z), then yawed to +y.
    assert_vec(&antenna.boresight(), &[0.0, 0.5f64.cos(), -(0.5f64.sin())]);
    assert_vec(
        &antenna.transform_point([1.0, 0.0, 0.0]),
        &[0.1, 0.2 + 0.5f64.cos(), 0.4 - 0.5f64.sin()],
    );
    // q = q_z(90°) · q_y(0.5).
    let (s, c) = (0.25f64.sin(), 0.25f64.cos());
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert_vec(&antenna.quaternion_wxyz(), &[h * c, -h * s, h * s, h * c]);
    let turret = robot.mount("turret").expect("mount");
    assert_vec(&turret.quaternion_wxyz(), &[h, 0.0, 0.0, h]);
}

#[test]
fn unknown_mount_lists_the_available_ones() {
    let robot = RobotModel::bundled("pioneer-p3dx").expect("bundled");
    let err = robot.mount("lidar").expect_err("the robots carry no lidar");
    assert!(matches!(&err, RobotError::UnknownMount { mount, .. } if mount == "lidar"));
    assert!(err.to_string().contains("radar_tx"), "{err}");
}

#[test]
fn missing_wheel_joint_is_named() {
    let err = parse(&pioneer_with(
        "name=\"left_wheel_joint\"",
        "name=\"left_joint\"",
        1,
    ))
    .expect_err("invalid");
    assert!(
        matches!(&err, RobotError::MissingJoint { joint, .. } if joint == "left_wheel_joint"),
        "{err}"
    );
    assert!(err.to_string().starts_with("test.urdf: "), "{err}");
}

#[test]
fn wheel_of_the_wrong_joint_type_is_refused() {
    let text = pioneer_with(
        "name=\"left_wheel_joint\" type=\"continuous\"",
        "name=\"left_wheel_joint\" type=\"fixed\"",
        1,
    );
    let err = parse(&text).expect_err("invalid");
    assert!(
        matches!(&err, RobotError::WrongJointType { joint, found, .. } if joint == "left_wheel_joint" && found == "fixed"),
        "{err}"
    );
}

#[test]
fn wheel_without_cylinder_is_named() {
    let text = pioneer_with(
        r#"<cylinder radius="0.0975" length="0.047"/>"#,
        r#"<box size="0.1 0.1 0.1"/>"#,
        2,
    );
    let err = parse(&text).expect_err("invalid");
    assert!(
        matches!(&err, RobotError::MissingShape { link, shape, .. } if link == "left_wheel" && shape == "cylinder"),
        "{err}"
    );
}

#[test]
fn non_positive_or_nan_numbers_name_their_element() {
    let cases = [
        (
            r#"<mass value="9.0"/>"#,
            r#"<mass value="-1"/>"#,
            1,
            "link[chassis]/inertial/mass",
        ),
        (
            r#"<mass value="9.0"/>"#,
            r#"<mass value="NaN"/>"#,
            1,
            "link[chassis]/inertial/mass",
        ),
        (
            r#"<mass value="0.5"/>"#,
            r#"<mass value="0"/>"#,
            1,
            "link[left_wheel]/inertial/mass",
        ),
        (
            r#"radius="0.0975""#,
            r#"radius="0""#,
            2,
            "link[left_wheel]/collision/cylinder@radius",
        ),
        (
            r#"radius="0.0975""#,
            r#"radius="NaN""#,
            2,
            "link[left_wheel]/collision/cylinder@radius",
        ),
        (
            r#"ixx="0.072375""#,
            r#"ixx="-0.072375""#,
            1,
            "link[chassis]/inertial/inertia",
        ),
        (
            r#"izz="0.183""#,
            r#"izz="0.5""#,
            1,
            "link[chassis]/inertial/inertia",
        ),
        (
            r#"<sphere radius="0.0375"/>"#,
            r#"<sphere radius="-0.0375"/>"#,
            2,
            "link[caster]/collision/sphere@radius",
        ),
        (
            r#"<box size="0.42 0.26 0.17"/>"#,
            r#"<box size="0.42 0 0.17"/>"#,
            2,
            "link[chassis]/collision/box@size",
        ),
        (
            r#"velocity="12.3""#,
            r#"velocity="-1""#,
            1,
            "joint[left_wheel_joint]/limit@velocity",
        ),
        (
            r#"effort="4.0""#,
            r#"effort="0""#,
            1,
            "joint[left_wheel_joint]/limit@effort",
        ),
        (
            r#"xyz="-0.19 0 0.0375""#,
            r#"xyz="-0.19 NaN 0.0375""#,
            1,
            "joint[caster_joint]/origin",
        ),
    ];
    for (from, to, n, element_expected) in cases {
        let err = parse(&pioneer_with(from, to, n)).expect_err(to);
        match &err {
            RobotError::Invalid {
                element,
                source_name,
                ..
            } => {
                assert_eq!(element, element_expected, "{to}: {err}");
                assert_eq!(source_name, "test.urdf");
            }
            other => panic!("{to}: expected Invalid, got {other}"),
        }
    }
}

#[test]
fn missing_limit_tag_is_named() {
    let err = parse(&pioneer_with(
        r#"<limit effort="4.0" velocity="12.3"/>"#,
        "",
        1,
    ))
    .expect_err("invalid");
    assert!(
        matches!(&err, RobotError::MissingLimit { joint, .. } if joint == "left_wheel_joint"),
        "{err}"
    );
}

#[test]
fn zero_track_is_refused() {
    let err = parse(&pioneer_with(
        r#"xyz="0 0.165 0.0975""#,
        r#"xyz="0 -0.165 0.0975""#,
        1,
    ))
    .expect_err("invalid");
    assert!(
        matches!(err, RobotError::Track { track_m, .. } if track_m == 0.0),
        "{err}"
    );
}

#[test]
fn wheels_off_the_floor_or_off_axis_are_refused() {
    let lifted = PIONEER.replace(r#"0.165 0.0975""#, r#"0.165 0.2""#);
    let err = parse(&lifted).expect_err("axle above the wheel radius");
    assert!(
        matches!(&err, RobotError::Invalid { message, .. } if message.contains("axle height")),
        "{err}"
    );
    let tilted = pioneer_with(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="1 0 0"/>"#, 1);
    let err = parse(&tilted).expect_err("axis along x");
    assert!(
        matches!(&err, RobotError::Invalid { element, .. } if element == "joint[left_wheel_joint]/axis"),
        "{err}"
    );
    let flat = pioneer_with(r#"rpy="-1.5707963267948966 0 0""#, r#"rpy="0 0 0""#, 2);
    let err = parse(&flat).expect_err("cylinder lying flat");
    assert!(
        matches!(&err, RobotError::Invalid { message, .. } if message.contains("cylinder's axis")),
        "{err}"
    );
    let floating_caster = pioneer_with(r#"xyz="-0.19 0 0.0375""#, r#"xyz="-0.19 0 0.1""#, 1);
    let err = parse(&floating_caster).expect_err("caster above the floor");
    assert!(
        matches!(&err, RobotError::Invalid { message, .. } if message.contains("caster")),
        "{err}"
    );
}

#[test]
fn joints_referencing_unknown_links_are_named() {
    let text = pioneer_with(
        r#"<parent link="chassis"/>
    <child link="radar_tx"/>"#,
        r#"<parent link="chassiss"/>
    <child link="radar_tx"/>"#,
        1,
    );
    let err = parse(&text).expect_err("invalid");
    assert!(
        matches!(&err, RobotError::UnknownLink { joint, link, .. } if joint == "radar_tx_joint" && link == "chassiss"),
        "{err}"
    );
}

#[test]
fn links_must_form_a_tree_rooted_at_base_link() {
    let floating = PIONEER.replace("</robot>", r#"<link name="floating"/></robot>"#);
    let err = parse(&floating).expect_err("disconnected");
    assert!(
        matches!(&err, RobotError::Disconnected { link, .. } if link == "floating"),
        "{err}"
    );
    let two_parents = PIONEER.replace(
        "</robot>",
        r#"<joint name="again" type="fixed"><parent link="chassis"/><child link="caster"/></joint></robot>"#,
    );
    let err = parse(&two_parents).expect_err("two parents");
    assert!(
        matches!(&err, RobotError::NotATree { link, .. } if link == "caster"),
        "{err}"
    );
    let no_base = PIONEER.replace("\"base_link\"", "\"root\"");
    let err = parse(&no_base).expect_err("no base_link");
    assert!(
        matches!(&err, RobotError::MissingLink { link, .. } if link == "base_link"),
        "{err}"
    );
}

#[test]
fn missing_caster_or_chassis_is_named() {
    let no_caster = PIONEER.replace("\"caster\"", "\"skid\"");
    let err = parse(&no_caster).expect_err("no caster");
    assert!(
        matches!(&err, RobotError::MissingLink { link, .. } if link == "caster"),
        "{err}"
    );
    let no_chassis = PIONEER.replace("\"chassis\"", "\"hull\"");
    let err = parse(&no_chassis).expect_err("no chassis");
    assert!(
        matches!(&err, RobotError::MissingLink { link, .. } if link == "chassis"),
        "{err}"
    );
}

#[test]
fn malformed_xml_is_an_error_not_a_panic() {
    for text in [
        "",
        "not xml at all",
        "<robot><link name=\"a\"></robot>",
        &PIONEER[..PIONEER.len() / 2],
        "<robot name=\"x\"/>",
    ] {
        let err = parse(text).expect_err("malformed");
        assert!(
            matches!(
                err,
                RobotError::Malformed { .. } | RobotError::MissingLink { .. }
            ),
            "{:?}: {err}",
            &text[..text.len().min(40)]
        );
        assert!(err.to_string().starts_with("test.urdf: "), "{err}");
    }
}
