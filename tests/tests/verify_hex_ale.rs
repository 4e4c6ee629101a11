//! The 3D Eulerian remap (paper §3, eq. 12–15, three sweeps on hexahedra)
//! against the 2D solver and conservation audits: Sod in Eulerian mode
//! along each axis of a 3D level is the 2D Eulerian answer to round-off,
//! takes the same steps, has no transverse motion, keeps the mesh where it
//! started, and conserves mass and total energy to round-off through every
//! remap; spherical Sedov in an octant in Eulerian mode puts the shock at
//! the exact radius to first order over three meshes.
//!
//! The scene-level runs (convergence to the exact solution, blocks,
//! restart) are in `tests/tests/scene_3d.rs`.

use spall_solver::amr::hex_level::HexLevel;
use spall_solver::amr::remap::AleParams;
use spall_solver::kernels::hex::extent::Extent3;
use spall_solver::kernels::hex::lagrange::{Block, Face, Params};
use spall_solver::kernels::hex::remap::ALE_GHOSTS;
use spall_solver::material::eos::IdealGas;
use spall_solver::material::{EosModel, StrengthModel};
use spall_tests::{build, run_with};

const T_END: f64 = 0.25;
const WIDTH: f64 = 0.01;
const PRM: Params = Params::SCENE_DEFAULTS;
const EULERIAN: [&str; 2] = ["ale.enabled=true", "ale.mode=\"eulerian\""];

/// The 2D scene's remap settings (`scene/build.rs`): every cycle, the
/// kinetic energy returned, half an edge per pass, up to eight passes.
const ALE: AleParams = AleParams::eulerian(1, true);

/// Run `level` to `t_end` from a first step `dt0` with the 2D driver's
/// step control (growth 1.1, the last steps fitted to the end) and an
/// Eulerian remap after every step (the sweep order alternating as a
/// scene's). Returns the cycles and the largest relative mass and energy
/// errors after any remap.
fn run_eulerian(level: &mut HexLevel, t_end: f64, dt0: f64) -> (u64, f64, f64) {
    let mass0 = level.total_mass();
    let (k0, i0) = level.energies();
    let (mut worst_m, mut worst_e): (f64, f64) = (0.0, 0.0);
    let mut dt = dt0;
    let mut cycles = 0u64;
    while level.time() < t_end * (1.0 - 1e-12) {
        let t = level.time();
        let stable = level
            .step(dt, &PRM)
            .unwrap_or_else(|f| panic!("t = {t}: {f:?}"))
            .dt;
        level
            .remap(&ALE, cycles % 2 == 1)
            .unwrap_or_else(|f| panic!("t = {t}: remap {f:?}"));
        cycles += 1;
        let (k, i) = level.energies();
        worst_m = worst_m.max((level.total_mass() / mass0 - 1.0).abs());
        worst_e = worst_e.max(((k + i) - (k0 + i0)).abs() / (k0 + i0));
        let mut next = stable.min(1.1 * dt);
        let remaining = t_end - level.time();
        if next > remaining {
            next = remaining;
        } else if remaining < 1.3 * next {
            next = 0.5 * remaining;
        }
        dt = next;
    }
    (cycles, worst_m, worst_e)
}

/// Sod's tube of `n` cells along `axis` of a level one cell wide across
/// (each `WIDTH`), walls on every face, run to `T_END` with the 2D driver's
/// step control and an Eulerian remap after every step. Returns the level,
/// the cycles and the largest relative mass and energy errors after any
/// remap.
fn sod_3d(n: usize, axis: usize) -> (HexLevel, u64, f64, f64) {
    let mut cells = [1, 1, 1];
    cells[axis] = n;
    let mut hi = [WIDTH; 3];
    hi[axis] = 1.0;
    let ext = Extent3 {
        nx: cells[0],
        ny: cells[1],
        nz: cells[2],
        ng: ALE_GHOSTS,
    };
    let gas = EosModel::IdealGas(IdealGas { gamma: 1.4 });
    let mut level = HexLevel::single(ext, [Face::Wall; 6], |_, ext, faces| {
        Block::uniform_box(ext, [0.0; 3], hi, faces, gas, StrengthModel::Fluid, |x| {
            if x[axis] < 0.5 {
                (1.0, 1.0 / 0.4, [0.0; 3])
            } else {
                (0.125, 0.1 / (0.4 * 0.125), [0.0; 3])
            }
        })
    });
    level.prepare_ale();
    let dt0 = 0.1 * level.blocks[0].initial_dt(PRM.cfl);
    let (cycles, worst_m, worst_e) = run_eulerian(&mut level, T_END, dt0);
    (level, cycles, worst_m, worst_e)
}

