//! `tripod_env::analysis` for Python: the thesis's analytic models, on numpy arrays.

use nalgebra::{Vector2, Vector3};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tripod_env::analysis::kinematics::{KneeBranch, LegGeometry};
use tripod_env::analysis::motor::{feasibility, Demand};
use tripod_env::analysis::pendulum::two_leg_stance;
use tripod_env::analysis::statics::{level_platform, normal_force_split, three_leg_stance};
use tripod_env::robot::NUM_LINKS;
use tripod_env::{RobotModel, NUM_JOINTS};

use crate::config::parse;
use crate::error::{exc, guard, raise};

/// A length-`N` array from a 1-d numpy array, or a `ShapeError` naming `name`.
pub(crate) fn vec_of<const N: usize>(
    py: Python<'_>,
    a: &PyReadonlyArray1<'_, f64>,
    name: &str,
) -> PyResult<[f64; N]> {
    let v = a.as_array();
    if v.len() != N {
        return Err(raise::<exc::ShapeError>(
            py,
            format!("`{name}` has shape ({},), expected ({N},)", v.len()),
            &[],
        ));
    }
    Ok(std::array::from_fn(|i| v[i]))
}

fn analysis_error(py: Python<'_>, e: impl std::fmt::Display) -> PyErr {
    raise::<exc::AnalysisError>(py, e.to_string(), &[])
}

/// Eq. 3.4: foot position in the leg's mount frame, m.
#[pyfunction]
fn leg_forward_kinematics<'py>(
    py: Python<'py>,
    config_toml: &str,
    q: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let p = LegGeometry::of(&cfg.robot).foot_pos(vec_of::<3>(py, &q, "q")?);
        Ok(PyArray1::from_slice(py, p.as_slice()))
    })
}

/// Eq. 3.6 (corrected): the 3x3 foot Jacobian, row-major.
#[pyfunction]
fn leg_jacobian<'py>(
    py: Python<'py>,
    config_toml: &str,
    q: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let j = LegGeometry::of(&cfg.robot).jacobian(vec_of::<3>(py, &q, "q")?);
        let rows: Vec<Vec<f64>> = (0..3)
            .map(|r| (0..3).map(|c| j[(r, c)]).collect())
            .collect();
        Ok(PyArray2::from_vec2(py, &rows)?)
    })
}

/// Closed-form inverse kinematics on `branch` ("down" or "up"), checked against the config's
/// joint limits when `check_limits`.
#[pyfunction]
#[pyo3(signature = (config_toml, target, branch="down", check_limits=true))]
fn leg_inverse_kinematics<'py>(
    py: Python<'py>,
    config_toml: &str,
    target: PyReadonlyArray1<'py, f64>,
    branch: &str,
    check_limits: bool,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let branch = match branch {
            "down" => KneeBranch::Down,
            "up" => KneeBranch::Up,
            other => {
                return Err(raise::<exc::ConfigError>(
                    py,
                    format!("knee branch {other:?}: must be \"down\" or \"up\""),
                    &[],
                ))
            }
        };
        let t = vec_of::<3>(py, &target, "target")?;
        let q = LegGeometry::of(&cfg.robot)
            .inverse(
                Vector3::from(t),
                branch,
                check_limits.then_some(&cfg.robot.joint_limits),
            )
            .map_err(|e| analysis_error(py, e))?;
        Ok(PyArray1::from_slice(py, &q))
    })
}

/// Eq. 3.9 for any triangle: normal forces of feet at `feet_xy` (3x2) carrying `load_n`
/// with centre of pressure `cop_xy`.
#[pyfunction]
fn split_normal_forces<'py>(
    py: Python<'py>,
    feet_xy: PyReadonlyArray2<'py, f64>,
    cop_xy: PyReadonlyArray1<'py, f64>,
    load_n: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guard(py, || {
        if feet_xy.shape() != [3, 2] {
            return Err(raise::<exc::ShapeError>(
                py,
                format!("`feet_xy` has shape {:?}, expected (3, 2)", feet_xy.shape()),
                &[],
            ));
        }
        let f = feet_xy.as_array();
        let feet = std::array::from_fn(|i| Vector2::new(f[(i, 0)], f[(i, 1)]));
        let c = vec_of::<2>(py, &cop_xy, "cop_xy")?;
        let forces = normal_force_split(feet, Vector2::from(c), load_n)
            .map_err(|e| analysis_error(py, e))?;
        Ok(PyArray1::from_slice(py, &forces))
    })
}

