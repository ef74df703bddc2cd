//! The fixed-rate loop and its state machine.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use tripod_datasets::schema::RobotCycle;
use tripod_driver::bus::{BusReadings, RobotBus};
use tripod_driver::clock::sleep_until;
use tripod_driver::robot::RobotDescription;
use tripod_env::observation::{build_observation, ObservationLayout};
use tripod_env::odometry::LegOdometry;
use tripod_env::sensors::SensorReadings;
use tripod_env::task::TaskState;
use tripod_env::{ActionMap, EnvConfig, NUM_JOINTS};
use tripod_policies::Policy;

use crate::error::{Error, Result};
use crate::log::RunLog;
use crate::safety::{limit_targets, Device, Monitor, State, StopReason};

/// How to run.
#[derive(Clone, Debug)]
pub struct DeployOptions {
    /// The task command: forward and lateral speed (m/s), yaw rate (rad/s).
    pub command: [f64; 3],
    /// Length of the Run phase, s (`None`: until interrupted).
    pub duration_secs: Option<f64>,
    /// Read and compute, never enable torque, never write targets.
    pub dry_run: bool,
    /// Where to record the run (MCAP).
    pub log_path: Option<PathBuf>,
    /// Metadata for the log (robot description, policy path).
    pub log_metadata: Vec<(&'static str, String)>,
}

/// Deadline misses and jitter of the loop.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimingStats {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose work ended after the next cycle's deadline.
    pub deadline_misses: u64,
    /// Median start lateness, s.
    pub jitter_p50_secs: f64,
    /// 99th percentile start lateness, s.
    pub jitter_p99_secs: f64,
    /// Largest start lateness, s.
    pub jitter_max_secs: f64,
    /// Median work time (read to write), s.
    pub work_p50_secs: f64,
}

impl TimingStats {
    fn of(jitter: &mut [f64], work: &mut [f64], misses: u64) -> Self {
        let q = |v: &mut [f64], p: f64| {
            if v.is_empty() {
                return 0.0;
            }
            v.sort_by(f64::total_cmp);
            v[((v.len() - 1) as f64 * p).round() as usize]
        };
        Self {
            cycles: jitter.len() as u64,
            deadline_misses: misses,
            jitter_p50_secs: q(jitter, 0.5),
            jitter_p99_secs: q(jitter, 0.99),
            jitter_max_secs: q(jitter, 1.0),
            work_p50_secs: q(work, 0.5),
        }
    }

    /// Deadline misses per cycle.
    pub fn miss_rate(&self) -> f64 {
        self.deadline_misses as f64 / self.cycles.max(1) as f64
    }
}

/// How a run went.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// The last state: `SafeStop` after a fault or an interrupt, `Stopped` after the duration.
    pub final_state: State,
    /// Why it ended.
    pub reason: StopReason,
    /// The cycle that detected the stop, and the cycle the fault was first seen (a missing
    /// reply, a threshold), for latency checks.
    pub stop_cycle: u64,
    /// Cycles spent in Run.
    pub run_cycles: u64,
    /// The loop's timing.
    pub timing: TimingStats,
    /// Every servo read back torque off at the end (or, dry run, it never came on). False
    /// when a servo no longer answers: its bus watchdog stops it.
    pub torque_off_confirmed: bool,
    /// The log, if one was written.
    pub log_path: Option<PathBuf>,
}

