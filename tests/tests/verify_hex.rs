//! The 3D hexahedral Lagrange step against the 2D solver and exact
//! solutions: Sod's tube and the elastic–plastic piston along each axis of
//! a 3D block give the 2D answer to round-off with no transverse motion and
//! close their energy audits; Sod converges to the exact Riemann solution.

use spall_solver::kernels::hex::extent::Extent3;
use spall_solver::kernels::hex::lagrange::{Block, Face, Params};
use spall_solver::kernels::quad::lagrange::viscosity::ViscosityCoefficients;
use spall_solver::material::MieGruneisen;
use spall_solver::material::eos::IdealGas;
use spall_solver::material::strength::PerfectPlastic;
use spall_solver::material::{EosModel, StrengthModel};
use spall_tests::exact::riemann::{Primitive, RiemannSolution};
use spall_tests::{build, run_with};

const T_END: f64 = 0.25;
const WIDTH: f64 = 0.01;

/// The defaults of a 2D scene: viscosity 0.5 / 1.0, κ = 0.1, CFL 0.5.
const PRM: Params = Params {
    viscosity: ViscosityCoefficients {
        linear: 0.5,
        quadratic: 1.0,
    },
    kappa: 0.1,
    cfl: 0.5,
};

/// Run `b` to `t_end` with the 2D driver's step control (a first step of a
/// tenth of the stable one, growth 1.1, the last steps fitted to the end);
/// returns the cycles taken.
fn run_block(b: &mut Block, t_end: f64) -> u64 {
    let mut dt = 0.1 * b.initial_dt(PRM.cfl);
    let (mut t, mut cycles) = (0.0, 0);
    while t < t_end * (1.0 - 1e-12) {
        let stable = b.step(dt, &PRM).unwrap_or_else(|f| panic!("{f:?}")).dt;
        t += dt;
        cycles += 1;
        let mut next = stable.min(1.1 * dt);
        let remaining = t_end - t;
        if next > remaining {
            next = remaining;
        } else if remaining < 1.3 * next {
            next = 0.5 * remaining;
        }
        dt = next;
    }
    cycles
}

/// A block of `n` cells along `axis`, one cell of `width` across, from 0 to
/// `length`.
fn strip(n: usize, axis: usize, length: f64, width: f64) -> (Extent3, [f64; 3]) {
    let mut cells = [1, 1, 1];
    cells[axis] = n;
    let mut hi = [width; 3];
    hi[axis] = length;
    let ext = Extent3 {
        nx: cells[0],
        ny: cells[1],
        nz: cells[2],
        ng: 2,
    };
    (ext, hi)
}

/// Every owned node's velocity across the strip is exactly zero and its
/// position is on one of the strip's sides.
fn assert_no_transverse_motion(b: &Block, axis: usize, width: f64) {
    for m in 0..b.ext.node_len() {
        let (i, j, k) = b.ext.node_ijk(m);
        let owned = [(i, b.ext.nx), (j, b.ext.ny), (k, b.ext.nz)]
            .iter()
            .all(|&(x, n)| (0..=n as isize).contains(&x));
        if !owned {
            continue;
        }
        for d in (0..3).filter(|&d| d != axis) {
            assert_eq!(b.node.u[d][m], 0.0, "axis {axis}, node {:?}", (i, j, k));
            let x = b.node.x[d][m];
            assert!(x == 0.0 || x == width, "axis {axis}: {x}");
        }
    }
}

/// Sod's tube of `n` cells along axis `axis` of a block one cell wide in the
/// other two (each `WIDTH`), walls on every face, run to `T_END` with the 2D
/// driver's step control (a first step of a tenth of the stable one, growth
/// 1.1, the last steps fitted to the end). Returns the block and the cycles.
fn sod_3d(n: usize, axis: usize) -> (Block, u64) {
    let (ext, hi) = strip(n, axis, 1.0, WIDTH);
    let gas = EosModel::IdealGas(IdealGas { gamma: 1.4 });
    let faces = [Face::Wall; 6];
    let mut b = Block::uniform_box(ext, [0.0; 3], hi, faces, gas, StrengthModel::Fluid, |x| {
        // ρ e = P / (γ − 1).
        if x[axis] < 0.5 {
            (1.0, 1.0 / (0.4 * 1.0), [0.0; 3])
        } else {
            (0.125, 0.1 / (0.4 * 0.125), [0.0; 3])
        }
    });
    let cycles = run_block(&mut b, T_END);
    (b, cycles)
}

/// Cell `i` along `axis` of a block one cell wide elsewhere.
fn along(b: &Block, axis: usize, i: isize) -> usize {
    let mut ijk = [0; 3];
    ijk[axis] = i;
    b.ext.cell(ijk[0], ijk[1], ijk[2])
}

