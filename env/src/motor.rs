//! DC motor + gearbox model of each joint actuator, and its driver loop.
//!
//! Per joint, at physics rate (the driver's loop runs as fast as the simulation):
//!
//! ```text
//! V      = clamp(command voltage, -supply, +supply)      (position mode: V = kp (q* - q) - kd q')
//! i      = clamp((V - k_e N q') / R, -i_max, +i_max)      (winding inductance neglected:
//!                                                          L/R ~ 0.1-1 ms < the 2 ms step)
//! tau    = eta N k_t i - b q' - tau_c sat(q' / w_c)        (output shaft torque; sat(x) =
//!                                                          clamp(x, -1, 1), regularised Coulomb)
//! ```
//!
//! The rotor's reflected inertia `N^2 J_rotor` is added to the child link's principal inertia
//! about the joint axis (the standard approximation of joint "armature" in maximal-coordinate
//! engines; exact when the parent link is at rest). In ideal torque mode the joint gets
//! exactly the commanded torque: no electrical limits, no friction.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::validate;

/// What the action drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ControlMode {
    /// Position targets around the nominal pose; the driver's PD loop produces a voltage, as a
    /// hobby or smart servo does (default).
    #[default]
    Position,
    /// The action is the motor voltage as a fraction of the supply voltage.
    Voltage,
    /// The action is the joint torque as a fraction of `torque_limit_nm`; an ideal actuator
    /// for analysis.
    Torque,
}

/// One joint actuator: DC motor, gearbox and driver. Every joint uses the same motor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorConfig {
    /// What the action commands (default: position).
    pub mode: ControlMode,
    /// Supply voltage, the largest |V| the driver can apply, V (default: 12).
    pub supply_voltage_v: f64,
    /// Driver current limit, A (default: 4.5).
    pub current_limit_a: f64,
    /// Motor torque constant k_t, motor side, N m / A (default: 0.011).
    pub torque_constant_nm_per_a: f64,
    /// Back-EMF constant k_e, motor side, V s / rad (default: 0.011, equal to k_t in SI).
    pub back_emf_v_s_per_rad: f64,
    /// Winding resistance R, ohm (default: 2.88).
    pub winding_resistance_ohm: f64,
    /// Gear ratio N, motor turns per output turn (default: 272.5).
    pub gear_ratio: f64,
    /// Gearbox efficiency eta in (0, 1] (default: 0.8).
    pub gear_efficiency: f64,
    /// Rotor inertia, motor side; reflected to the joint as N^2 J, kg m^2 (default: 1.5e-7).
    pub rotor_inertia_kg_m2: f64,
    /// Viscous friction at the output shaft, N m s / rad (default: 0.02).
    pub viscous_friction_nm_s_per_rad: f64,
    /// Coulomb friction at the output shaft, N m (default: 0.05).
    pub coulomb_friction_nm: f64,
    /// Velocity below which Coulomb friction acts as a viscous regularisation, rad/s
    /// (default: 0.02).
    pub coulomb_velocity_scale_rad_per_s: f64,
    /// Position-mode proportional gain, V / rad (default: 150).
    pub position_kp_v_per_rad: f64,
    /// Position-mode derivative gain, V s / rad (default: 1.0).
    pub position_kd_v_s_per_rad: f64,
    /// Position-mode target range: target = nominal + action * scale, rad (default: 0.6).
    pub position_action_scale_rad: f64,
    /// Position mode: how fast a joint's target may move, rad/s. Each control step's target
    /// stays within this rate times the control period of the last one, as the robot runtime
    /// holds its servos' goals, so a policy trains with the targets it will send (0: no
    /// limit) (default: 0).
    pub max_target_rate_rad_per_s: f64,
    /// Torque-mode scale: torque = action * limit, N m (default: 10).
    pub torque_limit_nm: f64,
    /// Actuation latency: commands take effect this many physics steps late (default: 0).
    pub latency_steps: usize,
}

