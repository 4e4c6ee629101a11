//! Audits and output tables of a 3D level of hexahedral blocks: field
//! maxima, the fragment count (face-connected bodies of unfailed cells), and
//! the rows of `cells.csv` and `nodes.csv` with their third index and
//! coordinate, in the level's storage order (x fastest, then y, then z)
//! whatever the blocks, so they depend neither on the blocks nor on the
//! rank or thread count (every rank gets the whole table).

use super::Maxima;
use crate::amr::hex_level::HexLevel;
use crate::boxes::IBox;
use crate::comm::all_gather;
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
/// the level's blocks on every rank, and the failed cells (maxima need no
/// order; the count is exact).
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
    let comm = level.comm();
    if comm.size() == 1 {
        return m;
    }
    let part = ([m.eps_p, m.damage, m.pressure, m.density], m.failed_cells);
    all_gather(comm, &[part]).into_iter().fold(
        Maxima {
            pressure: f64::NEG_INFINITY,
            ..Maxima::default()
        },
        |a, (v, n)| Maxima {
            eps_p: a.eps_p.max(v[0]),
            damage: a.damage.max(v[1]),
            pressure: a.pressure.max(v[2]),
            density: a.density.max(v[3]),
            failed_cells: a.failed_cells + n,
        },
    )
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

/// Fragments: face-connected bodies of the level's unfailed cells.
pub fn fragments(level: &HexLevel) -> u64 {
    let n = level.domain.cells.shape().map(|v| v as usize);
    let solid: Vec<bool> = level
        .gather_cells(|b, c| [f64::from(u8::from(!failed(plastic(b, c).1)))])
        .into_iter()
        .map(|[s]| s == 1.0)
        .collect();
    count_bodies3(n, &solid)
}

/// The rows of `cells.csv`, level 0, in the level's storage order (x
/// fastest), on every rank.
pub fn cell_records(level: &HexLevel) -> Vec<CellRecord3> {
    let n = level.domain.cells.shape();
    let values = level.gather_cells(|b, c| {
        let (i, j, k) = b.ext.cell_ijk(c);
        let p = b
            .ext
            .cell_nodes(i, j, k)
            .map(|m| [0, 1, 2].map(|d| b.node.x[d][m]));
        let x = hex_centroid(&p);
        let (eps_p, damage) = plastic(b, c);
        [
            x[0],
            x[1],
            x[2],
            b.cell.volume[c],
            b.mass[c],
            b.cell.density[c],
            b.cell.pressure[c],
            b.cell.energy[c],
            eps_p,
            damage,
        ]
    });
    IBox::new([0; 3], n.map(|v| v - 1))
        .iter()
        .zip(values)
        .map(|(g, v)| CellRecord3 {
            level: 0,
            ijk: g,
            centroid: [v[0], v[1], v[2]],
            volume: v[3],
            mass: v[4],
            rho: v[5],
            p: v[6],
            e: v[7],
            eps_p: v[8],
            damage: v[9],
            failed: failed(v[9]),
        })
        .collect()
}

/// The rows of `nodes.csv`, each node once, in the level's storage order
/// (x fastest), on every rank.
pub fn node_records(level: &HexLevel) -> Vec<NodeRecord3> {
    let n = level.domain.cells.shape();
    let values = level.gather_nodes(|b, m| {
        let (x, u) = (&b.node.x, &b.node.u);
        [x[0][m], x[1][m], x[2][m], u[0][m], u[1][m], u[2][m]]
    });
    IBox::new([0; 3], n)
        .iter()
        .zip(values)
        .map(|(g, v)| NodeRecord3 {
            ijk: g,
            x: [v[0], v[1], v[2]],
            u: [v[3], v[4], v[5]],
        })
        .collect()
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
