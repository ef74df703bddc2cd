//! The configured robot as a model file other tools load: URDF (Pinocchio, rviz, Isaac,
//! `check_urdf`) or MJCF (MuJoCo), laid out as in mujoco_menagerie (`tripod.xml`, `scene.xml`
//! with a floor, a README saying how they were generated).
//!
//! Both are written from the kinematic tree the reduced backend simulates
//! ([`crate::physics::reduced::tree_model`]): the same link frames, joint placements and axes,
//! masses, centres of mass and inertias (the raised minimum of
//! [`crate::SimConfig::min_link_inertia_kg_m2`] included), so their mass matrix and bias forces
//! are the reduced backend's. What the formats cannot say, and what is approximated:
//! - URDF has no joint armature (the rotor's reflected inertia, on `M`'s diagonal here); the
//!   README gives its value. MJCF carries it on each joint.
//! - URDF has no capsules; the leg links are boxes (their visual), the contact shapes the
//!   spheres and the cylinder the reduced backend collides: feet, knees, platform.
//! - MJCF's position actuators are the motor model linearised about zero speed (see
//!   [`MjcfActuator`]): the voltage clamp's speed-dependent torque limit becomes a fixed force
//!   range, and MuJoCo's contacts are soft where ours are exact.
//!
//! The link frames are the env's (`robot.rs`): each at its proximal joint, x along the link;
//! the platform frame at the platform's centre, z up. Joint names are
//! [`crate::robot::JOINT_NAMES`], in the same order.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use xmlwriter::{Options, XmlWriter};

use crate::config::EnvConfig;
use crate::error::{Error, Result};
use crate::motor::{ControlMode, MotorConfig};
use crate::physics::reduced::dynamics::{parent_of, TreeModel};
use crate::physics::reduced::{leg_contact_spheres, tree_model, PointSpec};
use crate::physics::Backend;
use crate::robot::{
    JOINTS_PER_LEG, JOINT_NAMES, LEG_NAMES, LINK_NAMES, NUM_JOINTS, NUM_LEGS, NUM_LINKS,
};

/// Name of the robot in both formats, and the stem of its file.
pub const MODEL_NAME: &str = "tripod";

/// Which model format to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelFormat {
    /// `tripod.urdf`.
    Urdf,
    /// `tripod.xml` and `scene.xml` (MuJoCo).
    Mjcf,
}

impl ModelFormat {
    /// Every format, in CLI order.
    pub const ALL: [ModelFormat; 2] = [ModelFormat::Urdf, ModelFormat::Mjcf];

    /// The name the CLI and Python take.
    pub fn name(self) -> &'static str {
        match self {
            ModelFormat::Urdf => "urdf",
            ModelFormat::Mjcf => "mjcf",
        }
    }

    /// Parses [`ModelFormat::name`].
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|f| f.name() == name)
            .ok_or_else(|| {
                let names: Vec<_> = Self::ALL.iter().map(|f| f.name()).collect();
                Error::invalid("format", name, format!("one of {}", names.join(", ")))
            })
    }
}

/// One generated file: its name inside the output folder and its text.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelFile {
    /// File name (no directories).
    pub name: String,
    /// Contents (UTF-8).
    pub text: String,
}

/// A MuJoCo actuator equivalent to the env's motor in its control mode, for one joint.
///
/// Position mode, the motor model of `motor.rs` below the voltage and current limits, with
/// `k = eta N k_t / R` (N m per V at the output):
/// `tau = k kp (q* - q) - (k (kd + k_e N) + b) q'`, so MuJoCo's `kp = k kp`, `kv = k (kd + k_e
/// N)` and the viscous `b` is joint damping; the force range is the smaller of the stall
/// torque and the current limit's torque. Voltage mode is the same motor with the action the
/// voltage as a fraction of supply; torque mode the ideal actuator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MjcfActuator {
    /// Position gain, N m / rad (position mode; 0 otherwise).
    pub kp_nm_per_rad: f64,
    /// Velocity gain of the servo and back-EMF together, N m s / rad.
    pub kv_nm_s_per_rad: f64,
    /// Torque per unit of action, N m (voltage and torque modes).
    pub gain_nm: f64,
    /// Largest output torque, N m.
    pub force_limit_nm: f64,
    /// Passive viscous friction at the joint, N m s / rad.
    pub damping_nm_s_per_rad: f64,
    /// Coulomb friction at the joint, N m.
    pub frictionloss_nm: f64,
}

