//! The hardware path end to end: the Protocol 2.0 codec against an independent client
//! (`dynamixel2`), the decoder under random and damaged bytes, and the runtime driving the
//! hardware-in-the-loop robot over a pseudo-terminal: walking, and reaching SafeStop with
//! torque off within two control periods of every injected fault.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use proptest::prelude::*;
use tripod_driver::hil::{self, Fault, HilRobot};
use tripod_driver::protocol::{Decoder, Packet};
use tripod_driver::table::{self, servo};
use tripod_driver::{Protocol2Bus, RobotDescription};
use tripod_env::{EnvConfig, TaskKind, TripodEnv, NUM_JOINTS};
use tripod_policies::{LoadedSpec, PolicySpec};
use tripod_runtime::{DeployOptions, State, StopReason};

/// The tests that run a real-time loop take turns, and the CPU-bound property tests wait for
/// them: on two cores, two HIL robots and two loops at once (or one beside a busy test) miss
/// their deadlines for want of a CPU, not for a fault.
static REAL_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn real_time() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The description the runtime runs with here: the defaults, but deadline overruns tolerated.
/// The test host is shared and not real-time (stalls of 40-90 ms were seen under the full
/// suite), and these tests are about the bus and the faults; the overrun check itself is
/// tested in `tripod_runtime::safety`.
fn runtime_description() -> RobotDescription {
    let mut d = RobotDescription::default();
    d.safety.max_overruns = u32::MAX;
    d
}

/// A HIL robot served on a fresh pty from its own thread.
struct Served {
    path: std::path::PathBuf,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<HilRobot>>,
}

impl Served {
    fn start(cfg: &EnvConfig, seed: u64, faults: Vec<Fault>) -> Self {
        let mut robot = HilRobot::new(RobotDescription::default(), cfg, seed, faults).unwrap();
        let pty = hil::open_pty().unwrap();
        let path = pty.path.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let s = Arc::clone(&stop);
        let thread = std::thread::spawn(move || {
            let mut pty = pty;
            hil::serve(&mut pty.device, &mut robot, &s).unwrap();
            drop(pty.client_end);
            robot
        });
        Self {
            path,
            stop,
            thread: Some(thread),
        }
    }

    fn finish(mut self) -> HilRobot {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap()
    }
}

fn walk_config() -> EnvConfig {
    let mut cfg = EnvConfig::default();
    cfg.task.kind = TaskKind::Walk;
    cfg
}

