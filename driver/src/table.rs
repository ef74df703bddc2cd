//! Control tables: the X-series servo's (the items the driver uses, XM540-W270 e-Manual) and
//! the sensor hub's (this project's; `docs/hardware.md` is its specification), with their
//! units and scaling.

use std::f64::consts::TAU;

/// An item of a control table: its address and size in bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    /// Address.
    pub address: u16,
    /// Size, bytes (1, 2 or 4; little-endian).
    pub size: u16,
}

const fn item(address: u16, size: u16) -> Item {
    Item { address, size }
}

/// X-series servo items (EEPROM below 64: writable only with torque off).
pub mod servo {
    use super::{item, Item};

    /// Model number (read-only).
    pub const MODEL_NUMBER: Item = item(0, 2);
    /// Firmware version (read-only).
    pub const FIRMWARE_VERSION: Item = item(6, 1);
    /// ID.
    pub const ID: Item = item(7, 1);
    /// Baud rate code ([`super::baud_code`]).
    pub const BAUD_RATE: Item = item(8, 1);
    /// Return delay time, 2 us per unit.
    pub const RETURN_DELAY: Item = item(9, 1);
    /// Operating mode ([`super::OPERATING_MODE_POSITION`]).
    pub const OPERATING_MODE: Item = item(11, 1);
    /// Temperature limit, deg C.
    pub const TEMPERATURE_LIMIT: Item = item(31, 1);
    /// Current limit, [`super::CURRENT_A_PER_UNIT`].
    pub const CURRENT_LIMIT: Item = item(38, 2);
    /// Velocity limit, [`super::VELOCITY_RPM_PER_UNIT`].
    pub const VELOCITY_LIMIT: Item = item(44, 4);
    /// Max position limit, ticks.
    pub const MAX_POSITION_LIMIT: Item = item(48, 4);
    /// Min position limit, ticks.
    pub const MIN_POSITION_LIMIT: Item = item(52, 4);
    /// Which hardware errors cut the torque (bit mask as Hardware Error Status).
    pub const SHUTDOWN: Item = item(63, 1);
    /// First RAM address: below it, EEPROM (locked while torque is on).
    pub const EEPROM_END: u16 = 64;
    /// Torque enable (0 off, 1 on).
    pub const TORQUE_ENABLE: Item = item(64, 1);
    /// Hardware error status ([`super::hardware_error`]); latched until Reboot.
    pub const HARDWARE_ERROR_STATUS: Item = item(70, 1);
    /// Bus watchdog, 20 ms per unit; 0 off; reads -1 (0xFF) once it has fired.
    pub const BUS_WATCHDOG: Item = item(98, 1);
    /// Goal position, ticks.
    pub const GOAL_POSITION: Item = item(116, 4);
    /// Present current (signed), [`super::CURRENT_A_PER_UNIT`].
    pub const PRESENT_CURRENT: Item = item(126, 2);
    /// Present velocity (signed), [`super::VELOCITY_RPM_PER_UNIT`].
    pub const PRESENT_VELOCITY: Item = item(128, 4);
    /// Present position (signed), ticks.
    pub const PRESENT_POSITION: Item = item(132, 4);
    /// Present input voltage, 0.1 V.
    pub const PRESENT_INPUT_VOLTAGE: Item = item(144, 2);
    /// Present temperature, deg C.
    pub const PRESENT_TEMPERATURE: Item = item(146, 1);
    /// The block the runtime reads every cycle: current, velocity, position (126..136).
    pub const STATE_BLOCK: Item = item(126, 10);
    /// The block `check` and the safety checks read: voltage and temperature (144..147).
    pub const HEALTH_BLOCK: Item = item(144, 3);
    /// Size of the emulated table, bytes.
    pub const TABLE_SIZE: usize = 147;
}

/// The sensor hub's items: IMU, the three weight cells between platform and hips, the three
/// foot contacts. `docs/hardware.md` specifies them for the robot's electronics.
pub mod hub {
    use super::{item, Item};

    /// Model number (read-only): [`super::HUB_MODEL_NUMBER`].
    pub const MODEL_NUMBER: Item = item(0, 2);
    /// Firmware version (read-only).
    pub const FIRMWARE_VERSION: Item = item(6, 1);
    /// ID.
    pub const ID: Item = item(7, 1);
    /// Return delay time, 2 us per unit.
    pub const RETURN_DELAY: Item = item(9, 1);
    /// Hardware error status ([`super::hub_error`]).
    pub const HARDWARE_ERROR_STATUS: Item = item(70, 1);
    /// Sample counter: +1 per fused IMU sample (wraps), u16.
    pub const SAMPLE_COUNTER: Item = item(128, 2);
    /// Gravity direction in the platform frame, x y z, i16, [`super::GRAVITY_PER_UNIT`].
    pub const GRAVITY: Item = item(130, 6);
    /// Angular velocity in the platform frame, x y z, i16, [`super::ANGVEL_RAD_PER_S_PER_UNIT`].
    pub const ANGULAR_VELOCITY: Item = item(136, 6);
    /// Weight cells, legs 1 2 3, i16, [`super::FORCE_N_PER_UNIT`].
    pub const LEG_LOAD: Item = item(142, 6);
    /// Foot normal forces, legs 1 2 3, i16, [`super::FORCE_N_PER_UNIT`].
    pub const FOOT_FORCE: Item = item(148, 6);
    /// Foot contact bits: bit k is leg k+1.
    pub const FOOT_CONTACT: Item = item(154, 1);
    /// The block the runtime reads every cycle (128..155).
    pub const SENSOR_BLOCK: Item = item(128, 27);
    /// Size of the emulated table, bytes.
    pub const TABLE_SIZE: usize = 155;
}

