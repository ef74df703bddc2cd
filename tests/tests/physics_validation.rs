//! The simulation against the thesis's analytic models and the acceptance bounds of the core.

use nalgebra::{Matrix3, Vector3};
use tripod_env::physics::{PhysicsParams, RobotState};
use tripod_env::robot::{JointLimits, LINK_NAMES, NUM_LINKS};
use tripod_env::{ControlMode, MassPreset, MotorConfig, RobotConfig, RobotModel, TripodEnv};
use tripod_tests::{run_zero_actions, validation_config};

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64;
    (m, v.sqrt())
}

#[test]
fn default_servos_hold_the_standing_pose_for_10_s() {
    // The default config as a user gets it (sensor noise and reset noise included).
    let cfg = tripod_env::EnvConfig::default();
    let mut env = TripodEnv::new(cfg).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(7), &mut obs).unwrap();
    let start = env.state().unwrap().world_from_base.translation.z;
    let mut heights = Vec::new();
    run_zero_actions(&mut env, 500, |e| {
        heights.push(e.state().unwrap().world_from_base.translation.z)
    });
    assert_eq!(heights.len(), 500, "the episode ended early");
    let drift = heights
        .iter()
        .map(|h| (h - start).abs())
        .fold(0.0, f64::max);
    // Jitter: std over the last 9 s, after the servos have taken up the load.
    let (_, jitter) = mean_std(&heights[50..]);
    println!(
        "start {start:.5} m, max drift {:.2} mm, jitter std {:.3} mm",
        drift * 1e3,
        jitter * 1e3
    );
    assert!(drift < 0.005, "height drifted {drift} m");
    assert!(jitter < 0.001, "height jitter std {jitter} m");
}

#[test]
fn thesis_prototype_motors_cannot_hold_the_pose() {
    // Thesis section 5.5: the prototype's motors (table 3.10) are too weak. Stall torque ~0.5
    // N m, while each hip pitch must hold ~ (m g / 3) * 0.17 m ~ 3.5 N m.
    let mut cfg = validation_config();
    cfg.motor = MotorConfig::thesis_prototype();
    let mut env = TripodEnv::new(cfg).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(1), &mut obs).unwrap();
    let start = env.state().unwrap().world_from_base.translation.z;
    let mut lowest = start;
    let mut ended = false;
    let mut terms = vec![0.0; env.reward_terms().len()];
    for _ in 0..100 {
        let out = env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
        lowest = lowest.min(env.state().unwrap().world_from_base.translation.z);
        if out.terminated {
            ended = true;
            break;
        }
    }
    println!("prototype motors: start {start:.3} m, lowest {lowest:.3} m, fell: {ended}");
    assert!(start - lowest > 0.05, "sagged only {} m", start - lowest);
}

fn settle(cfg: tripod_env::EnvConfig, steps: usize) -> TripodEnv {
    let mut env = TripodEnv::new(cfg).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(3), &mut obs).unwrap();
    run_zero_actions(&mut env, steps, |_| {});
    env
}

#[test]
fn foot_normal_forces_sum_to_the_weight_for_every_mass_preset() {
    for preset in [MassPreset::Full, MassPreset::SemiSimple, MassPreset::Simple] {
        let mut cfg = validation_config();
        cfg.robot = RobotConfig::with_mass_preset(preset);
        let weight = cfg.robot.total_mass_kg() * cfg.sim.gravity_m_per_s2;
        let env = settle(cfg, 100);
        let s = env.state().unwrap();
        let sum: f64 = s.foot_normal_force_n.iter().sum();
        println!(
            "{preset:?}: feet {:?} N, sum {sum:.3} N, m g {weight:.3} N",
            s.foot_normal_force_n
        );
        // 0.5%: the acceptance bound; at rest the contact impulses balance gravity exactly up
        // to the f32 solver's residual.
        assert!(
            (sum - weight).abs() < 0.005 * weight,
            "{preset:?}: {sum} vs {weight}"
        );
        // Weight cells: at rest each leg carries a third of the platform's weight.
        let platform_weight = env.config().robot.platform.mass_kg * 9.81;
        let loads: f64 = s.leg_load_n.iter().sum();
        assert!(
            (loads - platform_weight).abs() < 0.01 * platform_weight,
            "{preset:?}: loads {loads} vs {platform_weight}"
        );
    }
}