impl MjcfActuator {
    /// The actuator for `motor`.
    pub fn of(motor: &MotorConfig) -> Self {
        let k = motor.gear_efficiency * motor.gear_ratio * motor.torque_constant_nm_per_a
            / motor.winding_resistance_ohm;
        let back_emf = k * motor.back_emf_v_s_per_rad * motor.gear_ratio;
        let current_torque = motor.gear_efficiency
            * motor.gear_ratio
            * motor.torque_constant_nm_per_a
            * motor.current_limit_a;
        let (kp, kv, gain, limit) = match motor.mode {
            ControlMode::Position => (
                k * motor.position_kp_v_per_rad,
                k * motor.position_kd_v_s_per_rad + back_emf,
                0.0,
                motor.stall_torque_nm().min(current_torque),
            ),
            ControlMode::Voltage => (
                0.0,
                back_emf,
                k * motor.supply_voltage_v,
                motor.stall_torque_nm().min(current_torque),
            ),
            ControlMode::Torque => (0.0, 0.0, motor.torque_limit_nm, motor.torque_limit_nm),
        };
        let ideal = motor.mode == ControlMode::Torque;
        Self {
            kp_nm_per_rad: kp,
            kv_nm_s_per_rad: kv,
            gain_nm: gain,
            force_limit_nm: limit,
            damping_nm_s_per_rad: if ideal {
                0.0
            } else {
                motor.viscous_friction_nm_s_per_rad
            },
            frictionloss_nm: if ideal {
                0.0
            } else {
                motor.coulomb_friction_nm
            },
        }
    }
}

/// Everything both writers read, gathered once from the config.
struct Robot<'a> {
    cfg: &'a EnvConfig,
    tree: TreeModel,
    /// The leg spheres the reduced backend collides.
    spheres: [PointSpec; 2 * NUM_LEGS],
    /// Height of the platform origin standing in the nominal pose, m.
    standing_height_m: f64,
}

impl<'a> Robot<'a> {
    fn new(cfg: &'a EnvConfig) -> Self {
        let mut params = cfg.physics_params();
        // The reduced backend's tree whatever the config's backend: rapier carries the
        // armature on the links, which neither format should inherit.
        params.sim.backend = Backend::Reduced;
        let standing_height_m = params
            .model
            .standing_base_height(cfg.robot.nominal_pose_rad);
        Self {
            cfg,
            tree: tree_model(&params),
            spheres: leg_contact_spheres(&params),
            standing_height_m,
        }
    }

    fn mass_kg(&self, link: usize) -> f64 {
        self.tree.inertia[link].mass_kg
    }

    fn com_m(&self, link: usize) -> Vector3<f64> {
        let i = &self.tree.inertia[link];
        i.first_moment_kg_m / i.mass_kg
    }

    fn inertia_about_com(&self, link: usize) -> Matrix3<f64> {
        self.tree.inertia[link].inertia_about_com()
    }

    fn joint_limits(&self, j: usize) -> [f64; 2] {
        self.cfg.robot.joint_limits.of_joint(j % JOINTS_PER_LEG)
    }

    /// Centre (in its frame) and radius of the contact sphere the reduced backend collides
    /// on link `link`: the foot on a shank, the knee on a thigh.
    fn contact_sphere(&self, link: usize) -> Option<(Vector3<f64>, f64)> {
        self.spheres
            .iter()
            .find(|p| p.link == link && p.enabled)
            .map(|p| (p.centre_in_link, p.radius_m))
    }

    fn link_length_m(&self, link: usize) -> f64 {
        let r = &self.cfg.robot;
        [r.hip_length_m, r.thigh_length_m, r.shank_length_m][(link - 1) % JOINTS_PER_LEG]
    }
}

