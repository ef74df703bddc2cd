//! The bus the runtime drives: [`RobotBus`], in the robot's terms (joint angles in rad, SI
//! readings), and [`Protocol2Bus`], its Dynamixel Protocol 2.0 implementation over a byte
//! [`Transport`].
//!
//! Replies are matched by ID under one deadline per transaction: a servo that stays silent
//! (or whose reply is damaged) is missing from that cycle's readings, and every other
//! device's reply still counts. (A client that expects the replies of a sync read strictly in
//! order, as `dynamixel2` does, loses every reply after the silent one.)

use std::io;
use std::path::Path;
use std::time::{Duration, Instant};

use tripod_env::{EnvConfig, NUM_JOINTS};

use crate::error::{Error, Result};
use crate::protocol::{self, instruction, status_error, DecodeError, Decoder, Packet};
use crate::robot::RobotDescription;
use crate::table::{self, hub, servo, Item};

/// A byte link to the devices: a serial port, a pseudo-terminal.
pub trait Transport: Send {
    /// Sends every byte.
    fn send(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Reads what arrives into `buf`, waiting until `deadline`; `Ok(0)` once it has passed.
    fn receive(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize>;
    /// Drops bytes received and not read (stale replies).
    fn discard_input(&mut self) -> io::Result<()>;
}

impl Transport for serial2::SerialPort {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.write_all(bytes)
    }
    fn receive(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        // serial2 waits in whole ms: round up, so a wait never ends before the deadline;
        // past it, take what has already arrived (a zero wait).
        let left = deadline.saturating_duration_since(Instant::now());
        self.set_read_timeout(Duration::from_millis(left.as_micros().div_ceil(1000) as u64))?;
        match self.read(buf) {
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::WouldBlock
                        | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }
    fn discard_input(&mut self) -> io::Result<()> {
        self.discard_input_buffer()
    }
}

/// What a device says about itself (`tripod check`).
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceInfo {
    /// Device ID.
    pub id: u8,
    /// What it is on the robot (`leg_a_knee`, `hub`).
    pub role: String,
    /// Model number.
    pub model: u16,
    /// Firmware version.
    pub firmware: u8,
    /// Servos: operating mode.
    pub operating_mode: Option<u8>,
    /// Servos: position limits, rad (min, max) in the joint's terms.
    pub limits_rad: Option<(f64, f64)>,
    /// Servos: temperature, deg C.
    pub temperature_c: Option<f64>,
    /// Servos: present joint angle, rad.
    pub position_rad: Option<f64>,
    /// Servos: torque enabled.
    pub torque_enabled: Option<bool>,
    /// Hardware error status.
    pub hardware_error: u8,
}

/// One servo's reading in one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ServoReading {
    /// Joint angle, rad (the model's convention, through the description).
    pub position_rad: f64,
    /// Joint velocity, rad/s.
    pub velocity_rad_per_s: f64,
    /// Current, A (signed as the joint).
    pub current_a: f64,
    /// Temperature, deg C.
    pub temperature_c: f64,
    /// Input voltage, V.
    pub voltage_v: f64,
    /// The status packet's Alert bit: the servo has a hardware error (and has cut torque).
    pub alert: bool,
}

/// The sensor hub's reading in one cycle, SI.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HubReading {
    /// Sample counter (wraps).
    pub sample_counter: u16,
    /// Gravity direction in the platform frame (unit vector).
    pub gravity_in_base: [f64; 3],
    /// Angular velocity in the platform frame, rad/s.
    pub angvel_in_base_rad_per_s: [f64; 3],
    /// Weight cells, N.
    pub leg_load_n: [f64; 3],
    /// Foot normal forces, N.
    pub foot_normal_force_n: [f64; 3],
    /// Foot contacts.
    pub foot_contact: [bool; 3],
    /// The Alert bit.
    pub alert: bool,
}

