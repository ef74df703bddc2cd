//! `NativeCoSimEnv`: one env whose physics another engine runs (MuJoCo in
//! `tripod_gym.sim2sim`), through `TripodEnv::begin_external_step` / `end_external_step`:
//! the engine gets position targets and hands back the state; observation, reward terms and
//! episode ends come from the same Rust code as every other step.

use std::sync::Mutex;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tripod_env::physics::RobotState;
use tripod_env::robot::{NUM_LEGS, NUM_LINKS};
use tripod_env::{TripodEnv, NUM_JOINTS};

use crate::config::parse;
use crate::error::{exc, guard, raise, to_py};
use crate::vec_env::ground_truth_dict;

/// One env stepped by an outside engine.
#[pyclass(module = "tripod_gym._native", name = "NativeCoSimEnv")]
pub struct NativeCoSimEnv {
    inner: Mutex<Inner>,
}

struct Inner {
    env: TripodEnv,
    obs: Vec<f32>,
    terms: Vec<f32>,
}

impl NativeCoSimEnv {
    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn floats<const N: usize>(py: Python<'_>, d: &Bound<'_, PyDict>, key: &str) -> PyResult<[f64; N]> {
    let value = d.get_item(key)?.ok_or_else(|| {
        raise::<exc::ShapeError>(py, format!("external state has no `{key}`"), &[])
    })?;
    let v: Vec<f64> = value.extract().map_err(|_| {
        raise::<exc::ShapeError>(
            py,
            format!("external state `{key}` is not a flat list of floats"),
            &[],
        )
    })?;
    v.try_into().map_err(|v: Vec<f64>| {
        raise::<exc::ShapeError>(
            py,
            format!(
                "external state `{key}` has {} numbers, expected {N}",
                v.len()
            ),
            &[],
        )
    })
}

fn vec3(x: &[f64]) -> Vector3<f64> {
    Vector3::new(x[0], x[1], x[2])
}

fn pose(p: &[f64], q_wxyz: &[f64]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(
            q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3],
        )),
    )
}

