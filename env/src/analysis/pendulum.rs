//! Two-leg stance: the robot as an inverted pendulum about the line through its two
//! support feet (thesis eqs. 3.15-3.18, 3.94-3.96), and tipping times.
//!
//! Assumptions: A1 (rigid: joints held), A2/A3 (spherical feet rolling without slip on flat
//! ground, A5), never A9 (exact centre of mass and inertia of all links). The small-angle
//! solutions make A8.

use nalgebra::{Matrix3, Vector3};

use crate::robot::{RobotModel, NUM_JOINTS, NUM_LEGS, NUM_LINKS};

/// A rigid body pivoting about the line of ground contact under two spherical feet. With
/// `phi` the angle of the centre of mass from the vertical through the line of foot centres,
/// `l` its distance from that line, `r` the foot radius and `I_c` the inertia about the
/// contact line,
///
/// ```text
/// I_c(phi) phi'' - m r l sin(phi) phi'^2 = m g l sin(phi) + tau_ext
/// I_c(phi) = I_line + m ((l sin phi)^2 + (l cos phi + r)^2)
/// ```
///
/// (eq. 3.18 at fixed length `d = l`, plus the feet's rolling; with `r = 0` and a point mass,
/// `I_c = m l^2` and this is eq. 3.94).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RollingPendulum {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Gravity, m/s^2.
    pub gravity_m_per_s2: f64,
    /// Distance of the centre of mass from the line of foot centres, m.
    pub com_distance_m: f64,
    /// Foot radius, m.
    pub foot_radius_m: f64,
    /// Inertia about the axis through the centre of mass parallel to the support line,
    /// kg m^2.
    pub inertia_com_kg_m2: f64,
}

/// A sampled trajectory of [`RollingPendulum::simulate`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PendulumTrajectory {
    /// Times, s.
    pub time_secs: Vec<f64>,
    /// Angle from the vertical, rad.
    pub phi_rad: Vec<f64>,
    /// Angular velocity, rad/s.
    pub phi_dot_rad_per_s: Vec<f64>,
    /// Largest estimated integration error of `phi` (step doubling, Richardson), rad.
    pub max_error_estimate_rad: f64,
}

impl RollingPendulum {
    /// Angular acceleration at `phi`, `w` with an external torque about the contact line.
    pub fn acceleration(&self, phi: f64, w: f64, external_torque_nm: f64) -> f64 {
        let (m, g, l, r) = (
            self.mass_kg,
            self.gravity_m_per_s2,
            self.com_distance_m,
            self.foot_radius_m,
        );
        let ic =
            self.inertia_com_kg_m2 + m * ((l * phi.sin()).powi(2) + (l * phi.cos() + r).powi(2));
        (m * g * l * phi.sin() + m * r * l * phi.sin() * w * w + external_torque_nm) / ic
    }

