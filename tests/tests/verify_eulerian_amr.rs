//! The Eulerian mode on an AMR hierarchy (docs/verification.md, "Eulerian
//! on a hierarchy"): every level returns to its initial mesh after each
//! step, the fine levels draw what crosses their interfaces from the coarse
//! state, and the coarse cells outside a finer level take the fine fluxes
//! through its faces in place of their own (Berger–Colella refluxing).
//! A uniform flow across the interfaces of three levels stays uniform; the
//! Sedov blast on three levels puts its shock where the uniform finest mesh
//! does and resolves the peak better than the base level alone; mass is
//! conserved to round-off.

use spall_tests::exact::sedov::Sedov;
use spall_tests::{assert_figure, assert_within, run, run_with};

/// A cold gas (no pressure: the free faces, open in the Eulerian mode, exert
/// no force on it) flowing at (0.7, −0.4) through a box with a static level
/// 1 and level 2 in its middle, for longer than the flow takes to cross
/// them.
const UNIFORM_FLOW: &str = r#"
[scene]
title = "uniform flow across three levels"
geometry = "planar"
[time]
t_end = 0.6
dt_initial = 2.0e-3
dt_max = 2.0e-3
[[material]]
name = "gas"
rho0 = 1.3
eos = { kind = "ideal_gas", gamma = 1.4 }
[mesh]
kind = "box"
lo = [0.0, 0.0]
hi = [1.0, 0.6]
cells = [30, 18]
max_patch = 8
[[region]]
material = "gas"
velocity = [0.7, -0.4]
energy = 0.0
[ale]
enabled = true
mode = "eulerian"
[amr]
max_levels = 3
max_patch = 12
regrid_interval = 4
[[amr.static]]
level = 1
box = { lo = [0.25, 0.15], hi = [0.75, 0.45] }
[[amr.static]]
level = 2
box = { lo = [0.4, 0.25], hi = [0.6, 0.35] }
"#;

/// The largest deviations of density, specific energy and velocity from
/// the uniform state of [`UNIFORM_FLOW`] on `levels` levels.
fn uniform_flow(levels: usize) -> [f64; 3] {
    let text = if levels == 1 {
        UNIFORM_FLOW
            .split("[amr]")
            .next()
            .expect("scene")
            .to_string()
    } else {
        UNIFORM_FLOW.replace("max_levels = 3", &format!("max_levels = {levels}"))
    };
    let mut sim = spall_solver::Simulation::from_text(&text, &[]).expect("scene");
    assert_eq!(sim.hierarchy().levels.len(), levels, "levels at the start");
    run_with(&mut sim, |_| {}).expect("run");
    assert_eq!(sim.hierarchy().levels.len(), levels, "levels at the end");
    assert_eq!(sim.cycle(), 300);
    let mut worst = [0.0f64; 3];
    for c in sim.cell_records() {
        worst[0] = worst[0].max((c.rho - 1.3).abs());
        worst[1] = worst[1].max(c.e.abs());
    }
    for n in sim.node_records() {
        worst[2] = worst[2].max((n.u - 0.7).abs().max((n.v + 0.4).abs()));
    }
    println!(
        "uniform flow on {levels} level(s), {} cycles: |rho - 1.3| <= {:.2e}, |e| <= {:.2e}, |u - u0| <= {:.2e}",
        sim.cycle(),
        worst[0],
        worst[1],
        worst[2]
    );
    worst
}

#[test]
fn a_uniform_flow_across_the_interfaces_of_three_levels_stays_uniform() {
    let one = uniform_flow(1);
    let three = uniform_flow(3);
    // docs/verification.md: after 300 remaps (the flow crosses the fine
    // levels twice), the density within 1e-11 of the uniform 1.3 on three
    // levels (9.4e-12; one level 2.5e-12: the round-off of the swept
    // volumes, relatively larger on the finer cells), energy and velocity
    // within 1e-13.
    assert!(one[0] < 3e-12, "density on one level {one:?}");
    assert!(three[0] < 1e-11, "density on three levels {three:?}");
    assert!(
        three[1] < 1e-13 && three[2] < 1e-13,
        "energy, velocity {three:?}"
    );
}

