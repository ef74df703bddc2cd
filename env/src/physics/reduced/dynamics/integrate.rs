//! Integration of the platform pose on SE(3).

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// Integrates the platform pose over `dt` with constant body velocity `(v, w)` (the SE(3)
/// exponential, as Pinocchio's `integrate`).
pub fn integrate_base(
    world_from_base: &Isometry3<f64>,
    lin: &Vector3<f64>,
    ang: &Vector3<f64>,
    dt: f64,
) -> Isometry3<f64> {
    let phi = ang * dt;
    let rho = lin * dt;
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let phix = phi.cross_matrix();
    // V(phi) = I + (1 - cos)/th^2 [phi] + (th - sin)/th^3 [phi]^2, with series near zero.
    let (b, c) = if theta < 1e-4 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    let vmat = Matrix3::identity() + b * phix + c * phix * phix;
    let step = Isometry3::from_parts(
        Translation3::from(vmat * rho),
        UnitQuaternion::from_scaled_axis(phi),
    );
    let mut out = world_from_base * step;
    out.rotation.renormalize_fast();
    out
}
