//! Equations of state P(ρ, e): linear (solid, the paper's §2 example), Mie–Grüneisen
//! referenced to the linear Us–up Hugoniot, and the ideal gas.
//!
//! Each returns the pressure and the square of the bulk (adiabatic) sound speed
//! c² = ∂P/∂ρ|ₑ + (P/ρ²) ∂P/∂e|ρ. Units: ρ in g/cm³, e in Mbar·cm³/g, P in Mbar,
//! c in cm/µs.

/// Pressure and squared bulk sound speed of one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EosState {
    /// Pressure (Mbar).
    pub pressure: f64,
    /// Squared adiabatic sound speed (cm²/µs²); never negative.
    pub sound_speed2: f64,
}

/// An equation of state P(ρ, e).
pub trait Eos: Sync {
    /// Pressure and squared sound speed at density `rho` and specific internal
    /// energy `e`. Returns a non-finite pressure when the state is outside the
    /// model's range (the caller reports it with the cell's location).
    fn state(&self, rho: f64, e: f64) -> EosState;

    /// The specific internal energy that gives pressure `p` at density `rho`,
    /// when the model depends on energy; `None` when it does not (linear).
    fn energy_for_pressure(&self, rho: f64, p: f64) -> Option<f64>;
}

/// Linear EOS, the paper's §2 solid model: P = K (ρ/ρ₀ − 1), c² = K/ρ₀.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    /// Bulk modulus K (Mbar).
    pub k: f64,
    /// Reference density ρ₀ (g/cm³).
    pub rho0: f64,
}

impl Eos for Linear {
    #[inline]
    fn state(&self, rho: f64, _e: f64) -> EosState {
        EosState {
            pressure: self.k * (rho / self.rho0 - 1.0),
            sound_speed2: self.k / self.rho0,
        }
    }
    fn energy_for_pressure(&self, _rho: f64, _p: f64) -> Option<f64> {
        None
    }
}

/// Ideal gas: P = (γ − 1) ρ e, c² = γ P / ρ = γ (γ − 1) e.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdealGas {
    /// Ratio of specific heats γ > 1.
    pub gamma: f64,
}

impl Eos for IdealGas {
    #[inline]
    fn state(&self, rho: f64, e: f64) -> EosState {
        let g1 = self.gamma - 1.0;
        EosState {
            pressure: g1 * rho * e,
            // γ P / ρ without the division.
            sound_speed2: (self.gamma * g1 * e).max(0.0),
        }
    }
    fn energy_for_pressure(&self, rho: f64, p: f64) -> Option<f64> {
        Some(p / ((self.gamma - 1.0) * rho))
    }
}

/// Mie–Grüneisen EOS on the linear shock Hugoniot Us = c₀ + s·up, with ρΓ = ρ₀Γ₀
/// (the form of Maire et al., J. Comput. Phys. 235 (2013) 626, §6, and of LS-DYNA's
/// GRUNEISEN with S2 = S3 = a = 0):
///
/// P = ρ₀c₀² μ (1 + (1 − Γ₀/2) μ) / (1 − (s − 1) μ)² + Γ₀ ρ₀ e,   μ = ρ/ρ₀ − 1.
///
/// The cold term is singular at μ = 1/(s − 1); states at or beyond that
/// compression are out of range (non-finite pressure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MieGruneisen {
    /// Reference density ρ₀ (g/cm³).
    pub rho0: f64,
    /// Bulk sound speed c₀ (cm/µs).
    pub c0: f64,
    /// Hugoniot slope s.
    pub s: f64,
    /// Grüneisen coefficient Γ₀.
    pub gamma0: f64,
}

