//! AMR on the moving mesh (PAPER §4–5): the paper's efficiency study (the
//! 3-level impact against the uniform mesh of the finest resolution), exact
//! mass under regridding, subcycled against global stepping, reproducibility
//! across threads, and the coarse-fine interface with static patches on a
//! shock (piston) and an elastic vibration (plate).

use spall_solver::amr::cluster::box_union_contains;
use spall_solver::amr::level::Hierarchy;
use spall_solver::diagnostics;
use spall_tests::{assert_figure, assert_within, build, mean_period, run, run_with};

/// Final bar length (the tip probe's y) and the run's figures.
struct Impact {
    eps_p: f64,
    tip: f64,
    energy_error: f64,
    mass_error: f64,
    zone_cycles: u64,
    cycles: u64,
}

fn impact(overrides: &[&str]) -> Impact {
    let mut sim = run("paper/impact_2d.toml", overrides);
    let cols = sim.probe_columns();
    let tip_y = cols.iter().position(|c| c == "tip.y").expect("tip probe");
    let (m0, m) = sim.masses();
    Impact {
        eps_p: sim.maxima().eps_p,
        tip: sim.probe_values()[tip_y],
        energy_error: sim.audit_energy().relative_error,
        mass_error: ((m - m0) / m0).abs(),
        zone_cycles: sim.zone_cycles(),
        cycles: sim.cycle(),
    }
}

/// The indicator threshold of the variant tests below: the accurate end of
/// the README's sweep, so that a variant's own error is not hidden under the
/// coarser refinement of the scene's threshold (the study's operating point,
/// tested as it stands by `three_level_impact_matches_the_uniform_finest_mesh`).
const ACCURATE: &str = "amr.indicator=[{field=\"internal_energy\",threshold=0.02}]";

#[test]
fn three_level_impact_matches_the_uniform_finest_mesh() {
    let amr = impact(&[]);
    let uniform = impact(&["mesh.cells=[36,108]", "amr.max_levels=1"]);
    println!(
        "AMR: eps_p {:.4} tip {:.4} energy {:.2e} zone-cycles {}",
        amr.eps_p, amr.tip, amr.energy_error, amr.zone_cycles
    );
    println!(
        "uniform 36x108: eps_p {:.4} tip {:.4} zone-cycles {}",
        uniform.eps_p, uniform.tip, uniform.zone_cycles
    );
    println!(
        "mass errors: AMR {:.2e}, uniform {:.2e}; uniform energy {:.2e}",
        amr.mass_error, uniform.mass_error, uniform.energy_error
    );
    // The figures of the README and docs/verification.md ("AMR"), each to
    // its last stated digit: max εp 1.6286 against 1.6067 (+1.37%), length
    // 1.9883 against 1.9832 (+0.26%), energy 1.8e-3 lost at the coarse-fine
    // interfaces (the uniform run: round-off), mass exact, 0.435 of the
    // uniform run's 17 849 808 cell updates (the wall-time ratio is measured
    // by `spall bench`, not here).
    assert_within("AMR max eps_p", amr.eps_p, 1.6286, 1e-4);
    assert_within("uniform max eps_p", uniform.eps_p, 1.6067, 1e-4);
    assert_within("AMR length", amr.tip, 1.9883, 1e-4);
    assert_within("uniform length", uniform.tip, 1.9832, 1e-4);
    assert_figure("AMR energy error", amr.energy_error, 1.80e-3, 5e-3);
    assert!(
        uniform.energy_error < 5e-13,
        "uniform energy {}",
        uniform.energy_error
    );
    assert!(amr.mass_error < 1e-14, "mass error {}", amr.mass_error);
    assert_eq!(uniform.zone_cycles, 17_849_808);
    let dz = amr.zone_cycles as f64 / uniform.zone_cycles as f64;
    assert_within("AMR share of the cell updates", dz, 0.435, 1e-3);
    // The study's better operating point (README, "Speed against accuracy"):
    // a lower threshold on level 0 and three times it on level 1
    // (`level_factor = 3`) is both cheaper and nearer the uniform run than
    // the scene's one threshold: measured max εp +0.229%, length +0.239% at
    // 0.379 of the updates (the scene: +1.37%, +0.26% at 0.435).
    let lf = impact(&[
        "amr.indicator.0.threshold=0.02",
        "amr.indicator.0.level_factor=3.0",
    ]);
    let de = (lf.eps_p - uniform.eps_p).abs() / uniform.eps_p;
    let dl = (lf.tip - uniform.tip).abs() / uniform.tip;
    let dz = lf.zone_cycles as f64 / uniform.zone_cycles as f64;
    println!("level_factor 3: eps_p {de:.4e} length {dl:.4e} updates {dz:.4}");
    assert_within("level_factor 3: max eps_p error", de, 2.29e-3, 1e-5);
    assert_within("level_factor 3: length error", dl, 2.39e-3, 1e-5);
    assert_within("level_factor 3: share of the updates", dz, 0.379, 1e-3);
    assert!(lf.mass_error < 1e-14 && lf.energy_error < 5e-3);
}

