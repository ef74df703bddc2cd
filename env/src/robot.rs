//! The tripod's geometry, mass distribution and leg kinematics.
//!
//! Frames (all right-handed, SI units, angles in radians):
//! - **world**: z up, x forward, origin on the ground plane.
//! - **base**: the platform frame, origin at the platform's geometric centre, z along the
//!   platform's normal. Leg `i` is mounted on the rim at angle `leg_mount_angles_rad[i]`.
//! - **mount i**: base rotated by the mount angle about z and moved to the rim; x points
//!   radially outward. This is the frame of the thesis's eq. 3.4.
//! - **link frames**: each leg link's frame sits at its proximal joint with x along the link.
//!
//! Joint conventions follow eq. 3.4 exactly, so the thesis's formulas apply unchanged:
//! `theta1` (hip yaw) turns about the mount's z, `theta2` (hip pitch) about the hip link's y
//! with positive values pointing the thigh *down*, `theta3` (knee) about the thigh's y, also
//! positive downward. The foot (centre of the foot sphere) in the mount frame is
//!
//! ```text
//! T = [ (d1 + d2 cos θ2 + d3 cos(θ2+θ3)) cos θ1,
//!       (d1 + d2 cos θ2 + d3 cos(θ2+θ3)) sin θ1,
//!      -(d2 sin θ2 + d3 sin(θ2+θ3)) ]
//! ```

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::validate;

/// Number of legs.
pub const NUM_LEGS: usize = 3;
/// Actuated joints per leg (hip yaw, hip pitch, knee).
pub const JOINTS_PER_LEG: usize = 3;
/// Actuated joints in total; also the action dimension.
pub const NUM_JOINTS: usize = NUM_LEGS * JOINTS_PER_LEG;
/// Rigid links: the platform plus three per leg.
pub const NUM_LINKS: usize = 1 + NUM_LEGS * JOINTS_PER_LEG;
/// Leg names, in mount order (0, 120, 240 degrees by default).
pub const LEG_NAMES: [&str; NUM_LEGS] = ["a", "b", "c"];
/// Joint names in action/observation order: leg-major, then hip yaw, hip pitch, knee.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "leg_a_hip_yaw",
    "leg_a_hip_pitch",
    "leg_a_knee",
    "leg_b_hip_yaw",
    "leg_b_hip_pitch",
    "leg_b_knee",
    "leg_c_hip_yaw",
    "leg_c_hip_pitch",
    "leg_c_knee",
];
/// Link names in [`RobotModel::link_poses_in_base`] order.
pub const LINK_NAMES: [&str; NUM_LINKS] = [
    "platform",
    "leg_a_hip",
    "leg_a_thigh",
    "leg_a_shank",
    "leg_b_hip",
    "leg_b_thigh",
    "leg_b_shank",
    "leg_c_hip",
    "leg_c_thigh",
    "leg_c_shank",
];

/// Mass, centre of mass and inertia of one rigid link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkInertial {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass in the link's own frame, m.
    pub com_in_link_m: [f64; 3],
    /// Principal moments of inertia about the centre of mass, along the link frame's axes,
    /// kg m^2.
    pub inertia_diag_kg_m2: [f64; 3],
}

impl LinkInertial {
    /// A uniform box of `length` along x and square section `width`, its centre at mid-length.
    pub fn box_link(mass_kg: f64, length_m: f64, width_m: f64) -> Self {
        let ixx = mass_kg * (2.0 * width_m * width_m) / 12.0;
        let iyy = mass_kg * (length_m * length_m + width_m * width_m) / 12.0;
        Self {
            mass_kg,
            com_in_link_m: [length_m / 2.0, 0.0, 0.0],
            inertia_diag_kg_m2: [ixx, iyy, iyy],
        }
    }

    /// A solid disc (cylinder about z) centred on the frame origin.
    pub fn disc(mass_kg: f64, radius_m: f64, thickness_m: f64) -> Self {
        let ixx = mass_kg * (3.0 * radius_m * radius_m + thickness_m * thickness_m) / 12.0;
        let izz = mass_kg * radius_m * radius_m / 2.0;
        Self {
            mass_kg,
            com_in_link_m: [0.0; 3],
            inertia_diag_kg_m2: [ixx, ixx, izz],
        }
    }

