//! Planar Noh problem (docs/references.md §2): post-shock plateau density 4,
//! pressure 4/3, specific energy 1/2, shock at x = 0.2 at t = 0.6.

use spall_tests::exact::noh;
use spall_tests::{assert_within, run};

#[test]
fn noh_plateau_and_shock_position() {
    for n in [100, 200] {
        let cells = format!("mesh.cells=[{n},1]");
        let mut sim = run("verify/noh.toml", &[&cells]);
        let t = sim.time();
        let ex = noh::state(1, 5.0 / 3.0, 1.0, 1.0, 0.1, t);
        let cells = sim.cell_records();
        // The plateau away from the wall-heating cells and the shock.
        let plateau: Vec<_> = cells.iter().filter(|c| c.x > 0.05 && c.x < 0.17).collect();
        let rho = plateau.iter().map(|c| c.rho).sum::<f64>() / plateau.len() as f64;
        let p = plateau.iter().map(|c| c.p).sum::<f64>() / plateau.len() as f64;
        let e = plateau.iter().map(|c| c.e).sum::<f64>() / plateau.len() as f64;
        println!("Noh N = {n}: plateau rho {rho:.5}, p {p:.5}, e {e:.5}");
        // docs/verification.md: rho 3.9995 / 4.0000, p 1.3333, e 0.5000
        // (exact 4, 4/3, 1/2), held to their last stated digit.
        let want_rho = if n == 100 { 3.9995 } else { 4.0 };
        assert_within("plateau density", rho, want_rho, 1e-4);
        assert_within("plateau pressure", p, ex.p, 1e-4);
        assert_within("plateau energy", e, ex.e, 1e-4);
        // Shock: where the density crosses 2.5 (between 1 and 4).
        let x_shock = cells
            .windows(2)
            .find(|w| w[0].rho > 2.5 && w[1].rho <= 2.5)
            .map(|w| 0.5 * (w[0].x + w[1].x))
            .expect("a shock");
        let want = noh::shock_radius(5.0 / 3.0, 1.0, t);
        println!("Noh N = {n}: shock at {x_shock:.4} (exact {want:.4})");
        // The captured shock sits 0.003 / 0.0015 ahead of the exact 0.2
        // (docs/verification.md: 0.203 / 0.2015): its smearing halves with h.
        let got = if n == 100 { 0.203 } else { 0.2015 };
        assert!((want - 0.2).abs() < 1e-12, "exact shock {want}");
        assert_within("shock position", x_shock, got, 5e-4);
        // The free end does no work on a cold gas and the wall none: closed.
        let audit = sim.audit_energy();
        assert!(
            audit.relative_error < 1e-12,
            "energy error {}",
            audit.relative_error
        );
        let (m0, m1) = sim.masses();
        assert_eq!(m0, m1);
    }
}
