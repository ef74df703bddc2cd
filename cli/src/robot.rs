//! The robot's verbs: `hil` (the hardware-in-the-loop robot), `check` (bring-up: every
//! device on the bus), `calibrate` (zero offsets), `deploy` (a policy on the robot).

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use tripod_driver::hil::{self, Fault, HilRobot};
use tripod_driver::{Protocol2Bus, RobotBus, RobotDescription};
use tripod_env::{ActionMap, EnvConfig, NUM_JOINTS};
use tripod_policies::{LoadedSpec, PolicySpec};
use tripod_runtime::{DeployOptions, State};

/// The robot description: the file, or the defaults (IDs 1..=9, hub 100, 1 Mbaud).
pub fn description(path: Option<&Path>) -> Result<RobotDescription> {
    Ok(match path {
        Some(p) => RobotDescription::load(p)?,
        None => RobotDescription::default(),
    })
}

fn signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing the signal handler")?;
    }
    Ok(stop)
}

/// `tripod hil`.
pub fn serve_hil(
    robot: Option<&Path>,
    config: Option<&Path>,
    policy: Option<&str>,
    seed: u64,
    faults: &[String],
    path_file: Option<&Path>,
) -> Result<i32> {
    let desc = description(robot)?;
    let cfg = env_config(config, policy)?;
    let faults = faults
        .iter()
        .map(|f| f.parse::<Fault>())
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let mut sim = HilRobot::new(desc, &cfg, seed, faults)?;
    let mut pty = hil::open_pty()?;
    println!("{}", pty.path.display());
    if let Some(f) = path_file {
        std::fs::write(f, format!("{}\n", pty.path.display()))
            .with_context(|| format!("writing {}", f.display()))?;
    }
    eprintln!(
        "tripod hil: the simulated robot answers on {} (Ctrl-C stops it)",
        pty.path.display()
    );
    let stop = signals()?;
    let answered = hil::serve(&mut pty.device, &mut sim, &stop)?;
    let s = sim.env().state();
    let x = s.map_or(0.0, |s| s.world_from_base.translation.vector.x);
    let y = s.map_or(0.0, |s| s.world_from_base.translation.vector.y);
    let t = s.map_or(0.0, |s| s.time_secs);
    let v = sim.mean_velocity().unwrap_or([0.0; 3]);
    eprintln!(
        "tripod hil: {answered} instructions answered; simulated {t:.2} s, platform at x {x:.3} m, y {y:.3} m; mean forward {:.4} m/s, lateral {:.4} m/s, yaw rate {:.4} rad/s{}",
        v[0],
        v[1],
        v[2],
        if sim.fallen() { " (fallen)" } else { "" }
    );
    Ok(0)
}

/// The env config for the HIL robot or a deploy: the file, else a learned policy's own,
/// else the defaults.
fn env_config(config: Option<&Path>, policy: Option<&str>) -> Result<EnvConfig> {
    let given = config.map(EnvConfig::from_toml_file).transpose()?;
    Ok(match policy {
        Some(p) => {
            LoadedSpec::load(p.parse::<PolicySpec>().context("--policy")?)?.env_config(given)
        }
        None => given.unwrap_or_default(),
    })
}

/// `tripod check`.
pub fn check(robot: Option<&Path>, port: &Path) -> Result<i32> {
    let desc = description(robot)?;
    let mut bus = Protocol2Bus::open(port, &desc)?;
    println!(
        "{:<18} {:>3} {:>6} {:>4} {:>4} {:>16} {:>6} {:>9} {:>6} {:>5}",
        "device", "id", "model", "fw", "mode", "limits rad", "temp C", "pos rad", "torque", "error"
    );
    let mut missing = 0;
    for r in bus.scan() {
        match r {
            Ok(d) => {
                let opt = |v: Option<f64>, p: usize| v.map_or("-".into(), |v| format!("{v:.p$}"));
                println!(
                    "{:<18} {:>3} {:>6} {:>4} {:>4} {:>16} {:>6} {:>9} {:>6} {:>#5x}",
                    d.role,
                    d.id,
                    d.model,
                    d.firmware,
                    d.operating_mode.map_or("-".into(), |m| m.to_string()),
                    d.limits_rad
                        .map_or("-".into(), |(a, b)| format!("[{a:.2}, {b:.2}]")),
                    opt(d.temperature_c, 0),
                    opt(d.position_rad, 3),
                    d.torque_enabled
                        .map_or("-", |t| if t { "on" } else { "off" }),
                    d.hardware_error,
                );
            }
            Err((role, e)) => {
                missing += 1;
                println!("{role:<18} {e}");
            }
        }
    }
    if missing > 0 {
        eprintln!("tripod check: {missing} device(s) did not answer");
        return Ok(1);
    }
    Ok(0)
}