/// Numbers as Rust writes `f64`: the shortest text that parses back to the same value, so the
/// files carry the model bit for bit.
fn num(x: f64) -> String {
    // `-0` reads as 0 everywhere; write it so.
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x}")
    }
}

fn nums(xs: &[f64]) -> String {
    xs.iter().map(|&x| num(x)).collect::<Vec<_>>().join(" ")
}

fn xml() -> XmlWriter {
    XmlWriter::new(Options {
        use_single_quote: false,
        ..Options::default()
    })
}

/// Opens element `name` with `attrs` (close it with `end_element`).
fn open(w: &mut XmlWriter, name: &str, attrs: &[(&str, &str)]) {
    w.start_element(name);
    for (key, value) in attrs {
        w.write_attribute(key, value);
    }
}

/// An element with attributes and no children.
fn leaf(w: &mut XmlWriter, name: &str, attrs: &[(&str, &str)]) {
    open(w, name, attrs);
    w.end_element();
}

fn rpy(p: &Isometry3<f64>) -> [f64; 3] {
    let (r, pi, y) = p.rotation.euler_angles();
    [r, pi, y]
}

const MATERIALS: [(&str, &str); 3] = [
    ("platform", "0.25 0.3 0.35 1"),
    ("leg", "0.85 0.55 0.2 1"),
    ("foot", "0.1 0.1 0.1 1"),
];

const GENERATED: &str = " Generated by tripod-gym (`tripod export-model`); do not edit. ";

/// The URDF text.
pub fn urdf(cfg: &EnvConfig) -> String {
    let robot = Robot::new(cfg);
    let r = &cfg.robot;
    let act = MjcfActuator::of(&cfg.motor);
    let mut w = xml();
    w.write_declaration();
    w.write_comment(GENERATED);
    open(&mut w, "robot", &[("name", MODEL_NAME)]);
    // MuJoCo's URDF importer would otherwise drop the visuals and merge the foot frames.
    open(&mut w, "mujoco", &[]);
    leaf(
        &mut w,
        "compiler",
        &[
            ("discardvisual", "false"),
            ("fusestatic", "false"),
            ("balanceinertia", "false"),
        ],
    );
    w.end_element();
    for (name, rgba) in MATERIALS {
        open(&mut w, "material", &[("name", name)]);
        leaf(&mut w, "color", &[("rgba", rgba)]);
        w.end_element();
    }
    for (link, name) in LINK_NAMES.iter().enumerate() {
        open(&mut w, "link", &[("name", name)]);
        open(&mut w, "inertial", &[]);
        leaf(
            &mut w,
            "origin",
            &[
                ("xyz", &nums(robot.com_m(link).as_slice())),
                ("rpy", "0 0 0"),
            ],
        );
        leaf(&mut w, "mass", &[("value", &num(robot.mass_kg(link)))]);
        let i = robot.inertia_about_com(link);
        let moments = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)].map(|(a, b)| num(i[(a, b)]));
        let keys = ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"];
        let attrs: Vec<(&str, &str)> = keys
            .iter()
            .copied()
            .zip(moments.iter().map(String::as_str))
            .collect();
        leaf(&mut w, "inertia", &attrs);
        w.end_element();
        if link == 0 {
            let (radius, length) = (num(r.platform_radius_m), num(r.platform_thickness_m));
            let cylinder = [("radius", radius.as_str()), ("length", length.as_str())];
            for kind in ["visual", "collision"] {
                open(&mut w, kind, &[]);
                open(&mut w, "geometry", &[]);
                leaf(&mut w, "cylinder", &cylinder);
                w.end_element();
                if kind == "visual" {
                    leaf(&mut w, "material", &[("name", "platform")]);
                }
                w.end_element();
            }
        } else {
            let len = robot.link_length_m(link);
            open(&mut w, "visual", &[]);
            leaf(&mut w, "origin", &[("xyz", &nums(&[len / 2.0, 0.0, 0.0]))]);
            open(&mut w, "geometry", &[]);
            let size = nums(&[len, r.link_width_m, r.link_width_m]);
            leaf(&mut w, "box", &[("size", &size)]);
            w.end_element();
            leaf(&mut w, "material", &[("name", "leg")]);
            w.end_element();
            if let Some((centre, radius)) = robot.contact_sphere(link) {
                open(&mut w, "collision", &[]);
                leaf(&mut w, "origin", &[("xyz", &nums(centre.as_slice()))]);
                open(&mut w, "geometry", &[]);
                leaf(&mut w, "sphere", &[("radius", &num(radius))]);
                w.end_element();
                w.end_element();
            }
        }
        w.end_element();
    }
    for (j, name) in JOINT_NAMES.iter().enumerate() {
        let link = j + 1;
        let p = &robot.tree.joint_placement[j];
        open(&mut w, "joint", &[("name", name), ("type", "revolute")]);
        leaf(
            &mut w,
            "origin",
            &[
                ("xyz", &nums(p.translation.vector.as_slice())),
                ("rpy", &nums(&rpy(p))),
            ],
        );
        leaf(&mut w, "parent", &[("link", LINK_NAMES[parent_of(link)])]);
        leaf(&mut w, "child", &[("link", LINK_NAMES[link])]);
        leaf(
            &mut w,
            "axis",
            &[("xyz", &nums(robot.tree.joint_axis[j].as_slice()))],
        );
        let [lo, hi] = robot.joint_limits(j);
        leaf(
            &mut w,
            "limit",
            &[
                ("lower", &num(lo)),
                ("upper", &num(hi)),
                ("effort", &num(act.force_limit_nm)),
                ("velocity", &num(cfg.motor.no_load_speed_rad_per_s())),
            ],
        );
        leaf(
            &mut w,
            "dynamics",
            &[
                ("damping", &num(act.damping_nm_s_per_rad)),
                ("friction", &num(act.frictionloss_nm)),
            ],
        );
        w.end_element();
    }
    // Foot frames (massless; Pinocchio makes them frames, MuJoCo bodies without joints).
    for (leg, leg_name) in LEG_NAMES.iter().enumerate() {
        let foot = format!("leg_{leg_name}_foot");
        leaf(&mut w, "link", &[("name", &foot)]);
        open(
            &mut w,
            "joint",
            &[("name", &format!("{foot}_fixed")), ("type", "fixed")],
        );
        leaf(
            &mut w,
            "origin",
            &[("xyz", &nums(&[r.shank_length_m, 0.0, 0.0]))],
        );
        leaf(&mut w, "parent", &[("link", LINK_NAMES[3 + 3 * leg])]);
        leaf(&mut w, "child", &[("link", &foot)]);
        w.end_element();
    }
    w.end_document()
}

