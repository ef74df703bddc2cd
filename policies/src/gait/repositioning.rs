//! The thesis's repositioning types A-D (fig. 3.10), as we read them (see the module docs
//! of [`super`]).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Steps shorter than this are no step: the foot stays down, m.
pub(super) const MIN_STEP_M: f64 = 1e-3;

/// How a swing repositions its foot relative to the two stance feet (our reading of the
/// thesis's fig. 3.10, see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Repositioning {
    /// Away from the stance feet's support line (within 45 degrees of its outward normal).
    A,
    /// Along the support line, counter-clockwise about the support triangle.
    B,
    /// Along the support line, clockwise about the support triangle.
    C,
    /// Towards the support line (within 45 degrees of its inward normal): between the
    /// stance legs.
    D,
}

impl Repositioning {
    /// Every type, in the order of [`super::ScriptedGait::repositioning_counts`].
    pub const ALL: [Repositioning; 4] = [
        Repositioning::A,
        Repositioning::B,
        Repositioning::C,
        Repositioning::D,
    ];

    /// The type of a step of the swing foot from `from` to `to` (horizontal, any frame),
    /// given the two stance feet; `None` for a step shorter than 1 mm (no repositioning).
    pub fn classify(
        stance: [Vector2<f64>; 2],
        from: Vector2<f64>,
        to: Vector2<f64>,
    ) -> Option<Self> {
        let step = to - from;
        if step.norm() < MIN_STEP_M {
            return None;
        }
        let line = stance[1] - stance[0];
        let mut outward = Vector2::new(-line.y, line.x).normalize();
        if outward.dot(&(from - stance[0])) < 0.0 {
            outward = -outward;
        }
        let cos = outward.dot(&step) / step.norm();
        let half_quarter = std::f64::consts::FRAC_1_SQRT_2;
        Some(if cos >= half_quarter {
            Repositioning::A
        } else if cos <= -half_quarter {
            Repositioning::D
        } else if outward.perp(&step) > 0.0 {
            Repositioning::B
        } else {
            Repositioning::C
        })
    }

    /// The type's letter.
    pub fn letter(self) -> &'static str {
        match self {
            Repositioning::A => "A",
            Repositioning::B => "B",
            Repositioning::C => "C",
            Repositioning::D => "D",
        }
    }
}
