//! The deviatoric stress in three dimensions (paper eq. 3, 7 and 8 with all
//! six components): storage, the Jaumann rotation by the spin, the elastic
//! trial of Hooke's law, and the von Mises measures the radial return
//! ([`super::strength::radial_return`], shared with 2D) needs.
//!
//! Five components are stored; s_zz = −(s_xx + s_yy) by tracelessness, as
//! the 2D deviator stores three.

use super::strength::DeviatorTensor;

/// Deviatoric stress (s_xx, s_yy, s_xy, s_yz, s_zx); s_zz = −(s_xx + s_yy).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Deviator3 {
    /// s_xx.
    pub xx: f64,
    /// s_yy.
    pub yy: f64,
    /// s_xy.
    pub xy: f64,
    /// s_yz.
    pub yz: f64,
    /// s_zx.
    pub zx: f64,
}

impl Deviator3 {
    /// s_zz, from tracelessness.
    #[inline(always)]
    pub fn zz(&self) -> f64 {
        -(self.xx + self.yy)
    }

    /// s : s (the paper's 2J).
    #[inline(always)]
    pub fn contract(&self) -> f64 {
        let zz = self.zz();
        self.xx * self.xx
            + self.yy * self.yy
            + zz * zz
            + 2.0 * (self.xy * self.xy + self.yz * self.yz + self.zx * self.zx)
    }

    /// von Mises equivalent stress √(3/2 s:s).
    #[inline(always)]
    pub fn von_mises(&self) -> f64 {
        (1.5 * self.contract()).sqrt()
    }

    /// The full symmetric matrix.
    #[inline(always)]
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        [
            [self.xx, self.xy, self.zx],
            [self.xy, self.yy, self.yz],
            [self.zx, self.yz, self.zz()],
        ]
    }

    /// The deviator of a symmetric matrix's upper triangle (the diagonal's
    /// mean removed; s_zz then follows from the other two).
    #[inline(always)]
    pub fn from_matrix(m: &[[f64; 3]; 3]) -> Self {
        let mean = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
        Self {
            xx: m[0][0] - mean,
            yy: m[1][1] - mean,
            xy: m[0][1],
            yz: m[1][2],
            zx: m[0][2],
        }
    }

    /// The Jaumann correction over a step: s' = R s Rᵀ with the
    /// Hughes–Winget rotation R = (I − ½ΔtW)⁻¹(I + ½ΔtW) of the spin W,
    /// given `a` = ½Δt ω (ω the spin's axial vector, W v = ω × v). In
    /// closed form R = I + 2/(1 + |a|²) (A + A²) with A v = a × v: exactly
    /// orthogonal, a rotation by 2 atan|a| about a (the 2D rule about z).
    #[inline(always)]
    pub fn jaumann(&self, a: [f64; 3]) -> Self {
        if a == [0.0; 3] {
            return *self;
        }
        let k = 2.0 / (1.0 + a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        let am = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]];
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let a2: f64 = (0..3).map(|l| am[i][l] * am[l][j]).sum();
                r[i][j] = if i == j { 1.0 } else { 0.0 } + k * (am[i][j] + a2);
            }
        }
        let s = self.matrix();
        // R s, then (R s) Rᵀ; only the upper triangle is kept.
        let mut rs = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                rs[i][j] = r[i][0] * s[0][j] + r[i][1] * s[1][j] + r[i][2] * s[2][j];
            }
        }
        let at = |i: usize, j: usize| rs[i][0] * r[j][0] + rs[i][1] * r[j][1] + rs[i][2] * r[j][2];
        Self {
            xx: at(0, 0),
            yy: at(1, 1),
            xy: at(0, 1),
            yz: at(1, 2),
            zx: at(0, 2),
        }
    }

    /// Every component times `f`.
    #[inline(always)]
    pub fn scaled(&self, f: f64) -> Self {
        Self {
            xx: self.xx * f,
            yy: self.yy * f,
            xy: self.xy * f,
            yz: self.yz * f,
            zx: self.zx * f,
        }
    }
}

impl DeviatorTensor for Deviator3 {
    #[inline(always)]
    fn equivalent_stress(&self) -> f64 {
        self.von_mises()
    }
    #[inline(always)]
    fn times(&self, f: f64) -> Self {
        self.scaled(f)
    }
}

/// The strain rate of a cell in 3D: the deviatoric part of the symmetric
/// velocity gradient and the spin's axial vector.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Rate3 {
    /// ė' = sym ∇u − ⅓ tr(∇u) I, as a deviator.
    pub dev: Deviator3,
    /// ω with W v = ω × v, W = skew ∇u.
    pub spin: [f64; 3],
}

impl Rate3 {
    /// From the velocity gradient g[i][j] = ∂u_i/∂x_j (eq. 5).
    #[inline(always)]
    pub fn from_gradient(g: &[[f64; 3]; 3]) -> Self {
        let sym = |i: usize, j: usize| 0.5 * (g[i][j] + g[j][i]);
        let mean = (g[0][0] + g[1][1] + g[2][2]) / 3.0;
        Self {
            dev: Deviator3 {
                xx: g[0][0] - mean,
                yy: g[1][1] - mean,
                xy: sym(0, 1),
                yz: sym(1, 2),
                zx: sym(0, 2),
            },
            spin: [
                0.5 * (g[2][1] - g[1][2]),
                0.5 * (g[0][2] - g[2][0]),
                0.5 * (g[1][0] - g[0][1]),
            ],
        }
    }

