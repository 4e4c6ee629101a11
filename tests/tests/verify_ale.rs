//! ALE (paper §3, eq. 12–15): the Lagrange step followed by a relaxation or
//! an Eulerian return and the second-order conservative remap, against exact
//! solutions (docs/references.md §2) and conservation audits.
//!
//! * Sod in Eulerian mode: the mesh stays where it started, the L1 density
//!   error falls with resolution at the order of a capturing scheme, mass
//!   and total energy are conserved to round-off through every remap;
//! * cylindrical Sedov on the quarter plane in Eulerian mode: shock radius
//!   within 3% of the exact 0.75 at t = 1 at three resolutions, and the peak
//!   density each reaches (printed; it rises towards 6 with resolution);
//! * planar Noh in Eulerian mode, the gas coming in through the open outer
//!   face: the plateau state and the shock position, and the mass that came
//!   in is exactly the inflow ρ u t;
//! * a uniform flow through an Eulerian mesh stays uniform;
//! * the kinetic energy the momentum remap dissipates is either returned
//!   (total energy conserved) or reported as the audit's sink.

use spall_tests::exact::riemann::{Primitive, RiemannSolution};
use spall_tests::exact::sedov::Sedov;
use spall_tests::{
    assert_audits, assert_figure, assert_within, build, observed_order, run, run_with,
};

const EULERIAN: [&str; 2] = ["ale.enabled=true", "ale.mode=\"eulerian\""];

fn with<'a>(base: &[&'a str], more: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(more).copied().collect()
}

/// The ALE audits of docs/verification.md: mass to 2e-14 relative (1.1e-14
/// after the 17 235 remaps of the 16x48 impact), total energy (the remap's
/// kinetic-energy loss returned) to 1e-13.
fn audit_ok(sim: &mut spall_solver::Simulation, what: &str) {
    assert_audits(sim, what, 2e-14, 1e-13);
}

#[test]
fn sod_in_eulerian_mode_converges_and_conserves() {
    let ex = RiemannSolution::solve(
        Primitive::new(1.0, 0.0, 1.0),
        Primitive::new(0.125, 0.0, 0.1),
        1.4,
    );
    let ns = [100, 200, 400];
    let mut errs = Vec::new();
    for &n in &ns {
        let cells = format!("mesh.cells=[{n},1]");
        let mut sim = run("verify/sod.toml", &with(&EULERIAN, &[&cells]));
        audit_ok(&mut sim, &format!("Sod N = {n}"));
        let ale = sim.ale().expect("ALE run");
        assert_eq!(ale.remaps, sim.cycle(), "Eulerian: one remap per cycle");
        let h = 1.0 / n as f64;
        let mut err = 0.0;
        for c in sim.cell_records() {
            // The mesh is back where it started after every cycle.
            let want = (c.i as f64 + 0.5) * h;
            assert!((c.x - want).abs() < 1e-12, "cell {} at {}", c.i, c.x);
            err += (c.rho - ex.sample((c.x - 0.5) / 0.25).rho).abs() * h;
        }
        println!(
            "Sod Eulerian N = {n}: L1(rho) = {err:.4e}, {} cycles, KE dissipated by the remap {:.3e}",
            sim.cycle(),
            ale.kinetic_dissipated
        );
        errs.push(err);
    }
    let h: Vec<f64> = ns.iter().map(|n| 1.0 / *n as f64).collect();
    let order = observed_order(&h, &errs);
    println!("Sod Eulerian observed order {order:.3}");
    // docs/verification.md: 5.33e-3, 2.85e-3, 1.56e-3, order 0.89.
    for (k, want) in [5.33e-3, 2.85e-3, 1.56e-3].into_iter().enumerate() {
        assert_figure(&format!("L1(rho) at N = {}", ns[k]), errs[k], want, 5e-3);
    }
    assert_within("observed order", order, 0.886, 0.005);
}

/// Shock radius and peak density of a quarter-plane run's cells
/// ([`spall_tests::shock_from_profile`], ambient density 1, out to 1.2).
fn shock_radius(cells: &[spall_solver::diagnostics::CellRecord], h: f64) -> (f64, f64) {
    spall_tests::shock_from_profile(cells.iter().map(|c| (c.x.hypot(c.y), c.rho)), h, 1.2, 1.0)
}

