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

use crate::mesh::patch::CellFields;

/// What a failed cell carries (`failed` in the scene).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FailedMode {
    /// No deviatoric stress and no tension: the pressure is kept when
    /// compressive, zero otherwise.
    NoTension,
    /// No stress at all.
    Void,
}

/// How the failure strain varies from cell to cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ScatterLaw {
    /// ε_f × (1 + w (2u − 1)), u uniform on (0, 1): a relative half-width w.
    Uniform {
        /// Relative half-width, in (0, 1).
        width: f64,
    },
    /// ε_f × (−ln(1 − u) / ln 2)^(1/m): Weibull with modulus m, median 1.
    Weibull {
        /// Weibull modulus m > 0 (larger: narrower).
        modulus: f64,
    },
}

/// A seeded scatter of the failure strain. Each cell's factor is a hash of
/// the seed, the material and the cell's level-0 index, so it does not
/// depend on the thread count, the patch split or regridding (a fine cell
/// takes its level-0 parent's factor), and a restart recomputes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scatter {
    /// The distribution.
    pub law: ScatterLaw,
    /// Seed.
    pub seed: u64,
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Scatter {
    /// A number in (0, 1), uniform, for material `material` and level-0 cell
    /// `cell` (2D or 3D: the indices are hashed in turn).
    pub fn uniform<const D: usize>(&self, material: usize, cell: [i64; D]) -> f64 {
        let mut h = mix(self.seed);
        h = mix(h ^ material as u64);
        for c in cell {
            h = mix(h ^ c as u64);
        }
        ((h >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// The failure-strain factor of a cell.
    pub fn factor<const D: usize>(&self, material: usize, cell: [i64; D]) -> f64 {
        let u = self.uniform(material, cell);
        match self.law {
            ScatterLaw::Uniform { width } => 1.0 + width * (2.0 * u - 1.0),
            ScatterLaw::Weibull { modulus } => {
                (-(1.0 - u).ln() / std::f64::consts::LN_2).powf(1.0 / modulus)
            }
        }
    }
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
    /// Cell-by-cell scatter of ε_f (none: every cell has the same).
    pub scatter: Option<Scatter>,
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
    /// from damage `d0`, at pressure `p` and effective stress `sigma_eff`;
    /// `factor` scales the cell's failure strain (the scatter; 1 without).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn damage(
        &self,
        d0: f64,
        d_eps_p: f64,
        dt: f64,
        p: f64,
        sigma_eff: f64,
        t_star: f64,
        factor: f64,
    ) -> f64 {
        if !(d_eps_p > 0.0) {
            return d0;
        }
        let triax = if sigma_eff > 0.0 { -p / sigma_eff } else { 0.0 };
        let rate = if dt > 0.0 { d_eps_p / dt } else { 0.0 };
        d0 + d_eps_p / (factor * self.failure_strain(triax, rate, t_star)).max(MIN_FAILURE_STRAIN)
    }

    /// The failure-strain factor of level-0 cell `cell` of `material`.
    pub fn factor<const D: usize>(&self, material: usize, cell: [i64; D]) -> f64 {
        self.scatter.map_or(1.0, |s| s.factor(material, cell))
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

/// Set cell `c`'s pressure at n from the EOS pressure `p`, with failure
/// (eq. 11) decided by its damage: a failed cell's deviator is zeroed and
/// its pressure limited as the material says. For states set outside the
/// Lagrange step (refinement, coarsening, remap). Returns whether the
/// cell has failed.
pub fn set_pressure_with_failure(
    cell: &mut CellFields,
    c: usize,
    failure: Option<&JcFailure>,
    p: f64,
) -> bool {
    let failed = match (failure, cell.strength.as_mut()) {
        (Some(f), Some(s)) if failed(s.damage(c)) => {
            s.stress_xx_0[c] = 0.0;
            s.stress_yy_0[c] = 0.0;
            s.stress_xy_0[c] = 0.0;
            cell.pressure_0[c] = f.failed_pressure(p);
            true
        }
        _ => false,
    };
    if !failed {
        cell.pressure_0[c] = p;
    }
    failed
}

#[cfg(test)]
mod tests {
    use super::*;

    /// OFHC copper (docs/references.md §3; Johnson and Cook 1985).
    const COPPER: JcFailure = JcFailure {
        d: [0.54, 4.89, -3.03, 0.014, 1.12],
        eps_dot0: 1e-6,
        mode: FailedMode::NoTension,
        scatter: None,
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
            d = COPPER.damage(d, rate * dt, dt, p, sigma, 0.2, 1.0);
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
        assert_eq!(COPPER.damage(0.3, 0.0, 1e-3, 0.0, 0.003, 0.0, 1.0), 0.3);
        // A cell with twice the failure strain takes half the damage.
        let one = COPPER.damage(0.0, 0.01, 1e-3, -0.001, 0.003, 0.0, 1.0);
        let two = COPPER.damage(0.0, 0.01, 1e-3, -0.001, 0.003, 0.0, 2.0);
        assert!((one - 2.0 * two).abs() < 1e-15);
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

    #[test]
    fn the_scatter_is_reproducible_and_has_the_stated_distribution() {
        let u = Scatter {
            law: ScatterLaw::Uniform { width: 0.2 },
            seed: 7,
        };
        let w = Scatter {
            law: ScatterLaw::Weibull { modulus: 4.0 },
            seed: 7,
        };
        let cells: Vec<[i64; 2]> = (0..200)
            .flat_map(|i| (0..100).map(move |j| [i, j]))
            .collect();
        let fu: Vec<f64> = cells.iter().map(|&c| u.factor(0, c)).collect();
        // The same seed, material and cell: the same factor.
        assert!(cells.iter().zip(&fu).all(|(&c, f)| u.factor(0, c) == *f));
        // Another seed or material: another field.
        let other = Scatter { seed: 8, ..u };
        let differ = cells
            .iter()
            .filter(|&&c| other.factor(0, c) != u.factor(0, c))
            .count();
        assert!(differ > cells.len() * 99 / 100);
        assert!(
            cells
                .iter()
                .filter(|&&c| u.factor(1, c) != u.factor(0, c))
                .count()
                > 19_000
        );
        // Uniform on [0.8, 1.2]: mean 1 (std of the mean 0.2/sqrt(3 n)).
        let n = fu.len() as f64;
        let mean = fu.iter().sum::<f64>() / n;
        assert!(fu.iter().all(|f| (0.8..=1.2).contains(f)));
        assert!(
            (mean - 1.0).abs() < 4.0 * 0.2 / (3.0 * n).sqrt(),
            "mean {mean}"
        );
        let var = fu.iter().map(|f| (f - mean) * (f - mean)).sum::<f64>() / n;
        assert!(
            (var - 0.04 / 3.0).abs() < 0.05 * 0.04 / 3.0,
            "variance {var}"
        );
        // Weibull: median 1, and P(f < x) = 1 - 2^-(x^m).
        let mut fw: Vec<f64> = cells.iter().map(|&c| w.factor(0, c)).collect();
        fw.sort_by(f64::total_cmp);
        let median = fw[fw.len() / 2];
        assert!((median - 1.0).abs() < 0.01, "median {median}");
        let below = fw.iter().filter(|f| **f < 0.8).count() as f64 / n;
        let want = 1.0 - 2f64.powf(-(0.8f64.powf(4.0)));
        assert!((below - want).abs() < 0.01, "{below} vs {want}");
    }
}
