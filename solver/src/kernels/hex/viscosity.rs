//! Monotonic edge viscosity on the twelve edges of a hexahedron (paper §3,
//! "monotonic artificial viscosity [9]"; Caramana, Shashkov & Whalen,
//! J. Comput. Phys. 144 (1998) 70–97, with Christensen's limiter) — the
//! three-dimensional form of [`crate::kernels::quad::lagrange::viscosity`].
//!
//! An edge (a, b) along direction d with velocity jump Δu = u_b − u_a is
//! compressing when Δu·Δx < 0; it then carries
//! q_e = ρ (1 − ψ)(c₂ |Δu| + c₁ c) |Δu| with Christensen's ψ from the jumps
//! of the edges before and after it on the same grid line, and equal and
//! opposite forces q_e |S| Δu/|Δu| on its nodes. |S| is the area of the
//! edge's median surface in the cell (the quadrilateral through the edge's
//! midpoint, the two face centres beside it and the cell centre), taken as a
//! quarter of the cell's mid-section across d (exact for parallelepipeds;
//! the quadrilateral's rule is half its median). The forces do work
//! −Σ q_e |S| |Δu| ≤ 0, which the compatible energy update returns as heat.

use crate::kernels::quad::lagrange::viscosity::ViscosityCoefficients;

/// A node's position and velocity (x, y, z, u, v, w).
pub type NodeValues3 = [f64; 6];

/// Lengths below this count as this (a degenerate neighbour edge).
const MIN_LENGTH: f64 = 1e-150;

/// The limited jump of one edge: weight 1 − ψ (0 off compression or for a
/// linear field), |Δu| and Δu.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EdgeJump3 {
    /// 1 − ψ where the edge carries viscosity, else 0.
    pub w: f64,
    /// |Δu|.
    pub du: f64,
    /// Δu.
    pub d: [f64; 3],
}

#[inline(always)]
fn len(p: &NodeValues3, q: &NodeValues3) -> f64 {
    let (a, b, c) = (q[0] - p[0], q[1] - p[1], q[2] - p[2]);
    (a * a + b * b + c * c).sqrt()
}

impl EdgeJump3 {
    /// The jump of edge (a, b) given the node `l` before a and `r` after b
    /// on the same grid line. Christensen's ratios
    /// r = (Δu_nb·Δu) |Δx| / (|Δx_nb| |Δu|²) enter the positively
    /// homogeneous limiter ψ = max(0, min(½(r_L + r_R), 2r_L, 2r_R, 1)).
    #[inline(always)]
    pub fn new(a: &NodeValues3, b: &NodeValues3, l: &NodeValues3, r: &NodeValues3) -> Self {
        let d = [b[3] - a[3], b[4] - a[4], b[5] - a[5]];
        let dx = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let compressing =
            !(d[0] * dx[0] + d[1] * dx[1] + d[2] * dx[2] >= 0.0) && dd > f64::MIN_POSITIVE;
        let le = len(a, b);
        let ll = len(l, a).max(MIN_LENGTH);
        let lr = len(b, r).max(MIN_LENGTH);
        let dl = [a[3] - l[3], a[4] - l[4], a[5] - l[5]];
        let dr = [r[3] - b[3], r[4] - b[4], r[5] - b[5]];
        let rl = (dl[0] * d[0] + dl[1] * d[1] + dl[2] * d[2]) * le * lr;
        let rr = (dr[0] * d[0] + dr[1] * d[1] + dr[2] * d[2]) * le * ll;
        let s = dd * ll * lr;
        let psi_s = (0.5 * (rl + rr))
            .min(2.0 * rl)
            .min(2.0 * rr)
            .max(0.0)
            .min(s);
        let psi = if s > 0.0 { psi_s / s } else { 1.0 };
        let on = compressing && !(psi >= 1.0);
        Self {
            w: if on { 1.0 - psi } else { 0.0 },
            du: dd.sqrt(),
            d,
        }
    }
}