#[test]
fn sedov_in_eulerian_mode_puts_the_shock_at_the_exact_radius() {
    let exact = Sedov::new(2, 1.4, 1.0, 0.311357);
    let want = exact.shock_radius(1.0);
    assert!((want - 0.75).abs() < 1e-3, "exact radius {want}");
    let mut peaks = Vec::new();
    // docs/verification.md: radius +1.4%, +1.1%, +1.1% above the exact 0.75,
    // peak density 3.93, 4.27, 4.60 (exact 6), each to 0.5% or better.
    let radii = [0.7604, 0.7586, 0.7579];
    let peak_want = [3.93, 4.27, 4.60];
    for (k, (n, patch)) in [(40, 64), (60, 16), (80, 64)].into_iter().enumerate() {
        let cells = format!("mesh.cells=[{n},{n}]");
        let mp = format!("mesh.max_patch={patch}");
        let mut sim = run("verify/sedov.toml", &with(&EULERIAN, &[&cells, &mp]));
        audit_ok(&mut sim, &format!("Sedov N = {n}"));
        let (r, peak) = shock_radius(&sim.cell_records(), 1.2 / n as f64);
        println!(
            "Sedov Eulerian N = {n} ({} patches): shock radius {r:.4} (exact {want:.4}, {:+.2}%), peak density {peak:.3} (exact 6)",
            sim.hierarchy().levels[0].patches.len(),
            100.0 * (r - want) / want
        );
        assert_within(&format!("shock radius at N = {n}"), r, radii[k], 1e-4);
        assert_figure(
            &format!("peak density at N = {n}"),
            peak,
            peak_want[k],
            5e-3,
        );
        peaks.push(peak);
    }
    assert!(
        peaks[0] < peaks[1] && peaks[1] < peaks[2] && peaks[2] < 6.0,
        "peak density must rise towards 6 with resolution: {peaks:?}"
    );
}

#[test]
fn noh_in_eulerian_mode_through_an_open_face() {
    use spall_tests::exact::noh;
    for n in [100, 200] {
        let cells = format!("mesh.cells=[{n},1]");
        let mut sim = run("verify/noh.toml", &with(&EULERIAN, &[&cells]));
        let t = sim.time();
        audit_ok(&mut sim, &format!("Noh N = {n}"));
        // The free x+ face is open: the gas at rho = 1, u = -1 came in.
        let want = 1.0 * 1.0 * t * 0.01;
        let got = sim.mass_inflow();
        assert!((got - want).abs() < 1e-12, "inflow {got} vs {want}");
        let ex = noh::state(1, 5.0 / 3.0, 1.0, 1.0, 0.1, t);
        let cells = sim.cell_records();
        let plateau: Vec<_> = cells.iter().filter(|c| c.x > 0.05 && c.x < 0.17).collect();
        let mean = |f: &dyn Fn(&spall_solver::diagnostics::CellRecord) -> f64| {
            plateau.iter().map(|c| f(c)).sum::<f64>() / plateau.len() as f64
        };
        let (rho, p) = (mean(&|c| c.rho), mean(&|c| c.p));
        let x_shock = cells
            .windows(2)
            .find(|w| w[0].rho > 2.5 && w[1].rho <= 2.5)
            .map(|w| 0.5 * (w[0].x + w[1].x))
            .expect("a shock");
        let r = noh::shock_radius(5.0 / 3.0, 1.0, t);
        println!(
            "Noh Eulerian N = {n}: plateau rho {rho:.4} (exact {}), p {p:.4} (exact {:.4}), shock at {x_shock:.4} (exact {r:.4}), inflow {got:.6}",
            ex.rho, ex.p
        );
        // docs/verification.md: rho 4.014 / 4.0004, p 1.3337 / 1.3332 (exact
        // 4, 4/3), the shock at 0.2000 (exact 0.2).
        let (want_rho, want_p) = if n == 100 {
            (4.0137, 1.3337)
        } else {
            (4.0004, 1.3332)
        };
        assert_within("plateau density", rho, want_rho, 1e-4);
        assert_within("plateau pressure", p, want_p, 1e-4);
        assert!((r - 0.2).abs() < 1e-12, "exact shock {r}");
        assert_within("shock position", x_shock, 0.2, 1e-4);
        // Upstream of the shock the inflow state is kept.
        for c in cells.iter().filter(|c| c.x > r + 0.1) {
            assert!(
                (c.rho - 1.0).abs() < 1e-9,
                "upstream rho {} at {}",
                c.rho,
                c.x
            );
        }
    }
}