/// One cycle's readings: `None` for a device that did not answer in time (or whose reply was
/// damaged); `errors` says why.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BusReadings {
    /// Per joint.
    pub servos: [Option<ServoReading>; NUM_JOINTS],
    /// The hub.
    pub hub: Option<HubReading>,
    /// What went wrong on the bus this cycle, for the log.
    pub errors: Vec<String>,
}

/// The robot's devices as the runtime uses them. A new bus (CAN, EtherCAT) implements this.
pub trait RobotBus: Send {
    /// Pings and reads every device (`tripod check`); a device that does not answer is an
    /// error entry, not a failure of the whole call.
    fn scan(&mut self) -> Vec<std::result::Result<DeviceInfo, (String, Error)>>;
    /// Verify: every device answers, and the servos are configured as the description and
    /// `cfg` say (operating mode, limits, return delay, watchdog), writing what differs while
    /// torque is off. Errors name the device.
    fn configure(&mut self, cfg: &EnvConfig) -> Result<()>;
    /// One cycle's readings (one sync read of the servos, one read of the hub).
    fn read(&mut self) -> BusReadings;
    /// Joint targets, rad, to every servo (one sync write).
    fn write_targets(&mut self, targets_rad: &[f64; NUM_JOINTS]) -> Result<()>;
    /// Torque on or off on every servo.
    fn set_torque(&mut self, on: bool) -> Result<()>;
    /// Reads a servo's hardware error status (after an Alert).
    fn hardware_error(&mut self, joint: usize) -> Result<u8>;
    /// Reads back every servo's torque enable (`None`: no reply).
    fn torque_enabled(&mut self) -> [Option<bool>; NUM_JOINTS];
}

/// How many times a single-device instruction is sent while it gets no reply.
pub const SINGLE_ATTEMPTS: usize = 3;

/// Counters of what the bus met.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Transactions sent.
    pub transactions: u64,
    /// Replies not received before their deadline.
    pub timeouts: u64,
    /// Packets with a bad CRC.
    pub crc_errors: u64,
    /// Bytes skipped as noise.
    pub garbage_bytes: u64,
    /// Replies of the wrong shape for the instruction sent: late ones to an earlier one.
    pub stale_replies: u64,
}

/// Protocol 2.0 over a [`Transport`], with the robot description's IDs and units.
pub struct Protocol2Bus<T: Transport> {
    port: T,
    decoder: Decoder,
    desc: RobotDescription,
    stats: BusStats,
    buf: Vec<u8>,
    /// The return delay the servos may have, s: the factory one until Verify has written
    /// the description's to every servo (`check` and `calibrate` run before it).
    return_delay_secs: f64,
}

/// The X series' factory return delay (250 units of 2 us), s.
pub const FACTORY_RETURN_DELAY_SECS: f64 = 250.0 * table::RETURN_DELAY_SECS_PER_UNIT;

impl Protocol2Bus<serial2::SerialPort> {
    /// Opens `path` at the description's baud rate (8N1, raw).
    pub fn open(path: impl AsRef<Path>, desc: &RobotDescription) -> Result<Self> {
        let path = path.as_ref();
        let port =
            serial2::SerialPort::open(path, desc.bus.baud_rate).map_err(|source| Error::Port {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Self::new(port, desc.clone()))
    }
}

impl<T: Transport> Protocol2Bus<T> {
    /// The bus over `port`.
    pub fn new(port: T, desc: RobotDescription) -> Self {
        Self {
            port,
            decoder: Decoder::new(),
            desc,
            stats: BusStats::default(),
            buf: vec![0; 4096],
            return_delay_secs: FACTORY_RETURN_DELAY_SECS,
        }
    }

    /// The description.
    pub fn description(&self) -> &RobotDescription {
        &self.desc
    }

    /// Counters.
    pub fn stats(&self) -> BusStats {
        self.stats
    }

