//! Speed of the simulation core. `cargo bench -p tripod-env`
//!
//! Criterion measures one world's control step (10 physics steps at the default 50 Hz
//! control / 500 Hz physics) on each physics backend and a 64-env batch step on 1 and 2
//! threads; a summary at the end prints, per backend and workload (the standing hold with
//! zero actions; on the reduced backend also exploratory, seeded random actions in
//! [-0.5, 0.5] new at every step, and walking: the shift-and-lift scripted gait in the loop,
//! every env stepping 6 cm per cycle, its own time not counted; with
//! `TRIPOD_POLICY=RUN/policy.onnx` also that learned walk on the config it was trained with),
//! the medians as CPU time per physics step, env steps/s,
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
use tripod_env::{AutoresetMode, Backend, EnvConfig, Seeds, TripodEnv, VecEnv, NUM_JOINTS};
use tripod_policies::{OnnxModel, PolicyBatch, PolicySpec};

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
fn batch_env(cfg: EnvConfig, threads: usize) -> VecEnv {
    let mut v = VecEnv::new(cfg, NUM_ENVS, Some(threads), AutoresetMode::NextStep).unwrap();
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
    /// Walking: the shift-and-lift scripted gait in the loop (closed-form IK, position
    /// targets), every env on its configured 6 cm step: swings, touchdowns and two-leg stance
    /// as a walking policy makes them.
    Walk,
    /// A learned walk: the policy file `TRIPOD_POLICY` names (e.g. the main job's
    /// `RUN/policy.onnx`) on the env config it was trained with; only when set.
    LearnedWalk,
}

/// The learned policy `TRIPOD_POLICY` names, if set.
fn learned_policy() -> Option<OnnxModel> {
    let path = std::env::var_os("TRIPOD_POLICY")?;
    Some(OnnxModel::load(&path).unwrap_or_else(|e| panic!("TRIPOD_POLICY: {e}")))
}

/// The env config `workload` runs on (`learned`: the `TRIPOD_POLICY` file, loaded once).
fn workload_config(workload: Workload, backend: Backend, learned: Option<&OnnxModel>) -> EnvConfig {
    match workload {
        Workload::LearnedWalk => {
            let mut cfg = learned.expect("TRIPOD_POLICY").env_config().clone();
            cfg.sim.backend = backend;
            // Every episode on `backend`: no sim-to-sim share of a training config.
            cfg.randomization.rapier_episode_share = 0.0;
            cfg
        }
        _ => config(backend),
    }
}

/// What a timed round steps: fixed action batches, or a policy answering each observation.
enum Driver {
    Fixed(Vec<Vec<f32>>),
    Policy {
        policy: Box<PolicyBatch>,
        actions: Vec<f32>,
        steps: usize,
    },
}

impl Driver {
    fn new(workload: Workload, cfg: &EnvConfig, steps: usize, learned: Option<&OnnxModel>) -> Self {
        let policy = match workload {
            Workload::Walk => {
                let spec: PolicySpec = "shift-and-lift".parse().unwrap();
                PolicyBatch::new(&spec, cfg, NUM_ENVS, 0).unwrap()
            }
            Workload::LearnedWalk => {
                PolicyBatch::learned(learned.expect("TRIPOD_POLICY"), cfg, NUM_ENVS).unwrap()
            }
            _ => return Driver::Fixed(action_batches(workload, steps)),
        };
        Driver::Policy {
            policy: Box::new(policy),
            actions: vec![0.0; NUM_ENVS * NUM_JOINTS],
            steps,
        }
    }

    /// Seconds per batch step of `v` over one round; a policy's own time is not counted.
    fn time_steps(&mut self, v: &mut VecEnv) -> f64 {
        match self {
            Driver::Fixed(actions) => time_steps(v, actions),
            Driver::Policy {
                policy,
                actions,
                steps,
            } => {
                let mut secs = 0.0;
                for _ in 0..*steps {
                    let b = v.buffers();
                    for (i, reset) in b.reset_in_step.iter().enumerate() {
                        if *reset {
                            policy.reset(i);
                        }
                    }
                    policy.act(&b.observations, actions).unwrap();
                    let t = Instant::now();
                    v.step(actions).unwrap();
                    secs += t.elapsed().as_secs_f64();
                }
                secs / *steps as f64
            }
        }
    }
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
                    Workload::Walk | Workload::LearnedWalk => {
                        unreachable!("a policy drives the walks (Driver::Policy)")
                    }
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
    println!(
        "\n== tripod-env speed summary (64 envs; the hold (zero actions) and, on the reduced \
         backend, exploratory actions and walking (the scripted gait; a learned walk with \
         TRIPOD_POLICY=file.onnx); medians of 7 rounds, each round timing 1 and 2 threads \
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
    let mut runs = vec![
        (Backend::Reduced, Workload::Hold),
        (Backend::Reduced, Workload::Exploratory),
        (Backend::Reduced, Workload::Walk),
    ];
    let learned = learned_policy();
    if learned.is_some() {
        runs.push((Backend::Reduced, Workload::LearnedWalk));
    }
    runs.push((Backend::Rapier, Workload::Hold));
    let mut hold_us = 0.0;
    for (backend, workload) in runs {
        let steps = match backend {
            Backend::Reduced => 100,
            Backend::Rapier => 20,
        };
        let cfg = workload_config(workload, backend, learned.as_ref());
        let control_dt = cfg.sim.control_dt_secs();
        let physics_per_control = cfg.sim.control_decimation as f64;
        let (mut single, mut dual) = (batch_env(cfg.clone(), 1), batch_env(cfg.clone(), 2));
        let (mut drive_single, mut drive_dual) = (
            Driver::new(workload, &cfg, steps, learned.as_ref()),
            Driver::new(workload, &cfg, steps, learned.as_ref()),
        );
        let mut by_hand = hand_split_envs(backend);
        let (mut ones, mut twos, mut ratios, mut hand) = (vec![], vec![], vec![], vec![]);
        for _ in 0..7 {
            let one = drive_single.time_steps(&mut single);
            let two = drive_dual.time_steps(&mut dual);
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
            (Backend::Reduced, _) => println!(
                "  {workload:?} / hold, per physics step: {:.2}x (a profile: README, \"Measured\")",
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
