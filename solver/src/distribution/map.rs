//! Who owns which patch of a level: a [`DistributionMap`] gives every patch
//! (box) of a level one rank. Every rank holds the same map (like the box
//! array), so every rank knows where to send what. The default balance is
//! a space-filling curve (as AMReX's default): the boxes in Morton order,
//! cut into consecutive runs with the least largest cell count
//! ([`DistributionMap::by_curve_balanced`]; [`DistributionMap::by_curve`]
//! cuts at the middle cells), so that neighbouring patches share a rank and
//! most ghost copies stay local. The
//! greedy knapsack of SAMRAI and AMReX ([`DistributionMap::by_cells`]: boxes
//! by decreasing cell count, each to the least loaded rank) balances at
//! least as well and ignores where the boxes are.

use crate::boxes::IBox;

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

    /// The map of a level over `boxes` spread over `ranks` ranks: the one
    /// rule every level uses ([`DistributionMap::by_curve_balanced`]), so a process
    /// can tell which patches it will own from the boxes alone (a restart
    /// reads only those).
    pub fn for_level<const D: usize>(boxes: &[IBox<D>], ranks: usize) -> Self {
        Self::by_curve_balanced(boxes, ranks)
    }

    /// Balance along the space-filling curve with the least largest load:
    /// the boxes in the Morton order of [`DistributionMap::by_curve`], cut
    /// into `ranks` consecutive runs so that the most cells a rank gets is
    /// the least any such cut gives (the capacity found by bisection, each
    /// run filled up to it in turn, a rank left for every box when boxes
    /// run short). A level of a few unequal patches then spreads as well as
    /// consecutive runs allow, where the middle-cell rule of `by_curve` can
    /// give one rank all but the first.
    pub fn by_curve_balanced<const D: usize>(boxes: &[IBox<D>], ranks: usize) -> Self {
        let ranks = ranks.max(1);
        let order = curve_order(boxes);
        let cells: Vec<u128> = order
            .iter()
            .map(|&k| boxes[k].num_cells() as u128)
            .collect();
        // Consecutive runs of at most `cap` cells each, in order: the number
        // of runs needed.
        let runs = |cap: u128| {
            let (mut n, mut load) = (1usize, 0u128);
            for &c in &cells {
                if load + c > cap {
                    n += 1;
                    load = 0;
                }
                load += c;
            }
            n
        };
        let (mut lo, mut hi) = (
            cells.iter().copied().max().unwrap_or(0),
            cells.iter().sum::<u128>(),
        );
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if runs(mid) <= ranks {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        let mut owner = vec![0u32; boxes.len()];
        let (mut r, mut load) = (0usize, 0u128);
        for (n, (&k, &c)) in order.iter().zip(&cells).enumerate() {
            let left = order.len() - n;
            let started = load > 0;
            if started && r + 1 < ranks && (load + c > lo || left < ranks - r) {
                r += 1;
                load = 0;
            }
            owner[k] = r as u32;
            load += c;
        }
        Self { owner, ranks }
    }

    /// Balance along a space-filling curve: the boxes ordered by the Morton
    /// (Z-order) key of their lower corners (relative to the lowest corner;
    /// ties: the lower patch), then cut into `ranks` consecutive runs, each
    /// box to the rank its middle cell falls in when the total cell count
    /// is split evenly. A rank's load is then within one box of the mean,
    /// and the boxes of a rank lie together in space.
    pub fn by_curve<const D: usize>(boxes: &[IBox<D>], ranks: usize) -> Self {
        let ranks = ranks.max(1);
        let order = curve_order(boxes);
        let cells: Vec<u128> = boxes.iter().map(|b| b.num_cells() as u128).collect();
        let total: u128 = cells.iter().sum();
        let mut owner = vec![0u32; boxes.len()];
        let mut before = 0u128;
        for k in order {
            // The rank whose share holds this box's middle cell.
            let mid = 2 * before + cells[k];
            let r = if total > 0 {
                (mid * ranks as u128 / (2 * total)).min(ranks as u128 - 1)
            } else {
                0
            };
            owner[k] = r as u32;
            before += cells[k];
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

/// The boxes in the Morton (Z-order) order of their lower corners, relative
/// to the lowest corner (ties: the lower box).
fn curve_order<const D: usize>(boxes: &[IBox<D>]) -> Vec<usize> {
    let mut origin = [i64::MAX; D];
    for b in boxes {
        for d in 0..D {
            origin[d] = origin[d].min(b.lo[d]);
        }
    }
    let key = |b: &IBox<D>| {
        let c: [u64; D] = std::array::from_fn(|d| (b.lo[d] - origin[d]) as u64);
        morton(&c)
    };
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by_key(|&k| (key(&boxes[k]), k));
    order
}

/// The Morton key of a point: the bits of its coordinates interleaved, the
/// highest first (21 bits per coordinate in 3D, 32 in 2D).
fn morton<const D: usize>(c: &[u64; D]) -> u64 {
    let bits = (64 / D.max(1)).min(32);
    let mut key = 0u64;
    for bit in (0..bits).rev() {
        for x in c {
            key = (key << 1) | ((x >> bit) & 1);
        }
    }
    key
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Boxes of `(x, y, w, h)` with lower corners on a grid of spacing
    /// `step` (so they do not overlap while `w, h ≤ step`).
    fn grid_boxes(sizes: &[(i64, i64, i64, i64)], step: i64) -> Vec<IBox<2>> {
        sizes
            .iter()
            .map(|&(x, y, w, h)| {
                IBox::new([x * step, y * step], [x * step + w - 1, y * step + h - 1])
            })
            .collect()
    }

    /// The cells each rank owns.
    fn loads(m: &DistributionMap, boxes: &[IBox<2>]) -> Vec<i64> {
        (0..m.ranks())
            .map(|r| m.owned(r).map(|k| boxes[k].num_cells()).sum())
            .collect()
    }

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

    proptest! {
        #[test]
        fn by_curve_assigns_every_patch_once_within_a_box_of_the_mean(
            sizes in proptest::collection::vec((0i64..40, 0i64..40, 1i64..9, 1i64..9), 0..60),
            ranks in 1usize..9,
        ) {
            let boxes = grid_boxes(&sizes, 8);
            let m = DistributionMap::by_curve(&boxes, ranks);
            prop_assert_eq!(m.len(), boxes.len());
            let load = loads(&m, &boxes);
            prop_assert_eq!(load.iter().sum::<i64>(), boxes.iter().map(IBox::num_cells).sum::<i64>());
            let total: i64 = load.iter().sum();
            let largest = boxes.iter().map(IBox::num_cells).max().unwrap_or(0);
            for l in &load {
                // |load − mean| ≤ the largest box.
                prop_assert!((l * ranks as i64 - total).abs() <= largest * ranks as i64);
            }
            prop_assert_eq!(DistributionMap::by_curve(&boxes, ranks), m);
        }
    }

    proptest! {
        #[test]
        fn the_balanced_curve_is_consecutive_and_no_worse_than_the_middle_cell_rule(
            sizes in proptest::collection::vec((0i64..40, 0i64..40, 1i64..30, 1i64..30), 0..40),
            ranks in 1usize..9,
        ) {
            let boxes = grid_boxes(&sizes, 32);
            let m = DistributionMap::by_curve_balanced(&boxes, ranks);
            prop_assert_eq!(m.len(), boxes.len());
            let (mine, middle) = (loads(&m, &boxes), loads(&DistributionMap::by_curve(&boxes, ranks), &boxes));
            prop_assert_eq!(mine.iter().sum::<i64>(), boxes.iter().map(IBox::num_cells).sum::<i64>());
            let most = |l: &[i64]| l.iter().copied().max().unwrap_or(0);
            prop_assert!(most(&mine) <= most(&middle), "{:?} against {:?}", mine, middle);
            // Consecutive runs along the curve, every rank used when boxes suffice.
            let owners: Vec<usize> = curve_order(&boxes).iter().map(|&k| m.owner(k)).collect();
            prop_assert!(owners.windows(2).all(|w| w[1] == w[0] || w[1] == w[0] + 1), "{:?}", owners);
            if boxes.len() >= ranks {
                prop_assert!((0..ranks).all(|r| m.owned(r).next().is_some()), "{:?}", owners);
            }
            // The least largest load of any consecutive cut (brute force on two ranks).
            if ranks == 2 && !boxes.is_empty() {
                let c: Vec<i64> = curve_order(&boxes).iter().map(|&k| boxes[k].num_cells()).collect();
                let best = (0..=c.len())
                    .map(|cut| c[..cut].iter().sum::<i64>().max(c[cut..].iter().sum::<i64>()))
                    .min()
                    .unwrap_or(0);
                prop_assert_eq!(most(&mine), best);
            }
            prop_assert_eq!(DistributionMap::by_curve_balanced(&boxes, ranks), m);
        }
    }

    #[test]
    fn the_curve_keeps_neighbours_together() {
        // A 4x4 grid of equal boxes on 4 ranks: each rank gets one 2x2
        // quadrant (the Z-order's first level), not a scattered set.
        let boxes: Vec<IBox<2>> = (0..16)
            .map(|k| {
                let (i, j) = (k % 4, k / 4);
                IBox::new([i * 8, j * 8], [i * 8 + 7, j * 8 + 7])
            })
            .collect();
        let m = DistributionMap::by_curve(&boxes, 4);
        for r in 0..4 {
            let mine: Vec<(i64, i64)> = m
                .owned(r)
                .map(|k| (k as i64 % 4 / 2, k as i64 / 8))
                .collect();
            assert_eq!(mine.len(), 4, "rank {r}");
            assert!(mine.iter().all(|q| *q == mine[0]), "rank {r}: {mine:?}");
        }
        assert_eq!(morton(&[0b11u64, 0b01]), 0b1011);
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
