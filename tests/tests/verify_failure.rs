//! Johnson–Cook damage and failure (paper eq. 9–11) in a run: the copper
//! strip of `verify/tension_strip.toml`, pulled apart with a weak band
//! across its middle. The unit tests of the damage law (D = εp/ε_f exactly at
//! constant triaxiality and rate) and of the fragment counter (hand-made
//! patterns, periodic wrap) are in the solver crate.

use spall_solver::Simulation;
use spall_tests::{assert_figure, assert_within, run};

const SCENE: &str = "verify/tension_strip.toml";

/// Failed cells (by centroid x) and, for each, that it carries no deviator
/// and no tension.
fn failed_cells(sim: &Simulation) -> Vec<f64> {
    let mut xs = Vec::new();
    for p in &sim.hierarchy().levels[0].patches {
        let s = p.cell.strength.as_ref().expect("strength fields");
        for j in 0..p.ext.ny as isize {
            for i in 0..p.ext.nx as isize {
                let c = p.ext.cell(i, j);
                if s.damage_0[c] >= 1.0 {
                    assert_eq!(
                        (s.stress_xx_0[c], s.stress_yy_0[c], s.stress_xy_0[c]),
                        (0.0, 0.0, 0.0),
                        "a failed cell carries no deviator"
                    );
                    assert!(p.cell.pressure_0[c] >= 0.0, "no tension");
                    xs.push(
                        spall_solver::kernels::quad::lagrange::volume::cell_centroid(p, i, j)[0],
                    );
                }
            }
        }
    }
    xs
}

/// docs/verification.md: mass exact, energy 1.5e-13 on the strip.
fn audit_ok(sim: &mut Simulation, what: &str) {
    spall_tests::assert_audits(sim, what, 1e-14, 5e-13);
}

#[test]
fn the_weak_band_fails_and_the_strip_parts_in_two() {
    let mut sim = run(SCENE, &[]);
    audit_ok(&mut sim, "strip");
    let xs = failed_cells(&sim);
    let t = sim.first_failure_time().expect("a failure");
    println!(
        "tension strip: {} failed cells at x = {xs:.3?}, first failure at {t:.3} us, {} fragments, max damage {:.4}",
        xs.len(),
        sim.fragments(),
        sim.maxima().damage
    );
    // Exactly the weak band (two columns of four cells), nothing else.
    assert_eq!(xs.len(), 8);
    assert!(xs.iter().all(|x| (0.95..1.05).contains(x)), "{xs:?}");
    assert_eq!(sim.failed_cells(), 8);
    assert_eq!(sim.fragments(), 2);
    // docs/verification.md: the first failure at 29.93 µs.
    assert_within("first failure", t, 29.93, 0.01);
    // The two halves separate: the band's cells have opened up.
    let rho_band: Vec<f64> = sim
        .cell_records()
        .iter()
        .filter(|c| c.failed)
        .map(|c| c.rho)
        .collect();
    assert!(rho_band.iter().all(|r| *r < 8.93), "{rho_band:?}");
}

#[test]
fn without_the_band_nothing_fails_and_void_fails_the_same_cells() {
    let mut whole = run(SCENE, &["region=[{material='copper'}]"]);
    audit_ok(&mut whole, "no band");
    let d = whole.maxima().damage;
    println!("strip without the weak band: max damage {d:.4} at 40 us");
    // docs/verification.md: max D = 0.604 at 40 µs, below failure.
    assert_within("max damage without the band", d, 0.604, 1e-3);
    assert_eq!(whole.failed_cells(), 0);
    assert_eq!(whole.fragments(), 1);
    assert_eq!(whole.first_failure_time(), None);
    let mut void = run(SCENE, &["material.1.failure.failed='void'"]);
    audit_ok(&mut void, "void");
    let xs = failed_cells(&void);
    assert_eq!(xs.len(), 8);
    for c in void.cell_records().iter().filter(|c| c.failed) {
        assert_eq!(c.p, 0.0, "a void cell carries nothing");
    }
    assert_eq!(void.fragments(), 2);
}

