//! Virtual holonomic constraints for the planar two-leg stance models (thesis sections
//! 2.7-2.8, eqs. 2.26-2.30): with the swing leg's hip pitch slaved to the passive angle,
//! `theta = Phi(phi)`, the robot obeys one scalar equation
//!
//! ```text
//! alpha(phi) phi'' + beta(phi) phi'^2 + gamma(phi) = 0                      (2.28)
//! ```
//!
//! whose integral of motion (2.29-2.30) tells, before anything is tried, whether a motion
//! generator can carry the robot from one state to another.
//!
//! The model ([`SwingLegPlanar`]) lives in the plane perpendicular to the support line:
//! `phi` is the passive angle of the body about the support line (point feet, A2; no slip,
//! A5), `theta` the swing leg's hip pitch; the body (platform and stance legs) is one rigid
//! body (A1) and the swing leg is the semi-simple model's point mass at the knee. The
//! body's centre of mass is the exact one (never A9: the thesis fixed it at the platform
//! centre and found the resulting motion generator wrong).

use nalgebra::{Matrix2, Vector2};

/// Planar two-leg stance: body pivoting about the support line, swing-leg point mass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingLegPlanar {
    /// Body mass (all but the swing leg's knee mass), kg.
    pub body_mass_kg: f64,
    /// Distance from the support line to the body's centre of mass, m.
    pub body_com_distance_m: f64,
    /// Body inertia about its centre of mass, about the support-line direction, kg m^2.
    pub body_inertia_kg_m2: f64,
    /// Swing leg's point mass (at the knee), kg.
    pub knee_mass_kg: f64,
    /// Hip pitch axis in the body frame (x: horizontal away from the support line at phi =
    /// 0, z: up), m.
    pub hip_in_body_m: Vector2<f64>,
    /// Thigh length (hip pitch axis to knee), m.
    pub thigh_m: f64,
    /// Gravity, m/s^2.
    pub gravity_m_per_s2: f64,
}

impl SwingLegPlanar {
    /// Rotation of the body frame by `phi` (positive tips the body towards +x).
    fn rot(phi: f64, v: Vector2<f64>) -> Vector2<f64> {
        let (s, c) = phi.sin_cos();
        Vector2::new(c * v.x + s * v.y, -s * v.x + c * v.y)
    }

    /// Knee position in the world plane for `q = (phi, theta)`; positive `theta` points the
    /// thigh down from the horizontal, as in eq. 3.4.
    pub fn knee_pos(&self, q: Vector2<f64>) -> Vector2<f64> {
        let thigh = Vector2::new(q.y.cos(), -q.y.sin()) * self.thigh_m;
        Self::rot(q.x, self.hip_in_body_m + thigh)
    }

    /// Body centre of mass in the world plane.
    pub fn body_com(&self, phi: f64) -> Vector2<f64> {
        Self::rot(phi, Vector2::new(0.0, self.body_com_distance_m))
    }

    /// Mass matrix `D(q)` of eq. 2.15 (kinetic energy `q'^T D q' / 2`).
    pub fn mass_matrix(&self, q: Vector2<f64>) -> Matrix2<f64> {
        let (mb, l) = (self.body_mass_kg, self.body_com_distance_m);
        let body = self.body_inertia_kg_m2 + mb * l * l;
        // Knee velocity = J q'; J by exact differentiation of knee_pos.
        let j = self.knee_jacobian(q);
        let knee = self.knee_mass_kg * j.transpose() * j;
        Matrix2::new(body, 0.0, 0.0, 0.0) + knee
    }

    fn knee_jacobian(&self, q: Vector2<f64>) -> Matrix2<f64> {
        let (s, c) = q.x.sin_cos();
        let local = self.hip_in_body_m + Vector2::new(q.y.cos(), -q.y.sin()) * self.thigh_m;
        // d/dphi of rot(phi) v = rot'(phi) v; d/dtheta through the thigh.
        let dphi = Vector2::new(-s * local.x + c * local.y, -c * local.x - s * local.y);
        let dthigh_local = Vector2::new(-q.y.sin(), -q.y.cos()) * self.thigh_m;
        let dtheta = Self::rot(q.x, dthigh_local);
        Matrix2::from_columns(&[dphi, dtheta])
    }

    /// Gravity vector `g(q) = dP/dq` of eq. 2.15.
    pub fn gravity(&self, q: Vector2<f64>) -> Vector2<f64> {
        let g = self.gravity_m_per_s2;
        let body = Vector2::new(
            -self.body_mass_kg * g * self.body_com_distance_m * q.x.sin(),
            0.0,
        );
        let j = self.knee_jacobian(q);
        let knee = j.transpose() * Vector2::new(0.0, self.knee_mass_kg * g);
        body + knee
    }

    /// `sum_jk Gamma_ijk v_j v_k` (Christoffel symbols of `D`), by central differences of
    /// `D` with step 1e-6 (error ~1e-12 relative for these smooth trigonometric terms).
    pub fn coriolis(&self, q: Vector2<f64>, v: Vector2<f64>) -> Vector2<f64> {
        let h = 1e-6;
        let dd = |k: usize| {
            let mut e = Vector2::zeros();
            e[k] = h;
            (self.mass_matrix(q + e) - self.mass_matrix(q - e)) / (2.0 * h)
        };
        let (d0, d1) = (dd(0), dd(1));
        let dv = d0 * v.x + d1 * v.y; // (d/dt D) for q' = v
        let grad = Vector2::new((v.transpose() * d0 * v)[0], (v.transpose() * d1 * v)[0]);
        dv * v - grad / 2.0
    }

