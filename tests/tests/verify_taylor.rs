//! Taylor impact of the aluminium cylinder in axisymmetric geometry against
//! Wilkins & Guinan's experiment (docs/references.md §1.2): Lf/L0 = 0.855 at 250 m/s.
//!
//! The paper's strength law is Steinberg-Guinan 6061-T6 without its pressure,
//! temperature and Ymax terms, and the wall is frictionless: the converged
//! answer of this model is Lf/L0 = 0.825, 3.5% below the interpolated
//! experiment (pressure hardening and anvil friction both shorten the mushroom
//! less). The test holds the two meshes' lengths (0.828, 0.825) to 5e-4 and
//! their convergence within 0.4%.

use spall_tests::{assert_within, build, run_with};

/// Final length: the tip height averaged over 30-45 us, after the bar has
/// stopped (it rings elastically about its final shape on the wall).
fn final_length(nr: usize, nz: usize) -> (f64, f64) {
    let cells = format!("mesh.cells=[{nr},{nz}]");
    let mut sim = build("paper/impact_rz.toml", &[&cells, "time.t_end=45.0"]);
    let mut tips = Vec::new();
    run_with(&mut sim, |s| {
        if s.time() > 30.0 {
            tips.push(s.probe_values()[1]);
        }
    })
    .expect("Taylor runs");
    let audit = sim.audit_energy();
    assert!(
        audit.relative_error < 5e-13,
        "energy audit {}",
        audit.relative_error
    );
    let lf = tips.iter().sum::<f64>() / tips.len() as f64;
    (lf / 2.347, sim.maxima().eps_p)
}

#[test]
fn taylor_final_length_against_wilkins_guinan() {
    let (coarse, _) = final_length(8, 50);
    let (fine, eps) = final_length(16, 100);
    println!(
        "Taylor RZ: Lf/L0 = {coarse:.4} (8x50), {fine:.4} (16x100); max eps_p {eps:.3}; experiment 0.855"
    );
    // docs/verification.md: 0.828 / 0.825, converged within 0.3% between
    // the meshes, 3.5% short of the interpolated experiment's 0.855 (the
    // paper's strength law without its pressure, temperature and Ymax terms).
    assert_within("Lf/L0 on 8x50", coarse, 0.828, 5e-4);
    assert_within("Lf/L0 on 16x100", fine, 0.825, 5e-4);
    assert!(
        (coarse - fine).abs() < 0.004 * fine,
        "not converged within 0.4%: {coarse} vs {fine}"
    );
    assert!(
        eps > 0.8,
        "the foot must flow plastically (max eps_p {eps})"
    );
}