/// Whole-robot mass, centre of mass and inertia tensor about it, from the model and the
/// inertias the backend simulates (armature and inertia floor included).
fn rigid_body_of(env: &TripodEnv) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let cfg = env.config();
    let model = RobotModel::new(&cfg.robot);
    let params = PhysicsParams {
        model: model.clone(),
        contact: cfg.contact.clone(),
        sim: cfg.sim.clone(),
        joint_armature_kg_m2: cfg.motor.reflected_inertia_kg_m2(),
        leg_contact_enabled: [true; 3],
    };
    let q = [0, 1, 2, 0, 1, 2, 0, 1, 2].map(|j| cfg.robot.nominal_pose_rad[j]);
    let com = model.com_in_base(&q);
    let extra: [[f64; 3]; NUM_LINKS] = std::array::from_fn(|l| {
        let sim = params.simulated_inertia_diag_kg_m2(l);
        let own = model.link_inertial(l).inertia_diag_kg_m2;
        [sim[0] - own[0], sim[1] - own[1], sim[2] - own[2]]
    });
    assert_eq!(LINK_NAMES.len(), NUM_LINKS);
    (
        cfg.robot.total_mass_kg(),
        com,
        model.inertia_about_point_in_base(&q, &com, &extra),
    )
}

/// Two-leg stance of a rigid robot as an inverted pendulum rolling on its two spherical feet
/// (thesis eqs. 3.15-3.18 with d fixed, plus the feet's rolling): with phi the angle of the
/// centre of mass from the vertical above the line through the foot centres, l its distance
/// from that line, r the foot radius and I_c the inertia about the line of ground contact,
///   I_c(phi) phi'' - m r l sin(phi) phi'^2 = m g l sin(phi),
///   I_c(phi) = I_line + m ((l sin phi)^2 + (l cos phi + r)^2).
/// Integrated with RK4 at 10 us (error far below the 5% bound). Returns the times at which the
/// platform has tilted by each of `tilts` (rad).
fn pendulum_tip_times(
    m: f64,
    g: f64,
    l: f64,
    r: f64,
    i_line: f64,
    phi0: f64,
    tilts: &[f64],
) -> Vec<f64> {
    let acc = |phi: f64, w: f64| {
        let ic = i_line + m * ((l * phi.sin()).powi(2) + (l * phi.cos() + r).powi(2));
        (m * g * l * phi.sin() + m * r * l * phi.sin() * w * w) / ic
    };
    let (mut phi, mut w, mut t) = (phi0, 0.0f64, 0.0);
    let h = 1e-5;
    let mut out = Vec::new();
    for target in tilts {
        while phi - phi0 < *target {
            let (k1p, k1w) = (w, acc(phi, w));
            let (k2p, k2w) = (
                w + 0.5 * h * k1w,
                acc(phi + 0.5 * h * k1p, w + 0.5 * h * k1w),
            );
            let (k3p, k3w) = (
                w + 0.5 * h * k2w,
                acc(phi + 0.5 * h * k2p, w + 0.5 * h * k2w),
            );
            let (k4p, k4w) = (w + h * k3w, acc(phi + h * k3p, w + h * k3w));
            phi += h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p);
            w += h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w);
            t += h;
        }
        out.push(t);
    }
    out
}

