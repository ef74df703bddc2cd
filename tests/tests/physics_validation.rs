//! The simulation against the thesis's analytic models and the acceptance bounds of the core.

use nalgebra::Vector3;
use tripod_env::analysis::pendulum::two_leg_stance;
use tripod_env::physics::RobotState;
use tripod_env::robot::{LINK_NAMES, NUM_LINKS};
use tripod_env::Backend;
use tripod_env::{MassPreset, MotorConfig, RobotConfig, TripodEnv};
use tripod_tests::{
    nominal_joint_angles, rigid_robot_config, run_zero_actions, validation_config_on, BACKENDS,
};

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64;
    (m, v.sqrt())
}

#[test]
fn default_servos_hold_the_standing_pose_for_10_s() {
    for backend in BACKENDS {
        default_servos_hold_the_standing_pose_on(backend);
    }
}

fn default_servos_hold_the_standing_pose_on(backend: Backend) {
    // The default config as a user gets it (sensor noise and reset noise included).
    let mut cfg = tripod_env::EnvConfig::default();
    cfg.sim.backend = backend;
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
        "{backend:?}: start {start:.5} m, max drift {:.2} mm, jitter std {:.3} mm",
        drift * 1e3,
        jitter * 1e3
    );
    assert!(drift < 0.005, "height drifted {drift} m");
    assert!(jitter < 0.001, "height jitter std {jitter} m");
}

#[test]
fn thesis_prototype_motors_cannot_hold_the_pose() {
    for backend in BACKENDS {
        thesis_prototype_motors_cannot_hold_the_pose_on(backend);
    }
}

