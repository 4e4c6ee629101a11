//! The 3D Eulerian remap (paper §3, eq. 12–15, three sweeps on hexahedra)
//! against the 2D solver and conservation audits: Sod in Eulerian mode
//! along each axis of a 3D level is the 2D Eulerian answer to round-off,
//! takes the same steps, has no transverse motion, keeps the mesh where it
//! started, and conserves mass and total energy to round-off through every
//! remap.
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
    let mass0 = level.total_mass();
    let (k0, i0) = level.energies();
    let (mut worst_m, mut worst_e): (f64, f64) = (0.0, 0.0);
    let mut dt = 0.1 * level.blocks[0].initial_dt(PRM.cfl);
    let mut cycles = 0u64;
    while level.time() < T_END * (1.0 - 1e-12) {
        let stable = level.step(dt, &PRM).expect("a good step").dt;
        level.remap(&ALE, cycles % 2 == 1).expect("a good remap");
        cycles += 1;
        let (k, i) = level.energies();
        worst_m = worst_m.max((level.total_mass() / mass0 - 1.0).abs());
        worst_e = worst_e.max(((k + i) - (k0 + i0)).abs() / (k0 + i0));
        let mut next = stable.min(1.1 * dt);
        let remaining = T_END - level.time();
        if next > remaining {
            next = remaining;
        } else if remaining < 1.3 * next {
            next = 0.5 * remaining;
        }
        dt = next;
    }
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