    /// Sends `packet` and collects the status replies of `expect` (IDs), matched by ID and
    /// shape (`data_len` data bytes, or an error status), until all have answered or the
    /// deadline passes: the wire time of the request and of the replies plus the reply
    /// timeout. A reply of another shape is a late one to an earlier instruction, skipped.
    /// Entry `k` is `expect[k]`'s reply, `None` if it did not come.
    pub fn transact(
        &mut self,
        packet: &Packet,
        expect: &[u8],
        data_len: usize,
    ) -> Result<Vec<Option<Packet>>> {
        let reply_bytes = protocol::OVERHEAD_BYTES + 1 + data_len;
        let wire = packet.encode();
        self.port.discard_input()?;
        self.decoder.clear();
        self.port.send(&wire)?;
        self.stats.transactions += 1;
        let mut replies: Vec<Option<Packet>> = vec![None; expect.len()];
        if expect.is_empty() {
            return Ok(replies);
        }
        let baud = self.desc.bus.baud_rate;
        let delay = self.return_delay_secs;
        let secs = protocol::wire_time_secs(wire.len() + expect.len() * reply_bytes, baud)
            + expect.len() as f64 * delay
            + self.desc.bus.reply_timeout_ms * 1e-3;
        let deadline = Instant::now() + Duration::from_secs_f64(secs);
        let mut left = expect.len();
        while left > 0 {
            let n = self.port.receive(&mut self.buf, deadline)?;
            if n == 0 {
                if Instant::now() >= deadline {
                    break;
                }
                continue;
            }
            self.decoder.push(&self.buf[..n]);
            while let Some(r) = self.decoder.next() {
                match r {
                    Ok(p) if p.instruction == instruction::STATUS => {
                        let shaped = p.data().len() == data_len
                            || p.error() & status_error::NUMBER_MASK != 0;
                        if !shaped {
                            self.stats.stale_replies += 1;
                            continue;
                        }
                        if let Some(k) = expect.iter().position(|&id| id == p.id) {
                            if replies[k].is_none() {
                                left -= 1;
                            }
                            replies[k] = Some(p);
                        }
                    }
                    Ok(_) => {} // an instruction (an echoing adapter): not a reply
                    Err(DecodeError::Crc { .. }) => self.stats.crc_errors += 1,
                    Err(DecodeError::Garbage { skipped }) => {
                        self.stats.garbage_bytes += skipped as u64
                    }
                    Err(DecodeError::BadLength { .. }) => self.stats.garbage_bytes += 1,
                }
            }
        }
        self.stats.timeouts += left as u64;
        Ok(replies)
    }

    fn timeout(&self, id: u8) -> Error {
        Error::Timeout {
            id,
            timeout_ms: self.desc.bus.reply_timeout_ms,
        }
    }

    /// Device `id`'s reply, if it came, as a status without error carrying `data_len`
    /// bytes.
    fn checked(&self, id: u8, reply: Option<Packet>, data_len: usize) -> Result<Packet> {
        let reply = reply.ok_or_else(|| self.timeout(id))?;
        let error = reply.error();
        if error & status_error::NUMBER_MASK != 0 {
            return Err(Error::Status { id, error });
        }
        if reply.data().len() != data_len {
            return Err(Error::BadReply {
                id,
                reason: format!("{} data bytes, {data_len} expected", reply.data().len()),
            });
        }
        Ok(reply)
    }

    /// One instruction to one device and its reply. Sent up to [`SINGLE_ATTEMPTS`] times
    /// while no reply comes: these are bring-up and configuration transactions (check,
    /// Verify), where a host or adapter hiccup must not fail the start. The cycle's sync
    /// read is sent once; the safety monitor counts its misses.
    fn single(&mut self, packet: &Packet, data_len: usize) -> Result<Packet> {
        self.single_tries(packet, data_len, SINGLE_ATTEMPTS)
    }

    fn single_tries(&mut self, packet: &Packet, data_len: usize, tries: usize) -> Result<Packet> {
        let id = packet.id;
        let mut reply = None;
        for _ in 0..tries {
            reply = self.transact(packet, &[id], data_len)?.pop().flatten();
            if reply.is_some() {
                break;
            }
        }
        self.checked(id, reply, data_len)
    }

