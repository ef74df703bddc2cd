//! Speed of the simulation core. `cargo bench -p tripod-env`
//!
//! Criterion measures one world's control step (10 physics steps at the default 50 Hz
//! control / 500 Hz physics) on each physics backend and a 64-env batch step on 1 and 2
//! threads; a summary at the end prints, per backend and workload (the standing hold with
//! zero actions; on the reduced backend also exploratory, seeded random actions in
//! [-0.5, 0.5] new at every step), the medians as CPU time per physics step, env steps/s,
//! sim-seconds per CPU-second and the 1 -> 2 thread ratio, and the reduced-to-rapier speed
//! ratio. The summary times 1 and 2 threads back to back in each of
//! 7 rounds and takes the median of the rounds' ratios: a noisy host then slows both sides
//! of a ratio alike.
//!
//! The thread ratio only means something next to what the machine itself gives two
//! threads: a shared or oversubscribed VM's two vCPUs may not be two cores' worth. The
//! summary prints two references: pure compute (an integer hash chain, no memory traffic,
//! nothing shared), and the batch's own envs split by hand over two OS threads (no rayon,
//! no shared buffers): the most this machine gives this work.

#![allow(missing_docs)] // criterion's macros generate undocumented items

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

/// A 64-env batch on `threads` threads, reset and warmed up.
fn batch_env(backend: Backend, threads: usize) -> VecEnv {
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
    v
}

/// What the policy does while timed.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Workload {
    /// Zero actions: the standing hold.
    Hold,
    /// Exploratory: seeded uniform random actions in [-0.5, 0.5] (targets nominal +- 0.3
    /// rad), new at every step, as early training and dataset generation drive the joints.
    Exploratory,
}

/// `steps` batches of actions for `workload` (the same sequence in every round).
fn action_batches(workload: Workload, steps: usize) -> Vec<Vec<f32>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    (0..steps)
        .map(|_| {
            (0..NUM_ENVS * 9)
                .map(|_| match workload {
                    Workload::Hold => 0.0,
                    Workload::Exploratory => rng.random_range(-0.5..0.5),
                })
                .collect()
        })
        .collect()
}

/// Seconds per batch step over the batches of `actions`.
fn time_steps(v: &mut VecEnv, actions: &[Vec<f32>]) -> f64 {
    let t = Instant::now();
    for a in actions {
        v.step(a).unwrap();
    }
    t.elapsed().as_secs_f64() / actions.len() as f64
}

/// Seconds per batch step of the same 64 envs stepped without the `VecEnv`: split by hand
/// into `threads` equal parts, each stepped by its own OS thread in a plain loop. The
/// perfectly parallel version of the batch's own work: its 1 -> 2 thread ratio is what this
/// machine allows for this work (shared caches, memory bandwidth, a neighbour's load).
fn time_hand_split(envs: &mut [TripodEnv], threads: usize, steps: usize) -> f64 {
    let per = envs.len() / threads;
    let t = Instant::now();
    std::thread::scope(|s| {
        for part in envs.chunks_mut(per) {
            s.spawn(move || {
                let mut obs = vec![0.0; part[0].observation_dim()];
                let mut terms = vec![0.0; part[0].reward_terms().len()];
                for _ in 0..steps {
                    for env in part.iter_mut() {
                        let out = env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
                        if out.terminated || out.truncated {
                            env.reset(None, &mut obs).unwrap();
                        }
                    }
                }
            });
        }
    });
    t.elapsed().as_secs_f64() / steps as f64
}

fn hand_split_envs(backend: Backend) -> Vec<TripodEnv> {
    (0..NUM_ENVS)
        .map(|i| {
            let mut env = TripodEnv::new(config(backend)).unwrap();
            let mut obs = vec![0.0; env.observation_dim()];
            env.reset(Some(i as u64), &mut obs).unwrap();
            env
        })
        .collect()
}