    /// The coefficients of eq. 2.28 at `phi` for a constraint `theta = Phi(phi)` given as
    /// `(Phi, Phi', Phi'')` there (unactuated row: `B_perp = [1, 0]`).
    pub fn reduced_coefficients(&self, phi: f64, constraint: (f64, f64, f64)) -> (f64, f64, f64) {
        let (th, dth, ddth) = constraint;
        let q = Vector2::new(phi, th);
        let d = self.mass_matrix(q);
        let v = Vector2::new(1.0, dth);
        let alpha = (d * v).x;
        let beta = (d * Vector2::new(0.0, ddth) + self.coriolis(q, v)).x;
        let gamma = self.gravity(q).x;
        (alpha, beta, gamma)
    }
}

/// Eqs. 2.29-2.30: the integral of motion of `alpha phi'' + beta phi'^2 + gamma = 0` through
/// `(phi0, phi_dot0)`, evaluated at `(phi, phi_dot)`; zero along the solution. `coeffs`
/// gives `(alpha, beta, gamma)` at any angle; the integrals use composite Simpson quadrature
/// with `n` (even) intervals.
pub fn integral_of_motion(
    coeffs: impl Fn(f64) -> (f64, f64, f64),
    phi0: f64,
    phi_dot0: f64,
    phi: f64,
    phi_dot: f64,
    n: usize,
) -> f64 {
    let n = n.max(2) & !1;
    let simpson = |f: &dyn Fn(f64) -> f64, a: f64, b: f64| {
        let h = (b - a) / n as f64;
        let mut s = f(a) + f(b);
        for k in 1..n {
            s += f(a + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    };
    // psi(a, b) = exp(-2 int_a^b beta/alpha)
    let ratio = |s: f64| {
        let (a, b, _) = coeffs(s);
        b / a
    };
    let psi = |a: f64, b: f64| (-2.0 * simpson(&ratio, a, b)).exp();
    let inner = |s: f64| {
        let (a, _, g) = coeffs(s);
        psi(s, phi0) * 2.0 * g / a
    };
    phi_dot * phi_dot - psi(phi0, phi) * (phi_dot0 * phi_dot0 - simpson(&inner, phi0, phi))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> SwingLegPlanar {
        // Roughly the prototype lifting leg a: body 5.8 kg with its centre of mass 0.29 m
        // from the support line, knee mass 0.5 kg on a 0.2 m thigh, hip 0.25 m out, 0.3 m up.
        SwingLegPlanar {
            body_mass_kg: 5.8,
            body_com_distance_m: 0.29,
            body_inertia_kg_m2: 0.05,
            knee_mass_kg: 0.5,
            hip_in_body_m: Vector2::new(0.25, 0.3),
            thigh_m: 0.2,
            gravity_m_per_s2: 9.81,
        }
    }

    #[test]
    fn frozen_swing_leg_is_an_inverted_pendulum() {
        // Phi = const: alpha is the inertia about the pivot, beta = 0, and gamma = -m g x_com
        // (the pendulum's restoring-or-toppling moment).
        let m = model();
        let th = 0.4;
        for phi in [-0.3, 0.0, 0.2] {
            let (a, b, g) = m.reduced_coefficients(phi, (th, 0.0, 0.0));
            let d = m.mass_matrix(Vector2::new(phi, th));
            assert!((a - d[(0, 0)]).abs() < 1e-12 && b.abs() < 1e-6);
            let x_com = m.body_mass_kg * m.body_com(phi).x
                + m.knee_mass_kg * m.knee_pos(Vector2::new(phi, th)).x;
            assert!(
                (g + m.gravity_m_per_s2 * x_com).abs() < 1e-9,
                "{g} vs {}",
                -9.81 * x_com
            );
        }
    }

    #[test]
    fn integral_of_motion_stays_zero_along_the_reduced_dynamics() {
        // A motion generator Phi(phi) = 0.4 - 1.5 phi (the swing leg swings as the body
        // tips); integrate eq. 2.28 with RK4 and evaluate eq. 2.29 along the way.
        let m = model();
        let gen = |phi: f64| (0.4 - 1.5 * phi, -1.5, 0.0);
        let coeffs = |phi: f64| m.reduced_coefficients(phi, gen(phi));
        let acc = |phi: f64, w: f64| {
            let (a, b, g) = coeffs(phi);
            -(b * w * w + g) / a
        };
        let (phi0, w0) = (0.05, 0.3);
        let (mut phi, mut w) = (phi0, w0);
        let h = 1e-4;
        for step in 0..3000 {
            let (k1p, k1w) = (w, acc(phi, w));
            let (k2p, k2w) = (
                w + 0.5 * h * k1w,
                acc(phi + 0.5 * h * k1p, w + 0.5 * h * k1w),
            );
            let (k3p, k3w) = (
                w + 0.5 * h * k2w,
                acc(phi + 0.5 * h * k2p, w + 0.5 * h * k2w),
            );
            let (k4p, k4w) = (w + h * k3w, acc(phi + h * k3p, w + h * k3w));
            phi += h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p);
            w += h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w);
            if step % 500 == 499 {
                let i = integral_of_motion(coeffs, phi0, w0, phi, w, 200);
                // RK4 and Simpson errors are ~1e-10 here; 1e-6 leaves room for the central
                // differences inside beta.
                assert!(
                    i.abs() < 1e-6 * w.abs().max(1.0).powi(2),
                    "step {step}: I = {i}"
                );
            }
        }
        // A wrong state (the same angle, 10% more speed) is detected.
        let wrong = integral_of_motion(coeffs, phi0, w0, phi, 1.1 * w, 200);
        assert!(wrong.abs() > 1e-3);
    }
}
