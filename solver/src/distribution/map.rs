//! Who owns which patch of a level: a [`DistributionMap`] gives every patch
//! (box) of a level one rank. Every rank holds the same map (like the box
//! array), so every rank knows where to send what. The default balance is
//! the greedy knapsack of SAMRAI and AMReX: boxes by decreasing cell count,
//! each to the least loaded rank.

/// The owning rank of each patch of a level.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DistributionMap {
    owner: Vec<u32>,
    ranks: usize,
}

impl DistributionMap {
    /// Every one of `n` patches on rank 0 (one process).
    pub fn single(n: usize) -> Self {
        Self {
            owner: vec![0; n],
            ranks: 1,
        }
    }

    /// Patch `k` on rank `k mod ranks`.
    pub fn round_robin(n: usize, ranks: usize) -> Self {
        let ranks = ranks.max(1);
        Self {
            owner: (0..n).map(|k| (k % ranks) as u32).collect(),
            ranks,
        }
    }

    /// Balance by cell count: patches by decreasing `cells` (ties: the lower
    /// patch first), each to the rank with the fewest cells so far (ties: the
    /// lower rank). The largest load is then at most the mean plus the
    /// largest patch.
    pub fn by_cells(cells: &[u64], ranks: usize) -> Self {
        let ranks = ranks.max(1);
        let mut order: Vec<usize> = (0..cells.len()).collect();
        order.sort_by(|&a, &b| cells[b].cmp(&cells[a]).then(a.cmp(&b)));
        let mut load = vec![0u64; ranks];
        let mut owner = vec![0u32; cells.len()];
        for k in order {
            let r = (0..ranks).min_by_key(|&r| (load[r], r)).unwrap_or(0);
            owner[k] = r as u32;
            load[r] += cells[k];
        }
        Self { owner, ranks }
    }

    /// Number of patches.
    pub fn len(&self) -> usize {
        self.owner.len()
    }

    /// Whether the level has no patches.
    pub fn is_empty(&self) -> bool {
        self.owner.is_empty()
    }

    /// Number of ranks the map spreads over.
    pub fn ranks(&self) -> usize {
        self.ranks
    }

    /// The rank that owns patch `k`.
    #[inline]
    pub fn owner(&self, k: usize) -> usize {
        self.owner[k] as usize
    }

    /// Whether `rank` owns patch `k`.
    #[inline]
    pub fn owns(&self, rank: usize, k: usize) -> bool {
        self.owner[k] as usize == rank
    }

    /// The patches `rank` owns, in order.
    pub fn owned(&self, rank: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.owner.len()).filter(move |&k| self.owns(rank, k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn by_cells_assigns_every_patch_once_and_balances(
            cells in proptest::collection::vec(1u64..5000, 0..80),
            ranks in 1usize..9,
        ) {
            let m = DistributionMap::by_cells(&cells, ranks);
            prop_assert_eq!(m.len(), cells.len());
            let mut seen = vec![0; cells.len()];
            let mut load = vec![0u64; ranks];
            for r in 0..ranks {
                for k in m.owned(r) {
                    seen[k] += 1;
                    load[r] += cells[k];
                }
            }
            prop_assert!(seen.iter().all(|&s| s == 1));
            let total: u64 = cells.iter().sum();
            let largest = cells.iter().copied().max().unwrap_or(0);
            let most = load.iter().copied().max().unwrap_or(0);
            // Greedy list scheduling: at most the mean plus the largest job.
            prop_assert!(most * ranks as u64 <= total + largest * ranks as u64);
            prop_assert_eq!(DistributionMap::by_cells(&cells, ranks), m);
        }
    }

    #[test]
    fn the_simple_maps() {
        let s = DistributionMap::single(3);
        assert_eq!((s.ranks(), s.owner(2)), (1, 0));
        let r = DistributionMap::round_robin(5, 2);
        assert_eq!(r.owned(1).collect::<Vec<_>>(), vec![1, 3]);
        // Four patches, two large ones: one large one per rank.
        let b = DistributionMap::by_cells(&[10, 100, 10, 100], 2);
        assert_ne!(b.owner(1), b.owner(3));
        assert_eq!(b.owned(0).map(|k| [10, 100, 10, 100][k]).sum::<u64>(), 110);
    }
}
