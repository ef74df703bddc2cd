//! Physics' own settings: the engine, time stepping, the contact model, and rapier's solver.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::robot::NUM_LEGS;
use crate::validate;

/// Which physics engine steps the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// rapier3d with impulse joints.
    Rapier,
    /// The reduced-coordinate (generalised-coordinate) model of eq. 2.15 with impulsive
    /// contact, see [`crate::physics::reduced`] (default: it matches the thesis's statics,
    /// impact law and Coulomb friction where rapier is off by 2-15%, at ~15x the speed).
    #[default]
    Reduced,
}

/// Time stepping, and each backend's solver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics engine (default: reduced).
    pub backend: Backend,
    /// Physics step, s (default: 0.002).
    pub physics_dt_secs: f64,
    /// Physics steps per control step; control rate = 1 / (dt * decimation) (default: 10,
    /// i.e. 50 Hz control).
    pub control_decimation: usize,
    /// Smallest principal moment of inertia any link is simulated with, kg m^2 (default:
    /// 5e-4). The prototype's hip link (0.1 kg, 4 x 2 x 2 cm) has 1.7e-5 kg m^2 about its
    /// long axes; coupled by impulse joints to a 3 kg platform and driven by N m torques, it
    /// wobbled inside its joint (0.7 rad/s of spurious joint velocity at 8 iterations). The
    /// floor removes that; it adds ~1.5e-3 kg m^2 (3%) to the platform's own roll inertia
    /// and < 0.5% to the whole robot's about a support line. The reduced backend does not
    /// need it but applies it too, so both backends simulate the same bodies. 0 disables it.
    pub min_link_inertia_kg_m2: f64,
    /// Gravitational acceleration, along -z, m/s^2 (default: 9.81).
    pub gravity_m_per_s2: f64,
    /// rapier's solver (the reduced backend solves its contacts exactly and has no knobs).
    pub rapier: RapierConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            backend: Backend::default(),
            physics_dt_secs: 0.002,
            control_decimation: 10,
            min_link_inertia_kg_m2: 5e-4,
            gravity_m_per_s2: 9.81,
            rapier: RapierConfig::default(),
        }
    }
}

impl SimConfig {
    /// Control period, s.
    pub fn control_dt_secs(&self) -> f64 {
        self.physics_dt_secs * self.control_decimation as f64
    }

    pub(crate) fn validate(&self, prefix: &str) -> Result<()> {
        validate::in_range(prefix, "physics_dt_secs", self.physics_dt_secs, 1e-5, 0.02)?;
        validate::at_least_usize(prefix, "control_decimation", self.control_decimation, 1)?;
        validate::non_negative(prefix, "gravity_m_per_s2", self.gravity_m_per_s2)?;
        validate::in_range(
            prefix,
            "min_link_inertia_kg_m2",
            self.min_link_inertia_kg_m2,
            0.0,
            0.1,
        )?;
        self.rapier.validate(&validate::path(prefix, "rapier"))
    }
}

/// rapier3d's solver settings (`[sim.rapier]`; read before under `[sim]` as
/// `solver_iterations`, `solver_pgs_iterations` and `solver_stabilization_iterations`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RapierConfig {
    /// Substeps per physics step (rapier's `num_solver_iterations`) (default: 6).
    pub substeps: usize,
    /// Projected Gauss-Seidel sweeps per substep (rapier's `num_internal_pgs_iterations`)
    /// (default: 1). The standing robot is a closed loop (three legs through the ground) on
    /// which one sweep per substep leaves the joint impulses unconverged: measured
    /// frictionless on the nominal pose, legs B and C's hip-pitch motors hold 2.3% more than
    /// statics at 120 substeps x 1 sweep, within 0.2% at 60 x 8. Raise it where static
    /// torques matter more than speed.
    pub pgs_iterations: usize,
    /// Position-stabilisation sweeps per substep (rapier's
    /// `num_internal_stabilization_iterations`) (default: 1).
    pub stabilization_iterations: usize,
}

impl Default for RapierConfig {
    fn default() -> Self {
        Self {
            substeps: 6,
            pgs_iterations: 1,
            stabilization_iterations: 1,
        }
    }
}

impl RapierConfig {
    fn validate(&self, prefix: &str) -> Result<()> {
        validate::at_least_usize(prefix, "substeps", self.substeps, 1)?;
        validate::at_least_usize(prefix, "pgs_iterations", self.pgs_iterations, 1)?;
        validate::at_least_usize(
            prefix,
            "stabilization_iterations",
            self.stabilization_iterations,
            1,
        )
    }
}

/// The foot-ground impact and friction model (thesis section 2.5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    /// Coulomb friction coefficient between feet (and any other link) and the ground
    /// (default: 1.0).
    pub friction_coefficient: f64,
    /// Coefficient of restitution e of eq. 2.16, v+ = -e v-: 0 perfectly inelastic, 1 elastic
    /// (default: 0).
    pub restitution: f64,
    /// Whether each leg (its links and its foot) collides at all, legs a, b, c (default:
    /// [true, true, true]). One leg off gives the thesis's two-leg stance without a
    /// controller; all three, a robot whose feet move freely in the air.
    pub leg_collides: [bool; NUM_LEGS],
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            friction_coefficient: 1.0,
            restitution: 0.0,
            leg_collides: [true; NUM_LEGS],
        }
    }
}

impl ContactConfig {
    pub(crate) fn validate(&self, prefix: &str) -> Result<()> {
        validate::in_range(
            prefix,
            "friction_coefficient",
            self.friction_coefficient,
            0.0,
            10.0,
        )?;
        validate::in_range(prefix, "restitution", self.restitution, 0.0, 1.0)
    }
}
