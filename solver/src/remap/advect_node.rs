//! Conservative remap of nodal velocities on the dual mesh (DESIGN §3.3).
//!
//! The staggered nodal mass is a quarter of each surrounding cell's mass, so
//! the node's mass changes by a quarter of its cells' changes. Writing those
//! as differences of dual fluxes gives, for the dual face between nodes i and
//! i+1 on node row j, the average of the four nearest cell-edge mass fluxes:
//! G_{i+½,j} = ¼ Σ_{r = j−1, j} (F_{i,r} + F_{i+1,r}) (and the same in j).
//! Then m_new = m_old + Σ G is exactly the quarter sum of the remapped cell
//! masses, and the momentum m u changes by G u_face, with u_face upwind of
//! the flux and corrected by van Leer-limited slopes in node index space: a
//! uniform velocity stays uniform, total momentum changes only by what
//! crosses the block's boundary, and the kinetic energy the remap loses is
//! what [`kinetic_energy`] before minus after says (reported, and optionally
//! returned to internal energy by the caller).

use super::advect_cell::{Order, van_leer};
use super::relax::Block;

/// Nodal masses: a quarter of each surrounding cell's mass.
pub fn nodal_masses(b: Block, cell_mass: &[f64]) -> Vec<f64> {
    let mut m = vec![0.0; b.nodes()];
    for j in 0..b.ny {
        for i in 0..b.nx {
            let q = 0.25 * cell_mass[i + j * b.nx];
            for n in [
                b.node(i, j),
                b.node(i + 1, j),
                b.node(i + 1, j + 1),
                b.node(i, j + 1),
            ] {
                m[n] += q;
            }
        }
    }
    m
}

/// Dual mass fluxes from the cell-edge mass fluxes (`mass_i`, `mass_j` as
/// returned by [`super::advect_cell::remap_cells`] for the density): `gi`
/// between nodes (i, j) and (i+1, j), index `i + j nx` (nx × (ny+1)); `gj`
/// between (i, j) and (i, j+1), index `i + j (nx+1)` ((nx+1) × ny). The node
/// on the low side gains a positive flux.
pub fn dual_fluxes(b: Block, mass_i: &[f64], mass_j: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (nx, ny) = (b.nx, b.ny);
    // Cell-edge fluxes; rows/columns outside the block contribute nothing.
    let fi = |i: usize, r: isize| -> f64 {
        if r < 0 || r as usize >= ny {
            0.0
        } else {
            mass_i[i + r as usize * (nx + 1)]
        }
    };
    let fj = |c: isize, j: usize| -> f64 {
        if c < 0 || c as usize >= nx {
            0.0
        } else {
            mass_j[c as usize + j * nx]
        }
    };
    let mut gi = vec![0.0; nx * (ny + 1)];
    for j in 0..=ny {
        for i in 0..nx {
            let (r0, r1) = (j as isize - 1, j as isize);
            gi[i + j * nx] = 0.25 * (fi(i, r0) + fi(i + 1, r0) + fi(i, r1) + fi(i + 1, r1));
        }
    }
    let mut gj = vec![0.0; (nx + 1) * ny];
    for j in 0..ny {
        for i in 0..=nx {
            let (c0, c1) = (i as isize - 1, i as isize);
            gj[i + j * (nx + 1)] = 0.25 * (fj(c0, j) + fj(c0, j + 1) + fj(c1, j) + fj(c1, j + 1));
        }
    }
    (gi, gj)
}

