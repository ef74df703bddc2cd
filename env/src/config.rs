//! The one configuration of an environment: one struct per concern, each with `Default`,
//! serde and TOML. [`EnvConfig`] bundles them.
//!
//! TOML files may name presets, which the given keys then override:
//!
//! ```toml
//! [robot]
//! mass_preset = "semi-simple"     # full | semi-simple | simple
//! [robot.platform]
//! mass_kg = 2.5                   # partial tables override single fields
//! [motor]
//! preset = "thesis-prototype"     # servo | thesis-prototype
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::motor::{MotorConfig, MotorPreset};
use crate::randomization::RandomizationConfig;
use crate::robot::{MassPreset, RobotConfig};
use crate::sensors::SensorConfig;
use crate::task::TaskConfig;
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

/// Time stepping and solver settings.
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
    /// Solver iterations (rapier substeps) per physics step; rapier only, the reduced
    /// backend solves its contacts exactly (default: 6).
    pub solver_iterations: usize,
    /// Projected Gauss-Seidel sweeps per rapier substep (rapier's
    /// `num_internal_pgs_iterations`); rapier only (default: 1). The standing robot is a
    /// closed loop (three legs through the ground) on which one sweep per substep leaves
    /// the joint impulses unconverged: measured frictionless on the nominal pose, legs B and
    /// C's hip-pitch motors hold 2.3% more than statics at 120 substeps x 1 sweep, within
    /// 0.2% at 60 x 8. Raise it where static torques matter more than speed.
    pub solver_pgs_iterations: usize,
    /// Position-stabilisation sweeps per rapier substep (rapier's
    /// `num_internal_stabilization_iterations`); rapier only (default: 1).
    pub solver_stabilization_iterations: usize,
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
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            backend: Backend::default(),
            physics_dt_secs: 0.002,
            control_decimation: 10,
            solver_iterations: 6,
            solver_pgs_iterations: 1,
            solver_stabilization_iterations: 1,
            min_link_inertia_kg_m2: 5e-4,
            gravity_m_per_s2: 9.81,
        }
    }
}

impl SimConfig {
    /// Control period, s.
    pub fn control_dt_secs(&self) -> f64 {
        self.physics_dt_secs * self.control_decimation as f64
    }

    fn validate(&self, prefix: &str) -> Result<()> {
        validate::in_range(prefix, "physics_dt_secs", self.physics_dt_secs, 1e-5, 0.02)?;
        validate::at_least_usize(prefix, "control_decimation", self.control_decimation, 1)?;
        validate::at_least_usize(prefix, "solver_iterations", self.solver_iterations, 1)?;
        validate::at_least_usize(
            prefix,
            "solver_pgs_iterations",
            self.solver_pgs_iterations,
            1,
        )?;
        validate::at_least_usize(
            prefix,
            "solver_stabilization_iterations",
            self.solver_stabilization_iterations,
            1,
        )?;
        validate::non_negative(prefix, "gravity_m_per_s2", self.gravity_m_per_s2)?;
        validate::in_range(
            prefix,
            "min_link_inertia_kg_m2",
            self.min_link_inertia_kg_m2,
            0.0,
            0.1,
        )?;
        Ok(())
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
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            friction_coefficient: 1.0,
            restitution: 0.0,
        }
    }
}

impl ContactConfig {
    fn validate(&self, prefix: &str) -> Result<()> {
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

/// What to do with actions outside `[-1, 1]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ActionBounds {
    /// Reject the step with [`Error::ActionOutOfRange`] (default): a policy emitting such
    /// actions has a bug that clipping would hide.
    #[default]
    Error,
    /// Clip into the box silently (NaN is still an error).
    Clip,
}

/// Everything that defines an environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Geometry, masses, joint limits.
    pub robot: RobotConfig,
    /// Joint actuators.
    pub motor: MotorConfig,
    /// Foot-ground contact.
    pub contact: ContactConfig,
    /// Time stepping.
    pub sim: SimConfig,
    /// Sensor models.
    pub sensors: SensorConfig,
    /// Task, rewards, episode ends.
    pub task: TaskConfig,
    /// Domain randomisation (off by default).
    pub randomization: RandomizationConfig,
    /// Handling of out-of-range actions (default: error).
    pub action_bounds: ActionBounds,
}

