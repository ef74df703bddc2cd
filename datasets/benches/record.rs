//! Cost of recording. `cargo bench -p tripod-datasets`
//!
//! - `record_64/{plain,recorded}`: a 64-env vector step (2 threads, random actions, walk)
//!   without and with the RL data of all envs recorded at every step (plus env 0's 3D and
//!   joint channels), zstd at the default level (-1). The summary prints the slowdown
//!   (target: <= 10%).
//! - `writer/vec_step`: the writer alone, fed `VecStep` messages of 64 envs from a real
//!   rollout, in MB/s of messages (target: >= 100 MB/s).
//!
//! Interleaved repeats and medians: this machine is noisy, so only ratios of the same run
//! mean anything.
#![allow(missing_docs)] // criterion's macros generate undocumented items

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tripod_datasets::schema::{self, VecStep};
use tripod_datasets::writer::SchemaDef;
use tripod_datasets::{Recorder, RecorderOptions, WriterOptions};
use tripod_env::{AutoresetMode, EnvConfig, Seeds, TaskKind, VecEnv, NUM_JOINTS};

const NUM_ENVS: usize = 64;

fn vec_env() -> VecEnv {
    let mut cfg = EnvConfig::default();
    cfg.task.kind = TaskKind::Walk;
    let mut v = VecEnv::new(cfg, NUM_ENVS, Some(2), AutoresetMode::NextStep).unwrap();
    v.reset(Seeds::Base(0)).unwrap();
    v
}

/// A fresh env recorded to `path` with the default options, its reset already recorded.
fn recorded_env(path: &std::path::Path) -> (VecEnv, Recorder) {
    let env = vec_env();
    let mut rec = Recorder::new(
        WriterOptions::new().create(path).unwrap(),
        &env,
        RecorderOptions::new(),
    )
    .unwrap();
    rec.record_reset(&env, None, Seeds::Base(0)).unwrap();
    (env, rec)
}

fn actions(rng: &mut ChaCha8Rng, out: &mut [f32]) {
    // Moderate random actions: episodes last, as a trained policy's do.
    out.iter_mut()
        .for_each(|a| *a = 0.3 * rng.random_range(-1.0f32..=1.0));
}

/// Median seconds per vector step, plain and recorded, over interleaved repeats.
fn step_times(steps: usize, repeats: usize) -> (f64, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let mut plain = vec_env();
    let (mut recorded, mut rec) = recorded_env(&dir.path().join("bench.mcap"));
    // Same seeds and actions in both: identical physics, so the difference is the recording.
    let mut rng_plain = ChaCha8Rng::seed_from_u64(0);
    let mut rng_rec = ChaCha8Rng::seed_from_u64(0);
    let mut a = vec![0.0f32; NUM_ENVS * NUM_JOINTS];
    let (mut tp, mut tr) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        let t = Instant::now();
        for _ in 0..steps {
            actions(&mut rng_plain, &mut a);
            plain.step(&a).unwrap();
        }
        tp.push(t.elapsed().as_secs_f64() / steps as f64);
        let t = Instant::now();
        for _ in 0..steps {
            actions(&mut rng_rec, &mut a);
            recorded.step(&a).unwrap();
            rec.record_step(&recorded, &a).unwrap();
        }
        tr.push(t.elapsed().as_secs_f64() / steps as f64);
    }
    let stall = rec.stats().stall_secs;
    rec.finish().unwrap();
    (median(tp), median(tr), stall)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// `VecStep` messages of a real 64-env rollout.
fn messages(count: usize) -> Vec<Vec<u8>> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("src.mcap");
    let mut v = vec_env();
    let mut rec = Recorder::new(
        WriterOptions::new().create(&path).unwrap(),
        &v,
        RecorderOptions::new().heavy_envs(vec![]),
    )
    .unwrap();
    rec.record_reset(&v, None, Seeds::Base(0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut a = vec![0.0f32; NUM_ENVS * NUM_JOINTS];
    for _ in 0..count {
        actions(&mut rng, &mut a);
        v.step(&a).unwrap();
        rec.record_step(&v, &a).unwrap();
    }
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == schema::TOPIC_STEP)
        .map(|m| {
            // Decode and re-encode: the exact bytes the recorder produces.
            VecStep::decode(m.data.as_ref()).unwrap().encode_to_vec()
        })
        .collect()
}

/// MB/s of messages through a writer (queue, thread, zstd, file), until `finish` returns.
fn writer_rate(msgs: &[Vec<u8>], rounds: usize) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let mut w = WriterOptions::new()
        .create(dir.path().join("w.mcap"))
        .unwrap();
    let ch = w
        .add_channel(
            schema::TOPIC_STEP,
            SchemaDef::protobuf(
                schema::schema_name("VecStep"),
                schema::file_descriptor_set(),
            ),
        )
        .unwrap();
    let t = Instant::now();
    let mut bytes = 0usize;
    let mut time = 0u64;
    for _ in 0..rounds {
        for m in msgs {
            bytes += m.len();
            time += 20_000_000;
            w.write(ch, time, m.clone()).unwrap();
        }
    }
    w.finish().unwrap();
    bytes as f64 / 1e6 / t.elapsed().as_secs_f64()
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("record_64");
    g.throughput(Throughput::Elements(NUM_ENVS as u64));
    g.sample_size(20);
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut a = vec![0.0f32; NUM_ENVS * NUM_JOINTS];
    let mut plain = vec_env();
    g.bench_function("plain", |b| {
        b.iter(|| {
            actions(&mut rng, &mut a);
            plain.step(&a).unwrap();
        })
    });
    let (mut recorded, mut rec) = recorded_env(&dir.path().join("c.mcap"));
    g.bench_function("recorded", |b| {
        b.iter(|| {
            actions(&mut rng, &mut a);
            recorded.step(&a).unwrap();
            rec.record_step(&recorded, &a).unwrap();
        })
    });
    g.finish();
    rec.finish().unwrap();

    let msgs = messages(200);
    let per_round: usize = msgs.iter().map(|m| m.len()).sum();
    let mut g = c.benchmark_group("writer");
    g.throughput(Throughput::Bytes(per_round as u64));
    g.sample_size(10);
    g.bench_function("vec_step", |b| b.iter(|| writer_rate(&msgs, 1)));
    g.finish();

    // The summary the acceptance criteria are stated in.
    let (tp, tr, stall) = step_times(200, 7);
    let rates: Vec<f64> = (0..5).map(|_| writer_rate(&msgs, 5)).collect();
    println!("\n== recording summary (medians; 64 envs, 2 threads, walk, zstd level -1) ==");
    println!(
        "vector step: plain {:.0} env steps/s, recorded {:.0} env steps/s: recording costs {:.1}% (writer stalls {:.3} s)",
        NUM_ENVS as f64 / tp,
        NUM_ENVS as f64 / tr,
        100.0 * (1.0 - tp / tr),
        stall
    );
    println!(
        "writer: {:.0} MB/s of VecStep messages ({} kB each), median of 5 runs of {} MB",
        median(rates),
        per_round / msgs.len() / 1000,
        per_round * 5 / 1_000_000
    );
}

criterion_group!(record, benches);
criterion_main!(record);