/// `tripod calibrate`: with the robot held in the nominal pose of `config` (or all joints at
/// zero), reads every servo and writes the description with the offsets that make it read so.
pub fn calibrate(
    robot: Option<&Path>,
    port: &Path,
    config: Option<&Path>,
    pose: &str,
    out: &Path,
) -> Result<i32> {
    let desc = description(robot)?;
    let cfg = env_config(config, None)?;
    let map = ActionMap::of(&cfg);
    let pose_rad: [f64; NUM_JOINTS] = match pose {
        "nominal" => std::array::from_fn(|j| map.nominal_rad(j)),
        "zero" => [0.0; NUM_JOINTS],
        other => bail!("--pose {other:?}: nominal or zero"),
    };
    let mut bus = Protocol2Bus::open(port, &desc)?;
    let ids = desc.servo_ids();
    let replies = bus.sync_read(&ids, tripod_driver::table::servo::PRESENT_POSITION)?;
    let mut ticks = [0i32; NUM_JOINTS];
    for (j, r) in replies.into_iter().enumerate() {
        let p = r.with_context(|| format!("reading {}", tripod_env::JOINT_NAMES[j]))?;
        ticks[j] = tripod_driver::table::read_le(p.data(), 0, 4, true) as i32;
    }
    let calibrated = desc.calibrated(&ticks, &pose_rad);
    calibrated.validate()?;
    std::fs::write(out, calibrated.to_toml_string())
        .with_context(|| format!("writing {}", out.display()))?;
    for (j, name) in tripod_env::JOINT_NAMES.iter().enumerate() {
        println!(
            "{name:<18} ticks {:>5}  zero_offset_rad {:+.4}",
            ticks[j], calibrated.joints[*name].zero_offset_rad
        );
    }
    eprintln!("tripod calibrate: wrote {}", out.display());
    Ok(0)
}

/// `tripod deploy` arguments.
#[derive(clap::Args)]
pub struct DeployArgs {
    #[arg(long, help = crate::policy_help())]
    policy: String,
    /// Robot description (default: IDs 1-9, hub 100, 1 Mbaud).
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Serial port (a USB adapter, or `tripod hil`'s pty).
    #[arg(long)]
    port: PathBuf,
    /// The command: vx,vy,wz (m/s, m/s, rad/s).
    #[arg(long, default_value = "0,0,0", value_parser = parse_command, allow_hyphen_values = true)]
    command: [f64; 3],
    /// Read commands (vx,vy,wz lines) from stdin while running.
    #[arg(long)]
    command_stdin: bool,
    /// Seconds of Run before an orderly stop (default: until Ctrl-C).
    #[arg(long, value_parser = parse_duration)]
    duration: Option<f64>,
    /// Read and compute, never enable torque.
    #[arg(long)]
    dry_run: bool,
    /// The run's log (MCAP; default: deploy-UNIXTIME.mcap).
    #[arg(long)]
    log: Option<PathBuf>,
    /// Env config for a scripted policy (a learned policy carries its own).
    #[arg(long)]
    config: Option<PathBuf>,
}

/// Parses a positive number of seconds.
fn parse_duration(s: &str) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(d) if d.is_finite() && d > 0.0 => Ok(d),
        _ => Err(format!("{s:?}: must be a positive number of seconds")),
    }
}

/// Parses `vx,vy,wz`.
pub fn parse_command(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| format!("{s:?}: {e} (expected vx,vy,wz: m/s, m/s, rad/s)"))?;
    match v.as_slice() {
        [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok([*a, *b, *c]),
        _ => Err(format!(
            "{s:?}: expected three finite numbers vx,vy,wz (m/s, m/s, rad/s)"
        )),
    }
}

