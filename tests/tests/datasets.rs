//! Recording contracts: what the recorder writes is exactly what the env produced, every
//! recorded episode replays bit for bit (all tasks, both autoreset modes, seeded and
//! continued resets, both backends), shards split episodes without losing any, bad files give
//! errors naming the file, and a killed writer's file is recoverable.

// Legs, joints and envs index several parallel arrays at once; an index reads best there.
#![allow(clippy::needless_range_loop)]

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tripod_datasets::{
    read_recording, recover, replay_episode, Error, Recorder, RecorderOptions, RolloutWriter,
    WriteSummary, WriterOptions,
};
use tripod_env::{AutoresetMode, Backend, EnvConfig, Seeds, TaskKind, VecEnv, NUM_JOINTS};

const NUM_ENVS: usize = 6;

fn config(task: TaskKind, backend: Backend) -> EnvConfig {
    let mut cfg = EnvConfig::default();
    cfg.task.kind = task;
    cfg.sim.backend = backend;
    // Short episodes so every env resets several times (continued generators included), and
    // randomisation on so replay has to reproduce the sampled episode parameters too.
    cfg.task.max_episode_steps = 40;
    cfg.randomization.enabled = true;
    cfg
}

/// In-memory copy of what the env gave, per env: (observations, actions, rewards) of every
/// transition, in order.
type Truth = Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>;

/// Records `steps` random-action steps to `writer` and returns the truth seen through the
/// buffers, with the writer's summary.
fn record_to(
    writer: RolloutWriter,
    cfg: EnvConfig,
    mode: AutoresetMode,
    steps: usize,
) -> (Truth, WriteSummary) {
    let mut vec = VecEnv::new(cfg, NUM_ENVS, Some(2), mode).unwrap();
    let mut rec =
        Recorder::new(writer, &vec, RecorderOptions::new().heavy_envs(vec![0, 3])).unwrap();
    vec.reset(Seeds::Base(11)).unwrap();
    rec.record_reset(&vec, None, Seeds::Base(11)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut actions = vec![0.0f32; NUM_ENVS * NUM_JOINTS];
    let mut truth: Truth = vec![Default::default(); NUM_ENVS];
    let d = vec.observation_dim();
    for _ in 0..steps {
        actions
            .iter_mut()
            .for_each(|a| *a = rng.random_range(-1.0..=1.0));
        vec.step(&actions).unwrap();
        rec.record_step(&vec, &actions).unwrap();
        let b = vec.buffers();
        for (i, env_truth) in truth.iter_mut().enumerate() {
            if b.reset_in_step[i] && !b.has_final[i] {
                continue; // next-step reset row: not a transition
            }
            let obs = if b.has_final[i] {
                &b.final_observations
            } else {
                &b.observations
            };
            env_truth.0.extend_from_slice(&obs[i * d..(i + 1) * d]);
            env_truth
                .1
                .extend_from_slice(&actions[i * NUM_JOINTS..(i + 1) * NUM_JOINTS]);
            env_truth.2.push(b.rewards[i]);
        }
    }
    let summary = rec.finish().unwrap();
    (truth, summary)
}

/// [`record_to`] one file at `path`, written with `opts`.
fn record(
    path: &Path,
    cfg: EnvConfig,
    mode: AutoresetMode,
    steps: usize,
    opts: WriterOptions,
) -> Truth {
    record_to(opts.create(path).unwrap(), cfg, mode, steps).0
}

#[test]
fn recorded_arrays_are_what_the_env_produced() {
    let dir = tempfile::tempdir().unwrap();
    for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
        let path = dir.path().join(format!("{mode:?}.mcap"));
        let truth = record(
            &path,
            config(TaskKind::Walk, Backend::Reduced),
            mode,
            130,
            WriterOptions::new(),
        );
        let rec = read_recording(&path).unwrap();
        assert_eq!(rec.message_counts["/rl/step"], 130);
        assert_eq!(
            rec.message_counts["/env3/transforms"],
            rec.message_counts["/env0/transforms"]
        );
        // Three 40-step episodes per env end within 130 steps; the fourth is incomplete.
        assert_eq!(rec.episodes.len(), 3 * NUM_ENVS, "{mode:?}");
        assert_eq!(rec.incomplete_episodes, NUM_ENVS);
        let d = rec.info.observation_dim;
        for i in 0..NUM_ENVS {
            let mut eps: Vec<_> = rec.episodes.iter().filter(|e| e.env_index == i).collect();
            eps.sort_by_key(|e| e.episode_id);
            let obs: Vec<f32> = eps
                .iter()
                .flat_map(|e| e.observations[d..].to_vec())
                .collect();
            let act: Vec<f32> = eps.iter().flat_map(|e| e.actions.clone()).collect();
            let rew: Vec<f32> = eps.iter().flat_map(|e| e.rewards.clone()).collect();
            let n = rew.len();
            assert_eq!(n, 120);
            assert_eq!(
                obs,
                truth[i].0[..n * d],
                "observations of env {i} ({mode:?})"
            );
            assert_eq!(act, truth[i].1[..n * NUM_JOINTS]);
            assert_eq!(rew, truth[i].2[..n]);
            // The first episode was seeded, the later ones continued the generator.
            assert_eq!(eps[0].seed, Some(11 + i as u64));
            assert_eq!(eps[1].seed, None);
        }
    }
}