/// Remap the nodal velocity components `vel[k]` (one value per node) of nodes
/// with old masses `m0` through the dual mass fluxes (`gi`, `gj`). Returns
/// the new nodal masses; `vel` is overwritten.
pub fn remap_nodes(
    b: Block,
    gi: &[f64],
    gj: &[f64],
    m0: &[f64],
    vel: &mut [Vec<f64>],
    order: Order,
) -> Vec<f64> {
    let (nx, ny) = (b.nx, b.ny);
    let mut m1 = m0.to_vec();
    for j in 0..=ny {
        for i in 0..=nx {
            let n = b.node(i, j);
            let east = if i < nx { gi[i + j * nx] } else { 0.0 };
            let west = if i > 0 { gi[i - 1 + j * nx] } else { 0.0 };
            let north = if j < ny { gj[i + j * (nx + 1)] } else { 0.0 };
            let south = if j > 0 {
                gj[i + (j - 1) * (nx + 1)]
            } else {
                0.0
            };
            m1[n] = m0[n] + east - west + north - south;
        }
    }
    for u in vel.iter_mut() {
        let slope_i = |i: usize, j: usize| -> f64 {
            if order == Order::First || i == 0 || i == nx {
                return 0.0;
            }
            let n = b.node(i, j);
            van_leer(u[n] - u[n - 1], u[n + 1] - u[n])
        };
        let slope_j = |i: usize, j: usize| -> f64 {
            if order == Order::First || j == 0 || j == ny {
                return 0.0;
            }
            let n = b.node(i, j);
            van_leer(u[n] - u[n - nx - 1], u[n + nx + 1] - u[n])
        };
        let face = |donor: usize, s: f64, flux: f64, high: bool| -> f64 {
            let frac = if m0[donor] > 0.0 {
                (flux.abs() / m0[donor]).min(1.0)
            } else {
                1.0
            };
            let off = 0.5 * (1.0 - frac) * s;
            if high { u[donor] - off } else { u[donor] + off }
        };
        // Momentum through each dual face: a positive flux comes from the
        // node on the high side.
        let mut pi = vec![0.0; nx * (ny + 1)];
        for j in 0..=ny {
            for i in 0..nx {
                let g = gi[i + j * nx];
                pi[i + j * nx] = g * if g > 0.0 {
                    face(b.node(i + 1, j), slope_i(i + 1, j), g, true)
                } else {
                    face(b.node(i, j), slope_i(i, j), g, false)
                };
            }
        }
        let mut pj = vec![0.0; (nx + 1) * ny];
        for j in 0..ny {
            for i in 0..=nx {
                let g = gj[i + j * (nx + 1)];
                pj[i + j * (nx + 1)] = g * if g > 0.0 {
                    face(b.node(i, j + 1), slope_j(i, j + 1), g, true)
                } else {
                    face(b.node(i, j), slope_j(i, j), g, false)
                };
            }
        }
        let mut next = u.clone();
        for j in 0..=ny {
            for i in 0..=nx {
                let n = b.node(i, j);
                let east = if i < nx { pi[i + j * nx] } else { 0.0 };
                let west = if i > 0 { pi[i - 1 + j * nx] } else { 0.0 };
                let north = if j < ny { pj[i + j * (nx + 1)] } else { 0.0 };
                let south = if j > 0 {
                    pj[i + (j - 1) * (nx + 1)]
                } else {
                    0.0
                };
                let p = m0[n] * u[n] + east - west + north - south;
                next[n] = if m1[n] > 0.0 { p / m1[n] } else { u[n] };
            }
        }
        *u = next;
    }
    m1
}

