//! The kick of kick-and-swing, planned with the two-leg stance pendulum.

use tripod_env::analysis::pendulum::RollingPendulum;

/// The planned kick and two-leg roll of one leg's swing.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct KickPlan {
    /// Angular velocity about the stance feet's line at lift-off, rad/s (< 0: towards it).
    pub(super) rate_rad_per_s: f64,
    /// Roll about that line (positive towards the swing leg) through the swing, sampled
    /// every `KICK_PLAN_DT_SECS` from lift-off, rad.
    pub(super) roll_rad: Vec<f64>,
}

const KICK_PLAN_DT_SECS: f64 = 1e-3;

/// Fraction of the swing over which the swing foot's targets move from the rolled body's
/// frame to the level body's.
pub(super) const SWING_ROLL_RELEASE: f64 = 0.3;

impl KickPlan {
    /// The angular velocity that brings `pendulum` back from the kick to `phi0` after
    /// `swing_secs`, with the kick's constant angular acceleration over `kick_secs` (so it
    /// lifts off at `phi0 + rate * kick_secs / 2`). Bisection: a stronger kick returns
    /// later, a kick past the support line never (it tips the other way).
    pub(super) fn solve(
        pendulum: &RollingPendulum,
        phi0: f64,
        kick_secs: f64,
        swing_secs: f64,
    ) -> Self {
        let run = |rate: f64| {
            pendulum.simulate(
                phi0 + rate * kick_secs / 2.0,
                rate,
                swing_secs,
                KICK_PLAN_DT_SECS,
                |_| 0.0,
            )
        };
        // Angle at landing minus phi0: > 0 for a kick too weak (it has fallen further).
        let miss = |rate: f64| run(rate).phi_rad.last().copied().unwrap_or(phi0) - phi0;
        let (mut weak, mut strong) = (0.0, -50.0);
        if miss(weak) <= 0.0 {
            // It does not fall back within the swing without a kick: none is needed.
            strong = 0.0;
        } else if miss(strong) > 0.0 {
            // Even a 50 rad/s kick does not bring it back in time (a swing far too long
            // for this pendulum): plan the strongest, the best there is.
            weak = strong;
        }
        for _ in 0..60 {
            let mid = 0.5 * (weak + strong);
            if miss(mid) > 0.0 {
                weak = mid;
            } else {
                strong = mid;
            }
        }
        let rate = 0.5 * (weak + strong);
        let traj = run(rate);
        Self {
            rate_rad_per_s: rate,
            roll_rad: traj.phi_rad.iter().map(|p| p - phi0).collect(),
        }
    }

    /// Planned roll `t` s into the kick (constant angular acceleration from rest).
    pub(super) fn roll_in_kick(&self, t: f64, kick_secs: f64) -> f64 {
        let t = t.clamp(0.0, kick_secs);
        self.rate_rad_per_s * t * t / (2.0 * kick_secs)
    }

    /// Planned roll `t` s after lift-off (linear interpolation of the samples).
    pub(super) fn roll_in_swing(&self, t: f64) -> f64 {
        let x = (t / KICK_PLAN_DT_SECS).max(0.0);
        let k = x.floor() as usize;
        match (self.roll_rad.get(k), self.roll_rad.get(k + 1)) {
            (Some(a), Some(b)) => a + (b - a) * (x - k as f64),
            (Some(a), None) => *a,
            _ => self.roll_rad.last().copied().unwrap_or(0.0),
        }
    }
}