/// `tripod deploy`.
pub fn deploy(a: DeployArgs) -> Result<i32> {
    let desc = description(a.robot.as_deref())?;
    let spec = LoadedSpec::load(a.policy.parse::<PolicySpec>().context("--policy")?)?;
    let given = a
        .config
        .as_deref()
        .map(EnvConfig::from_toml_file)
        .transpose()?;
    let cfg = spec.env_config(given);
    let mut policy = spec.single(&cfg, 0)?;
    let mut bus = Protocol2Bus::open(&a.port, &desc)?;
    let stop = signals()?;
    let (tx, rx) = std::sync::mpsc::channel();
    if a.command_stdin {
        std::thread::spawn(move || {
            for line in std::io::stdin().lock().lines().map_while(|l| l.ok()) {
                match parse_command(&line) {
                    Ok(c) => {
                        if tx.send(c).is_err() {
                            break;
                        }
                    }
                    Err(e) => eprintln!("tripod deploy: ignored command {e}"),
                }
            }
        });
    }
    let log = a.log.clone().unwrap_or_else(|| {
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        PathBuf::from(format!("deploy-{stamp}.mcap"))
    });
    let opts = DeployOptions {
        command: a.command,
        duration_secs: a.duration,
        dry_run: a.dry_run,
        log_path: Some(log),
        log_metadata: vec![
            ("robot_description", desc.to_toml_string()),
            ("command", format!("{:?}", a.command)),
            ("dry_run", a.dry_run.to_string()),
        ],
    };
    eprintln!(
        "tripod deploy: {} on {} at {:.0} Hz{}",
        policy.name(),
        a.port.display(),
        1.0 / cfg.sim.control_dt_secs(),
        if a.dry_run {
            " (dry run: torque stays off)"
        } else {
            ""
        }
    );
    let report = tripod_runtime::deploy(
        &mut bus,
        &desc,
        policy.as_mut(),
        &cfg,
        &opts,
        &stop,
        a.command_stdin.then_some(&rx),
    )?;
    let t = &report.timing;
    eprintln!(
        "tripod deploy: {} ({}) after {} cycles, {} in Run; torque off: {}",
        report.final_state.name(),
        report.reason,
        t.cycles,
        report.run_cycles,
        if a.dry_run {
            "never on (dry run)"
        } else if report.torque_off_confirmed {
            "confirmed by every servo"
        } else {
            "NOT confirmed by every servo (a silent servo stops on its bus watchdog)"
        },
    );
    eprintln!(
        "tripod deploy: timing: deadline misses {:.2}% ({} of {}), jitter p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; work p50 {:.3} ms",
        100.0 * t.miss_rate(),
        t.deadline_misses,
        t.cycles,
        t.jitter_p50_secs * 1e3,
        t.jitter_p99_secs * 1e3,
        t.jitter_max_secs * 1e3,
        t.work_p50_secs * 1e3,
    );
    if let Some(p) = &report.log_path {
        eprintln!("tripod deploy: log {}", p.display());
    }
    Ok(match report.final_state {
        State::Stopped => 0,
        _ if matches!(report.reason, tripod_runtime::StopReason::Interrupted) => 130,
        _ => 3,
    })
}

/// `tripod sim2real`.
pub fn sim2real(log: &Path, json: Option<&Path>) -> Result<i32> {
    let r = tripod_runtime::sim2real(log)?;
    println!(
        "{} control steps; the replay {}",
        r.steps,
        match r.replay_ended_at {
            Some(t) => format!("fell at step {t}"),
            None => "stayed up".into(),
        }
    );
    println!(
        "{:<24} {:>14} {:>16}  unit",
        "observation block", "RMS replay", "RMS standing"
    );
    for b in &r.blocks {
        println!(
            "{:<24} {:>14.4} {:>16.4}  {}",
            b.name, b.rms_replay, b.rms_standing, b.unit
        );
    }
    if let Some(path) = json {
        let blocks: Vec<_> = r
            .blocks
            .iter()
            .map(|b| {
                serde_json::json!({
                    "block": b.name,
                    "unit": b.unit,
                    "rms_replay": b.rms_replay,
                    "rms_standing": b.rms_standing,
                })
            })
            .collect();
        let doc = serde_json::json!({
            "log": log.display().to_string(),
            "steps": r.steps,
            "replay_ended_at": r.replay_ended_at,
            "blocks": blocks,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(0)
}
