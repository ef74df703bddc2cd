//! Determinism contract: same seeds and actions give bit-identical rollouts for any thread
//! count and in any process.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tripod_env::{AutoresetMode, Backend, EnvConfig, Seeds, VecEnv};
use tripod_tests::Fnv;
use tripod_tests::BACKENDS;

const NUM_ENVS: usize = 64;
const STEPS: usize = 2000;

/// Hash of every output of a seeded rollout with seeded random actions (episodes end and
/// autoreset along the way, so resets are covered too).
fn rollout_hash(backend: Backend, num_threads: usize) -> u64 {
    let mut cfg = EnvConfig::default();
    cfg.sim.backend = backend;
    // rapier is ~10x slower per step: a shorter rollout keeps the test quick.
    let steps = match backend {
        Backend::Reduced => STEPS,
        Backend::Rapier => STEPS / 4,
    };
    cfg.task.kind = tripod_env::TaskKind::Walk;
    cfg.randomization.enabled = true;
    let mut venv = VecEnv::new(cfg, NUM_ENVS, Some(num_threads), AutoresetMode::SameStep).unwrap();
    venv.reset(Seeds::Base(1234)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut actions = vec![0.0f32; NUM_ENVS * 9];
    let mut h = Fnv::default();
    for _ in 0..steps {
        actions
            .iter_mut()
            .for_each(|a| *a = rng.random_range(-1.0..=1.0));
        venv.step(&actions).unwrap();
        let b = venv.buffers();
        h.f32s(&b.observations);
        h.f32s(&b.rewards);
        h.f32s(&b.reward_terms);
        h.bools(&b.terminated);
        h.bools(&b.truncated);
        h.bools(&b.physics_fault);
        h.f32s(&b.final_observations);
        h.f64s(&b.info);
    }
    // The full ground-truth state at the end.
    for i in 0..NUM_ENVS {
        if let Some(s) = venv.env(i).state() {
            for p in &s.world_from_links {
                h.f64s(p.translation.vector.as_slice());
                h.f64s(p.rotation.coords.as_slice());
            }
            h.f64s(&s.joint_vel_rad_per_s);
        }
    }
    h.0
}

#[test]
fn identical_for_one_and_two_threads_and_across_processes() {
    for backend in BACKENDS {
        let one = rollout_hash(backend, 1);
        let two = rollout_hash(backend, 2);
        println!("{backend:?}: hash with 1 thread {one:016x}, with 2 threads {two:016x}");
        assert_eq!(one, two, "{backend:?}: thread count changed the rollout");
        // A second process: the same test binary runs the child test below.
        let exe = std::env::current_exe().unwrap();
        let out = std::process::Command::new(exe)
            .args([
                "--exact",
                "determinism_child",
                "--ignored",
                "--nocapture",
                "--test-threads",
                "1",
            ])
            .env("TRIPOD_DETERMINISM_CHILD", format!("{backend:?}"))
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let child = text
            .lines()
            .find_map(|l| l.split("ROLLOUT_HASH=").nth(1))
            .unwrap_or_else(|| panic!("child printed no hash: {text}"));
        assert_eq!(
            u64::from_str_radix(child.trim(), 16).unwrap(),
            one,
            "{backend:?}: another process got another rollout"
        );
    }
}

/// The second process of the test above (which runs it with `--ignored`); on its own it has
/// nothing to check, so a normal run skips it instead of passing it.
#[test]
#[ignore = "run by identical_for_one_and_two_threads_and_across_processes"]
fn determinism_child() {
    let which = std::env::var_os("TRIPOD_DETERMINISM_CHILD")
        .expect("run by the cross-process test, which sets TRIPOD_DETERMINISM_CHILD");
    let backend = BACKENDS
        .into_iter()
        .find(|b| format!("{b:?}") == which.to_string_lossy())
        .expect("a backend name");
    println!("ROLLOUT_HASH={:016x}", rollout_hash(backend, 2));
}