    /// Equivalent (von Mises) deviatoric strain rate √(2/3 ė':ė').
    #[inline(always)]
    pub fn equivalent(&self) -> f64 {
        (2.0 / 3.0 * self.dev.contract()).sqrt()
    }
}

/// The elastic trial deviator of eq. (7) in 3D: s rotated by the spin over
/// the step (Jaumann, Hughes–Winget) plus 2G Δt ė', with `g2dt` = 2G Δt.
#[inline(always)]
pub fn trial_deviator3(s_old: Deviator3, rate: &Rate3, g2dt: f64, dt: f64) -> Deviator3 {
    let rot = s_old.jaumann(rate.spin.map(|w| 0.5 * dt * w));
    let e = rate.dev;
    Deviator3 {
        xx: rot.xx + g2dt * e.xx,
        yy: rot.yy + g2dt * e.yy,
        xy: rot.xy + g2dt * e.xy,
        yz: rot.yz + g2dt * e.yz,
        zx: rot.zx + g2dt * e.zx,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::strength::{Deviator, FlowStress, PowerLaw, radial_return};
    use nalgebra::{Matrix3, Rotation3, Vector3};

    fn s() -> Deviator3 {
        Deviator3 {
            xx: 0.3,
            yy: -0.1,
            xy: 0.05,
            yz: -0.2,
            zx: 0.12,
        }
    }

    fn mat(d: &Deviator3) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| d.matrix()[i][j])
    }

    #[test]
    fn the_jaumann_rotation_is_the_rotation_by_twice_atan_about_the_spin() {
        for a in [[0.01, -0.02, 0.03], [0.4, 0.1, -0.7], [0.0, 0.0, 0.25]] {
            let got = s().jaumann(a);
            let av = Vector3::from(a);
            let theta = 2.0 * av.norm().atan();
            let r = Rotation3::from_scaled_axis(av.normalize() * theta);
            let want = r.matrix() * mat(&s()) * r.matrix().transpose();
            let g = mat(&got);
            assert!((g - want).abs().max() < 1e-15, "{a:?}: {g} vs {want}");
            // A rotation keeps every invariant.
            assert!((got.von_mises() - s().von_mises()).abs() < 1e-15);
        }
    }

    #[test]
    fn spin_about_z_is_the_2d_rotation() {
        let d2 = Deviator {
            xx: 0.3,
            yy: -0.1,
            xy: 0.05,
        };
        let d3 = Deviator3 {
            xx: 0.3,
            yy: -0.1,
            xy: 0.05,
            yz: 0.0,
            zx: 0.0,
        };
        let (omega, dt) = (0.7, 0.3);
        let r2 = d2.jaumann(omega * dt);
        let r3 = d3.jaumann([0.0, 0.0, 0.5 * dt * omega]);
        for (a, b) in [(r2.xx, r3.xx), (r2.yy, r3.yy), (r2.xy, r3.xy)] {
            assert!((a - b).abs() < 1e-16, "{a} vs {b}");
        }
        assert!(r3.yz.abs() < 1e-17 && r3.zx.abs() < 1e-17);
    }

    #[test]
    fn the_rate_of_a_rigid_rotation_is_pure_spin() {
        // u = ω × x for ω = (0.1, −0.3, 0.2): ∇u = skew(ω).
        let w = [0.1, -0.3, 0.2];
        let g = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
        let r = Rate3::from_gradient(&g);
        assert_eq!(r.dev, Deviator3::default());
        assert_eq!(r.spin, w);
        // A uniaxial stretch has the equivalent rate of its stretch.
        let r = Rate3::from_gradient(&[[0.6, 0.0, 0.0], [0.0, -0.3, 0.0], [0.0, 0.0, -0.3]]);
        assert!((r.equivalent() - 0.6).abs() < 1e-15);
    }

    #[test]
    fn the_radial_return_in_3d_lands_on_the_yield_surface() {
        let law = PowerLaw {
            g: 0.248,
            a: 0.0046,
            b: 0.008,
            c: 0.1,
        };
        let trial = Deviator3 {
            xx: 0.01,
            yy: -0.004,
            xy: 0.003,
            yz: 0.002,
            zx: -0.005,
        };
        let out = radial_return(&law, trial, 0.05, law.hardening(0.05).0, 1.0);
        let (y, _) = law.flow(out.eps_p, 0.0, 0.0);
        assert!(out.eps_p > 0.05);
        assert!((out.s.von_mises() - y).abs() < 1e-13 * y);
        // The plastic strain increment satisfies σ_tr − 3GΔεp = Y.
        let d = out.eps_p - 0.05;
        assert!(((trial.von_mises() - y) / (3.0 * law.g) - d).abs() < 1e-13);
        // The direction is kept.
        let f = out.s.xx / trial.xx;
        assert!((out.s.zx - f * trial.zx).abs() < 1e-16);
    }
}
