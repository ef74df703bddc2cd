//! The control contract a policy is trained under and expects at run time: the task, the
//! observation layout, the action map, the joint order and the control period. A policy
//! file carries it (with the full env config) as ONNX metadata; loading checks it against
//! the env or robot the policy is asked to drive, and names the first field that differs.
//! These are the mismatches deployment stacks meet most (observation layout, action scale
//! or default pose, actuator order, control rate).

use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use tripod_env::observation::ObservationLayout;
use tripod_env::{ActionMap, EnvConfig, TaskKind, JOINT_NAMES};

use crate::error::{Error, Result};

/// Version of the policy-file format (the metadata keys and the graph's interface: input
/// `observation` `[batch, obs_dim]`, output `action` `[batch, 9]`, both float32).
pub const POLICY_FORMAT_VERSION: u32 = 1;

/// Prefix of every metadata key the format defines.
pub const METADATA_PREFIX: &str = "tripod_gym.";

/// One block of the observation, as a contract states it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObservationBlockSpec {
    /// Block name.
    pub name: String,
    /// Number of entries.
    pub size: usize,
    /// Unit of its entries.
    pub unit: String,
}

/// What a policy expects of the env or robot it drives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyContract {
    /// The task it was trained on.
    pub task: TaskKind,
    /// The observation's blocks, in order.
    pub observation_layout: Vec<ObservationBlockSpec>,
    /// How its actions become motor commands.
    pub action_map: ActionMap,
    /// Joint order of the action and of the joint blocks of the observation.
    pub joint_names: Vec<String>,
    /// Control period, s.
    pub control_dt_secs: f64,
}

impl PolicyContract {
    /// The contract of envs made with `cfg`.
    pub fn of(cfg: &EnvConfig) -> Self {
        let layout = ObservationLayout::for_task(cfg.task.kind);
        Self {
            task: cfg.task.kind,
            observation_layout: layout
                .blocks
                .iter()
                .map(|b| ObservationBlockSpec {
                    name: b.name.to_string(),
                    size: b.size,
                    unit: b.unit.to_string(),
                })
                .collect(),
            action_map: ActionMap::of(cfg),
            joint_names: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
            control_dt_secs: cfg.sim.control_dt_secs(),
        }
    }

    /// Observation length.
    pub fn observation_dim(&self) -> usize {
        self.observation_layout.iter().map(|b| b.size).sum()
    }

    /// The metadata entries that state this contract for envs made with `cfg` (key, value),
    /// as a policy file carries them.
    pub fn metadata(cfg: &EnvConfig) -> Vec<(String, String)> {
        let c = Self::of(cfg);
        [
            ("format_version", POLICY_FORMAT_VERSION.to_string()),
            ("task", c.task.name().to_string()),
            ("observation_layout", to_json(&c.observation_layout)),
            ("action_map", to_json(&c.action_map)),
            ("joint_names", to_json(&c.joint_names)),
            ("control_dt_secs", format!("{:?}", c.control_dt_secs)),
            ("env_config", cfg.to_toml_string()),
        ]
        .into_iter()
        .map(|(k, v)| (format!("{METADATA_PREFIX}{k}"), v))
        .collect()
    }