    /// Ping: (model number, firmware version).
    pub fn ping(&mut self, id: u8) -> Result<(u16, u8)> {
        let r = self.single(&Packet::ping(id), 3)?;
        let d = r.data();
        Ok((u16::from_le_bytes([d[0], d[1]]), d[2]))
    }

    /// Reads `item` of device `id` (raw bytes).
    pub fn read_item(&mut self, id: u8, item: Item) -> Result<Vec<u8>> {
        let r = self.single(
            &Packet::read(id, item.address, item.size),
            item.size as usize,
        )?;
        Ok(r.data().to_vec())
    }

    /// Reads `item` as an integer (signed when `signed`).
    pub fn read_value(&mut self, id: u8, item: Item, signed: bool) -> Result<i64> {
        let d = self.read_item(id, item)?;
        Ok(table::read_le(&d, 0, item.size as usize, signed))
    }

    /// Writes `value` to `item` of device `id`.
    pub fn write_value(&mut self, id: u8, item: Item, value: i64) -> Result<()> {
        let bytes = value.to_le_bytes();
        self.single(
            &Packet::write(id, item.address, &bytes[..item.size as usize]),
            0,
        )?;
        Ok(())
    }

    /// Reboots device `id` (clears its hardware-error latch; torque comes back off).
    pub fn reboot(&mut self, id: u8) -> Result<()> {
        self.single(&Packet::reboot(id), 0).map(|_| ())
    }

    /// Sync Read of `item` from `ids`: each entry the device's data, or why not.
    pub fn sync_read(&mut self, ids: &[u8], item: Item) -> Result<Vec<Result<Packet>>> {
        let packet = Packet::sync_read(item.address, item.size, ids);
        let replies = self.transact(&packet, ids, item.size as usize)?;
        Ok(ids
            .iter()
            .zip(replies)
            .map(|(&id, r)| self.checked(id, r, item.size as usize))
            .collect())
    }

    /// Sync Write of `item`: `(id, value)` each.
    pub fn sync_write(&mut self, item: Item, values: &[(u8, i64)]) -> Result<()> {
        let bytes: Vec<(u8, [u8; 8])> = values
            .iter()
            .map(|&(id, v)| (id, v.to_le_bytes()))
            .collect();
        let writes: Vec<(u8, &[u8])> = bytes
            .iter()
            .map(|(id, b)| (*id, &b[..item.size as usize]))
            .collect();
        self.transact(&Packet::sync_write(item.address, &writes)?, &[], 0)?;
        Ok(())
    }