/// The MJCF robot (`tripod.xml`): bodies, joints with limits and armature, actuators for the
/// motor's control mode, contact geoms, the `home` keyframe (standing in the nominal pose).
pub fn mjcf(cfg: &EnvConfig) -> String {
    let robot = Robot::new(cfg);
    let r = &cfg.robot;
    let act = MjcfActuator::of(&cfg.motor);
    let mut w = xml();
    w.write_comment(GENERATED);
    open(&mut w, "mujoco", &[("model", MODEL_NAME)]);
    leaf(
        &mut w,
        "compiler",
        &[("angle", "radian"), ("autolimits", "true")],
    );
    // Position actuators' velocity gain is stiff damping: implicit in velocity. An elliptic
    // friction cone with a high impratio (mujoco_menagerie's legged robots' setting) keeps
    // standing feet from creeping under MuJoCo's soft contacts (10 mm in 3 s with the
    // default pyramidal cone; the reduced backend's Coulomb friction holds them exactly).
    leaf(
        &mut w,
        "option",
        &[
            ("timestep", &num(cfg.sim.physics_dt_secs)),
            ("gravity", &nums(&[0.0, 0.0, -cfg.sim.gravity_m_per_s2])),
            ("integrator", "implicitfast"),
            ("cone", "elliptic"),
            ("impratio", "100"),
        ],
    );

    open(&mut w, "default", &[]);
    open(&mut w, "default", &[("class", MODEL_NAME)]);
    leaf(
        &mut w,
        "joint",
        &[
            ("armature", &num(robot.tree.armature_kg_m2[0])),
            ("damping", &num(act.damping_nm_s_per_rad)),
            ("frictionloss", &num(act.frictionloss_nm)),
        ],
    );
    let force = (
        "forcerange",
        nums(&[-act.force_limit_nm, act.force_limit_nm]),
    );
    let force = (force.0, force.1.as_str());
    let (kp, kv, gain) = (
        num(act.kp_nm_per_rad),
        num(act.kv_nm_s_per_rad),
        num(act.gain_nm),
    );
    let bias = nums(&[0.0, 0.0, -act.kv_nm_s_per_rad]);
    match cfg.motor.mode {
        ControlMode::Position => leaf(&mut w, "position", &[("kp", &kp), ("kv", &kv), force]),
        ControlMode::Voltage => leaf(
            &mut w,
            "general",
            &[
                ("gainprm", &gain),
                ("biastype", "affine"),
                ("biasprm", &bias),
                ("ctrlrange", "-1 1"),
                force,
            ],
        ),
        ControlMode::Torque => leaf(
            &mut w,
            "motor",
            &[("gear", &gain), ("ctrlrange", "-1 1"), force],
        ),
    }
    let visual = [
        ("contype", "0"),
        ("conaffinity", "0"),
        ("group", "2"),
        ("density", "0"),
    ];
    open(&mut w, "default", &[("class", "visual")]);
    leaf(&mut w, "geom", &visual);
    w.end_element();
    // contype 1, conaffinity 0: the robot's geoms touch the floor, never each other (the
    // reduced backend has no self-collision).
    let friction = nums(&[cfg.contact.friction_coefficient, 0.005, 0.0001]);
    open(&mut w, "default", &[("class", "collision")]);
    leaf(
        &mut w,
        "geom",
        &[
            ("contype", "1"),
            ("conaffinity", "0"),
            ("group", "3"),
            ("density", "0"),
            ("condim", "3"),
            ("friction", &friction),
        ],
    );
    w.end_element();
    w.end_element();
    w.end_element();

    open(&mut w, "asset", &[]);
    for (name, rgba) in MATERIALS {
        leaf(&mut w, "material", &[("name", name), ("rgba", rgba)]);
    }
    w.end_element();

    open(&mut w, "worldbody", &[]);
    write_body(&mut w, &robot, 0);
    w.end_element();

    let kind = match cfg.motor.mode {
        ControlMode::Position => "position",
        ControlMode::Voltage => "general",
        ControlMode::Torque => "motor",
    };
    open(&mut w, "actuator", &[]);
    for name in JOINT_NAMES {
        leaf(
            &mut w,
            kind,
            &[("name", name), ("joint", name), ("class", MODEL_NAME)],
        );
    }
    w.end_element();

    let nominal: Vec<f64> = (0..NUM_JOINTS)
        .map(|j| r.nominal_pose_rad[j % JOINTS_PER_LEG])
        .collect();
    let mut qpos = vec![0.0, 0.0, robot.standing_height_m, 1.0, 0.0, 0.0, 0.0];
    qpos.extend_from_slice(&nominal);
    let (qpos, ctrl) = (nums(&qpos), nums(&nominal));
    open(&mut w, "keyframe", &[]);
    if cfg.motor.mode == ControlMode::Position {
        leaf(
            &mut w,
            "key",
            &[("name", "home"), ("qpos", &qpos), ("ctrl", &ctrl)],
        );
    } else {
        leaf(&mut w, "key", &[("name", "home"), ("qpos", &qpos)]);
    }
    w.end_element();
    w.end_document()
}

