//! Edge transport volumes of the advection (paper eq. 13–15): when the mesh
//! moves from X_old to X_new, the volume an edge sweeps is the signed
//! quadrilateral of its old and new positions. A cell's new volume is its old
//! volume plus its four edges' fluxes (eq. 15), exactly: the identity is
//! algebraic, so it holds to round-off for any node motion (tested below;
//! [`super::ale`] takes the fluxes towards +i as the negated sweep of an
//! edge from node (i, j) up to (i, j+1), and towards +j as the sweep of an
//! edge from (i, j) to (i+1, j)).
//!
//! Planar volumes are areas (per unit depth); axisymmetric volumes are
//! ∫ r dA per radian, computed with the exact polygon formula, additive over
//! signed regions in the same way.

/// Signed area of the polygon (counter-clockwise positive).
#[inline]
pub fn area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    let mut s = 0.0;
    for k in 0..n {
        let (a, b) = (p[k], p[(k + 1) % n]);
        s += a[0] * b[1] - b[0] * a[1];
    }
    0.5 * s
}

/// Signed ∫ r dA of the polygon with r = x (axisymmetric volume per radian).
#[inline]
pub fn rz_volume(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    let mut s = 0.0;
    for k in 0..n {
        let (a, b) = (p[k], p[(k + 1) % n]);
        s += (a[0] * b[1] - b[0] * a[1]) * (a[0] + b[0]);
    }
    s / 6.0
}

/// The volume measure of a polygon in planar or axisymmetric geometry.
#[inline]
pub fn measure(p: &[[f64; 2]], rz: bool) -> f64 {
    if rz { rz_volume(p) } else { area(p) }
}

