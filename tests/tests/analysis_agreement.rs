//! The simulation against the analytic oracles of `tripod_env::analysis` (issue: the thesis's
//! models as executable oracles). Tolerances are stated and explained at each assertion.

// Legs, joints and envs index several parallel arrays at once; an index reads best there.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Point3, Vector3};
use tripod_env::analysis::kinematics::{KneeBranch, LegGeometry};
use tripod_env::analysis::statics::three_leg_stance;
use tripod_env::motor::{Motor, MotorCommand};
use tripod_env::Backend;
use tripod_env::{EnvConfig, MassPreset, RobotConfig, TripodEnv, NUM_JOINTS};
use tripod_tests::{validation_config, validation_config_on, BACKENDS};

/// rapier's solver settings for the static comparisons (substeps, PGS sweeps per substep,
/// stabilisation sweeps): its Gauss-Seidel joint solver converges slowly on the closed
/// stance loop (see below).
const RAPIER_SOLVER: (usize, usize, usize) = (60, 8, 2);

/// Runs `env` with constant `action` for `settle` control steps, then averages the state over
/// `average` more: (world_from_base, joint angles, foot normal forces, motor torques).
fn settled_stance(
    env: &mut TripodEnv,
    action: &[f32; NUM_JOINTS],
    settle: usize,
    average: usize,
) -> (
    Isometry3<f64>,
    [f64; NUM_JOINTS],
    [f64; 3],
    [f64; NUM_JOINTS],
) {
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    env.reset(Some(0), &mut obs).unwrap();
    let cfg = env.config().clone();
    let motor = Motor::new(&cfg.motor, 1.0);
    let targets: [f64; NUM_JOINTS] = std::array::from_fn(|j| {
        cfg.robot.nominal_pose_rad[j % 3] + action[j] as f64 * cfg.motor.position_action_scale_rad
    });
    let (mut q, mut forces, mut torques) = ([0.0; NUM_JOINTS], [0.0; 3], [0.0; NUM_JOINTS]);
    let mut pose = Isometry3::identity();
    for k in 0..settle + average {
        let out = env.step(action, &mut obs, &mut terms).unwrap();
        assert!(!out.terminated, "fell while settling");
        if k < settle {
            continue;
        }
        let s = env.state().unwrap();
        pose = s.world_from_base;
        for j in 0..NUM_JOINTS {
            q[j] += s.joint_pos_rad[j] / average as f64;
            let m = motor.output(
                MotorCommand::Position(targets[j]),
                s.joint_pos_rad[j],
                s.joint_vel_rad_per_s[j],
            );
            torques[j] += m.torque_nm / average as f64;
        }
        for leg in 0..3 {
            forces[leg] += s.foot_normal_force_n[leg] / average as f64;
        }
    }
    (pose, q, forces, torques)
}

