//! Storage of a 3D block: `nx × ny × nz` interior cells and `ng` ghost layers
//! on every face, x fastest, then y, then z (as the 2D patch's rows, stacked
//! in planes).
//!
//! Local indices count from the block's first interior cell: cell `(i, j, k)`
//! for `-ng <= i < nx + ng` (likewise j, k), node `(i, j, k)` for
//! `-ng <= i <= nx + ng`; node `(i, j, k)` is the lowest corner of cell
//! `(i, j, k)`.

/// Storage extent of a 3D block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Extent3 {
    /// Interior cells in x.
    pub nx: usize,
    /// Interior cells in y.
    pub ny: usize,
    /// Interior cells in z.
    pub nz: usize,
    /// Ghost layers on every face.
    pub ng: usize,
}

impl Extent3 {
    /// Cells of a storage row (x).
    #[inline]
    pub fn cell_row(&self) -> usize {
        self.nx + 2 * self.ng
    }
    /// Cells of a storage plane (x, y).
    #[inline]
    pub fn cell_plane(&self) -> usize {
        self.cell_row() * (self.ny + 2 * self.ng)
    }
    /// Nodes of a storage row.
    #[inline]
    pub fn node_row(&self) -> usize {
        self.nx + 1 + 2 * self.ng
    }
    /// Nodes of a storage plane.
    #[inline]
    pub fn node_plane(&self) -> usize {
        self.node_row() * (self.ny + 1 + 2 * self.ng)
    }
    /// Length of a cell array.
    pub fn cell_len(&self) -> usize {
        self.cell_plane() * (self.nz + 2 * self.ng)
    }
    /// Length of a node array.
    pub fn node_len(&self) -> usize {
        self.node_plane() * (self.nz + 1 + 2 * self.ng)
    }
    /// Interior cells.
    pub fn interior_cells(&self) -> usize {
        self.nx * self.ny * self.nz
    }
    /// Storage index of local cell `(i, j, k)`.
    #[inline]
    pub fn cell(&self, i: isize, j: isize, k: isize) -> usize {
        let g = self.ng as isize;
        debug_assert!(
            (-g..self.nx as isize + g).contains(&i)
                && (-g..self.ny as isize + g).contains(&j)
                && (-g..self.nz as isize + g).contains(&k),
            "cell ({i}, {j}, {k}) outside {self:?}"
        );
        ((i + g) + (j + g) * self.cell_row() as isize + (k + g) * self.cell_plane() as isize)
            as usize
    }
    /// Storage index of local node `(i, j, k)`.
    #[inline]
    pub fn node(&self, i: isize, j: isize, k: isize) -> usize {
        let g = self.ng as isize;
        debug_assert!(
            (-g..=self.nx as isize + g).contains(&i)
                && (-g..=self.ny as isize + g).contains(&j)
                && (-g..=self.nz as isize + g).contains(&k),
            "node ({i}, {j}, {k}) outside {self:?}"
        );
        ((i + g) + (j + g) * self.node_row() as isize + (k + g) * self.node_plane() as isize)
            as usize
    }
    /// Local node `(i, j, k)` of a node storage index.
    #[inline]
    pub fn node_ijk(&self, n: usize) -> (isize, isize, isize) {
        let (r, p) = (self.node_row(), self.node_plane());
        let g = self.ng as isize;
        (
            (n % r) as isize - g,
            ((n % p) / r) as isize - g,
            (n / p) as isize - g,
        )
    }
    /// Local cell `(i, j, k)` of a cell storage index.
    #[inline]
    pub fn cell_ijk(&self, c: usize) -> (isize, isize, isize) {
        let (r, p) = (self.cell_row(), self.cell_plane());
        let g = self.ng as isize;
        (
            (c % r) as isize - g,
            ((c % p) / r) as isize - g,
            (c / p) as isize - g,
        )
    }
    /// Storage indices of the eight nodes of local cell `(i, j, k)` in corner
    /// order: corner `a` is node `(i + a₀, j + a₁, k + a₂)` with `a = a₀ + 2a₁
    /// + 4a₂` (the order of [`super::geometry`]).
    #[inline]
    pub fn cell_nodes(&self, i: isize, j: isize, k: isize) -> [usize; 8] {
        let n = self.node(i, j, k);
        let (r, p) = (self.node_row(), self.node_plane());
        [
            n,
            n + 1,
            n + r,
            n + r + 1,
            n + p,
            n + p + 1,
            n + p + r,
            n + p + r + 1,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_are_a_bijection_onto_storage() {
        let e = Extent3 {
            nx: 3,
            ny: 2,
            nz: 4,
            ng: 2,
        };
        let g = e.ng as isize;
        let mut seen = vec![false; e.node_len()];
        for k in -g..=e.nz as isize + g {
            for j in -g..=e.ny as isize + g {
                for i in -g..=e.nx as isize + g {
                    let n = e.node(i, j, k);
                    assert!(!seen[n]);
                    seen[n] = true;
                    assert_eq!(e.node_ijk(n), (i, j, k));
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        let mut seen = vec![false; e.cell_len()];
        for k in -g..e.nz as isize + g {
            for j in -g..e.ny as isize + g {
                for i in -g..e.nx as isize + g {
                    let c = e.cell(i, j, k);
                    assert!(!seen[c]);
                    seen[c] = true;
                    assert_eq!(e.cell_ijk(c), (i, j, k));
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        let nodes = e.cell_nodes(1, 0, 2);
        for (a, &n) in nodes.iter().enumerate() {
            let (di, dj, dk) = ((a & 1) as isize, ((a >> 1) & 1) as isize, (a >> 2) as isize);
            assert_eq!(e.node_ijk(n), (1 + di, dj, 2 + dk));
        }
    }
}
