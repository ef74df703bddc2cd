//! The mass matrix factored by its block structure (platform block, three leg blocks).

#![allow(clippy::needless_range_loop)]

use crate::robot::{NUM_JOINTS, NUM_LEGS};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::*;

/// `M` (plus optional extra joint-diagonal terms) factored by its block structure.
#[derive(Clone, Debug)]
pub struct MassFactor {
    /// Inverses of the three 3x3 leg blocks `D_l`.
    pub(super) leg_inv: [Matrix3<f64>; NUM_LEGS],
    /// Platform-leg coupling blocks `B_l` (6x3).
    pub(super) coupling: [SMatrix<f64, 6, 3>; NUM_LEGS],
    /// `B_l D_l^-1`.
    pub(super) coupling_dinv: [SMatrix<f64, 6, 3>; NUM_LEGS],
    /// Lower Cholesky factor `L` of the platform Schur complement `S = L L^T`.
    pub(super) schur_l: nalgebra::Matrix6<f64>,
    /// Reciprocals of `L`'s diagonal.
    pub(super) schur_inv_diag: [f64; 6],
}

/// Inverse of a symmetric positive-definite 3x3 matrix (None if it is not).
pub(super) fn spd3_inverse(d: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (a, b, c) = (d[(0, 0)], d[(0, 1)], d[(0, 2)]);
    let (e, f, i) = (d[(1, 1)], d[(1, 2)], d[(2, 2)]);
    let c00 = e * i - f * f;
    let c01 = c * f - b * i;
    let c02 = b * f - c * e;
    let det = a * c00 + b * c01 + c * c02;
    // Sylvester's criterion.
    if !(a > 0.0 && a * e - b * b > 0.0 && det > 0.0) {
        return None;
    }
    let c11 = a * i - c * c;
    let c12 = b * c - a * f;
    let c22 = a * e - b * b;
    let inv_det = 1.0 / det;
    Some(Matrix3::new(c00, c01, c02, c01, c11, c12, c02, c12, c22) * inv_det)
}

impl MassFactor {
    /// Factors `m + diag(0, joint_extra)`; None when not positive definite (a broken model
    /// or state).
    pub fn new(m: &MatV, joint_extra: &[f64; NUM_JOINTS]) -> Option<Self> {
        let mut schur = m.fixed_view::<6, 6>(0, 0).into_owned();
        let mut leg_inv = [Matrix3::zeros(); NUM_LEGS];
        let mut coupling = [SMatrix::<f64, 6, 3>::zeros(); NUM_LEGS];
        let mut coupling_dinv = [SMatrix::<f64, 6, 3>::zeros(); NUM_LEGS];
        for leg in 0..NUM_LEGS {
            let o = 6 + 3 * leg;
            let mut d = m.fixed_view::<3, 3>(o, o).into_owned();
            for k in 0..3 {
                d[(k, k)] += joint_extra[3 * leg + k];
            }
            let inv = spd3_inverse(&d)?;
            let b = m.fixed_view::<6, 3>(0, o).into_owned();
            let bd = b * inv;
            schur -= bd * b.transpose();
            leg_inv[leg] = inv;
            coupling[leg] = b;
            coupling_dinv[leg] = bd;
        }
        let mut l = nalgebra::Matrix6::zeros();
        let mut inv_diag = [0.0; 6];
        for j in 0..6 {
            let mut d = schur[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            let d = d.sqrt();
            l[(j, j)] = d;
            inv_diag[j] = 1.0 / d;
            for i in j + 1..6 {
                let mut s = schur[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = s * inv_diag[j];
            }
        }
        Some(Self {
            leg_inv,
            coupling,
            coupling_dinv,
            schur_l: l,
            schur_inv_diag: inv_diag,
        })
    }

    /// `L^-1 y` for the Schur factor `S = L L^T` (so `y^T S^-1 z = (L^-1 y) . (L^-1 z)`).
    pub fn schur_forward(&self, y: &SVector<f64, 6>) -> SVector<f64, 6> {
        let mut x = *y;
        for i in 0..6 {
            let mut s = x[i];
            for k in 0..i {
                s -= self.schur_l[(i, k)] * x[k];
            }
            x[i] = s * self.schur_inv_diag[i];
        }
        x
    }

    /// [`Self::schur_forward`] on many vectors in place, interleaved so the substitutions'
    /// dependency chains overlap.
    pub fn schur_forward_many(&self, ys: &mut [SVector<f64, 6>]) {
        for i in 0..6 {
            let inv = self.schur_inv_diag[i];
            for y in ys.iter_mut() {
                let mut s = y[i];
                for k in 0..i {
                    s -= self.schur_l[(i, k)] * y[k];
                }
                y[i] = s * inv;
            }
        }
    }

    pub(super) fn schur_backward(&self, y: &SVector<f64, 6>) -> SVector<f64, 6> {
        let mut x = *y;
        for i in (0..6).rev() {
            let mut s = x[i];
            for k in i + 1..6 {
                s -= self.schur_l[(k, i)] * x[k];
            }
            x[i] = s * self.schur_inv_diag[i];
        }
        x
    }

    /// Inverse of leg `leg`'s 3x3 joint block `D_l`.
    pub fn leg_inv(&self, leg: usize) -> &Matrix3<f64> {
        &self.leg_inv[leg]
    }

    /// Platform-leg coupling block `B_l` (6x3) of leg `leg`.
    pub fn coupling(&self, leg: usize) -> &SMatrix<f64, 6, 3> {
        &self.coupling[leg]
    }

    /// Solves `S x = y` with the platform Schur complement `S = A - sum B D^-1 B^T`.
    pub fn schur_solve(&self, y: &SVector<f64, 6>) -> SVector<f64, 6> {
        self.schur_backward(&self.schur_forward(y))
    }

    /// Solves `M x = y`.
    pub fn solve(&self, y: &VecV) -> VecV {
        let mut rhs_b = y.fixed_rows::<6>(0).into_owned();
        let mut dinv_y = [Vector3::zeros(); NUM_LEGS];
        for leg in 0..NUM_LEGS {
            let yl = y.fixed_rows::<3>(6 + 3 * leg).into_owned();
            dinv_y[leg] = self.leg_inv[leg] * yl;
            rhs_b -= self.coupling[leg] * dinv_y[leg];
        }
        let xb = self.schur_solve(&rhs_b);
        let mut x = VecV::zeros();
        x.fixed_rows_mut::<6>(0).copy_from(&xb);
        for leg in 0..NUM_LEGS {
            // D^-1 (y_l - B^T x_b) = D^-1 y_l - (B D^-1)^T x_b, D symmetric.
            let xl = dinv_y[leg] - self.coupling_dinv[leg].transpose() * xb;
            x.fixed_rows_mut::<3>(6 + 3 * leg).copy_from(&xl);
        }
        x
    }
}