/// Kinetic energy ½ Σ m (u² + v²) of the nodes.
pub fn kinetic_energy(m: &[f64], u: &[f64], v: &[f64]) -> f64 {
    m.iter()
        .zip(u.iter().zip(v))
        .map(|(m, (u, v))| 0.5 * m * (u * u + v * v))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::remap::advect_cell::remap_cells;
    use crate::remap::relax::{Side, Sides, relax};
    use crate::remap::swept::{cell_volume, edge_fluxes};
    use proptest::prelude::*;

    struct Case {
        b: Block,
        m0_cell: Vec<f64>,
        m1_cell: Vec<f64>,
        gi: Vec<f64>,
        gj: Vec<f64>,
    }

    /// A distorted 7x5 block relaxed with sliding sides; its density field
    /// remapped, and the dual fluxes built from the mass fluxes.
    fn case(d: &[f64], rho: &[f64]) -> Case {
        let b = Block { nx: 7, ny: 5 };
        let (mut x, mut y) = (vec![0.0; b.nodes()], vec![0.0; b.nodes()]);
        for j in 0..=b.ny {
            for i in 0..=b.nx {
                let n = b.node(i, j);
                x[n] = i as f64 * 0.2;
                y[n] = j as f64 * 0.2;
                if i > 0 && i < b.nx && j > 0 && j < b.ny {
                    x[n] += 0.06 * d[(2 * n) % d.len()];
                    y[n] += 0.06 * d[(2 * n + 1) % d.len()];
                }
            }
        }
        let (rx, ry) = relax(b, Sides([Side::Slide; 4]), &x, &y, 30, 0.5);
        let f = edge_fluxes(b, &x, &y, &rx, &ry, false);
        let v0: Vec<f64> = (0..b.ny)
            .flat_map(|j| (0..b.nx).map(move |i| (i, j)))
            .map(|(i, j)| cell_volume(b, &x, &y, i, j, false))
            .collect();
        let m0_cell: Vec<f64> = v0.iter().zip(rho).map(|(v, r)| v * r).collect();
        let mut u = vec![rho.to_vec()];
        let out = remap_cells(b, &f, &v0, &mut u, Order::Second);
        let m1_cell: Vec<f64> = out.volumes.iter().zip(&u[0]).map(|(v, r)| v * r).collect();
        let (gi, gj) = dual_fluxes(b, &out.flux_i[0], &out.flux_j[0]);
        Case {
            b,
            m0_cell,
            m1_cell,
            gi,
            gj,
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        /// The dual fluxes carry exactly the nodal mass change, a uniform
        /// velocity stays uniform, and momentum is conserved.
        #[test]
        fn nodal_remap_is_consistent_and_conservative(
            d in proptest::collection::vec(-1.0f64..1.0, 96),
            rho in proptest::collection::vec(1.0f64..4.0, 35),
            uv in proptest::collection::vec(-1.0f64..1.0, 2 * 48),
        ) {
            let c = case(&d, &rho);
            let b = c.b;
            let m0 = nodal_masses(b, &c.m0_cell);
            let expect = nodal_masses(b, &c.m1_cell);
            let mut vel = vec![vec![0.7; b.nodes()], vec![-0.2; b.nodes()]];
            let m1 = remap_nodes(b, &c.gi, &c.gj, &m0, &mut vel, Order::Second);
            for (a, e) in m1.iter().zip(&expect) {
                prop_assert!((a - e).abs() < 1e-15, "{a} vs {e}");
            }
            for k in 0..b.nodes() {
                prop_assert!((vel[0][k] - 0.7).abs() < 1e-14 && (vel[1][k] + 0.2).abs() < 1e-14);
            }
            let u0: Vec<f64> = uv[..48].to_vec();
            let v0: Vec<f64> = uv[48..].to_vec();
            let mut vel = vec![u0.clone(), v0.clone()];
            let p0: f64 = m0.iter().zip(&u0).map(|(m, u)| m * u).sum();
            let m1 = remap_nodes(b, &c.gi, &c.gj, &m0, &mut vel, Order::Second);
            let p1: f64 = m1.iter().zip(&vel[0]).map(|(m, u)| m * u).sum();
            prop_assert!((p1 - p0).abs() < 1e-14, "{p0} -> {p1}");
            // Donor cell: a convex combination, so kinetic energy cannot grow.
            let mut vel1 = vec![u0.clone(), v0.clone()];
            let m1 = remap_nodes(b, &c.gi, &c.gj, &m0, &mut vel1, Order::First);
            let k0 = kinetic_energy(&m0, &u0, &v0);
            let k1 = kinetic_energy(&m1, &vel1[0], &vel1[1]);
            prop_assert!(k1 <= k0 + 1e-15, "{k0} -> {k1}");
        }
    }
}
