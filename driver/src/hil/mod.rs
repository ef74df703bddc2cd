//! The hardware-in-the-loop robot: the simulation, run in real time, answering on a serial
//! link as the nine servos and the sensor hub do. The runtime drives it exactly as it drives
//! the robot (`tripod hil` prints the pseudo-terminal's path; `tripod deploy --port` opens
//! it).
//!
//! - The simulated robot starts in its stand: standing in the env's reset pose, physics
//!   frozen, until torque is on at every servo (as a robot is held while it powers up). From
//!   then on physics runs at the control rate against the wall clock; a servo with torque off
//!   is limp (zero motor torque), one with torque on tracks its goal through the env's motor
//!   model.
//! - On the wire: each reply waits for the return delay and its bytes' time at the baud
//!   rate; the request's own wire time is waited first.
//! - Faults ([`Fault`]) start at a time after physics starts.

pub mod devices;
mod serve;

use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tripod_env::motor::MotorCommand;
use tripod_env::{EnvConfig, TripodEnv, JOINT_NAMES, NUM_JOINTS};

use crate::error::{Error, Result};
use crate::protocol::{self, instruction, Packet, BROADCAST_ID};
use crate::robot::RobotDescription;
use crate::table;

pub use devices::{HubSample, HubSim, ServoSim};
pub use serve::{open_pty, serve, HilPty};

/// A fault to inject.
#[derive(Clone, Debug, PartialEq)]
pub enum FaultKind {
    /// Each reply is lost with this probability.
    Drop(f64),
    /// Each reply has one byte flipped with this probability.
    Corrupt(f64),
    /// One servo (joint index) stops receiving and answering (a cut cable).
    SilentServo(usize),
    /// The hub stops answering.
    SilentHub,
    /// Every reply is late by this many ms, for 0.2 s.
    Latency(f64),
    /// One servo (joint index) heats at 20 deg C/s until its hardware error latches.
    Overheat(usize),
    /// A horizontal push of the platform, m/s of velocity change (along +x).
    Push(f64),
}

/// A fault and when it starts, s after physics starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// When, s after the first torque-on.
    pub at_secs: f64,
}

impl FromStr for Fault {
    type Err = Error;

    /// `KIND[:ARG]@SECS`: `drop:0.5@3`, `corrupt:1@3`, `silent:leg_a_knee@3`, `silent-hub@3`,
    /// `latency:30@3`, `overheat:leg_b_hip_pitch@3`, `push:1.5@3`.
    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::Invalid(format!(
                "fault {s:?}: {why} (KIND[:ARG]@SECS; kinds: drop:P, corrupt:P, silent:JOINT, silent-hub, latency:MS, overheat:JOINT, push:M_PER_S)"
            ))
        };
        let (what, at) = s.split_once('@').ok_or_else(|| bad("no @SECS"))?;
        let at_secs: f64 = at.parse().map_err(|_| bad("SECS is not a number"))?;
        if !(at_secs.is_finite() && at_secs >= 0.0) {
            return Err(bad("SECS must be >= 0"));
        }
        let (kind, arg) = what.split_once(':').unwrap_or((what, ""));
        let number = || -> Result<f64> {
            let v: f64 = arg.parse().map_err(|_| bad("ARG is not a number"))?;
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(bad("ARG must be >= 0"))
            }
        };
        let joint = || {
            JOINT_NAMES
                .iter()
                .position(|n| *n == arg)
                .ok_or_else(|| bad("ARG is not a joint name"))
        };
        let kind = match kind {
            "drop" => FaultKind::Drop(number()?.min(1.0)),
            "corrupt" => FaultKind::Corrupt(number()?.min(1.0)),
            "silent" => FaultKind::SilentServo(joint()?),
            "silent-hub" => FaultKind::SilentHub,
            "latency" => FaultKind::Latency(number()?),
            "overheat" => FaultKind::Overheat(joint()?),
            "push" => FaultKind::Push(number()?),
            _ => return Err(bad("unknown kind")),
        };
        Ok(Fault { kind, at_secs })
    }
}

/// The simulated robot behind the bus.
pub struct HilRobot {
    desc: RobotDescription,
    env: TripodEnv,
    servos: Vec<ServoSim>,
    hub: HubSim,
    faults: Vec<Fault>,
    rng: ChaCha8Rng,
    /// Wall time physics started (torque on everywhere), s.
    started_secs: Option<f64>,
    control_steps: u64,
    temperature_c: [f64; NUM_JOINTS],
    obs: Vec<f32>,
    terms: Vec<f32>,
    pushed: Vec<bool>,
    fallen: bool,
    /// Sums of forward, lateral velocity (heading frame) and yaw rate over the steps run.
    velocity_sums: [f64; 3],
    steps_run: u64,
}