#[test]
fn sod_in_eulerian_mode_along_each_axis_is_the_2d_answer() {
    let n = 100;
    let cells = format!("mesh.cells=[{n},1]");
    let mut sim = build("verify/sod.toml", &[EULERIAN[0], EULERIAN[1], &cells]);
    run_with(&mut sim, |_| {}).unwrap();
    let cells2 = sim.cell_records();
    for axis in 0..3 {
        let (level, cycles, worst_m, worst_e) = sod_3d(n, axis);
        assert_eq!(cycles, sim.cycle(), "axis {axis}: the same steps");
        let b = &level.blocks[0];
        let mut worst: f64 = 0.0;
        for c2 in &cells2 {
            let mut ijk = [0; 3];
            ijk[axis] = c2.i as isize;
            let c = b.ext.cell(ijk[0], ijk[1], ijk[2]);
            for (a, z) in [
                (b.cell.density[c], c2.rho),
                (b.cell.pressure[c], c2.p),
                (b.cell.energy[c], c2.e),
            ] {
                worst = worst.max((a - z).abs() / z.abs());
            }
        }
        println!(
            "axis {axis}: {cycles} cycles, largest relative difference from 2D {worst:.2e}, mass {worst_m:.1e}, energy {worst_e:.1e}"
        );
        // Measured 9.4e-14 (rounding: the swept hexahedra's volumes sum
        // other terms than the swept quadrilaterals'), mass and energy
        // within 3.9e-15 after every remap.
        assert!(worst < 2e-13, "axis {axis}: {worst:e}");
        assert!(worst_m < 1e-14, "axis {axis}: mass {worst_m:e}");
        assert!(worst_e < 1e-14, "axis {axis}: energy {worst_e:e}");
        // The mesh is the initial one and nothing moves across.
        for (i, j, k) in b.owned_nodes() {
            let m = b.ext.node(i, j, k);
            for (d, &l) in [i, j, k].iter().enumerate() {
                let want = if d == axis {
                    l as f64 / n as f64
                } else {
                    l as f64 * WIDTH
                };
                assert!((b.node.x[d][m] - want).abs() < 1e-15, "axis {axis}");
                if d != axis {
                    assert_eq!(b.node.u[d][m], 0.0, "axis {axis}");
                }
            }
        }
    }
}

/// Spherical Sedov in an octant of `n`³ cells over [0, 1.2]³ (walls, the
/// three at the origin symmetry planes) in Eulerian mode, to t = 1: the
/// level, the cycles and the largest mass and energy errors.
fn sedov_octant(n: usize) -> (HexLevel, u64, f64, f64) {
    let ext = Extent3 {
        nx: n,
        ny: n,
        nz: n,
        ng: ALE_GHOSTS,
    };
    let gas = EosModel::IdealGas(IdealGas { gamma: 1.4 });
    let h = 1.2 / n as f64;
    // E = α on the full sphere gives r = 1 at t = 1; an eighth of it in
    // the corner cell.
    let e_cell = 0.851072 / 8.0 / (h * h * h);
    let mut level = HexLevel::single(ext, [Face::Wall; 6], |_, ext, faces| {
        Block::uniform_box(
            ext,
            [0.0; 3],
            [1.2; 3],
            faces,
            gas,
            StrengthModel::Fluid,
            |x| {
                let hot = x.iter().all(|&c| c < h);
                (1.0, if hot { e_cell } else { 1e-12 }, [0.0; 3])
            },
        )
    });
    level.prepare_ale();
    // The hot cell's sound speed is huge: a first step of 1e-5, as the 2D
    // scene's dt_initial.
    let (cycles, m, e) = run_eulerian(&mut level, 1.0, 1e-5);
    (level, cycles, m, e)
}

