//! Hexahedral geometry on the staggered mesh (paper §3, steps 5 and 14, in
//! 3D): exact volumes of trilinear hexahedra, corner vectors, mid-sections,
//! the characteristic length, and corner Jacobians for mesh validation.
//!
//! A cell's corners are numbered by their logical offsets: corner
//! `a = a₀ + 2a₁ + 4a₂` sits at `(i + a₀, j + a₁, k + a₂)`. The cell is the
//! trilinear image X(ξ) = Σ_a N_a(ξ) x_a of the unit cube. Its volume
//! V = ∫ det ∂X/∂ξ dξ is a cubic form in the corner positions,
//!
//!   V = Σ_{a,b,c} C_abc x_a y_b z_c,  C_abc = ∫ det[∇N_a; ∇N_b; ∇N_c] dξ,
//!
//! with C totally antisymmetric and every entry 0 or ±1/12 (24 independent
//! triples). Its gradient, the corner vector B_a = ∂V/∂x_a, is then a sum of
//! cross products, B_a = Σ_{b<c} C_abc x_b × x_c, which depends only on
//! differences of positions; these are the Flanagan–Belytschko (1981)
//! uniform-strain vectors, the 3D counterpart of the quadrilateral's corner
//! vectors: Σ_a B_a = 0 and Σ_a x_a ⊗ B_a = V I, so for any velocity field
//! linear over the cell, V ∂u_i/∂x_j = Σ_a u_{a,i} B_{a,j} exactly (the
//! divergence theorem over the hexahedron, Fig. 1b in 3D), and the corner
//! forces −σ·B_a do work −V σ : ∇u.

use nalgebra::{Matrix3, Vector3};

/// The eight corner positions of a cell, in corner order.
pub type Hex = [[f64; 3]; 8];

/// Nonzero C_abc·12 with b < c, per corner a: `(b, c, ±1)`. Generated from
/// the integral above with exact rational arithmetic; the test
/// `corner_vectors_are_the_gradient_of_the_gauss_volume` checks the table
/// against Gauss quadrature of the Jacobian.
const TERMS: [[(usize, usize, f64); 9]; 8] = [
    [
        (1, 2, -1.),
        (1, 3, -1.),
        (1, 4, 1.),
        (1, 5, 1.),
        (2, 3, 1.),
        (2, 4, -1.),
        (2, 6, -1.),
        (4, 5, -1.),
        (4, 6, 1.),
    ],
    [
        (0, 2, 1.),
        (0, 3, 1.),
        (0, 4, -1.),
        (0, 5, -1.),
        (2, 3, 1.),
        (3, 5, 1.),
        (3, 7, 1.),
        (4, 5, -1.),
        (5, 7, -1.),
    ],
    [
        (0, 1, -1.),
        (0, 3, -1.),
        (0, 4, 1.),
        (0, 6, 1.),
        (1, 3, -1.),
        (3, 6, -1.),
        (3, 7, -1.),
        (4, 6, 1.),
        (6, 7, 1.),
    ],
    [
        (0, 1, -1.),
        (0, 2, 1.),
        (1, 2, 1.),
        (1, 5, -1.),
        (1, 7, -1.),
        (2, 6, 1.),
        (2, 7, 1.),
        (5, 7, -1.),
        (6, 7, 1.),
    ],
    [
        (0, 1, 1.),
        (0, 2, -1.),
        (0, 5, 1.),
        (0, 6, -1.),
        (1, 5, 1.),
        (2, 6, -1.),
        (5, 6, 1.),
        (5, 7, 1.),
        (6, 7, -1.),
    ],
    [
        (0, 1, 1.),
        (0, 4, -1.),
        (1, 3, 1.),
        (1, 4, -1.),
        (1, 7, 1.),
        (3, 7, 1.),
        (4, 6, -1.),
        (4, 7, -1.),
        (6, 7, -1.),
    ],
    [
        (0, 2, -1.),
        (0, 4, 1.),
        (2, 3, -1.),
        (2, 4, 1.),
        (2, 7, -1.),
        (3, 7, -1.),
        (4, 5, 1.),
        (4, 7, 1.),
        (5, 7, 1.),
    ],
    [
        (1, 3, 1.),
        (1, 5, -1.),
        (2, 3, -1.),
        (2, 6, 1.),
        (3, 5, -1.),
        (3, 6, 1.),
        (4, 5, 1.),
        (4, 6, -1.),
        (5, 6, -1.),
    ],
];

