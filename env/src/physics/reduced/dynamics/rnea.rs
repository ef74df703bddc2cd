//! The recursive Newton-Euler algorithm: inverse dynamics and the bias `h(q, v)`.

#![allow(clippy::needless_range_loop)]

use crate::robot::NUM_LINKS;
use nalgebra::Vector3;

use super::*;

impl TreeModel {
    /// Recursive Newton-Euler: the generalised force that produces acceleration `a` at
    /// velocity `v` (gravity included, external forces excluded). With `a = 0` this is the
    /// bias `h(q, v)`.
    pub fn inverse_dynamics(&self, kin: &Kinematics, v: &VecV, a: &VecV) -> VecV {
        // Gravity enters as an upward acceleration of the base (Featherstone's trick).
        let g_up = kin.world_rot[0].transpose() * Vector3::new(0.0, 0.0, self.gravity_m_per_s2);
        let mut acc_w = [Vector3::zeros(); NUM_LINKS];
        let mut acc_v = [Vector3::zeros(); NUM_LINKS];
        acc_w[0] = Vector3::new(a[3], a[4], a[5]);
        acc_v[0] = Vector3::new(a[0], a[1], a[2]) + g_up;
        let mut f_n = [Vector3::zeros(); NUM_LINKS];
        let mut f_f = [Vector3::zeros(); NUM_LINKS];
        // Velocities from `v` (not the kinematics' own), so the bias can be evaluated at any
        // velocity for the same configuration.
        let mut vel_w = [Vector3::zeros(); NUM_LINKS];
        let mut vel_v = [Vector3::zeros(); NUM_LINKS];
        vel_v[0] = Vector3::new(v[0], v[1], v[2]);
        vel_w[0] = Vector3::new(v[3], v[4], v[5]);
        for link in 0..NUM_LINKS {
            if link > 0 {
                let j = link - 1;
                let parent = parent_of(link);
                let axis = &kin.axis_in_base[j];
                vel_w[link] = vel_w[parent] + axis * v[6 + j];
                vel_v[link] = vel_v[parent] + kin.base_pos[link].cross(axis) * v[6 + j];
            }
            let (w, lv) = (vel_w[link], vel_v[link]);
            if link > 0 {
                let j = link - 1;
                let parent = parent_of(link);
                let axis = &kin.axis_in_base[j];
                let s_lin = kin.base_pos[link].cross(axis);
                let (qd, qdd) = (v[6 + j], a[6 + j]);
                // a_i = a_p + S qdd + V_i x S qd.
                let (sw, sv) = (axis * qd, s_lin * qd);
                acc_w[link] = acc_w[parent] + axis * qdd + w.cross(&sw);
                acc_v[link] = acc_v[parent] + s_lin * qdd + w.cross(&sv) + lv.cross(&sw);
            }
            let inertia = &kin.inertia_in_base[link];
            let (ia_n, ia_f) = inertia.apply(&acc_w[link], &acc_v[link]);
            let (iv_n, iv_f) = inertia.apply(&w, &lv);
            f_n[link] = ia_n + w.cross(&iv_n) + lv.cross(&iv_f);
            f_f[link] = ia_f + w.cross(&iv_f);
        }
        let mut tau = VecV::zeros();
        for link in (1..NUM_LINKS).rev() {
            let j = link - 1;
            let axis = &kin.axis_in_base[j];
            tau[6 + j] = axis.dot(&f_n[link])
                + kin.base_pos[link].cross(axis).dot(&f_f[link])
                + self.armature_kg_m2[j] * a[6 + j];
            let parent = parent_of(link);
            let (n, f) = (f_n[link], f_f[link]);
            f_n[parent] += n;
            f_f[parent] += f;
        }
        tau.fixed_rows_mut::<3>(0).copy_from(&f_f[0]);
        tau.fixed_rows_mut::<3>(3).copy_from(&f_n[0]);
        tau
    }
}
