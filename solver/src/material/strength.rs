//! Deviatoric strength: Hooke's law on the deviatoric strain increment (eq. 7) with
//! the Jaumann rotation, and the radial return to the von Mises surface (eq. 8)
//! with work hardening.
//!
//! Flow-stress models Y(εp, ε̇, T*):
//! * elastic (no yield), perfectly plastic Y = Y₀;
//! * power law Y = a (b + εp)^c (paper §2; Wilkins 1999);
//! * Johnson–Cook Y = (A + B εp^n)(1 + C ln ε̇*)(1 − T*^m) (Johnson & Cook 1983),
//!   with ε̇* = max(ε̇/ε̇₀, 1) from the equivalent deviatoric strain rate of the step.
//!
//! The return solves σ_trial − 3G Δεp − Y(εp + Δεp) = 0 for Δεp ≥ 0 (the consistent
//! form of the paper's explicit εp = ε̃p + (1/m − 1) Y/(3μ), which uses the old Y),
//! so the returned stress lies on the yield surface of the *new* plastic strain.
//! Stress components are the in-plane deviators (s_xx, s_yy, s_xy); the out-of-plane
//! (plane strain) or hoop (axisymmetric) deviator is s_zz = −(s_xx + s_yy).

/// A flow-stress law Y = Y_h(εp) · factor(ε̇, T*): a strain-hardening part and a
/// multiplicative rate and thermal factor (1 for rate-independent laws). The
/// hardening part of each cell is cached between steps, so an elastic cell
/// costs no transcendental function.
pub trait FlowStress: Sync {
    /// Shear modulus G (Mbar).
    fn shear_modulus(&self) -> f64;
    /// Whether the material can yield at all.
    const YIELDS: bool;
    /// Whether the material carries deviatoric stress (false only for fluids).
    const HAS_STRESS: bool = true;
    /// Whether the flow stress depends on strain rate or temperature.
    const SCALED: bool = false;
    /// Strain-hardening part Y_h(εp) (Mbar) and its slope dY_h/dεp.
    fn hardening(&self, eps_p: f64) -> (f64, f64);
    /// dY_h/dεp at `eps_p`, given the cached Y_h(εp) = `hardening` (laws that
    /// can take the slope from it skip a transcendental function).
    fn slope(&self, eps_p: f64, hardening: f64) -> f64 {
        let _ = hardening;
        self.hardening(eps_p).1
    }
    /// Y_h(εp + d) and its slope, given the cached Y_h(εp) = `hardening`:
    /// laws that can continue from it avoid a transcendental function when
    /// the increment is small (the radial return's usual case).
    fn hardening_after(&self, eps_p: f64, hardening: f64, d: f64) -> (f64, f64) {
        let _ = hardening;
        self.hardening(eps_p + d)
    }
    /// Rate and thermal factor at equivalent strain rate `rate` (1/µs) and
    /// homologous temperature `t_star`.
    fn factor(&self, _rate: f64, _t_star: f64) -> f64 {
        1.0
    }
    /// Flow stress Y and slope dY/dεp.
    fn flow(&self, eps_p: f64, rate: f64, t_star: f64) -> (f64, f64) {
        let (h, dh) = self.hardening(eps_p);
        let f = self.factor(rate, t_star);
        (h * f, dh * f)
    }
}

/// No strength: a fluid. Kernels instantiated with it skip the stress update.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct NoStrength;

impl FlowStress for NoStrength {
    fn shear_modulus(&self) -> f64 {
        0.0
    }
    const YIELDS: bool = false;
    const HAS_STRESS: bool = false;
    fn hardening(&self, _eps_p: f64) -> (f64, f64) {
        (0.0, 0.0)
    }
}

/// Purely elastic solid (no yield), for the vibrating plate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Elastic {
    /// Shear modulus (Mbar).
    pub g: f64,
}

impl FlowStress for Elastic {
    fn shear_modulus(&self) -> f64 {
        self.g
    }
    const YIELDS: bool = false;
    fn hardening(&self, _eps_p: f64) -> (f64, f64) {
        (f64::INFINITY, 0.0)
    }
}

/// Perfectly plastic: Y = Y₀.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerfectPlastic {
    /// Shear modulus (Mbar).
    pub g: f64,
    /// Yield stress (Mbar).
    pub y0: f64,
}