#[test]
fn two_leg_stance_tips_like_a_rigid_inverted_pendulum() {
    // Joints locked at the nominal pose (limits low = high, ideal-torque mode at zero torque):
    // the robot is one rigid body. Leg A's foot loses its contact; the robot tips about the
    // line through feet B and C.
    let mut cfg = validation_config();
    cfg.robot.joint_limits = JointLimits::locked_at(cfg.robot.nominal_pose_rad);
    cfg.motor.mode = ControlMode::Torque;
    cfg.sim.control_decimation = 1; // sample every 2 ms physics step
    cfg.task.max_episode_steps = 100_000;
    cfg.task.max_tilt_rad = 1.0;
    let mut env = TripodEnv::new(cfg.clone()).unwrap();
    env.set_leg_contact_enabled([false, true, true]);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(0), &mut obs).unwrap();

    let (m, com, inertia) = rigid_body_of(&env);
    let model = env.model().clone();
    let pose = cfg.robot.nominal_pose_rad;
    let (pb, pc) = (
        model.foot_pos_in_base(1, pose),
        model.foot_pos_in_base(2, pose),
    );
    let u = (pc - pb).normalize();
    let rel = com - pb;
    let d = rel - u * rel.dot(&u);
    let l = d.norm();
    let phi0 = (d.dot(&Vector3::z()) / l).clamp(-1.0, 1.0).acos();
    let i_line = (u.transpose() * inertia * u)[0];
    let tilts = [5f64, 10.0, 20.0].map(f64::to_radians);
    let expected = pendulum_tip_times(
        m,
        cfg.sim.gravity_m_per_s2,
        l,
        cfg.robot.foot_radius_m,
        i_line,
        phi0,
        &tilts,
    );

    let mut simulated = Vec::new();
    let mut terms = vec![0.0; env.reward_terms().len()];
    let mut prev: Option<(f64, f64)> = None;
    while simulated.len() < tilts.len() {
        let out = env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
        assert!(!out.terminated, "terminated before tilting 20 degrees");
        let s: &RobotState = env.state().unwrap();
        let (t, tilt) = (s.time_secs, s.tilt_rad());
        // Linear interpolation between physics steps for the crossing time.
        let target = tilts[simulated.len()];
        if tilt >= target {
            let (t0, a0) = prev.unwrap_or((0.0, 0.0));
            simulated.push(t0 + (target - a0) / (tilt - a0) * (t - t0));
        }
        prev = Some((t, tilt));
    }
    println!(
        "l = {l:.4} m, phi0 = {:.2} deg, I_line = {i_line:.4} kg m^2",
        phi0.to_degrees()
    );
    for ((deg, e), s) in [5, 10, 20].iter().zip(&expected).zip(&simulated) {
        println!(
            "tilt {deg:>2} deg: pendulum {e:.4} s, simulated {s:.4} s, error {:+.2}%",
            (s / e - 1.0) * 100.0
        );
        // 5%: acceptance bound. Expected differences: the joints are held by limit
        // constraints (slightly compliant), contacts are soft over a few mm, and the first
        // physics step of the reset is taken with all three feet on the ground.
        assert!(
            (s / e - 1.0).abs() < 0.05,
            "tilt {deg} deg: simulated {s} s vs pendulum {e} s"
        );
    }
}

fn drop_bounce(restitution: f64) -> (f64, f64, f64) {
    // A robot with locked joints dropped level from 5 cm: the three feet hit together.
    let mut cfg = validation_config();
    cfg.contact.restitution = restitution;
    cfg.robot.joint_limits = JointLimits::locked_at(cfg.robot.nominal_pose_rad);
    cfg.motor.mode = ControlMode::Torque;
    cfg.sim.control_decimation = 1;
    cfg.task.max_episode_steps = 100_000;
    let mut env = TripodEnv::new(cfg.clone()).unwrap();
    let model = env.model().clone();
    let q = [0, 1, 2, 0, 1, 2, 0, 1, 2].map(|j| cfg.robot.nominal_pose_rad[j]);
    let h = model.standing_base_height(cfg.robot.nominal_pose_rad) + 0.05;
    let init = tripod_env::physics::InitialState {
        world_from_base: nalgebra::Isometry3::translation(0.0, 0.0, h),
        joint_pos_rad: q,
        linvel_in_world_m_per_s: Vector3::zeros(),
    };
    env.reset_to(&init).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    let mut before = 0.0f64;
    for _ in 0..2000 {
        env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
        let s = env.state().unwrap();
        let vz = s.foot_vel_in_world_m_per_s[0].z;
        if s.foot_normal_force_n.iter().any(|f| *f > 0.0) {
            // The impact step: the contact impulse acted. Then the largest rebound of the whole
            // robot over the next 20 ms, for the record.
            let mut rebound = vz;
            for _ in 0..10 {
                env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
                rebound = rebound.max(env.state().unwrap().base_linvel_in_world_m_per_s.z);
            }
            return (before, vz, rebound);
        }
        before = vz;
    }
    panic!("the robot never touched down");
}

#[test]
fn drop_test_bounce_follows_the_restitution() {
    for e in [0.0, 0.3, 0.5, 0.8, 1.0] {
        let (before, after, rebound) = drop_bounce(e);
        let ratio = after / -before;
        println!(
            "e = {e}: foot vz before {before:.3} m/s, after the impact step {after:.3} m/s, ratio {ratio:.3}; platform rebound within 20 ms {rebound:.3} m/s"
        );
        assert!(before < -0.9, "impact speed {before}");
        // The impact law v+ = -e v- (eq. 2.16) at the foot, over the step in which the contact
        // impulse acts: within 10% of e (absolute 0.05 for e = 0). The platform's later
        // rebound (~0.2 m/s even at e = 0) is the leg chain's compliance under the 700 N
        // impact, which a rigid-body impact model does not have; it is printed, not bounded.
        if e == 0.0 {
            assert!(ratio.abs() < 0.05, "e = 0: ratio {ratio}");
        } else {
            assert!((ratio / e - 1.0).abs() < 0.1, "e = {e}: ratio {ratio}");
        }
    }
}