#[test]
fn a_uniform_flow_through_an_eulerian_mesh_stays_uniform() {
    // A cold gas (no pressure, so the free faces exert no force on it): in
    // Eulerian mode the free faces are open, every node returns to the
    // initial mesh every cycle and the gas flows in and out through them.
    let text = r#"
[scene]
title = "uniform flow"
geometry = "planar"
[time]
t_end = 0.004
dt_initial = 1.0e-4
dt_max = 1.0e-4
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
"#;
    let mut sim = spall_solver::Simulation::from_text(text, &[]).expect("scene");
    run_with(&mut sim, |_| {}).expect("run");
    assert!(sim.cycle() > 10);
    let e0: f64 = 0.0;
    // Round-off: each remap takes the volume from the new mesh, which agrees
    // with V + sum of F (eq. 15) to the round-off of the swept areas.
    for c in sim.cell_records() {
        assert!(
            (c.rho - 1.3).abs() < 1e-10,
            "rho {} at {:?}",
            c.rho,
            (c.i, c.j)
        );
        assert!((c.e - e0).abs() < 1e-12, "e {} at {:?}", c.e, (c.i, c.j));
    }
    for n in sim.node_records() {
        assert!(
            (n.u - 0.7).abs() < 1e-12 && (n.v + 0.4).abs() < 1e-12,
            "{n:?}"
        );
        let (x, y) = (n.i as f64 / 30.0, n.j as f64 * 0.6 / 18.0);
        assert!((n.x - x).abs() < 1e-12 && (n.y - y).abs() < 1e-12, "{n:?}");
    }
    audit_ok(&mut sim, "uniform flow");
}

#[test]
fn the_remap_loss_is_returned_or_reported() {
    let cells = "mesh.cells=[200,1]";
    let mut kept = run("verify/sod.toml", &with(&EULERIAN, &[cells]));
    let mut lost = run(
        "verify/sod.toml",
        &with(&EULERIAN, &[cells, "ale.return_kinetic=false"]),
    );
    let (a, b) = (*kept.ale().expect("ale"), *lost.ale().expect("ale"));
    println!(
        "returned: dissipated {:.4e}; reported: dissipated {:.4e}, lost {:.4e}",
        a.kinetic_dissipated, b.kinetic_dissipated, b.kinetic_lost
    );
    assert_eq!(a.kinetic_lost, 0.0);
    assert!(a.kinetic_dissipated > 0.0 && b.kinetic_lost > 0.0);
    assert_eq!(b.kinetic_lost, b.kinetic_dissipated);
    // Both audits close: the returned energy is in the cells, the reported
    // loss is the audit's sink.
    audit_ok(&mut kept, "returned");
    audit_ok(&mut lost, "reported");
    let (ek, el) = (kept.energies().total(), lost.energies().total());
    assert!(
        ((ek - el) - b.kinetic_lost).abs() < 0.05 * b.kinetic_lost,
        "the totals differ by the loss: {ek} vs {el}"
    );
}

/// Height of the bar's tip: the middle node of the top row.
fn tip_height(sim: &spall_solver::Simulation, nx: i64, ny: i64) -> f64 {
    sim.node_records()
        .iter()
        .find(|n| n.i == nx / 2 && n.j == ny)
        .map(|n| n.y)
        .expect("tip node")
}

