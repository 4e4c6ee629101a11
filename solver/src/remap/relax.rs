//! Mesh relaxation (paper §3, DESIGN §3.3): equipotential (Winslow) smoothing
//! of a logically rectangular block of nodes, boundary nodes sliding along
//! straight boundaries, a displacement limit that keeps the following
//! advection within its stability bound, the return to a target mesh
//! (Eulerian mode), and the distortion measure that triggers relaxation.
//!
//! Nodes are stored row by row: node (i, j) of an `nx` × `ny` cell block is
//! `i + j (nx + 1)`. The kernels are pure functions of the positions, so they
//! are deterministic and independent of threading.
//!
//! Reference: A. M. Winslow, "Numerical solution of the quasilinear Poisson
//! equation in a nonuniform triangle mesh", J. Comput. Phys. 1 (1966) 149–172;
//! the equipotential form on quadrilaterals as in Tipton's relaxation (LLNL).

/// How a block's boundary nodes may move.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The nodes stay where they are.
    Fixed,
    /// The nodes slide along the side (a straight line of constant x or y):
    /// the tangential coordinate is smoothed, the normal one kept.
    Slide,
}

/// A logically rectangular block of nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Block {
    /// Cells in i.
    pub nx: usize,
    /// Cells in j.
    pub ny: usize,
}

impl Block {
    /// Storage index of node (i, j).
    #[inline]
    pub fn node(&self, i: usize, j: usize) -> usize {
        i + j * (self.nx + 1)
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        (self.nx + 1) * (self.ny + 1)
    }
}

/// The sides x−, x+, y− (j = 0), y+ (j = ny) of a block and how they move.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sides(pub [Side; 4]);

/// One Jacobi sweep of equipotential smoothing: `out` receives the relaxed
/// positions of every node of `x`, `y`. Interior node (i, j) goes to the
/// solution of the Winslow equations α x_ξξ − 2β x_ξη + γ x_ηη = 0 at that
/// node with its neighbours held:
/// x = [α (x_E + x_W) + γ (x_N + x_S) − β/2 (x_NE − x_NW − x_SE + x_SW)] / 2(α + γ),
/// with α = x_η² + y_η², β = x_ξ x_η + y_ξ y_η, γ = x_ξ² + y_ξ² from central
/// differences. Sliding boundary nodes move to the mean of their two
/// neighbours along the side; corners and fixed sides stay.
pub fn winslow_sweep(
    b: Block,
    sides: Sides,
    x: &[f64],
    y: &[f64],
    out_x: &mut [f64],
    out_y: &mut [f64],
) {
    out_x.copy_from_slice(x);
    out_y.copy_from_slice(y);
    let (nx, ny) = (b.nx, b.ny);
    for j in 1..ny {
        for i in 1..nx {
            let c = b.node(i, j);
            let (e, w, n, s) = (c + 1, c - 1, c + nx + 1, c - nx - 1);
            let (ne, nw, se, sw) = (n + 1, n - 1, s + 1, s - 1);
            let xxi = 0.5 * (x[e] - x[w]);
            let yxi = 0.5 * (y[e] - y[w]);
            let xeta = 0.5 * (x[n] - x[s]);
            let yeta = 0.5 * (y[n] - y[s]);
            let alpha = xeta * xeta + yeta * yeta;
            let beta = xxi * xeta + yxi * yeta;
            let gamma = xxi * xxi + yxi * yxi;
            let d = 2.0 * (alpha + gamma);
            if d > 0.0 {
                let cx = x[ne] - x[nw] - x[se] + x[sw];
                let cy = y[ne] - y[nw] - y[se] + y[sw];
                out_x[c] = (alpha * (x[e] + x[w]) + gamma * (x[n] + x[s]) - 0.5 * beta * cx) / d;
                out_y[c] = (alpha * (y[e] + y[w]) + gamma * (y[n] + y[s]) - 0.5 * beta * cy) / d;
            }
        }
    }
    // Sliding sides: x− and x+ keep x and smooth y; y− and y+ keep y and smooth x.
    let [xm, xp, ym, yp] = sides.0;
    for j in 1..ny {
        for (i, side) in [(0, xm), (nx, xp)] {
            if side == Side::Slide {
                let c = b.node(i, j);
                out_y[c] = 0.5 * (y[c - nx - 1] + y[c + nx + 1]);
            }
        }
    }
    for i in 1..nx {
        for (j, side) in [(0, ym), (ny, yp)] {
            if side == Side::Slide {
                let c = b.node(i, j);
                out_x[c] = 0.5 * (x[c - 1] + x[c + 1]);
            }
        }
    }
}

