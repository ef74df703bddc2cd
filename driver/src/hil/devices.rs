//! The emulated devices: an X-series servo and the sensor hub, each a control table that
//! answers Protocol 2.0 instructions as the real device does (access rules, the EEPROM lock
//! while torque is on, the hardware-error latch until Reboot, the bus watchdog, position
//! limits).

use crate::protocol::{instruction, status_error, Packet};
use crate::table::{self, hardware_error, hub, servo, Item};

/// What a device answers to one instruction addressed to it: a status packet, or nothing
/// (a broadcast write).
pub type Reply = Option<Packet>;

fn get(t: &[u8], item: Item) -> i64 {
    table::read_le(t, item.address as usize, item.size as usize, item.size == 4)
}

fn set(t: &mut [u8], item: Item, v: i64) {
    let b = v.to_le_bytes();
    t[item.address as usize..][..item.size as usize].copy_from_slice(&b[..item.size as usize]);
}

/// An emulated X-series servo (XM540-W270).
#[derive(Clone, Debug)]
pub struct ServoSim {
    table: Vec<u8>,
    /// Wall time of the last instruction addressed to it, s.
    last_contact_secs: f64,
    watchdog_fired: bool,
}

impl ServoSim {
    /// A servo with `id`, factory settings but for the baud rate, at `ticks`.
    pub fn new(id: u8, baud_code: u8, ticks: i32) -> Self {
        let mut t = vec![0u8; servo::TABLE_SIZE];
        set(
            &mut t,
            servo::MODEL_NUMBER,
            table::XM540_W270_MODEL_NUMBER as i64,
        );
        set(&mut t, servo::FIRMWARE_VERSION, 48);
        set(&mut t, servo::ID, id as i64);
        set(&mut t, servo::BAUD_RATE, baud_code as i64);
        set(&mut t, servo::RETURN_DELAY, 250);
        set(
            &mut t,
            servo::OPERATING_MODE,
            table::OPERATING_MODE_POSITION as i64,
        );
        set(&mut t, servo::TEMPERATURE_LIMIT, 80);
        set(&mut t, servo::CURRENT_LIMIT, 2047);
        set(&mut t, servo::VELOCITY_LIMIT, 167);
        set(&mut t, servo::MAX_POSITION_LIMIT, 4095);
        set(&mut t, servo::MIN_POSITION_LIMIT, 0);
        set(&mut t, servo::SHUTDOWN, 0x34);
        set(&mut t, servo::PRESENT_POSITION, ticks as i64);
        set(&mut t, servo::GOAL_POSITION, ticks as i64);
        set(&mut t, servo::PRESENT_INPUT_VOLTAGE, 120);
        set(&mut t, servo::PRESENT_TEMPERATURE, 30);
        Self {
            table: t,
            last_contact_secs: 0.0,
            watchdog_fired: false,
        }
    }

    /// Its ID.
    pub fn id(&self) -> u8 {
        self.table[servo::ID.address as usize]
    }

    /// Torque enabled.
    pub fn torque_enabled(&self) -> bool {
        get(&self.table, servo::TORQUE_ENABLE) != 0
    }

    /// The goal position, ticks (held at the present position once the watchdog fired).
    pub fn goal_ticks(&self) -> i32 {
        get(&self.table, servo::GOAL_POSITION) as i32
    }

    /// Return delay, s.
    pub fn return_delay_secs(&self) -> f64 {
        get(&self.table, servo::RETURN_DELAY) as f64 * table::RETURN_DELAY_SECS_PER_UNIT
    }

    /// Its hardware error status.
    pub fn hardware_error(&self) -> u8 {
        get(&self.table, servo::HARDWARE_ERROR_STATUS) as u8
    }

    /// Temperature, deg C.
    pub fn temperature_c(&self) -> f64 {
        get(&self.table, servo::PRESENT_TEMPERATURE) as f64
    }

    /// The error byte of its replies: the Alert bit while a hardware error is latched.
    fn status_bits(&self) -> u8 {
        if self.hardware_error() != 0 {
            status_error::ALERT
        } else {
            0
        }
    }

