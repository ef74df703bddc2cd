//! What each observation block means, read through the env's own layout (the one path the
//! simulation and the robot share): at rest gravity points down in the base frame, the legs'
//! weight cells carry the platform's weight, every foot is in contact, the joint block is the
//! offset from the nominal pose, and `last_action` is the action just applied.

use tripod_env::observation::ObservationLayout;
use tripod_env::{EnvConfig, TaskKind, TripodEnv, NUM_JOINTS};
use tripod_tests::{validation_config_on, BACKENDS};

fn block<'a>(layout: &ObservationLayout, obs: &'a [f32], name: &str) -> &'a [f32] {
    let b = layout
        .block(name)
        .unwrap_or_else(|| panic!("no block {name}"));
    &obs[b.offset..b.offset + b.size]
}

fn standing_env(cfg: EnvConfig) -> (TripodEnv, Vec<f32>, Vec<f32>) {
    let mut env = TripodEnv::new(cfg).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let terms = vec![0.0; env.reward_terms().len()];
    env.reset(Some(3), &mut obs).unwrap();
    (env, obs, terms)
}

#[test]
fn at_rest_gravity_points_down_and_the_legs_carry_the_platform() {
    for backend in BACKENDS {
        let mut cfg = validation_config_on(backend);
        cfg.task.kind = TaskKind::Walk;
        let g = cfg.sim.gravity_m_per_s2;
        let platform_weight_n = cfg.robot.platform.mass_kg * g;
        let (mut env, mut obs, mut terms) = standing_env(cfg);
        for _ in 0..100 {
            env.step(&[0.0; NUM_JOINTS], &mut obs, &mut terms).unwrap();
        }
        let layout = env.observation_layout().clone();
        let gravity = block(&layout, &obs, "imu_gravity_in_base");
        let want = [0.0, 0.0, -1.0];
        for (k, (x, y)) in gravity.iter().zip(want).enumerate() {
            assert!(
                (x - y).abs() < 0.01,
                "{backend:?}: gravity[{k}] = {x}, expected {y}"
            );
        }
        let loads: f32 = block(&layout, &obs, "leg_load").iter().sum();
        let err = (f64::from(loads) - platform_weight_n).abs() / platform_weight_n;
        assert!(
            err < 0.02,
            "{backend:?}: leg loads sum to {loads} N, the platform weighs {platform_weight_n} N"
        );
        assert_eq!(
            block(&layout, &obs, "foot_contact"),
            &[1.0; 3],
            "{backend:?}"
        );
        let angvel = block(&layout, &obs, "imu_angvel_in_base");
        assert!(
            angvel.iter().all(|w| w.abs() < 0.05),
            "{backend:?}: {angvel:?}"
        );
    }
}

#[test]
fn last_action_is_the_action_applied_and_joints_read_from_the_nominal_pose() {
    let mut cfg = validation_config_on(Default::default());
    cfg.task.kind = TaskKind::Walk;
    let (mut env, mut obs, mut terms) = standing_env(cfg);
    let layout = env.observation_layout().clone();
    assert_eq!(block(&layout, &obs, "last_action"), &[0.0; NUM_JOINTS]);
    let joints = block(&layout, &obs, "joint_pos_from_nominal");
    assert!(
        joints.iter().all(|q| q.abs() < 0.02),
        "reset at the nominal pose: {joints:?}"
    );
    let action: [f32; NUM_JOINTS] = std::array::from_fn(|j| 0.05 * (j as f32 - 4.0));
    for _ in 0..50 {
        env.step(&action, &mut obs, &mut terms).unwrap();
    }
    assert_eq!(block(&layout, &obs, "last_action"), &action);
    // The joint block is the measured angle minus the nominal pose (ideal sensors here), and
    // the joints moved the way the action asked: the feet on the ground keep them short of
    // their targets, so the claim is the sign, summed over the joints.
    let nominal = env.config().robot.nominal_pose_rad;
    let measured = env.readings().joint_pos_rad;
    let joints = block(&layout, &obs, "joint_pos_from_nominal");
    for j in 0..NUM_JOINTS {
        assert_eq!(
            joints[j],
            (measured[j] - nominal[j % 3]) as f32,
            "joint {j}"
        );
    }
    let moved: f32 = (0..NUM_JOINTS)
        .map(|j| joints[j] * action[j].signum())
        .sum();
    assert!(
        moved > 0.0,
        "the joints moved against the action: {joints:?}"
    );
}