/// The twelve edges of a cell as corner pairs (a, b), four per direction
/// d = m / 4, each from the corner with offset 0 along d to the one with 1.
pub const EDGES: [(usize, usize); 12] = {
    let mut e = [(0, 0); 12];
    let mut m = 0;
    let mut d = 0;
    while d < 3 {
        let bit = 1 << d;
        let mut a = 0;
        while a < 8 {
            if a & bit == 0 {
                e[m] = (a, a | bit);
                m += 1;
            }
            a += 1;
        }
        d += 1;
    }
    e
};

/// Edge-viscosity corner forces of one cell and its largest edge q, from
/// the jumps of its twelve edges (order of [`EDGES`]), the areas of its
/// three mid-sections `sections` (|S_d|), its density and sound speed.
#[inline(always)]
pub fn cell_viscosity(
    edges: &[EdgeJump3; 12],
    sections: [f64; 3],
    rho: f64,
    cs: f64,
    k: &ViscosityCoefficients,
) -> ([[f64; 3]; 8], f64) {
    let mut out = [[0.0; 3]; 8];
    let mut qmax: f64 = 0.0;
    let linear = k.linear * cs;
    for (m, (e, &(a, b))) in edges.iter().zip(&EDGES).enumerate() {
        let on = e.w != 0.0;
        let t = rho * e.w * (k.quadratic * e.du + linear);
        qmax = qmax.max(if on { t * e.du } else { 0.0 });
        let f = if on { t * 0.25 * sections[m / 4] } else { 0.0 };
        for d in 0..3 {
            out[a][d] += f * e.d[d];
            out[b][d] -= f * e.d[d];
        }
    }
    (out, qmax)
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: ViscosityCoefficients = ViscosityCoefficients {
        linear: 0.5,
        quadratic: 1.0,
    };

    /// The forces on the unit cube cell with lowest node (1, 0, 0) of a mesh
    /// of unit cubes whose nodes move with u(i) along x.
    fn cube_q(u: impl Fn(isize) -> f64) -> ([[f64; 3]; 8], f64) {
        let node = |i: isize, j: isize, k: isize| [i as f64, j as f64, k as f64, u(i), 0.0, 0.0];
        let at = |a: usize, di: isize| {
            node(
                1 + (a & 1) as isize + di,
                ((a >> 1) & 1) as isize,
                (a >> 2) as isize,
            )
        };
        let edges: [EdgeJump3; 12] = std::array::from_fn(|m| {
            let (a, b) = EDGES[m];
            let d = m / 4;
            let step = |c: usize, s: isize| {
                let mut n = at(c, 0);
                n[d] += s as f64;
                if d == 0 {
                    n = at(c, s);
                }
                n
            };
            EdgeJump3::new(&at(a, 0), &at(b, 0), &step(a, -1), &step(b, 1))
        });
        cell_viscosity(&edges, [1.0; 3], 1.0, 1.0, &K)
    }

    #[test]
    fn linear_and_expanding_fields_carry_none() {
        let (f, q) = cube_q(|i| -0.1 * i as f64);
        assert_eq!(q, 0.0);
        assert!(f.iter().flatten().all(|&x| x == 0.0));
        let (f, q) = cube_q(|i| if i >= 2 { 0.1 } else { 0.0 });
        assert_eq!(q, 0.0, "expansion");
        assert!(f.iter().flatten().all(|&x| x == 0.0));
    }

    #[test]
    fn a_shock_is_resisted_with_the_one_dimensional_pressure() {
        // Nodes left of the cell move right at 1, the rest rest: the cell's
        // four x-edges compress with |Δu| = 1, ψ = 0 (no jump beside them).
        let (f, q) = cube_q(|i| if i <= 1 { 1.0 } else { 0.0 });
        // q = ρ (c₂ |Δu| + c₁ c) |Δu| = 1.5.
        assert!((q - 1.5).abs() < 1e-15);
        // Total force on the cell's left face: −q × area 1, as in 1D.
        let left: f64 = (0..8).filter(|a| a & 1 == 0).map(|a| f[a][0]).sum();
        assert!((left + 1.5).abs() < 1e-15, "{left}");
        let right: f64 = (0..8).filter(|a| a & 1 == 1).map(|a| f[a][0]).sum();
        assert!((right - 1.5).abs() < 1e-15);
        assert!(f.iter().all(|g| g[1] == 0.0 && g[2] == 0.0));
    }
}
