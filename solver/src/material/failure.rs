//! Johnson–Cook damage and failure (paper eq. 9–11; G. R. Johnson and
//! W. H. Cook, "Fracture characteristics of three metals subjected to
//! various strains, strain rates, temperatures and pressures", Eng. Fract.
//! Mech. 21 (1985) 31–48).
//!
//! Damage accumulates with plastic strain, D = Σ Δεp / ε_f (eq. 9), against
//! the failure strain of eq. 10,
//! ε_f = [D1 + D2 exp(D3 σ*)] [1 + D4 ln ε̇*] [1 + D5 T*],
//! and a cell fails when D ≥ 1 (eq. 11).
//!
//! Sign convention: σ* is Johnson and Cook's stress triaxiality, the mean
//! stress over the effective stress, σ* = σ_m / σ̄ = −P / σ̄ with P the
//! pressure (positive in compression) and σ̄ = (3/2 s:s)^½. The paper writes
//! exp(D3 p/σ̄) with p the pressure; with the published (negative) D3 that
//! would make compression *reduce* the failure strain, the opposite of the
//! experiments Johnson and Cook fitted, so spall uses their convention:
//! tension (σ* > 0) with D3 < 0 lowers ε_f. ε̇* = ε̇p / ε̇0 is the plastic
//! strain rate over the reference rate, taken as at least 1 (so the rate
//! term never lowers ε_f below its quasi-static value), and T* the
//! homologous temperature (0 without a temperature model).

/// What a failed cell carries (`failed` in the scene).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FailedMode {
    /// No deviatoric stress and no tension: the pressure is kept when
    /// compressive, zero otherwise.
    NoTension,
    /// No stress at all.
    Void,
}

/// Johnson–Cook failure constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JcFailure {
    /// D1..D5.
    pub d: [f64; 5],
    /// Reference plastic strain rate ε̇0 (1/µs).
    pub eps_dot0: f64,
    /// What a failed cell carries.
    pub mode: FailedMode,
}

/// Smallest failure strain used, so a vanishing ε_f fails the cell at once
/// rather than dividing by zero.
const MIN_FAILURE_STRAIN: f64 = 1e-12;

impl JcFailure {
    /// Failure strain ε_f (eq. 10) at triaxiality `triax` = σ_m/σ̄, plastic
    /// strain rate `rate` (1/µs) and homologous temperature `t_star`.
    #[inline]
    pub fn failure_strain(&self, triax: f64, rate: f64, t_star: f64) -> f64 {
        let [d1, d2, d3, d4, d5] = self.d;
        let rate_star = (rate / self.eps_dot0).max(1.0);
        let f = (d1 + d2 * (d3 * triax).exp()) * (1.0 + d4 * rate_star.ln()) * (1.0 + d5 * t_star);
        f.max(MIN_FAILURE_STRAIN)
    }

    /// Damage after a plastic strain increment `d_eps_p` over `dt` (eq. 9),
    /// from damage `d0`, at pressure `p` and effective stress `sigma_eff`.
    #[inline]
    pub fn damage(
        &self,
        d0: f64,
        d_eps_p: f64,
        dt: f64,
        p: f64,
        sigma_eff: f64,
        t_star: f64,
    ) -> f64 {
        if !(d_eps_p > 0.0) {
            return d0;
        }
        let triax = if sigma_eff > 0.0 { -p / sigma_eff } else { 0.0 };
        let rate = if dt > 0.0 { d_eps_p / dt } else { 0.0 };
        d0 + d_eps_p / self.failure_strain(triax, rate, t_star)
    }

    /// The pressure a failed cell carries, given the EOS pressure.
    #[inline]
    pub fn failed_pressure(&self, p: f64) -> f64 {
        match self.mode {
            FailedMode::NoTension => p.max(0.0),
            FailedMode::Void => 0.0,
        }
    }
}

/// Whether damage `d` means failure (eq. 11).
#[inline]
pub fn failed(d: f64) -> bool {
    d >= 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// OFHC copper (REFERENCE.md §3; Johnson and Cook 1985).
    const COPPER: JcFailure = JcFailure {
        d: [0.54, 4.89, -3.03, 0.014, 1.12],
        eps_dot0: 1e-6,
        mode: FailedMode::NoTension,
    };

    #[test]
    fn constant_triaxiality_and_rate_give_d_equal_to_eps_p_over_eps_f() {
        // Uniaxial tension: σ* = 1/3, P = −σ̄/3.
        let (sigma, dt, rate) = (0.003, 1e-3, 2e-4);
        let p = -sigma / 3.0;
        let ef = COPPER.failure_strain(1.0 / 3.0, rate, 0.2);
        let mut d = 0.0;
        let mut eps = 0.0;
        for _ in 0..500 {
            d = COPPER.damage(d, rate * dt, dt, p, sigma, 0.2);
            eps += rate * dt;
        }
        assert!((d - eps / ef).abs() < 1e-13 * d, "{d} vs {}", eps / ef);
        // The formula itself: ε̇* = 200, T* = 0.2.
        let want = (0.54 + 4.89 * (-3.03_f64 / 3.0).exp())
            * (1.0 + 0.014 * 200.0_f64.ln())
            * (1.0 + 1.12 * 0.2);
        assert!((ef - want).abs() < 1e-15 * want, "{ef} vs {want}");
    }

    #[test]
    fn tension_fails_sooner_than_shear_and_compression() {
        let e = |t: f64| COPPER.failure_strain(t, 1e-6, 0.0);
        assert!(e(1.0 / 3.0) < e(0.0) && e(0.0) < e(-1.0 / 3.0));
        // Below the reference rate the rate term is 1, not a reduction.
        assert_eq!(COPPER.failure_strain(0.0, 1e-9, 0.0), e(0.0));
        // No plastic increment, no damage.
        assert_eq!(COPPER.damage(0.3, 0.0, 1e-3, 0.0, 0.003, 0.0), 0.3);
    }

    #[test]
    fn failed_cells_keep_compression_only_or_nothing() {
        assert_eq!(COPPER.failed_pressure(0.2), 0.2);
        assert_eq!(COPPER.failed_pressure(-0.2), 0.0);
        let void = JcFailure {
            mode: FailedMode::Void,
            ..COPPER
        };
        assert_eq!(void.failed_pressure(0.2), 0.0);
        assert!(failed(1.0) && !failed(0.999_999));
    }
}
