//! The narrow interface between the environment and a physics engine.
//!
//! A backend is built from [`PhysicsParams`] and an [`InitialState`], takes joint torques
//! each physics step, and reports a [`RobotState`]. Tasks, rewards, sensors, the motor model
//! and the vectorised env only ever see this interface: [`reduced`] (the default) and
//! [`rapier`] plug in without touching them.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::robot::{RobotModel, NUM_JOINTS, NUM_LEGS, NUM_LINKS};

pub mod config;
pub mod rapier;
pub mod reduced;

pub use config::{Backend, ContactConfig, RapierConfig, SimConfig};

/// Everything a backend needs to build a world.
#[derive(Clone, Debug)]
pub struct PhysicsParams {
    /// Geometry and mass distribution.
    pub model: RobotModel,
    /// Friction, restitution, which legs collide.
    pub contact: ContactConfig,
    /// Step size, solver iterations, gravity.
    pub sim: SimConfig,
    /// Reflected rotor inertia added about each joint axis, kg m^2.
    pub joint_armature_kg_m2: f64,
}

impl PhysicsParams {
    /// Principal inertia of link `link` as the configured backend simulates it, kg m^2: the
    /// config's, each moment raised to at least `sim.min_link_inertia_kg_m2` (see
    /// [`SimConfig::min_link_inertia_kg_m2`]); on rapier plus the reflected rotor inertia
    /// about the link's proximal joint axis (the reduced backend carries it as joint armature
    /// instead). Analytic models that are compared with the simulation use this too.
    pub fn simulated_inertia_diag_kg_m2(&self, link: usize) -> [f64; 3] {
        let mut inertia = self.model.link_inertial(link).inertia_diag_kg_m2;
        if link > 0 && self.sim.backend == Backend::Rapier {
            let axis = RobotModel::joint_axis_in_child((link - 1) % crate::robot::JOINTS_PER_LEG);
            for (k, i) in inertia.iter_mut().enumerate() {
                *i += self.joint_armature_kg_m2 * axis[k].abs();
            }
        }
        inertia.map(|i| i.max(self.sim.min_link_inertia_kg_m2))
    }
}

/// Where the robot starts.
#[derive(Clone, Debug, PartialEq)]
pub struct InitialState {
    /// Pose of the platform frame in the world.
    pub world_from_base: Isometry3<f64>,
    /// Joint angles, rad.
    pub joint_pos_rad: [f64; NUM_JOINTS],
    /// Linear velocity given to every link, m/s.
    pub linvel_in_world_m_per_s: Vector3<f64>,
}

impl InitialState {
    /// At rest with joint angles `joint_pos_rad` and the platform turned by
    /// `world_from_base_rotation`, above the origin with its lowest foot touching the floor
    /// (feet of radius `foot_radius_m`).
    pub fn standing(
        model: &RobotModel,
        joint_pos_rad: [f64; NUM_JOINTS],
        world_from_base_rotation: UnitQuaternion<f64>,
        foot_radius_m: f64,
    ) -> Self {
        let q = &joint_pos_rad;
        let lowest = (0..NUM_LEGS)
            .map(|leg| {
                let foot =
                    model.foot_pos_in_base(leg, [q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]]);
                (world_from_base_rotation * foot).z
            })
            .fold(f64::INFINITY, f64::min);
        Self {
            world_from_base: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, -lowest + foot_radius_m),
                world_from_base_rotation,
            ),
            joint_pos_rad,
            linvel_in_world_m_per_s: Vector3::zeros(),
        }
    }
}

/// The simulated robot after a physics step: ground truth, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotState {
    /// Simulated time since the episode started, s.
    pub time_secs: f64,
    /// Platform pose (origin at the platform's geometric centre).
    pub world_from_base: Isometry3<f64>,
    /// Velocity of the platform frame's origin, world frame, m/s.
    pub base_linvel_in_world_m_per_s: Vector3<f64>,
    /// Platform angular velocity, world frame, rad/s.
    pub base_angvel_in_world_rad_per_s: Vector3<f64>,
    /// Joint angles, rad.
    pub joint_pos_rad: [f64; NUM_JOINTS],
    /// Joint velocities, rad/s.
    pub joint_vel_rad_per_s: [f64; NUM_JOINTS],
    /// Foot sphere centres, world frame, m.
    pub foot_pos_in_world_m: [Vector3<f64>; NUM_LEGS],
    /// Foot sphere centre velocities, world frame, m/s.
    pub foot_vel_in_world_m_per_s: [Vector3<f64>; NUM_LEGS],
    /// Ground normal force on each foot, N.
    pub foot_normal_force_n: [f64; NUM_LEGS],
    /// Force each leg pushes the platform with, along the platform normal (the prototype's
    /// weight cells between platform and hips), N.
    pub leg_load_n: [f64; NUM_LEGS],
    /// Whether the platform or a hip link presses on the ground.
    pub body_ground_contact: bool,
    /// Every link's frame in the world ([`crate::robot::LINK_NAMES`] order).
    pub world_from_links: [Isometry3<f64>; NUM_LINKS],
    /// Whole-robot centre of mass, world frame, m.
    pub com_in_world_m: Vector3<f64>,
}