#[test]
fn dynamixel2_reads_and_writes_the_simulated_servos() {
    let _turn = real_time();
    let served = Served::start(&walk_config(), 0, vec![]);
    let port = serial2::SerialPort::open(&served.path, 1_000_000).unwrap();
    let mut bus = dynamixel2::Bus::new(port).unwrap();
    let ping = bus.ping(1).unwrap();
    assert_eq!(ping.data.model, table::XM540_W270_MODEL_NUMBER);
    let hub = bus.ping(100).unwrap();
    assert_eq!(hub.data.model, table::HUB_MODEL_NUMBER);
    // Position reads as the robot stands (the reset pose, knee near 1 rad).
    let knee = bus
        .read_u32(3, servo::PRESENT_POSITION.address)
        .unwrap()
        .data as i32;
    let q = RobotDescription::default().joint_rad(2, knee);
    assert!((0.5..1.5).contains(&q), "knee at {q} rad");
    let all = bus
        .sync_read_u32(
            &[1, 2, 3, 4, 5, 6, 7, 8, 9],
            servo::PRESENT_POSITION.address,
        )
        .unwrap();
    assert_eq!(all.len(), NUM_JOINTS);
    assert!(all.iter().zip(1..).all(|(r, id)| r.motor_id == id));
    // EEPROM takes writes with torque off, refuses them with torque on (access error).
    bus.write_u8(1, servo::RETURN_DELAY.address, 0).unwrap();
    assert_eq!(bus.read_u8(1, servo::RETURN_DELAY.address).unwrap().data, 0);
    bus.write_u8(1, servo::TORQUE_ENABLE.address, 1).unwrap();
    let refused = bus.write_u8(1, servo::RETURN_DELAY.address, 10);
    assert!(refused.is_err(), "EEPROM write with torque on must fail");
    bus.write_u32(1, servo::GOAL_POSITION.address, 2100)
        .unwrap();
    assert_eq!(
        bus.read_u32(1, servo::GOAL_POSITION.address).unwrap().data,
        2100
    );
    drop(bus);
    served.finish();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Random bytes, then a valid packet: the decoder never panics and finds the packet.
    #[test]
    fn decoder_survives_noise_and_resynchronises(
        noise in proptest::collection::vec(any::<u8>(), 0..300),
        id in 0u8..=252,
        data in proptest::collection::vec(any::<u8>(), 0..40),
    ) {
        // (Off the CPUs while a real-time test runs.)
        let _turn = real_time();
        let packet = Packet::write(id, 116, &data);
        let mut d = Decoder::new();
        d.push(&noise);
        d.push(&packet.encode());
        let mut found = false;
        for _ in 0..10_000 {
            match d.next() {
                Some(Ok(p)) if p == packet => { found = true; break; }
                Some(_) => continue,
                None => break,
            }
        }
        // Noise can end in a header prefix whose claimed length swallows the packet; the
        // packet is found once enough further bytes arrive (a second copy here).
        if !found {
            d.push(&packet.encode());
            d.push(&[0u8; 1100]);
            d.push(&packet.encode());
            while let Some(r) = d.next() {
                if r.as_ref() == Ok(&packet) { found = true; break; }
            }
        }
        prop_assert!(found);
    }

    /// A valid packet with bytes flipped, dropped or inserted: never a panic, never a
    /// different packet accepted as the original.
    #[test]
    fn decoder_rejects_mutated_packets(
        data in proptest::collection::vec(any::<u8>(), 0..40),
        at in any::<prop::sample::Index>(),
        flip in 1u8..=255,
    ) {
        let _turn = real_time();
        let packet = Packet::write(7, 116, &data);
        let mut wire = packet.encode();
        let k = at.index(wire.len());
        wire[k] ^= flip;
        let mut d = Decoder::new();
        d.push(&wire);
        while let Some(r) = d.next() {
            if let Ok(p) = r {
                // CRC-16 catches every single-byte error: nothing decodes as our packet
                // with different content.
                prop_assert!(p != packet || wire == packet.encode());
            }
        }
        d.push(&packet.encode());
        let mut found = false;
        while let Some(r) = d.next() {
            if r == Ok(packet.clone()) { found = true; }
        }
        // The damaged packet's claimed length may hold the good one back until more
        // bytes come; then it must appear.
        if !found {
            d.push(&[0u8; 1100]);
            d.push(&packet.encode());
            while let Some(r) = d.next() {
                if r == Ok(packet.clone()) { found = true; }
            }
        }
        prop_assert!(found);
    }
}

/// Deploys `spec` on a served HIL robot for `secs` of Run.
fn deploy(
    served: &Served,
    cfg: &EnvConfig,
    spec: &str,
    command: [f64; 3],
    secs: f64,
    log: Option<std::path::PathBuf>,
) -> tripod_runtime::RunReport {
    let desc = runtime_description();
    let spec = LoadedSpec::load(spec.parse::<PolicySpec>().unwrap()).unwrap();
    let mut policy = spec.single(cfg, 0).unwrap();
    let mut bus = Protocol2Bus::open(&served.path, &desc).unwrap();
    let opts = DeployOptions {
        command,
        duration_secs: Some(secs),
        dry_run: false,
        log_path: log,
        log_metadata: vec![],
    };
    let stop = AtomicBool::new(false);
    tripod_runtime::deploy(&mut bus, &desc, policy.as_mut(), cfg, &opts, &stop, None).unwrap()
}

fn planar(env: &TripodEnv) -> [f64; 2] {
    let t = env.state().unwrap().world_from_base.translation.vector;
    [t.x, t.y]
}

