//! Strain rate of a cell by the divergence theorem (paper eq. 5, §3 steps 4 and
//! 13; Fig. 1b): ∂u_i/∂x_j = (1/A) Σ_p u_{p,i} C_{p,j}, evaluated with the
//! time-centred velocities on the time-centred geometry, and the volumetric rate
//! from the volume change itself so that the deviatoric split is consistent with
//! the density update (Wilkins 1999 §3.4: in axisymmetric geometry the hoop rate
//! is V̇/V − ε̇_rr − ε̇_zz).

use super::volume::{corner_vectors, quad_area};
use crate::material::StrainRate;

/// Strain rate of one cell over a step.
///
/// `x`, `y` are the time-centred node positions, `u`, `v` the time-centred
/// velocities, and `vol_rate` the volumetric rate (V_new − V_old)/(Δt V_half).
#[inline(always)]
pub fn strain_rate(
    x: &[f64; 4],
    y: &[f64; 4],
    u: &[f64; 4],
    v: &[f64; 4],
    vol_rate: f64,
) -> StrainRate {
    let c = corner_vectors(x, y);
    let inv_a = 1.0 / quad_area(x, y);
    let (mut dudx, mut dudy, mut dvdx, mut dvdy) = (0.0, 0.0, 0.0, 0.0);
    for p in 0..4 {
        dudx += u[p] * c[p][0];
        dudy += u[p] * c[p][1];
        dvdx += v[p] * c[p][0];
        dvdy += v[p] * c[p][1];
    }
    StrainRate {
        xx: dudx * inv_a,
        yy: dvdy * inv_a,
        xy: 0.5 * (dudy + dvdx) * inv_a,
        vol: vol_rate,
        spin: 0.5 * (dvdx - dudy) * inv_a,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_rotation_has_spin_and_no_strain() {
        let x = [0.0, 1.0, 1.1, 0.1];
        let y = [0.0, 0.1, 1.0, 0.9];
        let w = 0.3;
        let u = [0, 1, 2, 3].map(|k| -w * y[k]);
        let v = [0, 1, 2, 3].map(|k| w * x[k]);
        let r = strain_rate(&x, &y, &u, &v, 0.0);
        assert!(r.xx.abs() < 1e-15 && r.yy.abs() < 1e-15 && r.xy.abs() < 1e-15);
        assert!((r.spin - w).abs() < 1e-15);
    }

    #[test]
    fn simple_shear() {
        let x = [0.0, 1.0, 1.0, 0.0];
        let y = [0.0, 0.0, 1.0, 1.0];
        let g = 0.2;
        let u = [0, 1, 2, 3].map(|k| g * y[k]);
        let v = [0.0; 4];
        let r = strain_rate(&x, &y, &u, &v, 0.0);
        assert!((r.xy - 0.1).abs() < 1e-15 && (r.spin + 0.1).abs() < 1e-15);
    }
}