    fn rk4(&self, phi: f64, w: f64, h: f64, tau: f64) -> (f64, f64) {
        let a = |p: f64, v: f64| self.acceleration(p, v, tau);
        let (k1p, k1w) = (w, a(phi, w));
        let (k2p, k2w) = (w + 0.5 * h * k1w, a(phi + 0.5 * h * k1p, w + 0.5 * h * k1w));
        let (k3p, k3w) = (w + 0.5 * h * k2w, a(phi + 0.5 * h * k2p, w + 0.5 * h * k2w));
        let (k4p, k4w) = (w + h * k3w, a(phi + h * k3p, w + h * k3w));
        (
            phi + h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p),
            w + h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w),
        )
    }

    /// Integrates from `(phi0, w0)` for `duration_secs` with classical RK4 at `dt_secs`,
    /// `torque(t)` the external torque about the contact line (a force pulse times its lever,
    /// eq. 3.94's `f_p d`). Every step is also taken as two half steps; their difference
    /// over 15 (RK4 is fourth order) estimates the local error, summed into
    /// `max_error_estimate_rad`. Stops early once `|phi| > pi/2` (on the ground).
    pub fn simulate(
        &self,
        phi0: f64,
        w0: f64,
        duration_secs: f64,
        dt_secs: f64,
        torque: impl Fn(f64) -> f64,
    ) -> PendulumTrajectory {
        let mut out = PendulumTrajectory::default();
        let (mut phi, mut w, mut t) = (phi0, w0, 0.0);
        let mut err = 0.0f64;
        out.time_secs.push(t);
        out.phi_rad.push(phi);
        out.phi_dot_rad_per_s.push(w);
        while t < duration_secs && phi.abs() <= std::f64::consts::FRAC_PI_2 {
            let tau = torque(t);
            let full = self.rk4(phi, w, dt_secs, tau);
            let half = self.rk4(phi, w, dt_secs / 2.0, tau);
            let twice = self.rk4(half.0, half.1, dt_secs / 2.0, torque(t + dt_secs / 2.0));
            err += (twice.0 - full.0).abs() / 15.0;
            (phi, w) = twice;
            t += dt_secs;
            out.time_secs.push(t);
            out.phi_rad.push(phi);
            out.phi_dot_rad_per_s.push(w);
        }
        out.max_error_estimate_rad = err;
        out
    }

    /// Times at which `phi - phi0` first reaches each of the increasing `tilts` (rad),
    /// starting at rest with no external torque (RK4 at 10 us: error far below 1e-6 rad).
    pub fn tip_times(&self, phi0: f64, tilts: &[f64]) -> Vec<f64> {
        let horizon = 10.0;
        let traj = self.simulate(phi0, 0.0, horizon, 1e-5, |_| 0.0);
        tilts
            .iter()
            .map(|tilt| {
                let k = traj
                    .phi_rad
                    .iter()
                    .position(|p| p - phi0 >= *tilt)
                    .unwrap_or(traj.phi_rad.len() - 1);
                if k == 0 {
                    return 0.0;
                }
                let (p0, p1) = (traj.phi_rad[k - 1] - phi0, traj.phi_rad[k] - phi0);
                let (t0, t1) = (traj.time_secs[k - 1], traj.time_secs[k]);
                t0 + (tilt - p0) / (p1 - p0) * (t1 - t0)
            })
            .collect()
    }
}

/// Eq. 3.96 (small angles, no force): `phi(t) = phi0 cosh(w t) + (phidot0 / w) sinh(w t)`,
/// `w = sqrt(g / d)` for a point mass at distance `d`.
pub fn small_angle_phi(
    phi0: f64,
    phi_dot0: f64,
    gravity_m_per_s2: f64,
    length_m: f64,
    t: f64,
) -> f64 {
    let w = (gravity_m_per_s2 / length_m).sqrt();
    phi0 * (w * t).cosh() + phi_dot0 / w * (w * t).sinh()
}

/// Eq. 3.95 (small angles, from rest) for a constant perpendicular force `force_n` acting
/// during the whole interval, corrected (the printed prefactor has `sqrt(d)` for `sqrt(g)`):
/// `phi(t) = phi0 cosh(w t) + f / (m g) (cosh(w t) - 1)`.
pub fn small_angle_phi_constant_force(
    phi0: f64,
    force_n: f64,
    mass_kg: f64,
    gravity_m_per_s2: f64,
    length_m: f64,
    t: f64,
) -> f64 {
    let w = (gravity_m_per_s2 / length_m).sqrt();
    phi0 * (w * t).cosh() + force_n / (mass_kg * gravity_m_per_s2) * ((w * t).cosh() - 1.0)
}

/// Small-angle time to fall from rest at `phi0` to `phi_final` (same sign):
/// `arccosh(phi_final / phi0) / sqrt(g / d)` (from eq. 3.96).
pub fn small_angle_tip_time(
    phi0: f64,
    phi_final: f64,
    gravity_m_per_s2: f64,
    length_m: f64,
) -> f64 {
    (phi_final / phi0).acosh() / (gravity_m_per_s2 / length_m).sqrt()
}

/// Theorem 13.17 (eq. 2.24): the global error bound of explicit Euler with step `h` over
/// `span_secs`, for a Lipschitz constant `c` and a bound `d` on the second derivative:
/// `h d / (2 c) (exp(c span) - 1)`.
pub fn euler_error_bound(
    h: f64,
    lipschitz: f64,
    second_derivative_bound: f64,
    span_secs: f64,
) -> f64 {
    h * second_derivative_bound / (2.0 * lipschitz) * ((lipschitz * span_secs).exp() - 1.0)
}

