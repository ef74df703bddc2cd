//! The safety state machine's states, why a run stops, and the checks made every cycle.

use std::fmt;

use tripod_driver::bus::BusReadings;
use tripod_driver::robot::SafetyConfig;
use tripod_env::{JOINT_NAMES, NUM_JOINTS};

/// The runtime's states, in the order a run passes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    /// Nothing sent; torque off.
    Disarmed,
    /// Every device answers; modes, limits, return delay and watchdog are as configured.
    Verify,
    /// Torque on, holding the pose measured at the switch-on.
    Hold,
    /// Moving to the policy's nominal pose at a bounded joint speed.
    Ramp,
    /// The policy drives.
    Run,
    /// Stopped by a fault or an interrupt: torque off, latched until the runtime restarts.
    SafeStop,
    /// The requested duration ended: torque off.
    Stopped,
}

impl State {
    /// Its name, as logged.
    pub fn name(self) -> &'static str {
        match self {
            State::Disarmed => "Disarmed",
            State::Verify => "Verify",
            State::Hold => "Hold",
            State::Ramp => "Ramp",
            State::Run => "Run",
            State::SafeStop => "SafeStop",
            State::Stopped => "Stopped",
        }
    }
}

/// A device on the bus: joint `j`'s servo, or the sensor hub.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// The servo of joint `j`.
    Servo(usize),
    /// The sensor hub.
    Hub,
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Device::Servo(j) => write!(f, "servo {}", JOINT_NAMES[*j]),
            Device::Hub => write!(f, "sensor hub"),
        }
    }
}

/// Why a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum StopReason {
    /// The requested duration ran out.
    Completed,
    /// Ctrl-C or SIGTERM.
    Interrupted,
    /// Verify failed: a device is missing or could not be configured.
    Verify(String),
    /// The observation or the action had a NaN or an infinity.
    NonFinite(&'static str),
    /// A joint is further from its target than allowed, rad.
    TrackingError {
        /// The joint.
        joint: usize,
        /// |target - position|, rad.
        error_rad: f64,
    },
    /// A servo draws more current than allowed, A.
    Current {
        /// The joint.
        joint: usize,
        /// |current|, A.
        amps: f64,
    },
    /// A servo is hotter than allowed, deg C.
    Temperature {
        /// The joint.
        joint: usize,
        /// Its temperature, deg C.
        celsius: f64,
    },
    /// A device raised its Alert bit (a latched hardware error).
    HardwareError {
        /// The device.
        device: Device,
        /// Its Hardware Error Status (0 if it could not be read).
        status: u8,
    },
    /// A device missed its reply this many cycles in a row (lost communication).
    LostDevice {
        /// The device.
        device: Device,
        /// Consecutive cycles missed.
        cycles: u32,
    },
    /// Cycles ended past the next deadline by more than allowed, this many in a row.
    Overrun {
        /// How late the last one ended, ms.
        late_ms: f64,
    },
    /// The platform tilted beyond the limit (a fall), rad.
    Tilt {
        /// Tilt, rad.
        tilt_rad: f64,
    },
    /// The bus failed (the adapter is gone).
    Bus(String),
    /// The policy failed.
    Policy(String),
}

impl StopReason {
    /// Whether this is a fault (SafeStop), not an orderly end.
    pub fn is_fault(&self) -> bool {
        !matches!(self, StopReason::Completed)
    }

    /// The state a run ends in for this reason: SafeStop after a fault, Stopped otherwise.
    pub fn end_state(&self) -> State {
        if self.is_fault() {
            State::SafeStop
        } else {
            State::Stopped
        }
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::Completed => write!(f, "completed"),
            StopReason::Interrupted => write!(f, "interrupted (Ctrl-C or SIGTERM)"),
            StopReason::Verify(why) => write!(f, "verify failed: {why}"),
            StopReason::NonFinite(what) => write!(f, "non-finite {what}"),
            StopReason::TrackingError { joint, error_rad } => write!(
                f,
                "tracking error {error_rad:.3} rad at {}",
                JOINT_NAMES[*joint]
            ),
            StopReason::Current { joint, amps } => {
                write!(f, "current {amps:.2} A at {}", JOINT_NAMES[*joint])
            }
            StopReason::Temperature { joint, celsius } => {
                write!(f, "temperature {celsius:.0} C at {}", JOINT_NAMES[*joint])
            }
            StopReason::HardwareError { device, status } => {
                write!(f, "hardware error at {device} (status {status:#04x})")
            }
            StopReason::LostDevice { device, cycles } => {
                write!(f, "lost {device}: no reply for {cycles} cycles")
            }
            StopReason::Overrun { late_ms } => write!(f, "deadline overrun by {late_ms:.1} ms"),
            StopReason::Tilt { tilt_rad } => write!(f, "platform tilt {tilt_rad:.2} rad"),
            StopReason::Bus(why) => write!(f, "bus failure: {why}"),
            StopReason::Policy(why) => write!(f, "policy failure: {why}"),
        }
    }
}