/// Hardware Error Status bits of an X-series servo.
pub mod hardware_error {
    /// Input voltage out of range.
    pub const VOLTAGE: u8 = 1 << 0;
    /// Overheating.
    pub const OVERHEATING: u8 = 1 << 2;
    /// Encoder fault.
    pub const ENCODER: u8 = 1 << 3;
    /// Electrical shock.
    pub const ELECTRICAL_SHOCK: u8 = 1 << 4;
    /// Overload.
    pub const OVERLOAD: u8 = 1 << 5;
}

/// Hardware Error Status bits of the sensor hub.
pub mod hub_error {
    /// The IMU stopped answering the hub.
    pub const IMU: u8 = 1 << 0;
    /// A weight cell's amplifier stopped answering.
    pub const LOAD_CELL: u8 = 1 << 1;
}

/// Model number of the XM540-W270.
pub const XM540_W270_MODEL_NUMBER: u16 = 1120;
/// Model number of the sensor hub (`tripod-hub`, this project's).
pub const HUB_MODEL_NUMBER: u16 = 0x7470;
/// Operating mode: position control.
pub const OPERATING_MODE_POSITION: u8 = 3;
/// Position ticks per turn.
pub const TICKS_PER_TURN: f64 = 4096.0;
/// The tick at the middle of the range.
pub const CENTER_TICK: i32 = 2048;
/// rad per position tick.
pub const RAD_PER_TICK: f64 = TAU / TICKS_PER_TURN;
/// Velocity unit, rpm.
pub const VELOCITY_RPM_PER_UNIT: f64 = 0.229;
/// Velocity unit, rad/s.
pub const VELOCITY_RAD_PER_S_PER_UNIT: f64 = VELOCITY_RPM_PER_UNIT * TAU / 60.0;
/// Current unit, A.
pub const CURRENT_A_PER_UNIT: f64 = 2.69e-3;
/// Bus watchdog unit, s.
pub const WATCHDOG_SECS_PER_UNIT: f64 = 0.02;
/// Return delay unit, s.
pub const RETURN_DELAY_SECS_PER_UNIT: f64 = 2e-6;
/// Hub gravity unit (a unit vector's component).
pub const GRAVITY_PER_UNIT: f64 = 1.0 / 16384.0;
/// Hub angular velocity unit, rad/s.
pub const ANGVEL_RAD_PER_S_PER_UNIT: f64 = 1e-3;
/// Hub force unit, N.
pub const FORCE_N_PER_UNIT: f64 = 0.01;

/// The baud-rate code of item 8 for `baud`, or `None` if X-series servos do not support it.
pub fn baud_code(baud: u32) -> Option<u8> {
    Some(match baud {
        9_600 => 0,
        57_600 => 1,
        115_200 => 2,
        1_000_000 => 3,
        2_000_000 => 4,
        3_000_000 => 5,
        4_000_000 => 6,
        4_500_000 => 7,
        _ => return None,
    })
}

/// An i16 scaled to SI, saturating (the hub's registers).
pub fn i16_units(value: f64, per_unit: f64) -> i16 {
    (value / per_unit)
        .round()
        .clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// Little-endian read of `size` bytes at `offset` of `bytes`, sign-extended when `signed`.
pub fn read_le(bytes: &[u8], offset: usize, size: usize, signed: bool) -> i64 {
    let mut v: u64 = 0;
    for k in 0..size {
        v |= (bytes[offset + k] as u64) << (8 * k);
    }
    if signed && size < 8 {
        let shift = 64 - 8 * size as u32;
        ((v << shift) as i64) >> shift
    } else {
        v as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_round_trip_and_saturate() {
        assert_eq!(read_le(&[0xFF, 0xFF], 0, 2, true), -1);
        assert_eq!(read_le(&[0xFF, 0xFF], 0, 2, false), 65535);
        assert_eq!(read_le(&(-5i32).to_le_bytes(), 0, 4, true), -5);
        assert_eq!(i16_units(1e9, 1.0), i16::MAX);
        assert_eq!(i16_units(-0.5, GRAVITY_PER_UNIT), -8192);
        assert!((VELOCITY_RAD_PER_S_PER_UNIT - 0.023_980).abs() < 1e-5);
        assert_eq!(servo::STATE_BLOCK.address + servo::STATE_BLOCK.size, 136);
        assert_eq!(
            hub::SENSOR_BLOCK.address + hub::SENSOR_BLOCK.size,
            hub::FOOT_CONTACT.address + 1
        );
    }
}
