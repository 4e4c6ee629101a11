//! Open faces of Eulerian runs (`kind = "inflow"`, `kind = "outflow"`):
//!
//! * a pressurised uniform flow through the mesh (in x, in y, diagonally)
//!   stays uniform to round-off over five flow-through times, its mass the
//!   initial mass plus what came in, its energy audit closed;
//! * Sod's tube open at both ends is the closed tube's answer until the
//!   waves reach the ends, and the shock leaves through the outflow face
//!   without disturbing the star state behind it;
//! * a Mach 2 shock stands still between a supersonic inflow and an outflow
//!   holding the downstream pressure, for 38 upstream flow-through times;
//! * planar Noh with the gas entering through an inflow face gives the
//!   free open face's plateau and shock;
//! * what the open faces cannot do is refused by key.

use spall_solver::Simulation;
use spall_tests::exact::riemann::{Primitive, RiemannSolution};
use spall_tests::{assert_audits, assert_within, run_with, scene_text};

/// A box of ideal gas (γ = 1.4) on `cells` over [0, 1] × [0, `h`] with one
/// region (`region`, TOML inline-table fields) and the faces `faces`
/// (TOML `[[boundary]]` tables), Eulerian.
fn gas_box(cells: [usize; 2], h: f64, t_end: f64, region: &str, faces: &str) -> String {
    format!(
        r#"
[scene]
title = "open faces"
geometry = "planar"
[time]
t_end = {t_end}
cfl = 0.5
[[material]]
name = "gas"
rho0 = 1.0
eos = {{ kind = "ideal_gas", gamma = 1.4 }}
[mesh]
kind = "box"
lo = [0.0, 0.0]
hi = [1.0, {h}]
cells = [{}, {}]
[[region]]
material = "gas"
{region}
[ale]
enabled = true
mode = "eulerian"
{faces}
"#,
        cells[0], cells[1]
    )
}