/// A geom of class `class` (visual or collision).
fn geom(w: &mut XmlWriter, class: &str, extra: &[(&str, &str)]) {
    let mut attrs = vec![("class", class)];
    attrs.extend_from_slice(extra);
    leaf(w, "geom", &attrs);
}

/// Body `link` and its subtree.
fn write_body(w: &mut XmlWriter, robot: &Robot, link: usize) {
    let r = &robot.cfg.robot;
    if link == 0 {
        let pos = nums(&[0.0, 0.0, robot.standing_height_m]);
        open(
            w,
            "body",
            &[
                ("name", LINK_NAMES[0]),
                ("pos", &pos),
                ("childclass", MODEL_NAME),
            ],
        );
        leaf(w, "freejoint", &[("name", "root")]);
    } else {
        let j = link - 1;
        let p = &robot.tree.joint_placement[j];
        let q = p.rotation.quaternion();
        let (pos, quat) = (
            nums(p.translation.vector.as_slice()),
            nums(&[q.w, q.i, q.j, q.k]),
        );
        open(
            w,
            "body",
            &[("name", LINK_NAMES[link]), ("pos", &pos), ("quat", &quat)],
        );
        leaf(
            w,
            "joint",
            &[
                ("name", JOINT_NAMES[j]),
                ("axis", &nums(robot.tree.joint_axis[j].as_slice())),
                ("range", &nums(&robot.joint_limits(j))),
            ],
        );
    }
    let i = robot.inertia_about_com(link);
    leaf(
        w,
        "inertial",
        &[
            ("pos", &nums(robot.com_m(link).as_slice())),
            ("mass", &num(robot.mass_kg(link))),
            (
                "fullinertia",
                &nums(&[
                    i[(0, 0)],
                    i[(1, 1)],
                    i[(2, 2)],
                    i[(0, 1)],
                    i[(0, 2)],
                    i[(1, 2)],
                ]),
            ),
        ],
    );
    if link == 0 {
        let size = nums(&[r.platform_radius_m, r.platform_thickness_m / 2.0]);
        let shape = [
            ("type", "cylinder"),
            ("size", size.as_str()),
            ("material", "platform"),
        ];
        geom(
            w,
            "collision",
            &[&[("name", "platform")][..], &shape].concat(),
        );
        // Collision geoms sit in group 3, hidden by default; the same shapes in the visual
        // group show the robot.
        geom(w, "visual", &shape);
        leaf(w, "site", &[("name", "imu")]);
        for leg in 0..LEG_NAMES.len() {
            write_body(w, robot, 1 + JOINTS_PER_LEG * leg);
        }
    } else {
        let len = robot.link_length_m(link);
        let (pos, size) = (
            nums(&[len / 2.0, 0.0, 0.0]),
            nums(&[len / 2.0, r.link_width_m / 2.0, r.link_width_m / 2.0]),
        );
        geom(
            w,
            "visual",
            &[
                ("type", "box"),
                ("pos", &pos),
                ("size", &size),
                ("material", "leg"),
            ],
        );
        let leg = LEG_NAMES[(link - 1) / JOINTS_PER_LEG];
        let shank = (link - 1) % JOINTS_PER_LEG == 2;
        if let Some((centre, radius)) = robot.contact_sphere(link) {
            let name = format!("leg_{leg}_{}", if shank { "foot" } else { "knee" });
            let (pos, size) = (nums(centre.as_slice()), num(radius));
            let shape = [
                ("type", "sphere"),
                ("pos", pos.as_str()),
                ("size", size.as_str()),
                ("material", if shank { "foot" } else { "leg" }),
            ];
            geom(
                w,
                "collision",
                &[&[("name", name.as_str())][..], &shape].concat(),
            );
            geom(w, "visual", &shape);
        }
        if shank {
            let pos = nums(&[r.shank_length_m, 0.0, 0.0]);
            leaf(
                w,
                "site",
                &[("name", &format!("leg_{leg}_foot")), ("pos", &pos)],
            );
        } else if link < NUM_LINKS - 1 {
            write_body(w, robot, link + 1);
        }
    }
    w.end_element();
}