    /// Reads a contract and the env config from policy-file metadata (keys with
    /// [`METADATA_PREFIX`]); the error says which entry is missing or malformed.
    pub fn from_metadata(
        props: &HashMap<String, String>,
    ) -> std::result::Result<(Self, EnvConfig), String> {
        let get = |key: &str| {
            props
                .get(&format!("{METADATA_PREFIX}{key}"))
                .ok_or_else(|| {
                    format!("no {METADATA_PREFIX}{key} metadata (not a tripod-gym policy file?)")
                })
        };
        let version: u32 = get("format_version")?
            .parse()
            .map_err(|e| format!("{METADATA_PREFIX}format_version: {e}"))?;
        if version != POLICY_FORMAT_VERSION {
            return Err(format!(
                "format version {version}, this build reads version {POLICY_FORMAT_VERSION}"
            ));
        }
        let json = |key: &str| -> std::result::Result<serde_json::Value, String> {
            serde_json::from_str(get(key)?).map_err(|e| format!("{METADATA_PREFIX}{key}: {e}"))
        };
        let task = get("task")?;
        let task = TaskKind::from_name(task).ok_or_else(|| format!("unknown task {task:?}"))?;
        let bad = |key: &str, e: serde_json::Error| format!("{METADATA_PREFIX}{key}: {e}");
        let contract = Self {
            task,
            observation_layout: serde_json::from_value(json("observation_layout")?)
                .map_err(|e| bad("observation_layout", e))?,
            action_map: serde_json::from_value(json("action_map")?)
                .map_err(|e| bad("action_map", e))?,
            joint_names: serde_json::from_value(json("joint_names")?)
                .map_err(|e| bad("joint_names", e))?,
            control_dt_secs: get("control_dt_secs")?
                .parse()
                .map_err(|e| format!("{METADATA_PREFIX}control_dt_secs: {e}"))?,
        };
        let cfg = EnvConfig::from_toml_str(get("env_config")?)
            .map_err(|e| format!("{METADATA_PREFIX}env_config: {e}"))?;
        Ok((contract, cfg))
    }

    /// Checks that envs made with `cfg` give this contract; the error names the first field
    /// that differs (values equal to 1e-9, relative, for the floating-point ones).
    pub fn check(&self, cfg: &EnvConfig) -> Result<()> {
        self.check_against(&Self::of(cfg))
    }

    /// Checks this contract (the policy's) against `env`'s.
    pub fn check_against(&self, env: &PolicyContract) -> Result<()> {
        let mismatch = |field: &str, policy: String, env: String| Error::ContractMismatch {
            field: field.to_string(),
            policy,
            env,
        };
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300);
        if self.task != env.task {
            return Err(mismatch(
                "task",
                self.task.name().into(),
                env.task.name().into(),
            ));
        }
        if self.joint_names != env.joint_names {
            return Err(mismatch(
                "joint_names",
                format!("{:?}", self.joint_names),
                format!("{:?}", env.joint_names),
            ));
        }
        let n = self
            .observation_layout
            .len()
            .max(env.observation_layout.len());
        for i in 0..n {
            let (p, e) = (
                self.observation_layout.get(i),
                env.observation_layout.get(i),
            );
            if p.map(|b| (&b.name, b.size)) != e.map(|b| (&b.name, b.size)) {
                let show = |b: Option<&ObservationBlockSpec>| {
                    b.map_or("(none)".to_string(), |b| format!("{} ({})", b.name, b.size))
                };
                return Err(mismatch(
                    &format!("observation_layout[{i}]"),
                    show(p),
                    show(e),
                ));
            }
        }
        if !close(self.control_dt_secs, env.control_dt_secs) {
            return Err(mismatch(
                "control_dt_secs",
                self.control_dt_secs.to_string(),
                env.control_dt_secs.to_string(),
            ));
        }
        let (p, e) = (&self.action_map, &env.action_map);
        if p.mode != e.mode {
            return Err(mismatch(
                "action_map.mode",
                format!("{:?}", p.mode).to_lowercase(),
                format!("{:?}", e.mode).to_lowercase(),
            ));
        }
        let floats: [(&str, Vec<f64>, Vec<f64>); 6] = [
            (
                "action_map.nominal_pose_rad",
                p.nominal_pose_rad.to_vec(),
                e.nominal_pose_rad.to_vec(),
            ),
            (
                "action_map.position_action_scale_rad",
                vec![p.position_action_scale_rad],
                vec![e.position_action_scale_rad],
            ),
            ("action_map.joint_limits", limits(p), limits(e)),
            (
                "action_map.supply_voltage_v",
                vec![p.supply_voltage_v],
                vec![e.supply_voltage_v],
            ),
            (
                "action_map.torque_limit_nm",
                vec![p.torque_limit_nm],
                vec![e.torque_limit_nm],
            ),
            (
                "action_map.max_target_step_rad",
                vec![p.max_target_step_rad],
                vec![e.max_target_step_rad],
            ),
        ];
        for (field, a, b) in floats {
            if a.iter().zip(&b).any(|(x, y)| !close(*x, *y)) {
                let show = |v: &[f64]| {
                    if v.len() == 1 {
                        v[0].to_string()
                    } else {
                        format!("{v:?}")
                    }
                };
                return Err(mismatch(field, show(&a), show(&b)));
            }
        }
        Ok(())
    }
}

