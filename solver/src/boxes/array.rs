//! Box arrays: the disjoint boxes of one level (the patches' interiors), in
//! order, with a bin index for intersection queries — the metadata every
//! process holds (AMReX's `BoxArray` and its hash; SAMRAI's box tree).
//!
//! The index is a grid of bins over the bounding box of the boxes, whose
//! side is a power of two at least as long as the longest box side (so each
//! box meets at most 2^D bins), doubled until there are at most
//! [`BINS_PER_BOX`] bins per box: its size follows the number of boxes, never
//! the level's index space (a level in 3D is 27 times larger per
//! refinement), even for a few small boxes far apart. A query visits the
//! bins its box meets and tests the boxes listed there.

use super::{IBox, IVec};
use std::sync::atomic::{AtomicU32, Ordering};

/// Most bins the index keeps per box (plus a few).
pub const BINS_PER_BOX: usize = 4;

/// A level's disjoint boxes, in order, with a bin index.
#[derive(Debug)]
pub struct BoxArray<const D: usize> {
    boxes: Vec<IBox<D>>,
    /// Lower corner of bin 0 (the boxes' bounding box's).
    origin: IVec<D>,
    /// Bin side = 2^shift cells.
    shift: u32,
    /// Bins along each direction.
    nbins: [usize; D],
    /// For bin b, its boxes are `entries[start[b]..start[b + 1]]`
    /// (ascending box numbers).
    start: Vec<u32>,
    entries: Vec<u32>,
    /// The box the last [`BoxArray::find`] found: queries come in runs
    /// over neighbouring cells, so it is tried first (a hint only; the boxes
    /// are disjoint, so the answer is the same either way).
    last: AtomicU32,
}

impl<const D: usize> Clone for BoxArray<D> {
    fn clone(&self) -> Self {
        Self {
            boxes: self.boxes.clone(),
            origin: self.origin,
            shift: self.shift,
            nbins: self.nbins,
            start: self.start.clone(),
            entries: self.entries.clone(),
            last: AtomicU32::new(self.last.load(Ordering::Relaxed)),
        }
    }
}

impl<const D: usize> PartialEq for BoxArray<D> {
    /// The same boxes (the index follows from them).
    fn eq(&self, other: &Self) -> bool {
        self.boxes == other.boxes
    }
}

impl<const D: usize> Default for BoxArray<D> {
    /// No boxes.
    fn default() -> Self {
        Self::new(Vec::new())
    }
}

impl<const D: usize> BoxArray<D> {
    /// Index `boxes` (disjoint, non-empty: the patches of a level).
    pub fn new(boxes: Vec<IBox<D>>) -> Self {
        debug_assert!(boxes.iter().all(|b| !b.is_empty()));
        let mut out = Self {
            boxes,
            origin: [0; D],
            shift: 0,
            nbins: [0; D],
            start: vec![0],
            entries: Vec::new(),
            last: AtomicU32::new(0),
        };
        if out.boxes.is_empty() {
            return out;
        }
        let bbox = out.boxes.iter().fold(IBox::empty(), |a, b| a.bounding(b));
        let longest = out
            .boxes
            .iter()
            .flat_map(|b| b.shape())
            .max()
            .unwrap_or(1)
            .max(1);
        out.shift = (longest as u64).next_power_of_two().trailing_zeros();
        out.origin = bbox.lo;
        let most = BINS_PER_BOX * out.boxes.len() + 16;
        loop {
            for d in 0..D {
                out.nbins[d] = (((bbox.hi[d] - bbox.lo[d]) >> out.shift) + 1) as usize;
            }
            if out.nbins.iter().product::<usize>() <= most {
                break;
            }
            out.shift += 1;
        }
        // Counting sort of (bin, box) pairs: bins in storage order, boxes
        // ascending within each.
        let total: usize = out.nbins.iter().product();
        let mut count = vec![0u32; total + 1];
        for b in &out.boxes {
            out.for_bins(b, |k| count[k + 1] += 1);
        }
        for k in 0..total {
            count[k + 1] += count[k];
        }
        let mut fill = count.clone();
        let mut entries = vec![0u32; count[total] as usize];
        for (n, b) in out.boxes.iter().enumerate() {
            out.for_bins(b, |k| {
                entries[fill[k] as usize] = n as u32;
                fill[k] += 1;
            });
        }
        out.entries = entries;
        out.start = count;
        out
    }