#[inline(always)]
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Index of the pair (b, c), 1 ≤ b < c ≤ 7, among the 21 such pairs.
const fn pair(b: usize, c: usize) -> usize {
    // Pairs ordered (1,2), (1,3), ..., (1,7), (2,3), ...: those starting
    // below b come first.
    let before = (b - 1) * (14 - b) / 2;
    before + (c - b - 1)
}

/// Each corner's terms as (pair index, ±1): 12 B_a = Σ ±w_pair
/// with w the cross products q_b × q_c of the positions relative to corner
/// 0 (terms with corner 0 vanish and point at slot 21, which holds zero).
const PLAN: [[(usize, f64); 9]; 8] = {
    let mut plan = [[(21, 0.0); 9]; 8];
    let mut a = 0;
    while a < 8 {
        let mut k = 0;
        while k < 9 {
            let (b, c, s) = TERMS[a][k];
            if b != 0 {
                plan[a][k] = (pair(b, c), s);
            }
            k += 1;
        }
        a += 1;
    }
    plan
};

/// The triples (a, b, c), 1 ≤ a < b < c, of the volume form with their
/// sign 12 C_abc: V = Σ C_abc q_a · (q_b × q_c) over them (the triples with
/// corner 0 vanish). The twelfth is taken once at the end, so a box's
/// corner vectors and volume come out exact.
const TRIPLES: [(usize, usize, f64); 15] = {
    let mut t = [(0, 0, 0.0); 15];
    let mut m = 0;
    let mut a = 1;
    while a < 8 {
        let mut k = 0;
        while k < 9 {
            let (b, c, s) = TERMS[a][k];
            if b > a {
                t[m] = (a, pair(b, c), s);
                m += 1;
            }
            k += 1;
        }
        a += 1;
    }
    assert!(m == 15);
    t
};

/// Positions relative to corner 0 and the 21 cross products q_b × q_c
/// (slot 21 zero).
#[inline(always)]
fn crosses(p: &Hex) -> ([[f64; 3]; 8], [[f64; 3]; 22]) {
    let mut q = [[0.0; 3]; 8];
    for a in 1..8 {
        q[a] = sub(p[a], p[0]);
    }
    let mut w = [[0.0; 3]; 22];
    for b in 1..8 {
        for c in b + 1..8 {
            w[pair(b, c)] = cross(q[b], q[c]);
        }
    }
    (q, w)
}

/// Corner vectors B_a = ∂V/∂x_a and the exact volume of a trilinear
/// hexahedron, from the positions relative to corner 0 (so the result has
/// the round-off of the cell's size, not of its distance from the origin).
#[inline(always)]
pub fn corner_vectors(p: &Hex) -> ([[f64; 3]; 8], f64) {
    let (q, w) = crosses(p);
    let mut b = [[0.0; 3]; 8];
    for (a, plan) in PLAN.iter().enumerate() {
        let mut s = [0.0; 3];
        for &(k, c) in plan {
            s[0] += c * w[k][0];
            s[1] += c * w[k][1];
            s[2] += c * w[k][2];
        }
        b[a] = [s[0] / 12.0, s[1] / 12.0, s[2] / 12.0];
    }
    // Euler's theorem for the cubic form: 3V = Σ_a q_a · B_a.
    let mut v = 0.0;
    for a in 1..8 {
        v += dot(q[a], b[a]);
    }
    (b, v / 3.0)
}

/// Exact volume of a trilinear hexahedron: the volume form's fifteen
/// triple products of positions relative to corner 0 (a third of the work
/// of [`corner_vectors`]).
#[inline(always)]
pub fn hex_volume(p: &Hex) -> f64 {
    let (q, w) = crosses(p);
    let mut v = 0.0;
    for &(a, k, c) in &TRIPLES {
        v += c * dot(q[a], w[k]);
    }
    v / 12.0
}