/// Volume swept by the edge from node a to node b moving from (a0, b0) to
/// (a1, b1): the signed quadrilateral a0 → b0 → b1 → a1.
#[inline]
pub fn swept(a0: [f64; 2], b0: [f64; 2], a1: [f64; 2], b1: [f64; 2], rz: bool) -> f64 {
    measure(&[a0, b0, b1, a1], rz)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A logically rectangular block of nodes, node (i, j) at i + j (nx + 1).
    #[derive(Clone, Copy)]
    struct Block {
        nx: usize,
        ny: usize,
    }

    impl Block {
        fn node(&self, i: usize, j: usize) -> usize {
            i + j * (self.nx + 1)
        }

        fn nodes(&self) -> usize {
            (self.nx + 1) * (self.ny + 1)
        }
    }

    /// Transport volumes of every edge of a block, signed positive when the edge
    /// moves towards +i (edges of constant i, between nodes (i, j) and (i, j+1);
    /// `fi`, (nx+1) × ny, index `i + j (nx + 1)`) or towards +j (edges of
    /// constant j, between (i, j) and (i+1, j); `fj`, nx × (ny+1), index
    /// `i + j nx`). A cell then changes by ΔV = F_R − F_L + F_T − F_B, and a
    /// conserved density φ by V_new φ_new = V_old φ_old + F_R φ_R − F_L φ_L +
    /// F_T φ_T − F_B φ_B with the edge values φ taken upwind of each edge's
    /// motion: eq. 14–15 with the paper's F_L, F_B counted the other way.
    struct EdgeFluxes {
        /// Volumes swept by the edges of constant i.
        fi: Vec<f64>,
        /// Volumes swept by the edges of constant j.
        fj: Vec<f64>,
    }

    /// The edge transport volumes of the motion (x0, y0) → (x1, y1).
    fn edge_fluxes(
        b: Block,
        x0: &[f64],
        y0: &[f64],
        x1: &[f64],
        y1: &[f64],
        rz: bool,
    ) -> EdgeFluxes {
        let p0 = |n: usize| [x0[n], y0[n]];
        let p1 = |n: usize| [x1[n], y1[n]];
        let mut fi = Vec::with_capacity((b.nx + 1) * b.ny);
        for j in 0..b.ny {
            for i in 0..=b.nx {
                // Edge from (i, j) up to (i, j+1): sweeping towards +i is positive.
                let (a, c) = (b.node(i, j), b.node(i, j + 1));
                fi.push(-swept(p0(a), p0(c), p1(a), p1(c), rz));
            }
        }
        let mut fj = Vec::with_capacity(b.nx * (b.ny + 1));
        for j in 0..=b.ny {
            for i in 0..b.nx {
                // Edge from (i, j) to (i+1, j): sweeping towards +j is positive.
                let (a, c) = (b.node(i, j), b.node(i + 1, j));
                fj.push(swept(p0(a), p0(c), p1(a), p1(c), rz));
            }
        }
        EdgeFluxes { fi, fj }
    }

    impl EdgeFluxes {
        /// Flux of the constant-i edge at node column i, cell row j.
        #[inline]
        fn i_edge(&self, b: Block, i: usize, j: usize) -> f64 {
            self.fi[i + j * (b.nx + 1)]
        }

        /// Flux of the constant-j edge at cell column i, node row j.
        #[inline]
        fn j_edge(&self, b: Block, i: usize, j: usize) -> f64 {
            self.fj[i + j * b.nx]
        }

        /// The change of cell (i, j)'s volume by eq. 15: its left and bottom edges
        /// moving into it (towards +i, +j) shrink it, its right and top edges
        /// moving away grow it: ΔV = F_R − F_L + F_T − F_B with the edge fluxes
        /// signed towards +i and +j.
        #[inline]
        fn cell_volume_change(&self, b: Block, i: usize, j: usize) -> f64 {
            self.i_edge(b, i + 1, j) - self.i_edge(b, i, j) + self.j_edge(b, i, j + 1)
                - self.j_edge(b, i, j)
        }
    }

    /// Volume of cell (i, j) of a block.
    fn cell_volume(b: Block, x: &[f64], y: &[f64], i: usize, j: usize, rz: bool) -> f64 {
        let q = [
            b.node(i, j),
            b.node(i + 1, j),
            b.node(i + 1, j + 1),
            b.node(i, j + 1),
        ];
        let p: Vec<[f64; 2]> = q.iter().map(|&n| [x[n], y[n]]).collect();
        measure(&p, rz)
    }

    fn grid(nx: usize, ny: usize, x0: f64) -> (Block, Vec<f64>, Vec<f64>) {
        let b = Block { nx, ny };
        let mut x = vec![0.0; b.nodes()];
        let mut y = vec![0.0; b.nodes()];
        for j in 0..=ny {
            for i in 0..=nx {
                x[b.node(i, j)] = x0 + i as f64 * 0.5;
                y[b.node(i, j)] = j as f64 * 0.25;
            }
        }
        (b, x, y)
    }

    #[test]
    fn a_uniform_translation_sweeps_edge_length_times_distance() {
        let (b, x0, y0) = grid(3, 2, 0.0);
        let x1: Vec<f64> = x0.iter().map(|x| x + 0.1).collect();
        let f = edge_fluxes(b, &x0, &y0, &x1, &y0, false);
        // Constant-i edges are 0.25 long and move 0.1 towards +i.
        assert!(f.fi.iter().all(|v| (v - 0.025).abs() < 1e-15), "{:?}", f.fi);
        // Constant-j edges slide along themselves: nothing crosses them.
        assert!(f.fj.iter().all(|v| v.abs() < 1e-15));
        // Every cell keeps its volume: what enters on the left leaves on the right.
        for j in 0..b.ny {
            for i in 0..b.nx {
                assert!(f.cell_volume_change(b, i, j).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn rz_volume_of_a_ring_cell_is_exact() {
        // The cell [1, 2] x [0, 1]: integral of r dA = (2^2 - 1^2) / 2 = 1.5.
        let p = [[1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0]];
        assert!((rz_volume(&p) - 1.5).abs() < 1e-15);
        assert!((area(&p) - 1.0).abs() < 1e-15);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Eq. 15 holds to round-off for any motion, planar and axisymmetric.
        #[test]
        fn eq15_volume_consistency_for_any_motion(
            d in proptest::collection::vec(-0.12f64..0.12, 2 * 5 * 4),
            rz in any::<bool>()
        ) {
            let (b, x0, y0) = grid(4, 3, 1.0);
            let x1: Vec<f64> = x0.iter().zip(&d).map(|(a, e)| a + e).collect();
            let y1: Vec<f64> = y0.iter().zip(d.iter().rev()).map(|(a, e)| a + 0.5 * e).collect();
            let f = edge_fluxes(b, &x0, &y0, &x1, &y1, rz);
            let mut total = 0.0;
            for j in 0..b.ny {
                for i in 0..b.nx {
                    let v0 = cell_volume(b, &x0, &y0, i, j, rz);
                    let v1 = cell_volume(b, &x1, &y1, i, j, rz);
                    let dv = f.cell_volume_change(b, i, j);
                    prop_assert!((v0 + dv - v1).abs() <= 1e-14 * v0.abs().max(1.0), "cell ({i},{j}): {} vs {}", v0 + dv, v1);
                    total += dv;
                }
            }
            // Interior fluxes cancel: the block's change is its boundary's sweep.
            let mut boundary = 0.0;
            for j in 0..b.ny {
                boundary += f.i_edge(b, b.nx, j) - f.i_edge(b, 0, j);
            }
            for i in 0..b.nx {
                boundary += f.j_edge(b, i, b.ny) - f.j_edge(b, i, 0);
            }
            prop_assert!((total - boundary).abs() < 1e-13);
        }
    }
}
