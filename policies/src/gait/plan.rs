//! The plan's small pieces: planar poses, the time law, the swing order.

use nalgebra::{Isometry3, Rotation2, Translation3, UnitQuaternion, Vector2, Vector3};
use tripod_env::robot::NUM_LEGS;

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Phase {
    Lower,
    Shift,
    Kick,
    Swing,
}

/// Swing order: a, b, c, then a, c, b (two cycles).
pub(super) const ORDER: [usize; 6] = [0, 1, 2, 0, 2, 1];

/// Minimum-jerk time law: 0 -> 1 with zero velocity and acceleration at both ends.
pub(super) fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// A planar pose: position and yaw in the reset frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Pose2 {
    pub(super) xy: Vector2<f64>,
    pub(super) yaw: f64,
}

impl Pose2 {
    pub(super) const IDENTITY: Pose2 = Pose2 {
        xy: Vector2::new(0.0, 0.0),
        yaw: 0.0,
    };

    /// A point given in this pose's frame, in the reset frame.
    pub(super) fn apply(&self, p: Vector2<f64>) -> Vector2<f64> {
        self.xy + Rotation2::new(self.yaw) * p
    }

    /// This pose moved by `delta`, given in this pose's frame.
    pub(super) fn then(&self, delta: Pose2) -> Pose2 {
        Pose2 {
            xy: self.apply(delta.xy),
            yaw: self.yaw + delta.yaw,
        }
    }
}

pub(super) fn centroid(points: &[Vector2<f64>; NUM_LEGS]) -> Vector2<f64> {
    points.iter().sum::<Vector2<f64>>() / NUM_LEGS as f64
}

pub(super) fn level_pose(body: Pose2, height_m: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(body.xy.x, body.xy.y, height_m),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), body.yaw),
    )
}