fn run_text(text: &str, set: &[&str]) -> Simulation {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let mut sim = Simulation::from_text(text, &set).unwrap_or_else(|e| panic!("{e}"));
    run_with(&mut sim, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    sim
}

/// The largest relative departure of ρ, p, e and the node velocities from
/// the uniform state (ρ, p, u, v).
fn departure(sim: &Simulation, rho: f64, p: f64, u: [f64; 2]) -> f64 {
    let mut worst: f64 = 0.0;
    for c in sim.cell_records() {
        worst = worst
            .max((c.rho / rho - 1.0).abs())
            .max((c.p / p - 1.0).abs());
    }
    let speed = u[0].hypot(u[1]);
    for n in sim.node_records() {
        worst = worst.max(((n.u - u[0]).abs() + (n.v - u[1]).abs()) / speed);
    }
    worst
}

#[test]
fn a_uniform_flow_passes_through_inflow_and_outflow_faces_unchanged() {
    let wall = |s: &str| format!("[[boundary]]\nside = \"{s}\"\nkind = \"wall\"\n");
    let outflow = |s: &str| format!("[[boundary]]\nside = \"{s}\"\nkind = \"outflow\"\n");
    let inflow = |s: &str, u: [f64; 2]| {
        format!(
            "[[boundary]]\nside = \"{s}\"\nkind = \"inflow\"\ndensity = 1.0\npressure = 1.0\nvelocity = [{}, {}]\n",
            u[0], u[1]
        )
    };
    let cases: [(&str, [f64; 2], String); 3] = [
        (
            "along x",
            [0.5, 0.0],
            inflow("x-", [0.5, 0.0]) + &outflow("x+") + &wall("y-") + &wall("y+"),
        ),
        (
            "along y",
            [0.0, 0.5],
            inflow("y-", [0.0, 0.5]) + &outflow("y+") + &wall("x-") + &wall("x+"),
        ),
        (
            "diagonally",
            [0.4, 0.3],
            inflow("x-", [0.4, 0.3]) + &inflow("y-", [0.4, 0.3]) + &outflow("x+") + &outflow("y+"),
        ),
    ];
    for (what, u, faces) in cases {
        // A unit square of 20 x 20 cells, five flow-through times; the
        // diagonal flow on 3 x 3 patches, through which it crosses the
        // open faces' shared nodes.
        let region = format!(
            "density = 1.0\npressure = 1.0\nvelocity = [{}, {}]",
            u[0], u[1]
        );
        let t_end = 5.0 / u[0].max(u[1]);
        let patches = if what == "diagonally" {
            "mesh.max_patch=7"
        } else {
            "mesh.max_patch=128"
        };
        let mut sim = run_text(&gas_box([20, 20], 1.0, t_end, &region, &faces), &[patches]);
        let d = departure(&sim, 1.0, 1.0, u);
        let (m0, m1) = sim.masses();
        println!(
            "uniform flow {what}: {} cycles, largest departure {d:.2e}, mass {m0} -> {m1} (in {:.3e})",
            sim.cycle(),
            sim.mass_inflow()
        );
        assert!(d < 1e-12, "{what}: departure {d:e}");
        assert_audits(&mut sim, what, 1e-14, 1e-12);
    }
}

/// Sod's tube on 200 cells, closed (walls) or open at both ends (outflow),
/// to `t_end`.
fn sod_tube(open: bool, t_end: f64) -> Simulation {
    let kind = if open { "outflow" } else { "wall" };
    let text = scene_text("verify/sod.toml");
    let set = [
        "ale.enabled=true".to_string(),
        "ale.mode=\"eulerian\"".to_string(),
        format!("time.t_end={t_end}"),
        format!(
            "boundary=[{{side='x-', kind='{kind}'}}, {{side='x+', kind='{kind}'}}, {{side='y-', kind='wall'}}, {{side='y+', kind='wall'}}]"
        ),
    ];
    let mut sim = Simulation::from_text(&text, &set).unwrap_or_else(|e| panic!("{e}"));
    run_with(&mut sim, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    sim
}

#[test]
fn sod_in_an_open_tube_is_the_closed_tube_until_the_waves_leave() {
    // At t = 0.25 no wave has reached either end (shock at 0.938,
    // rarefaction head at 0.204): the open tube is the closed one.
    let (closed, open) = (sod_tube(false, 0.25), sod_tube(true, 0.25));
    assert_eq!(closed.cycle(), open.cycle());
    let mut worst: f64 = 0.0;
    for (a, b) in closed.cell_records().iter().zip(&open.cell_records()) {
        worst = worst.max((a.rho - b.rho).abs()).max((a.p - b.p).abs());
    }
    println!("open vs closed Sod at t = 0.25: largest difference {worst:.2e}");
    // Measured 1.5e-12: the remap's round-off beside the open faces.
    assert!(worst < 2e-12, "open and closed tubes differ by {worst:e}");
    // At t = 0.30 the shock has left through the x+ face (at 1.026, five
    // cells out): behind it the star state holds, p* = 0.30313, up to the
    // last cells.
    let mut sim = sod_tube(true, 0.30);
    let ex = RiemannSolution::solve(
        Primitive::new(1.0, 0.0, 1.0),
        Primitive::new(0.125, 0.0, 0.1),
        1.4,
    );
    let star = ex.sample((0.95 - 0.5) / 0.30);
    let cells = sim.cell_records();
    let behind: Vec<_> = cells.iter().filter(|c| c.x > 0.8 && c.x < 0.96).collect();
    let worst_p = behind
        .iter()
        .map(|c| (c.p / star.p - 1.0).abs())
        .fold(0.0, f64::max);
    let last = cells.last().expect("cells");
    println!(
        "open Sod at t = 0.30: star pressure {:.5} within {worst_p:.2e} over 0.8 < x < 0.96; last cell p {:.4}",
        star.p, last.p
    );
    assert!(
        worst_p < 1e-3,
        "the star state behind the exiting shock: {worst_p:e}"
    );
    // Found, measured: the cell at the outflow face is 27% under p* five
    // cells after the shock left (the face takes its velocity from the node
    // inside, and behind a strong subsonic exit that reflects an expansion;
    // docs/verification.md, "Open faces"). Held so a change shows.
    assert_within("last cell's pressure", last.p, 0.2202, 5e-4);
    assert_audits(&mut sim, "open Sod", 1e-14, 1e-12);
}

#[test]
fn a_shock_stands_between_an_inflow_and_an_outflow_holding_the_back_pressure() {
    // Mach 2 in γ = 1.4: upstream ρ = 1, p = 1, u = 2√1.4 (supersonic, all
    // prescribed at the inflow); downstream ρ = 8/3, p = 4.5, u = u1·3/8
    // (Rankine–Hugoniot), the outflow holding p = 4.5. The shock starts at
    // x = 0.5 and stays: 38 upstream flow-through times.
    let u1 = 2.0 * 1.4_f64.sqrt();
    let (rho2, p2, u2) = (8.0 / 3.0, 4.5, u1 * 3.0 / 8.0);
    let region = format!("density = 1.0\npressure = 1.0\nvelocity = [{u1}, 0.0]");
    let faces = format!(
        r#"[[region]]
material = "gas"
where = {{ box = {{ lo = [0.5, 0.0], hi = [1.0, 0.01] }} }}
density = {rho2}
pressure = {p2}
velocity = [{u2}, 0.0]
[[boundary]]
side = "x-"
kind = "inflow"
density = 1.0
pressure = 1.0
velocity = [{u1}, 0.0]
[[boundary]]
side = "x+"
kind = "outflow"
pressure = {p2}
[[boundary]]
side = "y-"
kind = "wall"
[[boundary]]
side = "y+"
kind = "wall"
"#
    );
    let mut sim = run_text(&gas_box([100, 1], 0.01, 16.0, &region, &faces), &[]);
    let cells = sim.cell_records();
    let mid = 0.5 * (1.0 + rho2);
    let x_shock = cells
        .windows(2)
        .find(|w| w[0].rho < mid && w[1].rho >= mid)
        .map(|w| w[0].x + (w[1].x - w[0].x) * (mid - w[0].rho) / (w[1].rho - w[0].rho))
        .expect("a shock");
    let down = &cells[75];
    println!(
        "standing shock at t = 16: at x = {x_shock:.4}; downstream rho {:.5} p {:.5}; {} cycles",
        down.rho,
        down.p,
        sim.cycle()
    );
    assert_within("shock position", x_shock, 0.4984, 5e-4);
    assert!(
        (down.rho / rho2 - 1.0).abs() < 1e-3,
        "downstream density {}",
        down.rho
    );
    assert!(
        (down.p / p2 - 1.0).abs() < 1e-3,
        "downstream pressure {}",
        down.p
    );
    // The supersonic upstream state is the inflow's: 1.2e-10 at ten cells
    // ahead of the shock (its viscous precursor).
    let upstream = cells
        .iter()
        .filter(|c| c.x < 0.4)
        .map(|c| (c.rho - 1.0).abs().max((c.p - 1.0).abs()))
        .fold(0.0, f64::max);
    println!("standing shock: upstream departure {upstream:.2e}");
    assert!(upstream < 2e-10, "upstream departure {upstream:e}");
    assert_audits(&mut sim, "standing shock", 1e-14, 1e-12);
}

#[test]
fn noh_through_an_inflow_face_is_noh_through_a_free_open_face() {
    let base = [
        "ale.enabled=true",
        "ale.mode=\"eulerian\"",
        "mesh.cells=[100,1]",
    ];
    let text = scene_text("verify/noh.toml");
    let inflow = "boundary=[{side='x-', kind='wall'}, {side='y-', kind='wall'}, {side='y+', kind='wall'}, \
                  {side='x+', kind='inflow', density=1.0, velocity=[-1.0, 0.0], energy=0.0}]";
    let mut with_inflow = run_text(&text, &[base[0], base[1], base[2], inflow]);
    let free = run_text(&text, &base);
    let t = with_inflow.time();
    // The gas at rho = 1, u = -1 came in: rho u t per unit height, 0.01 high.
    assert_within("inflow mass", with_inflow.mass_inflow(), t * 0.01, 1e-14);
    let (a, b) = (with_inflow.cell_records(), free.cell_records());
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x.rho - y.rho).abs())
        .fold(0.0, f64::max);
    let plateau: Vec<_> = a.iter().filter(|c| c.x > 0.05 && c.x < 0.17).collect();
    let rho = plateau.iter().map(|c| c.rho).sum::<f64>() / plateau.len() as f64;
    println!(
        "Noh through an inflow face: plateau rho {rho:.4}; against the free open face {worst:.2e}"
    );
    assert_within("plateau density", rho, 4.0137, 1e-4);
    assert!(
        worst < 1e-10,
        "inflow and free open face differ by {worst:e}"
    );
    assert_audits(&mut with_inflow, "Noh, inflow", 1e-14, 1e-12);
}