fn thesis_prototype_motors_cannot_hold_the_pose_on(backend: Backend) {
    // Thesis section 5.5: the prototype's motors (table 3.10) are too weak. Stall torque ~0.5
    // N m, while each hip pitch must hold ~ (m g / 3) * 0.17 m ~ 3.5 N m.
    let mut cfg = validation_config_on(backend);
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
    println!(
        "{backend:?} prototype motors: start {start:.3} m, lowest {lowest:.3} m, fell: {ended}"
    );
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
    for (backend, preset) in BACKENDS.into_iter().flat_map(|b| {
        [MassPreset::Full, MassPreset::SemiSimple, MassPreset::Simple].map(|p| (b, p))
    }) {
        let mut cfg = validation_config_on(backend);
        cfg.robot = RobotConfig::with_mass_preset(preset);
        let weight = cfg.robot.total_mass_kg() * cfg.sim.gravity_m_per_s2;
        let env = settle(cfg, 100);
        let s = env.state().unwrap();
        let sum: f64 = s.foot_normal_force_n.iter().sum();
        println!(
            "{backend:?} {preset:?}: feet {:?} N, sum {sum:.3} N, m g {weight:.3} N",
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

/// Whole-robot mass, centre of mass, and the inertia the backend adds to each link beyond the
/// model's (armature and inertia floor).
fn rigid_body_of(env: &TripodEnv) -> (f64, Vector3<f64>, [[f64; 3]; NUM_LINKS]) {
    let cfg = env.config();
    let params = cfg.physics_params();
    let model = &params.model;
    let q = nominal_joint_angles(cfg);
    // rapier carries the rotor inertia on the links; the reduced backend has it as joint
    // armature, which a rigid (locked) robot does not feel. Both apply the floor.
    let extra: [[f64; 3]; NUM_LINKS] = std::array::from_fn(|l| {
        let sim = params.simulated_inertia_diag_kg_m2(l);
        let own = model.link_inertial(l).inertia_diag_kg_m2;
        [sim[0] - own[0], sim[1] - own[1], sim[2] - own[2]]
    });
    assert_eq!(LINK_NAMES.len(), NUM_LINKS);
    (cfg.robot.total_mass_kg(), model.com_in_base(&q), extra)
}

#[test]
fn two_leg_stance_tips_like_a_rigid_inverted_pendulum() {
    let mut per_backend = Vec::new();
    for backend in BACKENDS {
        let (expected, simulated) = two_leg_tip_times(backend);
        per_backend.push(simulated.clone());
        for ((deg, e), s) in [5, 10, 20].iter().zip(&expected).zip(&simulated) {
            println!(
                "{backend:?} tilt {deg:>2} deg: pendulum {e:.4} s, simulated {s:.4} s, error {:+.2}%",
                (s / e - 1.0) * 100.0
            );
            // 5%: acceptance bound. Expected differences: the joints are held by limit
            // constraints (slightly compliant on rapier), rapier's contacts are soft over a
            // few mm, and the first physics step of the reset is taken with all three feet
            // on the ground.
            assert!(
                (s / e - 1.0).abs() < 0.05,
                "{backend:?} tilt {deg} deg: simulated {s} s vs pendulum {e} s"
            );
        }
    }
    // Sim-to-sim: the two backends within 5% of each other (acceptance bound). They differ
    // by design in one point: rapier carries the rotor inertia on the links (felt even with
    // locked joints, ~2% slower tipping), the reduced backend as joint armature.
    for (k, deg) in [5, 10, 20].iter().enumerate() {
        let (reduced, rapier) = (per_backend[0][k], per_backend[1][k]);
        println!("tilt {deg:>2} deg: reduced {reduced:.4} s, rapier {rapier:.4} s");
        assert!(
            (reduced / rapier - 1.0).abs() < 0.05,
            "tilt {deg}: {reduced} vs {rapier}"
        );
    }
}

/// Tipping times of the rigid robot on legs B and C to 5, 10 and 20 degrees: (pendulum,
/// simulated), s.
pub fn two_leg_tip_times(backend: Backend) -> (Vec<f64>, Vec<f64>) {
    // Joints locked at the nominal pose (limits low = high, ideal-torque mode at zero torque):
    // the robot is one rigid body. Leg A's foot loses its contact; the robot tips about the
    // line through feet B and C.
    let mut cfg = rigid_robot_config(backend); // sampled every 2 ms physics step
    cfg.task.max_tilt_rad = 1.0;
    cfg.contact.leg_collides = [false, true, true];
    let mut env = TripodEnv::new(cfg.clone()).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(0), &mut obs).unwrap();

    // The analytic pendulum (tripod_env::analysis::pendulum) from the same mass distribution
    // and the inertias the backend simulates.
    let (_, _, extra) = rigid_body_of(&env);
    let q = nominal_joint_angles(&cfg);
    let (pendulum, phi0) = two_leg_stance(env.model(), &q, 0, cfg.sim.gravity_m_per_s2, &extra);
    let (l, i_line) = (pendulum.com_distance_m, pendulum.inertia_com_kg_m2);
    let tilts = [5f64, 10.0, 20.0].map(f64::to_radians);
    let expected = pendulum.tip_times(phi0, &tilts);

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
    (expected.to_vec(), simulated)
}

fn drop_bounce(backend: Backend, restitution: f64) -> (f64, f64, f64) {
    // A robot with locked joints dropped level from 5 cm: the three feet hit together.
    let mut cfg = rigid_robot_config(backend);
    cfg.contact.restitution = restitution;
    let mut env = TripodEnv::new(cfg.clone()).unwrap();
    let model = env.model().clone();
    let q = nominal_joint_angles(&cfg);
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
    for (backend, e) in BACKENDS
        .into_iter()
        .flat_map(|b| [0.0, 0.3, 0.5, 0.8, 1.0].map(|e| (b, e)))
    {
        let (before, after, rebound) = drop_bounce(backend, e);
        let ratio = after / -before;
        println!(
            "{backend:?} e = {e}: foot vz before {before:.3} m/s, after the impact step {after:.3} m/s, ratio {ratio:.3}; platform rebound within 20 ms {rebound:.3} m/s"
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
