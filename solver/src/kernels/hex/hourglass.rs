//! Hourglass control for hexahedra (paper §3, "a kinematic hourglass filter
//! [11]"), in the viscous form of Flanagan & Belytschko, Int. J. Numer.
//! Methods Eng. 17 (1981) 679–706, §3.
//!
//! The one-point hexahedron sees a velocity field only through its mean
//! gradient, so four modes of the eight corner values per component pass
//! unseen: with s_d = ±1 the sign of corner a's offset along d, the
//! hourglass base vectors are Γ¹ = s₁s₂, Γ² = s₀s₂, Γ³ = s₀s₁ and
//! Γ⁴ = s₀s₁s₂. The Flanagan–Belytschko vectors
//! γ^α_a = Γ^α_a − (Σ_b Γ^α_b x_b) · B_a / V are orthogonal to every linear
//! field, so the rates h^α = Σ_a γ^α_a u_a measure only the hourglass part,
//! and the corner forces f_a = −κ ρ c V^{2/3} / 8 · Σ_α h^α γ^α_a resist it
//! without touching rigid motion or uniform strain. Their work
//! Σ_a f_a·u_a = −κ ρ c V^{2/3}/8 Σ_α |h^α|² ≤ 0 is dissipation, which the
//! compatible energy update turns into internal energy. In 2D the same
//! construction with the one mode s₀s₁ and √A is the quadrilateral's filter.

use super::geometry::Hex;

/// The four hourglass base vectors, corner by corner.
const GAMMA: [[f64; 8]; 4] = {
    let mut g = [[0.0; 8]; 4];
    let mut a = 0;
    while a < 8 {
        let s0 = if a & 1 == 0 { -1.0 } else { 1.0 };
        let s1 = if a & 2 == 0 { -1.0 } else { 1.0 };
        let s2 = if a & 4 == 0 { -1.0 } else { 1.0 };
        g[0][a] = s1 * s2;
        g[1][a] = s0 * s2;
        g[2][a] = s0 * s1;
        g[3][a] = s0 * s1 * s2;
        a += 1;
    }
    g
};

/// Hourglass corner forces of one cell (corner order of
/// [`super::geometry`]), from its corners `p`, corner vectors `b`, volume
/// `v`, corner velocities `u`, density and sound speed.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn cell_hourglass(
    kappa: f64,
    p: &Hex,
    b: &[[f64; 3]; 8],
    v: f64,
    u: &[[f64; 3]; 8],
    rho: f64,
    c: f64,
) -> [[f64; 3]; 8] {
    let mut f = [[0.0; 3]; 8];
    if kappa == 0.0 {
        return f;
    }
    let inv_v = 1.0 / v;
    let coef = -kappa * rho * c * v.abs().cbrt().powi(2) / 8.0;
    for gamma in &GAMMA {
        // Γ · x per component, relative to corner 0 (Σ Γ = 0).
        let mut gx = [0.0; 3];
        for a in 1..8 {
            for d in 0..3 {
                gx[d] += gamma[a] * (p[a][d] - p[0][d]);
            }
        }
        let mut g = [0.0; 8];
        let mut h = [0.0; 3];
        for a in 0..8 {
            g[a] = gamma[a] - (gx[0] * b[a][0] + gx[1] * b[a][1] + gx[2] * b[a][2]) * inv_v;
            for d in 0..3 {
                h[d] += g[a] * u[a][d];
            }
        }
        for a in 0..8 {
            for d in 0..3 {
                f[a][d] += coef * h[d] * g[a];
            }
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::super::geometry::{corner_vectors, tests::mapped};
    use super::*;

    fn cell() -> Hex {
        mapped(|o| {
            [
                0.1 + 1.2 * o[0] + 0.1 * o[1] * o[2],
                0.9 * o[1] - 0.05 * o[0] * o[2],
                1.1 * o[2] + 0.07 * o[0] * o[1],
            ]
        })
    }

    fn hg(p: &Hex, u: &[[f64; 3]; 8]) -> [[f64; 3]; 8] {
        let (b, v) = corner_vectors(p);
        cell_hourglass(0.1, p, &b, v, u, 2.0, 0.5)
    }

    #[test]
    fn no_force_for_linear_velocity_fields() {
        let p = cell();
        let u = p.map(|x| {
            [
                0.4 + 0.7 * x[0] - 0.2 * x[1] + 0.3 * x[2],
                -0.3 + 0.1 * x[0] + 0.9 * x[1],
                0.2 - 0.5 * x[2] + 0.4 * x[1],
            ]
        });
        let f = hg(&p, &u);
        assert!(f.iter().flatten().all(|g| g.abs() < 1e-15), "{f:?}");
    }

    #[test]
    fn resists_and_dissipates_each_hourglass_mode() {
        let p = cell();
        for (m, gamma) in GAMMA.iter().enumerate() {
            let u: [[f64; 3]; 8] = std::array::from_fn(|a| [gamma[a], 0.5 * gamma[a], 0.0]);
            let f = hg(&p, &u);
            let work: f64 = (0..8)
                .map(|a| (0..3).map(|d| f[a][d] * u[a][d]).sum::<f64>())
                .sum();
            assert!(work < -1e-3, "mode {m}: {work}");
            for d in 0..3 {
                let s: f64 = (0..8).map(|a| f[a][d]).sum();
                assert!(s.abs() < 1e-15, "momentum, mode {m}");
            }
        }
    }
}
