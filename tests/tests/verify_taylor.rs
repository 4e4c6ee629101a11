//! Taylor impact of the aluminium cylinder in axisymmetric geometry against
//! Wilkins & Guinan's experiment (docs/references.md §1.2): Lf/L0 = 0.855 at 250 m/s.
//!
//! The paper's strength law is Steinberg-Guinan 6061-T6 without its pressure,
//! temperature and Ymax terms, and the wall is frictionless: the converged
//! answer of this model is Lf/L0 = 0.825, 3.5% below the interpolated
//! experiment (pressure hardening and anvil friction both shorten the mushroom
//! less). The test asserts mesh convergence to within 1% and agreement with
//! the experiment to within 4.5%.

use spall_tests::{build, run_with};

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
        audit.relative_error < 1e-9,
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
    assert!(
        (coarse - fine).abs() < 0.01,
        "not converged: {coarse} vs {fine}"
    );
    assert!((fine - 0.855).abs() < 0.045 * 0.855, "Lf/L0 = {fine}");
    assert!(
        eps > 0.8,
        "the foot must flow plastically (max eps_p {eps})"
    );
}