/// The README's `spall study` table over the indicator's threshold (3 levels
/// from 4x12 against the uniform 36x108 run): each row's cell updates and
/// its signed errors of max εp and of the length, to the digits the table
/// prints (the scene's own threshold, 0.045, is the row the test above
/// holds).
#[test]
fn the_readme_threshold_study_rows_hold() {
    let uniform = impact(&["mesh.cells=[36,108]", "amr.max_levels=1"]);
    for (threshold, updates, eps_err, tip_err) in [
        ("0.01", 1.025e7, 0.467, 0.054),
        ("0.02", 8.528e6, 1.021, 0.110),
        ("0.1", 4.214e6, -10.757, 0.517),
    ] {
        let set = format!("amr.indicator.0.threshold={threshold}");
        let r = impact(&[&set]);
        let de = 100.0 * (r.eps_p - uniform.eps_p) / uniform.eps_p;
        let dl = 100.0 * (r.tip - uniform.tip) / uniform.tip;
        println!(
            "threshold {threshold}: {} cell updates, max eps_p {de:+.3}%, length {dl:+.3}%",
            r.zone_cycles
        );
        let what = format!("threshold {threshold}");
        assert_figure(
            &format!("{what}: cell updates"),
            r.zone_cycles as f64,
            updates,
            5e-4,
        );
        assert_within(&format!("{what}: max eps_p error (%)"), de, eps_err, 5e-4);
        assert_within(&format!("{what}: length error (%)"), dl, tip_err, 5e-4);
    }
}

/// Every copy of a node shared by several patches of a level holds the same
/// position and velocity (a regrid once gave a node next to copied cells the
/// old fine value in one patch and the coarse interpolation in the other).
fn assert_shared_nodes_agree(h: &Hierarchy) {
    for (l, level) in h.levels.iter().enumerate() {
        let mut seen = std::collections::BTreeMap::new();
        for (k, p) in level.patches.iter().enumerate() {
            for j in 0..=p.ext.ny as isize {
                for i in 0..=p.ext.nx as isize {
                    let n = p.ext.node(i, j);
                    let v = [p.node.x_0[n], p.node.y_0[n], p.node.u_0[n], p.node.v_0[n]];
                    if let Some((q, w)) = seen.insert(p.global(i, j), (k, v)) {
                        assert!(
                            w == v,
                            "level {l} node {:?}: patch {q} {w:?}, patch {k} {v:?}",
                            p.global(i, j)
                        );
                    }
                }
            }
        }
    }
}

/// Berger–Colella proper nesting after every regrid: the boxes of a level are
/// disjoint, made of whole coarse cells, inside the domain, and, from level
/// two up, at least one coarse cell inside the union of the next coarser
/// level's boxes, except along the physical boundary.
fn assert_properly_nested(h: &Hierarchy) {
    let r = h.ratio;
    for (l, level) in h.levels.iter().enumerate().skip(1) {
        let boxes = level.boxes();
        for (a, x) in boxes.iter().enumerate() {
            assert!(
                level.domain.cells.contains_box(x),
                "level {l}: {x:?} outside"
            );
            assert!(
                x.is_coarsenable(r),
                "level {l}: {x:?} not whole coarse cells"
            );
            for y in &boxes[a + 1..] {
                assert!(!x.intersects(y), "level {l}: {x:?} overlaps {y:?}");
            }
        }
        if l < 2 {
            continue;
        }
        let coarse = &h.levels[l - 1];
        let parents = coarse.boxes();
        for x in boxes {
            let grown = x.coarsen(r).grow(1);
            let need = grown.intersect(&coarse.domain.cells).unwrap_or(grown);
            assert!(
                box_union_contains(parents, &need),
                "level {l}: {x:?} not nested in {parents:?}"
            );
        }
    }
}

