//! The reduced-coordinate backend: energy, the impact map's laws, Coulomb friction, and
//! agreement with the rapier backend (issue: a reduced-coordinate physics backend).

// Legs, joints and envs index several parallel arrays at once; an index reads best there.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use tripod_env::physics::reduced::dynamics::VecV;
use tripod_env::physics::reduced::ReducedBackend;
use tripod_env::physics::{InitialState, JointDrive, PhysicsBackend, StateDetail};
use tripod_env::robot::JointLimits;
use tripod_env::{Backend, EnvConfig, RobotModel, TripodEnv, NUM_JOINTS};
use tripod_tests::{nominal_joint_angles, rigid_robot_config, validation_config};

#[test]
fn energy_is_conserved_in_free_flight() {
    // No gravity, no friction, motors off (zero drive), feet far from any ground, joint
    // limits out of reach: the tumbling, flailing robot conserves its kinetic energy. The
    // acceptance bound is 0.1% over 10 s at the default 2 ms step. Zero gravity isolates the
    // articulated dynamics: in a 10 s free fall the exactly integrable translation would
    // dominate the energy and hide any drift.
    let mut cfg = validation_config();
    cfg.sim.gravity_m_per_s2 = 0.0;
    cfg.robot.joint_limits = JointLimits {
        hip_yaw_rad: [-1e3, 1e3],
        hip_pitch_rad: [-1e3, 1e3],
        knee_rad: [-1e3, 1e3],
    };
    let params = cfg.physics_params();
    let q = nominal_joint_angles(&cfg);
    let init = InitialState {
        world_from_base: Isometry3::translation(0.0, 0.0, 10.0),
        joint_pos_rad: q,
        linvel_in_world_m_per_s: Vector3::zeros(),
    };
    let mut backend = ReducedBackend::new(&params, &init);
    // Brisk motion: ~1.3 rad/s of platform spin, 0-4 rad/s at the joints. Measured drift:
    // 0.04% (the integrator is drift-kick-drift with the bias at the mean velocity; plain
    // semi-implicit Euler drifted 26% here).
    let mut v = VecV::zeros();
    v[0] = 0.2;
    v[3] = 0.5;
    v[4] = -0.7;
    v[5] = 1.0;
    for j in 0..NUM_JOINTS {
        v[6 + j] = 2.0 + 2.0 * ((j as f64) * 1.3).sin();
    }
    backend.set_generalized_state(&init.world_from_base, &q, &v);
    let e0 = backend.energy_j();
    let drive = JointDrive::default();
    let steps = (10.0 / cfg.sim.physics_dt_secs).round() as usize;
    let mut worst = 0.0f64;
    for _ in 0..steps {
        backend.step(&drive, None);
        worst = worst.max((backend.energy_j() - e0).abs());
    }
    println!(
        "kinetic energy {e0:.4} J, largest drift over 10 s {:.2e} J ({:.4}%)",
        worst,
        worst / e0 * 100.0
    );
    assert!(worst < 1e-3 * e0, "energy drifted by {worst} J of {e0} J");
}

#[test]
fn motor_loop_detail_changes_no_state_the_env_reads() {
    // The env steps the physics with StateDetail::MotorLoop except for the last two steps of
    // each control step. The dynamics must not depend on it: at every control boundary the
    // whole state (leg loads' finite difference included) equals, bit for bit, that of a
    // backend that kept every field up to date, through stance, impacts and lift-off.
    let cfg = validation_config();
    let params = cfg.physics_params();
    let q = nominal_joint_angles(&cfg);
    let init = InitialState {
        world_from_base: Isometry3::translation(0.0, 0.0, 0.02),
        joint_pos_rad: q,
        linvel_in_world_m_per_s: Vector3::new(0.1, 0.0, -0.3),
    };
    let probe = ReducedBackend::new(&params, &init);
    // Drop from just above standing height: the feet at 1 cm.
    let lowest = probe
        .state()
        .foot_pos_in_world_m
        .iter()
        .map(|p| p.z)
        .fold(f64::MAX, f64::min);
    let init = InitialState {
        world_from_base: Isometry3::translation(0.0, 0.0, 0.02 - lowest + 0.01),
        ..init
    };
    let mut full = ReducedBackend::new(&params, &init);
    let mut lean = ReducedBackend::new(&params, &init);
    let decimation = cfg.sim.control_decimation;
    let (mut loaded, mut airborne) = (0, 0);
    for control in 0..300 {
        for k in 0..decimation {
            // Torques that rock the legs: feet land, slide and lift.
            let t = (control * decimation + k) as f64 * cfg.sim.physics_dt_secs;
            let drive = JointDrive {
                torque_nm: std::array::from_fn(|j| 1.5 * (7.0 * t + j as f64).sin()),
                damping_nm_s_per_rad: [0.05; NUM_JOINTS],
            };
            lean.set_state_detail(StateDetail::within_control_step(k, decimation));
            full.step(&drive, None);
            lean.step(&drive, None);
            let (a, b) = (full.state(), lean.state());
            // The motor loop's fields are exact at every physics step.
            assert_eq!(a.joint_pos_rad, b.joint_pos_rad);
            assert_eq!(a.joint_vel_rad_per_s, b.joint_vel_rad_per_s);
            assert_eq!(a.world_from_base, b.world_from_base);
            assert_eq!(
                a.base_linvel_in_world_m_per_s,
                b.base_linvel_in_world_m_per_s
            );
            assert_eq!(
                a.base_angvel_in_world_rad_per_s,
                b.base_angvel_in_world_rad_per_s
            );
            assert_eq!(a.foot_normal_force_n, b.foot_normal_force_n);
            for f in a.foot_normal_force_n {
                if f > 0.0 {
                    loaded += 1;
                } else {
                    airborne += 1;
                }
            }
        }
        assert_eq!(full.state(), lean.state(), "control step {control}");
    }
    // Both contact states occurred (feet loaded, and feet in the air).
    assert!(
        loaded > 100 && airborne > 100,
        "{loaded} loaded, {airborne} airborne foot-steps"
    );
}