/// The checks on one cycle's readings, with the counters they keep across cycles.
#[derive(Debug)]
pub struct Monitor {
    cfg: SafetyConfig,
    missed: [u32; NUM_JOINTS + 1],
    tracking: [u32; NUM_JOINTS],
    overruns: u32,
}

impl Monitor {
    /// A monitor with `cfg`'s thresholds.
    pub fn new(cfg: SafetyConfig) -> Self {
        Self {
            cfg,
            missed: [0; NUM_JOINTS + 1],
            tracking: [0; NUM_JOINTS],
            overruns: 0,
        }
    }

    /// Checks the readings; `targets_rad` are the targets in force (None before torque is
    /// on: no tracking check). Alerts are reported with status 0; the caller reads it.
    pub fn check(
        &mut self,
        readings: &BusReadings,
        targets_rad: Option<&[f64; NUM_JOINTS]>,
    ) -> Option<StopReason> {
        let c = &self.cfg;
        for j in 0..=NUM_JOINTS {
            let present = if j < NUM_JOINTS {
                readings.servos[j].is_some()
            } else {
                readings.hub.is_some()
            };
            self.missed[j] = if present { 0 } else { self.missed[j] + 1 };
            if self.missed[j] > c.max_missed_cycles {
                let device = if j < NUM_JOINTS {
                    Device::Servo(j)
                } else {
                    Device::Hub
                };
                return Some(StopReason::LostDevice {
                    device,
                    cycles: self.missed[j],
                });
            }
        }
        for (j, s) in readings.servos.iter().enumerate() {
            let Some(s) = s else { continue };
            if s.alert {
                return Some(StopReason::HardwareError {
                    device: Device::Servo(j),
                    status: 0,
                });
            }
            if !(s.position_rad.is_finite() && s.velocity_rad_per_s.is_finite()) {
                return Some(StopReason::NonFinite("joint reading"));
            }
            if s.temperature_c > c.max_temperature_c {
                return Some(StopReason::Temperature {
                    joint: j,
                    celsius: s.temperature_c,
                });
            }
            if s.current_a.abs() > c.max_current_a {
                return Some(StopReason::Current {
                    joint: j,
                    amps: s.current_a.abs(),
                });
            }
            if let Some(t) = targets_rad {
                let e = (t[j] - s.position_rad).abs();
                let over = &mut self.tracking[j];
                *over = if e > c.max_tracking_error_rad {
                    *over + 1
                } else {
                    0
                };
                if *over > c.max_tracking_error_cycles {
                    return Some(StopReason::TrackingError {
                        joint: j,
                        error_rad: e,
                    });
                }
            }
        }
        if let Some(h) = &readings.hub {
            if h.alert {
                return Some(StopReason::HardwareError {
                    device: Device::Hub,
                    status: 0,
                });
            }
            let g = h.gravity_in_base;
            if g.iter().any(|v| !v.is_finite()) {
                return Some(StopReason::NonFinite("IMU reading"));
            }
            let norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt().max(1e-9);
            let tilt = (-g[2] / norm).clamp(-1.0, 1.0).acos();
            if tilt > c.max_tilt_rad {
                return Some(StopReason::Tilt { tilt_rad: tilt });
            }
        }
        None
    }

    /// Counts a cycle that ended `late_secs` after the next deadline (<= 0: on time).
    pub fn timing(&mut self, late_secs: f64) -> Option<StopReason> {
        if late_secs * 1e3 > self.cfg.max_overrun_ms {
            self.overruns += 1;
            if self.overruns > self.cfg.max_overruns {
                return Some(StopReason::Overrun {
                    late_ms: late_secs * 1e3,
                });
            }
        } else {
            self.overruns = 0;
        }
        None
    }
}