/// Three-leg stance statics at joint angles `q` (9), level platform at `base_height_m`
/// (default: the nominal standing height), yawed by `yaw_rad`, with an external force.
#[pyfunction]
#[pyo3(signature = (config_toml, q, base_height_m=None, yaw_rad=0.0, external_force_n=None, external_point_m=None))]
fn stance_statics<'py>(
    py: Python<'py>,
    config_toml: &str,
    q: PyReadonlyArray1<'py, f64>,
    base_height_m: Option<f64>,
    yaw_rad: f64,
    external_force_n: Option<PyReadonlyArray1<'py, f64>>,
    external_point_m: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let model = RobotModel::new(&cfg.robot);
        let q = vec_of::<NUM_JOINTS>(py, &q, "q")?;
        let h =
            base_height_m.unwrap_or_else(|| model.standing_base_height(cfg.robot.nominal_pose_rad));
        let f = external_force_n
            .map(|a| vec_of::<3>(py, &a, "external_force_n"))
            .transpose()?
            .unwrap_or([0.0; 3]);
        let p = external_point_m
            .map(|a| vec_of::<3>(py, &a, "external_point_m"))
            .transpose()?
            .unwrap_or([0.0; 3]);
        let s = three_leg_stance(
            &model,
            &level_platform(h, yaw_rad),
            &q,
            cfg.sim.gravity_m_per_s2,
            Vector3::from(f),
            Vector3::from(p),
        )
        .map_err(|e| analysis_error(py, e))?;
        let d = PyDict::new(py);
        d.set_item("com_in_world_m", s.com_in_world_m.as_slice().to_vec())?;
        d.set_item("cop_xy_m", s.cop_xy_m.as_slice().to_vec())?;
        d.set_item(
            "feet_xy_m",
            s.feet_xy_m
                .iter()
                .map(|v| v.as_slice().to_vec())
                .collect::<Vec<_>>(),
        )?;
        d.set_item(
            "foot_force_in_world_n",
            s.foot_force_in_world_n
                .iter()
                .map(|v| v.as_slice().to_vec())
                .collect::<Vec<_>>(),
        )?;
        d.set_item("joint_torque_nm", s.joint_torque_nm.to_vec())?;
        d.set_item("support_margin_m", s.support_margin_m)?;
        Ok(d)
    })
}

/// Margin of the config's motor over a torque-speed demand: dict with `margin_nm` (array),
/// `worst_margin_nm`, `worst_time_secs`, `feasible_fraction`, `feasible`.
#[pyfunction]
fn motor_feasibility<'py>(
    py: Python<'py>,
    config_toml: &str,
    time_secs: PyReadonlyArray1<'py, f64>,
    torque_nm: PyReadonlyArray1<'py, f64>,
    speed_rad_per_s: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let (t, tau, w) = (
            time_secs.as_array(),
            torque_nm.as_array(),
            speed_rad_per_s.as_array(),
        );
        if tau.len() != t.len() || w.len() != t.len() {
            return Err(raise::<exc::ShapeError>(
                py,
                "time, torque and speed must have the same length".into(),
                &[],
            ));
        }
        let demand: Vec<Demand> = (0..t.len())
            .map(|k| Demand {
                time_secs: t[k],
                torque_nm: tau[k],
                speed_rad_per_s: w[k],
            })
            .collect();
        let f = feasibility(&cfg.motor, &demand);
        let d = PyDict::new(py);
        d.set_item("margin_nm", PyArray1::from_vec(py, f.margin_nm))?;
        d.set_item("worst_margin_nm", f.worst_margin_nm)?;
        d.set_item("worst_time_secs", f.worst_time_secs)?;
        d.set_item("feasible_fraction", f.feasible_fraction)?;
        d.set_item("feasible", f.feasible)?;
        Ok(d)
    })
}

