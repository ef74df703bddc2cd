//! Bad input, reward bookkeeping, fault isolation and autoreset semantics.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tripod_env::{
    AutoresetMode, ControlMode, EnvConfig, Error, Seeds, TaskKind, TripodEnv, VecEnv,
};

fn env_with(cfg: EnvConfig) -> (TripodEnv, Vec<f32>, Vec<f32>) {
    let env = TripodEnv::new(cfg).unwrap();
    let obs = vec![0.0; env.observation_dim()];
    let terms = vec![0.0; env.reward_terms().len()];
    (env, obs, terms)
}

#[test]
fn bad_actions_are_typed_errors_and_change_nothing() {
    let (mut env, mut obs, mut terms) = env_with(EnvConfig::default());
    env.reset(Some(5), &mut obs).unwrap();
    let before = env.state().unwrap().clone();
    let mut a = [0.0f32; 9];
    a[4] = f32::NAN;
    let e = env.step(&a, &mut obs, &mut terms).unwrap_err();
    assert!(
        matches!(
            e,
            Error::NonFiniteAction {
                entry: 4,
                joint: "leg_b_hip_pitch",
                ..
            }
        ),
        "{e}"
    );
    a[4] = 1.5;
    let e = env.step(&a, &mut obs, &mut terms).unwrap_err();
    assert!(matches!(e, Error::ActionOutOfRange { entry: 4, .. }), "{e}");
    assert!(e.to_string().contains("leg_b_hip_pitch"));
    let e = env.step(&[0.0; 8], &mut obs, &mut terms).unwrap_err();
    assert!(
        matches!(
            e,
            Error::BufferSize {
                name: "action",
                expected: 9,
                actual: 8
            }
        ),
        "{e}"
    );
    let e = env.step(&[0.0; 9], &mut obs[..3], &mut terms).unwrap_err();
    assert!(
        matches!(
            e,
            Error::BufferSize {
                name: "observation",
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(
        env.state().unwrap(),
        &before,
        "a rejected step moved the world"
    );
    assert_eq!(env.elapsed_steps(), 0);
    // Clip mode accepts the out-of-range action.
    let cfg = EnvConfig {
        action_bounds: tripod_env::ActionBounds::Clip,
        ..EnvConfig::default()
    };
    let (mut env, mut obs, mut terms) = env_with(cfg);
    env.reset(Some(5), &mut obs).unwrap();
    env.step(&[1.5; 9], &mut obs, &mut terms).unwrap();
}

#[test]
fn invalid_configs_name_the_field() {
    let mut cfg = EnvConfig::default();
    cfg.robot.platform.mass_kg = -3.0;
    let e = TripodEnv::new(cfg).err().unwrap();
    assert!(
        matches!(&e, Error::InvalidConfig { field, .. } if field == "robot.platform.mass_kg"),
        "{e}"
    );
    let mut cfg = EnvConfig::default();
    cfg.sim.physics_dt_secs = 0.0;
    let e = TripodEnv::new(cfg).err().unwrap();
    assert!(
        matches!(&e, Error::InvalidConfig { field, .. } if field == "sim.physics_dt_secs"),
        "{e}"
    );
    let e = EnvConfig::from_toml_str("[task]\nkind = \"walk\"\nmax_speed = 3\n").unwrap_err();
    assert!(
        matches!(e, Error::ConfigParse { .. }) && e.to_string().contains("max_speed"),
        "{e}"
    );
    let e = EnvConfig::from_toml_str("[sim.rapier]\npgs_iterations = 0\n").unwrap_err();
    assert!(
        matches!(&e, Error::InvalidConfig { field, .. } if field == "sim.rapier.pgs_iterations"),
        "{e}"
    );
    let e = EnvConfig::from_toml_str("[contact]\nrestitution = 1.5\n").unwrap_err();
    assert!(
        matches!(&e, Error::InvalidConfig { field, .. } if field == "contact.restitution"),
        "{e}"
    );
    let e = EnvConfig::from_toml_file("/nonexistent/tripod.toml").unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");
    assert!(VecEnv::new(EnvConfig::default(), 0, None, AutoresetMode::NextStep).is_err());
}

#[test]
fn reward_terms_sum_exactly_to_the_reward_for_every_task() {
    for kind in [TaskKind::Stand, TaskKind::Walk, TaskKind::LiftLeg] {
        let mut cfg = EnvConfig::default();
        cfg.task.kind = kind;
        let (mut env, mut obs, mut terms) = env_with(cfg);
        env.reset(Some(11), &mut obs).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..300 {
            let a: [f32; 9] = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
            let out = env.step(&a, &mut obs, &mut terms).unwrap();
            let sum = terms.iter().fold(0.0f32, |s, t| s + t);
            assert_eq!(
                out.reward.to_bits(),
                sum.to_bits(),
                "{kind:?}: reward {} vs terms {terms:?}",
                out.reward
            );
            assert!(obs.iter().all(|o| o.is_finite()));
            if out.terminated || out.truncated {
                env.reset(None, &mut obs).unwrap();
            }
        }
    }
}

#[test]
fn a_physics_blow_up_ends_only_that_episode() {
    // Ideal torque mode with an absurd torque limit: env 0 gets full torque and must blow up;
    // env 1 idles and must be unaffected (compare with a run where env 0 idles too).
    let mut cfg = EnvConfig::default();
    cfg.motor.mode = ControlMode::Torque;
    cfg.motor.torque_limit_nm = 1e7;
    let run = |kick: bool| {
        let mut v = VecEnv::new(cfg.clone(), 2, Some(2), AutoresetMode::Disabled).unwrap();
        v.reset(Seeds::Base(0)).unwrap();
        let mut faults = 0;
        let mut trace = Vec::new();
        for step in 0..40 {
            let mut actions = vec![0.0f32; 18];
            if kick && step < 20 {
                actions[..9].fill(1.0);
            }
            v.step(&actions).unwrap();
            let b = v.buffers().clone();
            if b.physics_fault[0] {
                assert!(b.terminated[0]);
                assert!(b.observations[..v.observation_dim()]
                    .iter()
                    .all(|o| o.is_finite()));
                faults += 1;
            }
            assert!(!b.physics_fault[1]);
            trace.push((
                b.observations[v.observation_dim()..].to_vec(),
                b.rewards[1],
                b.terminated[1],
            ));
            // Disabled autoreset: reset whatever ended (a fault included), as gymnasium users do.
            let ended: Vec<bool> = (0..2).map(|i| b.terminated[i] || b.truncated[i]).collect();
            if ended.iter().any(|e| *e) {
                v.reset_masked(Some(&ended), Seeds::Continue).unwrap();
            }
        }
        (trace, faults)
    };
    let (kicked, faults) = run(true);
    let (quiet, quiet_faults) = run(false);
    assert!(faults >= 1, "the kick did not blow env 0 up");
    assert_eq!(quiet_faults, 0);
    assert_eq!(kicked, quiet, "the blow-up of env 0 leaked into env 1");
}

/// Steps a single env the way a gymnasium vector env with the given autoreset mode would,
/// from the same seeds, as the reference for `VecEnv`.
#[test]
fn autoreset_modes_match_a_single_env_reference() {
    let mut cfg = EnvConfig::default();
    cfg.task.max_episode_steps = 15; // many truncations
    cfg.task.max_tilt_rad = 0.2; // and early terminations under random actions
    let n = 3;
    for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
        let mut venv = VecEnv::new(cfg.clone(), n, Some(2), mode).unwrap();
        venv.reset(Seeds::Base(40)).unwrap();
        let d = venv.observation_dim();
        let mut refs: Vec<TripodEnv> = (0..n)
            .map(|_| TripodEnv::new(cfg.clone()).unwrap())
            .collect();
        let mut ref_obs = vec![vec![0.0f32; d]; n];
        let mut terms = vec![0.0f32; venv.reward_terms().len()];
        for (i, e) in refs.iter_mut().enumerate() {
            e.reset(Some(40 + i as u64), &mut ref_obs[i]).unwrap();
        }
        assert_eq!(&venv.buffers().observations[..d], &ref_obs[0][..]);
        let mut pending = vec![false; n];
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut ends = 0;
        for _ in 0..120 {
            let actions: Vec<f32> = (0..n * 9).map(|_| rng.random_range(-1.0..=1.0)).collect();
            venv.step(&actions).unwrap();
            let b = venv.buffers().clone();
            for i in 0..n {
                let row = i * d..(i + 1) * d;
                if mode == AutoresetMode::NextStep && pending[i] {
                    refs[i].reset(None, &mut ref_obs[i]).unwrap();
                    pending[i] = false;
                    assert_eq!(b.rewards[i], 0.0);
                    assert!(!b.terminated[i] && !b.truncated[i]);
                    assert_eq!(&b.observations[row], &ref_obs[i][..]);
                    continue;
                }
                let out = refs[i]
                    .step(&actions[i * 9..(i + 1) * 9], &mut ref_obs[i], &mut terms)
                    .unwrap();
                assert_eq!(b.rewards[i], out.reward);
                assert_eq!(
                    (b.terminated[i], b.truncated[i]),
                    (out.terminated, out.truncated)
                );
                let done = out.terminated || out.truncated;
                ends += done as usize;
                match mode {
                    AutoresetMode::SameStep if done => {
                        assert!(b.has_final[i]);
                        assert_eq!(&b.final_observations[row.clone()], &ref_obs[i][..]);
                        refs[i].reset(None, &mut ref_obs[i]).unwrap();
                        assert_eq!(&b.observations[row], &ref_obs[i][..]);
                    }
                    _ => {
                        assert!(!b.has_final[i]);
                        assert_eq!(&b.observations[row], &ref_obs[i][..]);
                        pending[i] = done;
                    }
                }
            }
        }
        assert!(ends >= 10, "{mode:?}: only {ends} episode ends exercised");
    }
}

#[test]
fn disabled_autoreset_requires_a_masked_reset() {
    let mut cfg = EnvConfig::default();
    cfg.task.max_episode_steps = 2;
    let mut venv = VecEnv::new(cfg, 2, Some(1), AutoresetMode::Disabled).unwrap();
    venv.reset(Seeds::List(&[1, 2])).unwrap();
    venv.step(&[0.0; 18]).unwrap();
    venv.step(&[0.0; 18]).unwrap();
    assert!(venv.buffers().truncated.iter().all(|t| *t));
    let e = venv.step(&[0.0; 18]).unwrap_err();
    assert!(matches!(e, Error::NeedsReset { env_index: 0 }), "{e}");
    let e = venv
        .reset_masked(Some(&[true]), Seeds::Continue)
        .unwrap_err();
    assert!(
        matches!(
            e,
            Error::BufferSize {
                name: "reset_mask",
                ..
            }
        ),
        "{e}"
    );
    venv.reset_masked(Some(&[true, true]), Seeds::Continue)
        .unwrap();
    venv.step(&[0.0; 18]).unwrap();
    let e = venv.step(&[0.0; 17]).unwrap_err();
    assert!(
        matches!(
            e,
            Error::BufferSize {
                name: "actions",
                ..
            }
        ),
        "{e}"
    );
}