/// The Eulerian Sedov blast of docs/verification.md in a closed quarter
/// plane (walls all round: the shock stays inside, so the audit sees every
/// gram): `levels` levels from a `base`² mesh, tagged on the density.
fn sedov(base: usize, levels: usize) -> spall_solver::Simulation {
    let set = [
        "ale.enabled=true".to_string(),
        "ale.mode=\"eulerian\"".into(),
        "boundary=[{side='x-',kind='wall'},{side='y-',kind='wall'},{side='x+',kind='wall'},{side='y+',kind='wall'}]".into(),
        format!("mesh.cells=[{base},{base}]"),
        "mesh.max_patch=10".into(),
        format!("amr.max_levels={levels}"),
        "amr.indicator=[{field='density', threshold=0.02}]".into(),
    ];
    let set: Vec<&str> = set.iter().map(String::as_str).collect();
    run(
        "verify/sedov.toml",
        if levels == 1 { &set[..5] } else { &set },
    )
}

/// Shock radius and peak density of a quarter-plane run's cells (shells of
/// the finest cell size `h`).
fn shock(sim: &spall_solver::Simulation, h: f64) -> (f64, f64) {
    let cells = sim.cell_records();
    spall_tests::shock_from_profile(cells.iter().map(|c| (c.x.hypot(c.y), c.rho)), h, 1.2, 1.0)
}

#[test]
fn the_sedov_blast_on_three_eulerian_levels_sharpens_the_peak_and_keeps_the_mass() {
    let exact = Sedov::new(2, 1.4, 1.0, 0.311357).shock_radius(1.0);
    let h = 1.2 / 180.0;
    let mut amr = sedov(20, 3);
    let (r3, peak3) = shock(&amr, h);
    let base = sedov(20, 1);
    let (r1, peak1) = shock(&base, 1.2 / 20.0);
    let (m0, m1) = amr.masses();
    let e3 = amr.audit_energy().relative_error;
    println!(
        "Sedov Eulerian, 3 levels from 20x20 ({} cycles, {} cells at the end): shock {r3:.4} ({:+.2}% of exact {exact:.4}), peak {peak3:.3}; mass {:.1e}, energy {e3:.2e}",
        amr.cycle(),
        amr.hierarchy().num_cells(),
        100.0 * (r3 - exact) / exact,
        (m1 - m0) / m0
    );
    println!("  base 20x20 alone: shock {r1:.4}, peak {peak1:.3}");
    // docs/verification.md, "Eulerian on a hierarchy": the uniform 180x180
    // mesh (the finest level everywhere; `spall bench` scale, 70 s here)
    // puts the shock at 0.7544 with a peak of 5.268; three levels from
    // 20x20 put it at 0.7649 (1.4% further out) with a peak of 5.516, the
    // base alone at 0.7799 with 3.450.
    assert_eq!(amr.hierarchy().levels.len(), 3);
    assert_within("shock radius on 3 levels", r3, 0.7649, 1e-4);
    assert_figure("peak density on 3 levels", peak3, 5.516, 5e-3);
    assert_within("shock radius of the base alone", r1, 0.7799, 1e-4);
    assert_figure("peak density of the base alone", peak1, 3.450, 5e-3);
    assert!(
        peak3 > peak1 && peak3 < 6.0,
        "peak {peak3} against the base's {peak1}"
    );
    // Mass to round-off over the refluxed interfaces and the regrids.
    assert!(((m1 - m0) / m0).abs() < 1e-14, "mass {m0} -> {m1}");
    // Energy: measured, not conserved (the interface nodes' momentum is
    // remapped by the coarse level against the region the finer one
    // covers): 1.33e-2 on three levels; the two-level run below 1.23e-5.
    assert_within("energy error on 3 levels", e3, 1.33e-2, 5e-4);
}

#[test]
fn the_sedov_blast_on_two_eulerian_levels_keeps_mass_and_energy() {
    let mut sim = sedov(20, 2);
    let (m0, m1) = sim.masses();
    let e = sim.audit_energy().relative_error;
    let (r, peak) = shock(&sim, 1.2 / 60.0);
    println!(
        "Sedov Eulerian, 2 levels from 20x20: shock {r:.4}, peak {peak:.3}, mass {:.1e}, energy {e:.2e}",
        (m1 - m0) / m0
    );
    assert_eq!(sim.hierarchy().levels.len(), 2);
    assert!(((m1 - m0) / m0).abs() < 1e-14, "mass {m0} -> {m1}");
    assert_within("energy error on 2 levels", e, 1.23e-5, 3e-7);
}