    /// Sets the present values the simulation measured.
    pub fn set_present(
        &mut self,
        ticks: i32,
        velocity_units: i32,
        current_units: i32,
        temp_c: f64,
    ) {
        let t = &mut self.table;
        set(t, servo::PRESENT_POSITION, ticks as i64);
        set(t, servo::PRESENT_VELOCITY, velocity_units as i64);
        set(
            t,
            servo::PRESENT_CURRENT,
            current_units.clamp(-32768, 32767) as i64,
        );
        set(
            t,
            servo::PRESENT_TEMPERATURE,
            temp_c.round().clamp(0.0, 255.0) as i64,
        );
        let limit = get(t, servo::TEMPERATURE_LIMIT) as f64;
        if temp_c > limit {
            self.latch(hardware_error::OVERHEATING);
        }
    }

    /// Latches a hardware error: torque off if the Shutdown item selects it.
    pub fn latch(&mut self, bits: u8) {
        let hw = self.hardware_error() | bits;
        set(&mut self.table, servo::HARDWARE_ERROR_STATUS, hw as i64);
        if get(&self.table, servo::SHUTDOWN) as u8 & bits != 0 {
            set(&mut self.table, servo::TORQUE_ENABLE, 0);
        }
    }

    /// Advances its clock: the bus watchdog fires when torque is on and no instruction came
    /// for its period. A fired watchdog holds the present position.
    pub fn tick(&mut self, now_secs: f64) {
        let units = get(&self.table, servo::BUS_WATCHDOG);
        if units > 0 && self.torque_enabled() && !self.watchdog_fired {
            let period = units as f64 * table::WATCHDOG_SECS_PER_UNIT;
            if now_secs - self.last_contact_secs > period {
                self.watchdog_fired = true;
                set(&mut self.table, servo::BUS_WATCHDOG, -1);
                let present = get(&self.table, servo::PRESENT_POSITION);
                set(&mut self.table, servo::GOAL_POSITION, present);
            }
        }
    }

    /// Whether the watchdog has fired (and holds the servo).
    pub fn watchdog_fired(&self) -> bool {
        self.watchdog_fired
    }

    /// Reads `len` bytes at `address` (a Read, or its share of a Sync Read).
    pub fn read(&mut self, address: u16, len: u16, now_secs: f64) -> Packet {
        self.last_contact_secs = now_secs;
        let (a, n) = (address as usize, len as usize);
        if a + n > self.table.len() || n == 0 {
            return Packet::status(
                self.id(),
                status_error::DATA_RANGE | self.status_bits(),
                &[],
            );
        }
        Packet::status(self.id(), self.status_bits(), &self.table[a..a + n])
    }

    /// Writes `data` at `address` (a Write, or its share of a Sync Write); the error number
    /// of the status, 0 when it took.
    pub fn write(&mut self, address: u16, data: &[u8], now_secs: f64) -> u8 {
        self.last_contact_secs = now_secs;
        let a = address as usize;
        if data.is_empty() || a + data.len() > self.table.len() {
            return status_error::DATA_RANGE;
        }
        let touches = |item: Item| {
            let (s, e) = (item.address as usize, (item.address + item.size) as usize);
            a < e && a + data.len() > s
        };
        // Read-only: model, firmware; the present values and the error status.
        if a < servo::ID.address as usize
            || touches(servo::HARDWARE_ERROR_STATUS)
            || a + data.len() > 120
        {
            return status_error::ACCESS;
        }
        if a < servo::EEPROM_END as usize && self.torque_enabled() {
            return status_error::ACCESS;
        }
        let mut next = self.table.clone();
        next[a..a + data.len()].copy_from_slice(data);
        if touches(servo::TORQUE_ENABLE)
            && get(&next, servo::TORQUE_ENABLE) != 0
            && self.hardware_error() != 0
        {
            // Torque stays off until a Reboot clears the latch.
            return status_error::RESULT_FAIL;
        }
        if touches(servo::BUS_WATCHDOG) {
            let v = get(&next, servo::BUS_WATCHDOG);
            if self.watchdog_fired && v != 0 {
                return status_error::DATA_RANGE;
            }
            if v == 0 {
                self.watchdog_fired = false;
            }
        }
        if touches(servo::GOAL_POSITION) {
            if self.watchdog_fired {
                return status_error::DATA_RANGE;
            }
            let goal = get(&next, servo::GOAL_POSITION);
            let (min, max) = (
                get(&next, servo::MIN_POSITION_LIMIT),
                get(&next, servo::MAX_POSITION_LIMIT),
            );
            if goal < min || goal > max {
                return status_error::DATA_LIMIT;
            }
        }
        self.table = next;
        0
    }