/// The two-leg stance of a rigid robot at joint angles `q` on the feet other than
/// `lifted_leg`, with the platform level: the pendulum and its initial angle `phi0` >= 0
/// (rad), the angle between the vertical and the perpendicular from the support line to the
/// centre of mass. In a three-leg stance pose the centre of mass lies on the lifted foot's
/// side of the support line, so without that foot the robot tips towards it. `extra_inertia`
/// is added to each link's principal inertias (the simulation's armature and inertia floor,
/// to compare like with like).
pub fn two_leg_stance(
    model: &RobotModel,
    q: &[f64; NUM_JOINTS],
    lifted_leg: usize,
    gravity_m_per_s2: f64,
    extra_inertia: &[[f64; 3]; NUM_LINKS],
) -> (RollingPendulum, f64) {
    let support: Vec<usize> = (0..NUM_LEGS).filter(|l| *l != lifted_leg).collect();
    let foot =
        |leg: usize| model.foot_pos_in_base(leg, [q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]]);
    let (pb, pc) = (foot(support[0]), foot(support[1]));
    let com = model.com_in_base(q);
    let u = (pc - pb).normalize();
    let rel = com - pb;
    let d = rel - u * rel.dot(&u);
    let l = d.norm();
    let phi0 = (d.dot(&Vector3::z()) / l).clamp(-1.0, 1.0).acos();
    let inertia: Matrix3<f64> = model.inertia_about_point_in_base(q, &com, extra_inertia);
    let i_com = (u.transpose() * inertia * u)[0];
    (
        RollingPendulum {
            mass_kg: model.config().total_mass_kg(),
            gravity_m_per_s2,
            com_distance_m: l,
            foot_radius_m: model.config().foot_radius_m,
            inertia_com_kg_m2: i_com,
        },
        phi0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point_mass(l: f64) -> RollingPendulum {
        RollingPendulum {
            mass_kg: 1.0,
            gravity_m_per_s2: 9.81,
            com_distance_m: l,
            foot_radius_m: 0.0,
            inertia_com_kg_m2: 0.0,
        }
    }

    #[test]
    fn small_angles_agree_with_the_nonlinear_model() {
        // Point mass, d = 0.9 m (fig. 4.9's "relevant for the physical tripod"), phi0 = 0.01:
        // up to 0.05 rad the linearisation errs by < 0.05^2/6 relative (sin x ~ x).
        let p = point_mass(0.9);
        let traj = p.simulate(0.01, 0.0, 1.2, 1e-4, |_| 0.0);
        for (t, phi) in traj.time_secs.iter().zip(&traj.phi_rad).step_by(100) {
            if *phi > 0.05 {
                break;
            }
            let lin = small_angle_phi(0.01, 0.0, 9.81, 0.9, *t);
            assert!((phi / lin - 1.0).abs() < 1e-3, "t {t}: {phi} vs {lin}");
        }
        assert!(traj.max_error_estimate_rad < 1e-9);
        let t_lin = small_angle_tip_time(0.01, 0.05, 9.81, 0.9);
        let t_nl = p.tip_times(0.01, &[0.04])[0];
        assert!((t_nl / t_lin - 1.0).abs() < 1e-3, "{t_nl} vs {t_lin}");
    }

    #[test]
    fn constant_force_solution_matches_integration() {
        let p = point_mass(0.9);
        let f = -0.05; // N, pushing back towards the vertical... and over it
        let traj = p.simulate(0.01, 0.0, 0.3, 1e-4, |_| f * 0.9);
        let t = *traj.time_secs.last().unwrap();
        let lin = small_angle_phi_constant_force(0.01, f, 1.0, 9.81, 0.9, t);
        assert!((traj.phi_rad.last().unwrap() - lin).abs() < 1e-5);
    }

    #[test]
    fn euler_bound_reproduces_the_thesis_figure_only_with_c_1() {
        // Section 4.2: |eps_5| < 0.4 rad at h = 5e-4 over 5 s; reproducible with C = 1 and
        // D = g/d = 10.9 (see the notes on eq. 2.24): 5e-4 * 10.9 / 2 * (e^5 - 1) = 0.4017.
        let b = euler_error_bound(5e-4, 1.0, 9.81 / 0.9, 5.0);
        assert!((b - 0.4017).abs() < 1e-3, "{b}");
    }
}
