//! A scene pays only for what it uses: the buffers a stage or a sweep needs
//! only while it runs are lent by the worker thread, not kept per patch
//! (the figures per cell are `spall bench`'s memory study).

use spall_solver::Simulation;
use spall_tests::build;

/// Corner forces kept per patch on each level after some steps.
fn kept_corners(sim: &Simulation) -> Vec<usize> {
    sim.hierarchy()
        .levels
        .iter()
        .map(|l| {
            l.work
                .iter()
                .filter(|w| !w.lagrange.corner.is_empty())
                .count()
        })
        .collect()
}

#[test]
fn corner_forces_are_kept_only_where_a_finer_level_reads_them() {
    // One level: no patch keeps corner forces between steps.
    let mut one: Simulation = build(
        "paper/impact_2d.toml",
        &["amr.max_levels=1", "mesh.max_patch=6"],
    );
    for _ in 0..5 {
        one.step().expect("step");
    }
    assert!(one.hierarchy().levels[0].patches.len() > 1);
    assert_eq!(kept_corners(&one), vec![0]);
    // Three levels: the two coarse ones keep theirs (the finer level's
    // reflux reads them), the finest lends.
    let mut three: Simulation = build("paper/impact_2d.toml", &[]);
    for _ in 0..12 {
        three.step().expect("step");
    }
    let levels = &three.hierarchy().levels;
    assert_eq!(levels.len(), 3);
    let kept = kept_corners(&three);
    assert_eq!(kept[0], levels[0].patches.len());
    assert_eq!(kept[1], levels[1].patches.len());
    assert_eq!(kept[2], 0);
    // Kept, when asked, on every level (and the run goes on).
    three.set_keep_corners(true);
    three.step().expect("step");
    let all: Vec<usize> = three
        .hierarchy()
        .levels
        .iter()
        .map(|l| l.patches.len())
        .collect();
    assert_eq!(kept_corners(&three), all);
}

#[test]
fn remap_fluxes_are_lent_for_a_sweep_only() {
    let mut sim: Simulation = build("verify/impact_ale.toml", &["mesh.max_patch=8"]);
    for _ in 0..4 {
        sim.step().expect("step");
    }
    let level = &sim.hierarchy().levels[0];
    assert!(level.patches.len() > 1);
    for (p, w) in level.patches.iter().zip(&level.work) {
        // Remapped (the scene remaps every cycle) and holding no fluxes.
        assert!(w.ale.is_prepared(p.ext));
        assert_eq!(w.ale.lent_bytes(), 0, "a patch kept its sweep buffers");
    }
}
