//! The composite-rigid-body algorithm: the mass matrix `M(q)`.

#![allow(clippy::needless_range_loop)]

use crate::robot::{NUM_LEGS, NUM_LINKS};

use super::*;

impl TreeModel {
    /// Composite-rigid-body algorithm: the mass matrix `M(q)` (armature included).
    pub fn mass_matrix(&self, kin: &Kinematics) -> MatV {
        let mut m = MatV::zeros();
        self.mass_matrix_into(kin, &mut m);
        m
    }

    /// [`Self::mass_matrix`] into `m`, whose zero blocks (between legs) must already be zero.
    pub fn mass_matrix_into(&self, kin: &Kinematics, m: &mut MatV) {
        // Composite inertias: a leg's links are consecutive, so accumulate per leg.
        let mut composite = [SpatialInertia::ZERO; NUM_LINKS];
        composite[0] = kin.inertia_in_base[0];
        for leg in 0..NUM_LEGS {
            let shank = 3 + 3 * leg;
            composite[shank] = kin.inertia_in_base[shank];
            for link in (shank - 2..shank).rev() {
                composite[link] = kin.inertia_in_base[link];
                let c = composite[link + 1];
                composite[link].add(&c);
            }
            let c = composite[shank - 2];
            composite[0].add(&c);
        }
        for link in 1..NUM_LINKS {
            let j = link - 1;
            let axis = &kin.axis_in_base[j];
            let s_lin = kin.base_pos[link].cross(axis);
            let (f_n, f_f) = composite[link].apply(axis, &s_lin);
            m[(6 + j, 6 + j)] = axis.dot(&f_n) + s_lin.dot(&f_f) + self.armature_kg_m2[j];
            let mut body = parent_of(link);
            while body > 0 {
                let jb = body - 1;
                let ab = &kin.axis_in_base[jb];
                let value = ab.dot(&f_n) + kin.base_pos[body].cross(ab).dot(&f_f);
                m[(6 + jb, 6 + j)] = value;
                m[(6 + j, 6 + jb)] = value;
                body = parent_of(body);
            }
            for k in 0..3 {
                m[(k, 6 + j)] = f_f[k];
                m[(6 + j, k)] = f_f[k];
                m[(3 + k, 6 + j)] = f_n[k];
                m[(6 + j, 3 + k)] = f_n[k];
            }
        }
        let c0 = &composite[0];
        let hx = c0.first_moment_kg_m.cross_matrix();
        for r in 0..3 {
            m[(r, r)] = c0.mass_kg;
            for c in 0..3 {
                m[(r, 3 + c)] = -hx[(r, c)];
                m[(3 + r, c)] = hx[(r, c)];
                m[(3 + r, 3 + c)] = c0.inertia_about_origin_kg_m2[(r, c)];
            }
        }
    }
}