    /// The boxes, in order.
    pub fn boxes(&self) -> &[IBox<D>] {
        &self.boxes
    }

    /// Number of boxes.
    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    /// Whether there are no boxes.
    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Bin coordinate of index `p` along `d`, if inside the grid.
    #[inline]
    fn bin_of(&self, p: i64, d: usize) -> Option<usize> {
        let o = p - self.origin[d];
        if o < 0 {
            return None;
        }
        let b = (o >> self.shift) as usize;
        (b < self.nbins[d]).then_some(b)
    }

    /// Visit the storage index of every bin that `b` meets.
    fn for_bins(&self, b: &IBox<D>, mut f: impl FnMut(usize)) {
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for d in 0..D {
            let clip =
                |p: i64| (p - self.origin[d]).clamp(0, (self.nbins[d] << self.shift) as i64 - 1);
            if b.hi[d] < self.origin[d]
                || b.lo[d] - self.origin[d] >= (self.nbins[d] << self.shift) as i64
            {
                return;
            }
            lo[d] = (clip(b.lo[d]) >> self.shift) as usize;
            hi[d] = (clip(b.hi[d]) >> self.shift) as usize;
        }
        let mut cur = lo;
        loop {
            let mut k = 0;
            for d in (0..D).rev() {
                k = k * self.nbins[d] + cur[d];
            }
            f(k);
            let mut d = 0;
            loop {
                if d == D {
                    return;
                }
                if cur[d] < hi[d] {
                    cur[d] += 1;
                    break;
                }
                cur[d] = lo[d];
                d += 1;
            }
        }
    }

    /// The box holding index `p`, if any.
    #[inline]
    pub fn find(&self, p: IVec<D>) -> Option<usize> {
        let last = self.last.load(Ordering::Relaxed) as usize;
        if self.boxes.get(last).is_some_and(|b| b.contains(p)) {
            return Some(last);
        }
        let mut k = 0;
        for d in (0..D).rev() {
            k = k * self.nbins[d] + self.bin_of(p[d], d)?;
        }
        let (a, b) = (self.start[k] as usize, self.start[k + 1] as usize);
        let n = self.entries[a..b]
            .iter()
            .map(|&n| n as usize)
            .find(|&n| self.boxes[n].contains(p))?;
        self.last.store(n as u32, Ordering::Relaxed);
        Some(n)
    }

    /// The boxes that meet `b`, in ascending order, each with the common
    /// part.
    pub fn intersecting(&self, b: &IBox<D>) -> Vec<(usize, IBox<D>)> {
        let mut hits: Vec<usize> = Vec::new();
        if b.is_empty() || self.boxes.is_empty() {
            return Vec::new();
        }
        self.for_bins(b, |k| {
            let (a, e) = (self.start[k] as usize, self.start[k + 1] as usize);
            hits.extend(self.entries[a..e].iter().map(|&n| n as usize));
        });
        hits.sort_unstable();
        hits.dedup();
        hits.into_iter()
            .filter_map(|n| Some((n, self.boxes[n].intersect(b)?)))
            .collect()
    }