/// Runs `policy` (made for `cfg`) on the robot behind `bus` until the duration ends, `stop`
/// is set (Ctrl-C), or a fault stops it; `commands` may change the command while running.
pub fn deploy(
    bus: &mut dyn RobotBus,
    desc: &RobotDescription,
    policy: &mut dyn Policy,
    cfg: &EnvConfig,
    opts: &DeployOptions,
    stop: &AtomicBool,
    commands: Option<&Receiver<[f64; 3]>>,
) -> Result<RunReport> {
    if opts.command.iter().any(|c| !c.is_finite()) {
        return Err(Error::Invalid(format!(
            "command {:?} is not finite",
            opts.command
        )));
    }
    if let Some(c) = policy.contract() {
        c.check(cfg)?;
    }
    let mut log = match &opts.log_path {
        Some(p) => Some(RunLog::create(p, cfg, &policy.name(), &opts.log_metadata)?),
        None => None,
    };
    let mut run = Loop::new(desc, cfg, opts);
    let result = run.run(bus, policy, stop, commands, log.as_mut());
    // Sync writes are unacknowledged: switch off, read back, up to three times.
    let torque_off_confirmed = opts.dry_run
        || (0..3).any(|_| {
            let _ = bus.set_torque(false);
            bus.torque_enabled().iter().all(|t| *t == Some(false))
        });
    let (reason, stop_cycle) = result?;
    let final_state = reason.end_state();
    if let Some(log) = log.as_mut() {
        // The closing record: the robot as read after the switch-off (a device gone is
        // missing here too), and whether every servo confirmed torque off.
        let after = bus.read();
        let mut msg = run.cycle_message(stop_cycle + 1, final_state, 0.0, 0.0, &after);
        msg.stop_reason = reason.to_string();
        msg.torque_on = !torque_off_confirmed;
        log.cycle(&msg)?;
    }
    if let Some(log) = log {
        log.finish()?;
    }
    let timing = TimingStats::of(&mut run.jitter, &mut run.work, run.misses);
    Ok(RunReport {
        final_state,
        reason,
        stop_cycle,
        run_cycles: run.run_cycles,
        timing,
        torque_off_confirmed,
        log_path: opts.log_path.clone(),
    })
}

struct Loop<'a> {
    desc: &'a RobotDescription,
    cfg: &'a EnvConfig,
    opts: &'a DeployOptions,
    map: ActionMap,
    layout_dim: usize,
    limits: [[f64; 2]; NUM_JOINTS],
    dt: f64,
    state: State,
    targets: [f64; NUM_JOINTS],
    last_action: [f32; NUM_JOINTS],
    last: SensorReadings,
    /// Leg odometry on the robot's readings, as the simulation runs it (reset when Run
    /// starts, advanced once per Run cycle), for the tasks that observe it.
    odometry: Option<LegOdometry>,
    task: TaskState,
    jitter: Vec<f64>,
    work: Vec<f64>,
    misses: u64,
    run_cycles: u64,
    torque_on: bool,
}

impl<'a> Loop<'a> {
    fn new(desc: &'a RobotDescription, cfg: &'a EnvConfig, opts: &'a DeployOptions) -> Self {
        let map = ActionMap::of(cfg);
        let limits = std::array::from_fn(|j| cfg.robot.joint_limits.of_joint(j % 3));
        Self {
            desc,
            cfg,
            opts,
            layout_dim: ObservationLayout::for_task(cfg.task.kind).dim,
            map,
            limits,
            dt: cfg.sim.control_dt_secs(),
            state: State::Disarmed,
            targets: [0.0; NUM_JOINTS],
            last_action: [0.0; NUM_JOINTS],
            last: SensorReadings::default(),
            odometry: cfg.leg_odometry(),
            task: TaskState {
                command: opts.command,
                ..TaskState::default()
            },
            jitter: Vec::new(),
            work: Vec::new(),
            misses: 0,
            run_cycles: 0,
            torque_on: false,
        }
    }

    /// Fills the readings with this cycle's replies (a missing device keeps its last one:
    /// the monitor counts the misses).
    fn absorb(&mut self, r: &BusReadings) {
        for (j, s) in r.servos.iter().enumerate() {
            if let Some(s) = s {
                self.last.joint_pos_rad[j] = s.position_rad;
                self.last.joint_vel_rad_per_s[j] = s.velocity_rad_per_s;
            }
        }
        if let Some(h) = &r.hub {
            self.last.imu_gravity_in_base = h.gravity_in_base;
            self.last.imu_angvel_in_base_rad_per_s = h.angvel_in_base_rad_per_s;
            self.last.leg_load_n = h.leg_load_n;
            self.last.foot_normal_force_n = h.foot_normal_force_n;
            self.last.foot_contact = h.foot_contact;
        }
    }

    fn observation(&self, out: &mut [f32]) {
        build_observation(
            self.cfg.task.kind,
            &self.last,
            self.map.nominal_pose_rad,
            &self.last_action,
            self.odometry.as_ref(),
            &self.task,
            out,
        );
    }

