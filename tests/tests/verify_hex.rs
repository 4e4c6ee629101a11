//! The 3D hexahedral Lagrange step against the 2D solver, exact solutions
//! and the paper's plate: Sod's tube and the elastic–plastic piston along
//! each axis of a 3D block give the 2D answer to round-off with no
//! transverse motion and close their energy audits; Sod converges to the
//! exact Riemann solution; spherical Noh and Sedov in an octant converge
//! over three meshes; the clamped 1 × 5.25 × 2 plate's period falls towards
//! the 3D continuum value over three meshes; the bundled 3D Noh scene runs
//! that octant.

use spall_solver::HexSimulation;
use spall_solver::kernels::hex::extent::Extent3;
use spall_solver::kernels::hex::lagrange::{Block, Face, Params};
use spall_solver::material::MieGruneisen;
use spall_solver::material::eos::IdealGas;
use spall_solver::material::strength::PerfectPlastic;
use spall_solver::material::{EosModel, StrengthModel};
use spall_tests::exact::riemann::{Primitive, RiemannSolution};
use spall_tests::{
    assert_figure, assert_within, build, mean_period, observed_order, run_with, scene_text,
    shock_from_profile,
};

const T_END: f64 = 0.25;
const WIDTH: f64 = 0.01;

/// The defaults of a 2D scene, which the 2D runs compared against use.
const PRM: Params = Params::SCENE_DEFAULTS;

/// Run `b` to `t_end` from a first step `dt0` with the 2D driver's step
/// control (growth 1.1, the last steps fitted to the end), calling
/// `observe` after every step; returns the cycles taken.
fn run_block_from(b: &mut Block, t_end: f64, dt0: f64, mut observe: impl FnMut(&Block)) -> u64 {
    let (mut dt, mut cycles) = (dt0, 0);
    while b.t < t_end * (1.0 - 1e-12) {
        let t = b.t;
        let stable = b
            .step(dt, &PRM)
            .unwrap_or_else(|f| panic!("t = {t}: {f:?}"))
            .dt;
        cycles += 1;
        observe(b);
        let mut next = stable.min(1.1 * dt);
        let remaining = t_end - b.t;
        if next > remaining {
            next = remaining;
        } else if remaining < 1.3 * next {
            next = 0.5 * remaining;
        }
        dt = next;
    }
    cycles
}

/// [`run_block_from`] with the 2D driver's first step, a tenth of the
/// stable one.
fn run_block(b: &mut Block, t_end: f64) -> u64 {
    let dt0 = 0.1 * b.initial_dt(PRM.cfl);
    run_block_from(b, t_end, dt0, |_| {})
}

/// The copper of `verify/piston.toml`: Mie–Grüneisen, perfectly plastic.
fn copper() -> (EosModel, StrengthModel) {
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
    (eos, strength)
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
        // Measured 2.5e-11: rounding differences (the 3D volume and corner
        // vectors sum other terms than the quadrilateral's) grow through
        // the shock and the limiter's switches over 147 steps; other
        // orderings of the same exact sums measured 1e-13 to 4e-12.
        assert!(worst < 5e-11, "axis {axis}: {worst:e}");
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
    // The 2D figures (tests/tests/verify_sod.rs): 5.51e-3, 2.72e-3,
    // 1.35e-3, order 1.01.
    for (k, want) in [5.51e-3, 2.72e-3, 1.35e-3].into_iter().enumerate() {
        assert_figure(&format!("3D L1(rho) {k}"), errs[k], want, 5e-3);
    }
    let order = (errs[0] / errs[2]).log2() / 2.0;
    assert_within("3D Sod order", order, 1.01, 0.01);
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
    let (eos, strength) = copper();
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
        assert!(w[0] < 5e-13 && worst < 3e-10, "axis {axis}: {w:?}");
        assert_no_transverse_motion(&b, axis, 0.1);
        // The energy gained is the piston's work.
        let (k1, i1) = b.energies();
        let rel = (k1 + i1 - e0.0 - e0.1 - b.boundary_work).abs() / b.boundary_work;
        assert!(rel < 1e-12, "axis {axis}: energy audit {rel:e}");
    }
}