    /// Whether the boxes cover every index of `b`.
    pub fn covers(&self, b: &IBox<D>) -> bool {
        let covered: i64 = self
            .intersecting(b)
            .iter()
            .map(|(_, c)| c.num_cells())
            .sum();
        covered == b.num_cells()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Disjoint boxes: a random domain chopped into pieces, some dropped.
    fn arb_array() -> impl Strategy<Value = Vec<IBox<2>>> {
        (
            -30i64..30,
            -30i64..30,
            1i64..60,
            1i64..60,
            1i64..20,
            1i64..20,
            proptest::collection::vec(any::<bool>(), 0..200),
        )
            .prop_map(|(x, y, w, h, mx, my, keep)| {
                IBox::new([x, y], [x + w - 1, y + h - 1])
                    .chop([mx, my])
                    .into_iter()
                    .enumerate()
                    .filter(|(k, _)| keep.get(*k).copied().unwrap_or(true))
                    .map(|(_, b)| b)
                    .collect()
            })
    }

    fn arb_query() -> impl Strategy<Value = IBox<2>> {
        (-50i64..60, -50i64..60, 0i64..40, 0i64..40)
            .prop_map(|(x, y, w, h)| IBox::new([x, y], [x + w, y + h]))
    }

    proptest! {
        #[test]
        fn intersecting_is_the_brute_force_filter(
            boxes in arb_array(),
            queries in proptest::collection::vec(arb_query(), 1..20),
        ) {
            let a = BoxArray::new(boxes.clone());
            for q in &queries {
                let want: Vec<(usize, IBox<2>)> = boxes
                    .iter()
                    .enumerate()
                    .filter_map(|(n, b)| Some((n, b.intersect(q)?)))
                    .collect();
                prop_assert_eq!(a.intersecting(q), want);
                let cells: i64 = boxes.iter().filter_map(|b| b.intersect(q)).map(|c| c.num_cells()).sum();
                prop_assert_eq!(a.covers(q), cells == q.num_cells());
            }
        }

        #[test]
        fn find_is_the_brute_force_search(boxes in arb_array(), px in -40i64..70, py in -40i64..70) {
            let a = BoxArray::new(boxes.clone());
            let want = boxes.iter().position(|b| b.contains([px, py]));
            prop_assert_eq!(a.find([px, py]), want);
        }
    }

    #[test]
    fn three_dimensional_boxes_are_found_too() {
        let boxes = IBox::new([0, -3, 5], [9, 6, 11]).chop([4, 3, 5]);
        let a = BoxArray::new(boxes.clone());
        for p in IBox::new([-1, -4, 4], [10, 7, 12]).iter() {
            assert_eq!(a.find(p), boxes.iter().position(|b| b.contains(p)), "{p:?}");
        }
        let q = IBox::new([2, 0, 6], [7, 2, 8]);
        let want: Vec<usize> = (0..boxes.len())
            .filter(|&n| boxes[n].intersects(&q))
            .collect();
        let got: Vec<usize> = a.intersecting(&q).into_iter().map(|(n, _)| n).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn an_empty_array_finds_nothing() {
        let a = BoxArray::<2>::new(Vec::new());
        assert_eq!(a.find([0, 0]), None);
        assert!(a.intersecting(&IBox::new([0, 0], [3, 3])).is_empty());
        assert!(!a.covers(&IBox::new([0, 0], [0, 0])));
        assert!(a.covers(&IBox::empty()));
    }

    #[test]
    fn the_index_grows_with_the_boxes_not_the_index_space() {
        // Two small boxes a million cells apart: a handful of bins.
        let a = BoxArray::new(vec![
            IBox::new([0, 0], [3, 3]),
            IBox::new([1_000_000, 1_000_000], [1_000_003, 1_000_003]),
        ]);
        assert_eq!(a.find([1_000_002, 1_000_001]), Some(1));
        assert_eq!(a.find([2, 3]), Some(0));
        assert_eq!(a.find([500_000, 500_000]), None);
        let bins: usize = a.nbins.iter().product();
        assert!(bins <= BINS_PER_BOX * 2 + 16, "{bins}");
        // A level's patches: one bin per box or so.
        let boxes = IBox::new([0, 0], [299, 899]).chop([32, 32]);
        let n = boxes.len();
        let a = BoxArray::new(boxes);
        let bins: usize = a.nbins.iter().product();
        assert!(bins <= n, "{bins} bins for {n} boxes");
    }
}