impl Default for MotorConfig {
    /// The documented default servo class (the class of smart servos small legged robots use,
    /// e.g. 12 V units with a ~270:1 gearbox): stall torque eta N k_t V / R = 0.8 * 272.5 *
    /// 0.011 * 12 / 2.88 = 9.99 N m, no-load speed V / (k_e N) = 12 / (0.011 * 272.5) = 4.0
    /// rad/s, stall current 4.17 A under the 4.5 A limit.
    fn default() -> Self {
        Self {
            mode: ControlMode::Position,
            supply_voltage_v: 12.0,
            current_limit_a: 4.5,
            torque_constant_nm_per_a: 0.011,
            back_emf_v_s_per_rad: 0.011,
            winding_resistance_ohm: 2.88,
            gear_ratio: 272.5,
            gear_efficiency: 0.8,
            rotor_inertia_kg_m2: 1.5e-7,
            viscous_friction_nm_s_per_rad: 0.02,
            coulomb_friction_nm: 0.05,
            coulomb_velocity_scale_rad_per_s: 0.02,
            position_kp_v_per_rad: 150.0,
            position_kd_v_s_per_rad: 1.0,
            position_action_scale_rad: 0.6,
            max_target_rate_rad_per_s: 0.0,
            torque_limit_nm: 10.0,
            latency_steps: 0,
        }
    }
}

/// Named motor presets, selectable in TOML as `[motor] preset = "..."`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotorPreset {
    /// The default servo class of [`MotorConfig::default`].
    Servo,
    /// The prototype's DC motors, fitted to the thesis's table 3.10 ([`PrototypeMotorFit`]).
    ThesisPrototype,
}

impl MotorConfig {
    /// The preset's configuration.
    pub fn preset(preset: MotorPreset) -> Self {
        match preset {
            MotorPreset::Servo => Self::default(),
            MotorPreset::ThesisPrototype => Self::thesis_prototype(),
        }
    }

    /// The prototype's motors, fitted to table 3.10 (see [`PrototypeMotorFit`]). Too weak to
    /// hold the standing pose, as the thesis concludes (section 5.5).
    pub fn thesis_prototype() -> Self {
        let fit = PrototypeMotorFit::from_table_3_10();
        // Not measured, assumed: a 100:1 spur gearbox at 50% efficiency, which with the fitted
        // torque per amp puts the no-load speed at 12 V at about 7 rad/s.
        let gear_ratio = 100.0;
        let gear_efficiency = 0.5;
        let k = fit.output_torque_per_amp_nm / (gear_ratio * gear_efficiency);
        Self {
            supply_voltage_v: 12.0,
            current_limit_a: fit.current_limit_a,
            torque_constant_nm_per_a: k,
            back_emf_v_s_per_rad: k,
            winding_resistance_ohm: fit.resistance_ohm,
            gear_ratio,
            gear_efficiency,
            rotor_inertia_kg_m2: 1.0e-6,
            viscous_friction_nm_s_per_rad: 0.005,
            coulomb_friction_nm: 0.01,
            torque_limit_nm: fit.output_torque_per_amp_nm * fit.current_limit_a,
            ..Self::default()
        }
    }

    /// Stall torque at the output (zero speed, full supply voltage), N m.
    pub fn stall_torque_nm(&self) -> f64 {
        let i = (self.supply_voltage_v / self.winding_resistance_ohm).min(self.current_limit_a);
        self.gear_efficiency * self.gear_ratio * self.torque_constant_nm_per_a * i
    }

    /// No-load speed at full supply voltage (friction neglected), rad/s.
    pub fn no_load_speed_rad_per_s(&self) -> f64 {
        self.supply_voltage_v / (self.back_emf_v_s_per_rad * self.gear_ratio)
    }

    /// Reflected rotor inertia at the joint, N^2 J_rotor, kg m^2.
    pub fn reflected_inertia_kg_m2(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.rotor_inertia_kg_m2
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::positive(prefix, "supply_voltage_v", self.supply_voltage_v)?;
        validate::positive(prefix, "current_limit_a", self.current_limit_a)?;
        validate::positive(
            prefix,
            "torque_constant_nm_per_a",
            self.torque_constant_nm_per_a,
        )?;
        validate::positive(prefix, "back_emf_v_s_per_rad", self.back_emf_v_s_per_rad)?;
        validate::positive(
            prefix,
            "winding_resistance_ohm",
            self.winding_resistance_ohm,
        )?;
        validate::positive(prefix, "gear_ratio", self.gear_ratio)?;
        validate::in_range(prefix, "gear_efficiency", self.gear_efficiency, 1e-3, 1.0)?;
        validate::non_negative(prefix, "rotor_inertia_kg_m2", self.rotor_inertia_kg_m2)?;
        validate::non_negative(
            prefix,
            "viscous_friction_nm_s_per_rad",
            self.viscous_friction_nm_s_per_rad,
        )?;
        validate::non_negative(prefix, "coulomb_friction_nm", self.coulomb_friction_nm)?;
        validate::positive(
            prefix,
            "coulomb_velocity_scale_rad_per_s",
            self.coulomb_velocity_scale_rad_per_s,
        )?;
        validate::non_negative(prefix, "position_kp_v_per_rad", self.position_kp_v_per_rad)?;
        validate::non_negative(
            prefix,
            "position_kd_v_s_per_rad",
            self.position_kd_v_s_per_rad,
        )?;
        validate::positive(
            prefix,
            "position_action_scale_rad",
            self.position_action_scale_rad,
        )?;
        validate::non_negative(
            prefix,
            "max_target_rate_rad_per_s",
            self.max_target_rate_rad_per_s,
        )?;
        validate::positive(prefix, "torque_limit_nm", self.torque_limit_nm)?;
        if self.latency_steps > 1000 {
            return Err(crate::Error::invalid(
                validate::path(prefix, "latency_steps"),
                self.latency_steps,
                "must be <= 1000",
            ));
        }
        Ok(())
    }
}