impl EnvConfig {
    /// Checks every field; the error names the first bad one by its dotted path.
    pub fn validate(&self) -> Result<()> {
        self.robot.validate("robot")?;
        self.motor.validate("motor")?;
        self.contact.validate("contact")?;
        self.sim.validate("sim")?;
        self.sensors.validate("sensors")?;
        self.task.validate("task", &self.robot)?;
        self.randomization.validate("randomization")?;
        Ok(())
    }

    /// Parses a TOML document over the defaults (keys not given keep their default; presets
    /// apply first, see the module docs) and validates the result.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        Self::parse(text, None)
    }

    /// Reads and parses a TOML file, see [`EnvConfig::from_toml_str`].
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, Some(path))
    }

    /// The full configuration as TOML (every field, no presets).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("every config field is representable in TOML")
    }

    fn parse(text: &str, origin: Option<&Path>) -> Result<Self> {
        let parse_err = |message: String| Error::ConfigParse {
            origin: origin.map(Path::to_owned),
            message,
        };
        let mut user: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| parse_err(e.to_string()))?;
        let mut base = EnvConfig::default();
        if let Some(robot) = user.get_mut("robot").and_then(toml::Value::as_table_mut) {
            if let Some(p) = robot.remove("mass_preset") {
                let preset: MassPreset = p
                    .try_into()
                    .map_err(|e: toml::de::Error| parse_err(format!("robot.mass_preset: {e}")))?;
                base.robot = RobotConfig::with_mass_preset(preset);
            }
        }
        if let Some(motor) = user.get_mut("motor").and_then(toml::Value::as_table_mut) {
            if let Some(p) = motor.remove("preset") {
                let preset: MotorPreset = p
                    .try_into()
                    .map_err(|e: toml::de::Error| parse_err(format!("motor.preset: {e}")))?;
                let mode = base.motor.mode;
                base.motor = MotorConfig {
                    mode,
                    ..MotorConfig::preset(preset)
                };
            }
        }
        let mut merged = toml::Table::try_from(&base).expect("defaults serialize");
        merge(&mut merged, user);
        let cfg: EnvConfig = toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| parse_err(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Recursively overlays `over` onto `base`: tables merge key by key, anything else replaces.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip() {
        let cfg = EnvConfig::default();
        cfg.validate().unwrap();
        let back = EnvConfig::from_toml_str(&cfg.to_toml_string()).unwrap();
        assert_eq!(cfg, back);
    }

    #[test]
    fn presets_and_partial_overrides() {
        let cfg = EnvConfig::from_toml_str(
            "[robot]\nmass_preset = \"semi-simple\"\n[robot.platform]\nmass_kg = 2.5\n[motor]\npreset = \"thesis-prototype\"\n",
        )
        .unwrap();
        assert_eq!(cfg.robot.platform.mass_kg, 2.5);
        assert_eq!(cfg.robot.thigh.com_in_link_m[0], cfg.robot.thigh_length_m);
        assert_eq!(
            cfg.motor.gear_ratio,
            MotorConfig::thesis_prototype().gear_ratio
        );
    }

    #[test]
    fn bad_toml_names_the_key() {
        let e = EnvConfig::from_toml_str("[sim]\nphysics_dt = 0.001\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("physics_dt"), "{e}");
        let e = EnvConfig::from_toml_str("[sim]\nphysics_dt_secs = 0.0\n").unwrap_err();
        assert!(
            matches!(&e, Error::InvalidConfig { field, .. } if field == "sim.physics_dt_secs"),
            "{e}"
        );
        let e = EnvConfig::from_toml_str("[robot.shank]\nmass_kg = -0.5\n").unwrap_err();
        assert!(
            matches!(&e, Error::InvalidConfig { field, .. } if field == "robot.shank.mass_kg"),
            "{e}"
        );
        let e = EnvConfig::from_toml_str("[motor]\npreset = \"warp-drive\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("motor.preset"), "{e}");
        let e = EnvConfig::from_toml_str("[sim\n").unwrap_err();
        assert!(matches!(e, Error::ConfigParse { .. }));
    }
}