/// The two-leg pendulum of the config's robot at joint angles `q` without `lifted_leg`
/// (joints held, no extra inertia), and its initial angle.
fn pendulum_of(
    py: Python<'_>,
    cfg: &tripod_env::EnvConfig,
    q: &PyReadonlyArray1<'_, f64>,
    lifted_leg: usize,
) -> PyResult<(tripod_env::analysis::pendulum::RollingPendulum, f64)> {
    if lifted_leg > 2 {
        return Err(raise::<exc::ConfigError>(
            py,
            format!("lifted_leg = {lifted_leg}: must be 0, 1 or 2"),
            &[],
        ));
    }
    let q = vec_of::<NUM_JOINTS>(py, q, "q")?;
    Ok(two_leg_stance(
        &RobotModel::new(&cfg.robot),
        &q,
        lifted_leg,
        cfg.sim.gravity_m_per_s2,
        &[[0.0; 3]; NUM_LINKS],
    ))
}

/// Two-leg stance on all feet but `lifted_leg` at joint angles `q` (joints held): the
/// pendulum's parameters and the times to tilt by each of `tilts_rad` from rest.
#[pyfunction]
fn two_leg_tipping<'py>(
    py: Python<'py>,
    config_toml: &str,
    q: PyReadonlyArray1<'py, f64>,
    lifted_leg: usize,
    tilts_rad: Vec<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let (p, phi0) = pendulum_of(py, &cfg, &q, lifted_leg)?;
        let times = py.detach(|| p.tip_times(phi0, &tilts_rad));
        let d = PyDict::new(py);
        d.set_item("phi0_rad", phi0)?;
        d.set_item("com_distance_m", p.com_distance_m)?;
        d.set_item("inertia_com_kg_m2", p.inertia_com_kg_m2)?;
        d.set_item("mass_kg", p.mass_kg)?;
        d.set_item("tip_times_secs", times)?;
        Ok(d)
    })
}

/// Integrates the two-leg pendulum of `two_leg_tipping` (same config, pose and lifted leg)
/// from `(phi0_rad, phi_dot0)` for `duration_secs` at `dt_secs`, with a perpendicular force
/// `pulse_force_n` on the centre of mass during the first `pulse_secs` (eq. 3.94's f_p,
/// positive tips further). Returns `(time, phi, phi_dot, error_estimate)`.
#[pyfunction]
#[pyo3(signature = (config_toml, q, lifted_leg, phi0_rad, phi_dot0, duration_secs, dt_secs=1e-4, pulse_force_n=0.0, pulse_secs=0.0))]
#[allow(clippy::too_many_arguments)]
fn two_leg_simulate<'py>(
    py: Python<'py>,
    config_toml: &str,
    q: PyReadonlyArray1<'py, f64>,
    lifted_leg: usize,
    phi0_rad: f64,
    phi_dot0: f64,
    duration_secs: f64,
    dt_secs: f64,
    pulse_force_n: f64,
    pulse_secs: f64,
) -> PyResult<Trajectory<'py>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        if !(dt_secs > 0.0 && duration_secs >= 0.0 && duration_secs / dt_secs < 1e8) {
            return Err(raise::<exc::ConfigError>(
                py,
                "need dt_secs > 0 and at most 1e8 steps".into(),
                &[],
            ));
        }
        let (p, _) = pendulum_of(py, &cfg, &q, lifted_leg)?;
        let lever = p.com_distance_m;
        let traj = py.detach(|| {
            p.simulate(phi0_rad, phi_dot0, duration_secs, dt_secs, |t| {
                if t < pulse_secs {
                    pulse_force_n * lever
                } else {
                    0.0
                }
            })
        });
        Ok((
            PyArray1::from_vec(py, traj.time_secs),
            PyArray1::from_vec(py, traj.phi_rad),
            PyArray1::from_vec(py, traj.phi_dot_rad_per_s),
            traj.max_error_estimate_rad,
        ))
    })
}

/// `(time, phi, phi_dot, error_estimate)` of a pendulum run.
type Trajectory<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
);

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(two_leg_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(leg_forward_kinematics, m)?)?;
    m.add_function(wrap_pyfunction!(leg_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(leg_inverse_kinematics, m)?)?;
    m.add_function(wrap_pyfunction!(split_normal_forces, m)?)?;
    m.add_function(wrap_pyfunction!(stance_statics, m)?)?;
    m.add_function(wrap_pyfunction!(motor_feasibility, m)?)?;
    m.add_function(wrap_pyfunction!(two_leg_tipping, m)?)?;
    Ok(())
}