    /// Reboot: the latch and the watchdog clear, torque comes back off.
    pub fn reboot(&mut self) {
        set(&mut self.table, servo::HARDWARE_ERROR_STATUS, 0);
        set(&mut self.table, servo::TORQUE_ENABLE, 0);
        set(&mut self.table, servo::BUS_WATCHDOG, 0);
        self.watchdog_fired = false;
    }

    /// The reply to `p`, an instruction addressed to this servo alone.
    pub fn handle(&mut self, p: &Packet, now_secs: f64) -> Reply {
        let id = self.id();
        let bits = self.status_bits();
        Some(match p.instruction {
            instruction::PING => {
                self.last_contact_secs = now_secs;
                let d = &self.table;
                Packet::status(id, bits, &[d[0], d[1], d[6]])
            }
            instruction::READ if p.params.len() == 4 => {
                let address = u16::from_le_bytes([p.params[0], p.params[1]]);
                let len = u16::from_le_bytes([p.params[2], p.params[3]]);
                self.read(address, len, now_secs)
            }
            instruction::WRITE if p.params.len() > 2 => {
                let address = u16::from_le_bytes([p.params[0], p.params[1]]);
                let e = self.write(address, &p.params[2..], now_secs);
                Packet::status(id, e | self.status_bits(), &[])
            }
            instruction::REBOOT => {
                self.reboot();
                Packet::status(id, 0, &[])
            }
            instruction::READ | instruction::WRITE => {
                Packet::status(id, status_error::DATA_LENGTH | bits, &[])
            }
            _ => Packet::status(id, status_error::INSTRUCTION | bits, &[]),
        })
    }
}

/// The emulated sensor hub (`docs/hardware.md`).
#[derive(Clone, Debug)]
pub struct HubSim {
    table: Vec<u8>,
}

/// What the hub measures, SI (filled from the simulation's sensor readings).
#[derive(Clone, Copy, Debug, Default)]
pub struct HubSample {
    /// Gravity direction in the platform frame.
    pub gravity_in_base: [f64; 3],
    /// Angular velocity in the platform frame, rad/s.
    pub angvel_in_base_rad_per_s: [f64; 3],
    /// Weight cells, N.
    pub leg_load_n: [f64; 3],
    /// Foot normal forces, N.
    pub foot_normal_force_n: [f64; 3],
    /// Foot contacts.
    pub foot_contact: [bool; 3],
}

impl HubSim {
    /// A hub with `id`.
    pub fn new(id: u8) -> Self {
        let mut t = vec![0u8; hub::TABLE_SIZE];
        set(&mut t, hub::MODEL_NUMBER, table::HUB_MODEL_NUMBER as i64);
        set(&mut t, hub::FIRMWARE_VERSION, 1);
        set(&mut t, hub::ID, id as i64);
        Self { table: t }
    }

    /// Its ID.
    pub fn id(&self) -> u8 {
        self.table[hub::ID.address as usize]
    }

    /// Return delay, s.
    pub fn return_delay_secs(&self) -> f64 {
        get(&self.table, hub::RETURN_DELAY) as f64 * table::RETURN_DELAY_SECS_PER_UNIT
    }

    /// Stores a new sample.
    pub fn set_sample(&mut self, s: &HubSample) {
        let t = &mut self.table;
        let c = get(t, hub::SAMPLE_COUNTER).wrapping_add(1) & 0xFFFF;
        set(t, hub::SAMPLE_COUNTER, c);
        let put3 = |t: &mut Vec<u8>, item: Item, v: [f64; 3], per: f64| {
            for (k, x) in v.iter().enumerate() {
                let a = item.address as usize + 2 * k;
                t[a..a + 2].copy_from_slice(&table::i16_units(*x, per).to_le_bytes());
            }
        };
        put3(t, hub::GRAVITY, s.gravity_in_base, table::GRAVITY_PER_UNIT);
        put3(
            t,
            hub::ANGULAR_VELOCITY,
            s.angvel_in_base_rad_per_s,
            table::ANGVEL_RAD_PER_S_PER_UNIT,
        );
        put3(t, hub::LEG_LOAD, s.leg_load_n, table::FORCE_N_PER_UNIT);
        put3(
            t,
            hub::FOOT_FORCE,
            s.foot_normal_force_n,
            table::FORCE_N_PER_UNIT,
        );
        let bits = (0..3).fold(0u8, |b, k| b | ((s.foot_contact[k] as u8) << k));
        t[hub::FOOT_CONTACT.address as usize] = bits;
    }

