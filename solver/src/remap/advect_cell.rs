//! Conservative remap of cell quantities between two meshes of the same block
//! (paper eq. 14): each conserved density u (per unit volume: ρ, ρe, or a
//! history variable advected by volume) changes by the fluxes through the
//! cell's four edges, F u_face, with the edge transport volumes of
//! [`super::swept`] and face values upwind of each edge's motion, corrected
//! by van Leer-limited slopes in index space (MUSCL; Colella's formulation
//! in one pass over both directions). A constant field stays constant to
//! round-off under any motion, the totals Σ V u change only by what crosses
//! the block's boundary, and no new extrema appear in smooth monotone data.

use super::relax::Block;
use super::swept::EdgeFluxes;

/// van Leer's harmonic limiter of the one-sided differences a and b.
#[inline]
pub fn van_leer(a: f64, b: f64) -> f64 {
    if a * b > 0.0 {
        2.0 * a * b / (a + b)
    } else {
        0.0
    }
}

/// Slope order of the face values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// Donor cell (piecewise constant).
    First,
    /// Limited linear reconstruction (van Leer).
    Second,
}

/// What a cell remap returns besides the new densities.
#[derive(Clone, Debug, Default)]
pub struct Remapped {
    /// New volumes V0 + ΔV (eq. 15).
    pub volumes: Vec<f64>,
    /// Per quantity, the amount F u_face through each constant-i edge (the
    /// cell on the edge's low side gains it), indexed as [`EdgeFluxes::fi`].
    pub flux_i: Vec<Vec<f64>>,
    /// Per quantity, the same through each constant-j edge.
    pub flux_j: Vec<Vec<f64>>,
}