/// A random pre-impact state: the platform near standing height, tilted a little, joints
/// near the nominal pose, a random velocity that brings foot `touching` down.
fn impact_state(
    backend: &mut ReducedBackend,
    cfg: &EnvConfig,
    tilt: [f64; 2],
    dq: [f64; NUM_JOINTS],
    v: [f64; 15],
) {
    let model = RobotModel::new(&cfg.robot);
    let h = model.standing_base_height(cfg.robot.nominal_pose_rad);
    let pose = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, h),
        UnitQuaternion::from_euler_angles(tilt[0], tilt[1], 0.0),
    );
    let q: [f64; NUM_JOINTS] = std::array::from_fn(|j| nominal_joint_angles(cfg)[j] + dq[j]);
    backend.set_generalized_state(&pose, &q, &VecV::from_column_slice(&v));
}

/// An orthonormal basis of the null space of `j` (k x 15), as columns.
fn null_space(j: &DMatrix<f64>) -> DMatrix<f64> {
    let padded = DMatrix::from_fn(15, 15, |r, c| if r < j.nrows() { j[(r, c)] } else { 0.0 });
    let svd = nalgebra::SVD::new(padded, false, true);
    let vt = svd.v_t.unwrap();
    let largest = svd.singular_values.max();
    let mut order: Vec<usize> = (0..15).collect();
    order.sort_by(|a, b| svd.singular_values[*b].total_cmp(&svd.singular_values[*a]));
    let rank = order
        .iter()
        .filter(|i| svd.singular_values[**i] > 1e-10 * largest)
        .count();
    DMatrix::from_fn(15, 15 - rank, |r, c| vt[(order[rank + c], r)])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn impact_map_obeys_the_impact_laws(
        tilt in prop::array::uniform2(-0.1f64..0.1),
        dq in prop::array::uniform9(-0.2f64..0.2),
        v in prop::array::uniform15(-1.0f64..1.0),
        stance_mask in 0u8..8,
        touching in 0usize..3,
        restitution in 0.0f64..=1.0,
    ) {
        let cfg = validation_config();
        let params = cfg.physics_params();
        let init = InitialState {
            world_from_base: Isometry3::identity(),
            joint_pos_rad: nominal_joint_angles(&cfg),
            linvel_in_world_m_per_s: Vector3::zeros(),
        };
        let mut backend = ReducedBackend::new(&params, &init);
        impact_state(&mut backend, &cfg, tilt, dq, v);
        let stance: [bool; 3] = std::array::from_fn(|l| stance_mask & (1 << l) != 0 && l != touching);
        // Feet already in stance are at rest: project the random velocity onto the motions
        // that keep them still.
        let stance_legs: Vec<usize> = (0..3).filter(|l| stance[*l]).collect();
        if !stance_legs.is_empty() {
            let jac = DMatrix::from_fn(3 * stance_legs.len(), 15, |r, c| {
                backend.foot_jacobian(stance_legs[r / 3])[(r % 3, c)]
            });
            let n = null_space(&jac);
            let v0 = DMatrix::from_column_slice(15, 1, backend.generalized_velocity().as_slice());
            let projected = &n * (n.transpose() * v0);
            let pose = backend.state().world_from_base;
            let q = backend.state().joint_pos_rad;
            backend.set_generalized_state(&pose, &q, &VecV::from_column_slice(projected.as_slice()));
        }
        let v_minus = *backend.generalized_velocity();
        let touching_jac = backend.foot_jacobian(touching);
        // Only a foot that approaches the ground has an impact.
        prop_assume!((touching_jac.row(2) * v_minus)[0] < -1e-3);
        // The non-slip impact model has no consistent answer when stopping the foot's
        // tangential motion needs a pulling normal impulse (a Painleve-type case); those
        // states are outside the model.
        let out = backend.impact_map(stance, touching, restitution);
        prop_assume!(out.is_some());
        let out = out.unwrap();
        let m = backend.mass_matrix();
        let dv = out.v_plus - v_minus;

        // 1. The touching foot (in contact after the impact by construction) rebounds with
        //    -e times its velocity: eq. 2.22's constraint row, to 1e-9 m/s.
        prop_assert!(out.stance[touching]);
        for leg in 0..3 {
            if out.stance[leg] {
                let jac = backend.foot_jacobian(leg);
                let after = jac * out.v_plus;
                let before = jac * v_minus;
                prop_assert!((after + restitution * before).norm() < 1e-9,
                    "foot {leg}: {after} vs -e {before}");
            } else if stance[leg] {
                // A stance foot that was let go must separate (table 3.8's transitions).
                let vz = (backend.foot_jacobian(leg).row(2) * out.v_plus)[0];
                prop_assert!(vz >= -1e-9, "released foot {leg} moves down at {vz}");
            }
            if out.stance[leg] {
                prop_assert!(out.impulse_ns[leg].z >= -1e-12, "foot {leg} pulls");
            }
        }

        // 2. Momentum is conserved along every direction the impact does not constrain: the
        //    impulse M dv lies in the range of J^T, so delta^T M dv = 0 for delta in null(J).
        let legs: Vec<usize> = (0..3).filter(|l| out.stance[*l]).collect();
        let jac = DMatrix::from_fn(3 * legs.len(), 15, |r, c| {
            backend.foot_jacobian(legs[r / 3])[(r % 3, c)]
        });
        let impulse = DMatrix::from_column_slice(15, 1, (m * dv).as_slice());
        let along_free = null_space(&jac).transpose() * &impulse;
        prop_assert!(along_free.norm() < 1e-9 * (1.0 + impulse.norm()),
            "momentum changed along unconstrained directions: {}", along_free.norm());

        // 3. No energy is created for e <= 1 (and exactly kept for e = 1 only if nothing was
        //    released): KE+ <= KE-.
        let ke = |v: &VecV| 0.5 * v.dot(&(m * v));
        prop_assert!(ke(&out.v_plus) <= ke(&v_minus) * (1.0 + 1e-12) + 1e-15,
            "energy rose from {} to {}", ke(&v_minus), ke(&out.v_plus));
    }
}