impl FlowStress for PerfectPlastic {
    fn shear_modulus(&self) -> f64 {
        self.g
    }
    const YIELDS: bool = true;
    #[inline]
    fn hardening(&self, _eps_p: f64) -> (f64, f64) {
        (self.y0, 0.0)
    }
}

/// Power-law hardening, paper §2: Y = a (b + εp)^c.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLaw {
    /// Shear modulus (Mbar).
    pub g: f64,
    /// Coefficient a (Mbar).
    pub a: f64,
    /// Offset b (b > 0 keeps the initial yield finite for c > 0).
    pub b: f64,
    /// Exponent c.
    pub c: f64,
}

impl FlowStress for PowerLaw {
    fn shear_modulus(&self) -> f64 {
        self.g
    }
    const YIELDS: bool = true;
    #[inline]
    fn slope(&self, eps_p: f64, hardening: f64) -> f64 {
        let base = self.b + eps_p.max(0.0);
        if base > 0.0 {
            // 1/base is shared with `hardening_after` (the same expression,
            // so the return computes it once, off its critical path).
            self.c * hardening * (1.0 / base)
        } else {
            0.0
        }
    }
    fn hardening(&self, eps_p: f64) -> (f64, f64) {
        let base = self.b + eps_p.max(0.0);
        if base <= 0.0 {
            return (0.0, 0.0);
        }
        let y = self.a * base.powf(self.c);
        (y, self.c * y / base)
    }
    #[inline]
    fn hardening_after(&self, eps_p: f64, hardening: f64, d: f64) -> (f64, f64) {
        let base = self.b + eps_p.max(0.0);
        let inv = 1.0 / base;
        let x = d * inv;
        if !(base > 0.0 && hardening > 0.0 && eps_p >= 0.0 && (0.0..1e-3).contains(&x)) {
            return self.hardening(eps_p + d);
        }
        // (1 + x)^c = exp(c ln(1 + x)) by series: for |x| < 1e-3 the
        // truncation (x^6 and (c x)^5 terms) is below 1e-15 relative.
        let ln1p = x * (1.0 - x * (0.5 - x * (1.0 / 3.0 - x * (0.25 - x * 0.2))));
        let z = self.c * ln1p;
        let e = 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z / 120.0))));
        let y = hardening * e;
        // 1/(base + d) = (1/base)/(1 + x) by series too (truncation x^6 <
        // 1e-18): no division on the return's critical path.
        let over = 1.0 - x * (1.0 - x * (1.0 - x * (1.0 - x * (1.0 - x))));
        (y, self.c * y * inv * over)
    }
}

/// Johnson–Cook flow stress (Johnson & Cook, 7th Int. Symp. Ballistics, 1983).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JohnsonCook {
    /// Shear modulus (Mbar).
    pub g: f64,
    /// Initial yield A (Mbar).
    pub a: f64,
    /// Hardening modulus B (Mbar).
    pub b: f64,
    /// Hardening exponent n.
    pub n: f64,
    /// Rate coefficient C.
    pub c: f64,
    /// Thermal-softening exponent m.
    pub m: f64,
    /// Reference strain rate ε̇₀ (1/µs).
    pub eps_dot0: f64,
}

impl FlowStress for JohnsonCook {
    fn shear_modulus(&self) -> f64 {
        self.g
    }
    const YIELDS: bool = true;
    const SCALED: bool = true;
    #[inline]
    fn slope(&self, eps_p: f64, hardening: f64) -> f64 {
        let e = eps_p.max(0.0);
        if e > 0.0 {
            self.n * (hardening - self.a) / e
        } else {
            0.0
        }
    }
    fn hardening(&self, eps_p: f64) -> (f64, f64) {
        let e = eps_p.max(0.0);
        if e > 0.0 {
            let en = e.powf(self.n);
            // The slope is unbounded at εp = 0 for n < 1; the return is
            // bracketed, so a large finite slope there only makes Newton fall
            // back to bisection.
            (self.a + self.b * en, self.b * self.n * en / e)
        } else {
            (self.a, 0.0)
        }
    }
    #[inline]
    fn factor(&self, rate: f64, t_star: f64) -> f64 {
        let rate_factor = 1.0 + self.c * (rate / self.eps_dot0).max(1.0).ln();
        let thermal = if t_star <= 0.0 {
            1.0
        } else if t_star >= 1.0 {
            0.0
        } else {
            1.0 - t_star.powf(self.m)
        };
        rate_factor * thermal
    }
}