impl Default for RobotState {
    fn default() -> Self {
        Self {
            time_secs: 0.0,
            world_from_base: Isometry3::identity(),
            base_linvel_in_world_m_per_s: Vector3::zeros(),
            base_angvel_in_world_rad_per_s: Vector3::zeros(),
            joint_pos_rad: [0.0; NUM_JOINTS],
            joint_vel_rad_per_s: [0.0; NUM_JOINTS],
            foot_pos_in_world_m: [Vector3::zeros(); NUM_LEGS],
            foot_vel_in_world_m_per_s: [Vector3::zeros(); NUM_LEGS],
            foot_normal_force_n: [0.0; NUM_LEGS],
            leg_load_n: [0.0; NUM_LEGS],
            body_ground_contact: false,
            world_from_links: [Isometry3::identity(); NUM_LINKS],
            com_in_world_m: Vector3::zeros(),
        }
    }
}

impl RobotState {
    /// Whether every number in the state is finite and speeds are physically plausible
    /// (< 100 m/s, < 1000 rad/s): false means the simulation blew up.
    pub fn is_sane(&self) -> bool {
        let v = &self.base_linvel_in_world_m_per_s;
        let w = &self.base_angvel_in_world_rad_per_s;
        let t = &self.world_from_base.translation.vector;
        let q = &self.world_from_base.rotation;
        let finite3 = |x: &Vector3<f64>| x.iter().all(|c| c.is_finite());
        finite3(v)
            && finite3(w)
            && finite3(t)
            && q.coords.iter().all(|c| c.is_finite())
            && v.norm() < 100.0
            && w.norm() < 1000.0
            && self.joint_pos_rad.iter().all(|x| x.is_finite())
            && self
                .joint_vel_rad_per_s
                .iter()
                .all(|x| x.is_finite() && x.abs() < 1000.0)
            && self.foot_normal_force_n.iter().all(|x| x.is_finite())
            && self.foot_pos_in_world_m.iter().all(finite3)
    }

    /// Platform tilt: angle between the platform normal and world z, rad.
    pub fn tilt_rad(&self) -> f64 {
        let n = self.world_from_base.rotation * Vector3::z();
        n.z.clamp(-1.0, 1.0).acos()
    }
}

/// What the actuators do to each joint during one physics step: the torque on the child link
/// (the parent gets the opposite) is `torque_nm - damping_nm_s_per_rad * q'`, the viscous part
/// integrated implicitly, at the end-of-step joint velocity (see [`crate::motor::MotorDrive`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointDrive {
    /// Explicit torque, N m.
    pub torque_nm: [f64; NUM_JOINTS],
    /// Implicit viscous coefficient, N m s / rad (>= 0).
    pub damping_nm_s_per_rad: [f64; NUM_JOINTS],
}

/// How much of [`RobotState`] the next physics steps bring up to date.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StateDetail {
    /// Every field (the default).
    #[default]
    Full,
    /// What the motor loop reads between control steps: time, platform pose and velocity,
    /// joint angles and velocities, foot normal forces. Link poses, foot positions and
    /// velocities, the centre of mass, leg loads and the body contact flag keep their last
    /// full values (so [`RobotState::is_sane`] checks those as of then; they follow from the
    /// pose and joints it does check). The env asks for it on the physics steps inside a
    /// control step whose state nobody reads; the dynamics are the same either way. A
    /// backend's own analysis methods (a reduced backend's Jacobians, energy) expect a
    /// [`StateDetail::Full`] step.
    MotorLoop,
}

impl StateDetail {
    /// The detail physics step `k` (from 0) of a control step of `decimation` physics steps
    /// needs: [`StateDetail::Full`] for the last two (the observation reads the last, the
    /// leg loads difference the two), [`StateDetail::MotorLoop`] before them.
    pub fn within_control_step(k: usize, decimation: usize) -> Self {
        if k + 2 >= decimation {
            Self::Full
        } else {
            Self::MotorLoop
        }
    }
}

/// A physics engine stepping one tripod.
pub trait PhysicsBackend: Send {
    /// Advances one physics step with these joint drives and an optional impulse on the
    /// platform's centre of mass (N s).
    fn step(&mut self, drive: &JointDrive, base_impulse_ns: Option<Vector3<f64>>);
    /// The state after the last step (or the initial state).
    fn state(&self) -> &RobotState;
    /// How much of the state the following steps update (default: [`StateDetail::Full`]).
    /// A backend for which the full state costs nothing extra may ignore it.
    fn set_state_detail(&mut self, detail: StateDetail) {
        let _ = detail;
    }
}

/// Builds the configured backend in its initial state.
pub fn build(params: &PhysicsParams, init: &InitialState) -> Box<dyn PhysicsBackend> {
    match params.sim.backend {
        Backend::Rapier => Box::new(rapier::RapierBackend::new(params, init)),
        Backend::Reduced => Box::new(reduced::ReducedBackend::new(params, init)),
    }
}