    /// The reply to `p`, addressed to the hub.
    pub fn handle(&mut self, p: &Packet) -> Reply {
        let id = self.id();
        Some(match p.instruction {
            instruction::PING => {
                Packet::status(id, 0, &[self.table[0], self.table[1], self.table[6]])
            }
            instruction::READ if p.params.len() == 4 => {
                let a = u16::from_le_bytes([p.params[0], p.params[1]]) as usize;
                let n = u16::from_le_bytes([p.params[2], p.params[3]]) as usize;
                if n == 0 || a + n > self.table.len() {
                    Packet::status(id, status_error::DATA_RANGE, &[])
                } else {
                    Packet::status(id, 0, &self.table[a..a + n])
                }
            }
            instruction::WRITE if p.params.len() > 2 => {
                let a = u16::from_le_bytes([p.params[0], p.params[1]]) as usize;
                let d = &p.params[2..];
                // Only the return delay is writable.
                if a == hub::RETURN_DELAY.address as usize && d.len() == 1 {
                    self.table[a] = d[0];
                    Packet::status(id, 0, &[])
                } else {
                    Packet::status(id, status_error::ACCESS, &[])
                }
            }
            instruction::REBOOT => Packet::status(id, 0, &[]),
            _ => Packet::status(id, status_error::INSTRUCTION, &[]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eeprom_locks_with_torque_and_limits_hold() {
        let mut s = ServoSim::new(1, 3, 2048);
        assert_eq!(
            s.write(
                servo::MIN_POSITION_LIMIT.address,
                &1000i32.to_le_bytes(),
                0.0
            ),
            0
        );
        assert_eq!(s.write(servo::TORQUE_ENABLE.address, &[1], 0.0), 0);
        assert_eq!(
            s.write(
                servo::MAX_POSITION_LIMIT.address,
                &3000i32.to_le_bytes(),
                0.0
            ),
            status_error::ACCESS
        );
        assert_eq!(
            s.write(servo::GOAL_POSITION.address, &500i32.to_le_bytes(), 0.0),
            status_error::DATA_LIMIT
        );
        assert_eq!(
            s.write(servo::GOAL_POSITION.address, &1500i32.to_le_bytes(), 0.0),
            0
        );
        assert_eq!(s.goal_ticks(), 1500);
        assert_eq!(
            s.write(servo::PRESENT_POSITION.address, &[0; 4], 0.0),
            status_error::ACCESS
        );
    }

    #[test]
    fn hardware_error_latches_until_reboot() {
        let mut s = ServoSim::new(1, 3, 2048);
        s.write(servo::TORQUE_ENABLE.address, &[1], 0.0);
        s.set_present(2048, 0, 0, 85.0);
        assert!(!s.torque_enabled());
        assert_ne!(s.hardware_error() & hardware_error::OVERHEATING, 0);
        let r = s.read(132, 4, 0.0);
        assert_ne!(r.error() & status_error::ALERT, 0);
        assert_eq!(
            s.write(servo::TORQUE_ENABLE.address, &[1], 0.0),
            status_error::RESULT_FAIL
        );
        s.set_present(2048, 0, 0, 40.0);
        s.reboot();
        assert_eq!(s.write(servo::TORQUE_ENABLE.address, &[1], 0.0), 0);
    }

    #[test]
    fn watchdog_fires_and_refuses_goals_until_cleared() {
        let mut s = ServoSim::new(1, 3, 2048);
        s.write(servo::BUS_WATCHDOG.address, &[5], 0.0); // 100 ms
        s.write(servo::TORQUE_ENABLE.address, &[1], 0.0);
        s.tick(0.05);
        assert!(!s.watchdog_fired());
        s.tick(0.2);
        assert!(s.watchdog_fired());
        assert_eq!(
            s.write(servo::GOAL_POSITION.address, &2100i32.to_le_bytes(), 0.2),
            status_error::DATA_RANGE
        );
        assert_eq!(s.write(servo::BUS_WATCHDOG.address, &[0], 0.2), 0);
        assert_eq!(
            s.write(servo::GOAL_POSITION.address, &2100i32.to_le_bytes(), 0.2),
            0
        );
    }
}
