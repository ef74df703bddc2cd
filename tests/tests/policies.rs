//! Policy files: the golden file pins the format (Rust inference reproduces its golden
//! actions), bad files are typed errors, mismatched contracts name the field, and the batch
//! of simple policies behaves per env.

use std::path::{Path, PathBuf};

use tripod_env::{ControlMode, EnvConfig, TaskKind, NUM_JOINTS};
use tripod_policies::{
    Error, LearnedPolicy, OnnxModel, Policy, PolicyBatch, PolicySpec, POLICY_FORMAT_VERSION,
};

fn golden(ext: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("golden")
        .join(format!("policy-v{POLICY_FORMAT_VERSION}.{ext}"))
}

fn golden_pairs() -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let text = std::fs::read_to_string(golden("json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = |key: &str| -> Vec<Vec<f32>> {
        v[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap() as f32)
                    .collect()
            })
            .collect()
    };
    (rows("observations"), rows("actions"))
}

fn walk_config() -> EnvConfig {
    let mut cfg = EnvConfig::default();
    cfg.task.kind = TaskKind::Walk;
    cfg
}

#[test]
fn rust_inference_reproduces_the_golden_actions_one_by_one_and_batched() {
    let (obs, actions) = golden_pairs();
    let model = OnnxModel::load(golden("onnx")).unwrap();
    assert_eq!(model.contract().task, TaskKind::Walk);
    let cfg = model.env_config().clone();
    let mut single = LearnedPolicy::load(golden("onnx"), &cfg).unwrap();
    let mut worst: f32 = 0.0;
    let mut saturated = 0;
    for (o, a) in obs.iter().zip(&actions) {
        let mut out = [0.0; NUM_JOINTS];
        single.act(o, &mut out).unwrap();
        for (x, y) in out.iter().zip(a) {
            worst = worst.max((x - y).abs());
            saturated += usize::from(y.abs() == 1.0);
        }
    }
    assert!(worst <= 1e-5, "largest difference {worst}");
    assert!(saturated > 0, "the golden pairs exercise the action clip");
    let mut batch = PolicyBatch::learned(&model, &cfg, obs.len()).unwrap();
    let flat: Vec<f32> = obs.concat();
    let mut out = vec![0.0; obs.len() * NUM_JOINTS];
    batch.act(&flat, &mut out).unwrap();
    let want: Vec<f32> = actions.concat();
    let worst = out
        .iter()
        .zip(&want)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "batched: largest difference {worst}");
}

#[test]
fn corrupt_truncated_empty_and_missing_files_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(golden("onnx")).unwrap();
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty.onnx", vec![]),
        ("truncated.onnx", bytes[..bytes.len() / 2].to_vec()),
        (
            "garbage.onnx",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
                .collect(),
        ),
        ("text.onnx", b"not a model".to_vec()),
    ];
    for (name, data) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, data).unwrap();
        match OnnxModel::load(&path) {
            Err(Error::BadFile { path: p, .. }) => assert_eq!(p, path),
            other => panic!("{name}: expected BadFile, got {other:?}"),
        }
    }
    assert!(matches!(
        OnnxModel::load(dir.path().join("absent.onnx")),
        Err(Error::BadFile { .. })
    ));
}

#[test]
fn a_mismatched_env_is_refused_naming_the_field() {
    let model = OnnxModel::load(golden("onnx")).unwrap();
    let field_for = |cfg: &EnvConfig| match PolicyBatch::learned(&model, cfg, 4) {
        Err(Error::ContractMismatch { field, .. }) => field,
        other => panic!("expected a mismatch, got {other:?}"),
    };
    let mut stand = walk_config();
    stand.task.kind = TaskKind::Stand;
    assert_eq!(field_for(&stand), "task");
    let mut rate = walk_config();
    rate.sim.control_decimation *= 2;
    assert_eq!(field_for(&rate), "control_dt_secs");
    let mut scale = walk_config();
    scale.motor.position_action_scale_rad *= 0.5;
    assert_eq!(field_for(&scale), "action_map.position_action_scale_rad");
    let mut mode = walk_config();
    mode.motor.mode = ControlMode::Voltage;
    assert_eq!(field_for(&mode), "action_map.mode");
    PolicyBatch::learned(&model, &walk_config(), 4).unwrap();
}

#[test]
fn random_policies_draw_per_env_streams_and_gaits_restart_per_env() {
    let cfg = walk_config();
    let dim = tripod_env::observation::ObservationLayout::for_task(cfg.task.kind).dim;
    let run = |n: usize| {
        let mut p = PolicyBatch::new(&"random:5".parse().unwrap(), &cfg, n, 0).unwrap();
        let mut a = vec![0.0; n * NUM_JOINTS];
        p.act(&vec![0.0; n * dim], &mut a).unwrap();
        a
    };
    let (two, four) = (run(2), run(4));
    assert_eq!(
        two[..],
        four[..2 * NUM_JOINTS],
        "env i's actions do not depend on the batch"
    );
    assert_ne!(
        two[..NUM_JOINTS],
        two[NUM_JOINTS..],
        "envs draw different streams"
    );
    assert!(four.iter().all(|a| (-1.0..=1.0).contains(a)));

    let spec: PolicySpec = "shift-and-lift".parse().unwrap();
    let mut gaits = PolicyBatch::new(&spec, &cfg, 2, 0).unwrap();
    let obs = vec![0.0; 2 * dim];
    let mut a = vec![0.0; 2 * NUM_JOINTS];
    let mut first = Vec::new();
    for _ in 0..40 {
        gaits.act(&obs, &mut a).unwrap();
        first.push(a[..NUM_JOINTS].to_vec());
    }
    // Env 1 restarts: its next actions are env 0's first ones again.
    gaits.reset(1);
    for want in &first[..10] {
        gaits.act(&obs, &mut a).unwrap();
        assert_eq!(&a[NUM_JOINTS..], &want[..]);
    }
}
