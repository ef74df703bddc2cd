//! Walk: track a commanded planar velocity and yaw rate, sampled per episode.
//!
//! Command `c = (c_x, c_y, c_yaw)`: forward and lateral velocity in the heading frame (m/s)
//! and yaw rate (rad/s), each uniform in its configured range; it is the observation's
//! `command` block. Reward: `alive`, `lin_vel_tracking`, `yaw_rate_tracking`, `upright`,
//! `height`, `air_time`, `foot_slip`, `ctrl`, `action_rate`, `energy` (formulas in [`super`]).
//! The observation adds the leg-odometry estimate of the filtered velocity
//! (`leg_odometry_velocity`, [`crate::odometry`]) before the command.
//!
//! What tracking means: the tripod walks statically, one foot in the air at a time, and its
//! body surges and turns within each step while the swing leg moves. Its instantaneous
//! velocity cannot equal the command at every step; the speed it can hold is the one over
//! a gait cycle. The tracking terms therefore compare the command with the velocity and
//! yaw rate low-passed with time constant `tracking_window_secs` ([`Walk::advance`], a
//! first-order filter whose noise bandwidth is that of a moving average over twice the time
//! constant), which is also how the evaluation report scores tracking (RMS over 1 s windows).
//! The tolerances are half the command ranges (sigma_v 0.1 m/s for up to 0.2 m/s, sigma_w
//! 0.15 rad/s for up to 0.3 rad/s), the ratio legged_gym uses for its 1 m/s commands, so that
//! standing still earns little of either term.

use rand::RngCore;

use crate::odometry::low_pass_gain;
use crate::physics::RobotState;
use crate::robot::NUM_LEGS;

use super::{
    heading_frame_velocity, terms, uniform, RewardInputs, RewardTerms, Task, TaskConfig, TaskState,
};

/// The walk task.
pub struct Walk;

/// `lin_vel_tracking`: `w_lin exp(-|v̄_xy - c_xy|^2 / sigma_v^2)`, `v̄_xy` the low-passed
/// heading-frame velocity ([`TaskState::filtered_velocity`]).
pub fn lin_vel_tracking(inp: &RewardInputs) -> f64 {
    let v = inp.task.filtered_velocity;
    let c = inp.task.command;
    let err = (v[0] - c[0]).powi(2) + (v[1] - c[1]).powi(2);
    inp.cfg.weights.lin_vel_tracking * (-err / inp.cfg.lin_vel_sigma_m_per_s.powi(2)).exp()
}

/// `yaw_rate_tracking`: `w_yaw exp(-(w̄_z - c_yaw)^2 / sigma_w^2)`, `w̄_z` the low-passed yaw
/// rate.
pub fn yaw_rate_tracking(inp: &RewardInputs) -> f64 {
    let err = (inp.task.filtered_velocity[2] - inp.task.command[2]).powi(2);
    inp.cfg.weights.yaw_rate_tracking * (-err / inp.cfg.yaw_rate_sigma_rad_per_s.powi(2)).exp()
}

/// `air_time`: `-w_air sum_f max(t_min - t_air_f, 0)` over the feet touching down in this
/// control step. Without it PPO finds a shuffle: every foot hops 8-10 times a second, half
/// the time in the air, and the body skitters and yaws at the hop rate. A foot of a static
/// walk swings for a few tenths of a second; only steps shorter than `min_air_time_secs`
/// cost, so standing and real steps are free.
pub fn air_time(inp: &RewardInputs) -> f64 {
    let t_min = inp.cfg.min_air_time_secs;
    let short: f64 = inp
        .task
        .touchdown_air_secs
        .iter()
        .filter(|t| **t > 0.0)
        .map(|t| (t_min - t).max(0.0))
        .sum();
    -inp.cfg.weights.air_time * short
}