    /// A point-like mass at `com_in_link_m` (a tiny sphere's inertia keeps solvers well posed).
    pub fn point(mass_kg: f64, com_in_link_m: [f64; 3]) -> Self {
        let r = 0.005_f64;
        let i = 0.4 * mass_kg * r * r;
        Self {
            mass_kg,
            com_in_link_m,
            inertia_diag_kg_m2: [i; 3],
        }
    }

    /// The same shape scaled in mass (inertia scales with it).
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            mass_kg: self.mass_kg * factor,
            com_in_link_m: self.com_in_link_m,
            inertia_diag_kg_m2: self.inertia_diag_kg_m2.map(|i| i * factor),
        }
    }

    fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(prefix, "mass_kg", self.mass_kg)?;
        for (k, c) in self.com_in_link_m.iter().enumerate() {
            validate::finite(prefix, &format!("com_in_link_m[{k}]"), *c)?;
        }
        for (k, i) in self.inertia_diag_kg_m2.iter().enumerate() {
            validate::positive(prefix, &format!("inertia_diag_kg_m2[{k}]"), *i)?;
        }
        let [a, b, c] = self.inertia_diag_kg_m2;
        // Principal moments of a real body satisfy the triangle inequality.
        let slack = 1e-12 * (a + b + c);
        if a + b + slack < c || a + c + slack < b || b + c + slack < a {
            return Err(Error::invalid(
                validate::path(prefix, "inertia_diag_kg_m2"),
                format!("[{a}, {b}, {c}]"),
                "principal moments must satisfy the triangle inequality (each <= sum of the others)",
            ));
        }
        Ok(())
    }
}

/// Joint ranges, rad. The xacro declares the joints 'continuous'; these limits are ours:
/// - hip yaw +-pi/4: neighbouring legs (120 deg apart) then stay at least 30 deg apart;
/// - hip pitch [-pi/2, pi/2]: thigh between straight up and straight down;
/// - knee [-pi/6, 5pi/6]: slight hyper-extension to a tightly folded shank, as the
///   prototype's knee bracket allows.
///
/// A limit with `low == high` locks the joint (used by the rigid-body validation tests).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointLimits {
    /// Hip yaw (theta1) range, rad (default: [-pi/4, pi/4]).
    pub hip_yaw_rad: [f64; 2],
    /// Hip pitch (theta2) range, rad, positive down (default: [-pi/2, pi/2]).
    pub hip_pitch_rad: [f64; 2],
    /// Knee (theta3) range, rad, positive down (default: [-pi/6, 5pi/6]).
    pub knee_rad: [f64; 2],
}

impl Default for JointLimits {
    fn default() -> Self {
        use std::f64::consts::PI;
        Self {
            hip_yaw_rad: [-PI / 4.0, PI / 4.0],
            hip_pitch_rad: [-PI / 2.0, PI / 2.0],
            knee_rad: [-PI / 6.0, 5.0 * PI / 6.0],
        }
    }
}

impl JointLimits {
    /// Limits of joint `j` within a leg (0 yaw, 1 pitch, 2 knee).
    pub fn of_joint(&self, j: usize) -> [f64; 2] {
        match j {
            0 => self.hip_yaw_rad,
            1 => self.hip_pitch_rad,
            _ => self.knee_rad,
        }
    }

    /// Locks every joint at `pose` (low = high), making the robot one rigid body.
    pub fn locked_at(pose: [f64; 3]) -> Self {
        Self {
            hip_yaw_rad: [pose[0]; 2],
            hip_pitch_rad: [pose[1]; 2],
            knee_rad: [pose[2]; 2],
        }
    }
}