#[test]
fn a_finer_hierarchy_matches_its_uniform_mesh_too() {
    // 3 levels from 8x24 (finest 72x216, several patches per level, so the
    // fine levels are not rectangles) against the uniform 72x216 run.
    let amr = impact(&["mesh.cells=[8,24]", ACCURATE]);
    let uniform = impact(&["mesh.cells=[72,216]", "amr.max_levels=1"]);
    println!(
        "8x24+2 levels: eps_p {:.4} tip {:.4} energy {:.2e}; uniform 72x216: eps_p {:.4} tip {:.4}",
        amr.eps_p, amr.tip, amr.energy_error, uniform.eps_p, uniform.tip
    );
    let dz = amr.zone_cycles as f64 / uniform.zone_cycles as f64;
    println!("8x24+2 levels: {dz:.4} of the uniform run's cell updates");
    // docs/verification.md ("Coarse-fine interfaces"): εp 1.7108 against
    // 1.6898 (+1.2%), length 1.9831 against 1.9806 cm (+0.13%), energy error
    // 1.64e-3, at 0.392 of the cell updates.
    assert_within("AMR max eps_p", amr.eps_p, 1.7108, 1e-4);
    assert_within("uniform max eps_p", uniform.eps_p, 1.6898, 1e-4);
    assert_within("AMR length", amr.tip, 1.9831, 1e-4);
    assert_within("uniform length", uniform.tip, 1.9806, 1e-4);
    assert_figure("AMR energy error", amr.energy_error, 1.64e-3, 5e-3);
    assert!(amr.mass_error < 1e-14, "mass error {}", amr.mass_error);
    assert_within("share of the cell updates", dz, 0.392, 1e-3);
}

#[test]
fn regridding_every_step_keeps_mass_exact_and_levels_nested() {
    // With the volume defect, with the paper's remap before every
    // coarsening (the fine level then goes on from the remapped state, so a
    // regrid finds the same mass in a coarse cell as in its fine cells), and
    // with the remap before regrids only.
    for coarsen in ["defect", "remap", "before_regrid"] {
        let mut sim = build(
            "paper/impact_2d.toml",
            &[
                "amr.regrid_interval=1",
                "time.t_end=12.0",
                &format!("amr.coarsen=\"{coarsen}\""),
            ],
        );
        let mut worst = 0.0_f64;
        let mut levels_seen = 0;
        run_with(&mut sim, |s| {
            let (m0, m) = s.masses();
            worst = worst.max(((m - m0) / m0).abs());
            levels_seen = levels_seen.max(s.hierarchy().levels.len());
            assert_properly_nested(s.hierarchy());
        })
        .expect("impact runs");
        assert_eq!(levels_seen, 3, "the hierarchy must reach three levels");
        assert!(
            worst < 1e-13,
            "{coarsen}: mass drifted by {worst:e} under regridding"
        );
        let remaps = sim.coarsening().remaps;
        assert_eq!(
            remaps > 0,
            coarsen != "defect",
            "{coarsen}: {remaps} remaps"
        );
    }
}

/// The paper's coarsening (§4.2: the fine solution remapped onto the fine
/// mesh interpolated from the coarse cells before eq. 21) at every
/// synchronisation and before regrids only, against the uniform finest mesh;
/// and on the 8x24 base, whose fine levels have several patches (their
/// shared nodes must agree, or the remap moves mass between them).
#[test]
fn the_papers_coarsening_remap_matches_the_uniform_mesh_too() {
    let uniform = impact(&["mesh.cells=[36,108]", "amr.max_levels=1"]);
    for coarsen in ["remap", "before_regrid"] {
        let set = format!("amr.coarsen=\"{coarsen}\"");
        let amr = impact(&[&set, ACCURATE]);
        println!(
            "{coarsen}: eps_p {:.4} tip {:.4} energy {:.2e} (uniform {:.4} {:.4})",
            amr.eps_p, amr.tip, amr.energy_error, uniform.eps_p, uniform.tip
        );
        // docs/verification.md's table: remap 1.6401, 1.9861, 1.0e-3;
        // before_regrid 1.6391, 1.9860, 9.9e-4 (uniform 1.6067, 1.9832).
        let (eps, tip, energy) = if coarsen == "remap" {
            (1.6401, 1.9861, 1.00e-3)
        } else {
            (1.6391, 1.9860, 9.94e-4)
        };
        assert_within(&format!("{coarsen}: max eps_p"), amr.eps_p, eps, 1e-4);
        assert_within(&format!("{coarsen}: length"), amr.tip, tip, 1e-4);
        assert_figure(
            &format!("{coarsen}: energy error"),
            amr.energy_error,
            energy,
            5e-3,
        );
        assert!(amr.mass_error < 1e-14, "mass error {:e}", amr.mass_error);
    }
    let mut sim = build(
        "paper/impact_2d.toml",
        &["mesh.cells=[8,24]", "amr.coarsen=\"remap\""],
    );
    run_with(&mut sim, |s| assert_shared_nodes_agree(s.hierarchy())).expect("impact runs");
    let (m0, m) = sim.masses();
    assert!(
        ((m - m0) / m0).abs() < 1e-12,
        "8x24: mass error {:e}",
        (m - m0) / m0
    );
    assert!(sim.audit_energy().relative_error < 5e-3);
    let c = sim.coarsening();
    assert!(c.remaps > 1000 && c.unreached == 0, "{c:?}");
}