/// What the radial return needs of a deviatoric stress, in 2D or 3D: its
/// von Mises equivalent and a uniform scaling.
pub trait DeviatorTensor: Copy {
    /// von Mises equivalent stress √(3/2 s:s).
    fn equivalent_stress(&self) -> f64;
    /// Every component times `f`.
    fn times(&self, f: f64) -> Self;
}

impl DeviatorTensor for Deviator {
    #[inline(always)]
    fn equivalent_stress(&self) -> f64 {
        self.von_mises()
    }
    #[inline(always)]
    fn times(&self, f: f64) -> Self {
        self.scaled(f)
    }
}

/// Deviatoric stress in the plane: (s_xx, s_yy, s_xy); s_zz = −(s_xx + s_yy).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Deviator {
    /// s_xx (s_rr in axisymmetric geometry).
    pub xx: f64,
    /// s_yy (s_zz in axisymmetric geometry).
    pub yy: f64,
    /// s_xy (s_rz).
    pub xy: f64,
}

impl Deviator {
    /// The out-of-plane (or hoop) deviator, from tracelessness.
    #[inline]
    pub fn zz(&self) -> f64 {
        -(self.xx + self.yy)
    }

    /// s : s = s_ij s_ij (the paper's 2J).
    #[inline]
    pub fn contract(&self) -> f64 {
        let zz = self.zz();
        self.xx * self.xx + self.yy * self.yy + zz * zz + 2.0 * self.xy * self.xy
    }

    /// von Mises equivalent stress √(3/2 s:s).
    #[inline]
    pub fn von_mises(&self) -> f64 {
        (1.5 * self.contract()).sqrt()
    }

    /// Scale every component.
    #[inline]
    pub fn scaled(&self, f: f64) -> Self {
        Self {
            xx: self.xx * f,
            yy: self.yy * f,
            xy: self.xy * f,
        }
    }

    /// Rotate the in-plane tensor exactly by angle `theta` (counter-clockwise):
    /// s' = R s Rᵀ.
    #[inline]
    pub fn rotated(&self, theta: f64) -> Self {
        let (s, c) = theta.sin_cos();
        self.rotated_cs(c, s)
    }

    /// The Jaumann correction over a step with spin ω = ½(∂v/∂x − ∂u/∂y): the
    /// Hughes–Winget rotation R = (I − ½ΔtW)⁻¹(I + ½ΔtW), which is exactly
    /// orthogonal (a rigid rotation leaves every invariant unchanged to
    /// round-off) and agrees with the exact rotation by ωΔt to second order.
    /// In 2D it is the rotation by 2 atan(ωΔt/2); no trigonometry is needed.
    #[inline]
    pub fn jaumann(&self, omega_dt: f64) -> Self {
        let t = 0.5 * omega_dt;
        let d = 1.0 / (1.0 + t * t);
        let r = self.rotated_cs((1.0 - t * t) * d, 2.0 * t * d);
        // Without spin the deviator is kept as it is (selected, not
        // branched on, so a row of cells compiles to vector code).
        if omega_dt == 0.0 { *self } else { r }
    }

    #[inline]
    fn rotated_cs(&self, c: f64, s: f64) -> Self {
        let (a, b, d) = (self.xx, self.xy, self.yy);
        Self {
            xx: c * c * a - 2.0 * c * s * b + s * s * d,
            yy: s * s * a + 2.0 * c * s * b + c * c * d,
            xy: c * s * (a - d) + (c * c - s * s) * b,
        }
    }
}

/// Strain rate of one cell over one step: the symmetric part of the velocity
/// gradient (eq. 5), the spin, and the volumetric rate.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StrainRate {
    /// ε̇_xx (1/µs).
    pub xx: f64,
    /// ε̇_yy.
    pub yy: f64,
    /// ε̇_xy = ½(∂u/∂y + ∂v/∂x).
    pub xy: f64,
    /// Volumetric rate V̇/V; ε̇_zz (hoop, or 0 in plane strain) is `vol − xx − yy`.
    pub vol: f64,
    /// Spin ω = ½(∂v/∂x − ∂u/∂y).
    pub spin: f64,
}

