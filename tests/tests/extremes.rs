//! Stability at the extremes a user may ask for: impact speeds from 1 m/s to
//! 6 km/s, CFL numbers from 0.05 to 1.0, meshes of one cell across a part,
//! domains from micrometres to metres, 10⁵ cycles, five AMR levels, soft,
//! stiff and nearly incompressible solids, a material at its failure strain
//! from the first step. Each case either completes with its audits within
//! their bounds and every cell finite, of positive volume and density, with
//! εp and damage that never decrease in a cell (one level: the same cells
//! throughout), or stops with a numerical error that names the cell and
//! keeps a finite last good state.

use spall_solver::{Simulation, SolverError};
use spall_tests::{assert_figure, assert_within, build};

/// Check the state: every cell finite with positive volume and density,
/// εp and damage non-negative, failed exactly where D ≥ 1.
fn check_state(sim: &Simulation, what: &str) {
    for c in sim.cell_records() {
        let all = [
            c.x, c.y, c.volume, c.mass, c.rho, c.p, c.e, c.eps_p, c.damage,
        ];
        assert!(
            all.iter().all(|v| v.is_finite()),
            "{what}: a non-finite cell at cycle {}: {c:?}",
            sim.cycle()
        );
        assert!(c.volume > 0.0 && c.rho > 0.0, "{what}: cell {c:?}");
        // Damage may pass 1 in the step a cell fails (the step's Δεp over
        // the failure strain), never before: D ≥ 1 exactly on failed cells.
        assert!(c.eps_p >= 0.0 && c.damage >= 0.0, "{what}: {c:?}");
        assert_eq!(c.failed, c.damage >= 1.0, "{what}: {c:?}");
    }
    for n in sim.node_records() {
        assert!(
            [n.x, n.y, n.u, n.v].iter().all(|v| v.is_finite()),
            "{what}: node {n:?}"
        );
    }
}

/// Run to the end (or the first error), checking the state every `every`
/// cycles and, on one level, that no cell's εp or damage decreases.
fn run_checked(sim: &mut Simulation, what: &str, every: u64) -> Result<(), SolverError> {
    let one_level = sim.hierarchy().levels.len() == 1 && !sim.adaptive();
    let mut last: Vec<(f64, f64)> = Vec::new();
    let mut observe = |sim: &Simulation| {
        check_state(sim, what);
        if one_level {
            let now: Vec<(f64, f64)> = sim
                .cell_records()
                .iter()
                .map(|c| (c.eps_p, c.damage))
                .collect();
            if last.len() == now.len() {
                for (k, (a, b)) in last.iter().zip(&now).enumerate() {
                    assert!(
                        b.0 >= a.0 && b.1 >= a.1,
                        "{what}: cell {k} went from (eps_p, D) = {a:?} to {b:?} by cycle {}",
                        sim.cycle()
                    );
                }
            }
            last = now;
        }
    };
    observe(sim);
    while !sim.finished() {
        sim.step()?;
        if sim.cycle().is_multiple_of(every) {
            observe(sim);
        }
    }
    observe(sim);
    Ok(())
}

/// Run a bundled scene with overrides to its end, checked; it must complete
/// with its energy audit below `energy_tol` and its mass exact.
fn completes(rel: &str, sets: &[&str], every: u64, energy_tol: f64) -> Simulation {
    let what = format!("{rel} {sets:?}");
    let mut sim = build(rel, sets);
    run_checked(&mut sim, &what, every).unwrap_or_else(|e| panic!("{what}: {e}"));
    // Mass is exact on one level (cell masses never change) and to
    // round-off of the sums on a hierarchy (regrids regroup them).
    let (m0, m1) = sim.masses();
    if sim.hierarchy().levels.len() == 1 {
        assert_eq!(m0, m1, "{what}: mass");
    } else {
        assert!(((m1 - m0) / m0).abs() < 1e-14, "{what}: mass {m0} -> {m1}");
    }
    let a = sim.audit_energy();
    assert!(
        a.relative_error < energy_tol,
        "{what}: energy error {}",
        a.relative_error
    );
    sim
}

fn probe(sim: &Simulation, name: &str) -> f64 {
    let k = sim
        .probe_columns()
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no probe {name}"));
    sim.probe_values()[k]
}

const ONE_LEVEL: [&str; 2] = ["amr.max_levels=1", "mesh.cells=[12,36]"];