/// Slides the locked-joint robot at 1 m/s; returns (distance to stop, time to stop).
fn slide(backend: Backend, mu: f64) -> (f64, f64) {
    let mut cfg = rigid_robot_config(backend);
    cfg.contact.friction_coefficient = mu;
    let mut env = TripodEnv::new(cfg.clone()).unwrap();
    let h = env.model().standing_base_height(cfg.robot.nominal_pose_rad);
    let init = InitialState {
        world_from_base: Isometry3::translation(0.0, 0.0, h),
        joint_pos_rad: nominal_joint_angles(&cfg),
        linvel_in_world_m_per_s: Vector3::new(1.0, 0.0, 0.0),
    };
    env.reset_to(&init).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    let mut stop = f64::NAN;
    for _ in 0..400 {
        env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
        let s = env.state().unwrap();
        if stop.is_nan() && s.base_linvel_in_world_m_per_s.x < 1e-6 {
            stop = s.time_secs;
        }
    }
    (env.state().unwrap().world_from_base.translation.x, stop)
}

#[test]
fn sliding_robot_stops_as_coulomb_friction_says() {
    // A rigid robot sliding on three feet: total friction mu m g whatever the load split, so
    // it stops after v^2 / (2 mu g) in v / (mu g).
    for mu in [0.3, 1.0] {
        let (x_theory, t_theory) = (1.0 / (2.0 * mu * 9.81), 1.0 / (mu * 9.81));
        let (x_reduced, t_reduced) = slide(Backend::Reduced, mu);
        let (x_rapier, t_rapier) = slide(Backend::Rapier, mu);
        println!(
            "mu {mu}: theory {x_theory:.4} m in {t_theory:.4} s; reduced {x_reduced:.4} m in \
             {t_reduced:.4} s; rapier {x_rapier:.4} m in {t_rapier:.4} s"
        );
        // 2%: one 2 ms step of the ~0.1 s stop is 2% (the velocity-level friction impulse
        // acts on the end-of-step velocity), the distance to half of that.
        assert!(
            (x_reduced / x_theory - 1.0).abs() < 0.02,
            "reduced slid {x_reduced} m"
        );
        assert!(
            (t_reduced / t_theory - 1.0).abs() < 0.03,
            "reduced stopped at {t_reduced} s"
        );
        // rapier's f32 friction is weaker (measured +8% distance at mu 0.3, +15% at mu 1);
        // bounded loosely so a regression still shows.
        assert!(
            (x_rapier / x_theory - 1.0).abs() < 0.25,
            "rapier slid {x_rapier} m"
        );
    }
}
