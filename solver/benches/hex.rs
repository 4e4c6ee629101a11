//! Time per cell-step of the 3D hexahedral Lagrange step on one block, for
//! the gas and the elastic–plastic cases (issue targets are ratios against
//! CloverLeaf3D measured side by side; this prints spall's side).
//!
//! `cargo bench -p spall-solver --bench hex [-- CELLS_PER_SIDE STEPS]`
//! (threads: `RAYON_NUM_THREADS`, default all cores).

use spall_solver::kernels::hex::extent::Extent3;
use spall_solver::kernels::hex::lagrange::{Block, Face, Params};
use spall_solver::kernels::quad::lagrange::viscosity::ViscosityCoefficients;
use spall_solver::material::strength::PowerLaw;
use spall_solver::material::{EosModel, IdealGas, Linear, StrengthModel};
use std::time::Instant;

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let n = args.first().copied().unwrap_or(63);
    let steps = args.get(1).copied().unwrap_or(10);
    let prm = Params {
        viscosity: ViscosityCoefficients {
            linear: 0.5,
            quadratic: 1.0,
        },
        kappa: 0.1,
        cfl: 0.5,
    };
    let ext = Extent3 {
        nx: n,
        ny: n,
        nz: n,
        ng: 2,
    };
    let cases: [(&str, EosModel, StrengthModel); 2] = [
        (
            "gas (ideal, blast in a box)",
            EosModel::IdealGas(IdealGas { gamma: 1.4 }),
            StrengthModel::Fluid,
        ),
        (
            "elastic-plastic (aluminium, power law)",
            EosModel::Linear(Linear {
                k: 0.752,
                rho0: 2.7,
            }),
            StrengthModel::PowerLaw(PowerLaw {
                g: 0.248,
                a: 0.0046,
                b: 0.008,
                c: 0.1,
            }),
        ),
    ];
    for (name, eos, strength) in cases {
        let solid = strength.has_stress();
        let mut b = Block::uniform_box(
            ext,
            [0.0; 3],
            [1.0; 3],
            [Face::Wall; 6],
            eos,
            strength,
            |x| {
                let hot = x.iter().all(|&c| c < 0.3);
                if solid {
                    let u = if hot { 0.02 } else { 0.0 };
                    (2.7, 0.0, [u, -u, 0.5 * u])
                } else {
                    (1.0, if hot { 2.5 } else { 0.25 }, [0.0; 3])
                }
            },
        );
        let mut dt = 0.1 * b.initial_dt(0.5);
        // One step to touch every array, then the timed ones.
        dt = b.step(dt, &prm).expect("step").dt.min(1.1 * dt);
        let t0 = Instant::now();
        for _ in 0..steps {
            dt = b.step(dt, &prm).expect("step").dt.min(1.1 * dt);
        }
        let secs = t0.elapsed().as_secs_f64();
        let cells = ext.interior_cells() as f64;
        println!(
            "hex block {n}^3 = {cells:.0} cells, {name}: {:.1} ns per cell-step over {steps} steps ({} threads)",
            secs * 1e9 / (cells * steps as f64),
            rayon::current_num_threads()
        );
    }
}
