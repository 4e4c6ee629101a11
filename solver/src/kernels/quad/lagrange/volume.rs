//! Quadrilateral geometry on the staggered mesh: areas, volumes, corner vectors,
//! centroids and the characteristic length (paper §3, steps 5 and 14; Wilkins
//! 1999 ch. 3).
//!
//! A cell's nodes are numbered counter-clockwise from the lower left (SW, SE, NE,
//! NW). In planar geometry the volume is the area (per unit depth). In
//! axisymmetric geometry x is the radius r and the volume is ∫ r dA (per radian;
//! reports multiply by 2π), exact for the straight-edged quadrilateral.

use crate::mesh::patch::Patch;

/// Corner vectors C_p = ∂A/∂x_p of a quadrilateral,
/// C_p = ½ (y_{p+1} − y_{p−1}, x_{p−1} − x_{p+1}).
///
/// They are the area-weighted outward normals that the divergence theorem
/// assigns to each node (Fig. 1b): for a velocity field linear over the cell,
/// A ∂u_i/∂x_j = Σ_p u_{p,i} C_{p,j} exactly.
#[inline(always)]
pub fn corner_vectors(x: &[f64; 4], y: &[f64; 4]) -> [[f64; 2]; 4] {
    [
        [0.5 * (y[1] - y[3]), 0.5 * (x[3] - x[1])],
        [0.5 * (y[2] - y[0]), 0.5 * (x[0] - x[2])],
        [0.5 * (y[3] - y[1]), 0.5 * (x[1] - x[3])],
        [0.5 * (y[0] - y[2]), 0.5 * (x[2] - x[0])],
    ]
}

/// Signed area of the quadrilateral: half the cross product of its diagonals.
#[inline(always)]
pub fn quad_area(x: &[f64; 4], y: &[f64; 4]) -> f64 {
    0.5 * ((x[2] - x[0]) * (y[3] - y[1]) - (x[3] - x[1]) * (y[2] - y[0]))
}

/// ∫ x dA over the quadrilateral (Green's theorem; exact for straight edges):
/// (1/6) Σ_k (x_k + x_{k+1})(x_k y_{k+1} − x_{k+1} y_k).
#[inline(always)]
pub fn quad_first_moment_x(x: &[f64; 4], y: &[f64; 4]) -> f64 {
    let mut s = 0.0;
    for k in 0..4 {
        let l = (k + 1) & 3;
        s += (x[k] + x[l]) * (x[k] * y[l] - x[l] * y[k]);
    }
    s / 6.0
}

/// Volume per radian of the ring swept by the quadrilateral about the y axis,
/// ∫ r dA with r = x.
#[inline(always)]
pub fn quad_volume_rz(x: &[f64; 4], y: &[f64; 4]) -> f64 {
    quad_first_moment_x(x, y)
}

/// Cell volume in the given geometry (`RZ` = axisymmetric).
#[inline(always)]
pub fn quad_volume<const RZ: bool>(x: &[f64; 4], y: &[f64; 4]) -> f64 {
    if RZ {
        quad_volume_rz(x, y)
    } else {
        quad_area(x, y)
    }
}

/// Area centroid of the quadrilateral (falls back to the node average when the
/// area vanishes).
pub fn quad_centroid(x: &[f64; 4], y: &[f64; 4]) -> [f64; 2] {
    let a = quad_area(x, y);
    if a.abs() < 1e-300 {
        return [
            0.25 * (x[0] + x[1] + x[2] + x[3]),
            0.25 * (y[0] + y[1] + y[2] + y[3]),
        ];
    }
    let mx = quad_first_moment_x(x, y);
    // ∫ y dA by the same formula with the roles of x and y swapped (sign flips).
    let my = -quad_first_moment_x(y, x);
    [mx / a, my / a]
}

/// Characteristic length for the time step: area over the longer median,
/// A / max(|m₁|, |m₂|), which is the side of a square, the thickness of a
/// flattened cell, and the height of a sheared one.
#[inline(always)]
pub fn quad_length(x: &[f64; 4], y: &[f64; 4]) -> f64 {
    length_of(quad_area(x, y), quad_median2(x, y))
}

/// [`quad_length`] from the area and the squared longer median.
#[inline(always)]
pub fn length_of(area: f64, median2: f64) -> f64 {
    area / median2.sqrt()
}

/// The square of the longer median of the quadrilateral (the denominator
/// of [`quad_length`], squared: the cell stage compares steps without
/// taking its root).
#[inline(always)]
pub fn quad_median2(x: &[f64; 4], y: &[f64; 4]) -> f64 {
    let m1x = 0.5 * (x[1] + x[2] - x[0] - x[3]);
    let m1y = 0.5 * (y[1] + y[2] - y[0] - y[3]);
    let m2x = 0.5 * (x[2] + x[3] - x[0] - x[1]);
    let m2y = 0.5 * (y[2] + y[3] - y[0] - y[1]);
    (m1x * m1x + m1y * m1y).max(m2x * m2x + m2y * m2y)
}

