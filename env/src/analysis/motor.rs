//! Motor feasibility: can a motor deliver a torque-speed demand over time?
//!
//! The envelope is the shared motor model's ([`crate::motor`]): at joint speed `w`, the most
//! torque in the direction of `tau` is `min(G i_max, G (V - k_e N w sign(tau)) / R)` with
//! `G = eta N k_t`, less friction (viscous `b w` and Coulomb `tau_c` oppose motion). A demand
//! is feasible where `|tau| <=` that.

use crate::motor::MotorConfig;

/// One instant of a demand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Demand {
    /// Time, s.
    pub time_secs: f64,
    /// Joint torque the motion needs, N m.
    pub torque_nm: f64,
    /// Joint speed at that time, rad/s.
    pub speed_rad_per_s: f64,
}

/// The verdict of [`feasibility`].
#[derive(Clone, Debug, PartialEq)]
pub struct Feasibility {
    /// Available minus needed torque at each instant, N m (negative: infeasible).
    pub margin_nm: Vec<f64>,
    /// The smallest margin, N m.
    pub worst_margin_nm: f64,
    /// Time of the smallest margin, s.
    pub worst_time_secs: f64,
    /// Fraction of instants that are feasible.
    pub feasible_fraction: f64,
    /// Every instant feasible.
    pub feasible: bool,
}

/// The most torque the motor can produce in the direction of `sign` at joint speed `w`.
pub fn available_torque_nm(motor: &MotorConfig, w: f64, sign: f64) -> f64 {
    let g = motor.gear_efficiency * motor.gear_ratio * motor.torque_constant_nm_per_a;
    let emf = motor.back_emf_v_s_per_rad * motor.gear_ratio;
    let voltage_limited =
        g * (motor.supply_voltage_v - emf * w * sign) / motor.winding_resistance_ohm;
    let current_limited = g * motor.current_limit_a;
    let friction = motor.viscous_friction_nm_s_per_rad * w * sign
        + if w.abs() > motor.coulomb_velocity_scale_rad_per_s {
            motor.coulomb_friction_nm * (w * sign).signum()
        } else {
            0.0
        };
    (voltage_limited.min(current_limited) - friction).max(0.0)
}

/// The margin of `motor` over `demand` at every instant, and the verdict.
pub fn feasibility(motor: &MotorConfig, demand: &[Demand]) -> Feasibility {
    let margin: Vec<f64> = demand
        .iter()
        .map(|d| {
            let sign = if d.torque_nm >= 0.0 { 1.0 } else { -1.0 };
            available_torque_nm(motor, d.speed_rad_per_s, sign) - d.torque_nm.abs()
        })
        .collect();
    let (worst_k, worst) =
        margin
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |a, (k, m)| if m < a.1 { (k, m) } else { a },
            );
    let ok = margin.iter().filter(|m| **m >= 0.0).count();
    Feasibility {
        worst_time_secs: demand.get(worst_k).map_or(0.0, |d| d.time_secs),
        worst_margin_nm: worst,
        feasible_fraction: if margin.is_empty() {
            1.0
        } else {
            ok as f64 / margin.len() as f64
        },
        feasible: ok == margin.len(),
        margin_nm: margin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_matches_the_motor_model_at_stall_and_no_load() {
        let servo = MotorConfig::default();
        let stall = available_torque_nm(&servo, 0.0, 1.0);
        assert!((stall - servo.stall_torque_nm()).abs() < 1e-9, "{stall}");
        let near_free = available_torque_nm(&servo, servo.no_load_speed_rad_per_s(), 1.0);
        assert_eq!(near_free, 0.0);
        // Braking (torque against the motion) gets more voltage headroom, capped by current.
        assert!(available_torque_nm(&servo, 2.0, -1.0) >= available_torque_nm(&servo, 2.0, 1.0));
    }

    #[test]
    fn verdict_and_worst_instant() {
        let servo = MotorConfig::default();
        let demand: Vec<Demand> = (0..10)
            .map(|k| Demand {
                time_secs: k as f64 * 0.1,
                torque_nm: k as f64 * 1.5,
                speed_rad_per_s: 0.0,
            })
            .collect();
        let f = feasibility(&servo, &demand);
        assert!(!f.feasible && (f.worst_time_secs - 0.9).abs() < 1e-12);
        assert!((f.feasible_fraction - 0.7).abs() < 1e-12); // 0..9 N m feasible, 10.5+ not
    }
}
