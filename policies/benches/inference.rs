//! Speed of learned-policy inference. `cargo bench -p tripod-policies`
//!
//! Times one inference (batch of one, as on the robot) and a batch of 64 (as in rollouts) of
//! the golden policy file, which has the main job's actor (42 -> 256 -> 256 -> 9, tanh, with
//! the observation normalisation and clipping); `TRIPOD_POLICY=path.onnx` times another
//! file. The summary prints the medians beside one env step of a 64-env batch on 2 threads,
//! and what share of a rollout's speed the policy leaves (env time / (env + policy time)).

#![allow(missing_docs)] // criterion's macros generate undocumented items

use std::path::PathBuf;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use tripod_env::{AutoresetMode, Seeds, VecEnv, NUM_JOINTS};
use tripod_policies::OnnxModel;

const BATCH: usize = 64;

fn policy_path() -> PathBuf {
    std::env::var_os("TRIPOD_POLICY")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/golden/policy-v1.onnx")
        })
}

fn median_secs(mut f: impl FnMut(), reps: usize, rounds: usize) -> f64 {
    let mut t: Vec<f64> = (0..rounds)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..reps {
                f();
            }
            t0.elapsed().as_secs_f64() / reps as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[rounds / 2]
}

fn inference(c: &mut Criterion) {
    let model = OnnxModel::load(policy_path()).unwrap();
    let dim = model.contract().observation_dim();
    let mut g = c.benchmark_group("inference");
    for batch in [1, BATCH] {
        let mut p = model.plan(batch).unwrap();
        let obs = vec![0.1f32; batch * dim];
        let mut actions = vec![0.0f32; batch * NUM_JOINTS];
        g.throughput(Throughput::Elements(batch as u64));
        g.bench_function(format!("batch_{batch}"), |b| {
            b.iter(|| p.act(&obs, &mut actions).unwrap())
        });
    }
    g.finish();
    summary(&model);
}

fn summary(model: &OnnxModel) {
    let dim = model.contract().observation_dim();
    let mut one = model.plan(1).unwrap();
    let mut many = model.plan(BATCH).unwrap();
    let (obs1, obs64) = (vec![0.1f32; dim], vec![0.1f32; BATCH * dim]);
    let mut a = vec![0.0f32; BATCH * NUM_JOINTS];
    let one_secs = median_secs(|| one.act(&obs1, &mut a[..NUM_JOINTS]).unwrap(), 2000, 7);
    let batch_secs = median_secs(|| many.act(&obs64, &mut a).unwrap(), 200, 7);
    let mut venv = VecEnv::new(
        model.env_config().clone(),
        BATCH,
        Some(2),
        AutoresetMode::NextStep,
    )
    .unwrap();
    venv.reset(Seeds::Base(0)).unwrap();
    let zero = vec![0.0f32; BATCH * NUM_JOINTS];
    let env_secs = median_secs(|| venv.step(&zero).unwrap(), 50, 7);
    let per_env = |s: f64| s / BATCH as f64 * 1e6;
    println!(
        "\nlearned-policy inference ({}), medians of 7 rounds:",
        policy_path().display()
    );
    println!(
        "  one observation:  {:7.1} us   (limit 50 us)",
        one_secs * 1e6
    );
    println!(
        "  batch of {BATCH}:      {:7.2} us per env (limit 10 us)",
        per_env(batch_secs)
    );
    println!(
        "  env step, {BATCH} envs on 2 threads (standing hold): {:.2} us per env",
        per_env(env_secs)
    );
    println!(
        "  a rollout with this policy runs at {:.0}% of the env's own speed (limit 50%)",
        100.0 * env_secs / (env_secs + batch_secs)
    );
}

criterion_group!(benches, inference);
criterion_main!(benches);
