//! Sim versus real: a deployed run's log beside the simulation started from the same state
//! and driven by the same actions, block by block of the observation. A second simulation,
//! holding the nominal pose (zero actions) from the same state, gives each number a scale:
//! a replay that tracks the robot no better than standing still explains nothing.

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use tripod_datasets::schema::TOPIC_ROBOT_CYCLE;
use tripod_env::observation::ObservationLayout;
use tripod_env::physics::InitialState;
use tripod_env::{EnvConfig, TripodEnv, NUM_JOINTS};

use crate::error::{Error, Result};

/// One observation block compared.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockComparison {
    /// Block name (`joint_pos_from_nominal`, ...).
    pub name: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// RMS of (simulated replay - robot), over steps and entries.
    pub rms_replay: f64,
    /// RMS of (simulated standing still - robot): the scale.
    pub rms_standing: f64,
}

/// The report.
#[derive(Clone, Debug, PartialEq)]
pub struct Sim2RealReport {
    /// Control steps compared (the Run phase).
    pub steps: usize,
    /// Per block, but the last action and the command (equal by construction).
    pub blocks: Vec<BlockComparison>,
    /// The replay's episode ended (a fall) at this step, if it did.
    pub replay_ended_at: Option<usize>,
}

/// Compares the deployed run recorded in `log` with its simulation (the env config the log
/// carries, without domain randomisation).
pub fn sim2real(log: &Path) -> Result<Sim2RealReport> {
    let rec = tripod_datasets::read_recording(log)?;
    if !rec.message_counts.contains_key(TOPIC_ROBOT_CYCLE) {
        return Err(Error::Invalid(format!(
            "{}: not a deployed run (no {TOPIC_ROBOT_CYCLE} channel); `tripod replay` re-simulates a simulated recording",
            log.display()
        )));
    }
    let ep = rec
        .episodes
        .first()
        .ok_or_else(|| Error::Invalid(format!("{}: the run never reached Run", log.display())))?;
    let mut cfg = EnvConfig::from_toml_str(&rec.config_toml)
        .map_err(|e| Error::Invalid(format!("{}: its env config: {e}", log.display())))?;
    cfg.randomization.enabled = false;
    cfg.task.max_episode_steps = usize::MAX / 2;
    let layout = ObservationLayout::for_task(cfg.task.kind);
    let d = layout.dim;
    let steps = ep.actions.len() / NUM_JOINTS;
    let robot = &ep.observations;
    let block = |name: &str| layout.block(name).expect("every task has it");
    let first = &robot[..d];
    // The robot's state at the start of Run: its joint angles, and its tilt from the IMU
    // (yaw is unobservable and does not matter).
    let jp = block("joint_pos_from_nominal");
    let nominal = cfg.robot.nominal_pose_rad;
    let q: [f64; NUM_JOINTS] =
        std::array::from_fn(|j| first[jp.offset + j] as f64 + nominal[j % 3]);
    let g = block("imu_gravity_in_base");
    let g_base = Vector3::new(
        first[g.offset] as f64,
        first[g.offset + 1] as f64,
        first[g.offset + 2] as f64,
    );
    let world_from_base = UnitQuaternion::rotation_between(&g_base, &-Vector3::z())
        .unwrap_or_else(UnitQuaternion::identity);
    let simulate =
        |actions: &dyn Fn(usize) -> [f32; NUM_JOINTS]| -> Result<(Vec<f32>, Option<usize>)> {
            let mut env = TripodEnv::new(cfg.clone())?;
            let mut obs = vec![0.0; d];
            let mut terms = vec![0.0; env.reward_terms().len()];
            env.reset(Some(0), &mut obs)?;
            let init =
                InitialState::standing(env.model(), q, world_from_base, cfg.robot.foot_radius_m);
            env.reset_to(&init)?;
            let mut out = env.observation().to_vec();
            let mut ended = None;
            for t in 0..steps {
                if ended.is_none() {
                    let o = env.step(&actions(t), &mut obs, &mut terms)?;
                    if o.terminated || o.truncated {
                        ended = Some(t + 1);
                    }
                }
                // After an end the last observation stands for the rest.
                out.extend_from_slice(&obs);
            }
            Ok((out, ended))
        };
    let (replay, replay_ended_at) =
        simulate(&|t| std::array::from_fn(|j| ep.actions[t * NUM_JOINTS + j]))?;
    let (standing, _) = simulate(&|_| [0.0; NUM_JOINTS])?;
    let rms = |sim: &[f32], offset: usize, size: usize| {
        let mut sum = 0.0;
        for t in 0..=steps {
            for k in offset..offset + size {
                let e = sim[t * d + k] as f64 - robot[t * d + k] as f64;
                sum += e * e;
            }
        }
        (sum / ((steps + 1) * size) as f64).sqrt()
    };
    let blocks = layout
        .blocks
        .iter()
        .filter(|b| b.name != "last_action" && b.name != "command")
        .map(|b| BlockComparison {
            name: b.name,
            unit: b.unit,
            rms_replay: rms(&replay, b.offset, b.size),
            rms_standing: rms(&standing, b.offset, b.size),
        })
        .collect();
    Ok(Sim2RealReport {
        steps,
        blocks,
        replay_ended_at,
    })
}
