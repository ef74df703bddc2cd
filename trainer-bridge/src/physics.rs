//! `tripod_env::physics` for Python: the reduced-coordinate backend's model and dynamics
//! terms, so independent rigid-body libraries (Pinocchio in the tests) can check them.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tripod_env::physics::reduced::dynamics::{MassFactor, VecV, NV};
use tripod_env::physics::reduced::tree_model;
use tripod_env::physics::PhysicsParams;
use tripod_env::robot::LINK_NAMES;
use tripod_env::NUM_JOINTS;

use crate::analysis::vec_of;
use crate::config::parse;
use crate::error::{exc, guard, raise};

fn params_of(py: Python<'_>, config_toml: &str) -> PyResult<PhysicsParams> {
    Ok(parse(py, config_toml)?.physics_params())
}

/// The kinematic tree as plain data: per body (platform first) its name, parent (-1 for the
/// platform), joint placement in the parent (translation, quaternion xyzw), joint axis,
/// mass, centre of mass and rotational inertia about it; joint armature; gravity.
#[pyfunction]
fn reduced_model<'py>(py: Python<'py>, config_toml: &str) -> PyResult<Bound<'py, PyDict>> {
    guard(py, || {
        let tree = tree_model(&params_of(py, config_toml)?);
        let bodies = PyList::empty(py);
        for (link, name) in LINK_NAMES.iter().enumerate() {
            let d = PyDict::new(py);
            let inertia = &tree.inertia[link];
            d.set_item("name", *name)?;
            d.set_item("mass_kg", inertia.mass_kg)?;
            let com = inertia.first_moment_kg_m / inertia.mass_kg;
            d.set_item("com_m", PyArray1::from_slice(py, com.as_slice()))?;
            let i = inertia.inertia_about_com();
            d.set_item(
                "inertia_about_com_kg_m2",
                PyArray2::from_vec2(
                    py,
                    &(0..3)
                        .map(|r| (0..3).map(|c| i[(r, c)]).collect())
                        .collect::<Vec<Vec<f64>>>(),
                )?,
            )?;
            if link == 0 {
                d.set_item("parent", -1)?;
            } else {
                let j = link - 1;
                let parent = tripod_env::physics::reduced::dynamics::parent_of(link) as i64;
                d.set_item("parent", parent)?;
                let p = &tree.joint_placement[j];
                d.set_item(
                    "placement_translation_m",
                    PyArray1::from_slice(py, p.translation.vector.as_slice()),
                )?;
                let q = p.rotation.quaternion();
                d.set_item(
                    "placement_quaternion_xyzw",
                    PyArray1::from_slice(py, &[q.i, q.j, q.k, q.w]),
                )?;
                d.set_item(
                    "axis",
                    PyArray1::from_slice(py, tree.joint_axis[j].as_slice()),
                )?;
            }
            bodies.append(d)?;
        }
        let out = PyDict::new(py);
        out.set_item("bodies", bodies)?;
        out.set_item(
            "armature_kg_m2",
            PyArray1::from_slice(py, &tree.armature_kg_m2),
        )?;
        out.set_item("gravity_m_per_s2", tree.gravity_m_per_s2)?;
        Ok(out)
    })
}

/// Mass matrix `M` (15 x 15), bias `h = C v + g` (15) and forward dynamics
/// `qdd = M^-1 (tau - h)` (15) at a state: `base_pose` is position then quaternion xyzw,
/// `v` the platform's body-frame linear and angular velocity then the joint rates
/// (Pinocchio's free-flyer convention).
#[pyfunction]
fn reduced_dynamics<'py>(
    py: Python<'py>,
    config_toml: &str,
    base_pose: PyReadonlyArray1<'py, f64>,
    q: PyReadonlyArray1<'py, f64>,
    v: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray1<'py, f64>,
) -> PyResult<DynamicsTerms<'py>> {
    guard(py, || {
        let tree = tree_model(&params_of(py, config_toml)?);
        let pose = vec_of::<7>(py, &base_pose, "base_pose")?;
        let q = vec_of::<NUM_JOINTS>(py, &q, "q")?;
        let v = VecV::from(vec_of::<NV>(py, &v, "v")?);
        let tau = VecV::from(vec_of::<NV>(py, &tau, "tau")?);
        let world_from_base = Isometry3::from_parts(
            Translation3::new(pose[0], pose[1], pose[2]),
            UnitQuaternion::new_normalize(Quaternion::new(pose[6], pose[3], pose[4], pose[5])),
        );
        let kin = tree.kinematics(&world_from_base, &q, &v);
        let m = tree.mass_matrix(&kin);
        let h = tree.inverse_dynamics(&kin, &v, &VecV::zeros());
        let factor = MassFactor::new(&m, &[0.0; NUM_JOINTS]).ok_or_else(|| {
            raise::<exc::AnalysisError>(
                py,
                "the mass matrix is not positive definite".to_string(),
                &[],
            )
        })?;
        let qdd = factor.solve(&(tau - h));
        let rows: Vec<Vec<f64>> = (0..NV)
            .map(|r| (0..NV).map(|c| m[(r, c)]).collect())
            .collect();
        Ok((
            PyArray2::from_vec2(py, &rows)?,
            PyArray1::from_slice(py, h.as_slice()),
            PyArray1::from_slice(py, qdd.as_slice()),
        ))
    })
}

/// `(M, h, qdd)` of [`reduced_dynamics`].
type DynamicsTerms<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(reduced_model, m)?)?;
    m.add_function(wrap_pyfunction!(reduced_dynamics, m)?)?;
    Ok(())
}