    fn cycle_message(
        &self,
        cycle: u64,
        state: State,
        jitter: f64,
        work: f64,
        r: &BusReadings,
    ) -> RobotCycle {
        let per = |f: &dyn Fn(&tripod_driver::bus::ServoReading) -> f64| -> Vec<f64> {
            r.servos
                .iter()
                .map(|s| s.as_ref().map_or(f64::NAN, f))
                .collect()
        };
        let mut missing = 0u32;
        for (j, s) in r.servos.iter().enumerate() {
            if s.is_none() {
                missing |= 1 << j;
            }
        }
        if r.hub.is_none() {
            missing |= 1 << NUM_JOINTS;
        }
        RobotCycle {
            cycle,
            state: state.name().into(),
            scheduled_secs: cycle as f64 * self.dt,
            jitter_secs: jitter,
            work_secs: work,
            overrun: work + jitter > self.dt,
            joint_targets_rad: to_bytes(&self.targets),
            joint_pos_rad: to_bytes(&per(&|s| s.position_rad)),
            current_a: to_bytes(&per(&|s| s.current_a)),
            temperature_c: to_bytes(&per(&|s| s.temperature_c)),
            missing_devices: missing,
            bus_errors: r.errors.clone(),
            stop_reason: String::new(),
            torque_on: self.torque_on,
        }
    }