/// Cell centre (corner mean) and its distance from the origin.
fn centre(b: &Block, i: isize, j: isize, k: isize) -> [f64; 3] {
    let nodes = b.ext.cell_nodes(i, j, k);
    std::array::from_fn(|d| nodes.iter().map(|&m| b.node.x[d][m]).sum::<f64>() / 8.0)
}

/// Spherical Sedov in an octant of `n`³ cells over [0, 1.2]³ with walls
/// (symmetry planes at the origin), to t = 1: returns the block, the
/// wall-clock seconds and the cycles.
fn sedov_octant(n: usize) -> (Block, f64, u64) {
    let ext = Extent3 {
        nx: n,
        ny: n,
        nz: n,
        ng: 2,
    };
    let gas = EosModel::IdealGas(IdealGas { gamma: 1.4 });
    let h = 1.2 / n as f64;
    // E = α on the full sphere gives r = 1 at t = 1; an eighth of it in
    // the corner cell.
    let e_cell = 0.851072 / 8.0 / (h * h * h);
    let mut b = Block::uniform_box(
        ext,
        [0.0; 3],
        [1.2; 3],
        [Face::Wall; 6],
        gas,
        StrengthModel::Fluid,
        |x| {
            let hot = x.iter().all(|&c| c < h);
            (1.0, if hot { e_cell } else { 1e-12 }, [0.0; 3])
        },
    );
    let (k0, i0) = b.energies();
    let started = std::time::Instant::now();
    // The hot cell's sound speed is huge: a first step of 1e-5, as the 2D
    // scene's dt_initial.
    let cycles = run_block_from(&mut b, 1.0, 1e-5, |_| {});
    let secs = started.elapsed().as_secs_f64();
    let (k1, i1) = b.energies();
    let rel = ((k1 + i1) - (k0 + i0)).abs() / (k0 + i0);
    assert!(rel < 1e-12, "n = {n}: energy error {rel:e}");
    (b, secs, cycles)
}