#[test]
fn an_impact_that_tangles_the_lagrangian_mesh_runs_with_relaxation_and_converges() {
    // Pure Lagrange: the splash's free-surface cells fold and the step
    // collapses; the error names the cell, its place and the time.
    let mut lag = build("verify/impact_ale.toml", &["ale.enabled=false"]);
    let err = run_with(&mut lag, |_| {}).expect_err("the Lagrangian mesh must fail");
    assert!(err.is_numerical(), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("level 0, patch 0, cell ("), "{msg}");
    println!("Lagrangian 12x36 at 1300 m/s: {msg}");
    assert!(
        !lag.finished(),
        "stopped before the end: t = {}",
        lag.time()
    );
    // docs/verification.md: the 12x36 mesh collapses at 26.27 µs.
    assert_within("Lagrangian 12x36 stop", lag.time(), 26.27, 0.05);
    // Relaxed ALE at three resolutions: each runs to the end, conserves, and
    // the final length converges.
    let mut len = Vec::new();
    for n in [8i64, 12, 16] {
        let cells = format!("mesh.cells=[{n},{}]", 3 * n);
        let mut sim = run("verify/impact_ale.toml", &[&cells]);
        assert!(sim.reached_end());
        audit_ok(&mut sim, &format!("impact {n}x{}", 3 * n));
        let l = tip_height(&sim, n, 3 * n);
        let ale = sim.ale().expect("ale");
        println!(
            "relaxed ALE {n}x{}: final length {l:.4} cm, {} remaps, {} cycles, KE dissipated by the remap {:.3e}",
            3 * n,
            ale.remaps,
            sim.cycle(),
            ale.kinetic_dissipated
        );
        len.push(l);
    }
    // docs/verification.md: 0.2232, 0.2419, 0.2495 cm; the differences
    // 0.0187 then 0.0076 (ratio 0.41): converging.
    for (k, want) in [0.2232, 0.2419, 0.2495].into_iter().enumerate() {
        assert_within(&format!("final length {k}"), len[k], want, 1e-4);
    }
    let (d1, d2) = ((len[1] - len[0]).abs(), (len[2] - len[1]).abs());
    assert_within("difference ratio", d2 / d1, 0.41, 0.02);
}

/// Relaxation on an AMR hierarchy (paper §4.3): two levels from 4x12 (the
/// finest resolution of the uniform 12x36 run) run the splash to the end,
/// conserve, and end within 3% of the uniform relaxed length.
#[test]
fn the_fast_impact_relaxes_on_an_amr_hierarchy_too() {
    let uniform = run("verify/impact_ale.toml", &[]);
    let l_uniform = tip_height(&uniform, 12, 36);
    let mut sim = run(
        "verify/impact_ale.toml",
        &[
            "mesh.cells=[4,12]",
            "amr.max_levels=2",
            "amr.indicator=[{field='internal_energy', threshold=0.02}]",
        ],
    );
    assert!(sim.reached_end());
    assert_eq!(sim.hierarchy().levels.len(), 2);
    // Mass to round-off; energy to the coarse-fine interface error of the
    // Lagrangian AMR scheme (the AMR impact study: 1e-3), measured 2.2e-4.
    assert_audits(&mut sim, "impact on 2 levels", 1e-14, 2.5e-4);
    let l = tip_height(&sim, 4, 12);
    let ale = sim.ale().expect("ale");
    println!(
        "relaxed ALE on 2 levels from 4x12: final length {l:.4} cm ({} remaps, {} cycles) against {l_uniform:.4} uniform 12x36",
        ale.remaps,
        sim.cycle()
    );
    assert_eq!(ale.remaps, sim.cycle(), "relaxed every cycle");
    // docs/verification.md: 0.2389 against the uniform 0.2419 (−1.2%).
    assert_within("uniform 12x36 length", l_uniform, 0.2419, 1e-4);
    assert_within("length on 2 levels", l, 0.2389, 1e-4);
}

#[test]
fn the_relaxed_taylor_cylinder_in_rz_agrees_with_the_lagrangian_one() {
    // Axisymmetric remap (volumes per radian): the Taylor cylinder of
    // paper/impact_rz on one level, Lagrangian and relaxed every cycle. The
    // final length agrees; the relaxed foot keeps its cells open, so the
    // stable step stays larger.
    let lag = run("paper/impact_rz.toml", &["amr.max_levels=1"]);
    let mut ale = run(
        "paper/impact_rz.toml",
        &["amr.max_levels=1", "ale.enabled=true"],
    );
    audit_ok(&mut ale, "Taylor RZ relaxed");
    let (nx, ny) = (16, 100);
    let tip = |s: &spall_solver::Simulation| {
        s.node_records()
            .iter()
            .find(|n| n.i == 0 && n.j == ny)
            .map(|n| n.y)
            .expect("tip")
    };
    let (a, b) = (tip(&lag), tip(&ale));
    println!(
        "Taylor RZ {nx}x{ny}: Lagrangian length {a:.5} in {} cycles, relaxed {b:.5} in {} cycles",
        lag.cycle(),
        ale.cycle()
    );
    // docs/verification.md: 1.94383 and 1.94430 cm (0.02% apart), in 12 720
    // and 5 777 cycles.
    assert_within("Lagrangian length", a, 1.94383, 2e-5);
    assert_within("relaxed length", b, 1.94430, 2e-5);
    assert_within(
        "cycle ratio",
        ale.cycle() as f64 / lag.cycle() as f64,
        0.454,
        0.005,
    );
}

