//! A scene pays only for what it uses: the buffers a stage or a sweep needs
//! only while it runs are lent by the worker thread, not kept per patch
//! (the figures per cell are `spall bench`'s memory study).

use spall_solver::Simulation;
use spall_solver::kernels::quad::lagrange::Scratch;
use spall_tests::build;

/// `scene` with `sets` after `steps` steps.
fn stepped(scene: &str, sets: &[&str], steps: usize) -> Simulation {
    let mut sim: Simulation = build(scene, sets);
    for _ in 0..steps {
        sim.step().expect("step");
    }
    sim
}

/// Patches on each level whose Lagrange scratch `holds` something.
fn kept(sim: &Simulation, holds: impl Fn(&Scratch) -> bool) -> Vec<usize> {
    let levels = &sim.hierarchy().levels;
    levels
        .iter()
        .map(|l| l.work.iter().filter(|w| holds(&w.lagrange)).count())
        .collect()
}

/// Patches on each level.
fn patches(sim: &Simulation) -> Vec<usize> {
    let levels = &sim.hierarchy().levels;
    levels.iter().map(|l| l.patches.len()).collect()
}

/// Corner forces kept per patch on each level.
fn kept_corners(sim: &Simulation) -> Vec<usize> {
    kept(sim, |s| !s.corner.is_empty())
}

/// Viscous forces and edge viscosities kept per patch on each level.
fn kept_viscous(sim: &Simulation) -> Vec<usize> {
    kept(sim, |s| {
        !s.visc_corner.is_empty() && !s.viscosity.is_empty()
    })
}

#[test]
fn corner_forces_are_kept_only_where_a_finer_level_reads_them() {
    // One level: no patch keeps corner forces between steps.
    let one = stepped(
        "paper/impact_2d.toml",
        &["amr.max_levels=1", "mesh.max_patch=6"],
        5,
    );
    assert!(one.hierarchy().levels[0].patches.len() > 1);
    assert_eq!(kept_corners(&one), vec![0]);
    // Three levels: the two coarse ones keep theirs (the finer level's
    // reflux reads them), the finest lends.
    let mut three = stepped("paper/impact_2d.toml", &[], 12);
    let n = patches(&three);
    assert_eq!(kept_corners(&three), [n[0], n[1], 0]);
    // Kept, when asked, on every level (and the run goes on).
    three.set_keep_corners(true);
    three.step().expect("step");
    assert_eq!(kept_corners(&three), patches(&three));
}

#[test]
fn a_lean_run_keeps_viscous_forces_only_where_it_keeps_corner_forces() {
    // By default every patch keeps the viscous forces of its step (the
    // last step without a regrid after it: a regrid's new patches make
    // theirs at their first step).
    let mut three = stepped("paper/impact_2d.toml", &[], 12);
    three.set_regridding(false).expect("regrid off");
    three.step().expect("step");
    assert_eq!(kept_viscous(&three), patches(&three));
    // Lean (the scene key): the finest level, which lends its corner
    // forces, keeps no viscous forces either; the coarse levels keep both.
    let mut lean = stepped("paper/impact_2d.toml", &["memory.lean=true"], 12);
    lean.set_regridding(false).expect("regrid off");
    lean.step().expect("step");
    let n = patches(&lean);
    assert_eq!(n.len(), 3);
    assert_eq!(kept_viscous(&lean), [n[0], n[1], 0]);
    assert_eq!(kept_corners(&lean)[2], 0);
    // Axisymmetric runs keep their corner forces, hence their viscous ones.
    let rz = stepped(
        "paper/impact_rz.toml",
        &["memory.lean=true", "amr.max_levels=1"],
        1,
    );
    assert_eq!(kept_viscous(&rz), patches(&rz));
}

#[test]
fn remap_fluxes_are_lent_for_a_sweep_only() {
    let sim = stepped("verify/impact_ale.toml", &["mesh.max_patch=8"], 4);
    let level = &sim.hierarchy().levels[0];
    assert!(level.patches.len() > 1);
    for (p, w) in level.patches.iter().zip(&level.work) {
        // Remapped (the scene remaps every cycle) and holding no fluxes.
        assert!(w.ale.is_prepared(p.ext));
        assert_eq!(w.ale.lent_bytes(), 0, "a patch kept its sweep buffers");
    }
}

/// The optional cell arrays of every patch of every level: (deviator and
/// εp carried, damage and scatter carried with their full length).
fn carried(sim: &Simulation) -> Vec<(bool, bool)> {
    sim.hierarchy()
        .levels
        .iter()
        .flat_map(|l| &l.patches)
        .map(|p| match &p.cell.strength {
            None => (false, false),
            Some(s) => {
                let len = p.cell.mass.len();
                assert_eq!(s.eps_p_0.len(), len);
                let d = [&s.damage_0, &s.damage_1, &s.failure_scale];
                if s.has_damage() {
                    assert!(d.iter().all(|a| a.len() == len), "damage arrays short");
                } else {
                    assert!(d.iter().all(|a| a.is_empty()), "damage arrays kept");
                }
                (true, s.has_damage())
            }
        })
        .collect()
}

#[test]
fn damage_arrays_exist_only_where_a_material_can_fail() {
    // Strength without failure, on three levels through regrids and
    // coarsening: deviator and εp, no damage or scatter.
    let plastic = stepped("paper/impact_2d.toml", &[], 12);
    assert_eq!(plastic.hierarchy().levels.len(), 3);
    assert!(carried(&plastic).iter().all(|&c| c == (true, false)));
    // The same with Johnson–Cook failure: damage everywhere, and it grows.
    let jc =
        "material.0.failure={kind='johnson_cook', d1=0.13, d2=0.13, d3=-1.5, d4=0.011, d5=0.0}";
    let failing = stepped("paper/impact_2d.toml", &[jc], 12);
    assert!(carried(&failing).iter().all(|&c| c == (true, true)));
    let damage = failing.hierarchy().levels.iter().flat_map(|l| &l.patches);
    let most = damage
        .filter_map(|p| p.cell.strength.as_ref())
        .flat_map(|s| s.damage_0.iter().copied())
        .fold(0.0, f64::max);
    assert!(most > 0.0, "no damage accumulated");
    // A gas: no strength arrays at all; the ALE impact of a solid without
    // failure remaps without damage arrays.
    let gas = stepped("verify/sod.toml", &[], 0);
    assert!(carried(&gas).iter().all(|&c| c == (false, false)));
    let ale = stepped("verify/impact_ale.toml", &["mesh.max_patch=8"], 4);
    assert!(carried(&ale).iter().all(|&c| c == (true, false)));
}