    fn run(
        &mut self,
        bus: &mut dyn RobotBus,
        policy: &mut dyn Policy,
        stop: &AtomicBool,
        commands: Option<&Receiver<[f64; 3]>>,
        mut log: Option<&mut RunLog>,
    ) -> Result<(StopReason, u64)> {
        self.state = State::Verify;
        if let Err(e) = bus.configure(self.cfg) {
            return Ok((StopReason::Verify(e.to_string()), 0));
        }
        let mut monitor = Monitor::new(self.desc.safety.clone());
        // A policy trained with a target step limit (its action map's) runs with that limit,
        // or robot.toml's if that is set and stricter; one trained without runs with
        // robot.toml's, else TARGET_RATE_PER_NO_LOAD_SPEED times the no-load speed.
        let set = self.desc.safety.max_target_rate_rad_per_s * self.dt;
        let trained = self.map.max_target_step_rad;
        let max_step = match (trained > 0.0, set > 0.0) {
            (true, true) => trained.min(set),
            (true, false) => trained,
            (false, true) => set,
            (false, false) => {
                tripod_driver::robot::TARGET_RATE_PER_NO_LOAD_SPEED
                    * self.cfg.motor.no_load_speed_rad_per_s()
                    * self.dt
            }
        };
        let mut obs = vec![0.0f32; self.layout_dim];
        let mut action = [0.0f32; NUM_JOINTS];
        let t0 = Instant::now();
        let hold_cycles = (self.desc.safety.hold_secs / self.dt).ceil() as u64;
        let mut state_since = 0u64;
        let mut run_started: Option<u64> = None;
        // The action sent last cycle, logged with the observation that follows it.
        let mut pending: Option<[f32; NUM_JOINTS]> = None;
        let mut cycle = 0u64;
        loop {
            let deadline = t0 + Duration::from_secs_f64(cycle as f64 * self.dt);
            sleep_until(deadline);
            let start = Instant::now();
            let jitter = (start - deadline).as_secs_f64();
            let readings = bus.read();
            self.absorb(&readings);
            let tracking = (self.torque_on && self.state != State::Verify).then_some(&self.targets);
            let mut reason = monitor.check(&readings, tracking);
            if let Some(StopReason::HardwareError {
                device: Device::Servo(j),
                status,
            }) = &mut reason
            {
                *status = bus.hardware_error(*j).unwrap_or(0);
            }
            if reason.is_none() && stop.load(Ordering::Relaxed) {
                reason = Some(StopReason::Interrupted);
            }
            if let Some(rx) = commands {
                while let Ok(c) = rx.try_recv() {
                    if c.iter().all(|v| v.is_finite()) {
                        self.task.command = c;
                    }
                }
            }
            if reason.is_none() {
                let previous = self.targets;
                match self.state {
                    State::Verify => {
                        // The first full reading: hold where the robot is.
                        self.targets = self.last.joint_pos_rad;
                        if !self.opts.dry_run {
                            if let Err(e) = bus
                                .write_targets(&self.targets)
                                .and_then(|_| bus.set_torque(true))
                            {
                                reason = Some(StopReason::Bus(e.to_string()));
                            }
                            self.torque_on = reason.is_none();
                        }
                        self.state = State::Hold;
                        state_since = cycle;
                    }
                    State::Hold => {
                        if cycle - state_since >= hold_cycles {
                            self.state = State::Ramp;
                            state_since = cycle;
                        }
                    }
                    State::Ramp => {
                        let step = self.desc.safety.ramp_speed_rad_per_s * self.dt;
                        let mut done = true;
                        for j in 0..NUM_JOINTS {
                            let goal = self
                                .map
                                .nominal_rad(j)
                                .clamp(self.limits[j][0], self.limits[j][1]);
                            let d = goal - self.targets[j];
                            self.targets[j] += d.clamp(-step, step);
                            done &= d.abs() <= step;
                        }
                        if done {
                            self.state = State::Run;
                            state_since = cycle;
                            run_started = Some(cycle);
                            policy.reset();
                            self.last_action = [0.0; NUM_JOINTS];
                            if let Some(odometry) = &mut self.odometry {
                                odometry.reset();
                            }
                        }
                    }
                    State::Run => {
                        if let Some(odometry) = &mut self.odometry {
                            odometry.update(&self.last);
                        }
                        self.observation(&mut obs);
                        // The episode starts with the observation the first action is
                        // computed from; each action is logged with the one that follows it.
                        if let Some(l) = log.as_deref_mut() {
                            if !l.episode_open() {
                                l.start(&obs)?;
                            } else if let Some(a) = pending.take() {
                                l.step(&a, &obs, None)?;
                            }
                        }
                        if obs.iter().any(|v| !v.is_finite()) {
                            reason = Some(StopReason::NonFinite("observation"));
                        } else if let Err(e) = policy.act(&obs, &mut action) {
                            reason = Some(StopReason::Policy(e.to_string()));
                        } else if action.iter().any(|v| !v.is_finite()) {
                            reason = Some(StopReason::NonFinite("action"));
                        } else {
                            for a in &mut action {
                                *a = a.clamp(-1.0, 1.0);
                            }
                            for (j, &a) in action.iter().enumerate() {
                                self.targets[j] = self.map.position_target_rad(j, a);
                            }
                            limit_targets(&mut self.targets, &previous, &self.limits, max_step);
                            self.last_action = action;
                            pending = Some(action);
                            self.run_cycles += 1;
                        }
                    }
                    State::Disarmed | State::SafeStop | State::Stopped => {}
                }
                if reason.is_none() && !self.opts.dry_run && self.torque_on {
                    if let Err(e) = bus.write_targets(&self.targets) {
                        reason = Some(StopReason::Bus(e.to_string()));
                    }
                }
            }
            let work = start.elapsed().as_secs_f64();
            let next = t0 + Duration::from_secs_f64((cycle + 1) as f64 * self.dt);
            let late = Instant::now().saturating_duration_since(next).as_secs_f64();
            if late > 0.0 {
                self.misses += 1;
            }
            self.jitter.push(jitter);
            self.work.push(work);
            if reason.is_none() {
                reason = monitor.timing(late);
            }
            if reason.is_none() {
                if let (Some(d), Some(s)) = (self.opts.duration_secs, run_started) {
                    if (cycle + 1 - s) as f64 * self.dt >= d {
                        reason = Some(StopReason::Completed);
                    }
                }
            }
            if let Some(r) = &reason {
                self.state = r.end_state();
            }
            if let Some(l) = log.as_deref_mut() {
                let mut msg = self.cycle_message(cycle, self.state, jitter, work, &readings);
                if let Some(r) = &reason {
                    msg.stop_reason = r.to_string();
                }
                l.cycle(&msg)?;
                if let (Some(r), true) = (&reason, l.episode_open()) {
                    // The run's last transition: the last action sent and what followed it.
                    self.observation(&mut obs);
                    let a = pending.take().unwrap_or([0.0; NUM_JOINTS]);
                    l.step(&a, &obs, Some(r.is_fault()))?;
                }
            }
            if let Some(r) = reason {
                return Ok((r, cycle));
            }
            cycle += 1;
        }
    }
}

/// f64s as little-endian bytes (the schema's arrays).
fn to_bytes(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}
