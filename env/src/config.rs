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
use crate::odometry::LegOdometry;
use crate::physics::{ContactConfig, PhysicsParams, SimConfig};
use crate::randomization::RandomizationConfig;
use crate::robot::{MassPreset, RobotConfig, RobotModel};
use crate::sensors::SensorConfig;
use crate::task::TaskConfig;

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
    /// The leg-odometry estimator at rest, on this config's robot, if its task observes it
    /// (the env and the robot runtime each run one).
    pub fn leg_odometry(&self) -> Option<LegOdometry> {
        self.task.kind.task().leg_odometry().then(|| {
            LegOdometry::new(
                &self.robot,
                self.sim.control_dt_secs(),
                self.task.tracking_window_secs,
            )
        })
    }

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

    /// The physics engine's parameters for this config's world.
    pub fn physics_params(&self) -> PhysicsParams {
        PhysicsParams {
            model: RobotModel::new(&self.robot),
            contact: self.contact.clone(),
            sim: self.sim.clone(),
            joint_armature_kg_m2: self.motor.reflected_inertia_kg_m2(),
        }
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
        migrate_legacy_keys(&mut user);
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

/// Rapier's solver knobs moved from `[sim]` into `[sim.rapier]`; files and policies written
/// before keep reading.
fn migrate_legacy_keys(user: &mut toml::Table) {
    let Some(sim) = user.get_mut("sim").and_then(toml::Value::as_table_mut) else {
        return;
    };
    for (old, new) in [
        ("solver_iterations", "substeps"),
        ("solver_pgs_iterations", "pgs_iterations"),
        (
            "solver_stabilization_iterations",
            "stabilization_iterations",
        ),
    ] {
        if let Some(v) = sim.remove(old) {
            let rapier = sim
                .entry("rapier")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let Some(t) = rapier.as_table_mut() {
                t.entry(new).or_insert(v);
            }
        }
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
    fn rapier_knobs_written_under_sim_still_read() {
        let cfg =
            EnvConfig::from_toml_str("[sim]\nsolver_iterations = 9\nsolver_pgs_iterations = 3\n")
                .unwrap();
        assert_eq!(cfg.sim.rapier.substeps, 9);
        assert_eq!(cfg.sim.rapier.pgs_iterations, 3);
        assert_eq!(cfg.sim.rapier.stabilization_iterations, 1);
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
        let e = EnvConfig::from_toml_str("[sim.rapier]\npgs_iterations = 0\n").unwrap_err();
        assert!(
            matches!(&e, Error::InvalidConfig { field, .. } if field == "sim.rapier.pgs_iterations"),
            "{e}"
        );
        let e = EnvConfig::from_toml_str("[sim\n").unwrap_err();
        assert!(matches!(e, Error::ConfigParse { .. }));
    }
}