    fn servo_block(&self, j: usize, d: &[u8]) -> ServoReading {
        // One read of 126..147: current (126), velocity (128), position (132), then after
        // the trajectory items, voltage (144) and temperature (146).
        let dir = self.desc.joints_in_order()[j].direction as f64;
        ServoReading {
            current_a: dir * table::read_le(d, 0, 2, true) as f64 * table::CURRENT_A_PER_UNIT,
            velocity_rad_per_s: self
                .desc
                .joint_vel_rad_per_s(j, table::read_le(d, 2, 4, true) as i32),
            position_rad: self.desc.joint_rad(j, table::read_le(d, 6, 4, true) as i32),
            voltage_v: table::read_le(d, 18, 2, false) as f64 * 0.1,
            temperature_c: d[20] as f64,
            alert: false,
        }
    }
}

/// The servo items read every cycle: 126..147 (current, velocity, position, voltage,
/// temperature), one block.
pub const CYCLE_BLOCK: Item = Item {
    address: servo::PRESENT_CURRENT.address,
    size: servo::PRESENT_TEMPERATURE.address + 1 - servo::PRESENT_CURRENT.address,
};

fn hub_block(d: &[u8], alert: bool) -> HubReading {
    let v3 = |off: usize, scale: f64| {
        [0, 1, 2].map(|k| table::read_le(d, off + 2 * k, 2, true) as f64 * scale)
    };
    let base = hub::SENSOR_BLOCK.address as usize;
    let at = |item: Item| item.address as usize - base;
    let bits = d[at(hub::FOOT_CONTACT)];
    HubReading {
        sample_counter: table::read_le(d, 0, 2, false) as u16,
        gravity_in_base: v3(at(hub::GRAVITY), table::GRAVITY_PER_UNIT),
        angvel_in_base_rad_per_s: v3(at(hub::ANGULAR_VELOCITY), table::ANGVEL_RAD_PER_S_PER_UNIT),
        leg_load_n: v3(at(hub::LEG_LOAD), table::FORCE_N_PER_UNIT),
        foot_normal_force_n: v3(at(hub::FOOT_FORCE), table::FORCE_N_PER_UNIT),
        foot_contact: [0, 1, 2].map(|k| bits & (1 << k) != 0),
        alert,
    }
}

impl<T: Transport> RobotBus for Protocol2Bus<T> {
    fn scan(&mut self) -> Vec<std::result::Result<DeviceInfo, (String, Error)>> {
        let mut out = Vec::new();
        let names = tripod_env::JOINT_NAMES;
        for (j, id) in self.desc.servo_ids().into_iter().enumerate() {
            let role = names[j].to_string();
            let info = (|| -> Result<DeviceInfo> {
                let (model, firmware) = self.ping(id)?;
                let mode = self.read_value(id, servo::OPERATING_MODE, false)? as u8;
                let max = self.read_value(id, servo::MAX_POSITION_LIMIT, true)? as i32;
                let min = self.read_value(id, servo::MIN_POSITION_LIMIT, true)? as i32;
                let (a, b) = (self.desc.joint_rad(j, min), self.desc.joint_rad(j, max));
                let temp = self.read_value(id, servo::PRESENT_TEMPERATURE, false)? as f64;
                let pos = self.read_value(id, servo::PRESENT_POSITION, true)? as i32;
                let torque = self.read_value(id, servo::TORQUE_ENABLE, false)? != 0;
                let hw = self.read_value(id, servo::HARDWARE_ERROR_STATUS, false)? as u8;
                Ok(DeviceInfo {
                    id,
                    role: role.clone(),
                    model,
                    firmware,
                    operating_mode: Some(mode),
                    limits_rad: Some((a.min(b), a.max(b))),
                    temperature_c: Some(temp),
                    position_rad: Some(self.desc.joint_rad(j, pos)),
                    torque_enabled: Some(torque),
                    hardware_error: hw,
                })
            })();
            out.push(info.map_err(|e| (role, e)));
        }
        let id = self.desc.hub.id;
        let info = (|| -> Result<DeviceInfo> {
            let (model, firmware) = self.ping(id)?;
            let hw = self.read_value(id, hub::HARDWARE_ERROR_STATUS, false)? as u8;
            Ok(DeviceInfo {
                id,
                role: "hub".into(),
                model,
                firmware,
                operating_mode: None,
                limits_rad: None,
                temperature_c: None,
                position_rad: None,
                torque_enabled: None,
                hardware_error: hw,
            })
        })();
        out.push(info.map_err(|e| ("hub".to_string(), e)));
        out
    }