/// Shock radius from a block's radial density profile
/// ([`spall_tests::shock_from_profile`], shells `h` thick, ambient 1), the
/// largest cell density and its cell.
fn radial_shock(b: &Block, h: f64, r_max: f64) -> (f64, f64, [isize; 3]) {
    let mut at = ([0; 3], 0.0);
    let samples: Vec<(f64, f64)> = b
        .interior()
        .map(|(i, j, k)| {
            let rho = b.cell.density[b.ext.cell(i, j, k)];
            if rho > at.1 {
                at = ([i, j, k], rho);
            }
            let x = centre(b, i, j, k);
            ((x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt(), rho)
        })
        .collect();
    let (r, peak) = shock_from_profile(samples, h, r_max, 1.0);
    (r, peak, at.0)
}

#[test]
fn spherical_sedov_in_an_octant_converges_to_radius_one_at_t_one() {
    use spall_tests::exact::sedov::Sedov;
    let want = Sedov::new(3, 1.4, 1.0, 0.851072).shock_radius(1.0);
    let ns = [12, 18, 24];
    let mut errs = Vec::new();
    for n in ns {
        let (b, secs, cycles) = sedov_octant(n);
        let (r, peak, at) = radial_shock(&b, 1.2 / n as f64, 1.2);
        let cell_steps = (n * n * n) as f64 * cycles as f64;
        println!(
            "3D Sedov n = {n}: shock radius {r:.4} (exact {want:.4}), peak density {peak:.3} at {at:?}, {cycles} cycles, {secs:.2} s, {:.0} ns per cell-step",
            secs * 1e9 / cell_steps
        );
        errs.push((r - want).abs());
    }
    let h = ns.map(|n| 1.2 / n as f64);
    let order = observed_order(&h, &errs);
    println!("3D Sedov observed order of the shock radius {order:.2}");
    // docs/verification.md: 1.047 / 1.039 / 1.031 at n = 12 / 18 / 24,
    // order 0.60. The peak density overshoots the exact 6 (7.8 to 9.6; the
    // 2D quarter-plane Lagrangian run peaks at 6.9): printed, not held.
    for (k, r) in [1.0466, 1.0388, 1.0305].into_iter().enumerate() {
        assert_within(&format!("3D Sedov radius {k}"), want + errs[k], r, 1e-4);
    }
    assert_within("3D Sedov order", order, 0.60, 0.01);
}

/// Spherical Noh in an octant of `n`³ cells over [0, 1]³: symmetry walls
/// through the origin, free outer faces, cold gas (γ = 5/3) converging at
/// unit speed, to t = 0.6.
fn noh_octant(n: usize) -> Block {
    let ext = Extent3 {
        nx: n,
        ny: n,
        nz: n,
        ng: 2,
    };
    let gas = EosModel::IdealGas(IdealGas { gamma: 5.0 / 3.0 });
    let mut faces = [Face::Free; 6];
    for d in 0..3 {
        faces[2 * d] = Face::Wall;
    }
    let mut b = Block::uniform_box(
        ext,
        [0.0; 3],
        [1.0; 3],
        faces,
        gas,
        StrengthModel::Fluid,
        |_| (1.0, 1e-12, [0.0; 3]),
    );
    b.set_node_velocities(|x| {
        let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        if r > 0.0 { x.map(|c| -c / r) } else { [0.0; 3] }
    });
    let (k0, i0) = b.energies();
    let dt0 = 0.1 * b.initial_dt(PRM.cfl).min(0.5 / n as f64);
    run_block_from(&mut b, 0.6, dt0, |_| {});
    // Free faces on a cold gas do no work: the audit closes.
    let (k1, i1) = b.energies();
    let rel = ((k1 + i1) - (k0 + i0)).abs() / (k0 + i0);
    assert!(rel < 1e-12, "n = {n}: energy error {rel:e}");
    b
}

#[test]
fn spherical_noh_in_an_octant_converges_to_the_plateau_and_the_shock() {
    let mut err_r = Vec::new();
    let mut err_rho = Vec::new();
    for n in [10, 20, 30] {
        let b = noh_octant(n);
        let (r, peak, at) = radial_shock(&b, 1.0 / n as f64 / 4.0, 0.5);
        // The plateau: cells with centres at 0.05 < r < 0.15.
        let mut rho = Vec::new();
        for (i, j, k) in b.interior() {
            let x = centre(&b, i, j, k);
            let rr = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            if rr > 0.05 && rr < 0.15 {
                rho.push(b.cell.density[b.ext.cell(i, j, k)]);
            }
        }
        let mean = rho.iter().sum::<f64>() / rho.len() as f64;
        println!(
            "3D Noh n = {n}: shock radius {r:.4} (exact 0.2), plateau density {mean:.2} over {} cells (exact 64), peak {peak:.2} at {at:?}",
            rho.len()
        );
        err_r.push((r - 0.2).abs());
        err_rho.push((mean - 64.0).abs());
    }
    let h = [1.0 / 10.0, 1.0 / 20.0, 1.0 / 30.0];
    let (o_r, o_rho) = (observed_order(&h, &err_r), observed_order(&h, &err_rho));
    println!("3D Noh observed orders: shock radius {o_r:.2}, plateau density {o_rho:.2}");
    // docs/verification.md: shock radius 0.2606 / 0.2289 / 0.2197 and
    // plateau 37.0 / 46.9 / 52.1 at n = 10 / 20 / 30; observed orders 1.03
    // (radius) and 0.73 (plateau; n = 10 is not yet asymptotic).
    for (k, (r, rho)) in [(0.2606, 37.01), (0.2289, 46.91), (0.2197, 52.07)]
        .into_iter()
        .enumerate()
    {
        assert_within(&format!("3D Noh radius {k}"), 0.2 + err_r[k], r, 1e-4);
        assert_within(&format!("3D Noh plateau {k}"), 64.0 - err_rho[k], rho, 0.01);
    }
    assert_within("3D Noh radius order", o_r, 1.03, 0.01);
    assert_within("3D Noh plateau order", o_rho, 0.73, 0.01);
}

/// The paper's clamped plate in 3D (docs/references.md §1.1: the 1 × 5.25 × 2
/// box, ≈ 60.8 µs): steel (linear EOS, elastic), both y-ends fixed, the
/// line of nodes x = 0, y = 2.625 across the width driven at 1e-3 in x for
/// 50 µs; the period of that line's mean x after the drive, over
/// `nx × ny × nz` cells to 420 µs.
fn plate_period_3d(nx: usize, ny: usize, nz: usize) -> (f64, usize) {
    use spall_solver::kernels::hex::lagrange::NodeLoad;
    use spall_solver::material::Linear;
    use spall_solver::material::strength::Elastic;
    let ext = Extent3 { nx, ny, nz, ng: 2 };
    let eos = EosModel::Linear(Linear {
        k: 1.88,
        rho0: 7.72,
    });
    let strength = StrengthModel::Elastic(Elastic { g: 0.814 });
    let mut faces = [Face::Free; 6];
    faces[2] = Face::Fixed;
    faces[3] = Face::Fixed;
    let mut b = Block::uniform_box(
        ext,
        [0.0; 3],
        [1.0, 5.25, 2.0],
        faces,
        eos,
        strength,
        |_| (7.72, 0.0, [0.0; 3]),
    );
    assert_eq!(ny % 2, 0);
    let jm = (ny / 2) as isize;
    b.loads = (0..=nz as isize)
        .map(|k| NodeLoad {
            node: [0, jm, k],
            velocity: [1e-3, 0.0, 0.0],
            until: 50.0,
            counts_work: true,
        })
        .collect();
    let line: Vec<usize> = (0..=nz as isize).map(|k| b.ext.node(0, jm, k)).collect();
    let mean_x = |b: &Block| line.iter().map(|&m| b.node.x[0][m]).sum::<f64>() / line.len() as f64;
    let (mut t, mut x) = (vec![0.0], vec![mean_x(&b)]);
    let e0 = b.energies();
    let dt0 = 0.1 * b.initial_dt(PRM.cfl);
    run_block_from(&mut b, 420.0, dt0, |b| {
        t.push(b.t);
        x.push(mean_x(b));
    });
    let (k1, i1) = b.energies();
    let rel = (k1 + i1 - e0.0 - e0.1 - b.boundary_work).abs() / b.boundary_work.abs();
    assert!(rel < 1e-9, "{nx}x{ny}x{nz}: energy audit {rel:e}");
    mean_period(&t, &x, 60.0)
}

#[test]
fn the_3d_plate_period_falls_towards_the_continuum_value() {
    let meshes = [(2, 8, 4), (4, 16, 8), (8, 32, 16)];
    let mut periods = Vec::new();
    for (nx, ny, nz) in meshes {
        let started = std::time::Instant::now();
        let (p, n) = plate_period_3d(nx, ny, nz);
        println!(
            "3D plate {nx}x{ny}x{nz}: period {p:.3} us over {n} periods ({:.1} s)",
            started.elapsed().as_secs_f64()
        );
        // The coarsest plate (two cells through the thickness) loses its
        // oscillation to the hourglass filter within three periods.
        assert!(
            n >= if nx == 2 { 2 } else { 4 },
            "{nx}x{ny}x{nz}: only {n} periods"
        );
        periods.push(p);
    }
    // docs/verification.md: 61.64, 61.35, 61.08 µs, falling towards the 3D
    // continuum value of the box, about 60.8 µs (docs/references.md §1.1:
    // the plane-strain plate's is 59.6, the thin beam's 51).
    for (k, want) in [61.64, 61.35, 61.08].into_iter().enumerate() {
        assert_within(&format!("3D plate period {k}"), periods[k], want, 0.01);
    }
}

#[test]
fn a_ramped_piston_released_by_its_table_is_the_2d_answer() {
    use spall_solver::Simulation;
    use spall_solver::bc::{After, VelocityTable};
    // inputs/verify/piston.toml with the drive ramped up over 20 µs, held
    // to 60 µs, then released (`after = "free"`), to 100 µs.
    let text = spall_tests::scene_text("verify/piston.toml")
        .replace(
            "table = [[0.0, 0.002]]\nafter = \"hold\"",
            "table = [[0.0, 0.0], [20.0, 0.003], [60.0, 0.003]]\nafter = \"free\"",
        )
        .replace("t_end = 150.0", "t_end = 100.0");
    assert!(text.contains("after = \"free\""));
    let n = 200;
    let mut sim = Simulation::from_text(&text, &[format!("mesh.cells=[{n},1]")]).unwrap();
    run_with(&mut sim, |_| {}).unwrap();
    let cells2 = sim.cell_records();
    let (eos, strength) = copper();
    for axis in 0..3 {
        let (ext, hi) = strip(n, axis, 100.0, 0.1);
        let mut faces = [Face::Wall; 6];
        faces[2 * axis] = Face::Table(0);
        faces[2 * axis + 1] = Face::Free;
        let table = VelocityTable {
            points: vec![(0.0, 0.0), (20.0, 0.003), (60.0, 0.003)],
            after: After::Free,
        };
        let mut b = Block::uniform_box(ext, [0.0; 3], hi, faces, eos, strength, |_| {
            (8.93, 0.0, [0.0; 3])
        })
        .with_tables(vec![table]);
        let e0 = b.energies();
        let cycles = run_block(&mut b, 100.0);
        assert_eq!(cycles, sim.cycle(), "axis {axis}: the same steps");
        let mut w = [0.0f64; 2];
        for c2 in &cells2 {
            let c = along(&b, axis, c2.i as isize);
            w[0] = w[0].max((b.cell.density[c] - c2.rho).abs() / c2.rho);
            w[1] = w[1].max((b.cell.pressure[c] - c2.p).abs() / 1e-2);
        }
        // The face node moves with the table, then on its own: it ends
        // where the 2D run's does.
        let face_x = b.node.x[axis][b.ext.node(0, 0, 0)];
        let node2 = sim
            .node_records()
            .into_iter()
            .find(|r| r.i == 0 && r.j == 0)
            .expect("the piston node");
        println!(
            "ramped piston, axis {axis}: {cycles} cycles, density {:.1e}, pressure {:.1e}; face at {face_x:.6} (2D {:.6})",
            w[0], w[1], node2.x
        );
        // docs/verification.md: density within 1.3e-13, pressure within
        // 1.8e-11 of its range.
        assert!(w[0] < 2e-13 && w[1] < 2e-11, "axis {axis}: {w:?}");
        assert!((face_x - node2.x).abs() < 1e-12, "axis {axis}");
        assert!(face_x > 0.1, "the piston pushed: {face_x}");
        let (k1, i1) = b.energies();
        let rel = (k1 + i1 - e0.0 - e0.1 - b.boundary_work).abs() / b.boundary_work;
        assert!(rel < 1e-12, "axis {axis}: energy audit {rel:e}");
    }
}

/// The bundled scene `verify/noh_3d.toml` builds and runs the octant of
/// [`noh_octant`] at 20 cells per side: the scene's regions, walls, radial
/// velocity and first step are that block's, so its densities agree cell
/// by cell to round-off (the node velocities are mass-weighted averages
/// of the same radial field, equal up to the last bits).
#[test]
fn the_noh_3d_scene_runs_the_20_cell_octant() {
    let mut sim = HexSimulation::from_text(&scene_text("verify/noh_3d.toml"), &[])
        .unwrap_or_else(|e| panic!("noh_3d: {e}"));
    while !sim.finished() {
        sim.step().unwrap_or_else(|e| panic!("noh_3d: {e}"));
    }
    let b = noh_octant(20);
    let s = &sim.level().blocks[0];
    assert_eq!(s.ext, b.ext);
    assert!((s.t - b.t).abs() < 1e-14, "{} vs {}", s.t, b.t);
    let mut worst = 0.0f64;
    for (i, j, k) in b.interior() {
        let c = b.ext.cell(i, j, k);
        worst = worst.max((s.cell.density[c] - b.cell.density[c]).abs() / b.cell.density[c]);
    }
    println!(
        "noh_3d scene vs the hand-built octant: largest relative density difference {worst:.2e}"
    );
    // docs/verification.md: 7.3e-12.
    assert!(worst < 8e-12, "{worst:e}");
    let audit = sim.energy_audit();
    assert!(audit.relative_error < 1e-12, "{audit:?}");
}

/// The paper's 3D impact (`paper/impact_3d.toml`, a quarter of the
/// 0.764 × 2.347 × 0.764 box by symmetry) to 30 µs on one level: the
/// largest plastic strain rises with the mesh towards the paper's
/// single-mesh figure, max εp = 1.186 on 36 × 180 × 36 (docs/references.md
/// §1.2, Table 1), and the bar's final length falls; energy is conserved to
/// round-off. (The paper's own resolution, 18 × 180 × 18 for the quarter,
/// gives 1.1797, 0.5% below it: docs/verification.md.)
#[test]
fn the_3d_impact_approaches_the_papers_largest_plastic_strain() {
    let mut eps = Vec::new();
    let mut length = Vec::new();
    for cells in ["[4,40,4]", "[8,80,8]"] {
        let mut sim = HexSimulation::from_text(
            &scene_text("paper/impact_3d.toml"),
            &[format!("mesh.cells={cells}")],
        )
        .unwrap_or_else(|e| panic!("impact_3d: {e}"));
        while !sim.finished() {
            sim.step()
                .unwrap_or_else(|e| panic!("impact_3d {cells}: {e}"));
        }
        let audit = sim.audit_energy();
        assert!(audit.relative_error < 2e-13, "{cells}: {audit:?}");
        // The tip probe: the node on the axis at the bar's far end.
        let tip_y = sim.probe_values()[1];
        let e = sim.maxima().eps_p;
        println!("3D impact {cells}: max eps_p {e:.4} (paper 1.186), final length {tip_y:.4}");
        eps.push(e);
        length.push(tip_y);
    }
    // docs/verification.md: max εp 1.1021 / 1.1733 (rising towards the
    // paper's 1.186 at 36 x 180 x 36), length 1.9633 / 1.9566.
    assert_within("3D impact max eps_p, 4x40x4", eps[0], 1.1021, 1e-4);
    assert_within("3D impact max eps_p, 8x80x8", eps[1], 1.1733, 1e-4);
    assert_within("3D impact length, 4x40x4", length[0], 1.9633, 1e-4);
    assert_within("3D impact length, 8x80x8", length[1], 1.9566, 1e-4);
}

/// `paper/vibrating_plate_3d.toml` with `sets`: the period of the drive
/// probe's x after the drive (from 60 µs), the periods counted, the
/// relative energy drift from 60 µs to the end (no work is done then),
/// and the cell updates.
fn plate_scene_3d(sets: &[&str]) -> (f64, usize, f64, u64) {
    let text = spall_tests::scene_text("paper/vibrating_plate_3d.toml");
    let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let mut sim = HexSimulation::from_text(&text, &o).unwrap_or_else(|e| panic!("{e}"));
    let col = sim
        .probe_columns()
        .iter()
        .position(|c| c == "drive.x")
        .expect("drive probe");
    let (mut t, mut x) = (vec![sim.time()], vec![sim.probe_values()[col]]);
    let mut after_drive = None;
    while !sim.finished() {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        t.push(sim.time());
        x.push(sim.probe_values()[col]);
        if after_drive.is_none() && sim.time() >= 60.0 {
            after_drive = Some(sim.energies().total());
        }
    }
    let e60 = after_drive.expect("the drive ended");
    let drift = (sim.energies().total() - e60) / e60;
    let (p, n) = mean_period(&t, &x, 60.0);
    (p, n, drift, sim.zone_cycles())
}

#[test]
fn the_3d_plate_with_a_static_patch_vibrates_at_the_box_period() {
    let (p_amr, n, drift, updates) = plate_scene_3d(&[]);
    let (p_base, _, drift_base, _) = plate_scene_3d(&["amr.max_levels=1", "amr.static=[]"]);
    println!(
        "3D plate: static patch {p_amr:.3} us over {n} periods (drift {drift:.2e}, {updates} \
         cell updates), base 4x16x7 alone {p_base:.3} us (drift {drift_base:.2e})"
    );
    assert!(n >= 4, "only {n} periods");
    // docs/verification.md: 61.259 µs with the patch (24.7 M cell
    // updates), 61.437 on the base alone, 61.041 on the uniform 12×48×21
    // mesh of the patch's resolution (63.4 M updates; not run here, two
    // minutes): the patch closes 45% of the gap for 39% of the cost (2D:
    // 48%). After the drive the energy drifts −1.99e-3 (the base alone:
    // round-off).
    assert_within("3D plate period, static patch", p_amr, 61.259, 0.01);
    assert_within("3D plate period, base alone", p_base, 61.437, 0.01);
    assert_figure("3D plate drift after the drive", drift, -1.99e-3, 1e-2);
    assert!(drift_base.abs() < 1e-14, "base drift {drift_base:e}");
    assert_eq!(updates, 24_668_280, "cell updates");
}