/// The shortest edge at each node (the length scale of its displacement limit).
pub fn node_length_scale(b: Block, x: &[f64], y: &[f64]) -> Vec<f64> {
    let mut h = vec![f64::INFINITY; b.nodes()];
    let mut edge = |a: usize, c: usize| {
        let l = (x[a] - x[c]).hypot(y[a] - y[c]);
        h[a] = h[a].min(l);
        h[c] = h[c].min(l);
    };
    for j in 0..=b.ny {
        for i in 0..=b.nx {
            let a = b.node(i, j);
            if i < b.nx {
                edge(a, a + 1);
            }
            if j < b.ny {
                edge(a, a + b.nx + 1);
            }
        }
    }
    h
}

/// Move every node from (`x`, `y`) towards (`tx`, `ty`) by at most `limit`
/// times its shortest edge, so the advection that follows stays within its
/// stability bound (a node crosses less than one cell). Returns whether every
/// node reached its target.
pub fn move_towards(
    b: Block,
    x: &mut [f64],
    y: &mut [f64],
    tx: &[f64],
    ty: &[f64],
    limit: f64,
) -> bool {
    let h = node_length_scale(b, x, y);
    let mut reached = true;
    for k in 0..b.nodes() {
        let (dx, dy) = (tx[k] - x[k], ty[k] - y[k]);
        let d = dx.hypot(dy);
        let m = limit * h[k];
        if d <= m {
            x[k] = tx[k];
            y[k] = ty[k];
        } else {
            let f = m / d;
            x[k] += f * dx;
            y[k] += f * dy;
            reached = false;
        }
    }
    reached
}

/// Relax: `sweeps` Jacobi sweeps of equipotential smoothing from the current
/// (Lagrangian) positions, then move the nodes towards the result within the
/// displacement limit. Returns the relaxed positions (the input is kept: the
/// advection needs both meshes).
pub fn relax(
    b: Block,
    sides: Sides,
    x: &[f64],
    y: &[f64],
    sweeps: usize,
    limit: f64,
) -> (Vec<f64>, Vec<f64>) {
    let (mut ax, mut ay) = (x.to_vec(), y.to_vec());
    let (mut bx, mut by) = (x.to_vec(), y.to_vec());
    for _ in 0..sweeps {
        winslow_sweep(b, sides, &ax, &ay, &mut bx, &mut by);
        std::mem::swap(&mut ax, &mut bx);
        std::mem::swap(&mut ay, &mut by);
    }
    let (mut rx, mut ry) = (x.to_vec(), y.to_vec());
    move_towards(b, &mut rx, &mut ry, &ax, &ay, limit);
    (rx, ry)
}