/// What the driver is told to do during one physics step, per joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MotorCommand {
    /// Hold this joint angle, rad.
    Position(f64),
    /// Apply this voltage, V.
    Voltage(f64),
    /// Apply this torque, N m (ideal actuator).
    Torque(f64),
}

/// One actuator's output for one physics step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotorOutput {
    /// Torque on the child link about the joint axis (the parent gets the opposite), N m.
    pub torque_nm: f64,
    /// Winding current, A (0 in ideal torque mode).
    pub current_a: f64,
    /// Applied voltage, V (0 in ideal torque mode).
    pub voltage_v: f64,
}

impl MotorOutput {
    /// Electrical power drawn from the supply, V i, W (negative when regenerating).
    pub fn electrical_power_w(&self) -> f64 {
        self.voltage_v * self.current_a
    }
}

/// The motor's torque over one physics step, split for integration: an explicit part fixed
/// at the step's start, and a viscous part `-damping * q'` that the physics engine applies
/// implicitly (at the end-of-step velocity). Back-EMF, viscous and near-zero Coulomb friction
/// are stiff dampers (several N m s/rad on links whose own inertia about some axes is 1e-5
/// kg m^2); integrated explicitly they made the joint chain chatter at 8 solver iterations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotorDrive {
    /// Torque independent of the step's velocity change, N m.
    pub explicit_torque_nm: f64,
    /// Viscous coefficient applied implicitly, N m s / rad (>= 0).
    pub damping_nm_s_per_rad: f64,
    /// Applied voltage, V.
    pub voltage_v: f64,
    /// Winding current at the step's start, A.
    pub current_a: f64,
}

impl MotorDrive {
    /// Total output torque at joint velocity `qd`, N m.
    #[inline]
    pub fn torque_nm(&self, qd: f64) -> f64 {
        self.explicit_torque_nm - self.damping_nm_s_per_rad * qd
    }
}

/// A motor config with its strength scaled (domain randomisation), ready to evaluate.
#[derive(Clone, Debug)]
pub struct Motor {
    cfg: MotorConfig,
    strength_scale: f64,
}

impl Motor {
    /// The motor of `cfg`, its torque scaled by `strength_scale` (1 = nominal).
    pub fn new(cfg: &MotorConfig, strength_scale: f64) -> Self {
        Self {
            cfg: cfg.clone(),
            strength_scale,
        }
    }

    /// The config.
    pub fn config(&self) -> &MotorConfig {
        &self.cfg
    }