/// `foot_slip`: `-w_slip sum_f |v_f,xy|` over the feet in contact (Isaac Lab's
/// `feet_slide`). Without it the learned walk drags its stance feet: loaded feet slid at a
/// third of the body's speed, which the leg odometry (it assumes planted feet) reads as a
/// slower walk, and a gait that slides depends on the friction it trained on.
pub fn foot_slip(inp: &RewardInputs) -> f64 {
    let slip: f64 = (0..NUM_LEGS)
        .filter(|f| inp.foot_contact[*f])
        .map(|f| inp.state.foot_vel_in_world_m_per_s[f].xy().norm())
        .sum();
    -inp.cfg.weights.foot_slip * slip
}

/// The heading-frame velocity and yaw rate of `state`, the quantities the filter averages.
pub fn planar_velocity(state: &RobotState) -> [f64; 3] {
    let v = heading_frame_velocity(state);
    [v.x, v.y, state.base_angvel_in_world_rad_per_s.z]
}

impl Task for Walk {
    fn command_block(&self) -> Option<(&'static str, usize, &'static str)> {
        Some(("command", 3, "m/s, m/s, rad/s (forward, lateral, yaw rate)"))
    }

    /// The policy tracks a velocity the sensors do not measure: it sees the leg-odometry
    /// estimate of the filtered velocity the tracking terms score.
    fn leg_odometry(&self) -> bool {
        true
    }

    /// The three uniform draws come first and the share draw after them, only when a share
    /// is set: shares of 0 leave every other draw where it was.
    fn sample(&self, cfg: &TaskConfig, rng: &mut dyn RngCore) -> TaskState {
        let mut command = [
            uniform(rng, cfg.command_forward_m_per_s),
            uniform(rng, cfg.command_lateral_m_per_s),
            uniform(rng, cfg.command_yaw_rate_rad_per_s),
        ];
        let (turn, stand) = (cfg.command_turn_in_place_share, cfg.command_standing_share);
        if turn + stand > 0.0 {
            let u = uniform(rng, [0.0, 1.0]);
            if u < stand {
                command = [0.0; 3];
            } else if u < stand + turn {
                command[0] = 0.0;
                command[1] = 0.0;
            }
        }
        TaskState {
            command,
            ..TaskState::default()
        }
    }

    /// The low-pass: `v̄ += (1 - exp(-dt / tau)) (v - v̄)`, exact for a first-order filter
    /// of time constant `tau` on a signal held over the control period (`tau = 0` passes
    /// `v` through).
    /// The feet's air times count up off the ground and are reported at touchdown.
    fn advance(
        &self,
        cfg: &TaskConfig,
        task: &mut TaskState,
        state: &RobotState,
        foot_contact: &[bool; NUM_LEGS],
        dt_secs: f64,
    ) {
        for (f, contact) in foot_contact.iter().enumerate() {
            task.touchdown_air_secs[f] = 0.0;
            if *contact {
                if task.foot_air_secs[f] > 0.0 {
                    task.touchdown_air_secs[f] = task.foot_air_secs[f];
                }
                task.foot_air_secs[f] = 0.0;
            } else {
                task.foot_air_secs[f] += dt_secs;
            }
        }
        let gain = low_pass_gain(dt_secs, cfg.tracking_window_secs);
        for (f, v) in task
            .filtered_velocity
            .iter_mut()
            .zip(planar_velocity(state))
        {
            *f += gain * (v - *f);
        }
    }

    fn write_observation(&self, state: &TaskState, out: &mut [f32]) {
        for (o, c) in out.iter_mut().zip(state.command) {
            *o = c as f32;
        }
    }

