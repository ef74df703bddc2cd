//! Recording contracts: what the recorder writes is exactly what the env produced, every
//! recorded episode replays bit for bit (all tasks, both autoreset modes, seeded and
//! continued resets, both backends), shards split episodes without losing any, bad files give
//! errors naming the file (and how to recover them), a killed writer's file is recoverable,
//! episodes ended from outside the env keep their steps, and random damage to a file is a
//! typed error or the original data.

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
        // Three 40-step episodes per env end within 130 steps; the fourth, still running at
        // `finish`, ends there, truncated outside the env, with the steps it took.
        assert_eq!(rec.episodes.len(), 4 * NUM_ENVS, "{mode:?}");
        assert_eq!(rec.incomplete_episodes, 0);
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
            // Every transition taken is in the file: 130 steps less the next-step resets.
            let resets = if mode == AutoresetMode::NextStep {
                3
            } else {
                0
            };
            assert_eq!(n, 130 - resets);
            assert_eq!(n, truth[i].2.len());
            let last = eps.last().unwrap();
            assert!(last.truncated_outside_env && last.end.truncated && !last.end.terminated);
            assert_eq!(last.truncations.last(), Some(&true));
            assert!(eps[..3].iter().all(|e| !e.truncated_outside_env));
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
        // Two full episodes per env and the third, cut short by `finish`: it replays too.
        assert_eq!(rec.episodes.len(), 3 * NUM_ENVS);
        assert_eq!(
            rec.episodes
                .iter()
                .filter(|e| e.truncated_outside_env)
                .count(),
            NUM_ENVS
        );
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

#[test]
fn episodes_cut_short_outside_the_env_end_truncated_with_their_steps() {
    // A wrapper's time limit, a reset mid-episode and the end of the recording all end an
    // episode from outside the env: each is recorded, truncated, with every step it took.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.mcap");
    let cfg = config(TaskKind::Stand, Backend::Reduced);
    let mut vec = VecEnv::new(cfg, 2, Some(1), AutoresetMode::Disabled).unwrap();
    let mut rec = Recorder::new(
        WriterOptions::new().create(&path).unwrap(),
        &vec,
        RecorderOptions::new(),
    )
    .unwrap();
    let zeros = vec![0.0f32; 2 * NUM_JOINTS];
    let step = |vec: &mut VecEnv, rec: &mut Recorder, n: usize| {
        for _ in 0..n {
            vec.step(&zeros).unwrap();
            rec.record_step(vec, &zeros).unwrap();
        }
    };
    vec.reset(Seeds::Base(3)).unwrap();
    rec.record_reset(&vec, None, Seeds::Base(3)).unwrap();
    step(&mut vec, &mut rec, 7);
    // Env 1 is reset after 7 steps (a TimeLimit(7)); env 0 runs on.
    let mask = [false, true];
    vec.reset_masked(Some(&mask), Seeds::Continue).unwrap();
    rec.record_reset(&vec, Some(&mask), Seeds::Continue)
        .unwrap();
    // Reset again at once: that episode took no step and holds no transition.
    vec.reset_masked(Some(&mask), Seeds::Continue).unwrap();
    rec.record_reset(&vec, Some(&mask), Seeds::Continue)
        .unwrap();
    step(&mut vec, &mut rec, 5);
    rec.finish().unwrap();

    let r = read_recording(&path).unwrap();
    assert_eq!(r.incomplete_episodes, 0);
    let mut got: Vec<(usize, usize)> = r.episodes.iter().map(|e| (e.env_index, e.len())).collect();
    got.sort();
    assert_eq!(got, [(0, 12), (1, 5), (1, 7)]);
    for ep in &r.episodes {
        assert!(ep.truncated_outside_env && ep.end.truncated && !ep.end.terminated);
        assert_eq!(ep.truncations.last(), Some(&true));
        assert!(ep.truncations[..ep.len() - 1].iter().all(|&t| !t));
        // The env itself did not truncate, and replay agrees with it.
        let report = replay_episode(&r, ep.episode_id, None).unwrap();
        assert!(report.matches(), "{:?}", report.first_mismatch);
    }
}

/// A 2- or 3-env recording of 12 zero-action steps in 5-step episodes.
fn small_recording(path: &Path, num_envs: usize, writer: Option<WriterOptions>) -> WriteSummary {
    let mut cfg = config(TaskKind::Stand, Backend::Reduced);
    cfg.task.max_episode_steps = 5;
    cfg.randomization.enabled = false;
    let mut vec = VecEnv::new(cfg, num_envs, Some(1), AutoresetMode::SameStep).unwrap();
    let writer = match writer {
        None => WriterOptions::new().create(path).unwrap(),
        Some(o) => o.create_shards(path, "rollout").unwrap(),
    };
    let mut rec = Recorder::new(writer, &vec, RecorderOptions::new().heavy_envs(vec![])).unwrap();
    vec.reset(Seeds::Base(1)).unwrap();
    rec.record_reset(&vec, None, Seeds::Base(1)).unwrap();
    let zeros = vec![0.0f32; num_envs * NUM_JOINTS];
    for _ in 0..12 {
        vec.step(&zeros).unwrap();
        rec.record_step(&vec, &zeros).unwrap();
    }
    rec.finish().unwrap()
}