/// Semi-simple preset: mass of the hip and of the shank, as a fraction of the leg's.
///
/// The thesis's model has them massless. rapier's impulse joints cannot carry the stance load
/// through links much lighter than the ~20 N they transmit warrants: at 1 g per link the
/// joints drifted apart by centimetres under load (at any iteration count), at 20 g by 7 mm,
/// at 50 g they held. So the preset keeps 5% of the leg in each of them (90% at the knee).
pub const SEMI_SIMPLE_MINOR_LINK_FRACTION: f64 = 0.05;

/// Simple preset: factor on every leg link's prototype mass (legs then weigh 10% of before,
/// 5% of the robot; see [`SEMI_SIMPLE_MINOR_LINK_FRACTION`] for why not less).
pub const SIMPLE_LEG_MASS_FACTOR: f64 = 0.1;

/// The thesis's model hierarchy, as mass distributions of the same geometry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MassPreset {
    /// Every link's mass and inertia as in the prototype's xacro (6.3 kg in all).
    Full,
    /// Each leg's mass lumped into a point mass at its knee (the thesis's semi-simple model),
    /// up to [`SEMI_SIMPLE_MINOR_LINK_FRACTION`] left in hip and shank. Total mass unchanged.
    SemiSimple,
    /// Legs much lighter than the platform: every leg link at [`SIMPLE_LEG_MASS_FACTOR`] of
    /// its prototype mass, the platform carrying the rest of the 6.3 kg (the thesis's simple
    /// model).
    Simple,
}

/// The physical robot: geometry, masses, joint limits, nominal pose.
///
/// `Default` is the physical prototype of `robot-parameters.md` (the xacro), mass preset
/// [`MassPreset::Full`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Platform radius; hips are mounted on its rim, m (default: 0.12).
    pub platform_radius_m: f64,
    /// Platform thickness, m (default: 0.02).
    pub platform_thickness_m: f64,
    /// Hip link length d1, m (default: 0.04).
    pub hip_length_m: f64,
    /// Thigh length d2, m (default: 0.20).
    pub thigh_length_m: f64,
    /// Shank length d3, from knee to foot centre, m (default: 0.20).
    pub shank_length_m: f64,
    /// Square section of the leg links (collision shapes), m (default: 0.02).
    pub link_width_m: f64,
    /// Radius of the passive spherical foot, centred on the shank tip, m (default: 0.01).
    pub foot_radius_m: f64,
    /// Mount angle of each leg on the platform rim about base z, rad
    /// (default: [0, 2pi/3, 4pi/3]).
    pub leg_mount_angles_rad: [f64; 3],
    /// Platform inertial (default: solid disc of 3.0 kg).
    pub platform: LinkInertial,
    /// Hip link inertial, in the hip frame (default: box of 0.1 kg).
    pub hip: LinkInertial,
    /// Thigh inertial, in the thigh frame (default: box of 0.5 kg).
    pub thigh: LinkInertial,
    /// Shank inertial, in the shank frame (default: box of 0.5 kg).
    pub shank: LinkInertial,
    /// Joint ranges (default: see [`JointLimits`]).
    pub joint_limits: JointLimits,
    /// Nominal joint angles (theta1, theta2, theta3) of every leg: the standing pose and the
    /// centre of position actions, rad (default: [0, pi/6, pi/3], the thesis's pose: thigh 30
    /// deg down, shank vertical).
    pub nominal_pose_rad: [f64; 3],
    /// Whether links of different legs collide with each other (default: false).
    pub self_collision: bool,
}

impl Default for RobotConfig {
    fn default() -> Self {
        use std::f64::consts::PI;
        let w = 0.02;
        Self {
            platform_radius_m: 0.12,
            platform_thickness_m: 0.02,
            hip_length_m: 0.04,
            thigh_length_m: 0.20,
            shank_length_m: 0.20,
            link_width_m: w,
            foot_radius_m: 0.01,
            leg_mount_angles_rad: [0.0, 2.0 * PI / 3.0, 4.0 * PI / 3.0],
            platform: LinkInertial::disc(3.0, 0.12, 0.02),
            hip: LinkInertial::box_link(0.1, 0.04, w),
            thigh: LinkInertial::box_link(0.5, 0.20, w),
            shank: LinkInertial::box_link(0.5, 0.20, w),
            joint_limits: JointLimits::default(),
            nominal_pose_rad: [0.0, PI / 6.0, PI / 3.0],
            self_collision: false,
        }
    }
}