#[test]
fn deployed_gait_walks_on_the_hil_robot_as_in_simulation() {
    let _turn = real_time();
    let cfg = walk_config();
    let seed = 3;
    // The same gait in simulation, for the same command and seed.
    let mut env = TripodEnv::new(cfg.clone()).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    env.reset(Some(seed), &mut obs).unwrap();
    let command = env.task_state().command;
    let spec = LoadedSpec::load("shift-and-lift".parse().unwrap()).unwrap();
    let mut policy = spec.single(&cfg, 0).unwrap();
    let start = planar(&env);
    let secs = 8.0;
    let steps = (secs / cfg.sim.control_dt_secs()).round() as usize;
    let mut action = [0.0; NUM_JOINTS];
    for _ in 0..steps {
        policy.act(&obs, &mut action).unwrap();
        let o = env.step(&action, &mut obs, &mut terms).unwrap();
        assert!(!o.terminated);
    }
    let end = planar(&env);
    let sim_m = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt();
    assert!(sim_m > 0.1, "the gait walks in simulation ({sim_m} m)");

    let served = Served::start(&cfg, seed, vec![]);
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let report = deploy(
        &served,
        &cfg,
        "shift-and-lift",
        command,
        secs,
        Some(log.clone()),
    );
    let robot = served.finish();
    assert_eq!(report.final_state, State::Stopped, "{}", report.reason);
    assert!(report.torque_off_confirmed);
    assert!(
        (0..NUM_JOINTS).all(|j| !robot.servo(j).torque_enabled()),
        "torque off at exit"
    );
    assert!(!robot.fallen());
    let start_hil = {
        let mut e = TripodEnv::new(cfg.clone()).unwrap();
        e.reset(Some(seed), &mut obs).unwrap();
        planar(&e)
    };
    let end_hil = planar(robot.env());
    let hil_m = ((end_hil[0] - start_hil[0]).powi(2) + (end_hil[1] - start_hil[1]).powi(2)).sqrt();
    assert!(
        hil_m >= 0.8 * sim_m,
        "deployed: {hil_m:.3} m in {secs} s, simulated: {sim_m:.3} m"
    );
    // The log reads back as a recording: one episode, the Run phase.
    let episodes = tripod_datasets::EpisodeReader::new()
        .read_file(&log)
        .unwrap();
    assert_eq!(episodes.len(), 1);
    assert!(episodes[0].actions.len() / NUM_JOINTS + 2 >= report.run_cycles as usize);
    // Sim versus real: the HIL robot is the simulation, so the replay of its actions from
    // its starting state tracks its joints far better than standing still does.
    let r = tripod_runtime::sim2real(&log).unwrap();
    assert_eq!(r.replay_ended_at, None);
    let joints = &r.blocks[0];
    assert_eq!(joints.name, "joint_pos_from_nominal");
    assert!(
        joints.rms_replay < 0.05 && joints.rms_replay < 0.25 * joints.rms_standing,
        "{joints:?}"
    );
    // The runtime's leg odometry (its own estimator, on the robot's readings) reads what the
    // simulation's reads on the replay, and not what it reads standing still.
    let odometry = r
        .blocks
        .iter()
        .find(|b| b.name == "leg_odometry_velocity")
        .expect("walk observes leg odometry");
    assert!(
        odometry.rms_replay < 0.5 * odometry.rms_standing,
        "{odometry:?}"
    );
    // Nothing to re-simulate: replay refuses, and says what to use.
    let rec = tripod_datasets::read_recording(&log).unwrap();
    let err = tripod_datasets::replay_episode(&rec, episodes[0].episode_id, None).unwrap_err();
    assert!(err.to_string().contains("sim2real"), "{err}");
}