    fn reward(&self, inp: &RewardInputs, out: &mut RewardTerms) {
        out.push("alive", terms::alive(inp));
        out.push("lin_vel_tracking", lin_vel_tracking(inp));
        out.push("yaw_rate_tracking", yaw_rate_tracking(inp));
        out.push("upright", terms::upright(inp));
        out.push("height", terms::height(inp));
        out.push("air_time", air_time(inp));
        out.push("foot_slip", foot_slip(inp));
        terms::push_effort(inp, out);
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{check, inputs, state};
    use super::*;

    #[test]
    fn foot_slip_sums_the_horizontal_speed_of_the_feet_in_contact() {
        let cfg = TaskConfig::default();
        let task = TaskState::default();
        let mut s = state();
        s.foot_vel_in_world_m_per_s = [
            nalgebra::Vector3::new(0.03, -0.04, 0.5),
            nalgebra::Vector3::new(1.0, 1.0, 0.0),
            nalgebra::Vector3::new(0.0, 0.02, -0.3),
        ];
        // Contacts [true, false, true]: the lifted foot's swing and every vertical speed
        // are free.
        let inp = inputs(&cfg, &task, &s);
        let want = -cfg.weights.foot_slip * (0.05 + 0.02);
        assert!(
            (foot_slip(&inp) - want).abs() < 1e-12,
            "{}",
            foot_slip(&inp)
        );
    }

    #[test]
    fn tracking_terms_follow_their_formulas() {
        let cfg = TaskConfig::default();
        let task = TaskState {
            command: [0.1, 0.02, 0.2],
            filtered_velocity: [0.12, -0.03, 0.15],
            ..TaskState::default()
        };
        let s = state();
        let inp = inputs(&cfg, &task, &s);
        let w = &cfg.weights;
        let lin = w.lin_vel_tracking
            * (-((0.12f64 - 0.1).powi(2) + (-0.03f64 - 0.02).powi(2)) / 0.1f64.powi(2)).exp();
        let yaw = w.yaw_rate_tracking * (-(0.15f64 - 0.2).powi(2) / 0.15f64.powi(2)).exp();
        assert!(lin > 0.0 && lin < w.lin_vel_tracking && yaw < w.yaw_rate_tracking);
        let mut out = RewardTerms::new();
        Walk.reward(&inp, &mut out);
        check(
            &out,
            &[
                ("alive", terms::alive(&inp)),
                ("lin_vel_tracking", lin),
                ("yaw_rate_tracking", yaw),
                ("upright", terms::upright(&inp)),
                ("height", terms::height(&inp)),
                ("air_time", 0.0),
                ("foot_slip", foot_slip(&inp)),
                ("ctrl", terms::ctrl(&inp)),
                ("action_rate", terms::action_rate(&inp)),
                ("energy", terms::energy(&inp)),
            ],
        )
        .unwrap();
        // Exact tracking collects the full weights.
        let exact = TaskState {
            filtered_velocity: task.command,
            ..task.clone()
        };
        let inp = inputs(&cfg, &exact, &s);
        assert!((lin_vel_tracking(&inp) - w.lin_vel_tracking).abs() < 1e-12);
        assert!((yaw_rate_tracking(&inp) - w.yaw_rate_tracking).abs() < 1e-12);
    }

    #[test]
    fn the_filter_averages_the_velocity_over_its_time_constant() {
        let mut cfg = TaskConfig::default();
        let s = state();
        let v = planar_velocity(&s);
        let dt = 0.02;
        let mut task = TaskState::default();
        // A constant velocity: after one time constant the filter is 1 - 1/e of the way.
        let steps = (cfg.tracking_window_secs / dt).round() as usize;
        for _ in 0..steps {
            Walk.advance(&cfg, &mut task, &s, &[true; NUM_LEGS], dt);
        }
        for (f, v) in task.filtered_velocity.iter().zip(v) {
            assert!((f / v - (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{f} {v}");
        }
        // A velocity that swings within each step averages out: +v and -v alternating
        // leave the filter near zero, while the instantaneous value is v.
        let mut task = TaskState::default();
        let mut back = s.clone();
        back.base_linvel_in_world_m_per_s = -s.base_linvel_in_world_m_per_s;
        back.base_angvel_in_world_rad_per_s = -s.base_angvel_in_world_rad_per_s;
        for k in 0..200 {
            Walk.advance(
                &cfg,
                &mut task,
                if k % 2 == 0 { &s } else { &back },
                &[true; NUM_LEGS],
                dt,
            );
        }
        for (f, v) in task.filtered_velocity.iter().zip(v) {
            assert!(f.abs() < 0.03 * v.abs(), "{f} {v}");
        }
        // A zero time constant compares the instantaneous velocity.
        cfg.tracking_window_secs = 0.0;
        Walk.advance(&cfg, &mut task, &s, &[true; NUM_LEGS], dt);
        assert_eq!(task.filtered_velocity, v);
    }

    #[test]
    fn short_steps_cost_and_real_steps_do_not() {
        let cfg = TaskConfig::default();
        let s = state();
        let dt = 0.02;
        // Foot 0 hops for 3 control steps (0.06 s), foot 1 swings for 15 (0.3 s).
        let mut task = TaskState::default();
        let mut costs = Vec::new();
        for k in 0..20 {
            let contact = [!(1..4).contains(&k), !(1..16).contains(&k), true];
            Walk.advance(&cfg, &mut task, &s, &contact, dt);
            costs.push(air_time(&inputs(&cfg, &task, &s)));
        }
        let w = cfg.weights.air_time;
        // Only the hop's touchdown (step 4) costs, by how much it fell short of 0.2 s.
        assert!((costs[4] + w * (0.2 - 0.06)).abs() < 1e-9, "{costs:?}");
        assert_eq!(costs.iter().filter(|c| **c != 0.0).count(), 1);
        assert!((task.touchdown_air_secs[1]).abs() < 1e-12);
        assert_eq!(task.foot_air_secs, [0.0; NUM_LEGS]);
    }

    #[test]
    fn command_is_sampled_in_range_and_observed() {
        use rand::SeedableRng;
        let cfg = TaskConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let t = Walk.sample(&cfg, &mut rng);
        for (c, r) in t.command.iter().zip([
            cfg.command_forward_m_per_s,
            cfg.command_lateral_m_per_s,
            cfg.command_yaw_rate_rad_per_s,
        ]) {
            assert!((r[0]..=r[1]).contains(c));
        }
        let mut obs = [0.0f32; 3];
        Walk.write_observation(&t, &mut obs);
        assert_eq!(obs, t.command.map(|c| c as f32));
    }

    #[test]
    fn command_shares_turn_on_the_spot_and_stand() {
        use rand::{RngCore, SeedableRng};
        let plain = TaskConfig::default();
        let cfg = TaskConfig {
            command_turn_in_place_share: 0.3,
            command_standing_share: 0.1,
            ..TaskConfig::default()
        };
        let n = 4000;
        let (mut turning, mut standing) = (0, 0);
        for seed in 0..n {
            let rng = || rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let uniform = Walk.sample(&plain, &mut rng()).command;
            let c = Walk.sample(&cfg, &mut rng()).command;
            // The uniform draws keep their values; the share draw only zeroes some.
            match c {
                [0.0, 0.0, 0.0] => standing += 1,
                [0.0, 0.0, w] => {
                    assert_eq!(w, uniform[2]);
                    turning += 1
                }
                _ => assert_eq!(c, uniform),
            }
        }
        let share = |k: usize| k as f64 / n as f64;
        assert!((share(turning) - 0.3).abs() < 0.03, "{turning}");
        assert!((share(standing) - 0.1).abs() < 0.02, "{standing}");
        // Shares of 0 draw nothing more than the three uniforms.
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut b = a.clone();
        Walk.sample(&plain, &mut a);
        for r in [
            plain.command_forward_m_per_s,
            plain.command_lateral_m_per_s,
            plain.command_yaw_rate_rad_per_s,
        ] {
            uniform(&mut b, r);
        }
        assert_eq!(a.next_u64(), b.next_u64());
        // Shares adding up to more than everything are an error.
        let over = TaskConfig {
            command_turn_in_place_share: 0.7,
            command_standing_share: 0.4,
            ..TaskConfig::default()
        };
        let robot = crate::robot::RobotConfig::default();
        assert!(over.validate("task", &robot).is_err());
        assert!(cfg.validate("task", &robot).is_ok());
    }
}