/// The state an engine reports, as the env's `RobotState` (world frame, SI units; links as
/// flat `link_pos_m` (10 x 3) and `link_quat_wxyz` (10 x 4), feet as flat 3 x 3).
fn state_of(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<RobotState> {
    let base_pos = floats::<3>(py, d, "base_pos_in_world_m")?;
    let base_quat = floats::<4>(py, d, "base_quat_in_world_wxyz")?;
    let foot_pos = floats::<{ 3 * NUM_LEGS }>(py, d, "foot_pos_in_world_m")?;
    let foot_vel = floats::<{ 3 * NUM_LEGS }>(py, d, "foot_vel_in_world_m_per_s")?;
    let link_pos = floats::<{ 3 * NUM_LINKS }>(py, d, "link_pos_in_world_m")?;
    let link_quat = floats::<{ 4 * NUM_LINKS }>(py, d, "link_quat_in_world_wxyz")?;
    let contact: bool = d
        .get_item("body_ground_contact")?
        .map(|v| v.extract())
        .transpose()?
        .unwrap_or(false);
    Ok(RobotState {
        time_secs: floats::<1>(py, d, "time_secs")?[0],
        world_from_base: pose(&base_pos, &base_quat),
        base_linvel_in_world_m_per_s: vec3(&floats::<3>(py, d, "base_linvel_in_world_m_per_s")?),
        base_angvel_in_world_rad_per_s: vec3(&floats::<3>(
            py,
            d,
            "base_angvel_in_world_rad_per_s",
        )?),
        joint_pos_rad: floats::<NUM_JOINTS>(py, d, "joint_pos_rad")?,
        joint_vel_rad_per_s: floats::<NUM_JOINTS>(py, d, "joint_vel_rad_per_s")?,
        foot_pos_in_world_m: std::array::from_fn(|k| vec3(&foot_pos[3 * k..])),
        foot_vel_in_world_m_per_s: std::array::from_fn(|k| vec3(&foot_vel[3 * k..])),
        foot_normal_force_n: floats::<NUM_LEGS>(py, d, "foot_normal_force_n")?,
        leg_load_n: floats::<NUM_LEGS>(py, d, "leg_load_n")?,
        body_ground_contact: contact,
        world_from_links: std::array::from_fn(|l| pose(&link_pos[3 * l..], &link_quat[4 * l..])),
        com_in_world_m: vec3(&floats::<3>(py, d, "com_in_world_m")?),
    })
}

#[pymethods]
impl NativeCoSimEnv {
    #[new]
    fn new(py: Python<'_>, config_toml: &str) -> PyResult<Self> {
        guard(py, || {
            let env = TripodEnv::new(parse(py, config_toml)?).map_err(|e| to_py(py, e))?;
            Ok(Self {
                inner: Mutex::new(Inner {
                    obs: vec![0.0; env.observation_dim()],
                    terms: vec![0.0; env.reward_terms().len()],
                    env,
                }),
            })
        })
    }

    /// Starts an episode; returns `(observation, the episode's config TOML (randomisation
    /// applied), motor strength factor, latency in physics steps, initial state)`; the state
    /// as `ground_truth` gives it plus the platform's linear velocity, for the engine to start
    /// from.
    #[allow(clippy::type_complexity)]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        String,
        f64,
        usize,
        Bound<'py, PyDict>,
    )> {
        guard(py, || {
            let mut guard = self.lock();
            let inner = &mut *guard;
            inner
                .env
                .reset(Some(seed), &mut inner.obs)
                .map_err(|e| to_py(py, e))?;
            let p = inner.env.episode_params();
            let s = inner.env.state().expect("a reset builds the world");
            let d = ground_truth_dict(py, s)?;
            d.set_item(
                "base_linvel_in_world_m_per_s",
                s.base_linvel_in_world_m_per_s.as_slice().to_vec(),
            )?;
            Ok((
                PyArray1::from_slice(py, &inner.obs),
                p.config.to_toml_string(),
                p.motor_strength_scale,
                p.latency_steps,
                d,
            ))
        })
    }

    /// `(position targets, push)` for `action` (checked as `step` checks it): the push due
    /// now as the platform's momentum change (N s), or None.
    #[allow(clippy::type_complexity)]
    fn begin_step(
        &self,
        py: Python<'_>,
        action: Vec<f32>,
    ) -> PyResult<(Vec<f64>, Option<Vec<f64>>)> {
        guard(py, || {
            let begun = self.lock().env.begin_external_step(&action);
            let (targets, push) = begun.map_err(|e| to_py(py, e))?;
            Ok((targets.to_vec(), push.map(|p| p.to_vec())))
        })
    }

    /// The motor model's drive at one physics step: `(torque N m, implicit damping N m s /
    /// rad, electrical power W)` for joints tracking `targets` at `q`, `qd`.
    fn motor_drive(
        &self,
        py: Python<'_>,
        targets: [f64; NUM_JOINTS],
        q: [f64; NUM_JOINTS],
        qd: [f64; NUM_JOINTS],
    ) -> PyResult<(Vec<f64>, Vec<f64>, f64)> {
        guard(py, || {
            let (drive, power) = self.lock().env.external_motor_drive(&targets, &q, &qd);
            Ok((
                drive.torque_nm.to_vec(),
                drive.damping_nm_s_per_rad.to_vec(),
                power,
            ))
        })
    }

    /// Scores the step that ended in `state`, which drew `energy_j` (None: estimated from
    /// the end state); returns `(observation, reward, reward terms, terminated, truncated,
    /// physics_fault)`.
    #[pyo3(signature = (state, energy_j=None))]
    #[allow(clippy::type_complexity)]
    fn end_step<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyDict>,
        energy_j: Option<f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f32,
        Bound<'py, PyArray1<f32>>,
        bool,
        bool,
        bool,
    )> {
        guard(py, || {
            let state = state_of(py, state)?;
            let mut guard = self.lock();
            let inner = &mut *guard;
            let out = inner
                .env
                .end_external_step(&state, energy_j, &mut inner.obs, &mut inner.terms)
                .map_err(|e| to_py(py, e))?;
            Ok((
                PyArray1::from_slice(py, &inner.obs),
                out.reward,
                PyArray1::from_slice(py, &inner.terms),
                out.terminated,
                out.truncated,
                out.physics_fault,
            ))
        })
    }

    /// `info`'s diagnostics of the last step (`INFO_FIELDS` order).
    fn info(&self) -> Vec<f64> {
        self.lock().env.info().to_vec()
    }
}