#[test]
fn open_faces_are_refused_where_they_cannot_work() {
    let text = scene_text("verify/sod.toml");
    // Each case: whether it runs Eulerian, its settings, and what the
    // message must name.
    let cases: [(bool, &[&str], &[&str]); 8] = [
        // An open face in a Lagrangian run.
        (
            false,
            &["boundary.1.kind=\"outflow\""],
            &["boundary[1].kind", "eulerian"],
        ),
        // A velocity-driven face in the Eulerian mode.
        (
            true,
            &["boundary.0={side='x-', kind='velocity', table=[[0.0, 0.1]]}"],
            &["boundary[0].kind", "inflow"],
        ),
        // An inflow without its velocity.
        (
            true,
            &["boundary.0={side='x-', kind='inflow', density=1.0}"],
            &["boundary[0].velocity"],
        ),
        // A state on a wall.
        (
            false,
            &["boundary.0={side='x-', kind='wall', density=1.0}"],
            &["boundary[0].density"],
        ),
        // Pressure and energy both.
        (
            true,
            &[
                "boundary.0={side='x-', kind='inflow', velocity=[0.1, 0.0], pressure=1.0, energy=2.5}",
            ],
            &["boundary[0].pressure"],
        ),
        // An inflow whose velocity leaves the mesh.
        (
            true,
            &["boundary.1={side='x+', kind='inflow', velocity=[0.1, 0.0], pressure=0.1}"],
            &["boundary[1].velocity", "outflow"],
        ),
        // A table's keys on an open face.
        (
            true,
            &["boundary.1={side='x+', kind='outflow', after='free'}"],
            &["boundary[1].after"],
        ),
        // Axisymmetric.
        (
            true,
            &[
                "scene.geometry=\"axisymmetric\"",
                "mesh.lo=[1.0, 0.0]",
                "mesh.hi=[2.0, 0.01]",
                "boundary.1.kind=\"outflow\"",
            ],
            &["boundary[1].kind", "planar"],
        ),
    ];
    for (eulerian, set, names) in cases {
        let mut all: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        if eulerian {
            all.extend(["ale.enabled=true".into(), "ale.mode=\"eulerian\"".into()]);
        }
        let e = match Simulation::from_text(&text, &all) {
            Ok(_) => panic!("accepted: {all:?}"),
            Err(e) => e.to_string(),
        };
        assert!(names.iter().all(|n| e.contains(n)), "{set:?}: {e}");
    }
}

