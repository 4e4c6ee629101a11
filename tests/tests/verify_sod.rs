//! Sod's shock tube, Lagrangian, against the exact Riemann solution
//! (docs/references.md §2): L1 density error at three resolutions and the observed
//! order, the star state, and the conservation audit of a closed tube.

use spall_tests::exact::riemann::{Primitive, RiemannSolution};
use spall_tests::{assert_figure, assert_within, observed_order, run};

const T: f64 = 0.25;

fn exact() -> RiemannSolution {
    RiemannSolution::solve(
        Primitive::new(1.0, 0.0, 1.0),
        Primitive::new(0.125, 0.0, 0.1),
        1.4,
    )
}

/// L1 density error over the tube, each cell weighted by its current length.
fn l1_density(n: usize) -> (f64, spall_solver::Simulation) {
    let cells = format!("mesh.cells=[{n},1]");
    let sim = run("verify/sod.toml", &[&cells]);
    let ex = exact();
    let mut err = 0.0;
    for c in sim.cell_records() {
        let width = c.volume / 0.01;
        let rho = ex.sample((c.x - 0.5) / T).rho;
        err += (c.rho - rho).abs() * width;
    }
    (err, sim)
}

#[test]
fn sod_converges_to_the_exact_solution() {
    let ns = [100, 200, 400];
    let mut errs = Vec::new();
    for &n in &ns {
        let (e, mut sim) = l1_density(n);
        // Closed tube: mass exact, energy to round-off.
        let (m0, m1) = sim.masses();
        assert_eq!(m0, m1, "mass must be exact");
        let audit = sim.audit_energy();
        assert!(
            audit.relative_error < 1e-12,
            "energy error {}",
            audit.relative_error
        );
        println!("Sod N = {n}: L1(rho) = {e:.5e}, cycles {}", sim.cycle());
        errs.push(e);
    }
    let h: Vec<f64> = ns.iter().map(|n| 1.0 / *n as f64).collect();
    let order = observed_order(&h, &errs);
    println!("Sod observed order {order:.3}");
    assert!(
        errs[0] > errs[1] && errs[1] > errs[2],
        "errors must fall: {errs:?}"
    );
    // Discontinuities limit any capturing scheme to first order or less in L1;
    // the method's is 1.01 (docs/verification.md), held with its errors.
    for (k, want) in [5.51e-3, 2.72e-3, 1.35e-3].into_iter().enumerate() {
        assert_figure(&format!("L1(rho) at N = {}", ns[k]), errs[k], want, 5e-3);
    }
    assert_within("observed order", order, 1.01, 0.01);
}

#[test]
fn sod_star_state_matches() {
    let (_, sim) = l1_density(400);
    let ex = exact();
    // Sample the plateaus away from the waves: between the contact (0.732) and
    // the shock (0.938), and between the rarefaction tail (0.482) and the contact.
    let cells = sim.cell_records();
    let mean = |lo: f64, hi: f64, f: &dyn Fn(&spall_solver::diagnostics::CellRecord) -> f64| {
        let v: Vec<f64> = cells
            .iter()
            .filter(|c| c.x > lo && c.x < hi)
            .map(f)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let p_star = mean(0.55, 0.9, &|c| c.p);
    let rho_l = mean(0.53, 0.70, &|c| c.rho);
    let rho_r = mean(0.77, 0.92, &|c| c.rho);
    assert!(
        (p_star - ex.p_star).abs() < 0.005 * ex.p_star,
        "p* {p_star} vs {}",
        ex.p_star
    );
    assert!(
        (rho_l - ex.rho_star_left).abs() < 0.01 * ex.rho_star_left,
        "rho*L {rho_l}"
    );
    assert!(
        (rho_r - ex.rho_star_right).abs() < 0.01 * ex.rho_star_right,
        "rho*R {rho_r}"
    );
    // The shock: the first cell (from the right) above the mid density.
    let mid = 0.5 * (0.125 + ex.rho_star_right);
    let x_shock = cells
        .iter()
        .rev()
        .find(|c| c.rho > mid)
        .map(|c| c.x)
        .unwrap_or(0.0);
    let want = 0.5 + 1.75216 * T;
    assert!(
        (x_shock - want).abs() < 0.01,
        "shock at {x_shock}, exact {want}"
    );
}
