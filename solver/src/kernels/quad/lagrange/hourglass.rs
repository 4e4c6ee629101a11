//! Hourglass control (paper §3, "a kinematic hourglass filter is added to
//! control hourglass instabilities [11]") in the viscous form of Flanagan &
//! Belytschko, Int. J. Numer. Methods Eng. 17 (1981) 679–706, eq. (2.47)–(2.55),
//! 2D version.
//!
//! The single-point quadrilateral cannot see the hourglass mode Γ = (1, −1, 1, −1)
//! of its velocity field. The Flanagan–Belytschko vector
//! γ_p = Γ_p − (Γ·x) C_{p,x}/A − (Γ·y) C_{p,y}/A is orthogonal to every linear
//! velocity field, so the rate h = ¼ Σ γ_p u_p measures only the hourglass part,
//! and the corner forces f_p = −κ ρ c √A h γ_p resist it without touching
//! rigid motion or uniform strain. Their work Σ f_p·u_p = −4κρc√A |h|² ≤ 0 is
//! dissipation, which the compatible energy update puts into internal energy.

/// Hourglass forces of one cell (corner order SW, SE, NE, NW), given its corner
/// vectors `cv` and area `a`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn cell_hourglass(
    kappa: f64,
    x: &[f64; 4],
    y: &[f64; 4],
    u: &[f64; 4],
    v: &[f64; 4],
    cv: &[[f64; 2]; 4],
    a: f64,
    rho: f64,
    c: f64,
) -> [f64; 8] {
    const GAMMA: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
    let gx = x[0] - x[1] + x[2] - x[3];
    let gy = y[0] - y[1] + y[2] - y[3];
    let inv_a = 1.0 / a;
    let mut g = [0.0; 4];
    let (mut hu, mut hv) = (0.0, 0.0);
    for p in 0..4 {
        g[p] = GAMMA[p] - (gx * cv[p][0] + gy * cv[p][1]) * inv_a;
        hu += g[p] * u[p];
        hv += g[p] * v[p];
    }
    let coef = -kappa * rho * c * a.abs().sqrt() * 0.25;
    let mut f = [0.0; 8];
    for p in 0..4 {
        f[2 * p] = coef * hu * g[p];
        f[2 * p + 1] = coef * hv * g[p];
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::quad::lagrange::volume::{corner_vectors, quad_area};

    fn hg(x: &[f64; 4], y: &[f64; 4], u: &[f64; 4], v: &[f64; 4]) -> [f64; 8] {
        cell_hourglass(
            0.1,
            x,
            y,
            u,
            v,
            &corner_vectors(x, y),
            quad_area(x, y),
            2.0,
            0.5,
        )
    }

    fn quad() -> ([f64; 4], [f64; 4]) {
        ([0.0, 1.2, 1.0, -0.1], [0.0, 0.1, 0.9, 1.1])
    }

    #[test]
    fn no_force_for_linear_velocity_fields() {
        let (x, y) = quad();
        let u = [0, 1, 2, 3].map(|k| 0.4 + 0.7 * x[k] - 0.2 * y[k]);
        let v = [0, 1, 2, 3].map(|k| -0.3 + 0.1 * x[k] + 0.9 * y[k]);
        let f = hg(&x, &y, &u, &v);
        assert!(f.iter().all(|g| g.abs() < 1e-15), "{f:?}");
    }

    #[test]
    fn resists_and_dissipates_the_hourglass_mode() {
        let (x, y) = quad();
        let u = [1.0, -1.0, 1.0, -1.0];
        let v = [0.0; 4];
        let f = hg(&x, &y, &u, &v);
        let work: f64 = (0..4).map(|p| f[2 * p] * u[p] + f[2 * p + 1] * v[p]).sum();
        assert!(work < 0.0);
        // Momentum: the forces sum to zero.
        let sx: f64 = (0..4).map(|p| f[2 * p]).sum();
        assert!(sx.abs() < 1e-15);
    }
}