#[test]
fn three_leg_stance_forces_and_holding_torques_match_statics() {
    // Frictionless ground: the thesis's stance model has vertical foot forces only (eq. 3.9);
    // with friction the horizontal forces are statically indeterminate (they depend on how
    // the robot settled), and the joint torques with them. Position servos hold the pose, so
    // the robot stands without friction; the analytic side uses the settled (slightly
    // sagged) joint angles and platform pose the simulation reached.
    //
    // rapier's solver: 60 substeps x 8 PGS sweeps, not the default 6 x 1. The stance is a
    // closed loop (three legs through the ground) and rapier's Gauss-Seidel joint solver
    // leaves it unconverged with few sweeps: measured on the nominal pose, frictionless,
    // the pitch motors of legs B and C (solved after leg A) hold 4.5 N m at 6 x 1, 2.9 at
    // 30 x 1, 2.45 at 120 x 1 (2.3% high), and 2.39 at 60 x 8, against 2.39 from statics.
    // Normal forces are right at any setting. So this test checks the physics at
    // convergence; the default trades static torque accuracy for speed.
    let poses: [(&str, [f32; NUM_JOINTS]); 3] = [
        ("nominal", [0.0; NUM_JOINTS]),
        (
            "crouched",
            [0.0, 0.25, -0.2, 0.0, 0.25, -0.2, 0.0, 0.25, -0.2],
        ),
        (
            "asymmetric",
            [0.3, -0.2, 0.1, -0.2, 0.15, -0.1, 0.1, 0.05, 0.2],
        ),
    ];
    let mut settled = Vec::new();
    for (backend, preset) in BACKENDS.into_iter().flat_map(|b| {
        [MassPreset::Full, MassPreset::SemiSimple, MassPreset::Simple].map(|p| (b, p))
    }) {
        for (name, action) in &poses {
            let mut cfg: EnvConfig = validation_config_on(backend);
            cfg.robot = RobotConfig::with_mass_preset(preset);
            cfg.contact.friction_coefficient = 0.0;
            // rapier only (the reduced backend solves its contacts exactly).
            (
                cfg.sim.rapier.substeps,
                cfg.sim.rapier.pgs_iterations,
                cfg.sim.rapier.stabilization_iterations,
            ) = RAPIER_SOLVER;
            let mut env = TripodEnv::new(cfg.clone()).unwrap();
            let (pose, q, sim_forces, sim_torques) = settled_stance(&mut env, action, 75, 25);
            settled.push((backend, preset, *name, sim_forces, sim_torques));
            let g = cfg.sim.gravity_m_per_s2;
            let ana = three_leg_stance(
                env.model(),
                &pose,
                &q,
                g,
                Vector3::zeros(),
                Vector3::zeros(),
            )
            .unwrap();
            let weight = cfg.robot.total_mass_kg() * g;
            println!(
                "{backend:?} {preset:?} {name}: feet sim {sim_forces:.3?} N, analytic {:.3?} N",
                ana.foot_force_in_world_n.map(|f| f.z)
            );
            for leg in 0..3 {
                // 2% of the mean foot load: the acceptance bound. Residuals: the f32 contact
                // solver, the soft contact's mm-scale penetration moving the contact point.
                let err = (sim_forces[leg] - ana.foot_force_in_world_n[leg].z).abs();
                assert!(
                    err < 0.02 * weight / 3.0,
                    "{backend:?} {preset:?} {name} foot {leg}: {err} N"
                );
            }
            println!(
                "  torques sim {sim_torques:.3?}\n  analytic  {:.3?}",
                ana.joint_torque_nm
            );
            for j in 0..NUM_JOINTS {
                // 2% of the torque (acceptance bound), or of half the largest torque of that
                // leg where a joint holds almost nothing (hip yaw by symmetry, a knee whose
                // shank is near vertical): there 2% of a near-zero value is below the
                // solver's residual and says nothing about the model.
                let leg = j / 3;
                let largest = ana.joint_torque_nm[3 * leg..3 * leg + 3]
                    .iter()
                    .fold(0.0f64, |a, t| a.max(t.abs()));
                let err = (sim_torques[j] - ana.joint_torque_nm[j]).abs();
                let scale = ana.joint_torque_nm[j].abs().max(0.5 * largest);
                assert!(
                    err < 0.02 * scale,
                    "{backend:?} {preset:?} {name} joint {j}: sim {} vs {}",
                    sim_torques[j],
                    ana.joint_torque_nm[j]
                );
            }
        }
    }
    // Sim-to-sim: the reduced backend against rapier, forces within 2% of the mean foot
    // load and holding torques within 2% (of the torque, or of half its leg's largest where
    // a joint holds almost nothing): the acceptance bounds. Measured: torques within 0.9%,
    // the worst a near-unloaded knee of the semi-simple preset's light leg.
    let reduced: Vec<_> = settled.iter().filter(|s| s.0 == Backend::Reduced).collect();
    let rapier: Vec<_> = settled.iter().filter(|s| s.0 == Backend::Rapier).collect();
    for (a, b) in reduced.iter().zip(&rapier) {
        assert_eq!((a.1, a.2), (b.1, b.2));
        let weight = RobotConfig::with_mass_preset(a.1).total_mass_kg() * 9.81;
        for leg in 0..3 {
            let err = (a.3[leg] - b.3[leg]).abs();
            assert!(
                err < 0.02 * weight / 3.0,
                "{:?} {} foot {leg}: {err} N",
                a.1,
                a.2
            );
        }
        let mut worst = 0.0f64;
        for j in 0..NUM_JOINTS {
            let leg = j / 3;
            let largest = a.4[3 * leg..3 * leg + 3]
                .iter()
                .fold(0.0f64, |m, t| m.max(t.abs()));
            let scale = a.4[j].abs().max(0.5 * largest);
            let rel = (a.4[j] - b.4[j]).abs() / scale;
            worst = worst.max(rel);
            assert!(
                rel < 0.02,
                "{:?} {} joint {j}: reduced {} vs rapier {}",
                a.1,
                a.2,
                a.4[j],
                b.4[j]
            );
        }
        println!(
            "{:?} {}: largest torque difference reduced vs rapier {:.2}%",
            a.1,
            a.2,
            worst * 100.0
        );
    }
}

#[test]
fn straight_line_foot_path_is_tracked_within_5_mm() {
    // Leg A's foot draws a 6 cm straight line in 1 s with the robot weightless and its feet
    // out of contact ("in the air"): the position servos execute the IK joint trajectory.
    // The foot is measured in leg A's mount frame from the simulated bodies, not from FK.
    let mut cfg = validation_config();
    cfg.sim.gravity_m_per_s2 = 0.0;
    cfg.task.max_episode_steps = 10_000;
    cfg.contact.leg_collides = [false; 3];
    let mut env = TripodEnv::new(cfg.clone()).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    env.reset(Some(0), &mut obs).unwrap();
    let geo = LegGeometry::of(&cfg.robot);
    let start = geo.foot_pos(cfg.robot.nominal_pose_rad);
    let end = start + Vector3::new(0.04, 0.03, 0.03);
    let dt = cfg.sim.control_dt_secs();
    let path = geo
        .straight_line(
            start,
            end,
            1.0,
            dt,
            KneeBranch::Down,
            Some(&cfg.robot.joint_limits),
        )
        .unwrap();
    let scale = cfg.motor.position_action_scale_rad;
    let mut worst = 0.0f64;
    for k in 0..path.len() + 10 {
        // Command the next sample (the servo needs a step to get there).
        let target = path[(k + 1).min(path.len() - 1)].joint_pos_rad;
        let mut action = [0.0f32; NUM_JOINTS];
        for j in 0..3 {
            action[j] = ((target[j] - cfg.robot.nominal_pose_rad[j]) / scale) as f32;
        }
        env.step(&action, &mut obs, &mut terms).unwrap();
        let s = env.state().unwrap();
        let world_from_mount = s.world_from_base * env.model().mount_in_base(0);
        let foot = world_from_mount.inverse() * Point3::from(s.foot_pos_in_world_m[0]);
        let desired = path[(k + 1).min(path.len() - 1)].foot_pos_m;
        worst = worst.max((foot.coords - desired).norm());
    }
    println!("straight line: worst tracking error {:.2} mm", worst * 1e3);
    // 5 mm: the acceptance bound; the servo's lag at 6 cm/s and the joint constraints'
    // compliance are each well under a millimetre.
    assert!(worst < 0.005, "worst error {worst} m");
}