/// Clamps `targets` into `limits` (per joint, rad) and limits their change from `previous`
/// to `max_step_rad`.
pub fn limit_targets(
    targets: &mut [f64; NUM_JOINTS],
    previous: &[f64; NUM_JOINTS],
    limits: &[[f64; 2]; NUM_JOINTS],
    max_step_rad: f64,
) {
    for j in 0..NUM_JOINTS {
        let t = targets[j].clamp(previous[j] - max_step_rad, previous[j] + max_step_rad);
        targets[j] = t.clamp(limits[j][0], limits[j][1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tripod_driver::bus::{HubReading, ServoReading};

    fn healthy() -> BusReadings {
        BusReadings {
            servos: [Some(ServoReading {
                temperature_c: 35.0,
                ..ServoReading::default()
            }); NUM_JOINTS],
            hub: Some(HubReading {
                gravity_in_base: [0.0, 0.0, -1.0],
                ..HubReading::default()
            }),
            errors: vec![],
        }
    }

    #[test]
    fn each_threshold_stops_and_a_single_miss_does_not() {
        let cfg = SafetyConfig::default();
        let mut m = Monitor::new(cfg.clone());
        assert_eq!(m.check(&healthy(), Some(&[0.0; 9])), None);
        let mut r = healthy();
        r.servos[4] = None;
        assert_eq!(m.check(&r, None), None, "one miss is tolerated");
        assert!(matches!(
            m.check(&r, None),
            Some(StopReason::LostDevice {
                device: Device::Servo(4),
                cycles: 2
            })
        ));
        type Break = Box<dyn Fn(&mut BusReadings)>;
        let cases: Vec<(Break, &str)> = vec![
            (
                Box::new(|r| r.servos[1].as_mut().unwrap().temperature_c = 75.0),
                "temperature",
            ),
            (
                Box::new(|r| r.servos[2].as_mut().unwrap().current_a = -6.0),
                "current",
            ),
            (
                Box::new(|r| r.servos[3].as_mut().unwrap().alert = true),
                "hardware error",
            ),
            (
                Box::new(|r| r.servos[0].as_mut().unwrap().position_rad = 0.9),
                "tracking",
            ),
            (
                Box::new(|r| r.servos[0].as_mut().unwrap().position_rad = f64::NAN),
                "non-finite",
            ),
            (
                Box::new(|r| r.hub.as_mut().unwrap().gravity_in_base = [0.0, -0.9, -0.3]),
                "tilt",
            ),
        ];
        for (break_it, what) in cases {
            let mut m = Monitor::new(cfg.clone());
            let mut r = healthy();
            break_it(&mut r);
            // A tracking error stops once it has lasted its cycles; the rest at once.
            let cycles = if what == "tracking" {
                cfg.max_tracking_error_cycles
            } else {
                0
            };
            for k in 0..cycles {
                assert_eq!(m.check(&r, Some(&[0.0; 9])), None, "{what}: cycle {k}");
            }
            let reason = m.check(&r, Some(&[0.0; 9])).expect(what);
            assert!(reason.to_string().contains(what), "{what}: {reason}");
        }
        let mut m = Monitor::new(cfg);
        assert_eq!(m.timing(0.05), None);
        assert!(matches!(m.timing(0.05), Some(StopReason::Overrun { .. })));
    }

    #[test]
    fn a_tracking_error_that_recovers_does_not_stop() {
        let cfg = SafetyConfig::default();
        let mut m = Monitor::new(cfg.clone());
        let mut lagging = healthy();
        lagging.servos[0].as_mut().unwrap().position_rad = 0.9;
        for _ in 0..3 {
            for _ in 0..cfg.max_tracking_error_cycles {
                assert_eq!(m.check(&lagging, Some(&[0.0; 9])), None);
            }
            assert_eq!(m.check(&healthy(), Some(&[0.0; 9])), None);
        }
    }

    #[test]
    fn targets_are_clamped_and_rate_limited() {
        let mut t = [1.0; NUM_JOINTS];
        t[1] = -3.0;
        limit_targets(&mut t, &[0.0; NUM_JOINTS], &[[-0.5, 0.5]; NUM_JOINTS], 0.1);
        assert_eq!(t[0], 0.1);
        assert_eq!(t[1], -0.1);
        let mut t = [1.0; NUM_JOINTS];
        limit_targets(&mut t, &[0.45; NUM_JOINTS], &[[-0.5, 0.5]; NUM_JOINTS], 0.1);
        assert_eq!(t[0], 0.5);
    }
}