#[test]
fn spherical_sedov_in_eulerian_mode_puts_the_shock_at_radius_one() {
    use spall_tests::exact::sedov::Sedov;
    let want = Sedov::new(3, 1.4, 1.0, 0.851072).shock_radius(1.0);
    let mut radii = Vec::new();
    for n in [12, 18, 24] {
        let (level, cycles, worst_m, worst_e) = sedov_octant(n);
        let b = &level.blocks[0];
        let h = 1.2 / n as f64;
        let samples = b.interior().map(|(i, j, k)| {
            let c = [i, j, k].map(|v| (v as f64 + 0.5) * h);
            let r = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            (r, b.cell.density[b.ext.cell(i, j, k)])
        });
        let (r, peak) = spall_tests::shock_from_profile(samples, h, 1.2, 1.0);
        println!(
            "3D Eulerian Sedov n = {n}: shock radius {r:.4} (exact {want:.4}), peak density {peak:.3}, {cycles} cycles, mass {worst_m:.1e}, energy {worst_e:.1e}"
        );
        // Measured: mass within 2.7e-14, energy 1.8e-13 (the blast cell's
        // energy is 10¹³ times the ambient one).
        assert!(worst_m < 5e-14, "n = {n}: mass {worst_m:e}");
        assert!(worst_e < 3e-13, "n = {n}: energy {worst_e:e}");
        // The mesh stays the initial one.
        for (i, j, k) in b.owned_nodes() {
            let m = b.ext.node(i, j, k);
            for (d, l) in [i, j, k].into_iter().enumerate() {
                assert!((b.node.x[d][m] - l as f64 * h).abs() < 1e-14);
            }
        }
        radii.push(r);
    }
    let h = [12.0, 18.0, 24.0].map(|n| 1.2 / n);
    let errs: Vec<f64> = radii.iter().map(|r| (r - want).abs()).collect();
    let order = spall_tests::observed_order(&h, &errs);
    println!("3D Eulerian Sedov observed order of the shock radius {order:.2}");
    // docs/verification.md: 1.0312 / 1.0175 / 1.0114 at n = 12 / 18 / 24
    // (the Lagrangian octant: 1.047 / 1.039 / 1.031), order 1.45; the peak
    // density (2.8 to 3.8 against the exact 6) is printed, not held.
    for (k, r) in [1.0312, 1.0175, 1.0114].into_iter().enumerate() {
        spall_tests::assert_within(&format!("3D Eulerian Sedov radius {k}"), radii[k], r, 1e-4);
    }
    spall_tests::assert_within("3D Eulerian Sedov order", order, 1.45, 0.01);
}

#[test]
fn the_sedov_3d_scene_runs_the_eulerian_octant() {
    // `verify/sedov_3d.toml` at 12³ is the octant above: the same steps
    // and the same bits (the scene deposits 0.106384 as written, the
    // octant 0.851072 / 8: the same double).
    let text = spall_tests::scene_text("verify/sedov_3d.toml");
    let mut sim = spall_solver::HexSimulation::from_text(&text, &["mesh.cells=[12,12,12]".into()])
        .expect("the scene");
    while !sim.finished() {
        sim.step().expect("a good step");
    }
    let (level, cycles, ..) = sedov_octant(12);
    assert_eq!(sim.cycle(), cycles);
    let ale = sim.ale().expect("a remapping run");
    assert_eq!(ale.remaps, cycles);
    let b = &level.blocks[0];
    let mut worst: f64 = 0.0;
    for c in sim.cell_records() {
        let [i, j, k] = c.ijk.map(|v| v as isize);
        let rho = b.cell.density[b.ext.cell(i, j, k)];
        worst = worst.max((c.rho - rho).abs() / rho);
    }
    println!("sedov_3d scene against the octant: densities within {worst:.1e}");
    assert_eq!(worst, 0.0);
    let audit = sim.energy_audit();
    assert!(audit.relative_error < 3e-13, "{audit:?}");
}