#[test]
fn subcycled_and_global_steps_agree() {
    let sub = impact(&["time.t_end=15.0", "amr.subcycle=true", ACCURATE]);
    let glob = impact(&["time.t_end=15.0", "amr.subcycle=false", ACCURATE]);
    println!(
        "subcycle eps_p {:.4} tip {:.5}; global eps_p {:.4} tip {:.5}",
        sub.eps_p, sub.tip, glob.eps_p, glob.tip
    );
    // docs/verification.md: they agree to 0.4% in εp (1.0593 against
    // 1.0553) and 0.01% in length (2.04838 against 2.04819) at 15 µs.
    assert_within("subcycled max eps_p", sub.eps_p, 1.0593, 1e-4);
    assert_within("global max eps_p", glob.eps_p, 1.0553, 1e-4);
    assert_within("subcycled length", sub.tip, 2.04838, 1e-5);
    assert_within("global length", glob.tip, 2.04819, 1e-5);
    // Global stepping takes every level at the finest step: more cell
    // updates, and r^2 = 9 times as many base steps give or take the
    // hierarchy's evolution.
    assert!(glob.zone_cycles > sub.zone_cycles);
    assert!(
        glob.cycles > 6 * sub.cycles,
        "{} vs {}",
        glob.cycles,
        sub.cycles
    );
    for r in [&sub, &glob] {
        assert!(r.energy_error < 1e-2 && r.mass_error < 1e-14);
    }
}

#[test]
fn amr_runs_are_bit_identical_on_any_thread_count() {
    let o = ["time.t_end=12.0", "mesh.cells=[8,24]", "mesh.max_patch=8"];
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| run("paper/impact_2d.toml", &o))
    };
    let one = on(1);
    assert!(one.hierarchy().levels.len() > 1);
    for threads in [2, 3, 8] {
        let other = on(threads);
        assert_eq!(one.patch_boxes(), other.patch_boxes(), "{threads} threads");
        assert_eq!(one.cycle(), other.cycle(), "{threads} threads");
        assert!(
            one.cell_records() == other.cell_records(),
            "{threads} threads: leaf cells differ"
        );
        assert!(
            one.node_records() == other.node_records(),
            "{threads} threads: nodes differ"
        );
    }
}

#[test]
fn a_shock_crossing_a_static_patch_keeps_energy() {
    // The steel piston (docs/references.md §1.5) with a refined band the elastic
    // precursor and the plastic wave both cross.
    let mut sim = run(
        "verify/piston.toml",
        &[
            "mesh.cells=[200,2]",
            "mesh.hi=[100.0,1.0]",
            "amr.max_levels=2",
            "amr.ratio=3",
            "amr.static=[{level=1,box={lo=[20.0,0.0],hi=[40.0,1.0]}}]",
        ],
    );
    assert_eq!(sim.hierarchy().levels.len(), 2);
    let a = sim.audit_energy();
    let w = a.boundary_work;
    let err = (a.now.total() - a.initial - w).abs() / w.abs();
    println!("piston with static patch: |E - E0 - W| / W = {err:.2e}");
    // docs/verification.md: 4.7e-6 of the piston work.
    assert_figure("interface energy error", err, 4.71e-6, 5e-3);
    let (m0, m) = sim.masses();
    assert!(((m - m0) / m0).abs() < 1e-13);
}

