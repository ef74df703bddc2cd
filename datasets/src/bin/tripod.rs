//! `tripod`: batch rollouts to MCAP, file inspection, replay and recovery.
//!
//! ```text
//! tripod rollout --task walk --policy random --envs 64 --episodes 1000 --out DIR
//! tripod info FILE_OR_DIR
//! tripod replay FILE_OR_DIR --episode K [--out REPLAY.mcap]
//! tripod recover KILLED.mcap --out RECOVERED.mcap
//! ```

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tripod_datasets::{
    read_recording, recover, replay_episode, Compression, Recorder, RecorderOptions, WriterOptions,
};
use tripod_env::gait::{GaitConfig, GaitKind, ScriptedGait};
use tripod_env::{AutoresetMode, EnvConfig, Seeds, TaskKind, VecEnv, NUM_JOINTS};

#[derive(Parser)]
#[command(
    name = "tripod",
    version,
    about = "tripod-gym rollouts to MCAP: generate, inspect, replay, recover"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Task {
    Stand,
    Walk,
    LiftLeg,
}

#[derive(Clone, Copy, ValueEnum)]
enum Policy {
    /// Uniform actions in [-1, 1] from a generator seeded by --seed.
    Random,
    /// All-zero actions: position targets at the nominal pose.
    Zero,
    /// The scripted shift-and-lift walking gait (`tripod_env::gait`), one per env, restarted
    /// at every reset; it tracks the walk task's command.
    ShiftAndLift,
    /// The scripted kick-and-swing walking gait, as shift-and-lift.
    KickAndSwing,
}

