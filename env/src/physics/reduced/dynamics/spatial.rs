//! Spatial algebra: spatial inertias and the rotations the tree is built from.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Vector3};

/// Mass, first mass moment and rotational inertia of a body about its frame's origin, in
/// that frame: the 10 parameters of a spatial inertia.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    /// Mass, kg.
    pub mass_kg: f64,
    /// First moment `m c` (c: centre of mass), kg m.
    pub first_moment_kg_m: Vector3<f64>,
    /// Rotational inertia about the frame origin, kg m^2.
    pub inertia_about_origin_kg_m2: Matrix3<f64>,
}

impl SpatialInertia {
    pub(super) const ZERO: Self = Self {
        mass_kg: 0.0,
        first_moment_kg_m: Vector3::new(0.0, 0.0, 0.0),
        inertia_about_origin_kg_m2: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass, centre of mass and the rotational inertia about the centre of mass.
    pub fn from_com(mass_kg: f64, com: Vector3<f64>, inertia_about_com: Matrix3<f64>) -> Self {
        let shift = mass_kg * (com.norm_squared() * Matrix3::identity() - com * com.transpose());
        Self {
            mass_kg,
            first_moment_kg_m: mass_kg * com,
            inertia_about_origin_kg_m2: inertia_about_com + shift,
        }
    }

    /// Momentum (angular about the origin, linear) of motion `(w, v)`.
    #[inline]
    pub(super) fn apply(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let h = &self.first_moment_kg_m;
        (
            self.inertia_about_origin_kg_m2 * w + h.cross(v),
            self.mass_kg * v - h.cross(w),
        )
    }

    /// Rotational inertia about the centre of mass, kg m^2.
    pub fn inertia_about_com(&self) -> Matrix3<f64> {
        let c = self.first_moment_kg_m / self.mass_kg;
        self.inertia_about_origin_kg_m2
            - self.mass_kg * (c.norm_squared() * Matrix3::identity() - c * c.transpose())
    }

    pub(super) fn add(&mut self, other: &Self) {
        self.mass_kg += other.mass_kg;
        self.first_moment_kg_m += other.first_moment_kg_m;
        self.inertia_about_origin_kg_m2 += other.inertia_about_origin_kg_m2;
    }
}

/// `R diag(d) R^T`, computed as a symmetric matrix.
#[inline]
pub(super) fn rotate_diagonal(r: &Matrix3<f64>, d: &Vector3<f64>) -> Matrix3<f64> {
    let mut out = Matrix3::zeros();
    for i in 0..3 {
        for j in i..3 {
            let v = r[(i, 0)] * d[0] * r[(j, 0)]
                + r[(i, 1)] * d[1] * r[(j, 1)]
                + r[(i, 2)] * d[2] * r[(j, 2)];
            out[(i, j)] = v;
            out[(j, i)] = v;
        }
    }
    out
}

pub(super) fn axis_rotation(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    // Joint axes are coordinate axes (z or y): closed forms, no Rodrigues.
    let (s, c) = angle.sin_cos();
    if axis.z.abs() > 0.5 {
        let s = s * axis.z.signum();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    } else if axis.y.abs() > 0.5 {
        let s = s * axis.y.signum();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    } else {
        let s = s * axis.x.signum();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }
}