#[test]
fn a_list_of_recordings_reads_one_after_another_and_counts_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let (two, three) = (dir.path().join("two.mcap"), dir.path().join("three.mcap"));
    small_recording(&two, 2, None);
    small_recording(&three, 3, None);
    // Each has 3 episodes per env (5 + 5 + 2 steps, the last cut short by `finish`).
    let mut reader = tripod_datasets::EpisodeReader::new();
    let mut per_file = Vec::new();
    for f in [&two, &three, &two] {
        let eps = reader.read_file(f).unwrap();
        per_file.push(eps.len());
        // The layout reported is the file's own.
        let n = if f == &three { 3 } else { 2 };
        assert_eq!(reader.info().unwrap().0.num_envs, n);
    }
    assert_eq!(per_file, [6, 9, 6], "the same file twice is two recordings");
    assert_eq!(reader.recordings(), 3);
    assert_eq!(reader.incomplete_episodes(), 0);

    // A folder is one recording: files of two are refused, naming the later file.
    let mixed = dir.path().join("mixed");
    std::fs::create_dir(&mixed).unwrap();
    std::fs::copy(&two, mixed.join("a.mcap")).unwrap();
    std::fs::copy(&three, mixed.join("b.mcap")).unwrap();
    let e = read_recording(&mixed).expect_err("two recordings in one folder");
    assert!(
        e.to_string().contains("b.mcap") && e.to_string().contains("another recording"),
        "{e}"
    );

    // Shards with the middle one missing: the episodes that spanned it are counted.
    let shards = dir.path().join("shards");
    let s = small_recording(
        &shards,
        2,
        Some(WriterOptions::new().shard_max_bytes(Some(4_000))),
    );
    assert!(s.files.len() >= 3, "{} shards", s.files.len());
    let full = read_recording(&shards).unwrap();
    let mut reader = tripod_datasets::EpisodeReader::new();
    let mut kept = 0;
    for (k, f) in s.files.iter().enumerate() {
        if k != 1 {
            kept += reader.read_file(f).unwrap().len();
        }
    }
    assert!(kept < full.episodes.len());
    assert!(
        reader.incomplete_episodes() > 0,
        "{} files, kept {kept} of {}",
        s.files.len(),
        full.episodes.len()
    );
    assert_eq!(
        reader.recordings(),
        1,
        "later shards continue the recording"
    );
}

#[test]
fn damaged_files_say_so_and_point_to_recover() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    small_recording(&good, 2, None);
    let len = std::fs::metadata(&good).unwrap().len() as usize;
    let check = |name: &str, f: &dyn Fn(&mut Vec<u8>), want: &str, hint: bool| {
        let p = dir.path().join(name);
        corrupt_copy(&good, &p, f);
        let msg = read_recording(&p).expect_err(name).to_string();
        assert!(msg.contains(want), "{name}: {msg}");
        assert_eq!(msg.contains("tripod recover"), hint, "{name}: {msg}");
        assert!(
            !msg.contains("Bad magic") && !msg.contains("opcode 192"),
            "{msg}"
        );
    };
    check("cut.mcap", &|b| b.truncate(len / 2), "cut short", true);
    check("cut1.mcap", &|b| b.truncate(len - 1), "cut short", true);
    check("empty.mcap", &|b| b.clear(), "empty", false);
    check(
        "text.mcap",
        &|b| *b = b"PAR1 not mcap".to_vec(),
        "not an MCAP file",
        false,
    );
    // A changed byte in the metadata (no chunk CRC covers it): the data-section CRC does.
    let bytes = std::fs::read(&good).unwrap();
    let at = bytes
        .windows(8)
        .position(|w| w == b"num_envs")
        .expect("the metadata names num_envs");
    check("meta.mcap", &|b| b[at] ^= 0x20, "checksum", true);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

    /// Random damage to a recording's bytes: a typed error, or exactly the original episodes;
    /// never a panic, never a different result.
    #[test]
    fn damaged_bytes_give_a_typed_error_or_the_same_episodes(
        flips in proptest::collection::vec((0.0f64..1.0, 1u8..=255), 1..6),
        cut in proptest::option::of(0.0f64..1.0),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("good.mcap");
        small_recording(&good, 2, None);
        let original = read_recording(&good).unwrap().episodes;
        let bad = dir.path().join("bad.mcap");
        corrupt_copy(&good, &bad, |b| {
            for &(at, x) in &flips {
                let i = (at * b.len() as f64) as usize % b.len();
                b[i] ^= x;
            }
            if let Some(c) = cut {
                b.truncate((c * b.len() as f64) as usize);
            }
        });
        match read_recording(&bad) {
            Ok(r) => proptest::prop_assert_eq!(r.episodes, original),
            Err(e) => proptest::prop_assert!(matches!(
                e,
                Error::Mcap { .. } | Error::Format { .. } | Error::Decode { .. }
                    | Error::UnknownSchema { .. } | Error::Version { .. }
            ), "{e}"),
        }
    }
}
