//! Stand: hold the standing height with a level platform.
//!
//! No command, no task block in the observation. Reward: `alive`, `height`, `upright`,
//! `ctrl`, `action_rate`, `energy` (formulas in [`super`]).

use rand::RngCore;

use super::{terms, RewardInputs, RewardTerms, Task, TaskConfig, TaskState};

/// The stand task.
pub struct Stand;

impl Task for Stand {
    fn command_block(&self) -> Option<(&'static str, usize, &'static str)> {
        None
    }

    fn sample(&self, _cfg: &TaskConfig, _rng: &mut dyn RngCore) -> TaskState {
        TaskState::default()
    }

    fn reward(&self, inp: &RewardInputs, out: &mut RewardTerms) {
        out.push("alive", terms::alive(inp));
        out.push("height", terms::height(inp));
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
        let (task, s) = (TaskState::default(), state());
        let inp = inputs(&cfg, &task, &s);
        let mut out = RewardTerms::new();
        Stand.reward(&inp, &mut out);
        check(
            &out,
            &[
                ("alive", terms::alive(&inp)),
                ("height", terms::height(&inp)),
                ("upright", terms::upright(&inp)),
                ("ctrl", terms::ctrl(&inp)),
                ("action_rate", terms::action_rate(&inp)),
                ("energy", terms::energy(&inp)),
            ],
        )
        .unwrap();
    }
}
