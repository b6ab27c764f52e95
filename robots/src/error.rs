//! Errors reading robot models; every variant names the file (or robot) and the URDF element at fault.

/// Why a URDF could not become a [`crate::RobotModel`].
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not well-formed XML or not a URDF that urdf-rs accepts.
    #[error("{source_name}: malformed URDF: {message}")]
    Malformed {
        source_name: String,
        message: String,
    },
    /// A required link (`base_link`, `chassis`, `caster`) is absent.
    #[error("{source_name}: link `{link}` is missing")]
    MissingLink { source_name: String, link: String },
    /// A required joint (`left_wheel_joint`, `right_wheel_joint`) is absent.
    #[error("{source_name}: joint `{joint}` is missing")]
    MissingJoint { source_name: String, joint: String },
    /// A joint names a parent or child link that the file does not define.
    #[error("{source_name}: joint `{joint}` references unknown link `{link}`")]
    UnknownLink {
        source_name: String,
        joint: String,
        link: String,
    },
    /// Two links share a name.
    #[error("{source_name}: link `{link}` is defined twice")]
    DuplicateLink { source_name: String, link: String },
    /// A link is the child of more than one joint, or `base_link` is a child: the links are not a tree.
    #[error("{source_name}: link `{link}` has more than one parent (or base_link has a parent); links must form a tree rooted at base_link")]
    NotATree { source_name: String, link: String },
    /// A link cannot be reached from `base_link` through joints.
    #[error("{source_name}: link `{link}` is not connected to base_link")]
    Disconnected { source_name: String, link: String },
    /// A joint has the wrong type (wheels must be `continuous`, the caster `fixed`).
    #[error("{source_name}: joint `{joint}` must be of type {expected}, found {found}")]
    WrongJointType {
        source_name: String,
        joint: String,
        expected: String,
        found: String,
    },
    /// A link lacks the primitive shape its role requires (wheel: cylinder, chassis: box, caster: sphere).
    #[error("{source_name}: link `{link}` needs a {shape} in its collision or visual geometry")]
    MissingShape {
        source_name: String,
        link: String,
        shape: String,
    },
    /// A wheel joint has no `<limit effort=... velocity=...>` (urdf-rs reads an absent tag as all zeros).
    #[error("{source_name}: joint `{joint}` has no <limit effort=... velocity=...> tag")]
    MissingLimit { source_name: String, joint: String },
    /// The two wheels are at the same lateral position, or the left wheel is not left of the right one.
    #[error("{source_name}: track (left wheel y − right wheel y) must be > 0, got {track_m} m")]
    Track { source_name: String, track_m: f64 },
    /// A number is NaN, infinite, non-positive where it must be positive, or geometrically inconsistent.
    #[error("{source_name}: {element}: {message}")]
    Invalid {
        source_name: String,
        element: String,
        message: String,
    },
    /// [`crate::RobotModel::mount`] was asked for a mount the robot does not have.
    #[error("robot `{robot}` has no mount `{mount}` (mounts: {available})")]
    UnknownMount {
        robot: String,
        mount: String,
        available: String,
    },
    /// [`crate::RobotModel::bundled`] was asked for a robot that is not bundled.
    #[error("no bundled robot `{name}` (bundled: {available})")]
    UnknownRobot { name: String, available: String },
}