#[test]
fn an_l_shaped_fine_level_keeps_energy() {
    // Two static boxes whose union is not a rectangle (kept apart by a high
    // clustering efficiency): the lower patch's ghost row is partly another
    // patch and partly coarse, and the coarse part must exert no force on the
    // fine interface nodes.
    let mut sim = run(
        "verify/piston.toml",
        &[
            "mesh.cells=[200,2]",
            "mesh.hi=[100.0,1.0]",
            "amr.max_levels=2",
            "amr.efficiency=0.95",
            "amr.buffer=0",
            "amr.static=[{level=1,box={lo=[20.0,0.0],hi=[40.0,1.0]}},\
             {level=1,box={lo=[40.0,0.0],hi=[60.0,0.5]}}]",
        ],
    );
    let boxes = sim.patch_boxes();
    assert!(boxes[1].len() >= 2, "not an L-shape: {:?}", boxes[1]);
    let a = sim.audit_energy();
    let err = (a.now.total() - a.initial - a.boundary_work).abs() / a.boundary_work.abs();
    println!("piston with an L-shaped fine level: |E - E0 - W| / W = {err:.2e}");
    // docs/verification.md: 3.1e-5 of the piston work (7e-2 when the coarse
    // ghosts' corner forces reached the interface nodes).
    assert_figure("interface energy error", err, 3.14e-5, 5e-3);
}

#[test]
fn plate_with_a_static_patch_keeps_the_uniform_period() {
    let observe = |rel: &str, o: &[&str]| {
        let mut sim = build(rel, o);
        let (mut t, mut x) = (Vec::new(), Vec::new());
        let mut after_drive = None;
        run_with(&mut sim, |s| {
            t.push(s.time());
            x.push(s.probe_values()[0]);
            if after_drive.is_none() && s.time() >= 60.0 {
                after_drive = Some(s.energies().total());
            }
        })
        .expect("plate runs");
        let e_drive = after_drive.expect("drive ended");
        let drift = (sim.energies().total() - e_drive).abs() / e_drive;
        let (p, n) = mean_period(&t, &x, 60.0);
        assert!(n >= 4, "only {n} periods");
        (p, drift)
    };
    let (p_amr, drift) = observe("paper/vibrating_plate_static_amr.toml", &[]);
    let (p_uni, drift_uni) = observe("paper/vibrating_plate_2d.toml", &["mesh.cells=[12,72]"]);
    let (p_base, _) = observe("paper/vibrating_plate_2d.toml", &["mesh.cells=[4,24]"]);
    println!(
        "plate: static AMR {p_amr:.3} us (drift {drift:.2e}), uniform 12x72 {p_uni:.3} \
         (drift {drift_uni:.2e}), base 4x24 {p_base:.3}"
    );
    // docs/verification.md: 60.10 µs with the static patch against 59.78
    // uniform 12x72 (0.5%) and 60.39 on the 4x24 base alone; the energy
    // drifts 0.14% after the drive (the uniform mesh: round-off).
    assert_within("static AMR period", p_amr, 60.10, 0.01);
    assert_within("uniform 12x72 period", p_uni, 59.78, 0.01);
    assert_within("base 4x24 period", p_base, 60.39, 0.01);
    assert_figure("drift after the drive", drift, 1.38e-3, 5e-3);
    assert!(drift_uni < 1e-14, "uniform drift {drift_uni:e}");
}

#[test]
fn leaving_out_the_cells_deep_under_a_finer_level_changes_nothing() {
    // The 8x24 base with patches of at most 8 cells (several patches per
    // level, so shared nodes and non-rectangular coverage are exercised) and
    // the paper's 4x12 base: the composite solution is bit for bit the full
    // computation's, with fewer cell updates.
    for base in [
        &["time.t_end=12.0", "mesh.cells=[8,24]", "mesh.max_patch=8"][..],
        &["time.t_end=12.0"][..],
    ] {
        let with = |skip: &str| {
            let mut o = base.to_vec();
            o.push(skip);
            run("paper/impact_2d.toml", &o)
        };
        let (mut skip, mut full) = (
            with("amr.skip_covered=true"),
            with("amr.skip_covered=false"),
        );
        assert!(skip.hierarchy().levels.len() > 1);
        assert_eq!(skip.patch_boxes(), full.patch_boxes());
        assert_eq!(skip.cycle(), full.cycle());
        assert!(
            skip.cell_records() == full.cell_records(),
            "leaf cells differ"
        );
        assert!(skip.node_records() == full.node_records(), "nodes differ");
        assert_eq!(
            skip.audit_energy().relative_error,
            full.audit_energy().relative_error
        );
        println!(
            "{base:?}: cell updates {} left out of {}",
            full.zone_cycles() - skip.zone_cycles(),
            full.zone_cycles()
        );
        // docs/verification.md: leaving them out takes 1.5% of the 8x24
        // hierarchy's cell updates and 2.7% of the 4x12 one's (to 12 µs).
        let share = (full.zone_cycles() - skip.zone_cycles()) as f64 / full.zone_cycles() as f64;
        let want = if base.len() == 3 { 0.0151 } else { 0.0274 };
        assert_within("cell updates left out", share, want, 2e-4);
    }
}