#[test]
fn impacts_from_1_m_s_to_1_km_s_complete_and_6_km_s_stops_at_a_named_cell() {
    let mut eps = Vec::new();
    for v in ["-1 m/s", "-250 m/s", "-1000 m/s"] {
        let speed = format!("region.0.velocity=['0 m/s', '{v}']");
        let sets = [ONE_LEVEL[0], ONE_LEVEL[1], "time.t_end=10", speed.as_str()];
        let sim = completes("paper/impact_2d.toml", &sets, 10, 1e-12);
        eps.push((
            sim.maxima().eps_p,
            probe(&sim, "tip.y"),
            probe(&sim, "tip.v"),
        ));
    }
    // 1 m/s stays elastic and the bar bounces back (at 10 us its tip is on
    // its way up: measured y 2.34710, v +1.2 m/s); faster impacts are
    // plastic and shorten it.
    assert_eq!(eps[0].0, 0.0, "{eps:?}");
    assert!(eps[0].2 > 0.0 && eps[0].1 > 2.347, "{eps:?}");
    let eps: Vec<f64> = eps.iter().map(|e| e.0).collect();
    assert!(eps[1] > 0.1 && eps[2] > eps[1], "{eps:?}");
    // At 6 km/s the bar splashes along the wall and a corner cell is
    // crushed (at 4.3 us its length falls to 8e-7 cm, its viscosity reaches
    // 4e12 Mbar and the step to 2e-11 us): a numerical error naming the
    // cell, the last good state kept. Over the 4400 ever shorter steps
    // before it the energy audit loses digits to the viscosity's size
    // (measured 1.4e-8 at the end, 2.6e-13 before the crush).
    let speed = "region.0.velocity=['0 m/s', '-6000 m/s']";
    let mut sim = build("paper/impact_2d.toml", &[ONE_LEVEL[0], ONE_LEVEL[1], speed]);
    let e = run_checked(&mut sim, "6 km/s", 10).expect_err("a cell is crushed");
    let msg = e.to_string();
    assert!(msg.contains("cell (") && msg.contains("near ("), "{msg}");
    check_state(&sim, "6 km/s, the last good state");
    assert_within("6 km/s: last good state's time", sim.time(), 4.3, 0.05);
    let a = sim.audit_energy();
    assert_figure("6 km/s: energy error", a.relative_error, 1.4e-8, 0.05);
}

#[test]
fn cfl_numbers_from_0_05_to_1_0_give_the_same_answer() {
    let mut eps = Vec::new();
    for cfl in ["0.05", "0.5", "0.9", "1.0"] {
        let c = format!("time.cfl={cfl}");
        let sets = [
            "amr.max_levels=1",
            "mesh.cells=[36,108]",
            "time.t_end=10",
            c.as_str(),
        ];
        let sim = completes("paper/impact_2d.toml", &sets, 50, 1e-12);
        eps.push((sim.maxima().eps_p, probe(&sim, "tip.y")));
    }
    // docs/verification.md: max εp 0.6833 / 0.6835 / 0.6998 (+2.4% at 0.9), tip
    // 2.12086 / 2.12085 / 2.12294 (+0.10%). Above 0.9 the hourglass
    // filter's damping makes the step unstable (max εp 2.9 at 1.0 when it
    // was taken; docs/verification.md, "Extremes"), so the steps use 0.9,
    // with a note: CFL 1.0 is the 0.9 run.
    assert_eq!(eps[3], eps[2], "CFL 1.0 is not lowered to 0.9");
    let scene = spall_solver::scene::load(
        include_str!("../../inputs/paper/impact_2d.toml"),
        &["time.cfl=1.0".to_string()],
    )
    .expect("scene");
    let notes = spall_solver::scene::validate::risky(&scene);
    assert!(
        notes
            .iter()
            .any(|(k, why)| k == "time.cfl" && why.contains("the steps use 0.90")),
        "{notes:?}"
    );
    // The docs' figures, each to its last stated digit.
    let want = [(0.6833, 2.12086), (0.6835, 2.12085), (0.6998, 2.12294)];
    for (k, (e, y)) in want.into_iter().enumerate() {
        assert_within(&format!("max eps_p, CFL case {k}"), eps[k].0, e, 1e-4);
        assert_within(&format!("tip, CFL case {k}"), eps[k].1, y, 1e-5);
    }
}

#[test]
fn a_gas_a_millionth_of_its_neighbours_density_is_crushed_at_the_wall() {
    // Sod's tube with rho = 1e-6, p = 1e-7 on the right (docs/verification.md,
    // "Extremes"): the light gas's Lagrangian cells take the whole
    // compression and the one at the right wall collapses at t = 0.158: a
    // numerical error naming it, the last good state kept.
    let light = "region.1.density=1e-6";
    let p = "region.1.pressure=1e-7";
    let mut sim = build("verify/sod.toml", &[light, p]);
    let e = run_checked(&mut sim, "light gas", 10).expect_err("the wall cell collapses");
    assert!(e.is_numerical(), "{e}");
    let msg = e.to_string();
    println!("light gas: {msg}");
    assert!(
        msg.contains("near (1.000000e0, "),
        "the cell at the right wall: {msg}"
    );
    check_state(&sim, "light gas, the last good state");
    assert_within("light gas: last good state's time", sim.time(), 0.158, 5e-4);
    let (m0, m1) = sim.masses();
    assert_eq!(m0, m1, "mass of the last good state");
}

