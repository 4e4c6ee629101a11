//! Mesh relaxation (paper §3): the equipotential (Winslow)
//! stencil of one node and the cell distortion measure that triggers
//! relaxation. [`super::ale`] applies them to the nodes of a patch.
//!
//! Reference: A. M. Winslow, "Numerical solution of the quasilinear Poisson
//! equation in a nonuniform triangle mesh", J. Comput. Phys. 1 (1966) 149–172;
//! the equipotential form on quadrilaterals as in Tipton's relaxation (LLNL).

/// The eight neighbours of a node, in the order E, W, N, S, NE, NW, SE, SW
/// (E/W along i, N/S along j).
pub type Stencil = [[f64; 2]; 8];

/// One Jacobi update of equipotential smoothing: the position of a node that
/// solves the Winslow equations α x_ξξ − 2β x_ξη + γ x_ηη = 0 with its
/// neighbours held,
/// x = [α (x_E + x_W) + γ (x_N + x_S) − β/2 (x_NE − x_NW − x_SE + x_SW)] / 2(α + γ),
/// with α = x_η² + y_η², β = x_ξ x_η + y_ξ y_η, γ = x_ξ² + y_ξ² from central
/// differences. `None` for a degenerate stencil (all neighbours at a point).
#[inline]
pub fn winslow_point(nb: &Stencil) -> Option<[f64; 2]> {
    let [e, w, n, s, ne, nw, se, sw] = *nb;
    let xi = [0.5 * (e[0] - w[0]), 0.5 * (e[1] - w[1])];
    let eta = [0.5 * (n[0] - s[0]), 0.5 * (n[1] - s[1])];
    let alpha = eta[0] * eta[0] + eta[1] * eta[1];
    let beta = xi[0] * eta[0] + xi[1] * eta[1];
    let gamma = xi[0] * xi[0] + xi[1] * xi[1];
    let d = 2.0 * (alpha + gamma);
    if !(d > 0.0) {
        return None;
    }
    let at = |k: usize| {
        let cross = ne[k] - nw[k] - se[k] + sw[k];
        (alpha * (e[k] + w[k]) + gamma * (n[k] + s[k]) - 0.5 * beta * cross) / d
    };
    Some([at(0), at(1)])
}

/// Distortion of a quadrilateral (corners counter-clockwise): 1 − the
/// smallest sine of its four corner angles; 0 for a rectangle, 1 for a
/// degenerate corner, up to 2 for an inverted one.
#[inline]
pub fn corner_distortion(q: &[[f64; 2]; 4]) -> f64 {
    let mut worst: f64 = 0.0;
    for k in 0..4 {
        let (c, a, b) = (q[k], q[(k + 1) % 4], q[(k + 3) % 4]);
        let (ux, uy) = (a[0] - c[0], a[1] - c[1]);
        let (vx, vy) = (b[0] - c[0], b[1] - c[1]);
        let l = ux.hypot(uy) * vx.hypot(vy);
        let s = if l > 0.0 {
            (ux * vy - uy * vx) / l
        } else {
            -1.0
        };
        worst = worst.max(1.0 - s);
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stencil of node (i, j) of the mesh `f(i, j)`.
    fn stencil(f: impl Fn(f64, f64) -> [f64; 2], i: f64, j: f64) -> Stencil {
        [
            f(i + 1.0, j),
            f(i - 1.0, j),
            f(i, j + 1.0),
            f(i, j - 1.0),
            f(i + 1.0, j + 1.0),
            f(i - 1.0, j + 1.0),
            f(i + 1.0, j - 1.0),
            f(i - 1.0, j - 1.0),
        ]
    }

    #[test]
    fn uniform_and_affine_meshes_are_fixed_points() {
        // Winslow's equations hold exactly for any affine map of a uniform mesh.
        for f in [
            |i: f64, j: f64| [0.3 * i, 0.7 * j],
            |i: f64, j: f64| [i + 0.4 * j, 0.9 * j - 0.2 * i],
        ] {
            for (i, j) in [(1.0, 1.0), (3.0, 2.0), (5.0, 4.0)] {
                let p = winslow_point(&stencil(f, i, j)).expect("a stencil");
                let want = f(i, j);
                assert!((p[0] - want[0]).abs() < 1e-13 && (p[1] - want[1]).abs() < 1e-13);
            }
        }
        assert_eq!(winslow_point(&[[1.0, 2.0]; 8]), None);
    }

    #[test]
    fn a_node_follows_a_displaced_neighbour_part_of_the_way() {
        let f = |i: f64, j: f64| [i, j];
        let p = winslow_point(&stencil(f, 2.0, 2.0)).expect("a stencil");
        assert_eq!(p, [2.0, 2.0]);
        // The stencil does not see the node itself; with its E neighbour
        // moved out to (3.3, 2.1) the node follows part of the way.
        let mut nb = stencil(f, 2.0, 2.0);
        nb[0] = [3.3, 2.1];
        let q = winslow_point(&nb).expect("a stencil");
        assert!(
            q[0] > 2.0 && q[0] < 2.3 && q[1] > 2.0 && q[1] < 2.1,
            "{q:?}"
        );
    }

    #[test]
    fn distortion_sees_shear_and_inversion() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!(corner_distortion(&square).abs() < 1e-15);
        let kite = [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0], [0.0, 1.0]];
        let d = corner_distortion(&kite);
        assert!(d > 0.2 && d < 1.0, "{d}");
        // The corner at (1, 1) folds over.
        let folded = [[0.0, 0.0], [1.0, 0.0], [-0.5, 1.0], [0.5, 1.0]];
        assert!(corner_distortion(&folded) >= 1.0);
    }
}