/// `scene.xml`: the robot on a floor, with light and a tracking camera (mujoco_menagerie's
/// layout: the scene includes the model).
pub fn mjcf_scene() -> String {
    let mut w = xml();
    w.write_comment(GENERATED);
    open(
        &mut w,
        "mujoco",
        &[("model", &format!("{MODEL_NAME} scene"))],
    );
    leaf(&mut w, "include", &[("file", &format!("{MODEL_NAME}.xml"))]);
    leaf(
        &mut w,
        "statistic",
        &[("center", "0 0 0.2"), ("extent", "0.8")],
    );
    open(&mut w, "visual", &[]);
    leaf(
        &mut w,
        "headlight",
        &[
            ("diffuse", "0.6 0.6 0.6"),
            ("ambient", "0.3 0.3 0.3"),
            ("specular", "0 0 0"),
        ],
    );
    leaf(
        &mut w,
        "global",
        &[
            ("azimuth", "120"),
            ("elevation", "-20"),
            ("offwidth", "1280"),
            ("offheight", "960"),
        ],
    );
    w.end_element();
    open(&mut w, "asset", &[]);
    leaf(
        &mut w,
        "texture",
        &[
            ("type", "2d"),
            ("name", "groundplane"),
            ("builtin", "checker"),
            ("mark", "edge"),
            ("rgb1", "0.2 0.3 0.4"),
            ("rgb2", "0.1 0.2 0.3"),
            ("markrgb", "0.8 0.8 0.8"),
            ("width", "300"),
            ("height", "300"),
        ],
    );
    leaf(
        &mut w,
        "material",
        &[
            ("name", "groundplane"),
            ("texture", "groundplane"),
            ("texuniform", "true"),
            ("texrepeat", "5 5"),
            ("reflectance", "0"),
        ],
    );
    w.end_element();
    open(&mut w, "worldbody", &[]);
    leaf(
        &mut w,
        "light",
        &[("pos", "0 0 3"), ("dir", "0 0 -1"), ("directional", "true")],
    );
    leaf(
        &mut w,
        "geom",
        &[
            ("name", "floor"),
            ("size", "0 0 0.05"),
            ("type", "plane"),
            ("material", "groundplane"),
            ("contype", "1"),
            ("conaffinity", "1"),
        ],
    );
    leaf(
        &mut w,
        "camera",
        &[
            ("name", "track"),
            ("mode", "trackcom"),
            ("pos", "1.0 -1.0 0.7"),
            ("xyaxes", "0.7071 0.7071 0 -0.3 0.3 0.9"),
        ],
    );
    w.end_element();
    w.end_document()
}

