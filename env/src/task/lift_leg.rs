//! Lift-leg: lift one foot and balance on the other two (the thesis's two-leg stance).
//!
//! The foot to lift is configured or sampled per episode; the observation's
//! `lift_leg_one_hot` block names it. Reward: `alive`, `foot_clearance`, `support`,
//! `upright`, `ctrl`, `action_rate`, `energy` (formulas in [`super`]).

use rand::{Rng, RngCore};

use super::{terms, RewardInputs, RewardTerms, Task, TaskConfig, TaskState};
use crate::robot::NUM_LEGS;

/// The lift-leg task.
pub struct LiftLeg;

/// `foot_clearance`: `w_clear min(z_foot - r_foot, h_lift) / h_lift` for the lifted foot.
pub fn foot_clearance(inp: &RewardInputs) -> f64 {
    let lifted = inp.task.lift_leg;
    let clearance = (inp.state.foot_pos_in_world_m[lifted].z - inp.foot_radius_m).max(0.0);
    let h = inp.cfg.lift_height_m;
    inp.cfg.weights.foot_clearance * clearance.min(h) / h
}

/// `support`: `w_support (feet in contact among the other two) / 2`.
pub fn support(inp: &RewardInputs) -> f64 {
    let lifted = inp.task.lift_leg;
    let feet = (0..NUM_LEGS)
        .filter(|l| *l != lifted && inp.foot_contact[*l])
        .count();
    inp.cfg.weights.support * feet as f64 / 2.0
}

impl Task for LiftLeg {
    fn command_block(&self) -> Option<(&'static str, usize, &'static str)> {
        Some(("lift_leg_one_hot", NUM_LEGS, "1"))
    }

    fn sample(&self, cfg: &TaskConfig, rng: &mut dyn RngCore) -> TaskState {
        TaskState {
            command: [0.0; 3],
            lift_leg: cfg
                .lift_leg
                .unwrap_or_else(|| rng.random_range(0..NUM_LEGS)),
            ..TaskState::default()
        }
    }

    fn write_observation(&self, state: &TaskState, out: &mut [f32]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = if k == state.lift_leg { 1.0 } else { 0.0 };
        }
    }

    fn reward(&self, inp: &RewardInputs, out: &mut RewardTerms) {
        out.push("alive", terms::alive(inp));
        out.push("foot_clearance", foot_clearance(inp));
        out.push("support", support(inp));
        out.push("upright", terms::upright(inp));
        terms::push_effort(inp, out);
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{check, inputs, state};
    use super::*;

    #[test]
    fn terms_follow_their_formulas() {
        let cfg = TaskConfig::default();
        // Foot c (index 2) is lifted to 4.5 cm: 2.5 cm clear of its 2 cm radius, half of the
        // 5 cm saturation. Of the other two, only a is in contact.
        let task = TaskState {
            lift_leg: 2,
            ..TaskState::default()
        };
        let s = state();
        let inp = inputs(&cfg, &task, &s);
        let w = &cfg.weights;
        let mut out = RewardTerms::new();
        LiftLeg.reward(&inp, &mut out);
        check(
            &out,
            &[
                ("alive", terms::alive(&inp)),
                ("foot_clearance", w.foot_clearance * 0.025 / 0.05),
                ("support", w.support * 0.5),
                ("upright", terms::upright(&inp)),
                ("ctrl", terms::ctrl(&inp)),
                ("action_rate", terms::action_rate(&inp)),
                ("energy", terms::energy(&inp)),
            ],
        )
        .unwrap();
        // Clearance saturates at lift_height_m.
        let mut high = s.clone();
        high.foot_pos_in_world_m[2].z = 0.5;
        assert_eq!(
            foot_clearance(&inputs(&cfg, &task, &high)),
            w.foot_clearance
        );
    }

    #[test]
    fn one_hot_names_the_lifted_leg() {
        let mut obs = [9.0f32; 3];
        LiftLeg.write_observation(
            &TaskState {
                lift_leg: 1,
                ..TaskState::default()
            },
            &mut obs,
        );
        assert_eq!(obs, [0.0, 1.0, 0.0]);
    }
}