/// Vector areas of the three mid-sections ξ = ½, η = ½, ζ = ½ (the
/// bilinear surfaces through the midpoints of the four edges of one
/// direction), each the half cross product of its diagonals.
#[inline(always)]
pub fn mid_sections(p: &Hex) -> [[f64; 3]; 3] {
    let mid = |a: usize, b: usize| {
        [
            0.5 * (p[a][0] + p[b][0]),
            0.5 * (p[a][1] + p[b][1]),
            0.5 * (p[a][2] + p[b][2]),
        ]
    };
    let mut s = [[0.0; 3]; 3];
    for (d, sd) in s.iter_mut().enumerate() {
        let e = 1 << d;
        // The other two directions, in right-handed order after d.
        let (f, g) = (1 << ((d + 1) % 3), 1 << ((d + 2) % 3));
        // Midpoints of the four d-edges at the corners (0,0), (1,0), (1,1),
        // (0,1) of the (f, g) face, counter-clockwise about +d.
        let m00 = mid(0, e);
        let m10 = mid(f, f | e);
        let m11 = mid(f | g, f | g | e);
        let m01 = mid(g, g | e);
        let c = cross(sub(m11, m00), sub(m01, m10));
        *sd = [0.5 * c[0], 0.5 * c[1], 0.5 * c[2]];
    }
    s
}

/// Square of the largest mid-section area: V / √(that) is the
/// characteristic length of the time step (the side of a cube, the
/// thickness of a flat cell; the 3D counterpart of the quadrilateral's area
/// over its longer median).
#[inline(always)]
pub fn largest_section2(p: &Hex) -> f64 {
    let s = mid_sections(p);
    dot(s[0], s[0]).max(dot(s[1], s[1])).max(dot(s[2], s[2]))
}

/// Characteristic length of the time step, V over the largest mid-section
/// area.
pub fn char_length(p: &Hex) -> f64 {
    hex_volume(p) / largest_section2(p).sqrt()
}

/// Determinant of the Jacobian at each corner: the triple product of the
/// three edges leaving the corner, each oriented along +ξ, +η, +ζ. All
/// positive for a valid (untangled, convex-cornered) hexahedron; used to
/// check meshes at setup.
pub fn corner_jacobians(p: &Hex) -> [f64; 8] {
    let mut out = [0.0; 8];
    for (a, o) in out.iter_mut().enumerate() {
        let col = |d: usize| {
            let b = a ^ (1 << d);
            let sign = if a & (1 << d) == 0 { 1.0 } else { -1.0 };
            let e = sub(p[b], p[a]);
            Vector3::new(sign * e[0], sign * e[1], sign * e[2])
        };
        *o = Matrix3::from_columns(&[col(0), col(1), col(2)]).determinant();
    }
    out
}

/// The velocity gradient of a cell, ∂u_i/∂x_j = (1/V) Σ_a u_{a,i} B_{a,j}
/// (eq. 5 in 3D, the Flanagan–Belytschko mean gradient), exact for fields
/// linear over the cell.
#[inline(always)]
pub fn velocity_gradient(b: &[[f64; 3]; 8], v: f64, u: &[[f64; 3]; 8]) -> [[f64; 3]; 3] {
    let mut g = [[0.0; 3]; 3];
    for a in 0..8 {
        for i in 0..3 {
            for j in 0..3 {
                g[i][j] += u[a][i] * b[a][j];
            }
        }
    }
    let inv = 1.0 / v;
    g.map(|r| r.map(|x| x * inv))
}