impl RobotConfig {
    /// The prototype's geometry with the given mass distribution (total mass kept at 6.3 kg).
    pub fn with_mass_preset(preset: MassPreset) -> Self {
        let mut cfg = Self::default();
        cfg.apply_mass_preset(preset);
        cfg
    }

    /// Replaces the inertials by the preset's, keeping geometry and the current total mass.
    pub fn apply_mass_preset(&mut self, preset: MassPreset) {
        let total = self.total_mass_kg();
        let w = self.link_width_m;
        let proto = Self::default();
        match preset {
            MassPreset::Full => {
                let scale = total / proto.total_mass_kg();
                self.platform = LinkInertial::disc(
                    3.0 * scale,
                    self.platform_radius_m,
                    self.platform_thickness_m,
                );
                self.hip = LinkInertial::box_link(0.1 * scale, self.hip_length_m, w);
                self.thigh = LinkInertial::box_link(0.5 * scale, self.thigh_length_m, w);
                self.shank = LinkInertial::box_link(0.5 * scale, self.shank_length_m, w);
            }
            MassPreset::SemiSimple => {
                let leg = proto.leg_mass_kg() * total / proto.total_mass_kg();
                let minor = SEMI_SIMPLE_MINOR_LINK_FRACTION * leg;
                self.hip = LinkInertial::point(minor, [self.hip_length_m / 2.0, 0.0, 0.0]);
                self.shank = LinkInertial::point(minor, [self.shank_length_m / 2.0, 0.0, 0.0]);
                self.thigh =
                    LinkInertial::point(leg - 2.0 * minor, [self.thigh_length_m, 0.0, 0.0]);
                let platform = total - NUM_LEGS as f64 * leg;
                self.platform =
                    LinkInertial::disc(platform, self.platform_radius_m, self.platform_thickness_m);
            }
            MassPreset::Simple => {
                let f = SIMPLE_LEG_MASS_FACTOR;
                self.hip = LinkInertial::box_link(0.1 * f, self.hip_length_m, w);
                self.thigh = LinkInertial::box_link(0.5 * f, self.thigh_length_m, w);
                self.shank = LinkInertial::box_link(0.5 * f, self.shank_length_m, w);
                let platform = total - NUM_LEGS as f64 * self.leg_mass_kg();
                self.platform =
                    LinkInertial::disc(platform, self.platform_radius_m, self.platform_thickness_m);
            }
        }
    }

    /// Moves mass between platform and legs, keeping the total mass and each body's shape:
    /// afterwards the legs together carry `leg_fraction` of the total. This is the knob of the
    /// thesis's central question (how the mass distribution changes what the robot can do).
    pub fn set_leg_mass_fraction(&mut self, leg_fraction: f64) -> Result<()> {
        validate::in_range("", "leg_fraction", leg_fraction, 1e-4, 0.95)?;
        let total = self.total_mass_kg();
        let leg_scale = leg_fraction * total / (NUM_LEGS as f64 * self.leg_mass_kg());
        let platform_scale = (1.0 - leg_fraction) * total / self.platform.mass_kg;
        self.hip = self.hip.scaled(leg_scale);
        self.thigh = self.thigh.scaled(leg_scale);
        self.shank = self.shank.scaled(leg_scale);
        self.platform = self.platform.scaled(platform_scale);
        Ok(())
    }

    /// Mass of one leg (hip + thigh + shank), kg.
    pub fn leg_mass_kg(&self) -> f64 {
        self.hip.mass_kg + self.thigh.mass_kg + self.shank.mass_kg
    }