    /// The drive for `command` at joint angle `q` (rad) and velocity `qd` (rad/s).
    ///
    /// Below the current limit the torque is `G V / R - (G k_e N / R) q'` with
    /// `G = eta N k_t`; at the limit it is `+-G i_max` (the back-EMF no longer matters); the
    /// two agree where they meet. Coulomb friction is regularised: viscous with slope
    /// `tau_c / w_c` for `|q'| < w_c`, constant `tau_c` beyond (continuous at `w_c`).
    #[inline]
    pub fn drive(&self, command: MotorCommand, q: f64, qd: f64) -> MotorDrive {
        let c = &self.cfg;
        let voltage = match command {
            MotorCommand::Torque(t) => {
                return MotorDrive {
                    explicit_torque_nm: t * self.strength_scale,
                    ..MotorDrive::default()
                };
            }
            MotorCommand::Voltage(v) => v,
            MotorCommand::Position(target) => {
                c.position_kp_v_per_rad * (target - q) - c.position_kd_v_s_per_rad * qd
            }
        }
        .clamp(-c.supply_voltage_v, c.supply_voltage_v);
        let gain =
            c.gear_efficiency * c.gear_ratio * c.torque_constant_nm_per_a * self.strength_scale;
        let emf_per_rad_s = c.back_emf_v_s_per_rad * c.gear_ratio;
        let free_current = (voltage - emf_per_rad_s * qd) / c.winding_resistance_ohm;
        let mut drive = if free_current.abs() <= c.current_limit_a {
            MotorDrive {
                explicit_torque_nm: gain * voltage / c.winding_resistance_ohm,
                damping_nm_s_per_rad: gain * emf_per_rad_s / c.winding_resistance_ohm,
                voltage_v: voltage,
                current_a: free_current,
            }
        } else {
            let current = c.current_limit_a.copysign(free_current);
            MotorDrive {
                explicit_torque_nm: gain * current,
                damping_nm_s_per_rad: 0.0,
                voltage_v: voltage,
                current_a: current,
            }
        };
        drive.damping_nm_s_per_rad += c.viscous_friction_nm_s_per_rad;
        let w = c.coulomb_velocity_scale_rad_per_s;
        if qd.abs() < w {
            drive.damping_nm_s_per_rad += c.coulomb_friction_nm / w;
        } else {
            drive.explicit_torque_nm -= c.coulomb_friction_nm.copysign(qd);
        }
        drive
    }

    /// Output for `command` at joint angle `q` (rad) and velocity `qd` (rad/s), everything
    /// evaluated at `qd`.
    #[inline]
    pub fn output(&self, command: MotorCommand, q: f64, qd: f64) -> MotorOutput {
        let d = self.drive(command, q, qd);
        MotorOutput {
            torque_nm: d.torque_nm(qd),
            current_a: d.current_a,
            voltage_v: d.voltage_v,
        }
    }
}

/// Table 3.10 of the thesis: voltage (V), current of both runs (A), working torque T1 and
/// stall torque T2 (N m), measured on the prototype's DC motors.
pub const TABLE_3_10: [[f64; 5]; 12] = [
    [1.0, 0.089, 0.089, 0.0382590, 0.0426735],
    [2.0, 0.176, 0.176, 0.0927045, 0.1059480],
    [3.0, 0.260, 0.261, 0.1721655, 0.1800135],
    [4.0, 0.340, 0.342, 0.2604555, 0.2594745],
    [5.0, 0.425, 0.430, 0.3536505, 0.3683655],
    [6.0, 0.500, 0.503, 0.4468455, 0.4448835],
    [7.0, 0.531, 0.590, 0.4468455, 0.4389975],
    [8.0, 0.620, 0.655, 0.4811805, 0.4821615],
    [9.0, 0.710, 0.702, 0.4919715, 0.4919715],
    [10.0, 0.770, 0.785, 0.5008005, 0.4978575],
    [11.0, 0.830, 0.851, 0.5473980, 0.5670180],
    [12.0, 0.790, 1.200, 0.6734565, 0.5645655],
];

/// Least-squares fit of the stall model to table 3.10.
///
/// Model at stall (zero speed): `i = V / R` and `T = G min(V / R, i_max)` with
/// `G = eta N k_t` the output torque per amp. `R` comes from the currents of both runs
/// (least squares through the origin); `G` and the effective current limit `i_max` from the
/// stall torques T2 (for each `i_max` on a fine grid `G` has a closed form; the best pair is
/// kept). The measured current keeps rising above 6 V while the torque levels off near 0.5 N m,
/// so the plateau is modelled as an effective current limit: the torque, which is what
/// matters for what the robot can do, is fitted; the current above 6 V is not.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrototypeMotorFit {
    /// Winding resistance, ohm.
    pub resistance_ohm: f64,
    /// Output torque per winding amp, G = eta N k_t, N m / A.
    pub output_torque_per_amp_nm: f64,
    /// Effective current limit, A.
    pub current_limit_a: f64,
    /// Root-mean-square residual of the stall-torque fit, N m.
    pub torque_rms_residual_nm: f64,
    /// Root-mean-square residual of the current fit, A.
    pub current_rms_residual_a: f64,
}