impl StrainRate {
    /// Equivalent (von Mises) deviatoric strain rate √(2/3 ė':ė').
    #[inline]
    pub fn equivalent(&self) -> f64 {
        let m = self.vol / 3.0;
        let dxx = self.xx - m;
        let dyy = self.yy - m;
        let dzz = self.vol - self.xx - self.yy - m;
        (2.0 / 3.0 * (dxx * dxx + dyy * dyy + dzz * dzz + 2.0 * self.xy * self.xy)).sqrt()
    }
}

/// Result of one stress update (`S` the 2D [`Deviator`] or the 3D
/// [`super::deviator3::Deviator3`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StressUpdate<S = Deviator> {
    /// New deviator.
    pub s: S,
    /// New equivalent plastic strain.
    pub eps_p: f64,
    /// Strain-hardening part of the flow stress at the new εp, Y_h(εp).
    pub hardening: f64,
}

/// Paper steps 7 and 16: rotate s by the spin, add 2G Δt ė' (eq. 7), and return
/// radially to the yield surface (eq. 8) with hardening, updating εp.
/// `hardening` is the cached Y_h(εp_old). The composition of
/// [`trial_deviator`] and [`return_to_yield`].
#[inline]
pub fn update_stress<F: FlowStress>(
    law: &F,
    s_old: Deviator,
    eps_p_old: f64,
    hardening: f64,
    rate: &StrainRate,
    dt: f64,
    t_star: f64,
) -> StressUpdate {
    let trial = trial_deviator(s_old, rate, 2.0 * law.shear_modulus() * dt, dt);
    let equivalent = if F::SCALED { rate.equivalent() } else { 0.0 };
    return_to_yield(law, trial, eps_p_old, hardening, equivalent, t_star)
}

/// The elastic trial deviator of eq. (7): s rotated by the spin over the
/// step (Jaumann, Hughes–Winget) plus 2G Δt ė', with `g2dt` = 2G Δt.
/// Branch-free, so a row of cells compiles to vector code.
#[inline(always)]
pub fn trial_deviator(s_old: Deviator, rate: &StrainRate, g2dt: f64, dt: f64) -> Deviator {
    let m = rate.vol / 3.0;
    let rot = s_old.jaumann(rate.spin * dt);
    Deviator {
        xx: rot.xx + g2dt * (rate.xx - m),
        yy: rot.yy + g2dt * (rate.yy - m),
        xy: rot.xy + g2dt * rate.xy,
    }
}

/// The trial deviator returned to the yield surface (eq. 8) when the law
/// yields, with the flow stress scaled by the law's rate and temperature
/// factor at the equivalent strain rate `equivalent`
/// ([`StrainRate::equivalent`], read only by scaled laws) and `t_star`.
#[inline]
pub fn return_to_yield<F: FlowStress, S: DeviatorTensor>(
    law: &F,
    trial: S,
    eps_p_old: f64,
    hardening: f64,
    equivalent: f64,
    t_star: f64,
) -> StressUpdate<S> {
    if !F::YIELDS {
        return StressUpdate {
            s: trial,
            eps_p: eps_p_old,
            hardening,
        };
    }
    let factor = if F::SCALED {
        law.factor(equivalent, t_star)
    } else {
        1.0
    };
    radial_return(law, trial, eps_p_old, hardening, factor)
}

