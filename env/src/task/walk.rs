//! Walk: track a commanded planar velocity and yaw rate, sampled per episode.
//!
//! Command `c = (c_x, c_y, c_yaw)`: forward and lateral velocity in the heading frame (m/s)
//! and yaw rate (rad/s), each uniform in its configured range; it is the observation's
//! `command` block. Reward: `alive`, `lin_vel_tracking`, `yaw_rate_tracking`, `upright`,
//! `height`, `ctrl`, `action_rate`, `energy` (formulas in [`super`]).

use rand::RngCore;

use super::{
    heading_frame_velocity, terms, uniform, RewardInputs, RewardTerms, Task, TaskConfig, TaskState,
};

/// The walk task.
pub struct Walk;

/// `lin_vel_tracking`: `w_lin exp(-|v_xy - c_xy|^2 / sigma_v^2)`, `v_xy` in the heading frame.
pub fn lin_vel_tracking(inp: &RewardInputs) -> f64 {
    let v = heading_frame_velocity(inp.state);
    let c = inp.task.command;
    let err = (v.x - c[0]).powi(2) + (v.y - c[1]).powi(2);
    inp.cfg.weights.lin_vel_tracking * (-err / inp.cfg.lin_vel_sigma_m_per_s.powi(2)).exp()
}

/// `yaw_rate_tracking`: `w_yaw exp(-(w_z - c_yaw)^2 / sigma_w^2)`.
pub fn yaw_rate_tracking(inp: &RewardInputs) -> f64 {
    let err = (inp.state.base_angvel_in_world_rad_per_s.z - inp.task.command[2]).powi(2);
    inp.cfg.weights.yaw_rate_tracking * (-err / inp.cfg.yaw_rate_sigma_rad_per_s.powi(2)).exp()
}

impl Task for Walk {
    fn command_block(&self) -> Option<(&'static str, usize, &'static str)> {
        Some(("command", 3, "m/s, m/s, rad/s (forward, lateral, yaw rate)"))
    }

    fn sample(&self, cfg: &TaskConfig, rng: &mut dyn RngCore) -> TaskState {
        TaskState {
            command: [
                uniform(rng, cfg.command_forward_m_per_s),
                uniform(rng, cfg.command_lateral_m_per_s),
                uniform(rng, cfg.command_yaw_rate_rad_per_s),
            ],
            lift_leg: 0,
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
        terms::push_effort(inp, out);
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{check, inputs, state};
    use super::*;

    #[test]
    fn tracking_terms_follow_their_formulas() {
        let cfg = TaskConfig::default();
        let task = TaskState {
            command: [0.1, 0.02, 0.2],
            lift_leg: 0,
        };
        let s = state();
        let inp = inputs(&cfg, &task, &s);
        let v = heading_frame_velocity(&s);
        let w = &cfg.weights;
        let lin = w.lin_vel_tracking
            * (-((v.x - 0.1).powi(2) + (v.y - 0.02).powi(2)) / 0.1f64.powi(2)).exp();
        let yaw = w.yaw_rate_tracking * (-(0.15f64 - 0.2).powi(2) / 0.3f64.powi(2)).exp();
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
                ("ctrl", terms::ctrl(&inp)),
                ("action_rate", terms::action_rate(&inp)),
                ("energy", terms::energy(&inp)),
            ],
        )
        .unwrap();
        // Exact tracking collects the full weights.
        let mut still = RobotState::default();
        still.base_angvel_in_world_rad_per_s.z = 0.2;
        still.base_linvel_in_world_m_per_s = nalgebra::Vector3::new(0.1, 0.02, 0.0);
        let inp = inputs(&cfg, &task, &still);
        assert!((lin_vel_tracking(&inp) - w.lin_vel_tracking).abs() < 1e-12);
        assert!((yaw_rate_tracking(&inp) - w.yaw_rate_tracking).abs() < 1e-12);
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

    use crate::physics::RobotState;
}