/// Area centroid of local cell `(i, j)` at time level n (the mean of
/// its corners when the cell has collapsed or inverted).
pub fn cell_centroid(p: &Patch, i: isize, j: isize) -> [f64; 2] {
    let n = p.ext.cell_nodes(i, j);
    let xs = n.map(|k| p.node.x_0[k]);
    let ys = n.map(|k| p.node.y_0[k]);
    let c = quad_centroid(&xs, &ys);
    // A collapsed or inverted cell (the ones error messages name) has
    // no meaningful area centroid: the mean of its corners instead.
    let inside = |v: f64, q: &[f64; 4]| {
        v >= q.iter().copied().fold(f64::INFINITY, f64::min)
            && v <= q.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    };
    if inside(c[0], &xs) && inside(c[1], &ys) {
        c
    } else {
        [xs.iter().sum::<f64>() / 4.0, ys.iter().sum::<f64>() / 4.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_collapsed_cell_is_placed_among_its_corners() {
        let mut p = Patch::new(crate::boxes::IBox::new([0, 0], [1, 0]), 2, false);
        let q = p.ext.cell_nodes(0, 0);
        // A sliver: corners on a line (zero area) and a bow tie.
        for (k, [x, y]) in q
            .iter()
            .zip([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [2.0, 0.0]])
        {
            p.node.x_0[*k] = x;
            p.node.y_0[*k] = y;
        }
        assert_eq!(cell_centroid(&p, 0, 0), [1.5, 0.0]);
        for (k, [x, y]) in q
            .iter()
            .zip([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
        {
            p.node.x_0[*k] = x;
            p.node.y_0[*k] = y;
        }
        let c = cell_centroid(&p, 0, 0);
        assert!(
            (0.0..=1.0).contains(&c[0]) && (0.0..=1.0).contains(&c[1]),
            "{c:?}"
        );
        for (k, [x, y]) in q
            .iter()
            .zip([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
        {
            p.node.x_0[*k] = x;
            p.node.y_0[*k] = y;
        }
        assert_eq!(cell_centroid(&p, 0, 0), [1.0, 0.5]);
    }

    fn sample() -> ([f64; 4], [f64; 4]) {
        ([0.1, 1.3, 1.1, 0.2], [0.2, 0.1, 0.9, 1.2])
    }

    #[test]
    fn unit_square() {
        let (x, y) = ([0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 1.0, 1.0]);
        assert_eq!(quad_area(&x, &y), 1.0);
        assert_eq!(quad_length(&x, &y), 1.0);
        assert_eq!(quad_centroid(&x, &y), [0.5, 0.5]);
        assert!((quad_volume_rz(&x, &y) - 0.5).abs() < 1e-15);
        assert_eq!(corner_vectors(&x, &y)[0], [-0.5, -0.5]);
    }

    #[test]
    fn corner_vectors_are_the_area_gradient() {
        let (x, y) = sample();
        let c = corner_vectors(&x, &y);
        let h = 1e-7;
        for p in 0..4 {
            let mut xp = x;
            xp[p] += h;
            let mut yp = y;
            yp[p] += h;
            let dax = (quad_area(&xp, &y) - quad_area(&x, &y)) / h;
            let day = (quad_area(&x, &yp) - quad_area(&x, &y)) / h;
            assert!((dax - c[p][0]).abs() < 1e-6 && (day - c[p][1]).abs() < 1e-6);
        }
        // Closed surface: the corner vectors sum to zero.
        let s: [f64; 2] = c.iter().fold([0.0, 0.0], |a, v| [a[0] + v[0], a[1] + v[1]]);
        assert!(s[0].abs() < 1e-15 && s[1].abs() < 1e-15);
    }

    #[test]
    fn gradient_of_a_linear_field_is_exact() {
        let (x, y) = sample();
        let c = corner_vectors(&x, &y);
        let a = quad_area(&x, &y);
        let u: Vec<f64> = (0..4).map(|k| 0.3 + 2.0 * x[k] - 1.5 * y[k]).collect();
        let dudx: f64 = (0..4).map(|k| u[k] * c[k][0]).sum::<f64>() / a;
        let dudy: f64 = (0..4).map(|k| u[k] * c[k][1]).sum::<f64>() / a;
        assert!((dudx - 2.0).abs() < 1e-14 && (dudy + 1.5).abs() < 1e-14);
    }

    #[test]
    fn rz_volume_is_pappus() {
        // ∫ r dA = A · r_centroid (Pappus), for any quadrilateral.
        let (x, y) = sample();
        let v = quad_volume_rz(&x, &y);
        let c = quad_centroid(&x, &y);
        assert!((v - quad_area(&x, &y) * c[0]).abs() < 1e-15);
        // A rectangle r in [1, 2], z in [0, 1]: (2² − 1²)/2 = 1.5.
        let (x, y) = ([1.0, 2.0, 2.0, 1.0], [0.0, 0.0, 1.0, 1.0]);
        assert!((quad_volume_rz(&x, &y) - 1.5).abs() < 1e-15);
        let c = quad_centroid(&x, &y);
        assert!((c[0] - 1.5).abs() < 1e-15 && (c[1] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn length_of_a_flattened_cell_is_its_thickness() {
        let (x, y) = ([0.0, 10.0, 10.0, 0.0], [0.0, 0.0, 0.1, 0.1]);
        assert!((quad_length(&x, &y) - 0.1).abs() < 1e-15);
    }
}