/// Radial return of a trial deviator to the von Mises surface, eq. (8): with
/// Y(εp) = Y_h(εp)·`factor`, solve σ_tr − 3G Δ − Y(εp + Δ) = 0 (Newton from the
/// linearised step, safeguarded by bisection on the bracket [0, σ_tr/3G]) and
/// scale the trial deviator to Y(εp + Δ). `hardening` is Y_h(εp).
#[inline]
pub fn radial_return<F: FlowStress, S: DeviatorTensor>(
    law: &F,
    trial: S,
    eps_p: f64,
    hardening: f64,
    factor: f64,
) -> StressUpdate<S> {
    let sigma = trial.equivalent_stress();
    let y0 = hardening * factor;
    if sigma <= y0 {
        return StressUpdate {
            s: trial,
            eps_p,
            hardening,
        };
    }
    let g3 = 3.0 * law.shear_modulus();
    // The reciprocals that do not depend on σ_tr start before its square
    // root ends; the only division left on the critical path is the Newton
    // correction's.
    let h0 = law.slope(eps_p, hardening);
    let inv0 = 1.0 / (g3 + (h0 * factor).max(0.0));
    let inv_sigma = 1.0 / sigma;
    let mut lo = 0.0;
    let mut hi = sigma / g3;
    // First Newton step from Δ = 0 with the slope at εp (from the cached Y_h).
    let mut d = ((sigma - y0) * inv0).min(hi);
    let mut yh = hardening;
    for _ in 0..60 {
        let (h, dh) = law.hardening_after(eps_p, hardening, d);
        yh = h;
        let r = sigma - g3 * d - h * factor;
        if r.abs() <= 1e-13 * sigma {
            break;
        }
        let slope = dh * factor;
        if r.abs() <= 1e-6 * sigma && slope >= 0.0 {
            // Newton has converged quadratically: one more step is exact to
            // round-off, and on the yield surface Y(εp + Δ) = σ − 3GΔ, so the
            // flow stress needs no further evaluation.
            d += r / (g3 + slope);
            yh = (sigma - g3 * d) / factor;
            break;
        }
        if r > 0.0 {
            lo = d;
        } else {
            hi = d;
        }
        let newton = d + r / (g3 + slope);
        d = if slope >= 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if hi - lo <= 1e-15 * hi.max(1e-300) {
            yh = law.hardening(eps_p + d).0;
            break;
        }
    }
    let f = (yh * factor * inv_sigma).clamp(0.0, 1.0);
    StressUpdate {
        s: trial.times(f),
        eps_p: eps_p + d,
        hardening: yh,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn al() -> PowerLaw {
        // Paper §6 aluminium.
        PowerLaw {
            g: 0.248,
            a: 0.0046,
            b: 0.008,
            c: 0.1,
        }
    }

    #[test]
    fn power_law_continuation_matches_powf() {
        let law = al();
        for &eps in &[0.0, 1e-4, 0.01, 0.3, 1.7] {
            let (h, _) = law.hardening(eps);
            for &d in &[0.0, 1e-9, 3e-7, 2e-6, 5e-5, 1e-3, -1e-6, 0.05] {
                let (y, dy) = law.hardening_after(eps, h, d);
                let (ye, dye) = law.hardening(eps + d);
                assert!((y - ye).abs() <= 4e-16 * ye, "eps {eps} d {d}: {y} vs {ye}");
                assert!(
                    (dy - dye).abs() <= 4e-16 * dye.abs(),
                    "slope at eps {eps} d {d}"
                );
            }
        }
    }

    #[test]
    fn radial_return_lands_on_the_yield_surface() {
        let law = al();
        let trial = Deviator {
            xx: 0.01,
            yy: -0.004,
            xy: 0.003,
        };
        let out = radial_return(&law, trial, 0.05, law.hardening(0.05).0, 1.0);
        let (y, _) = law.flow(out.eps_p, 0.0, 0.0);
        assert!(out.eps_p > 0.05);
        assert!(
            (out.s.von_mises() - y).abs() < 1e-13,
            "{} vs {y}",
            out.s.von_mises()
        );
        // Consistency: the plastic strain increment equals the stress drop / 3G.
        let d = out.eps_p - 0.05;
        assert!(((trial.von_mises() - y) / (3.0 * law.g) - d).abs() < 1e-13);
        // Radial: direction unchanged.
        let f = out.s.xx / trial.xx;
        assert!((out.s.yy / trial.yy - f).abs() < 1e-14 && (out.s.xy / trial.xy - f).abs() < 1e-14);
    }

    #[test]
    fn johnson_cook_return_from_zero_strain_converges() {
        // Copper (REFERENCE §3): A 90 MPa, B 292 MPa, n 0.31, C 0.025, ε̇0 1/s.
        let law = JohnsonCook {
            g: 0.477,
            a: 0.0009,
            b: 0.00292,
            n: 0.31,
            c: 0.025,
            m: 1.09,
            eps_dot0: 1e-6,
        };
        let trial = Deviator {
            xx: 0.004,
            yy: -0.002,
            xy: 0.0,
        };
        for &rate in &[0.0, 1e-3, 1e-1] {
            let out = radial_return(
                &law,
                trial,
                0.0,
                law.hardening(0.0).0,
                law.factor(rate, 0.2),
            );
            let (y, _) = law.flow(out.eps_p, rate, 0.2);
            let yh = law.hardening(out.eps_p).0;
            assert!(
                (out.hardening - yh).abs() < 1e-13 * yh,
                "cached hardening follows eps_p"
            );
            assert!((out.s.von_mises() - y).abs() < 1e-12, "rate {rate}");
        }
    }

    #[test]
    fn elastic_unloading_stays_elastic() {
        let law = al();
        // Load plastically in uniaxial-strain compression, then reverse the strain rate.
        let mut s = Deviator::default();
        let mut eps = 0.0;
        let load = StrainRate {
            xx: 0.0,
            yy: -1e-3,
            xy: 0.0,
            vol: -1e-3,
            spin: 0.0,
        };
        let mut hard = law.hardening(0.0).0;
        for _ in 0..200 {
            let u = update_stress(&law, s, eps, hard, &load, 0.1, 0.0);
            s = u.s;
            eps = u.eps_p;
            hard = u.hardening;
            let yh = law.hardening(eps).0;
            assert!(
                (hard - yh).abs() < 1e-13 * yh,
                "the cached hardening follows εp"
            );
        }
        assert!(eps > 0.0);
        let eps_loaded = eps;
        let unload = StrainRate {
            yy: 1e-3,
            vol: 1e-3,
            ..load
        };
        // A small reverse increment: elastic, εp unchanged, |s| falls.
        let before = s.von_mises();
        let u = update_stress(&law, s, eps, hard, &unload, 0.1, 0.0);
        assert_eq!(u.eps_p, eps_loaded);
        assert!(u.s.von_mises() < before);
        // The elastic change is exactly Hooke's law: Δs_yy = 2G Δt (ė_yy − ė_vol/3).
        let expect = s.yy + 2.0 * law.g * 0.1 * (1e-3 - 1e-3 / 3.0);
        assert!((u.s.yy - expect).abs() < 1e-15);
    }

    #[test]
    fn jaumann_rotation_preserves_invariants_and_rotates() {
        let s = Deviator {
            xx: 0.003,
            yy: -0.001,
            xy: 0.0015,
        };
        // Rigid rotation: ė = 0, spin ω; many steps.
        let rate = StrainRate {
            spin: 0.37,
            ..Default::default()
        };
        let law = Elastic { g: 0.5 };
        let mut cur = s;
        let dt = 0.01;
        for _ in 0..1000 {
            cur = update_stress(&law, cur, 0.0, f64::INFINITY, &rate, dt, 0.0).s;
        }
        assert!((cur.contract() - s.contract()).abs() < 1e-15);
        assert!((cur.zz() - s.zz()).abs() < 1e-15);
        // det of the in-plane part is invariant too.
        let det = |d: &Deviator| d.xx * d.yy - d.xy * d.xy;
        assert!((det(&cur) - det(&s)).abs() < 1e-17);
        // And the tensor is the original rotated by 1000 Hughes–Winget steps,
        // 2 atan(ωΔt/2) each (3.7 rad to 5e-6).
        let r = s.rotated(1000.0 * 2.0 * (0.5 * 0.37 * dt).atan());
        assert!((cur.xx - r.xx).abs() < 1e-14 && (cur.xy - r.xy).abs() < 1e-14);
    }

    #[test]
    fn rotation_matches_jaumann_rate_for_small_angles() {
        let s = Deviator {
            xx: 2.0,
            yy: -1.0,
            xy: 0.5,
        };
        let w = 1e-7;
        let r = s.jaumann(w);
        let exact = s.rotated(w);
        assert!((r.xx - exact.xx).abs() < 1e-15 && (r.xy - exact.xy).abs() < 1e-15);
        // ds/dt = W s − s W with W12 = −ω: ds_xx = −2ω s_xy, ds_xy = ω (s_xx − s_yy).
        assert!(((r.xx - s.xx) / w + 2.0 * s.xy).abs() < 1e-6);
        assert!(((r.xy - s.xy) / w - (s.xx - s.yy)).abs() < 1e-6);
        assert!(((r.yy - s.yy) / w - 2.0 * s.xy).abs() < 1e-6);
    }

    #[test]
    fn equivalent_rate_of_uniaxial_strain() {
        // ε̇_yy = -1, others 0: deviatoric (1/3, -2/3, 1/3) → √(2/3 · 6/9) = 2/3.
        let r = StrainRate {
            xx: 0.0,
            yy: -1.0,
            xy: 0.0,
            vol: -1.0,
            spin: 0.0,
        };
        assert!((r.equivalent() - 2.0 / 3.0).abs() < 1e-15);
    }
}