impl PrototypeMotorFit {
    /// Runs the fit on [`TABLE_3_10`].
    pub fn from_table_3_10() -> Self {
        let (mut vi, mut vv) = (0.0, 0.0);
        for row in TABLE_3_10 {
            for i in [row[1], row[2]] {
                vi += row[0] * i;
                vv += row[0] * row[0];
            }
        }
        let conductance = vi / vv;
        let resistance_ohm = 1.0 / conductance;
        let n = 2.0 * TABLE_3_10.len() as f64;
        let current_rms_residual_a = (TABLE_3_10
            .iter()
            .flat_map(|r| [r[1], r[2]].map(|i| (i - r[0] * conductance).powi(2)))
            .sum::<f64>()
            / n)
            .sqrt();
        let mut best = (f64::INFINITY, 0.0, 0.0);
        let steps = 4000;
        for k in 0..=steps {
            let i_max = 0.05 + 1.15 * k as f64 / steps as f64;
            let x: Vec<f64> = TABLE_3_10
                .iter()
                .map(|r| (r[0] * conductance).min(i_max))
                .collect();
            let xt: f64 = x.iter().zip(TABLE_3_10.iter()).map(|(x, r)| x * r[4]).sum();
            let xx: f64 = x.iter().map(|x| x * x).sum();
            let g = xt / xx;
            let sse: f64 = x
                .iter()
                .zip(TABLE_3_10.iter())
                .map(|(x, r)| (g * x - r[4]).powi(2))
                .sum();
            if sse < best.0 {
                best = (sse, g, i_max);
            }
        }
        Self {
            resistance_ohm,
            output_torque_per_amp_nm: best.1,
            current_limit_a: best.2,
            torque_rms_residual_nm: (best.0 / TABLE_3_10.len() as f64).sqrt(),
            current_rms_residual_a,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_servo_matches_its_documented_class() {
        let m = MotorConfig::default();
        assert!(
            (m.stall_torque_nm() - 10.0).abs() < 0.1,
            "{}",
            m.stall_torque_nm()
        );
        let w = m.no_load_speed_rad_per_s();
        assert!((3.0..=5.0).contains(&w), "{w}");
        // At the no-load speed with full voltage the current (hence drive torque) vanishes.
        let motor = Motor::new(&m, 1.0);
        let out = motor.output(MotorCommand::Voltage(12.0), 0.0, w);
        assert!(out.current_a.abs() < 1e-9);
    }

    #[test]
    fn prototype_fit_is_close_and_weak() {
        let fit = PrototypeMotorFit::from_table_3_10();
        // Currents are ~linear in voltage: R near 12.5 ohm; the rms residual (0.064 A) is
        // dominated by run 2's 1.2 A outlier at 12 V.
        assert!((10.0..14.0).contains(&fit.resistance_ohm), "{fit:?}");
        assert!(fit.current_rms_residual_a < 0.08, "{fit:?}");
        // The stall torque is fitted to within ~0.04 N m rms over 0.04..0.57 N m.
        assert!(fit.torque_rms_residual_nm < 0.04, "{fit:?}");
        let proto = MotorConfig::thesis_prototype();
        proto.validate("motor").unwrap();
        let stall = proto.stall_torque_nm();
        // Plateau of table 3.10: about 0.5 N m, a twentieth of the default servo.
        assert!((0.4..0.65).contains(&stall), "{stall}");
        // Every tabulated stall torque is reproduced within 0.1 N m.
        let motor = Motor::new(&proto, 1.0);
        for row in TABLE_3_10 {
            let t = motor
                .output(MotorCommand::Voltage(row[0]), 0.0, 0.0)
                .torque_nm;
            assert!(
                (t - row[4]).abs() < 0.1,
                "V={} model {t} table {}",
                row[0],
                row[4]
            );
        }
    }

    #[test]
    fn limits_and_friction_behave() {
        let m = MotorConfig::default();
        let motor = Motor::new(&m, 1.0);
        // Saturated voltage and current.
        let out = motor.output(MotorCommand::Position(10.0), 0.0, 0.0);
        assert_eq!(out.voltage_v, 12.0);
        assert!(out.current_a <= m.current_limit_a);
        // Friction opposes motion with zero voltage.
        let out = motor.output(MotorCommand::Voltage(0.0), 0.0, 1.0);
        assert!(out.torque_nm < 0.0);
        // Ideal torque mode is exact and strength-scaled.
        let weak = Motor::new(&m, 0.5);
        assert_eq!(
            weak.output(MotorCommand::Torque(2.0), 0.3, 5.0).torque_nm,
            1.0
        );
    }
}
