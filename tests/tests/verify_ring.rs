//! The expanding tantalum ring (paper §6, docs/references.md §1.3):
//! `paper/expanding_ring.toml`, Johnson–Cook failure with a seeded ±50%
//! uniform scatter of the failure strain.
//!
//! * the first failure between 25 and 35 µs (paper: about 30) for every seed;
//! * fragment counts over 5 seeds, each within 15–35 (experiments: 21, 23,
//!   26, 28), with their mean and spread printed;
//! * the count over three meshes, printed as measured (fragmentation is
//!   mesh-sensitive);
//! * Grady's and Mott's estimates from the run's own strain rate at failure,
//!   printed beside the counts.

use spall_solver::Simulation;
use spall_tests::{build, run_with};

const SCENE: &str = "paper/expanding_ring.toml";

/// What a ring run gives: first failure time, fragments, the hoop strain
/// rate (1/s), the mean radius (cm) and the mean εp when the first cell
/// failed.
struct Ring {
    t_fail: f64,
    fragments: u64,
    rate: f64,
    radius: f64,
    eps_p: f64,
}

fn ring(overrides: &[&str], nr: i64) -> Ring {
    let mut sim = build(SCENE, overrides);
    let mut at_failure = None;
    run_with(&mut sim, |s: &mut Simulation| {
        if at_failure.is_none() && s.first_failure_time().is_some() {
            // Outer surface nodes: mean radius and radial velocity.
            let (mut r, mut v, mut n) = (0.0, 0.0, 0.0);
            for q in s.node_records().iter().filter(|q| q.i == nr) {
                let rr = q.x.hypot(q.y);
                r += rr;
                v += (q.u * q.x + q.v * q.y) / rr;
                n += 1.0;
            }
            let cells = s.cell_records();
            let eps = cells.iter().map(|c| c.eps_p).sum::<f64>() / cells.len() as f64;
            at_failure = Some((r / n, v / n, eps));
        }
    })
    .expect("the ring runs to the end");
    spall_tests::assert_audits(&mut sim, "ring", 1e-13, 1e-10);
    let (radius, v, eps_p) = at_failure.expect("the ring fails");
    Ring {
        t_fail: sim.first_failure_time().expect("failure"),
        fragments: sim.fragments(),
        rate: v / radius * 1e6,
        radius,
        eps_p,
    }
}

/// Grady's fragment count N = 2πr/s with s = (24Γ/(ρ ε̇²))^⅓ (SI units).
fn grady(r_cm: f64, rate: f64, gamma_j_m2: f64) -> f64 {
    let s = (24.0 * gamma_j_m2 / (16690.0 * rate * rate)).cbrt();
    2.0 * std::f64::consts::PI * r_cm * 1e-2 / s
}

/// Mott's count N = 2πr/s with s = √(2Y/(ργ))/ε̇ (SI units).
fn mott(r_cm: f64, rate: f64, y_pa: f64, gamma: f64) -> f64 {
    let s = (2.0 * y_pa / (16690.0 * gamma)).sqrt() / rate;
    2.0 * std::f64::consts::PI * r_cm * 1e-2 / s
}

#[test]
fn the_ring_fails_near_30_us_into_a_fragment_count_like_the_experiments() {
    let mut counts = Vec::new();
    let mut first = None;
    for seed in 1..=5 {
        let s = format!("material.0.failure.scatter.seed={seed}");
        let r = ring(&[&s], 4);
        println!(
            "ring seed {seed}: first failure {:.2} us, {} fragments (hoop rate at failure {:.3e} /s, radius {:.3} cm, mean eps_p {:.3})",
            r.t_fail, r.fragments, r.rate, r.radius, r.eps_p
        );
        assert!(
            (25.0..35.0).contains(&r.t_fail),
            "seed {seed}: {}",
            r.t_fail
        );
        assert!(
            (15..=35).contains(&r.fragments),
            "seed {seed}: {}",
            r.fragments
        );
        counts.push(r.fragments as f64);
        first.get_or_insert(r);
    }
    let n = counts.len() as f64;
    let mean = counts.iter().sum::<f64>() / n;
    let sd = (counts.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    println!(
        "ring fragments over 5 seeds: mean {mean:.1}, standard deviation {sd:.1} (experiments 21, 23, 26, 28)"
    );
    let r = first.expect("a run");
    // Y at failure: Johnson-Cook A + B eps_p^n (MPa -> Pa).
    let y = (185.0 + 675.0 * r.eps_p.powf(0.3)) * 1e6;
    println!(
        "Grady at the run's rate {:.3e} /s and radius {:.3} cm: {:.1} fragments for 34 kJ/m2, {:.1} for 14 kJ/m2; Mott with Y = {:.0} MPa: {:.1} (gamma 20), {:.1} (gamma 100)",
        r.rate,
        r.radius,
        grady(r.radius, r.rate, 34e3),
        grady(r.radius, r.rate, 14e3),
        y / 1e6,
        mott(r.radius, r.rate, y, 20.0),
        mott(r.radius, r.rate, y, 100.0),
    );
    // The derived rate at failure (docs/references.md: about 1.1e4 /s at 2.45 cm).
    assert!((0.5e4..2.0e4).contains(&r.rate), "rate {}", r.rate);
}

#[test]
fn the_fragment_count_over_three_meshes() {
    // Reported, not bounded tightly: fragmentation is mesh-sensitive (a cut
    // is one cell wide, and the scatter is drawn per cell).
    let mut out = Vec::new();
    for (nr, na) in [(3, 240), (4, 360), (6, 540)] {
        let cells = format!("mesh.cells=[{nr},{na}]");
        let r = ring(&[&cells], nr);
        println!(
            "ring {nr}x{na}: first failure {:.2} us, {} fragments",
            r.t_fail, r.fragments
        );
        out.push(r.fragments);
        assert!((20.0..40.0).contains(&r.t_fail), "{}", r.t_fail);
    }
    assert!(out.iter().all(|&f| f >= 5), "{out:?}");
}
