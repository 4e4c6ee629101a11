//! Conservation audits: mass is exact (cell masses never change in a Lagrange
//! step) and total energy, corrected for the work of boundaries and loads, is
//! conserved to round-off by the compatible update, in planar and axisymmetric
//! geometry, for gases and solids, with and without driven boundaries.

use spall_tests::run;

fn audit(rel: &str, overrides: &[&str]) {
    let mut sim = run(rel, overrides);
    let (m0, m1) = sim.masses();
    assert_eq!(m0, m1, "{rel}: mass must be exact");
    let a = sim.audit_energy();
    println!(
        "{rel}: {} cycles, energy initial {:.6e} final {:.6e} boundary work {:.6e}, relative error {:.2e}",
        sim.cycle(),
        a.initial,
        a.now.total(),
        a.boundary_work,
        a.relative_error
    );
    assert!(
        a.relative_error < 5e-13,
        "{rel}: energy error {}",
        a.relative_error
    );
}

#[test]
fn closed_gas_problems_conserve_energy() {
    audit("verify/sod.toml", &[]);
    audit("verify/noh.toml", &[]);
    audit(
        "verify/sedov.toml",
        &["mesh.cells=[30,30]", "time.t_end=0.3"],
    );
}

#[test]
fn impact_conserves_energy_planar_and_axisymmetric() {
    audit(
        "paper/impact_2d.toml",
        &["mesh.cells=[12,36]", "amr.max_levels=1"],
    );
    audit(
        "paper/impact_rz.toml",
        &["mesh.cells=[8,50]", "time.t_end=20.0"],
    );
}

#[test]
fn driven_problems_balance_energy_with_boundary_work() {
    // The piston pushes work into the copper; the plate's load drives it.
    let mut sim = run(
        "verify/piston.toml",
        &["mesh.cells=[200,1]", "time.t_end=60.0"],
    );
    let a = sim.audit_energy();
    assert!(a.boundary_work > 0.0, "the piston does positive work");
    println!(
        "verify/piston.toml: relative error {:.2e}",
        a.relative_error
    );
    assert!(
        a.relative_error < 5e-13,
        "piston energy error {}",
        a.relative_error
    );
    audit(
        "paper/vibrating_plate_2d.toml",
        &["mesh.cells=[4,24]", "time.t_end=120.0"],
    );
}