#[test]
fn every_episode_replays_bit_for_bit_for_all_tasks_and_both_backends() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (TaskKind::Stand, Backend::Reduced, AutoresetMode::NextStep),
        (TaskKind::Walk, Backend::Reduced, AutoresetMode::SameStep),
        (TaskKind::LiftLeg, Backend::Reduced, AutoresetMode::NextStep),
        (TaskKind::Walk, Backend::Rapier, AutoresetMode::NextStep),
    ];
    for (task, backend, mode) in cases {
        let path = dir.path().join(format!("{task:?}-{backend:?}.mcap"));
        record(&path, config(task, backend), mode, 90, WriterOptions::new());
        let rec = read_recording(&path).unwrap();
        assert_eq!(rec.episodes.len(), 2 * NUM_ENVS);
        for ep in &rec.episodes {
            let out = dir.path().join("replay.mcap");
            let r = replay_episode(&rec, ep.episode_id, Some(&out)).unwrap();
            assert!(
                r.matches(),
                "{task:?} {backend:?} episode {}: {:?}",
                ep.episode_id,
                r.first_mismatch
            );
            assert_eq!(r.steps, ep.len());
            // The replay's own recording holds the same episode.
            let again = read_recording(&out).unwrap();
            assert_eq!(again.episodes[0].observations, ep.observations);
        }
    }
}

#[test]
fn a_replay_of_altered_actions_reports_where_it_diverges() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    record(
        &path,
        config(TaskKind::Walk, Backend::Reduced),
        AutoresetMode::NextStep,
        45,
        WriterOptions::new(),
    );
    let mut rec = read_recording(&path).unwrap();
    let id = rec.episodes[0].episode_id;
    rec.episodes[0].actions[5 * NUM_JOINTS] = -rec.episodes[0].actions[5 * NUM_JOINTS];
    let r = replay_episode(&rec, id, None).unwrap();
    let m = r
        .first_mismatch
        .expect("a flipped action must change the trajectory");
    assert_eq!(m.step, 6, "the 6th transition used the altered action");
    assert!(matches!(
        replay_episode(&rec, 9999, None),
        Err(Error::NoSuchEpisode { .. })
    ));
}