    /// Mass of the whole robot, kg.
    pub fn total_mass_kg(&self) -> f64 {
        self.platform.mass_kg + NUM_LEGS as f64 * self.leg_mass_kg()
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(prefix, "platform_radius_m", self.platform_radius_m)?;
        validate::positive(prefix, "platform_thickness_m", self.platform_thickness_m)?;
        validate::positive(prefix, "hip_length_m", self.hip_length_m)?;
        validate::positive(prefix, "thigh_length_m", self.thigh_length_m)?;
        validate::positive(prefix, "shank_length_m", self.shank_length_m)?;
        validate::positive(prefix, "link_width_m", self.link_width_m)?;
        validate::positive(prefix, "foot_radius_m", self.foot_radius_m)?;
        for (i, a) in self.leg_mount_angles_rad.iter().enumerate() {
            validate::finite(prefix, &format!("leg_mount_angles_rad[{i}]"), *a)?;
        }
        self.platform
            .validate(&validate::path(prefix, "platform"))?;
        self.hip.validate(&validate::path(prefix, "hip"))?;
        self.thigh.validate(&validate::path(prefix, "thigh"))?;
        self.shank.validate(&validate::path(prefix, "shank"))?;
        let lim = validate::path(prefix, "joint_limits");
        use std::f64::consts::PI;
        validate::interval(&lim, "hip_yaw_rad", self.joint_limits.hip_yaw_rad, -PI, PI)?;
        validate::interval(
            &lim,
            "hip_pitch_rad",
            self.joint_limits.hip_pitch_rad,
            -PI,
            PI,
        )?;
        validate::interval(&lim, "knee_rad", self.joint_limits.knee_rad, -PI, PI)?;
        for j in 0..JOINTS_PER_LEG {
            let [lo, hi] = self.joint_limits.of_joint(j);
            let q = self.nominal_pose_rad[j];
            if !(q >= lo && q <= hi) {
                return Err(Error::invalid(
                    validate::path(prefix, &format!("nominal_pose_rad[{j}]")),
                    q,
                    format!("must lie inside the joint limits [{lo}, {hi}]"),
                ));
            }
        }
        let model = RobotModel::new(self);
        let lowest = (0..NUM_LEGS)
            .map(|leg| model.foot_pos_in_base(leg, self.nominal_pose_rad).z)
            .fold(f64::INFINITY, f64::min);
        if lowest >= -self.platform_thickness_m / 2.0 {
            return Err(Error::invalid(
                validate::path(prefix, "nominal_pose_rad"),
                format!("{:?}", self.nominal_pose_rad),
                "the nominal pose must put the feet below the platform",
            ));
        }
        Ok(())
    }
}