/// Remap the conserved densities `u[k]` (each one value per cell, row by row
/// `i + j nx`) of cells with old volumes `v0` through the edge fluxes `f`;
/// `u` is overwritten with the new densities. Fluxes through the block's
/// boundary edges take the boundary cell's own value (a boundary that only
/// slides sweeps nothing). The amounts through every edge are returned too:
/// the nodal remap builds its dual mass fluxes from the mass's.
pub fn remap_cells(
    b: Block,
    f: &EdgeFluxes,
    v0: &[f64],
    u: &mut [Vec<f64>],
    order: Order,
) -> Remapped {
    let (nx, ny) = (b.nx, b.ny);
    let cell = |i: usize, j: usize| i + j * nx;
    let v1: Vec<f64> = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| v0[cell(i, j)] + f.cell_volume_change(b, i, j))
        .collect();
    let mut out = Remapped {
        volumes: Vec::new(),
        flux_i: Vec::with_capacity(u.len()),
        flux_j: Vec::with_capacity(u.len()),
    };
    for q in u.iter_mut() {
        let slope_i = |i: usize, j: usize| -> f64 {
            if order == Order::First || i == 0 || i + 1 == nx {
                return 0.0;
            }
            van_leer(
                q[cell(i, j)] - q[cell(i - 1, j)],
                q[cell(i + 1, j)] - q[cell(i, j)],
            )
        };
        let slope_j = |i: usize, j: usize| -> f64 {
            if order == Order::First || j == 0 || j + 1 == ny {
                return 0.0;
            }
            van_leer(
                q[cell(i, j)] - q[cell(i, j - 1)],
                q[cell(i, j + 1)] - q[cell(i, j)],
            )
        };
        // Face values: the donor is the cell the edge moves into (its
        // material is swept across the edge), evaluated at the middle of the
        // swept region.
        let face = |donor: usize, s: f64, flux: f64, high_side: bool| -> f64 {
            let frac = (flux.abs() / v0[donor]).min(1.0);
            let off = 0.5 * (1.0 - frac) * s;
            if high_side {
                q[donor] - off
            } else {
                q[donor] + off
            }
        };
        let mut fi_u = vec![0.0; (nx + 1) * ny];
        for j in 0..ny {
            for i in 0..=nx {
                let flux = f.i_edge(b, i, j);
                let val = if flux > 0.0 {
                    // Moving towards +i: material of cell (i, j) crosses.
                    let d = i.min(nx - 1);
                    face(cell(d, j), slope_i(d, j), flux, true)
                } else {
                    let d = i.saturating_sub(1);
                    face(cell(d, j), slope_i(d, j), flux, false)
                };
                fi_u[i + j * (nx + 1)] = flux * val;
            }
        }
        let mut fj_u = vec![0.0; nx * (ny + 1)];
        for j in 0..=ny {
            for i in 0..nx {
                let flux = f.j_edge(b, i, j);
                let val = if flux > 0.0 {
                    let d = j.min(ny - 1);
                    face(cell(i, d), slope_j(i, d), flux, true)
                } else {
                    let d = j.saturating_sub(1);
                    face(cell(i, d), slope_j(i, d), flux, false)
                };
                fj_u[i + j * nx] = flux * val;
            }
        }
        for j in 0..ny {
            for i in 0..nx {
                let c = cell(i, j);
                let total = v0[c] * q[c] + fi_u[i + 1 + j * (nx + 1)] - fi_u[i + j * (nx + 1)]
                    + fj_u[i + (j + 1) * nx]
                    - fj_u[i + j * nx];
                q[c] = total / v1[c];
            }
        }
        out.flux_i.push(fi_u);
        out.flux_j.push(fj_u);
    }
    out.volumes = v1;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::remap::relax::{Side, Sides, relax};
    use crate::remap::swept::{cell_volume, edge_fluxes};
    use proptest::prelude::*;

    fn grid(nx: usize, ny: usize, h: f64) -> (Block, Vec<f64>, Vec<f64>) {
        let b = Block { nx, ny };
        let mut x = vec![0.0; b.nodes()];
        let mut y = vec![0.0; b.nodes()];
        for j in 0..=ny {
            for i in 0..=nx {
                x[b.node(i, j)] = i as f64 * h;
                y[b.node(i, j)] = j as f64 * h;
            }
        }
        (b, x, y)
    }

    fn volumes(b: Block, x: &[f64], y: &[f64], rz: bool) -> Vec<f64> {
        (0..b.ny)
            .flat_map(|j| (0..b.nx).map(move |i| (i, j)))
            .map(|(i, j)| cell_volume(b, x, y, i, j, rz))
            .collect()
    }

    /// A Lagrangian-looking distorted mesh: interior nodes displaced.
    fn distorted(b: Block, x: &mut [f64], y: &mut [f64], d: &[f64], h: f64) {
        for j in 1..b.ny {
            for i in 1..b.nx {
                let n = b.node(i, j);
                x[n] += 0.3 * h * d[(2 * n) % d.len()];
                y[n] += 0.3 * h * d[(2 * n + 1) % d.len()];
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        /// A constant state stays constant under relaxation, and the totals
        /// are conserved to round-off (sliding boundaries sweep nothing).
        #[test]
        fn constants_stay_and_totals_are_conserved(
            d in proptest::collection::vec(-1.0f64..1.0, 64),
            field in proptest::collection::vec(0.5f64..3.0, 8 * 6),
            rz in any::<bool>()
        ) {
            let h = 0.25;
            let (b, mut x, mut y) = grid(8, 6, h);
            for k in 0..b.nodes() { x[k] += 1.0; } // off the axis for RZ
            distorted(b, &mut x, &mut y, &d, h);
            let (rx, ry) = relax(b, Sides([Side::Slide; 4]), &x, &y, 20, 0.5);
            let f = edge_fluxes(b, &x, &y, &rx, &ry, rz);
            let v0 = volumes(b, &x, &y, rz);
            let mut u = vec![vec![2.5; b.nx * b.ny], field.clone()];
            let before: f64 = v0.iter().zip(&u[1]).map(|(v, q)| v * q).sum();
            let v1 = remap_cells(b, &f, &v0, &mut u, Order::Second).volumes;
            for q in &u[0] {
                prop_assert!((q - 2.5).abs() < 1e-14, "{q}");
            }
            let after: f64 = v1.iter().zip(&u[1]).map(|(v, q)| v * q).sum();
            prop_assert!((after - before).abs() < 1e-13 * before.abs(), "{before} -> {after}");
            // The new volumes are the relaxed mesh's.
            let exact = volumes(b, &rx, &ry, rz);
            for (a, e) in v1.iter().zip(&exact) {
                prop_assert!((a - e).abs() < 1e-14 * e.abs().max(1e-3));
            }
            // No new extrema.
            let (lo, hi) = field.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, c), &v| (a.min(v), c.max(v)));
            for q in &u[1] {
                prop_assert!(*q >= lo - 1e-12 && *q <= hi + 1e-12, "{q} outside [{lo}, {hi}]");
            }
        }
    }

    /// Remap error of a smooth profile on a row of cells whose nodes move by
    /// 0.3 h sin(πx): the exact averages of f over the new cells against the
    /// remapped ones (L1).
    fn row_error(n: usize, order: Order) -> f64 {
        // f(x) = sin(2πx) + x/2 and its antiderivative.
        let big_f = |x: f64| {
            -(2.0 * std::f64::consts::PI * x).cos() / (2.0 * std::f64::consts::PI) + 0.25 * x * x
        };
        let h = 1.0 / n as f64;
        let b = Block { nx: n, ny: 1 };
        let (mut x0, mut y0) = (vec![0.0; b.nodes()], vec![0.0; b.nodes()]);
        for j in 0..=1 {
            for i in 0..=n {
                x0[b.node(i, j)] = i as f64 * h;
                y0[b.node(i, j)] = j as f64 * h;
            }
        }
        let mut x1 = x0.clone();
        for j in 0..=1 {
            for i in 0..=n {
                let x = x0[b.node(i, j)];
                x1[b.node(i, j)] = x + 0.3 * h * (std::f64::consts::PI * x).sin();
            }
        }
        let avg = |a: f64, c: f64| (big_f(c) - big_f(a)) / (c - a);
        let mut u = vec![(0..n).map(|i| avg(x0[i], x0[i + 1])).collect::<Vec<f64>>()];
        let fl = edge_fluxes(b, &x0, &y0, &x1, &y0, false);
        let v0 = vec![h * h; n];
        remap_cells(b, &fl, &v0, &mut u, order);
        (0..n)
            .map(|i| (u[0][i] - avg(x1[i], x1[i + 1])).abs() * (x1[i + 1] - x1[i]))
            .sum()
    }

    #[test]
    fn the_limited_remap_is_second_order() {
        // With the displacement a fixed fraction of the cell, one remap's
        // error is O(h δ) = O(h²) for donor cell and O(h² δ) = O(h³) for a
        // second-order scheme in smooth regions (the limiter clips at the two
        // extrema of the sine).
        let e: Vec<f64> = [50, 100, 200]
            .iter()
            .map(|&n| row_error(n, Order::Second))
            .collect();
        let p1 = (e[0] / e[1]).log2();
        let p2 = (e[1] / e[2]).log2();
        let d: Vec<f64> = [50, 100, 200]
            .iter()
            .map(|&n| row_error(n, Order::First))
            .collect();
        let q2 = (d[1] / d[2]).log2();
        eprintln!(
            "remap L1 errors: van Leer {e:?} (orders {p1:.2}, {p2:.2}); donor cell {d:?} (order {q2:.2})"
        );
        assert!(
            p1 > 2.5 && p2 > 2.5,
            "second order: {e:?} orders {p1:.2} {p2:.2}"
        );
        assert!((q2 - 2.0).abs() < 0.3, "donor cell: {d:?} order {q2:.2}");
        assert!(e[2] < 0.1 * d[2]);
    }

    #[test]
    fn van_leer_limits() {
        assert_eq!(van_leer(1.0, 1.0), 1.0);
        assert_eq!(van_leer(1.0, -1.0), 0.0);
        assert_eq!(van_leer(0.0, 2.0), 0.0);
        assert!((van_leer(1.0, 3.0) - 1.5).abs() < 1e-15);
    }
}