#[test]
fn damage_is_advected_by_the_remap_and_failure_follows_it() {
    // Relaxed ALE: the band's interfaces are Lagrangian, the copper either
    // side is remapped with its damage; the same band fails.
    let mut sim = run(SCENE, &["ale.enabled=true"]);
    audit_ok(&mut sim, "strip, ALE");
    let xs = failed_cells(&sim);
    println!(
        "tension strip, relaxed ALE: {} failed cells, first failure at {:?}",
        xs.len(),
        sim.first_failure_time()
    );
    assert_eq!(xs.len(), 8);
    assert_eq!(sim.fragments(), 2);
    assert_eq!(
        sim.ale().expect("ale").remaps,
        sim.cycle(),
        "relaxed every cycle"
    );
    // docs/verification.md: first at 29.99 µs relaxed (29.93 Lagrangian).
    let t = sim.first_failure_time().expect("a failure");
    assert_within("first failure, relaxed", t, 29.99, 0.01);
}

#[test]
fn on_an_amr_hierarchy_the_band_fails_on_the_fine_level() {
    // A static level-1 box (ratio 3) over the middle of the strip: the band
    // is resolved three times finer, damage is refined and coarsened with
    // the other history variables, and fragments are counted on the
    // composite mesh.
    let mut sim = run(
        SCENE,
        &[
            "amr.max_levels=2",
            "amr.static=[{level=1, box={lo=[0.8,0.0], hi=[1.2,0.2]}}]",
        ],
    );
    let a = sim.audit_energy();
    println!(
        "tension strip, static AMR box: {} failed cells, first failure {:?}, {} fragments, energy error {:.2e}, cells per level {:?}",
        sim.failed_cells(),
        sim.first_failure_time(),
        sim.fragments(),
        a.relative_error,
        sim.hierarchy().cells_per_level()
    );
    assert_eq!(sim.hierarchy().levels.len(), 2);
    // The coarse-fine interfaces cost 6.6e-4 of the energy
    // (docs/verification.md, "AMR"); mass stays exact.
    assert_figure("energy error on 2 levels", a.relative_error, 6.62e-4, 5e-3);
    let (m0, m1) = sim.masses();
    assert!(((m1 - m0) / m0).abs() < 1e-14, "mass {m0} -> {m1}");
    let failed: Vec<_> = sim
        .cell_records()
        .into_iter()
        .filter(|c| c.failed)
        .collect();
    // docs/verification.md: 48 fine cells fail, 4 fragments on the
    // composite mesh, the first failure at 29.2 µs.
    assert_eq!(failed.len(), 48);
    assert_eq!(sim.failed_cells(), 48);
    assert!(
        failed
            .iter()
            .all(|c| c.level == 1 && (0.9..1.1).contains(&c.x)),
        "{failed:?}"
    );
    assert_eq!(sim.fragments(), 4);
    let t = sim.first_failure_time().expect("failure");
    assert_within("first failure on 2 levels", t, 29.21, 0.01);
}

#[test]
fn fragments_are_counted_across_patch_boundaries() {
    // The same strip split into 5 x 1 patches of 8 x 4 cells (the band's
    // cut lies on a patch boundary at x = 1.0): the same cells fail and the
    // same two bodies are counted; the result does not depend on the split.
    let one = run(SCENE, &[]);
    let split = run(SCENE, &["mesh.max_patch=8"]);
    assert_eq!(split.hierarchy().levels[0].patches.len(), 5);
    assert_eq!(split.fragments(), 2);
    let bits = |s: &Simulation| {
        s.cell_records()
            .iter()
            .map(|c| (c.damage.to_bits(), c.failed))
            .collect::<Vec<_>>()
    };
    assert!(
        bits(&one) == bits(&split),
        "bit-identical damage and failure"
    );
}