/// Rotation about the base z axis.
fn rot_z(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

/// Rotation about the y axis; positive angles turn +x towards -z (the thesis's "down").
fn rot_y(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
}

/// Kinematic and inertial model derived from a [`RobotConfig`]: the single source of link
/// frames, joint axes and mass properties for every physics backend and for the analysis.
#[derive(Clone, Debug)]
pub struct RobotModel {
    cfg: RobotConfig,
    mount_in_base: [Isometry3<f64>; NUM_LEGS],
}

impl RobotModel {
    /// Builds the model (the config should have been validated).
    pub fn new(cfg: &RobotConfig) -> Self {
        let mount_in_base = std::array::from_fn(|leg| {
            let a = cfg.leg_mount_angles_rad[leg];
            let r = cfg.platform_radius_m;
            Isometry3::from_parts(Translation3::new(r * a.cos(), r * a.sin(), 0.0), rot_z(a))
        });
        Self {
            cfg: cfg.clone(),
            mount_in_base,
        }
    }

    /// The configuration this model was built from.
    pub fn config(&self) -> &RobotConfig {
        &self.cfg
    }

    /// Pose of leg `leg`'s mount frame (x radial, z = base z) in the base frame.
    pub fn mount_in_base(&self, leg: usize) -> Isometry3<f64> {
        self.mount_in_base[leg]
    }

    /// Frames of (hip, thigh, shank) of one leg in its mount frame, each at its proximal joint.
    pub fn leg_link_poses_in_mount(&self, q: [f64; 3]) -> [Isometry3<f64>; 3] {
        let hip = Isometry3::from_parts(Translation3::identity(), rot_z(q[0]));
        let thigh = hip
            * Isometry3::from_parts(
                Translation3::new(self.cfg.hip_length_m, 0.0, 0.0),
                rot_y(q[1]),
            );
        let shank = thigh
            * Isometry3::from_parts(
                Translation3::new(self.cfg.thigh_length_m, 0.0, 0.0),
                rot_y(q[2]),
            );
        [hip, thigh, shank]
    }

    /// Eq. 3.4: the foot centre in the leg's mount frame.
    pub fn foot_pos_in_mount(&self, q: [f64; 3]) -> Vector3<f64> {
        let (d1, d2, d3) = (
            self.cfg.hip_length_m,
            self.cfg.thigh_length_m,
            self.cfg.shank_length_m,
        );
        let reach = d1 + d2 * q[1].cos() + d3 * (q[1] + q[2]).cos();
        Vector3::new(
            reach * q[0].cos(),
            reach * q[0].sin(),
            -(d2 * q[1].sin() + d3 * (q[1] + q[2]).sin()),
        )
    }

    /// The foot centre in the base frame.
    pub fn foot_pos_in_base(&self, leg: usize, q: [f64; 3]) -> Vector3<f64> {
        (self.mount_in_base[leg] * Point3::from(self.foot_pos_in_mount(q))).coords
    }

    /// All ten link frames in the base frame (order of [`LINK_NAMES`]), for joint angles `q`
    /// in [`JOINT_NAMES`] order.
    pub fn link_poses_in_base(&self, q: &[f64; NUM_JOINTS]) -> [Isometry3<f64>; NUM_LINKS] {
        let mut out = [Isometry3::identity(); NUM_LINKS];
        for leg in 0..NUM_LEGS {
            let ql = [q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]];
            let poses = self.leg_link_poses_in_mount(ql);
            for (k, p) in poses.iter().enumerate() {
                out[1 + 3 * leg + k] = self.mount_in_base[leg] * p;
            }
        }
        out
    }

    /// Inertial of link `link` (order of [`LINK_NAMES`]).
    pub fn link_inertial(&self, link: usize) -> &LinkInertial {
        match link {
            0 => &self.cfg.platform,
            l => match (l - 1) % 3 {
                0 => &self.cfg.hip,
                1 => &self.cfg.thigh,
                _ => &self.cfg.shank,
            },
        }
    }

    /// Joint axis of joint `j` (0 yaw, 1 pitch, 2 knee) in its child link's frame.
    pub fn joint_axis_in_child(j: usize) -> Vector3<f64> {
        if j == 0 {
            Vector3::z()
        } else {
            Vector3::y()
        }
    }

    /// Whole-robot centre of mass in the base frame for joint angles `q`.
    pub fn com_in_base(&self, q: &[f64; NUM_JOINTS]) -> Vector3<f64> {
        let poses = self.link_poses_in_base(q);
        let mut m = 0.0;
        let mut acc = Vector3::zeros();
        for (link, pose) in poses.iter().enumerate() {
            let li = self.link_inertial(link);
            acc += li.mass_kg * (pose * Point3::from(Vector3::from(li.com_in_link_m))).coords;
            m += li.mass_kg;
        }
        acc / m
    }

    /// Whole-robot inertia tensor about a point `p_in_base`, in base axes, kg m^2
    /// (parallel-axis theorem over all links), with `extra_inertia[link]` added to each
    /// link's diagonal (reflected rotor inertia, see the motor model).
    pub fn inertia_about_point_in_base(
        &self,
        q: &[f64; NUM_JOINTS],
        p_in_base: &Vector3<f64>,
        extra_inertia: &[[f64; 3]; NUM_LINKS],
    ) -> Matrix3<f64> {
        let poses = self.link_poses_in_base(q);
        let mut total = Matrix3::zeros();
        for (link, pose) in poses.iter().enumerate() {
            let li = self.link_inertial(link);
            let diag = Vector3::from(li.inertia_diag_kg_m2) + Vector3::from(extra_inertia[link]);
            let r = pose.rotation.to_rotation_matrix();
            let i_com = r.matrix() * Matrix3::from_diagonal(&diag) * r.matrix().transpose();
            let c = (pose * Point3::from(Vector3::from(li.com_in_link_m))).coords - p_in_base;
            let parallel = li.mass_kg * (Matrix3::identity() * c.dot(&c) - c * c.transpose());
            total += i_com + parallel;
        }
        total
    }

    /// Height of the base origin above the ground when standing in `pose` on all feet with a
    /// level platform, m.
    pub fn standing_base_height(&self, pose: [f64; 3]) -> f64 {
        let lowest = (0..NUM_LEGS)
            .map(|leg| self.foot_pos_in_base(leg, pose).z)
            .fold(f64::INFINITY, f64::min);
        -lowest + self.cfg.foot_radius_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prototype_mass_is_6_3_kg() {
        let cfg = RobotConfig::default();
        assert!((cfg.total_mass_kg() - 6.3).abs() < 1e-12);
        for p in [MassPreset::Full, MassPreset::SemiSimple, MassPreset::Simple] {
            let c = RobotConfig::with_mass_preset(p);
            assert!((c.total_mass_kg() - 6.3).abs() < 1e-9, "{p:?}");
            c.validate("robot").unwrap();
        }
        let simple = RobotConfig::with_mass_preset(MassPreset::Simple);
        // Legs together carry about 5% of the robot (0.33 of 6.3 kg).
        assert!(3.0 * simple.leg_mass_kg() < 0.06 * simple.total_mass_kg());
    }

    #[test]
    fn link_chain_reproduces_eq_3_4() {
        // The chained link frames and the closed form of eq. 3.4 are two independent routes.
        let model = RobotModel::new(&RobotConfig::default());
        for q in [[0.0, 0.0, 0.0], [0.3, 0.5, 1.0], [-0.7, -0.2, 2.0]] {
            let [_, _, shank] = model.leg_link_poses_in_mount(q);
            let tip = shank * Point3::new(model.config().shank_length_m, 0.0, 0.0);
            assert!((tip.coords - model.foot_pos_in_mount(q)).norm() < 1e-12);
        }
        // Hand check: nominal pose, thigh 30 deg down (0.2 cos30 = 0.1732 out, 0.1 down), shank
        // vertical (0.2 down): foot at x = 0.04 + 0.1732, z = -0.3.
        let p =
            model.foot_pos_in_mount([0.0, std::f64::consts::PI / 6.0, std::f64::consts::PI / 3.0]);
        assert!((p.x - (0.04 + 0.2 * 3f64.sqrt() / 2.0)).abs() < 1e-12);
        assert!((p.z + 0.3).abs() < 1e-12);
        assert!(
            (model.standing_base_height([
                0.0,
                std::f64::consts::PI / 6.0,
                std::f64::consts::PI / 3.0
            ]) - 0.31)
                .abs()
                < 1e-12
        );
    }

    #[test]
    fn leg_mass_fraction_keeps_total() {
        let mut cfg = RobotConfig::default();
        cfg.set_leg_mass_fraction(0.1).unwrap();
        assert!((cfg.total_mass_kg() - 6.3).abs() < 1e-9);
        assert!((3.0 * cfg.leg_mass_kg() / 6.3 - 0.1).abs() < 1e-12);
        assert!(cfg.set_leg_mass_fraction(1.5).is_err());
    }

    #[test]
    fn bad_values_name_the_field() {
        let mut cfg = RobotConfig::default();
        cfg.thigh.mass_kg = -1.0;
        let err = cfg.validate("robot").unwrap_err().to_string();
        assert!(err.contains("robot.thigh.mass_kg"), "{err}");
        let mut cfg = RobotConfig::default();
        cfg.nominal_pose_rad[2] = 3.0;
        assert!(cfg
            .validate("robot")
            .unwrap_err()
            .to_string()
            .contains("nominal_pose_rad[2]"));
    }
}
