//! Reproducibility: results are bit-identical for any thread count (1, 2, 3
//! and 8 threads on the one-level, 3-level and ALE impacts) and for any
//! split of the base level into patches (the ghost exchange and the fixed-order
//! nodal sums make a node shared by two patches identical in both).

use spall_solver::Simulation;
use spall_solver::diagnostics::{CellRecord, NodeRecord};
use spall_tests::{build, run_with};

fn run_on(
    threads: usize,
    rel: &str,
    overrides: &[&str],
) -> (Vec<CellRecord>, Vec<NodeRecord>, u64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let mut sim: Simulation = build(rel, overrides);
        run_with(&mut sim, |_| {}).expect("runs");
        (sim.cell_records(), sim.node_records(), sim.cycle())
    })
}

fn assert_identical(
    a: &(Vec<CellRecord>, Vec<NodeRecord>, u64),
    b: &(Vec<CellRecord>, Vec<NodeRecord>, u64),
    what: &str,
) {
    assert_eq!(a.2, b.2, "{what}: cycle counts differ");
    assert_eq!(a.0.len(), b.0.len());
    for (x, y) in a.0.iter().zip(&b.0) {
        assert_eq!(x, y, "{what}: cell differs");
    }
    for (x, y) in a.1.iter().zip(&b.1) {
        assert_eq!(x, y, "{what}: node differs");
    }
}

/// The thread counts every whole-run comparison covers: one, the machine's
/// two, an odd count (rows and patches split unevenly) and more threads than
/// cores.
const THREADS: [usize; 4] = [1, 2, 3, 8];

#[test]
fn every_thread_count_gives_the_same_bits() {
    let o = [
        "mesh.cells=[24,72]",
        "mesh.max_patch=16",
        "time.t_end=10.0",
        "amr.max_levels=1",
    ];
    same_on_every_thread_count("paper/impact_2d.toml", &o, "impact on one level");
}

/// `rel` with `overrides` on each of [`THREADS`]: identical to one thread.
fn same_on_every_thread_count(rel: &str, overrides: &[&str], what: &str) {
    let one = run_on(1, rel, overrides);
    for &n in &THREADS[1..] {
        let other = run_on(n, rel, overrides);
        assert_identical(&one, &other, &format!("{what}: 1 vs {n} threads"));
    }
}

#[test]
fn the_three_level_impact_is_bit_identical_on_every_thread_count() {
    // The paper's scene as bundled (3 levels from 4x12, regrids every 4
    // steps, subcycled) to 12 µs.
    same_on_every_thread_count(
        "paper/impact_2d.toml",
        &["time.t_end=12.0"],
        "3-level impact",
    );
}

#[test]
fn the_relaxed_fast_impact_is_bit_identical_on_every_thread_count() {
    // verify/impact_ale at 1300 m/s, relaxed every cycle, into the splash
    // (the Lagrangian mesh of this scene folds at 26 µs).
    same_on_every_thread_count("verify/impact_ale.toml", &["time.t_end=15.0"], "ALE impact");
}

#[test]
fn ale_on_a_hierarchy_with_the_coarsening_remap_is_bit_identical_on_every_thread_count() {
    let o = [
        "time.t_end=15.0",
        "ale.enabled=true",
        "ale.every=5",
        "amr.coarsen=\"remap\"",
    ];
    same_on_every_thread_count("paper/impact_2d.toml", &o, "3-level ALE impact");
}

#[test]
fn patch_decomposition_does_not_change_results() {
    for (rel, cells, t) in [
        (
            "paper/impact_2d.toml",
            "mesh.cells=[20,60]",
            "time.t_end=8.0",
        ),
        (
            "paper/impact_rz.toml",
            "mesh.cells=[10,50]",
            "time.t_end=8.0",
        ),
        ("verify/sedov.toml", "mesh.cells=[30,30]", "time.t_end=0.2"),
    ] {
        let whole = run_on(
            2,
            rel,
            &[cells, t, "mesh.max_patch=1000", "amr.max_levels=1"],
        );
        let split = run_on(2, rel, &[cells, t, "mesh.max_patch=7", "amr.max_levels=1"]);
        assert_identical(&whole, &split, rel);
    }
}

#[test]
fn the_band_size_of_the_pipelined_lagrange_stage_does_not_change_results() {
    // One row per band, the default, and the whole patch as one band: on the
    // 3-level impact (coarse-fine interfaces, frozen nodes, computed boxes)
    // and the axisymmetric one (area weights, hoop stress) with strength.
    for (rel, o) in [
        (
            "paper/impact_2d.toml",
            ["time.t_end=6.0", "mesh.max_patch=24"],
        ),
        (
            "paper/impact_rz.toml",
            ["time.t_end=6.0", "mesh.max_patch=24"],
        ),
    ] {
        let run = |band: Option<usize>| {
            let mut sim: Simulation = build(rel, &o);
            if let Some(b) = band {
                sim.set_band_cells(b);
            }
            run_with(&mut sim, |_| {}).expect("runs");
            (sim.cell_records(), sim.node_records(), sim.cycle())
        };
        let default = run(None);
        assert!(default.2 > 5, "{rel}: too few cycles to compare");
        assert_identical(&run(Some(1)), &default, &format!("{rel}: one row per band"));
        assert_identical(
            &run(Some(usize::MAX)),
            &default,
            &format!("{rel}: one band"),
        );
    }
}

#[test]
fn lent_corner_forces_give_the_bits_of_kept_ones() {
    // Patches that keep no corner forces borrow a thread's buffer for each
    // stage and the corrector recomputes the forces at n: the same bits as
    // keeping them, on one and two threads, on a hierarchy (whose finest
    // level and the single levels lend), with strength and failure, and
    // with the remap (which rebuilds the mesh under the patches); and so
    // does a lean run, whose corrector recomputes the viscous and
    // hourglass forces too.
    for (rel, o) in [
        (
            "paper/impact_2d.toml",
            vec!["time.t_end=6.0", "mesh.max_patch=24"],
        ),
        ("verify/tension_strip.toml", vec!["time.max_cycles=300"]),
        ("verify/impact_ale.toml", vec!["time.max_cycles=120"]),
        ("verify/sod.toml", vec!["time.max_cycles=200"]),
    ] {
        let run = |keep: bool, lean: bool, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            pool.install(|| {
                let mut sim: Simulation = build(rel, &o);
                sim.set_keep_corners(keep);
                sim.set_lean(lean);
                run_with(&mut sim, |_| {}).expect("runs");
                (sim.cell_records(), sim.node_records(), sim.cycle())
            })
        };
        let kept = run(true, false, 1);
        assert!(kept.2 > 50, "{rel}: too few cycles to compare");
        for threads in [1, 2] {
            assert_identical(
                &run(false, false, threads),
                &kept,
                &format!("{rel}: lent corners on {threads} thread(s)"),
            );
            // Lean: the viscous forces lent too and recomputed.
            assert_identical(
                &run(false, true, threads),
                &kept,
                &format!("{rel}: lean on {threads} thread(s)"),
            );
        }
    }
}