/// Seconds for `jobs` runs of a dependent integer hash chain (pure compute: no memory
/// traffic, nothing shared), spread over `threads` threads.
fn hash_chain_secs(jobs: usize, threads: usize) -> f64 {
    fn chain(n: u64) -> u64 {
        let mut x = 1u64;
        for _ in 0..n {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            x ^= x >> 17;
        }
        x
    }
    const N: u64 = 100_000_000;
    let t = Instant::now();
    std::thread::scope(|s| {
        let per_thread = jobs / threads;
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                // Distinct inputs per job: one pure chain run twice could be computed once.
                s.spawn(move || {
                    (0..per_thread)
                        .map(|j| chain(std::hint::black_box(N + (t * per_thread + j) as u64)))
                        .fold(0, u64::wrapping_add)
                })
            })
            .collect();
        for h in handles {
            std::hint::black_box(h.join().unwrap());
        }
    });
    t.elapsed().as_secs_f64()
}

fn summary(_: &mut Criterion) {
    let cfg = EnvConfig::default();
    let control_dt = cfg.sim.control_dt_secs();
    let physics_per_control = cfg.sim.control_decimation as f64;
    println!(
        "\n== tripod-env speed summary (64 envs; the hold (zero actions) and, on the reduced \
         backend, exploratory actions; medians of 7 rounds, each round timing 1 and 2 threads \
         back to back) =="
    );
    // The machine's own two-thread ceiling, measured in the same interleaved way.
    let ceiling = median(
        (0..7)
            .map(|_| hash_chain_secs(2, 1) / hash_chain_secs(2, 2))
            .collect(),
    );
    println!(
        "machine: perfectly parallel work (an integer hash chain) runs {ceiling:.2}x faster on \
         2 threads than on 1 (2.00 on two idle cores)"
    );
    let mut per_physics = Vec::new();
    let runs = [
        (Backend::Reduced, Workload::Hold),
        (Backend::Reduced, Workload::Exploratory),
        (Backend::Rapier, Workload::Hold),
    ];
    let mut hold_us = 0.0;
    for (backend, workload) in runs {
        let steps = match backend {
            Backend::Reduced => 100,
            Backend::Rapier => 20,
        };
        let actions = action_batches(workload, steps);
        let (mut single, mut dual) = (batch_env(backend, 1), batch_env(backend, 2));
        let mut by_hand = hand_split_envs(backend);
        let (mut ones, mut twos, mut ratios, mut hand) = (vec![], vec![], vec![], vec![]);
        for _ in 0..7 {
            let one = time_steps(&mut single, &actions);
            let two = time_steps(&mut dual, &actions);
            ones.push(one);
            twos.push(two);
            ratios.push(one / two);
            hand.push(
                time_hand_split(&mut by_hand, 1, steps) / time_hand_split(&mut by_hand, 2, steps),
            );
        }
        let (one, two, ratio) = (median(ones), median(twos), median(ratios));
        let hand = median(hand);
        let per_env_step = one / NUM_ENVS as f64;
        let us = per_env_step / physics_per_control * 1e6;
        println!("{backend:?} backend, {workload:?} workload:");
        println!(
            "  CPU time per 2 ms physics step of one world (motors, sensors, rewards included): {us:.2} us"
        );
        match (backend, workload) {
            (Backend::Reduced, Workload::Hold) => hold_us = us,
            (Backend::Reduced, Workload::Exploratory) => println!(
                "  exploratory / hold, per physics step: {:.2}x (a profile: README, \"Measured\")",
                us / hold_us
            ),
            _ => {}
        }
        if workload == Workload::Hold {
            per_physics.push(per_env_step / physics_per_control);
        }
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
            "  64 envs, 2 threads: {:.0} env steps/s; speed-up 1 -> 2 threads: {ratio:.2}x; \
             the same envs split by hand over 2 OS threads: {hand:.2}x",
            NUM_ENVS as f64 / two,
        );
    }
    println!(
        "reduced is {:.1}x faster than rapier per physics step",
        per_physics[1] / per_physics[0]
    );
}

criterion_group!(benches, single_world, batch, summary);
criterion_main!(benches);
