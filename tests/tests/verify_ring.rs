//! The expanding tantalum ring (paper §6, docs/references.md §1.3):
//! `paper/expanding_ring.toml`, Johnson–Cook failure with a seeded ±50%
//! uniform scatter of the failure strain.
//!
//! * the first failure at 28.45–28.67 µs (paper: about 30) over seeds 1–5;
//! * 20, 21, 21, 21, 20 fragments over those seeds (experiments: 21, 23,
//!   26, 28), mean 20.6, standard deviation 0.5;
//! * the count over three meshes, 16 / 20 / 27, growing with resolution
//!   (a cut is one cell wide and the scatter is drawn per cell);
//! * Grady's and Mott's estimates from the run's own strain rate at failure
//!   (1.04e4 /s at r = 2.42 cm): 19.8–26.7 and 24.9 fragments.
//!
//! Each figure is the one docs/verification.md states, held to its last
//! stated digit; the fragment counts exactly.

use spall_solver::Simulation;
use spall_tests::{assert_figure, assert_within, build, run_with};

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
    spall_tests::assert_audits(&mut sim, "ring", 1e-14, 5e-13);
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
            (28.445..=28.675).contains(&r.t_fail),
            "seed {seed}: first failure {} outside 28.45-28.67 us",
            r.t_fail
        );
        assert_eq!(
            r.fragments,
            [20, 21, 21, 21, 20][seed - 1],
            "seed {seed}: fragments"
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
    // The rate at failure and the radius (docs/references.md derives about
    // 1.1e4 /s at 2.45 cm; the run gives 1.04e4 at 2.42), and the theories'
    // counts from them.
    assert_figure("hoop rate at failure", r.rate, 1.04e4, 5e-3);
    assert_within("radius at failure", r.radius, 2.42, 5e-3);
    assert_within("Grady, 34 kJ/m2", grady(r.radius, r.rate, 34e3), 19.8, 0.05);
    assert_within("Grady, 14 kJ/m2", grady(r.radius, r.rate, 14e3), 26.7, 0.05);
    assert_within(
        "Mott, gamma 20",
        mott(r.radius, r.rate, y, 20.0),
        24.9,
        0.05,
    );
}

#[test]
fn the_fragment_count_over_three_meshes() {
    // Fragmentation is mesh-sensitive (a cut is one cell wide, and the
    // scatter is drawn per cell): the count grows with resolution,
    // 16 / 20 / 27, the first failure 28.0 / 28.6 / 29.0 µs.
    let mut out = Vec::new();
    let t_want = [28.0, 28.6, 29.0];
    for (k, (nr, na)) in [(3, 240), (4, 360), (6, 540)].into_iter().enumerate() {
        let cells = format!("mesh.cells=[{nr},{na}]");
        let r = ring(&[&cells], nr);
        println!(
            "ring {nr}x{na}: first failure {:.2} us, {} fragments",
            r.t_fail, r.fragments
        );
        out.push(r.fragments);
        assert_within(
            &format!("first failure on {nr}x{na}"),
            r.t_fail,
            t_want[k],
            0.05,
        );
    }
    assert_eq!(out, [16, 20, 27], "fragments over the three meshes");
}