fn readme(cfg: &EnvConfig, format: ModelFormat, files: &[&str]) -> String {
    let act = MjcfActuator::of(&cfg.motor);
    let mut s = String::new();
    let _ = writeln!(s, "# The tripod as {}\n", format.name().to_uppercase());
    let _ = writeln!(
        s,
        "Generated by tripod-gym {} with `tripod export-model --format {}` (or `python -m \
         tripod_gym export-model`) from the env config in `env-config.toml`; regenerate rather \
         than edit. Files: {}.\n",
        env!("CARGO_PKG_VERSION"),
        format.name(),
        files
            .iter()
            .map(|f| format!("`{f}`"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "- The same kinematic tree, masses, centres of mass and inertias the reduced backend \
         simulates (total mass {} kg). Link frames sit at each link's proximal joint with x \
         along the link; the platform frame at the platform's centre, z up. SI units, radians.",
        num(cfg.robot.total_mass_kg())
    );
    let _ = writeln!(
        s,
        "- Joint armature (the rotor's reflected inertia N^2 J) {} kg m^2 on every joint: in \
         MJCF as `armature`; URDF cannot carry it (Pinocchio: set `model.armature`).",
        num(cfg.motor.reflected_inertia_kg_m2())
    );
    let _ = writeln!(
        s,
        "- Contact shapes are what the reduced backend collides: a sphere at each foot (radius \
         {} m) and knee, and the platform cylinder. URDF has no capsules; the leg links' \
         visuals are boxes.",
        num(cfg.robot.foot_radius_m)
    );
    let _ = writeln!(
        s,
        "- Actuators (MJCF, `{}` mode): the motor model linearised about zero speed, kp {} N m/rad, \
         kv {} N m s/rad (servo derivative gain plus back-EMF), force range +-{} N m, joint \
         damping {} N m s/rad and friction loss {} N m. The voltage clamp's speed-dependent \
         limit and the current limit are not modelled beyond the force range; MuJoCo's \
         contacts are soft where the reduced backend's are exact.",
        match cfg.motor.mode {
            ControlMode::Position => "position",
            ControlMode::Voltage => "voltage",
            ControlMode::Torque => "torque",
        },
        num(act.kp_nm_per_rad),
        num(act.kv_nm_s_per_rad),
        num(act.force_limit_nm),
        num(act.damping_nm_s_per_rad),
        num(act.frictionloss_nm)
    );
    if format == ModelFormat::Mjcf {
        let _ = writeln!(
            s,
            "- `scene.xml` puts the robot on a floor; its `home` keyframe stands in the nominal \
             pose. View it with `python -m mujoco.viewer --mjcf=scene.xml`."
        );
    }
    s
}

/// The files of `format` for `cfg` (validated first): the model, `scene.xml` for MJCF, a
/// README and the env config they came from.
pub fn model_files(cfg: &EnvConfig, format: ModelFormat) -> Result<Vec<ModelFile>> {
    cfg.validate()?;
    let model = |name: String, text: String| ModelFile { name, text };
    let mut files = match format {
        ModelFormat::Urdf => vec![model(format!("{MODEL_NAME}.urdf"), urdf(cfg))],
        ModelFormat::Mjcf => vec![
            model(format!("{MODEL_NAME}.xml"), mjcf(cfg)),
            model("scene.xml".into(), mjcf_scene()),
        ],
    };
    let names: Vec<&str> = files.iter().map(|f| f.name.as_str()).collect();
    let readme = readme(cfg, format, &names);
    files.push(model("README.md".into(), readme));
    files.push(model("env-config.toml".into(), cfg.to_toml_string()));
    Ok(files)
}

/// Writes [`model_files`] into `dir` (created if missing); returns their paths.
pub fn write_model(cfg: &EnvConfig, format: ModelFormat, dir: &Path) -> Result<Vec<PathBuf>> {
    let files = model_files(cfg, format)?;
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    files
        .into_iter()
        .map(|f| {
            let path = dir.join(&f.name);
            std::fs::write(&path, f.text).map_err(|source| Error::Io {
                path: path.clone(),
                source,
            })?;
            Ok(path)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        for x in [0.1, 1.0 / 3.0, 1.5e-7 * 272.5 * 272.5, -2.0_f64.sqrt(), 6.3] {
            assert_eq!(num(x).parse::<f64>().unwrap(), x);
        }
        assert_eq!(num(-0.0), "0");
    }

    #[test]
    fn position_actuator_is_the_motor_linearised() {
        let m = MotorConfig::default();
        let a = MjcfActuator::of(&m);
        // k = 0.8 * 272.5 * 0.011 / 2.88 = 0.83264 N m / V.
        let k = 0.8 * 272.5 * 0.011 / 2.88;
        assert!((a.kp_nm_per_rad - 150.0 * k).abs() < 1e-9);
        assert!((a.kv_nm_s_per_rad - k * (1.0 + 0.011 * 272.5)).abs() < 1e-9);
        assert!((a.force_limit_nm - m.stall_torque_nm()).abs() < 1e-12);
    }

    #[test]
    fn files_name_every_joint_and_link() {
        let cfg = EnvConfig::default();
        for format in ModelFormat::ALL {
            let files = model_files(&cfg, format).unwrap();
            let model = &files[0].text;
            for name in JOINT_NAMES.iter().chain(LINK_NAMES.iter()) {
                assert!(
                    model.contains(&format!("name=\"{name}\"")),
                    "{format:?} lacks {name}"
                );
            }
            assert!(files.iter().any(|f| f.name == "README.md"));
        }
        assert_eq!(ModelFormat::from_name("mjcf").unwrap(), ModelFormat::Mjcf);
        assert!(ModelFormat::from_name("sdf")
            .unwrap_err()
            .to_string()
            .contains("urdf, mjcf"));
    }

    #[test]
    fn a_bad_config_is_refused() {
        let mut cfg = EnvConfig::default();
        cfg.robot.thigh.mass_kg = -1.0;
        assert!(model_files(&cfg, ModelFormat::Urdf).is_err());
    }
}