/// The centroid of a trilinear hexahedron, ∫ x dV / V, by 2×2×2 Gauss
/// quadrature in the reference cube (exact: x det J has degree ≤ 3 in each
/// reference coordinate). For output (`cells.csv`), not for the step.
pub fn hex_centroid(p: &Hex) -> [f64; 3] {
    let g = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
    let mut v = 0.0;
    let mut m = Vector3::zeros();
    for &z in &g {
        for &y in &g {
            for &x in &g {
                let xi = [x, y, z];
                let mut j = Matrix3::zeros();
                let mut pos = Vector3::zeros();
                for (a, q) in p.iter().enumerate() {
                    let o = [a & 1, (a >> 1) & 1, a >> 2];
                    let l = |d: usize| if o[d] == 1 { xi[d] } else { 1.0 - xi[d] };
                    let s = |d: usize| if o[d] == 1 { 1.0 } else { -1.0 };
                    let dn =
                        Vector3::new(s(0) * l(1) * l(2), l(0) * s(1) * l(2), l(0) * l(1) * s(2));
                    let q = Vector3::from(*q);
                    j += q * dn.transpose();
                    pos += q * (l(0) * l(1) * l(2));
                }
                let det = j.determinant();
                v += det;
                m += pos * det;
            }
        }
    }
    (m / v).into()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use proptest::prelude::*;

    /// Corner `a`'s logical offsets.
    fn offsets(a: usize) -> [f64; 3] {
        [(a & 1) as f64, ((a >> 1) & 1) as f64, (a >> 2) as f64]
    }

    /// Volume and its gradient by 2×2×2 Gauss quadrature of det J (exact:
    /// det J has degree ≤ 2 in each reference coordinate) — the reference
    /// the closed form is tested against.
    pub(crate) fn gauss(p: &Hex) -> (f64, [[f64; 3]; 8]) {
        let g = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
        let mut v = 0.0;
        let mut grad = [[0.0; 3]; 8];
        for &z in &g {
            for &y in &g {
                for &x in &g {
                    let xi = [x, y, z];
                    // ∇_ξ N_a.
                    let dn: Vec<Vector3<f64>> = (0..8)
                        .map(|a| {
                            let o = offsets(a);
                            let l = |d: usize| if o[d] == 1.0 { xi[d] } else { 1.0 - xi[d] };
                            let s = |d: usize| if o[d] == 1.0 { 1.0 } else { -1.0 };
                            Vector3::new(s(0) * l(1) * l(2), l(0) * s(1) * l(2), l(0) * l(1) * s(2))
                        })
                        .collect();
                    let mut j = Matrix3::zeros();
                    for a in 0..8 {
                        j += Vector3::from(p[a]) * dn[a].transpose();
                    }
                    let det = j.determinant();
                    v += det / 8.0;
                    // ∂det/∂x_a = det · J⁻ᵀ ∇_ξ N_a.
                    let jinv_t = j.try_inverse().unwrap().transpose();
                    for a in 0..8 {
                        let d = jinv_t * dn[a] * (det / 8.0);
                        for k in 0..3 {
                            grad[a][k] += d[k];
                        }
                    }
                }
            }
        }
        (v, grad)
    }

    /// A unit cube's corners mapped through `f`.
    pub(crate) fn mapped(f: impl Fn([f64; 3]) -> [f64; 3]) -> Hex {
        std::array::from_fn(|a| f(offsets(a)))
    }

    /// A distorted hexahedron: the cube with each corner moved by `d`.
    fn distorted(d: &[f64]) -> Hex {
        std::array::from_fn(|a| {
            let o = offsets(a);
            [
                0.3 + 1.1 * o[0] + 0.2 * o[1] + d[3 * a],
                -0.4 + 0.9 * o[1] + 0.1 * o[2] + d[3 * a + 1],
                2.0 + 1.3 * o[2] - 0.1 * o[0] + d[3 * a + 2],
            ]
        })
    }

    #[test]
    fn boxes_and_affine_images_have_their_exact_volume() {
        let b = mapped(|o| [2.0 * o[0], 3.0 * o[1], 0.5 * o[2]]);
        assert!((hex_volume(&b) - 3.0).abs() < 1e-15);
        // An affine map scales the volume by its determinant.
        let m = Matrix3::new(1.0, 0.3, -0.2, 0.1, 0.9, 0.4, -0.3, 0.2, 1.2);
        let t = Vector3::new(7.0, -3.0, 11.0);
        let a = mapped(|o| (m * Vector3::from(o) + t).into());
        assert!((hex_volume(&a) - m.determinant()).abs() < 1e-14);
        // The corner vectors of a box are quarter face areas, outward.
        let (cv, _) = corner_vectors(&b);
        for (a, c) in cv.iter().enumerate() {
            let s = offsets(a).map(|o| 2.0 * o - 1.0);
            let want = [s[0] * 1.5 / 4.0, s[1] * 1.0 / 4.0, s[2] * 6.0 / 4.0];
            for d in 0..3 {
                assert!((c[d] - want[d]).abs() < 1e-15, "{a} {c:?} {want:?}");
            }
        }
        assert!((char_length(&b) - 0.5).abs() < 1e-15);
        assert!(
            corner_jacobians(&a)
                .iter()
                .all(|&j| (j - m.determinant()).abs() < 1e-14)
        );
    }

    #[test]
    fn a_tangled_cell_has_a_negative_corner_jacobian() {
        let mut p = mapped(|o| o);
        p[7] = [0.2, 0.2, 0.2];
        assert!(corner_jacobians(&p).iter().any(|&j| j < 0.0));
    }

    /// ∫ x dV / V by an n-point Gauss rule per direction.
    fn centroid_by(p: &Hex, pts: &[(f64, f64)]) -> [f64; 3] {
        let (mut v, mut m) = (0.0, [0.0; 3]);
        for &(z, wz) in pts {
            for &(y, wy) in pts {
                for &(x, wx) in pts {
                    let xi = [x, y, z];
                    let mut j = Matrix3::zeros();
                    let mut pos = [0.0; 3];
                    for a in 0..8 {
                        let o = offsets(a);
                        let l = |d: usize| if o[d] == 1.0 { xi[d] } else { 1.0 - xi[d] };
                        let s = |d: usize| if o[d] == 1.0 { 1.0 } else { -1.0 };
                        let dn = Vector3::new(
                            s(0) * l(1) * l(2),
                            l(0) * s(1) * l(2),
                            l(0) * l(1) * s(2),
                        );
                        j += Vector3::from(p[a]) * dn.transpose();
                        for d in 0..3 {
                            pos[d] += p[a][d] * l(0) * l(1) * l(2);
                        }
                    }
                    let w = wx * wy * wz * j.determinant();
                    v += w;
                    for d in 0..3 {
                        m[d] += w * pos[d];
                    }
                }
            }
        }
        m.map(|x| x / v)
    }

    #[test]
    fn a_box_centroid_is_its_centre() {
        let b = mapped(|o| [1.0 + 2.0 * o[0], -3.0 + 3.0 * o[1], 0.5 * o[2]]);
        let c = hex_centroid(&b);
        let want = [2.0, -1.5, 0.25];
        for d in 0..3 {
            assert!((c[d] - want[d]).abs() < 1e-15, "{c:?}");
        }
    }

    proptest! {
        #[test]
        fn corner_vectors_are_the_gradient_of_the_gauss_volume(
            d in proptest::collection::vec(-0.2f64..0.2, 24)
        ) {
            let p = distorted(&d);
            let (cv, v) = corner_vectors(&p);
            let (vg, grad) = gauss(&p);
            prop_assert!((v - vg).abs() < 1e-13 * vg.abs(), "{v} vs {vg}");
            let v3 = hex_volume(&p);
            prop_assert!((v3 - vg).abs() < 1e-13 * vg.abs(), "{v3} vs {vg}");
            for a in 0..8 {
                for i in 0..3 {
                    prop_assert!((cv[a][i] - grad[a][i]).abs() < 1e-13, "{a} {i} {cv:?} {grad:?}");
                }
            }
        }

        #[test]
        fn the_centroid_is_the_three_point_gauss_centroid(
            d in proptest::collection::vec(-0.2f64..0.2, 24)
        ) {
            // A three-point rule is exact to degree 5: the reference.
            let r = (0.6f64).sqrt() / 2.0;
            let pts = [(0.5 - r, 5.0 / 18.0), (0.5, 8.0 / 18.0), (0.5 + r, 5.0 / 18.0)];
            let p = distorted(&d);
            let (c, want) = (hex_centroid(&p), centroid_by(&p, &pts));
            for k in 0..3 {
                prop_assert!((c[k] - want[k]).abs() < 1e-13, "{c:?} vs {want:?}");
            }
        }

        #[test]
        fn the_mean_gradient_is_exact_for_linear_fields(
            d in proptest::collection::vec(-0.2f64..0.2, 24),
            g in proptest::collection::vec(-1.0f64..1.0, 12)
        ) {
            let p = distorted(&d);
            let (cv, v) = corner_vectors(&p);
            let u: [[f64; 3]; 8] = std::array::from_fn(|a| {
                std::array::from_fn(|i| g[9 + i] + (0..3).map(|j| g[3 * i + j] * p[a][j]).sum::<f64>())
            });
            let grad = velocity_gradient(&cv, v, &u);
            for i in 0..3 {
                for j in 0..3 {
                    prop_assert!((grad[i][j] - g[3 * i + j]).abs() < 1e-12);
                }
            }
            // Σ_a B_a = 0 (a rigid translation does no work).
            for i in 0..3 {
                prop_assert!((0..8).map(|a| cv[a][i]).sum::<f64>().abs() < 1e-14);
            }
        }
    }
}