    fn configure(&mut self, cfg: &EnvConfig) -> Result<()> {
        let (model, _) = self.ping(self.desc.hub.id)?;
        if model != table::HUB_MODEL_NUMBER {
            return Err(Error::BadReply {
                id: self.desc.hub.id,
                reason: format!(
                    "model {model} is not the sensor hub ({})",
                    table::HUB_MODEL_NUMBER
                ),
            });
        }
        let bus = self.desc.bus.clone();
        for (j, id) in self.desc.servo_ids().into_iter().enumerate() {
            self.ping(id)?;
            // EEPROM items are written with torque off; a servo found with torque on is
            // switched off first (the runtime is Disarmed here).
            self.write_value(id, servo::TORQUE_ENABLE, 0)?;
            let (min, max) = self.desc.tick_limits(j, cfg);
            let wanted = [
                (servo::OPERATING_MODE, table::OPERATING_MODE_POSITION as i64),
                (servo::RETURN_DELAY, (bus.return_delay_us / 2) as i64),
                (servo::MIN_POSITION_LIMIT, min as i64),
                (servo::MAX_POSITION_LIMIT, max as i64),
            ];
            for (item, value) in wanted {
                let signed = item.size == 4;
                if self.read_value(id, item, signed)? != value {
                    self.write_value(id, item, value)?;
                    let back = self.read_value(id, item, signed)?;
                    if back != value {
                        return Err(Error::BadReply {
                            id,
                            reason: format!(
                                "item {} reads {back} after writing {value}",
                                item.address
                            ),
                        });
                    }
                }
            }
            // The watchdog is RAM: written every start (0 first clears a fired one).
            self.write_value(id, servo::BUS_WATCHDOG, 0)?;
            let units = (bus.watchdog_ms / 20) as i64;
            self.write_value(id, servo::BUS_WATCHDOG, units)?;
            let hw = self.read_value(id, servo::HARDWARE_ERROR_STATUS, false)?;
            if hw != 0 {
                return Err(Error::Status {
                    id,
                    error: status_error::ALERT,
                });
            }
        }
        self.return_delay_secs = bus.return_delay_us as f64 * 1e-6;
        Ok(())
    }

    fn read(&mut self) -> BusReadings {
        let mut out = BusReadings::default();
        let ids = self.desc.servo_ids();
        match self.sync_read(&ids, CYCLE_BLOCK) {
            Ok(replies) => {
                for (j, r) in replies.into_iter().enumerate() {
                    match r {
                        Ok(p) => {
                            let mut s = self.servo_block(j, p.data());
                            s.alert = p.error() & status_error::ALERT != 0;
                            out.servos[j] = Some(s);
                        }
                        Err(e) => out.errors.push(e.to_string()),
                    }
                }
            }
            Err(e) => out.errors.push(e.to_string()),
        }
        let id = self.desc.hub.id;
        let item = hub::SENSOR_BLOCK;
        // Once: a cycle has no time for a second try.
        match self.single_tries(
            &Packet::read(id, item.address, item.size),
            item.size as usize,
            1,
        ) {
            Ok(p) => out.hub = Some(hub_block(p.data(), p.error() & status_error::ALERT != 0)),
            Err(e) => out.errors.push(e.to_string()),
        }
        out
    }

    fn write_targets(&mut self, targets_rad: &[f64; NUM_JOINTS]) -> Result<()> {
        let ids = self.desc.servo_ids();
        let values: Vec<(u8, i64)> = (0..NUM_JOINTS)
            .map(|j| (ids[j], self.desc.ticks(j, targets_rad[j]) as i64))
            .collect();
        self.sync_write(servo::GOAL_POSITION, &values)
    }

    fn set_torque(&mut self, on: bool) -> Result<()> {
        let values: Vec<(u8, i64)> = self
            .desc
            .servo_ids()
            .iter()
            .map(|&id| (id, on as i64))
            .collect();
        self.sync_write(servo::TORQUE_ENABLE, &values)
    }

    fn hardware_error(&mut self, joint: usize) -> Result<u8> {
        let id = self.desc.servo_ids()[joint];
        Ok(self.read_value(id, servo::HARDWARE_ERROR_STATUS, false)? as u8)
    }

    fn torque_enabled(&mut self) -> [Option<bool>; NUM_JOINTS] {
        let mut out = [None; NUM_JOINTS];
        let ids = self.desc.servo_ids();
        if let Ok(replies) = self.sync_read(&ids, servo::TORQUE_ENABLE) {
            for (j, r) in replies.into_iter().enumerate() {
                out[j] = r.ok().map(|p| p.data()[0] != 0);
            }
        }
        out
    }
}
