//! The golden recording (`tests/golden/rollout-v{FORMAT_VERSION}.mcap`, made by
//! `scripts/regen-golden.sh`) pins the file format: today's reader must read it, and today's
//! writer must produce the same channels, schemas (byte for byte), message counts and
//! metadata keys. A failure here means the format changed: if that is deliberate, bump
//! `FORMAT_VERSION` and regenerate the golden file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tripod_datasets::schema::FORMAT_VERSION;
use tripod_datasets::{read_recording, Recorder, RecorderOptions, WriterOptions};
use tripod_env::{AutoresetMode, EnvConfig, Seeds, TaskKind, VecEnv, NUM_JOINTS};

fn golden() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("golden/rollout-v{FORMAT_VERSION}.mcap"))
}

/// What regen-golden.sh records, written by today's code.
fn fresh(path: &Path) {
    let mut cfg = EnvConfig::default();
    cfg.task.kind = TaskKind::Walk;
    cfg.task.max_episode_steps = 10;
    let mut vec = VecEnv::new(cfg, 2, Some(1), AutoresetMode::NextStep).unwrap();
    let writer = WriterOptions::new().create(path).unwrap();
    let mut rec = Recorder::new(writer, &vec, RecorderOptions::new().policy("zero")).unwrap();
    vec.reset(Seeds::Base(7)).unwrap();
    rec.record_reset(&vec, None, Seeds::Base(7)).unwrap();
    let actions = vec![0.0f32; 2 * NUM_JOINTS];
    while rec.episodes_completed() < 2 {
        vec.step(&actions).unwrap();
        rec.record_step(&vec, &actions).unwrap();
    }
    rec.finish().unwrap();
}

/// topic -> (schema name, schema encoding, schema data, message encoding), and metadata
/// record name -> keys.
type Layout = (
    BTreeMap<String, (String, String, Vec<u8>, String)>,
    BTreeMap<String, Vec<String>>,
);

fn layout(path: &Path) -> Layout {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished file has a summary");
    let channels = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("every channel has a schema");
            (
                c.topic.clone(),
                (
                    s.name.clone(),
                    s.encoding.clone(),
                    s.data.to_vec(),
                    c.message_encoding.clone(),
                ),
            )
        })
        .collect();
    let metadata = summary
        .metadata_indexes
        .iter()
        .map(|i| {
            let m = mcap::read::metadata(&bytes, i).unwrap();
            (m.name, m.metadata.keys().cloned().collect())
        })
        .collect();
    (channels, metadata)
}

#[test]
fn the_golden_file_reads_with_todays_reader() {
    let rec = read_recording(golden()).unwrap();
    assert_eq!(rec.info.format_version, FORMAT_VERSION);
    assert_eq!(rec.episodes.len(), 2);
    assert!(rec
        .episodes
        .iter()
        .all(|e| e.len() == 10 && e.end.truncated));
    assert_eq!(rec.message_counts["/rl/step"], 10);
    assert_eq!(rec.message_counts["/env0/transforms"], 11);
    EnvConfig::from_toml_str(&rec.config_toml).expect("the golden config parses");
}

#[test]
fn todays_writer_writes_the_golden_format() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fresh.mcap");
    fresh(&path);
    let (golden_channels, golden_meta) = layout(&golden());
    let (channels, meta) = layout(&path);
    assert_eq!(
        channels.keys().collect::<Vec<_>>(),
        golden_channels.keys().collect::<Vec<_>>(),
        "channels changed: bump FORMAT_VERSION and run scripts/regen-golden.sh"
    );
    for (topic, g) in &golden_channels {
        assert!(
            channels[topic] == *g,
            "schema of {topic} changed: bump FORMAT_VERSION and run scripts/regen-golden.sh"
        );
    }
    assert_eq!(meta, golden_meta, "metadata keys changed");
    let (a, b) = (
        read_recording(&path).unwrap(),
        read_recording(golden()).unwrap(),
    );
    assert_eq!(a.message_counts, b.message_counts);
    // The numbers too: the same seeds, config and actions give the golden episodes bit for
    // bit, so a refactor that changes behaviour shows up here.
    assert_eq!(a.episodes.len(), b.episodes.len());
    for (ours, golden) in a.episodes.iter().zip(&b.episodes) {
        assert!(
            ours == golden,
            "episode {} differs from the golden file's: the simulation's behaviour changed",
            golden.episode_id
        );
    }
}
