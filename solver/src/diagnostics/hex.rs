//! Audits and output tables of a 3D level of hexahedral blocks: field
//! maxima, the fragment count (face-connected bodies of unfailed cells), and
//! the rows of `cells.csv` and `nodes.csv` with their third index and
//! coordinate, in the level's storage order (x fastest, then y, then z)
//! whatever the blocks, so they depend neither on the blocks nor on the
//! thread count.

use super::Maxima;
use crate::amr::hex_level::HexLevel;
use crate::kernels::hex::geometry::hex_centroid;
use crate::kernels::hex::lagrange::Block;
use crate::material::failure::failed;

/// One row of a 3D `cells.csv`: `level,i,j,k,x,y,z,volume,mass,rho,p,e,eps_p,damage,failed`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellRecord3 {
    /// Level.
    pub level: usize,
    /// Cell index (i, j, k) on its level.
    pub ijk: [i64; 3],
    /// Centroid (x, y, z): ∫ x dV / V of the trilinear cell.
    pub centroid: [f64; 3],
    /// Volume.
    pub volume: f64,
    /// Mass.
    pub mass: f64,
    /// Density.
    pub rho: f64,
    /// Pressure.
    pub p: f64,
    /// Specific internal energy.
    pub e: f64,
    /// Equivalent plastic strain.
    pub eps_p: f64,
    /// Damage.
    pub damage: f64,
    /// Failed (D ≥ 1, eq. 11).
    pub failed: bool,
}

/// One row of a 3D `nodes.csv`: `i,j,k,x,y,z,u,v,w`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeRecord3 {
    /// Node index (i, j, k).
    pub ijk: [i64; 3],
    /// Position.
    pub x: [f64; 3],
    /// Velocity.
    pub u: [f64; 3],
}

/// εp and damage of storage cell `c` (zero for a fluid).
fn plastic(b: &Block, c: usize) -> (f64, f64) {
    b.stress
        .as_ref()
        .map_or((0.0, 0.0), |s| (s.eps_p[c], s.damage[c]))
}

/// Largest εp, damage, pressure and density over the interior cells of
/// the level's blocks, and the failed cells (maxima need no order; the
/// count is exact).
pub fn maxima(level: &HexLevel) -> Maxima {
    let mut m = Maxima {
        pressure: f64::NEG_INFINITY,
        ..Maxima::default()
    };
    for (_, b) in level.owned() {
        for (i, j, k) in b.interior() {
            let c = b.ext.cell(i, j, k);
            let (eps, d) = plastic(b, c);
            m.eps_p = m.eps_p.max(eps);
            m.damage = m.damage.max(d);
            m.pressure = m.pressure.max(b.cell.pressure[c]);
            m.density = m.density.max(b.cell.density[c]);
            m.failed_cells += u64::from(failed(d));
        }
    }
    m
}

/// Connected bodies of `solid` cells on an `n[0] × n[1] × n[2]` grid (x
/// fastest), face neighbours joined (union-find).
pub fn count_bodies3(n: [usize; 3], solid: &[bool]) -> u64 {
    fn find(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    let len = n[0] * n[1] * n[2];
    let mut parent: Vec<usize> = (0..len).collect();
    let mut join = |a: usize, b: usize| {
        if solid[a] && solid[b] {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
    };
    let stride = [1, n[0], n[0] * n[1]];
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let c = i + j * stride[1] + k * stride[2];
                for (d, at) in [i, j, k].into_iter().enumerate() {
                    if at + 1 < n[d] {
                        join(c, c + stride[d]);
                    }
                }
            }
        }
    }
    (0..len)
        .filter(|&c| solid[c] && find(&mut parent, c) == c)
        .count() as u64
}

/// The level's cell count per direction and the storage index there of
/// level cell `g` (x fastest).
fn level_index(level: &HexLevel) -> ([usize; 3], impl Fn([isize; 3]) -> usize) {
    let n = level.domain.cells.shape().map(|v| v as usize);
    (n, move |g: [isize; 3]| {
        g[0] as usize + n[0] * (g[1] as usize + n[1] * g[2] as usize)
    })
}

/// Fragments: face-connected bodies of the level's unfailed cells (the
/// level's blocks on this process).
pub fn fragments(level: &HexLevel) -> u64 {
    let (n, at) = level_index(level);
    let mut solid = vec![false; n[0] * n[1] * n[2]];
    for (_, b) in level.owned() {
        for (i, j, k) in b.interior() {
            solid[at(b.global([i, j, k]))] = !failed(plastic(b, b.ext.cell(i, j, k)).1);
        }
    }
    count_bodies3(n, &solid)
}