#[test]
fn an_eulerian_return_from_far_away_takes_several_passes_and_conserves() {
    // Sod run Lagrangian (advection off) until the contact has moved several
    // cells, then switched to Eulerian: the first remaps cannot bring the
    // nodes back within half an edge each, so they take several passes, and
    // the mesh is back on the initial one within a few cycles.
    let mut sim = build(
        "verify/sod.toml",
        &[EULERIAN[0], EULERIAN[1], "mesh.cells=[100,1]"],
    );
    sim.set_advection(false).expect("switch");
    while sim.time() < 0.15 {
        sim.step().expect("step");
    }
    let moved = sim
        .node_records()
        .iter()
        .map(|n| (n.x - n.i as f64 / 100.0).abs())
        .fold(0.0, f64::max);
    assert!(
        moved > 0.03,
        "the contact region moved {moved}, want several cells"
    );
    sim.set_advection(true).expect("switch");
    let before = *sim.ale().expect("ale");
    for _ in 0..12 {
        sim.step().expect("step");
    }
    let after = *sim.ale().expect("ale");
    let passes = after.cell_updates - before.cell_updates;
    println!(
        "return from {moved:.4} cm: {} remaps, {} cell updates of 100 cells, {} unreached",
        after.remaps - before.remaps,
        passes,
        after.unreached - before.unreached
    );
    assert!(passes > 12 * 100, "more than one pass per remap at first");
    for n in sim.node_records() {
        assert!((n.x - n.i as f64 / 100.0).abs() < 1e-12, "{n:?}");
    }
    audit_ok(&mut sim, "Sod return");
}

#[test]
fn the_distortion_trigger_remaps_only_when_the_mesh_needs_it() {
    use spall_solver::amr::remap::level_distortion;
    let set = |v: u32, ale: bool| {
        vec![
            "mesh.cells=[8,24]".to_string(),
            format!("region[0].velocity=['0 m/s', '-{v} m/s']"),
            format!("ale.enabled={ale}"),
            "ale.every=1000000".to_string(),
            "ale.distortion=0.4".to_string(),
        ]
    };
    let text = spall_tests::scene_text("verify/impact_ale.toml");
    let sim = |o: Vec<String>| spall_solver::Simulation::from_text(&text, &o).expect("scene");
    // At 250 m/s the mesh never gets that distorted: no remap, and the run is
    // the Lagrangian one bit for bit.
    let mut quiet = sim(set(250, true));
    let mut lag = sim(set(250, false));
    run_with(&mut quiet, |_| {}).expect("run");
    run_with(&mut lag, |_| {}).expect("run");
    assert_eq!(quiet.ale().expect("ale").remaps, 0);
    let bits = |s: &spall_solver::Simulation| {
        s.node_records()
            .iter()
            .map(|n| (n.x.to_bits(), n.y.to_bits()))
            .collect::<Vec<_>>()
    };
    assert!(
        bits(&quiet) == bits(&lag),
        "no remap: the Lagrangian result"
    );
    // At 600 m/s: the first remap comes right after the first step that
    // takes the Lagrangian mesh past the threshold.
    let mut lag = sim(set(600, false));
    let mut first_lag = None;
    run_with(&mut lag, |s| {
        if first_lag.is_none() && level_distortion(&s.hierarchy().levels[0]) > 0.4 {
            first_lag = Some(s.cycle());
        }
    })
    .expect("run");
    let mut ale = sim(set(600, true));
    let mut first_remap = None;
    run_with(&mut ale, |s| {
        if first_remap.is_none() && s.ale().is_some_and(|a| a.remaps > 0) {
            first_remap = Some(s.cycle());
        }
    })
    .expect("run");
    audit_ok(&mut ale, "distortion trigger");
    let a = ale.ale().expect("ale");
    println!(
        "distortion trigger 0.4 at 600 m/s: first past it at cycle {first_lag:?}, first remap at {first_remap:?}; {} remaps in {} cycles",
        a.remaps,
        ale.cycle()
    );
    assert!(first_lag.is_some() && first_remap == first_lag);
    assert!(a.remaps < ale.cycle());
}
