//! One world stepped under a workload, for instruction-count profiles that a noisy machine
//! cannot skew (callgrind): `step_workload hold|random|walk|FILE.onnx STEPS`. `hold`: zero
//! actions; `random`: seeded uniform random actions in [-0.5, 0.5]; `walk`: the
//! shift-and-lift gait; a policy file: that learned policy on the config it was trained
//! with (its rapier share set to 0), as the benchmark's learned walk.
use rand::{Rng, SeedableRng};
use tripod_env::{EnvConfig, TripodEnv};
use tripod_policies::{OnnxModel, PolicyBatch, PolicySpec};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let workload = args.get(1).map(String::as_str).unwrap_or("random");
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(500);
    let (cfg, mut policy) = match workload {
        "hold" | "random" => (EnvConfig::default(), None),
        "walk" => {
            let cfg = EnvConfig::default();
            let spec: PolicySpec = "shift-and-lift".parse().unwrap();
            let policy = PolicyBatch::new(&spec, &cfg, 1, 0).unwrap();
            (cfg, Some(policy))
        }
        file => {
            let model = OnnxModel::load(file).unwrap_or_else(|e| panic!("{file}: {e}"));
            let mut cfg = model.env_config().clone();
            cfg.randomization.rapier_episode_share = 0.0;
            let policy = PolicyBatch::learned(&model, &cfg, 1).unwrap();
            (cfg, Some(policy))
        }
    };
    let mut env = TripodEnv::new(cfg).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    env.reset(Some(0), &mut obs).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut resets = 0;
    let mut action = vec![0.0f32; 9];
    for _ in 0..steps {
        match (&mut policy, workload) {
            (Some(p), _) => p.act(&obs, &mut action).unwrap(),
            (None, "hold") => action.fill(0.0),
            (None, _) => action
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-0.5..0.5)),
        }
        let out = env.step(&action, &mut obs, &mut terms).unwrap();
        if out.terminated || out.truncated {
            env.reset(None, &mut obs).unwrap();
            if let Some(p) = &mut policy {
                p.reset(0);
            }
            resets += 1;
        }
    }
    // The last observation's bits: a change meant to keep the physics bit for bit shows here.
    let bits = obs
        .iter()
        .fold(0u64, |h, x| h.rotate_left(5) ^ u64::from(x.to_bits()));
    eprintln!("{workload}: {steps} steps, {resets} resets, observation bits {bits:016x}");
}