#[test]
fn sod_along_each_axis_is_the_2d_answer_with_no_transverse_motion() {
    let n = 100;
    let mut sim = build("verify/sod.toml", &[&format!("mesh.cells=[{n},1]")]);
    run_with(&mut sim, |_| {}).unwrap();
    let cells2 = sim.cell_records();
    for axis in 0..3 {
        let (b, cycles) = sod_3d(n, axis);
        assert_eq!(cycles, sim.cycle(), "axis {axis}: the same steps");
        let mut worst: f64 = 0.0;
        for c2 in &cells2 {
            let c = along(&b, axis, c2.i as isize);
            for (a, z) in [
                (b.cell.density[c], c2.rho),
                (b.cell.pressure[c], c2.p),
                (b.cell.energy[c], c2.e),
            ] {
                worst = worst.max((a - z).abs() / z.abs());
            }
        }
        println!("axis {axis}: {cycles} cycles, largest relative difference from 2D {worst:.2e}");
        assert!(worst < 3e-13, "axis {axis}: {worst:e}");
        assert_no_transverse_motion(&b, axis, WIDTH);
        let (k1, i1) = b.energies();
        // Initial internal energy: (1/0.4)·0.5 + (0.1/0.4)·0.5, times the
        // cross-section.
        let e0 = (2.5 * 0.5 + 0.25 * 0.5) * WIDTH * WIDTH;
        let rel = ((k1 + i1) - e0).abs() / e0;
        assert!(rel < 1e-13, "axis {axis}: energy error {rel:e}");
    }
}

#[test]
fn sod_in_3d_converges_to_the_exact_solution() {
    let ex = RiemannSolution::solve(
        Primitive::new(1.0, 0.0, 1.0),
        Primitive::new(0.125, 0.0, 0.1),
        1.4,
    );
    let mut errs = Vec::new();
    for n in [100, 200, 400] {
        let (b, _) = sod_3d(n, 2);
        let mut err = 0.0;
        for i in 0..n as isize {
            let c = along(&b, 2, i);
            let nodes = b.ext.cell_nodes(0, 0, i);
            let z = nodes.iter().map(|&m| b.node.x[2][m]).sum::<f64>() / 8.0;
            let width = b.cell.volume[c] / (WIDTH * WIDTH);
            err += (b.cell.density[c] - ex.sample((z - 0.5) / T_END).rho).abs() * width;
        }
        println!("3D Sod along z, N = {n}: L1(rho) = {err:.4e}");
        errs.push(err);
    }
    // The 2D figures (tests/tests/verify_sod.rs): falling, order 0.55–1.3,
    // below 6e-3 at N = 400.
    assert!(errs[0] > errs[1] && errs[1] > errs[2], "{errs:?}");
    let order = (errs[0] / errs[2]).log2() / 2.0;
    assert!((0.55..1.3).contains(&order), "order {order}");
    assert!(errs[2] < 6e-3, "{errs:?}");
}

#[test]
fn the_elastic_plastic_piston_along_each_axis_is_the_2d_answer() {
    // inputs/verify/piston.toml: copper (Mie–Grüneisen, perfectly plastic)
    // driven at 20 m/s from x−, walls across.
    let n = 300;
    let mut sim = build("verify/piston.toml", &[&format!("mesh.cells=[{n},1]")]);
    run_with(&mut sim, |_| {}).unwrap();
    let cells2 = sim.cell_records();
    let eps_max = cells2.iter().map(|c| c.eps_p).fold(0.0, f64::max);
    assert!(
        eps_max > 1e-4,
        "the piston drives a plastic wave: {eps_max}"
    );
    let eos = EosModel::MieGruneisen(MieGruneisen {
        rho0: 8.93,
        c0: 0.394,
        s: 1.489,
        gamma0: 2.02,
    });
    let strength = StrengthModel::PerfectPlastic(PerfectPlastic {
        g: 0.45,
        y0: 0.0009,
    });
    for axis in 0..3 {
        let (ext, hi) = strip(n, axis, 100.0, 0.1);
        let mut faces = [Face::Wall; 6];
        faces[2 * axis] = Face::Piston(0.002);
        faces[2 * axis + 1] = Face::Free;
        let mut b = Block::uniform_box(ext, [0.0; 3], hi, faces, eos, strength, |_| {
            (8.93, 0.0, [0.0; 3])
        });
        let e0 = b.energies();
        let cycles = run_block(&mut b, 150.0);
        assert_eq!(cycles, sim.cycle(), "axis {axis}: the same steps");
        let stress = b.stress.as_ref().unwrap();
        let mut w = [0.0f64; 3];
        for c2 in &cells2 {
            let c = along(&b, axis, c2.i as isize);
            w[0] = w[0].max((b.cell.density[c] - c2.rho).abs() / c2.rho);
            // Pressure and εp start from zero: against their range.
            w[1] = w[1].max((b.cell.pressure[c] - c2.p).abs() / 1e-2);
            w[2] = w[2].max((stress.eps_p[c] - c2.eps_p).abs() / eps_max);
        }
        let worst = w[0].max(w[1]).max(w[2]);
        println!(
            "piston, axis {axis}: {cycles} cycles, largest difference from 2D: density {:.1e}, pressure {:.1e}, eps_p {:.1e}",
            w[0], w[1], w[2]
        );
        // Measured: density within 5.1e-13, pressure and εp within 3e-10 of
        // their range. The 2D deviatoric rate takes its trace from the
        // volume change, the 3D one from the gradient (equal in 1D up to
        // round-off); the radial return presumably amplifies that round-off
        // near the yield surface, by σ_tr / (σ_tr − Y).
        assert!(w[0] < 1e-12 && worst < 1e-9, "axis {axis}: {w:?}");
        assert_no_transverse_motion(&b, axis, 0.1);
        // The energy gained is the piston's work.
        let (k1, i1) = b.energies();
        let rel = (k1 + i1 - e0.0 - e0.1 - b.boundary_work).abs() / b.boundary_work;
        assert!(rel < 1e-12, "axis {axis}: energy audit {rel:e}");
    }
}