impl Policy {
    fn gait(self) -> Option<GaitKind> {
        match self {
            Policy::ShiftAndLift => Some(GaitKind::ShiftAndLift),
            Policy::KickAndSwing => Some(GaitKind::KickAndSwing),
            Policy::Random | Policy::Zero => None,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a policy in N envs and record every episode.
    Rollout {
        /// Task (overrides the config's).
        #[arg(long, value_enum, default_value = "walk")]
        task: Task,
        /// Policy.
        #[arg(long, value_enum, default_value = "random")]
        policy: Policy,
        /// Envs stepped together.
        #[arg(long, default_value_t = 64)]
        envs: usize,
        /// Complete episodes to record.
        #[arg(long, default_value_t = 1000)]
        episodes: u64,
        /// Output directory (shards `rollout-00000.mcap`, ...).
        #[arg(long)]
        out: PathBuf,
        /// Env config (TOML); defaults otherwise.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Episode step limit (overrides the config's).
        #[arg(long)]
        max_episode_steps: Option<usize>,
        /// Base seed: env i starts from seed + i.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Start a new shard after this many episodes.
        #[arg(long)]
        shard_episodes: Option<u64>,
        /// Start a new shard after this many MB of messages (uncompressed).
        #[arg(long)]
        shard_mb: Option<u64>,
        /// Envs that get the 3D and joint channels (comma-separated; empty for none).
        #[arg(long, default_value = "0", value_delimiter = ',')]
        heavy_envs: Vec<String>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Chunk compression: zstd (level -1), zstd:LEVEL, lz4 or none.
        #[arg(long, default_value = "zstd")]
        compression: String,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Summarise a recording: channels, message counts, episodes.
    Info {
        /// A file or a directory of shards.
        path: PathBuf,
    },
    /// Re-simulate an episode from its seed, config and actions and check it bit for bit.
    Replay {
        /// A file or a directory of shards.
        path: PathBuf,
        /// Episode id.
        #[arg(long)]
        episode: u64,
        /// Also record the replay to this file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Rebuild a file whose writer was killed, keeping every complete chunk.
    Recover {
        /// The damaged file.
        input: PathBuf,
        /// Where to write the repaired file.
        #[arg(long)]
        out: PathBuf,
    },
}

fn main() {
    match run(Cli::parse()) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("tripod: error: {e:#}");
            std::process::exit(1);
        }
    }
}

fn run(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Rollout {
            task,
            policy,
            envs,
            episodes,
            out,
            config,
            max_episode_steps,
            seed,
            shard_episodes,
            shard_mb,
            heavy_envs,
            threads,
            compression,
            quiet,
        } => {
            let mut cfg = match &config {
                Some(p) => EnvConfig::from_toml_file(p)?,
                None => EnvConfig::default(),
            };
            cfg.task.kind = match task {
                Task::Stand => TaskKind::Stand,
                Task::Walk => TaskKind::Walk,
                Task::LiftLeg => TaskKind::LiftLeg,
            };
            if let Some(m) = max_episode_steps {
                cfg.task.max_episode_steps = m;
            }
            let heavy: Vec<usize> = heavy_envs
                .iter()
                .filter(|s| !s.is_empty())
                .map(|s| {
                    s.parse()
                        .with_context(|| format!("--heavy-envs: {s:?} is not an env index"))
                })
                .collect::<Result<_>>()?;
            let compression: Compression = compression.parse().context("--compression")?;
            rollout(RolloutArgs {
                cfg,
                policy,
                envs,
                episodes,
                out,
                seed,
                shard_episodes,
                shard_bytes: shard_mb.map(|m| m << 20),
                heavy,
                threads,
                compression,
                quiet,
            })
        }
        Command::Info { path } => {
            let rec = read_recording(&path)?;
            let i = &rec.info;
            println!(
                "{}: format version {}, tripod-gym {}",
                path.display(),
                i.format_version,
                i.tripod_gym_version
            );
            println!(
                "task {}, {} envs, observation {}, action {}, policy {}",
                i.task, i.num_envs, i.observation_dim, i.action_dim, i.policy
            );
            println!("messages per channel:");
            for (topic, n) in &rec.message_counts {
                println!("  {topic:<24} {n}");
            }
            let steps: usize = rec.episodes.iter().map(|e| e.len()).sum();
            let mean_return = rec
                .episodes
                .iter()
                .map(|e| e.end.episode_return)
                .sum::<f64>()
                / rec.episodes.len().max(1) as f64;
            println!(
                "{} complete episodes ({} transitions, mean return {mean_return:.3}), {} incomplete",
                rec.episodes.len(),
                steps,
                rec.incomplete_episodes
            );
            Ok(0)
        }
        Command::Replay { path, episode, out } => {
            let rec = read_recording(&path)?;
            let report = replay_episode(&rec, episode, out.as_deref())
                .with_context(|| format!("replaying {}", path.display()))?;
            match &report.first_mismatch {
                None => {
                    println!(
                        "episode {episode}: {} steps replayed, bit-identical",
                        report.steps
                    );
                    Ok(0)
                }
                Some(m) => {
                    println!(
                        "episode {episode}: MISMATCH at step {} in {}[{}]: recorded {}, replayed {}",
                        m.step, m.field, m.element, m.recorded, m.replayed
                    );
                    Ok(2)
                }
            }
        }
        Command::Recover { input, out } => {
            let r = recover(&input, &out)?;
            println!(
                "{}: {} messages in {} complete chunks and {} metadata/attachments copied to {}",
                input.display(),
                r.messages,
                r.chunks,
                r.metadata_and_attachments,
                out.display()
            );
            match &r.stopped_at {
                Some(why) => println!(
                    "reading stopped at the first damaged record ({why}); the rest is lost"
                ),
                None if r.input_was_complete => println!("the input was complete"),
                None => println!("the input ended without its data-end record"),
            }
            Ok(0)
        }
    }
}

struct RolloutArgs {
    cfg: EnvConfig,
    policy: Policy,
    envs: usize,
    episodes: u64,
    out: PathBuf,
    seed: u64,
    shard_episodes: Option<u64>,
    shard_bytes: Option<u64>,
    heavy: Vec<usize>,
    threads: Option<usize>,
    compression: Compression,
    quiet: bool,
}

fn rollout(a: RolloutArgs) -> Result<i32> {
    // Ctrl-C / SIGTERM end the loop; the files are then finished properly.
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("installing signal handlers")?;
    }
    let mut vec = VecEnv::new(a.cfg, a.envs, a.threads, AutoresetMode::NextStep)?;
    let policy_name = match (a.policy, a.policy.gait()) {
        (_, Some(kind)) => kind.name().to_string(),
        (Policy::Random, None) => format!("random(seed={})", a.seed),
        (_, None) => "zero".to_string(),
    };
    let mut gaits = match a.policy.gait() {
        Some(kind) => {
            let g = ScriptedGait::new(vec.env(0).config(), GaitConfig::for_kind(kind))?;
            vec![g; a.envs]
        }
        None => Vec::new(),
    };
    let writer = WriterOptions::new()
        .compression(a.compression)
        .shard_max_bytes(a.shard_bytes)
        .create_shards(&a.out, "rollout")?;
    let mut rec = Recorder::new(
        writer,
        &vec,
        RecorderOptions::new()
            .heavy_envs(a.heavy)
            .policy(policy_name)
            .shard_max_episodes(a.shard_episodes),
    )?;
    vec.reset(Seeds::Base(a.seed))?;
    rec.record_reset(&vec, None, Seeds::Base(a.seed))?;
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let mut actions = vec![0.0f32; a.envs * NUM_JOINTS];
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(a.episodes)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} episodes {msg} [{elapsed_precise} < {eta_precise}]",
        )
        .expect("valid template"),
    );
    let t0 = Instant::now();
    let mut interrupted = false;
    while rec.episodes_completed() < a.episodes {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        match a.policy {
            Policy::Random => {
                for x in actions.iter_mut() {
                    *x = rng.random_range(-1.0..=1.0);
                }
            }
            Policy::ShiftAndLift | Policy::KickAndSwing => {
                let obs = &vec.buffers().observations;
                let dim = obs.len() / a.envs;
                for ((g, row), o) in gaits
                    .iter_mut()
                    .zip(actions.chunks_mut(NUM_JOINTS))
                    .zip(obs.chunks(dim))
                {
                    row.copy_from_slice(&g.act(Some(o)));
                }
            }
            Policy::Zero => {}
        }
        vec.step(&actions)?;
        rec.record_step(&vec, &actions)?;
        // An env reset in this step starts its gait over for the next one.
        for (g, &reset) in gaits.iter_mut().zip(&vec.buffers().reset_in_step) {
            if reset {
                g.reset();
            }
        }
        if rec.steps() % 16 == 0 {
            let secs = t0.elapsed().as_secs_f64();
            let s = rec.stats();
            bar.set_position(rec.episodes_completed().min(a.episodes));
            bar.set_message(format!(
                "{:.0} steps/s, {:.1} MB",
                rec.steps() as f64 * a.envs as f64 / secs,
                s.message_bytes as f64 / 1e6
            ));
        }
    }
    bar.finish_and_clear();
    let steps = rec.steps();
    let completed = rec.episodes_completed();
    let summary = rec.finish()?;
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "{completed} episodes, {} env steps in {secs:.1} s ({:.0} env steps/s); {} files, {:.1} MB on disk ({:.1} MB of messages), writer stalls {:.2} s",
        steps * a.envs as u64,
        steps as f64 * a.envs as f64 / secs,
        summary.files.len(),
        summary.file_bytes as f64 / 1e6,
        summary.stats.message_bytes as f64 / 1e6,
        summary.stats.stall_secs
    );
    for f in &summary.files {
        println!("  {}", f.display());
    }
    if interrupted {
        eprintln!("tripod: interrupted: the files above are complete and readable; {completed} of {} episodes recorded", a.episodes);
        return Ok(130);
    }
    Ok(0)
}