/// Distortion of each cell: 1 − the smallest sine of its four corner angles
/// (0 for a rectangle, 1 for a degenerate or inverted corner).
pub fn distortion(b: Block, x: &[f64], y: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(b.nx * b.ny);
    for j in 0..b.ny {
        for i in 0..b.nx {
            let q = [
                b.node(i, j),
                b.node(i + 1, j),
                b.node(i + 1, j + 1),
                b.node(i, j + 1),
            ];
            let mut smin = f64::INFINITY;
            for k in 0..4 {
                let (p, a, c) = (q[k], q[(k + 1) % 4], q[(k + 3) % 4]);
                let (ux, uy) = (x[a] - x[p], y[a] - y[p]);
                let (vx, vy) = (x[c] - x[p], y[c] - y[p]);
                let l = ux.hypot(uy) * vx.hypot(vy);
                let s = if l > 0.0 {
                    (ux * vy - uy * vx) / l
                } else {
                    -1.0
                };
                smin = smin.min(s);
            }
            out.push((1.0 - smin).clamp(0.0, 2.0).min(1.0));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid(nx: usize, ny: usize, dx: f64, dy: f64) -> (Block, Vec<f64>, Vec<f64>) {
        let b = Block { nx, ny };
        let mut x = vec![0.0; b.nodes()];
        let mut y = vec![0.0; b.nodes()];
        for j in 0..=ny {
            for i in 0..=nx {
                x[b.node(i, j)] = i as f64 * dx;
                y[b.node(i, j)] = j as f64 * dy;
            }
        }
        (b, x, y)
    }

    const SLIDE: Sides = Sides([Side::Slide; 4]);

    #[test]
    fn a_uniform_mesh_is_a_fixed_point() {
        let (b, x, y) = grid(7, 5, 0.3, 0.7);
        let (mut ox, mut oy) = (x.clone(), y.clone());
        winslow_sweep(b, SLIDE, &x, &y, &mut ox, &mut oy);
        for k in 0..b.nodes() {
            assert!((ox[k] - x[k]).abs() < 1e-14 && (oy[k] - y[k]).abs() < 1e-14);
        }
        assert!(distortion(b, &x, &y).iter().all(|d| d.abs() < 1e-14));
    }

    #[test]
    fn a_sheared_parallelogram_mesh_is_a_fixed_point_too() {
        // Winslow's equations hold exactly for any affine map of a uniform mesh.
        let (b, mut x, y) = grid(6, 6, 1.0, 1.0);
        for k in 0..b.nodes() {
            x[k] += 0.4 * y[k];
        }
        let (mut ox, mut oy) = (x.clone(), y.clone());
        winslow_sweep(b, Sides([Side::Fixed; 4]), &x, &y, &mut ox, &mut oy);
        for k in 0..b.nodes() {
            assert!((ox[k] - x[k]).abs() < 1e-13 && (oy[k] - y[k]).abs() < 1e-13);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        /// Perturbed interior nodes of a rectangle return to the uniform mesh
        /// (the Winslow solution with that boundary), sliding nodes stay on
        /// their sides, and distortion falls.
        #[test]
        fn relaxation_recovers_the_uniform_mesh(
            seed in proptest::collection::vec(-0.3f64..0.3, 2 * 11 * 9)
        ) {
            let (b, x0, y0) = grid(10, 8, 1.0, 1.0);
            let (mut x, mut y) = (x0.clone(), y0.clone());
            let mut k = 0;
            for j in 0..=b.ny {
                for i in 0..=b.nx {
                    let n = b.node(i, j);
                    let interior_i = i > 0 && i < b.nx;
                    let interior_j = j > 0 && j < b.ny;
                    if interior_i && (interior_j || j == 0 || j == b.ny) {
                        x[n] += seed[k];
                    }
                    if interior_j && (interior_i || i == 0 || i == b.nx) {
                        y[n] += seed[k + 1];
                    }
                    k += 2;
                }
            }
            let d0 = distortion(b, &x, &y).iter().copied().fold(0.0, f64::max);
            let (rx, ry) = relax(b, SLIDE, &x, &y, 400, f64::INFINITY);
            for j in 0..=b.ny {
                for i in 0..=b.nx {
                    let n = b.node(i, j);
                    prop_assert!((rx[n] - x0[n]).abs() < 1e-6, "x at ({i},{j}): {} vs {}", rx[n], x0[n]);
                    prop_assert!((ry[n] - y0[n]).abs() < 1e-6, "y at ({i},{j})");
                }
            }
            // Sliding nodes never leave their sides.
            for j in 0..=b.ny {
                prop_assert_eq!(rx[b.node(0, j)], 0.0);
                prop_assert_eq!(rx[b.node(b.nx, j)], 10.0);
            }
            let d1 = distortion(b, &rx, &ry).iter().copied().fold(0.0, f64::max);
            prop_assert!(d1 < 1e-6 && d1 <= d0);
        }

        /// The displacement limit holds for every node, whatever the target.
        #[test]
        fn no_node_moves_more_than_the_limit(
            dxs in proptest::collection::vec(-2.0f64..2.0, 2 * 5 * 5),
            limit in 0.05f64..0.9
        ) {
            let (b, x0, y0) = grid(4, 4, 0.5, 0.25);
            let h = node_length_scale(b, &x0, &y0);
            let tx: Vec<f64> = x0.iter().zip(&dxs).map(|(a, d)| a + d).collect();
            let ty: Vec<f64> = y0.iter().zip(dxs.iter().rev()).map(|(a, d)| a + d).collect();
            let (mut x, mut y) = (x0.clone(), y0.clone());
            let reached = move_towards(b, &mut x, &mut y, &tx, &ty, limit);
            let mut all = true;
            for k in 0..b.nodes() {
                let d = (x[k] - x0[k]).hypot(y[k] - y0[k]);
                prop_assert!(d <= limit * h[k] * (1.0 + 1e-12));
                all &= (x[k] - tx[k]).abs() < 1e-15 && (y[k] - ty[k]).abs() < 1e-15;
            }
            prop_assert_eq!(reached, all);
        }
    }

    #[test]
    fn eulerian_return_takes_several_limited_cycles() {
        // Nodes displaced by up to 1.5 cells need more than one cycle at a
        // limit of half a cell, and reach the initial mesh exactly.
        let (b, x0, y0) = grid(6, 6, 1.0, 1.0);
        let (mut x, mut y) = (x0.clone(), y0.clone());
        for j in 1..b.ny {
            for i in 1..b.nx {
                let n = b.node(i, j);
                x[n] += 0.25 * (j as f64 - 3.0);
            }
        }
        let mut cycles = 0;
        while !move_towards(b, &mut x, &mut y, &x0, &y0, 0.5) {
            cycles += 1;
            assert!(cycles < 20);
        }
        assert!(cycles >= 1, "one limited move cannot undo it");
        assert_eq!(x, x0);
        assert_eq!(y, y0);
    }

    #[test]
    fn distortion_sees_shear_and_inversion() {
        let (b, mut x, y) = grid(1, 1, 1.0, 1.0);
        x[b.node(1, 1)] = 1.0 + 1.0; // a parallelogram-ish kite
        let d = distortion(b, &x, &y)[0];
        assert!(d > 0.2 && d < 1.0, "{d}");
        x[b.node(1, 1)] = -0.5; // the corner at (1, 1) folds over
        x[b.node(0, 1)] = 0.5;
        assert_eq!(distortion(b, &x, &y)[0], 1.0);
    }
}