fn limits(m: &ActionMap) -> Vec<f64> {
    let l = &m.joint_limits;
    [l.hip_yaw_rad, l.hip_pitch_rad, l.knee_rad].concat()
}

fn to_json<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("the contract's parts are plain data")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props(cfg: &EnvConfig) -> HashMap<String, String> {
        PolicyContract::metadata(cfg).into_iter().collect()
    }

    #[test]
    fn metadata_round_trips() {
        let mut cfg = EnvConfig::default();
        cfg.task.kind = TaskKind::Walk;
        let (c, back) = PolicyContract::from_metadata(&props(&cfg)).unwrap();
        assert_eq!(c, PolicyContract::of(&cfg));
        assert_eq!(back, cfg);
        c.check(&cfg).unwrap();
    }

    #[test]
    fn each_mismatch_names_its_field() {
        let mut cfg = EnvConfig::default();
        cfg.task.kind = TaskKind::Walk;
        let c = PolicyContract::of(&cfg);
        let field_of = |other: &EnvConfig| match c.check(other) {
            Err(Error::ContractMismatch { field, .. }) => field,
            r => panic!("expected a mismatch, got {r:?}"),
        };
        let mut o = cfg.clone();
        o.task.kind = TaskKind::Stand;
        assert_eq!(field_of(&o), "task");
        let mut o = cfg.clone();
        o.motor.position_action_scale_rad *= 2.0;
        assert_eq!(field_of(&o), "action_map.position_action_scale_rad");
        let mut o = cfg.clone();
        o.sim.control_decimation += 1;
        assert_eq!(field_of(&o), "control_dt_secs");
        let mut o = cfg.clone();
        o.robot.nominal_pose_rad[1] += 0.1;
        assert_eq!(field_of(&o), "action_map.nominal_pose_rad");
        let mut o = cfg.clone();
        o.motor.mode = tripod_env::ControlMode::Torque;
        assert_eq!(field_of(&o), "action_map.mode");
        // Trained with a target rate limit, run without one (or the other way round).
        let mut o = cfg.clone();
        o.motor.max_target_rate_rad_per_s = 16.0;
        assert_eq!(field_of(&o), "action_map.max_target_step_rad");
        // A layout one block short (the command's) names the first block it lacks.
        let mut short = c.clone();
        short.observation_layout.pop();
        let missing = format!("observation_layout[{}]", short.observation_layout.len());
        assert!(matches!(
            short.check(&cfg),
            Err(Error::ContractMismatch { field, .. }) if field == missing
        ));
    }

    #[test]
    fn missing_or_malformed_metadata_is_refused() {
        let cfg = EnvConfig::default();
        let mut p = props(&cfg);
        p.remove("tripod_gym.action_map");
        assert!(PolicyContract::from_metadata(&p)
            .unwrap_err()
            .contains("action_map"));
        let mut p = props(&cfg);
        p.insert("tripod_gym.format_version".into(), "99".into());
        assert!(PolicyContract::from_metadata(&p)
            .unwrap_err()
            .contains("version 99"));
        let mut p = props(&cfg);
        p.insert("tripod_gym.observation_layout".into(), "[{".into());
        assert!(PolicyContract::from_metadata(&p)
            .unwrap_err()
            .contains("observation_layout"));
    }
}