#[test]
fn shards_split_by_size_keep_every_episode() {
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("one.mcap");
    let truth_one = record(
        &one,
        config(TaskKind::Walk, Backend::Reduced),
        AutoresetMode::NextStep,
        130,
        WriterOptions::new(),
    );
    let shards = dir.path().join("shards");
    // ~40 kB per shard: episodes of 40 steps span several shards.
    let writer = WriterOptions::new()
        .shard_max_bytes(Some(40_000))
        .create_shards(&shards, "rollout")
        .unwrap();
    let (truth_shards, summary) = record_to(
        writer,
        config(TaskKind::Walk, Backend::Reduced),
        AutoresetMode::NextStep,
        130,
    );
    assert!(summary.files.len() >= 4, "{} shards", summary.files.len());
    let a = read_recording(&one).unwrap();
    let b = read_recording(&shards).unwrap();
    assert_eq!(a.episodes, b.episodes);
    assert_eq!(a.message_counts, b.message_counts);
    assert_eq!(
        truth_one, truth_shards,
        "same seeds and actions, same rollout"
    );
    // Each shard alone is a complete, readable file with the metadata.
    for f in &summary.files {
        read_recording(f).unwrap();
    }
}

fn corrupt_copy(src: &Path, dst: &Path, f: impl FnOnce(&mut Vec<u8>)) {
    let mut bytes = std::fs::read(src).unwrap();
    f(&mut bytes);
    std::fs::write(dst, bytes).unwrap();
}

#[test]
fn bad_files_give_errors_that_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    record(
        &good,
        config(TaskKind::Walk, Backend::Reduced),
        AutoresetMode::NextStep,
        50,
        WriterOptions::new().chunk_size_bytes(64 << 10),
    );
    let len = std::fs::metadata(&good).unwrap().len() as usize;

    let truncated = dir.path().join("truncated.mcap");
    corrupt_copy(&good, &truncated, |b| b.truncate(len / 2));
    let e = read_recording(&truncated).expect_err("a truncated file must not read");
    assert!(e.to_string().contains("truncated.mcap"), "{e}");

    // A flipped byte in the middle of a chunk's compressed data: the chunk CRC (or the
    // decompressor) catches it.
    let bytes = std::fs::read(&good).unwrap();
    let chunk = &mcap::Summary::read(&bytes).unwrap().unwrap().chunk_indexes[1];
    let at = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    let flipped = dir.path().join("flipped.mcap");
    corrupt_copy(&good, &flipped, |b| b[at] ^= 0x5a);
    let e = read_recording(&flipped).expect_err("a corrupt chunk must not read");
    assert!(
        matches!(e, Error::Mcap { .. } | Error::Decode { .. }),
        "{e}"
    );
    assert!(e.to_string().contains("flipped.mcap"), "{e}");

    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"definitely not an mcap file").unwrap();
    assert!(matches!(
        read_recording(&garbage).err(),
        Some(Error::Mcap { .. })
    ));

    assert!(matches!(
        read_recording(dir.path().join("missing.mcap")).err(),
        Some(Error::Io { .. })
    ));
}

#[test]
fn other_versions_and_unknown_schemas_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, version: &str, schema: &str| {
        let path = dir.path().join(name);
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
        let good = dir.path().join("template.mcap");
        if !good.exists() {
            record(
                &good,
                config(TaskKind::Stand, Backend::Reduced),
                AutoresetMode::NextStep,
                3,
                WriterOptions::new(),
            );
        }
        let bytes = std::fs::read(&good).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        for idx in &summary.metadata_indexes {
            let mut m = mcap::read::metadata(&bytes, idx).unwrap();
            if m.name == "tripod_gym.recording" {
                m.metadata.insert("format_version".into(), version.into());
            }
            w.write_metadata(&m).unwrap();
        }
        let sid = w
            .add_schema(
                schema,
                "protobuf",
                tripod_datasets::schema::file_descriptor_set(),
            )
            .unwrap();
        let cid = w
            .add_channel(sid, "/rl/step", "protobuf", &Default::default())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: 0,
                log_time: 0,
                publish_time: 0,
            },
            &[],
        )
        .unwrap();
        w.finish().unwrap();
        path
    };
    let e = read_recording(write("v99.mcap", "99", "tripod_gym.VecStep"))
        .err()
        .unwrap();
    assert!(
        matches!(&e, Error::Version { found, supported: 1, .. } if found == "99"),
        "{e}"
    );
    let e = read_recording(write("schema.mcap", "1", "other.Thing"))
        .err()
        .unwrap();
    assert!(
        matches!(&e, Error::UnknownSchema { schema, .. } if schema == "other.Thing"),
        "{e}"
    );
}