#[test]
fn row_sums_over_leaves_match_the_cell_by_cell_sums() {
    // Several patches per level, so leaf runs start and stop inside rows.
    let sim = run(
        "paper/impact_2d.toml",
        &["time.t_end=3.0", "mesh.cells=[8,24]", "mesh.max_patch=8"],
    );
    let h = sim.hierarchy();
    assert!(h.levels.len() == 3);
    // The sums are per patch, then over the patches in order (so that
    // they can be computed in parallel): cell by cell the same way.
    let (mut eps, mut cells) = (0.0f64, 0);
    let mut parts: Vec<(*const spall_solver::mesh::patch::Patch, [f64; 3])> = Vec::new();
    diagnostics::for_each_leaf(&h.levels, h.ratio, |_, p, i, j| {
        if parts.last().is_none_or(|(q, _)| !std::ptr::eq(*q, p)) {
            parts.push((p, [0.0; 3]));
        }
        let [ke, ie, m] = &mut parts.last_mut().expect("a part").1;
        let c = p.ext.cell(i, j);
        let mc = p.cell.mass[c];
        *ie += mc * p.cell.energy_0[c];
        for &n in &p.ext.cell_nodes(i, j) {
            let (u, v) = (p.node.u_0[n], p.node.v_0[n]);
            *ke += 0.125 * mc * (u * u + v * v);
        }
        *m += mc;
        eps = eps.max(p.cell.strength.as_ref().expect("solid").eps_p_0[c]);
        cells += 1;
    });
    let (mut ke, mut ie) = (0.0, 0.0);
    for (_, [k, i, _]) in &parts {
        ke += k;
        ie += i;
    }
    let m: f64 = parts.iter().map(|(_, [_, _, m])| m).sum();
    let mut run_cells = 0;
    diagnostics::for_each_leaf_run(&h.levels, h.ratio, |_, _, i0, i1| run_cells += i1 - i0);
    assert_eq!(run_cells, cells);
    let e = diagnostics::energies(&h.levels, h.ratio, 1.0);
    assert_eq!((e.kinetic, e.internal), (ke, ie));
    assert_eq!(diagnostics::mass(&h.levels, h.ratio, 1.0), m);
    assert_eq!(diagnostics::maxima(&h.levels, h.ratio).eps_p, eps);
    assert!(eps > 0.0 && ke > 0.0 && ie > 0.0);
}

/// Sod on three levels from 50 cells: the L1 density error against the
/// exact Riemann solution and the cell updates, with the indicator `ind`.
fn sod_amr(ind: &str) -> (f64, u64) {
    let i = format!("amr.indicator=[{ind}]");
    let sim = run(
        "verify/sod.toml",
        &["mesh.cells=[50,1]", "amr.max_levels=3", i.as_str()],
    );
    (spall_tests::sod_l1_density(&sim), sim.zone_cycles())
}

#[test]
fn lohners_indicator_keeps_a_gas_shock_refined_where_eq22_lets_it_go() {
    // At the same cost (measured 5.11e5 and 5.03e5 cell updates), eq. 22 at
    // 0.02 lets the finest level fall behind the waves (its second
    // differences shrink as h² on the finer levels): L1 3.35e-3; Löhner's
    // normalised form at 0.2 keeps them refined: L1 1.93e-3.
    let (e22, z22) = sod_amr("{field='density', threshold=0.02}");
    let (el, zl) = sod_amr("{field='density', threshold=0.2, detector='lohner'}");
    println!("eq. 22: L1 {e22:.4e} in {z22} updates; Löhner: L1 {el:.4e} in {zl} updates");
    assert!((zl as f64 / z22 as f64 - 1.0).abs() < 0.05, "{z22} vs {zl}");
    assert!(el < 0.62 * e22, "Löhner {el} against eq. 22 {e22}");
    // The uniform 450 cells (the finest resolution; 2.8e5 updates: on a
    // strip one cell high the finer levels refine across it too) reach
    // 1.21e-3.
    assert!(el < 1.65 * 1.212e-3, "{el}");
}