#[test]
fn open_faces_give_the_same_bits_for_any_patch_split_band_and_thread_count() {
    // The open Sod tube after the shock has left, on one patch, on 8
    // patches of 25 cells, one row per band, and on 1 and 3 threads: the
    // same cells and nodes (the totals' sums group by patch).
    let sod = |set: &[&str], band: Option<usize>, threads: usize| {
        let text = scene_text("verify/sod.toml");
        let mut all = vec![
            "ale.enabled=true".to_string(),
            "ale.mode=\"eulerian\"".to_string(),
            "time.t_end=0.35".to_string(),
            "boundary=[{side='x-', kind='outflow'}, {side='x+', kind='outflow'}, {side='y-', kind='wall'}, {side='y+', kind='wall'}]".to_string(),
        ];
        all.extend(set.iter().map(|s| s.to_string()));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut sim = Simulation::from_text(&text, &all).unwrap_or_else(|e| panic!("{e}"));
            if let Some(b) = band {
                sim.set_band_cells(b);
            }
            run_with(&mut sim, |_| {}).unwrap_or_else(|e| panic!("{e}"));
            (
                sim.cell_records(),
                sim.node_records(),
                sim.energies().total(),
            )
        })
    };
    let one = sod(&[], None, 1);
    for (set, band, threads) in [
        (&["mesh.max_patch=25"][..], None, 1),
        (&["mesh.max_patch=25"][..], Some(1), 3),
        (&[][..], Some(1), 1),
    ] {
        let other = sod(set, band, threads);
        let what = format!("{set:?}, band {band:?}, {threads} threads");
        assert!(one.0 == other.0, "{what}: cells differ");
        assert!(one.1 == other.1, "{what}: nodes differ");
    }
    // Through y faces too: the uniform diagonal flow (inflow x−, y−; outflow x+, y+) on 20 x 20 cells, one patch or
    // 3 x 3, the default bands or one row per band, 1 or 3 threads.
    let u = [0.4, 0.3];
    let faces = ["x-", "y-"]
        .map(|side| {
            format!(
                "[[boundary]]\nside = \"{side}\"\nkind = \"inflow\"\ndensity = 1.0\npressure = 1.0\nvelocity = [{}, {}]\n",
                u[0], u[1]
            )
        })
        .join("")
        + "[[boundary]]\nside = \"x+\"\nkind = \"outflow\"\n[[boundary]]\nside = \"y+\"\nkind = \"outflow\"\npressure = 1.0\n";
    // A pressure pulse in the middle, so the faces see waves, not a uniform state.
    let region = format!(
        "density = 1.0\npressure = 1.0\nvelocity = [{}, {}]\n[[region]]\nmaterial = \"gas\"\nwhere = {{ box = {{ lo = [0.4, 0.4], hi = [0.6, 0.6] }} }}\ndensity = 1.0\npressure = 2.0\nvelocity = [{}, {}]",
        u[0], u[1], u[0], u[1]
    );
    let text = gas_box([20, 20], 1.0, 1.5, &region, &faces);
    let flow = |patch: &str, band: Option<usize>, threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let set = [patch.to_string()];
            let mut sim = Simulation::from_text(&text, &set).unwrap_or_else(|e| panic!("{e}"));
            if let Some(b) = band {
                sim.set_band_cells(b);
            }
            run_with(&mut sim, |_| {}).unwrap_or_else(|e| panic!("{e}"));
            assert_audits(&mut sim, "pulse through open faces", 1e-14, 1e-12);
            (sim.cell_records(), sim.node_records())
        })
    };
    let one = flow("mesh.max_patch=128", None, 1);
    for (patch, band, threads) in [
        ("mesh.max_patch=7", None, 1),
        ("mesh.max_patch=7", Some(1), 3),
        ("mesh.max_patch=128", Some(1), 1),
    ] {
        let other = flow(patch, band, threads);
        let what = format!("{patch}, band {band:?}, {threads} threads");
        assert!(one.0 == other.0, "{what}: cells differ");
        assert!(one.1 == other.1, "{what}: nodes differ");
    }
}
