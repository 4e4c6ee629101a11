//! spall-tests: verification of spall against exact solutions and reference
//! numbers (docs/references.md), conservation audits and reproducibility, spanning
//! the solver and output crates.
//!
//! * [`exact`] — the exact solutions (Sod's Riemann problem, Noh,
//!   Sedov) of `spall_solver::exact`, computed, not copied tables;
//! * helpers to load the bundled scenes and run them to the end.

/// The exact solutions live in the solver (`spall_solver::exact`), where
/// `spall study --reference exact` reads them too.
pub use spall_solver::exact;

use spall_solver::{Simulation, SolverError};
use std::path::PathBuf;

/// Path of a bundled scene, e.g. `scene_path("verify/sod.toml")`.
pub fn scene_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../inputs")
        .join(rel)
}

/// Text of a bundled scene.
pub fn scene_text(rel: &str) -> String {
    let p = scene_path(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()))
}

/// Build a bundled scene with overrides.
pub fn build(rel: &str, overrides: &[&str]) -> Simulation {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Simulation::from_text(&scene_text(rel), &o).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Run a simulation to its end, calling `observe` after every cycle.
pub fn run_with(
    sim: &mut Simulation,
    mut observe: impl FnMut(&mut Simulation),
) -> Result<(), SolverError> {
    observe(sim);
    while !sim.finished() {
        sim.step()?;
        observe(sim);
    }
    Ok(())
}

/// Build and run a bundled scene to its end.
pub fn run(rel: &str, overrides: &[&str]) -> Simulation {
    let mut sim = build(rel, overrides);
    run_with(&mut sim, |_| {}).unwrap_or_else(|e| panic!("{rel}: {e}"));
    sim
}

/// Assert that `got` is the figure `want` the docs state for `what`, within
/// `rel` of it (relative). The verification pages' golden values are held at
/// about their own precision (0.5% or tighter), so a regression of a few
/// tenths of a percent fails.
#[track_caller]
pub fn assert_figure(what: &str, got: f64, want: f64, rel: f64) {
    assert!(
        (got - want).abs() <= rel * want.abs(),
        "{what}: {got} where the docs state {want} (within {rel:e} relative)"
    );
}

/// Assert that `got` is `want` within `abs` (absolute): for figures stated
/// to a number of decimals, such as a position or a time.
#[track_caller]
pub fn assert_within(what: &str, got: f64, want: f64, abs: f64) {
    assert!(
        (got - want).abs() <= abs,
        "{what}: {got} where the docs state {want} (within {abs:e})"
    );
}

/// Assert a run's audits: its mass against the initial mass plus what came
/// in through open faces, within `mass_tol` relative, and the energy audit's
/// relative error below `energy_tol`.
pub fn assert_audits(sim: &mut Simulation, what: &str, mass_tol: f64, energy_tol: f64) {
    let (m0, m1) = sim.masses();
    let inflow = sim.mass_inflow();
    assert!(
        ((m1 - m0 - inflow) / m0).abs() < mass_tol,
        "{what}: mass {m0} -> {m1}, {inflow} in through open faces"
    );
    let a = sim.audit_energy();
    assert!(
        a.relative_error < energy_tol,
        "{what}: energy error {}",
        a.relative_error
    );
}

/// Least-squares slope of log(err) against log(h): the observed order.
pub fn observed_order(h: &[f64], err: &[f64]) -> f64 {
    let n = h.len() as f64;
    let lx: Vec<f64> = h.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = err.iter().map(|v| v.ln()).collect();
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

/// The shock radius of a blast or implosion from (radius, density)
/// samples: where the shell-averaged density (shells `h` thick, out to
/// `r_max`) falls through halfway between the profile's top and `ambient`,
/// searched from outside in. Returns (radius, largest sample density).
pub fn shock_from_profile(
    samples: impl IntoIterator<Item = (f64, f64)>,
    h: f64,
    r_max: f64,
    ambient: f64,
) -> (f64, f64) {
    let nb = (r_max / h) as usize;
    let (mut sum, mut cnt) = (vec![0.0; nb], vec![0.0; nb]);
    let mut peak: f64 = 0.0;
    for (r, rho) in samples {
        peak = peak.max(rho);
        let b = (r / h) as usize;
        if b < nb {
            sum[b] += rho;
            cnt[b] += 1.0;
        }
    }
    let prof: Vec<f64> = (0..nb)
        .map(|b| {
            if cnt[b] > 0.0 {
                sum[b] / cnt[b]
            } else {
                ambient
            }
        })
        .collect();
    let top = prof.iter().cloned().fold(0.0, f64::max);
    let half = 0.5 * (top + ambient);
    let k = (1..nb)
        .rev()
        .find(|&k| prof[k - 1] >= half && prof[k] < half)
        .expect("a shock");
    let (r0, r1) = ((k as f64 - 0.5) * h, (k as f64 + 0.5) * h);
    let f = (prof[k - 1] - half) / (prof[k - 1] - prof[k]);
    (r0 + f * (r1 - r0), peak)
}

/// Mean period of a signal from its upward crossings of its mean, over samples
/// with `t > t_from`. Returns (mean period, number of periods).
pub fn mean_period(t: &[f64], x: &[f64], t_from: f64) -> (f64, usize) {
    let sel: Vec<(f64, f64)> = t
        .iter()
        .zip(x)
        .filter(|(a, _)| **a > t_from)
        .map(|(a, b)| (*a, *b))
        .collect();
    let mean = sel.iter().map(|p| p.1).sum::<f64>() / sel.len() as f64;
    let mut cross = Vec::new();
    for w in sel.windows(2) {
        let ((t0, x0), (t1, x1)) = (w[0], w[1]);
        if x0 - mean < 0.0 && x1 - mean >= 0.0 {
            cross.push(t0 + (t1 - t0) * (mean - x0) / (x1 - x0));
        }
    }
    let n = cross.len().saturating_sub(1);
    if n == 0 {
        return (f64::NAN, 0);
    }
    ((cross[n] - cross[0]) / n as f64, n)
}

/// The L1 density error of Sod's tube (`verify/sod.toml`, the diaphragm at
/// 0.5) against the exact Riemann solution at the run's time, sampled at
/// the cell centroids: Σ |ρ − ρ_exact| V / Σ V.
pub fn sod_l1_density(sim: &Simulation) -> f64 {
    use exact::riemann::{Primitive, RiemannSolution};
    let ex = RiemannSolution::solve(
        Primitive::new(1.0, 0.0, 1.0),
        Primitive::new(0.125, 0.0, 0.1),
        1.4,
    );
    let (mut e, mut v) = (0.0, 0.0);
    for c in sim.cell_records() {
        e += (c.rho - ex.sample_at(c.x, sim.time(), 0.5).rho).abs() * c.volume;
        v += c.volume;
    }
    e / v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_of_a_power_law_is_its_exponent() {
        let h = [0.1, 0.05, 0.025];
        let e: Vec<f64> = h.iter().map(|x| 3.0 * x * x).collect();
        assert!((observed_order(&h, &e) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn period_of_a_sine() {
        let t: Vec<f64> = (0..4000).map(|k| k as f64 * 0.1).collect();
        let x: Vec<f64> = t
            .iter()
            .map(|s| (2.0 * std::f64::consts::PI * s / 59.6).sin() + 0.3)
            .collect();
        let (p, n) = mean_period(&t, &x, 10.0);
        assert!(n >= 5 && (p - 59.6).abs() < 1e-3, "{p}");
    }
}
