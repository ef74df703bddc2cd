//! One world stepped under a workload (zero actions, or seeded uniform random actions in
//! [-0.5, 0.5]), for instruction-count profiles that a noisy machine cannot skew (callgrind):
//! `step_workload hold|random STEPS`.
use rand::{Rng, SeedableRng};
use tripod_env::{EnvConfig, TripodEnv};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let workload = args.get(1).map(String::as_str).unwrap_or("random");
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(500);
    let mut env = TripodEnv::new(EnvConfig::default()).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    env.reset(Some(0), &mut obs).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut resets = 0;
    for _ in 0..steps {
        let action: Vec<f32> = (0..9)
            .map(|_| {
                if workload == "hold" {
                    0.0
                } else {
                    rng.random_range(-0.5..0.5)
                }
            })
            .collect();
        let out = env.step(&action, &mut obs, &mut terms).unwrap();
        if out.terminated || out.truncated {
            env.reset(None, &mut obs).unwrap();
            resets += 1;
        }
    }
    eprintln!("{workload}: {steps} steps, {resets} resets");
}