#[test]
fn unwritable_paths_and_full_disks_fail_before_any_simulation() {
    let e = WriterOptions::new()
        .create("/nonexistent-dir/x.mcap")
        .err()
        .unwrap();
    assert!(matches!(e, Error::Io { .. }), "{e}");
    assert!(e.to_string().contains("/nonexistent-dir/x.mcap"));
    // /dev/full accepts the open and fails every write with ENOSPC: the header flush catches it.
    if Path::new("/dev/full").exists() {
        let e = WriterOptions::new().create("/dev/full").err().unwrap();
        assert!(e.to_string().to_lowercase().contains("space"), "{e}");
    }
}

#[test]
fn a_killed_writers_file_is_recovered_losing_at_most_the_last_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    // Small chunks so the file has many.
    record(
        &good,
        config(TaskKind::Walk, Backend::Reduced),
        AutoresetMode::NextStep,
        130,
        WriterOptions::new().chunk_size_bytes(32 << 10),
    );
    let full = read_recording(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    // A kill leaves the data section without summary, index or footer, and a chunk cut short:
    // cut the file 60% of the way into its data.
    let killed = dir.path().join("killed.mcap");
    std::fs::write(&killed, &bytes[..bytes.len() * 6 / 10]).unwrap();
    assert!(read_recording(&killed).is_err());
    let fixed = dir.path().join("fixed.mcap");
    let report = recover(&killed, &fixed).unwrap();
    assert!(!report.input_was_complete);
    assert!(report.chunks >= 3, "{report:?}");
    let rec = read_recording(&fixed).unwrap();
    // Every recovered episode is one of the originals, whole.
    assert!(!rec.episodes.is_empty());
    for e in &rec.episodes {
        assert!(
            full.episodes.contains(e),
            "episode {} differs after recovery",
            e.episode_id
        );
    }
    // At most the last chunk is lost: the recovered steps reach within one chunk of the cut.
    let steps_kept = rec.message_counts["/rl/step"];
    assert!(
        steps_kept >= 130 * 6 / 10 - 130 * 3 / 10,
        "{steps_kept} of 130 steps kept"
    );
    // A complete file recovers to the same content.
    let same = dir.path().join("same.mcap");
    assert!(recover(&good, &same).unwrap().input_was_complete);
    assert_eq!(read_recording(&same).unwrap().episodes, full.episodes);
}

#[test]
fn zero_shard_limits_are_refused_before_any_file() {
    // Zero would start a new shard at every message or vector step.
    let dir = tempfile::tempdir().unwrap();
    let shards = dir.path().join("shards");
    let e = WriterOptions::new()
        .shard_max_bytes(Some(0))
        .create_shards(&shards, "rollout")
        .err()
        .expect("a zero size limit is refused");
    assert!(e.to_string().contains("shard_max_bytes"), "{e}");
    assert!(!shards.exists(), "nothing is created");
    let vec = VecEnv::new(EnvConfig::default(), 2, Some(1), AutoresetMode::NextStep).unwrap();
    let writer = WriterOptions::new()
        .create(dir.path().join("r.mcap"))
        .unwrap();
    let e = Recorder::new(
        writer,
        &vec,
        RecorderOptions::new().shard_max_episodes(Some(0)),
    )
    .err()
    .expect("a zero episode limit is refused");
    assert!(e.to_string().contains("shard_max_episodes"), "{e}");
}