#[test]
fn parts_one_cell_across_or_thick_complete() {
    for cells in ["mesh.cells=[1,1]", "mesh.cells=[1,3]", "mesh.cells=[3,1]"] {
        let sim = completes(
            "paper/impact_2d.toml",
            &["amr.max_levels=1", cells, "time.t_end=10"],
            1,
            1e-12,
        );
        assert!(probe(&sim, "tip.y") < 2.347, "{cells}");
    }
}

#[test]
fn micrometres_and_metres_are_the_centimetre_run_scaled() {
    let run = |hi: &str, t_end: &str| {
        let sets = [ONE_LEVEL[0], ONE_LEVEL[1], hi, t_end];
        let sim = completes("paper/impact_2d.toml", &sets, 100, 1e-12);
        (sim.cycle(), sim.maxima().eps_p)
    };
    let cm = run("mesh.hi=[0.764, 2.347]", "time.t_end=30");
    let um = run("mesh.hi=['7.64 um', '23.47 um']", "time.t_end='30 ns'");
    let m = run("mesh.hi=['7.64 m', '23.47 m']", "time.t_end='30 ms'");
    for (what, r) in [("um", um), ("m", m)] {
        assert_eq!(r.0, cm.0, "{what}: cycles");
        assert!(
            (r.1 / cm.1 - 1.0).abs() < 1e-12,
            "{what}: eps_p {} against {}",
            r.1,
            cm.1
        );
    }
}

#[test]
fn a_hundred_thousand_cycles_keep_mass_exact_and_energy_to_round_off() {
    // Sod's tube at 50 cells, its waves reflecting between the walls.
    let sim = completes(
        "verify/sod.toml",
        &[
            "mesh.cells=[50,1]",
            "time.t_end=1e9",
            "time.dt_min=1e-9",
            "time.max_cycles=100000",
        ],
        10_000,
        // Measured 2.3e-15.
        5e-15,
    );
    assert_eq!(sim.cycle(), 100_000);
}

#[test]
fn five_levels_keep_mass_exact() {
    let sim = completes(
        "verify/sod.toml",
        &[
            "mesh.cells=[10,1]",
            "amr.max_levels=5",
            "amr.indicator=[{field='density', threshold=0.01}]",
            "time.t_end=0.1",
        ],
        5,
        // The coarse-fine interfaces lose energy (docs/verification.md,
        // "AMR"): measured 4.5e-7 with 14 337 cells on level 4.
        5e-7,
    );
    assert_eq!(sim.hierarchy().levels.len(), 5, "all five levels in use");
}

#[test]
fn soft_stiff_and_nearly_incompressible_solids_complete() {
    // Lead-like, tungsten-like, and K/G = 1000 (Poisson's ratio 0.4995).
    let cases: [&[&str]; 3] = [
        &[
            "material.0.rho0=11.34",
            "material.0.eos={kind='linear', k=0.46}",
            "material.0.strength={kind='power_law', g=0.056, a=0.0002, b=0.01, c=0.3}",
        ],
        &[
            "material.0.rho0=19.3",
            "material.0.eos={kind='linear', k=3.1}",
            "material.0.strength={kind='power_law', g=1.6, a=0.015, b=0.01, c=0.1}",
        ],
        &[
            "material.0.eos={kind='linear', k=0.76}",
            "material.0.strength={kind='power_law', g=0.00076, a=0.00002, b=0.01, c=0.1}",
        ],
    ];
    for case in cases {
        let mut sets = vec![ONE_LEVEL[0], ONE_LEVEL[1], "time.t_end=10"];
        sets.extend_from_slice(case);
        completes("paper/impact_2d.toml", &sets, 20, 1e-12);
    }
}

#[test]
fn a_material_at_its_failure_strain_from_the_first_step_fails_cleanly() {
    // Failure strain 1e-4 everywhere: the strip fails as soon as it yields.
    let sets = [
        "material.0.failure={kind='johnson_cook', d1=1e-4, d2=0.0, d3=0.0, d4=0.0, d5=0.0}",
        "material.1.failure={kind='johnson_cook', d1=1e-4, d2=0.0, d3=0.0, d4=0.0, d5=0.0}",
    ];
    let sim = completes("verify/tension_strip.toml", &sets, 5, 1e-12);
    let m = sim.maxima();
    assert!(m.failed_cells > 0, "cells fail");
    assert!(sim.first_failure_time().expect("a failure") < 5.0);
    for c in sim.cell_records().iter().filter(|c| c.failed) {
        assert!(c.p >= 0.0, "a failed cell carries no tension: {c:?}");
    }
}
