//! Speed of the simulation core. `cargo bench -p tripod-env`
//!
//! Criterion measures one world's control step (10 physics steps at the default 50 Hz
//! control / 500 Hz physics) on each physics backend and a 64-env batch step on 1 and 2
//! threads; a summary at the end prints, per backend, the medians as CPU time per physics
//! step, env steps/s, sim-seconds per CPU-second and the 1 -> 2 thread ratio, and the
//! reduced-to-rapier speed ratio.

use std::time::Instant;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use tripod_env::{AutoresetMode, Backend, EnvConfig, Seeds, TripodEnv, VecEnv};

const BACKENDS: [Backend; 2] = [Backend::Reduced, Backend::Rapier];

fn config(backend: Backend) -> EnvConfig {
    let mut cfg = EnvConfig::default();
    cfg.sim.backend = backend;
    cfg
}

const NUM_ENVS: usize = 64;

fn single_world(c: &mut Criterion) {
    let mut g = c.benchmark_group("one_world");
    for backend in BACKENDS {
        let cfg = config(backend);
        let decimation = cfg.sim.control_decimation as u64;
        let mut env = TripodEnv::new(cfg).unwrap();
        let mut obs = vec![0.0; env.observation_dim()];
        let mut terms = vec![0.0; env.reward_terms().len()];
        env.reset(Some(0), &mut obs).unwrap();
        g.throughput(Throughput::Elements(decimation));
        g.bench_function(format!("control_step/{backend:?}"), |b| {
            b.iter(|| {
                let out = env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
                if out.terminated || out.truncated {
                    env.reset(None, &mut obs).unwrap();
                }
            })
        });
    }
    g.finish();
}

fn batch(c: &mut Criterion) {
    let mut g = c.benchmark_group("vec_env_64");
    g.throughput(Throughput::Elements(NUM_ENVS as u64));
    g.sample_size(20);
    for threads in [1usize, 2] {
        let mut v = VecEnv::new(
            config(Backend::default()),
            NUM_ENVS,
            Some(threads),
            AutoresetMode::NextStep,
        )
        .unwrap();
        v.reset(Seeds::Base(0)).unwrap();
        let actions = vec![0.0f32; NUM_ENVS * 9];
        g.bench_with_input(BenchmarkId::new("threads", threads), &threads, |b, _| {
            b.iter(|| v.step(&actions).unwrap())
        });
    }
    g.finish();
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    xs[xs.len() / 2]
}

/// Seconds per batch step, median of `reps` timed runs of `steps` steps each.
fn time_batch(backend: Backend, threads: usize, steps: usize, reps: usize) -> f64 {
    let mut v = VecEnv::new(
        config(backend),
        NUM_ENVS,
        Some(threads),
        AutoresetMode::NextStep,
    )
    .unwrap();
    v.reset(Seeds::Base(0)).unwrap();
    let actions = vec![0.0f32; NUM_ENVS * 9];
    for _ in 0..5 {
        v.step(&actions).unwrap();
    }
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                for _ in 0..steps {
                    v.step(&actions).unwrap();
                }
                t.elapsed().as_secs_f64() / steps as f64
            })
            .collect(),
    )
}

fn summary(_: &mut Criterion) {
    let cfg = EnvConfig::default();
    let control_dt = cfg.sim.control_dt_secs();
    let physics_per_control = cfg.sim.control_decimation as f64;
    println!("\n== tripod-env speed summary (medians of 7 runs, 64 envs, zero actions) ==");
    let mut per_physics = Vec::new();
    for backend in BACKENDS {
        let steps = match backend {
            Backend::Reduced => 100,
            Backend::Rapier => 20,
        };
        let one = time_batch(backend, 1, steps, 7);
        let two = time_batch(backend, 2, steps, 7);
        let per_env_step = one / NUM_ENVS as f64;
        per_physics.push(per_env_step / physics_per_control);
        println!("{backend:?} backend:");
        println!(
            "  CPU time per 2 ms physics step of one world (motors, sensors, rewards included): {:.2} us",
            per_env_step / physics_per_control * 1e6
        );
        println!(
            "  env steps per CPU-second at {:.0} Hz control, 1 thread: {:.0}",
            1.0 / control_dt,
            1.0 / per_env_step
        );
        println!(
            "  sim-seconds per CPU-second: {:.1}",
            control_dt / per_env_step
        );
        println!(
            "  64 envs, 2 threads: {:.0} env steps/s; speed-up 1 -> 2 threads: {:.2}x",
            NUM_ENVS as f64 / two,
            one / two
        );
    }
    println!(
        "reduced is {:.1}x faster than rapier per physics step",
        per_physics[1] / per_physics[0]
    );
}

criterion_group!(benches, single_world, batch, summary);
criterion_main!(benches);