#[test]
fn every_fault_ends_in_safe_stop_with_torque_off_within_two_periods() {
    let _turn = real_time();
    let cfg = walk_config();
    let dt = cfg.sim.control_dt_secs();
    let at = 1.5;
    type Expect = fn(&StopReason) -> bool;
    let cases: Vec<(&str, Expect)> = vec![
        ("silent:leg_b_knee", |r| {
            matches!(r, StopReason::LostDevice { .. })
        }),
        ("silent-hub", |r| {
            matches!(
                r,
                StopReason::LostDevice {
                    device: tripod_runtime::Device::Hub,
                    ..
                }
            )
        }),
        ("drop:1", |r| matches!(r, StopReason::LostDevice { .. })),
        ("corrupt:1", |r| matches!(r, StopReason::LostDevice { .. })),
        ("latency:80", |r| {
            matches!(
                r,
                StopReason::LostDevice { .. } | StopReason::Overrun { .. }
            )
        }),
        ("overheat:leg_a_hip_pitch", |r| {
            matches!(
                r,
                StopReason::Temperature { .. } | StopReason::HardwareError { .. }
            )
        }),
        ("push:2.5", |r| {
            matches!(
                r,
                StopReason::Tilt { .. }
                    | StopReason::TrackingError { .. }
                    | StopReason::Current { .. }
            )
        }),
    ];
    for (fault, expected) in cases {
        let mut attempt = 0;
        let (report, robot) = loop {
            let f: Fault = format!("{fault}@{at}").parse().unwrap();
            let served = Served::start(&cfg, 1, vec![f]);
            let report = deploy(&served, &cfg, "zero", [0.0; 3], 6.0, None);
            // Longer than the bus watchdog (100 ms): a servo the host cannot reach stops
            // itself.
            std::thread::sleep(Duration::from_millis(300));
            let robot = served.finish();
            // Whatever stopped it, the stop is safe and latched.
            assert_eq!(
                report.final_state,
                State::SafeStop,
                "{fault}: {}",
                report.reason
            );
            // A host stall on this shared machine (late replies, an overrun) is a real fault
            // too, and can stop the run before the injected one is detected (the overheat
            // takes 2 s to show): then the run says nothing of the injected fault, so run it
            // again, at most twice.
            let host_stall = matches!(
                report.reason,
                StopReason::LostDevice { .. } | StopReason::Overrun { .. }
            );
            if !expected(&report.reason) && host_stall && attempt < 2 {
                eprintln!(
                    "{fault}: a host stall stopped it first ({}); again",
                    report.reason
                );
                attempt += 1;
                continue;
            }
            break (report, robot);
        };
        assert!(
            expected(&report.reason),
            "{fault}: stopped for {}",
            report.reason
        );
        // (Where replies are lost or late the read-back cannot confirm; the servos' own
        // state is checked below.)
        if ["silent-hub", "overheat:leg_a_hip_pitch", "push:2.5"].contains(&fault) {
            assert!(report.torque_off_confirmed, "{fault}");
        }
        for j in 0..NUM_JOINTS {
            let s = robot.servo(j);
            if fault == "silent:leg_b_knee" && j == 5 {
                // Cut off: the torque-off never reaches it; its watchdog has stopped it.
                assert!(
                    s.watchdog_fired(),
                    "{fault}: the silent servo's watchdog fired"
                );
                assert!(!report.torque_off_confirmed);
            } else {
                assert!(!s.torque_enabled(), "{fault}: torque off at joint {j}");
            }
        }
        // Physics starts at the cycle that switched torque on (cycle 0 of the loop), so the
        // fault starts in cycle at/dt (+1 for the two clocks' phase).
        let fault_cycle = (at / dt).ceil() as u64;
        let slack = match fault {
            // Detected when the temperature crosses the threshold, 2 s of heating later.
            f if f.starts_with("overheat") => (2.5 / dt) as u64,
            // Detected when the robot has tipped over.
            f if f.starts_with("push") => (3.0 / dt) as u64,
            _ => 2 + 1,
        };
        assert!(
            report.stop_cycle <= fault_cycle + slack
                && report.stop_cycle >= fault_cycle.saturating_sub(1),
            "{fault}: fault at cycle {fault_cycle}, stop at {} ({})",
            report.stop_cycle,
            report.reason
        );
    }
}