impl Eos for MieGruneisen {
    #[inline]
    fn state(&self, rho: f64, e: f64) -> EosState {
        let mu = rho / self.rho0 - 1.0;
        let den = 1.0 - (self.s - 1.0) * mu;
        if den <= 1e-6 {
            return EosState {
                pressure: f64::NAN,
                sound_speed2: f64::NAN,
            };
        }
        let a = 1.0 - 0.5 * self.gamma0;
        let num = mu * (1.0 + a * mu);
        let f = num / (den * den);
        // f'(μ) = [N'(1 − (s−1)μ) + 2(s−1)N] / (1 − (s−1)μ)³ with N = μ + aμ².
        let dnum = 1.0 + 2.0 * a * mu;
        let df = (dnum * den + 2.0 * (self.s - 1.0) * num) / (den * den * den);
        let rc2 = self.rho0 * self.c0 * self.c0;
        let p = rc2 * f + self.gamma0 * self.rho0 * e;
        let c2 = self.c0 * self.c0 * df + p * self.gamma0 * self.rho0 / (rho * rho);
        EosState {
            pressure: p,
            sound_speed2: c2.max(1e-6 * self.c0 * self.c0),
        }
    }
    fn energy_for_pressure(&self, rho: f64, p: f64) -> Option<f64> {
        let cold = self.state(rho, 0.0).pressure;
        Some((p - cold) / (self.gamma0 * self.rho0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// c² from a centred difference of the isentrope, dP/dρ|s = ∂P/∂ρ|e + P/ρ² ∂P/∂e|ρ.
    fn numeric_c2<E: Eos>(eos: &E, rho: f64, e: f64) -> f64 {
        let h = 1e-6 * rho;
        let dp_drho = (eos.state(rho + h, e).pressure - eos.state(rho - h, e).pressure) / (2.0 * h);
        let de = 1e-6 * (e.abs() + 1e-3);
        let dp_de =
            (eos.state(rho, e + de).pressure - eos.state(rho, e - de).pressure) / (2.0 * de);
        let p = eos.state(rho, e).pressure;
        dp_drho + p / (rho * rho) * dp_de
    }

    #[test]
    fn linear_is_zero_at_reference_and_has_bulk_speed() {
        // Paper §6 aluminium: K = 0.76, ρ0 = 2.74; REFERENCE §1.2 c_bulk = 0.527.
        let eos = Linear {
            k: 0.76,
            rho0: 2.74,
        };
        assert_eq!(eos.state(2.74, 0.3).pressure, 0.0);
        assert!((eos.state(2.74, 0.0).sound_speed2.sqrt() - 0.527).abs() < 5e-4);
        assert!((eos.state(2.74 * 1.01, 0.0).pressure - 0.0076).abs() < 1e-12);
    }

    #[test]
    fn ideal_gas_sound_speed_is_consistent() {
        let eos = IdealGas { gamma: 1.4 };
        let s = eos.state(1.0, 2.5);
        assert!((s.pressure - 1.0).abs() < 1e-14);
        assert!((s.sound_speed2 - 1.4).abs() < 1e-14);
        let c2 = numeric_c2(&eos, 0.7, 1.3);
        assert!((eos.state(0.7, 1.3).sound_speed2 - c2).abs() < 1e-6 * c2);
        let e = eos.energy_for_pressure(0.125, 0.1).expect("gas inverts");
        assert!((eos.state(0.125, e).pressure - 0.1).abs() < 1e-15);
    }

    #[test]
    fn mie_gruneisen_sound_speed_matches_isentrope_derivative() {
        // Copper (REFERENCE §2): ρ0 8.93, c0 0.394, s 1.489, Γ0 2.02.
        let eos = MieGruneisen {
            rho0: 8.93,
            c0: 0.394,
            s: 1.489,
            gamma0: 2.02,
        };
        assert!((eos.state(8.93, 0.0).sound_speed2.sqrt() - 0.394).abs() < 1e-12);
        for &(rho, e) in &[(8.93 * 1.2, 0.01), (8.93 * 0.95, 0.002), (8.93 * 1.05, 0.0)] {
            let c2 = eos.state(rho, e).sound_speed2;
            let n = numeric_c2(&eos, rho, e);
            assert!((c2 - n).abs() < 1e-6 * n, "rho {rho}: {c2} vs {n}");
        }
        let p = 0.2;
        let e = eos.energy_for_pressure(9.5, p).expect("MG inverts");
        assert!((eos.state(9.5, e).pressure - p).abs() < 1e-14);
    }

    #[test]
    fn mie_gruneisen_hugoniot_matches_us_up() {
        // On the Hugoniot from (ρ0, 0, 0): e = P η / (2ρ0), η = 1 − ρ0/ρ, and
        // Us = c0 + s up with up = sqrt(P η / ρ0), Us = up / η.
        let eos = MieGruneisen {
            rho0: 8.93,
            c0: 0.394,
            s: 1.489,
            gamma0: 2.02,
        };
        let up = 0.05;
        let us = eos.c0 + eos.s * up;
        let eta = up / us;
        let rho = eos.rho0 / (1.0 - eta);
        let p_h = eos.rho0 * us * up;
        let e_h = 0.5 * up * up;
        let p = eos.state(rho, e_h).pressure;
        assert!((p - p_h).abs() < 1e-12 * p_h.max(1.0), "{p} vs {p_h}");
    }

    #[test]
    fn mie_gruneisen_reports_out_of_range_compression() {
        let eos = MieGruneisen {
            rho0: 1.0,
            c0: 1.0,
            s: 2.0,
            gamma0: 1.0,
        };
        assert!(eos.state(2.0, 0.0).pressure.is_nan());
    }
}