/// The env's info fields averaged over the run.
const VELOCITY_FIELDS: [&str; 3] = ["forward_velocity", "lateral_velocity", "yaw_rate"];

fn info_index(name: &str) -> usize {
    tripod_env::INFO_FIELDS
        .iter()
        .position(|(n, _)| *n == name)
        .expect("the env reports it")
}

/// Ambient and starting temperature of the servos, deg C.
const AMBIENT_C: f64 = 30.0;

impl HilRobot {
    /// The robot of `desc`, simulated with `cfg`, its episode reset with `seed`.
    pub fn new(
        desc: RobotDescription,
        cfg: &EnvConfig,
        seed: u64,
        faults: Vec<Fault>,
    ) -> Result<Self> {
        desc.validate()?;
        let mut cfg = cfg.clone();
        // The robot's life is one episode; a fall ends it (physics then holds the last state).
        cfg.task.max_episode_steps = usize::MAX / 2;
        // A blocked joint is the runtime's to stop (its safety check), not the simulation's.
        cfg.task.max_tracking_error_rad = 0.0;
        // A robot is continuous: its servos act on a goal as it arrives and its sensors read
        // the state of the moment. So the simulation advances one physics step at a time, not
        // a policy's control step: stepping whole control steps on its own clock delayed a
        // goal by a full period whenever a step boundary fell between the runtime's read and
        // its write (a latency the policy never trained with, which cost up to 20% of the
        // deployed speed depending on the two clocks' phase).
        cfg.sim.control_decimation = 1;
        let mut env = TripodEnv::new(cfg)?;
        let mut obs = vec![0.0; env.observation_dim()];
        env.reset(Some(seed), &mut obs)?;
        let terms = vec![0.0; env.reward_terms().len()];
        let code = table::baud_code(desc.bus.baud_rate).expect("validated");
        let q = env.readings().joint_pos_rad;
        let servos = desc
            .servo_ids()
            .iter()
            .enumerate()
            .map(|(j, &id)| ServoSim::new(id, code, desc.ticks(j, q[j])))
            .collect();
        let hub = HubSim::new(desc.hub.id);
        let n = faults.len();
        let mut robot = Self {
            desc,
            env,
            servos,
            hub,
            faults,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x4849_4c00),
            started_secs: None,
            control_steps: 0,
            temperature_c: [AMBIENT_C; NUM_JOINTS],
            obs,
            terms,
            pushed: vec![false; n],
            fallen: false,
            velocity_sums: [0.0; 3],
            steps_run: 0,
        };
        robot.publish();
        Ok(robot)
    }

    /// The env (its state is the simulated robot's).
    pub fn env(&self) -> &TripodEnv {
        &self.env
    }

    /// The servo of joint `j`.
    pub fn servo(&self, j: usize) -> &ServoSim {
        &self.servos[j]
    }

    /// Whether physics runs (torque came on at every servo).
    pub fn started(&self) -> bool {
        self.started_secs.is_some()
    }

    /// Mean forward and lateral velocity (heading frame, m/s) and yaw rate (rad/s) over the
    /// control steps simulated so far, `None` before the first.
    pub fn mean_velocity(&self) -> Option<[f64; 3]> {
        (self.steps_run > 0).then(|| self.velocity_sums.map(|s| s / self.steps_run as f64))
    }

    /// Whether the simulated robot has fallen (physics holds its last state).
    pub fn fallen(&self) -> bool {
        self.fallen
    }

    fn since_start(&self, now_secs: f64) -> Option<f64> {
        self.started_secs.map(|s| now_secs - s)
    }

    fn active(&self, now_secs: f64, f: &Fault) -> bool {
        self.since_start(now_secs).is_some_and(|t| t >= f.at_secs)
    }

    /// Advances the simulation to wall time `now_secs` (control steps of the env).
    pub fn advance(&mut self, now_secs: f64) {
        for s in &mut self.servos {
            s.tick(now_secs);
        }
        if self.started_secs.is_none() {
            if self.servos.iter().all(|s| s.torque_enabled()) {
                self.started_secs = Some(now_secs);
            } else {
                return;
            }
        }
        let dt = self.env.config().sim.control_dt_secs();
        let elapsed = self.since_start(now_secs).unwrap_or(0.0);
        // Behind by more than a second (the host stalled): skip ahead, do not spin.
        let due = (elapsed / dt) as u64;
        if due > self.control_steps + (1.0 / dt) as u64 {
            self.control_steps = due - 1;
        }
        while self.control_steps < due {
            self.control_steps += 1;
            self.step(self.control_steps as f64 * dt, dt);
        }
    }

    fn step(&mut self, t_secs: f64, dt: f64) {
        if self.fallen {
            return;
        }
        let mut commands = [MotorCommand::Torque(0.0); NUM_JOINTS];
        for (j, s) in self.servos.iter().enumerate() {
            if s.torque_enabled() {
                commands[j] = MotorCommand::Position(self.desc.joint_rad(j, s.goal_ticks()));
            }
        }
        let mut push = None;
        for (k, f) in self.faults.iter().enumerate() {
            if let FaultKind::Push(v) = f.kind {
                if !self.pushed[k] && t_secs >= f.at_secs {
                    self.pushed[k] = true;
                    let m = self.env.config().robot.total_mass_kg();
                    push = Some([v * m, 0.0, 0.0]);
                }
            }
        }
        match self
            .env
            .step_motor_commands(&commands, push, &mut self.obs, &mut self.terms)
        {
            Ok(o) if !(o.terminated || o.truncated) => {
                let info = self.env.info();
                for (sum, name) in self.velocity_sums.iter_mut().zip(VELOCITY_FIELDS) {
                    *sum += info[info_index(name)];
                }
                self.steps_run += 1;
            }
            _ => self.fallen = true,
        }
        // Servo heating: first order towards ambient + k i^2 (2 min time constant), plus
        // the overheat fault's 20 deg C/s.
        for j in 0..NUM_JOINTS {
            let i = self.joint_current_a(j);
            let target = AMBIENT_C + 2.0 * i * i;
            self.temperature_c[j] += (target - self.temperature_c[j]) * dt / 120.0;
        }
        for f in &self.faults {
            if let FaultKind::Overheat(j) = f.kind {
                if t_secs >= f.at_secs {
                    self.temperature_c[j] += 20.0 * dt;
                }
            }
        }
        self.publish();
    }

    /// The current that gives joint `j`'s last torque through the gearbox, A (joint sign).
    fn joint_current_a(&self, j: usize) -> f64 {
        let m = &self.env.config().motor;
        self.env.joint_effort_nm()[j]
            / (m.gear_efficiency * m.gear_ratio * m.torque_constant_nm_per_a)
    }

    /// Writes the simulated readings into the devices' tables.
    fn publish(&mut self) {
        let r = self.env.readings().clone();
        let limit_a = self.env.config().motor.current_limit_a;
        for j in 0..NUM_JOINTS {
            let dir = self.desc.joints_in_order()[j].direction as f64;
            let ticks = self.desc.ticks(j, r.joint_pos_rad[j]);
            let vel = (dir * r.joint_vel_rad_per_s[j] / table::VELOCITY_RAD_PER_S_PER_UNIT).round()
                as i32;
            // The winding current, which the servo's driver holds within its limit (the
            // joint torque also carries friction and back-EMF damping).
            let amps = (dir * self.joint_current_a(j)).clamp(-limit_a, limit_a);
            let cur = (amps / table::CURRENT_A_PER_UNIT).round() as i32;
            self.servos[j].set_present(ticks, vel, cur, self.temperature_c[j]);
        }
        self.hub.set_sample(&HubSample {
            gravity_in_base: r.imu_gravity_in_base,
            angvel_in_base_rad_per_s: r.imu_angvel_in_base_rad_per_s,
            leg_load_n: r.leg_load_n,
            foot_normal_force_n: r.foot_normal_force_n,
            foot_contact: r.foot_contact,
        });
    }

    fn servo_index(&self, id: u8) -> Option<usize> {
        self.servos.iter().position(|s| s.id() == id)
    }

    fn silent(&self, now_secs: f64, joint: Option<usize>) -> bool {
        self.faults.iter().any(|f| {
            self.active(now_secs, f)
                && match f.kind {
                    FaultKind::SilentServo(j) => joint == Some(j),
                    FaultKind::SilentHub => joint.is_none(),
                    _ => false,
                }
        })
    }

    /// The replies to `p`, received at `now_secs`, each with the delay to wait before sending
    /// it (s): the request's wire time, the device's return delay, the reply's wire time, and
    /// any injected latency.
    pub fn handle(&mut self, p: &Packet, now_secs: f64) -> Vec<(f64, Vec<u8>)> {
        let baud = self.desc.bus.baud_rate;
        let mut replies: Vec<(f64, Packet)> = Vec::new();
        let hub_id = self.hub.id();
        match (p.id, p.instruction) {
            (BROADCAST_ID, instruction::SYNC_READ) if p.params.len() >= 4 => {
                let address = u16::from_le_bytes([p.params[0], p.params[1]]);
                let len = u16::from_le_bytes([p.params[2], p.params[3]]);
                for &id in &p.params[4..] {
                    if let Some(j) = self.servo_index(id) {
                        if !self.silent(now_secs, Some(j)) {
                            let r = self.servos[j].read(address, len, now_secs);
                            replies.push((self.servos[j].return_delay_secs(), r));
                        }
                    }
                }
            }
            (BROADCAST_ID, instruction::SYNC_WRITE) if p.params.len() >= 4 => {
                let address = u16::from_le_bytes([p.params[0], p.params[1]]);
                let len = u16::from_le_bytes([p.params[2], p.params[3]]) as usize;
                for chunk in p.params[4..].chunks(len + 1) {
                    if chunk.len() != len + 1 {
                        break;
                    }
                    if let Some(j) = self.servo_index(chunk[0]) {
                        if !self.silent(now_secs, Some(j)) {
                            self.servos[j].write(address, &chunk[1..], now_secs);
                        }
                    }
                }
            }
            (BROADCAST_ID, instruction::PING) => {
                for j in 0..NUM_JOINTS {
                    if !self.silent(now_secs, Some(j)) {
                        if let Some(r) = self.servos[j].handle(p, now_secs) {
                            replies.push((self.servos[j].return_delay_secs(), r));
                        }
                    }
                }
                if !self.silent(now_secs, None) {
                    if let Some(r) = self.hub.handle(p) {
                        replies.push((self.hub.return_delay_secs(), r));
                    }
                }
            }
            (BROADCAST_ID, _) => {
                // Broadcast Write / Reboot: every servo executes, none replies.
                for j in 0..NUM_JOINTS {
                    if !self.silent(now_secs, Some(j)) {
                        self.servos[j].handle(p, now_secs);
                    }
                }
            }
            (id, _) if id == hub_id => {
                if !self.silent(now_secs, None) {
                    if let Some(r) = self.hub.handle(p) {
                        replies.push((self.hub.return_delay_secs(), r));
                    }
                }
            }
            (id, _) => {
                if let Some(j) = self.servo_index(id) {
                    if !self.silent(now_secs, Some(j)) {
                        if let Some(r) = self.servos[j].handle(p, now_secs) {
                            replies.push((self.servos[j].return_delay_secs(), r));
                        }
                    }
                }
            }
        }
        let mut extra = 0.0;
        let (mut drop, mut corrupt) = (0.0f64, 0.0f64);
        for f in &self.faults {
            if !self.active(now_secs, f) {
                continue;
            }
            let since = self.since_start(now_secs).unwrap_or(0.0) - f.at_secs;
            match f.kind {
                FaultKind::Drop(pr) => drop = drop.max(pr),
                FaultKind::Corrupt(pr) => corrupt = corrupt.max(pr),
                FaultKind::Latency(ms) if since < 0.2 => extra += ms * 1e-3,
                _ => {}
            }
        }
        let mut out = Vec::with_capacity(replies.len());
        let mut first = protocol::wire_time_secs(p.encode().len(), baud) + extra;
        for (delay, r) in replies {
            if drop > 0.0 && self.rng.random_bool(drop) {
                continue;
            }
            let mut bytes = r.encode();
            if corrupt > 0.0 && self.rng.random_bool(corrupt) {
                let k = self.rng.random_range(0..bytes.len());
                bytes[k] ^= 1 << self.rng.random_range(0..8);
            }
            out.push((
                first + delay + protocol::wire_time_secs(bytes.len(), baud),
                bytes,
            ));
            first = 0.0;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_bad_ones_say_why() {
        assert_eq!(
            "silent:leg_a_knee@3".parse::<Fault>().unwrap(),
            Fault {
                kind: FaultKind::SilentServo(2),
                at_secs: 3.0
            }
        );
        assert_eq!(
            "drop:0.5@1.5".parse::<Fault>().unwrap().kind,
            FaultKind::Drop(0.5)
        );
        for bad in [
            "drop:0.5",
            "silent:knee@1",
            "fly@1",
            "push:-1@1",
            "latency:x@1",
        ] {
            let e = bad.parse::<Fault>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