/// The rows of `cells.csv`, level 0, in the level's storage order (x
/// fastest), from the level's blocks on this process.
pub fn cell_records(level: &HexLevel) -> Vec<CellRecord3> {
    let (_, at) = level_index(level);
    let mut rows: Vec<(usize, CellRecord3)> = Vec::with_capacity(level.num_cells() as usize);
    for (_, b) in level.owned() {
        rows.extend(b.interior().map(|(i, j, k)| {
            let c = b.ext.cell(i, j, k);
            let p = b
                .ext
                .cell_nodes(i, j, k)
                .map(|m| [0, 1, 2].map(|d| b.node.x[d][m]));
            let (eps_p, damage) = plastic(b, c);
            let g = b.global([i, j, k]);
            let row = CellRecord3 {
                level: 0,
                ijk: g.map(|v| v as i64),
                centroid: hex_centroid(&p),
                volume: b.cell.volume[c],
                mass: b.mass[c],
                rho: b.cell.density[c],
                p: b.cell.pressure[c],
                e: b.cell.energy[c],
                eps_p,
                damage,
                failed: failed(damage),
            };
            (at(g), row)
        }));
    }
    rows.sort_unstable_by_key(|(k, _)| *k);
    rows.into_iter().map(|(_, r)| r).collect()
}

/// The rows of `nodes.csv`, each node once, in the level's storage order
/// (x fastest), from the level's blocks on this process.
pub fn node_records(level: &HexLevel) -> Vec<NodeRecord3> {
    let n = level.domain.cells.shape().map(|v| v as usize + 1);
    let mut rows = Vec::with_capacity(n[0] * n[1] * n[2]);
    for (_, b) in level.owned() {
        rows.extend(
            b.owned_nodes()
                .filter(|&(i, j, k)| b.counts_node(i, j, k))
                .map(|(i, j, k)| {
                    let m = b.ext.node(i, j, k);
                    let g = b.global([i, j, k]);
                    let key = g[0] as usize + n[0] * (g[1] as usize + n[1] * g[2] as usize);
                    let row = NodeRecord3 {
                        ijk: g.map(|v| v as i64),
                        x: [0, 1, 2].map(|d| b.node.x[d][m]),
                        u: [0, 1, 2].map(|d| b.node.u[d][m]),
                    };
                    (key, row)
                }),
        );
    }
    rows.sort_unstable_by_key(|(k, _)| *k);
    rows.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::BTreeSet;

    /// Bodies by flood fill: the reference the union-find is tested against.
    fn flood(n: [usize; 3], solid: &[bool]) -> u64 {
        let mut seen = BTreeSet::new();
        let mut bodies = 0;
        let idx = |p: [usize; 3]| p[0] + n[0] * (p[1] + n[1] * p[2]);
        for c in 0..solid.len() {
            if !solid[c] || seen.contains(&c) {
                continue;
            }
            bodies += 1;
            let mut stack = vec![[c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])]];
            seen.insert(c);
            while let Some(p) = stack.pop() {
                for d in 0..3 {
                    for s in [-1i64, 1] {
                        let q = p[d] as i64 + s;
                        if q < 0 || q >= n[d] as i64 {
                            continue;
                        }
                        let mut r = p;
                        r[d] = q as usize;
                        let ri = idx(r);
                        if solid[ri] && seen.insert(ri) {
                            stack.push(r);
                        }
                    }
                }
            }
        }
        bodies
    }

    #[test]
    fn two_slabs_split_by_a_failed_plane_are_two_bodies() {
        let n = [3, 4, 5];
        let solid: Vec<bool> = (0..60).map(|c| (c / 12) != 2).collect();
        assert_eq!(count_bodies3(n, &solid), 2);
        // Edge contact alone does not join: two cells touching along an edge.
        let mut diag = vec![false; 8];
        diag[0] = true;
        diag[3] = true;
        assert_eq!(count_bodies3([2, 2, 2], &diag), 2);
    }

    proptest! {
        #[test]
        fn union_find_counts_the_flood_fill_bodies(
            n in proptest::array::uniform3(1usize..6),
            bits in proptest::collection::vec(any::<bool>(), 216)
        ) {
            let solid = &bits[..n[0] * n[1] * n[2]];
            prop_assert_eq!(count_bodies3(n, solid), flood(n, solid));
        }
    }
}
