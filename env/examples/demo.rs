//! A Rust-only tour of the vectorised env (no Python needed): 64 tripods standing under the
//! default servos, then a random policy, with returns, falls and speed printed.
//!
//! `cargo run --release -p tripod-env --example demo [-- path/to/config.toml]`

// Legs, joints and envs index several parallel arrays at once; an index reads best there.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use rand::{Rng, SeedableRng};
use tripod_env::{AutoresetMode, EnvConfig, Seeds, VecEnv, INFO_FIELDS};

fn main() -> Result<(), tripod_env::Error> {
    let cfg = match std::env::args().nth(1) {
        Some(path) => EnvConfig::from_toml_file(path)?,
        None => EnvConfig::default(),
    };
    let num_envs = 64;
    let steps = cfg.task.max_episode_steps;
    println!(
        "tripod-env demo: {num_envs} envs, task {:?}, {} control steps of {} s",
        cfg.task.kind,
        steps,
        cfg.sim.control_dt_secs()
    );
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    for policy in ["hold nominal pose", "uniform random"] {
        let mut venv = VecEnv::new(cfg.clone(), num_envs, None, AutoresetMode::NextStep)?;
        venv.reset(Seeds::Base(0))?;
        let mut actions = vec![0.0f32; num_envs * 9];
        let (mut returns, mut ret, mut falls, mut episodes) =
            (Vec::new(), vec![0.0f64; num_envs], 0, 0);
        let height = INFO_FIELDS
            .iter()
            .position(|(n, _)| *n == "base_height")
            .unwrap();
        let mut mean_height = 0.0;
        let t = Instant::now();
        for step in 0..steps {
            if policy == "uniform random" {
                actions
                    .iter_mut()
                    .for_each(|a| *a = rng.random_range(-1.0..=1.0));
            }
            venv.step(&actions)?;
            let b = venv.buffers();
            for i in 0..num_envs {
                ret[i] += b.rewards[i] as f64;
                if b.terminated[i] || b.truncated[i] {
                    returns.push(ret[i]);
                    ret[i] = 0.0;
                    episodes += 1;
                    falls += b.terminated[i] as usize;
                }
            }
            if step + 1 == steps {
                mean_height = (0..num_envs)
                    .map(|i| b.info[i * INFO_FIELDS.len() + height])
                    .sum::<f64>()
                    / num_envs as f64;
            }
        }
        let secs = t.elapsed().as_secs_f64();
        let mean_return = returns.iter().sum::<f64>() / returns.len().max(1) as f64;
        println!(
            "{policy:>18}: {episodes} episodes ended, {falls} falls, mean return {mean_return:.1}, final mean height {mean_height:.3} m, {:.0} env steps/s",
            (num_envs * steps) as f64 / secs
        );
    }
    Ok(())
}