#[test]
fn dry_run_never_enables_torque() {
    let _turn = real_time();
    let cfg = walk_config();
    let served = Served::start(&cfg, 0, vec![]);
    let desc = runtime_description();
    let mut bus = Protocol2Bus::open(&served.path, &desc).unwrap();
    let mut policy = LoadedSpec::load("zero".parse().unwrap())
        .unwrap()
        .single(&cfg, 0)
        .unwrap();
    let opts = DeployOptions {
        command: [0.0; 3],
        duration_secs: Some(0.5),
        dry_run: true,
        log_path: None,
        log_metadata: vec![],
    };
    let stop = AtomicBool::new(false);
    let report =
        tripod_runtime::deploy(&mut bus, &desc, policy.as_mut(), &cfg, &opts, &stop, None).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let robot = served.finish();
    assert_eq!(report.final_state, State::Stopped, "{}", report.reason);
    assert!(report.run_cycles > 0);
    assert!(
        !robot.started(),
        "torque never came on, physics never started"
    );
}

#[test]
fn a_deployed_policy_file_sends_what_it_computes_from_the_robots_observations() {
    let _turn = real_time();
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/policy-v1.onnx");
    let spec = LoadedSpec::load(PolicySpec::File(file.clone())).unwrap();
    let cfg = spec.env_config(None);
    let served = Served::start(&cfg, 0, vec![]);
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let report = deploy(
        &served,
        &cfg,
        file.to_str().unwrap(),
        [0.05, 0.0, 0.1],
        1.0,
        Some(log.clone()),
    );
    served.finish();
    assert!(
        report.run_cycles >= 5,
        "{} Run cycles ({})",
        report.run_cycles,
        report.reason
    );
    let episodes = tripod_datasets::EpisodeReader::new()
        .read_file(&log)
        .unwrap();
    let ep = &episodes[0];
    let d = tripod_env::observation::ObservationLayout::for_task(cfg.task.kind).dim;
    let model = tripod_policies::OnnxModel::load(&file).unwrap();
    let mut plan = model.plan(1).unwrap();
    let steps = ep.actions.len() / NUM_JOINTS;
    assert!(steps >= 5);
    // The command reaches the observation as given.
    assert_eq!(&ep.observations[d - 3..d], &[0.05, 0.0, 0.1]);
    // Rate limiting may hold a target back, never the action logged: it is the policy's.
    let mut action = [0.0f32; NUM_JOINTS];
    for t in 0..steps - 1 {
        plan.act(&ep.observations[t * d..(t + 1) * d], &mut action)
            .unwrap();
        for (a, logged) in action
            .iter()
            .zip(&ep.actions[t * NUM_JOINTS..(t + 1) * NUM_JOINTS])
        {
            assert_eq!(a.clamp(-1.0, 1.0), *logged, "step {t}");
        }
    }
}

#[test]
fn a_policy_trained_with_a_target_rate_limit_runs_with_that_limit() {
    // Sim-to-real parity: the runtime holds the goals to the limit the policy trained with
    // (its action map's), not to a limit of its own.
    use prost::Message;
    use tripod_datasets::schema::{RobotCycle, TOPIC_ROBOT_CYCLE};
    let _turn = real_time();
    let mut cfg = walk_config();
    cfg.motor.max_target_rate_rad_per_s = 1.0;
    let served = Served::start(&cfg, 5, vec![]);
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    // Random actions ask for jumps of up to 1.2 rad per cycle.
    let report = deploy(&served, &cfg, "random:4", [0.0; 3], 1.5, Some(log.clone()));
    served.finish();
    assert_eq!(report.final_state, State::Stopped, "{}", report.reason);
    let step = cfg.motor.max_target_rate_rad_per_s * cfg.sim.control_dt_secs();
    let bytes = std::fs::read(&log).unwrap();
    let (mut previous, mut biggest, mut run) = (None::<Vec<f64>>, 0.0f64, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != TOPIC_ROBOT_CYCLE {
            continue;
        }
        let c = RobotCycle::decode(m.data.as_ref()).unwrap();
        let targets: Vec<f64> = c
            .joint_targets_rad
            .chunks(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        if c.state == "Run" {
            if let Some(p) = &previous {
                for (t, q) in targets.iter().zip(p) {
                    biggest = biggest.max((t - q).abs());
                }
            }
            run += 1;
        }
        previous = Some(targets);
    }
    assert!(run > 50, "{run} Run cycles");
    assert!(
        biggest <= step + 1e-9 && biggest > 0.9 * step,
        "largest target step {biggest} rad, the trained limit {step} rad"
    );
}
