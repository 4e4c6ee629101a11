//! Index boxes: the box calculus of block-structured meshes, for any dimension.
//!
//! An [`IBox<D>`] is a logically rectangular set of cell indices with inclusive
//! lower and upper corners, in the index space of one level (Berger & Colella,
//! J. Comput. Phys. 82 (1989) 64–84, §2; the `Box` of SAMRAI and AMReX).
//! Node indices use the same integers: node `i` is the lower corner of cell `i`,
//! so the nodes of a cell box are [`IBox::nodes`] (`hi + 1`).
//!
//! One implementation serves 2D and 3D through the const generic `D`.
//! `IBox::default()` is the empty box: emptiness is a state, not an error.

use std::fmt;

pub mod array;
pub use array::BoxArray;

/// An integer index vector in `D` dimensions.
pub type IVec<const D: usize> = [i64; D];

/// A box of cell (or node) indices with inclusive corners `lo..=hi` in each direction.
///
/// A box with `hi[d] < lo[d]` in any direction is empty; all empty boxes compare
/// equal through [`IBox::is_empty`] but not through `==` (use `is_empty`).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct IBox<const D: usize> {
    /// Lower corner (inclusive).
    pub lo: IVec<D>,
    /// Upper corner (inclusive).
    pub hi: IVec<D>,
}

impl<const D: usize> Default for IBox<D> {
    /// The empty box.
    fn default() -> Self {
        Self::empty()
    }
}

impl<const D: usize> fmt::Debug for IBox<D> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            write!(f, "IBox(empty)")
        } else {
            write!(f, "IBox({:?}..={:?})", self.lo, self.hi)
        }
    }
}

/// Floor division for possibly negative indices (coarsening must round towards −∞).
#[inline]
pub fn div_floor(a: i64, b: i64) -> i64 {
    debug_assert!(b > 0);
    a.div_euclid(b)
}

impl<const D: usize> IBox<D> {
    /// The box with corners `lo` and `hi` (inclusive).
    pub const fn new(lo: IVec<D>, hi: IVec<D>) -> Self {
        Self { lo, hi }
    }

    /// The canonical empty box.
    pub const fn empty() -> Self {
        Self {
            lo: [0; D],
            hi: [-1; D],
        }
    }

    /// The box `0..n` in each direction (`n[d]` cells).
    pub fn from_shape(n: [usize; D]) -> Self {
        let mut hi = [0i64; D];
        for d in 0..D {
            hi[d] = n[d] as i64 - 1;
        }
        Self { lo: [0; D], hi }
    }

    /// True when the box holds no index.
    pub fn is_empty(&self) -> bool {
        (0..D).any(|d| self.hi[d] < self.lo[d])
    }

    /// Number of indices along direction `d` (0 when empty).
    pub fn len(&self, d: usize) -> i64 {
        if self.is_empty() {
            0
        } else {
            self.hi[d] - self.lo[d] + 1
        }
    }

    /// Number of indices along every direction.
    pub fn shape(&self) -> [i64; D] {
        let mut s = [0; D];
        for (d, v) in s.iter_mut().enumerate() {
            *v = self.len(d);
        }
        s
    }

    /// Total number of indices (cells) in the box.
    pub fn num_cells(&self) -> i64 {
        if self.is_empty() {
            0
        } else {
            (0..D).map(|d| self.hi[d] - self.lo[d] + 1).product()
        }
    }

    /// Whether index `p` lies in the box.
    pub fn contains(&self, p: IVec<D>) -> bool {
        (0..D).all(|d| self.lo[d] <= p[d] && p[d] <= self.hi[d])
    }

    /// Whether `other` lies entirely in the box (an empty box lies in every box).
    pub fn contains_box(&self, other: &Self) -> bool {
        other.is_empty() || (0..D).all(|d| self.lo[d] <= other.lo[d] && other.hi[d] <= self.hi[d])
    }

    /// The common part of two boxes, `None` when they do not overlap.
    pub fn intersect(&self, other: &Self) -> Option<Self> {
        let mut r = *self;
        for d in 0..D {
            r.lo[d] = self.lo[d].max(other.lo[d]);
            r.hi[d] = self.hi[d].min(other.hi[d]);
        }
        if r.is_empty() { None } else { Some(r) }
    }

    /// Whether the two boxes share at least one index.
    pub fn intersects(&self, other: &Self) -> bool {
        self.intersect(other).is_some()
    }

    /// The box grown by `n` indices on every side (`n < 0` shrinks it).
    pub fn grow(&self, n: i64) -> Self {
        if self.is_empty() {
            return *self;
        }
        let mut r = *self;
        for d in 0..D {
            r.lo[d] -= n;
            r.hi[d] += n;
        }
        r
    }

    /// The box grown by `lo_n` below and `hi_n` above in direction `d`.
    pub fn grow_dir(&self, d: usize, lo_n: i64, hi_n: i64) -> Self {
        if self.is_empty() {
            return *self;
        }
        let mut r = *self;
        r.lo[d] -= lo_n;
        r.hi[d] += hi_n;
        r
    }

    /// The box shifted by `off`.
    pub fn shift(&self, off: IVec<D>) -> Self {
        let mut r = *self;
        for d in 0..D {
            r.lo[d] += off[d];
            r.hi[d] += off[d];
        }
        r
    }

    /// The cells of the next finer level covering this box (refinement ratio `r`).
    pub fn refine(&self, r: i64) -> Self {
        debug_assert!(r >= 1);
        if self.is_empty() {
            return *self;
        }
        let mut b = *self;
        for d in 0..D {
            b.lo[d] = self.lo[d] * r;
            b.hi[d] = (self.hi[d] + 1) * r - 1;
        }
        b
    }

    /// The smallest box of the next coarser level covering this box (ratio `r`).
    pub fn coarsen(&self, r: i64) -> Self {
        debug_assert!(r >= 1);
        if self.is_empty() {
            return *self;
        }
        let mut b = *self;
        for d in 0..D {
            b.lo[d] = div_floor(self.lo[d], r);
            b.hi[d] = div_floor(self.hi[d], r);
        }
        b
    }

    /// Whether refining the coarsened box gives the box back (its corners lie on
    /// the coarse grid of ratio `r`).
    pub fn is_coarsenable(&self, r: i64) -> bool {
        self.is_empty() || self.coarsen(r).refine(r) == *self
    }

    /// The node-index box of a cell box: nodes `lo..=hi+1`.
    pub fn nodes(&self) -> Self {
        if self.is_empty() {
            return *self;
        }
        let mut b = *self;
        for d in 0..D {
            b.hi[d] += 1;
        }
        b
    }

    /// The smallest box containing both boxes.
    pub fn bounding(&self, other: &Self) -> Self {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        let mut r = *self;
        for d in 0..D {
            r.lo[d] = self.lo[d].min(other.lo[d]);
            r.hi[d] = self.hi[d].max(other.hi[d]);
        }
        r
    }

    /// `self` minus `other`, as at most `2D` disjoint boxes whose union is the
    /// difference (slabs cut off direction by direction).
    pub fn difference(&self, other: &Self) -> Vec<Self> {
        let Some(common) = self.intersect(other) else {
            return if self.is_empty() { vec![] } else { vec![*self] };
        };
        let mut out = Vec::with_capacity(2 * D);
        let mut rest = *self;
        for d in 0..D {
            if rest.lo[d] < common.lo[d] {
                let mut slab = rest;
                slab.hi[d] = common.lo[d] - 1;
                out.push(slab);
                rest.lo[d] = common.lo[d];
            }
            if rest.hi[d] > common.hi[d] {
                let mut slab = rest;
                slab.lo[d] = common.hi[d] + 1;
                out.push(slab);
                rest.hi[d] = common.hi[d];
            }
        }
        out
    }

    /// Split the box into pieces no longer than `max_len` along any direction, as
    /// evenly as possible (pieces differ by at most one index per direction).
    pub fn chop(&self, max_len: [i64; D]) -> Vec<Self> {
        if self.is_empty() {
            return vec![];
        }
        let mut pieces: Vec<Self> = vec![*self];
        for d in 0..D {
            let n = self.len(d);
            let m = max_len[d].max(1);
            let parts = (n + m - 1) / m;
            let mut next = Vec::with_capacity(pieces.len() * parts as usize);
            for p in &pieces {
                let base = n / parts;
                let extra = n % parts;
                let mut start = p.lo[d];
                for k in 0..parts {
                    let len = base + i64::from(k < extra);
                    let mut q = *p;
                    q.lo[d] = start;
                    q.hi[d] = start + len - 1;
                    start += len;
                    next.push(q);
                }
            }
            pieces = next;
        }
        pieces
    }

    /// Iterate over the indices, direction 0 fastest (the storage order of patches).
    pub fn iter(&self) -> BoxIter<D> {
        BoxIter {
            b: *self,
            cur: self.lo,
            done: self.is_empty(),
        }
    }
}

/// Iterator over the indices of an [`IBox`], direction 0 fastest.
#[derive(Clone, Debug)]
pub struct BoxIter<const D: usize> {
    b: IBox<D>,
    cur: IVec<D>,
    done: bool,
}

impl<const D: usize> Iterator for BoxIter<D> {
    type Item = IVec<D>;
    fn next(&mut self) -> Option<IVec<D>> {
        if self.done {
            return None;
        }
        let out = self.cur;
        let mut d = 0;
        loop {
            if d == D {
                self.done = true;
                break;
            }
            if self.cur[d] < self.b.hi[d] {
                self.cur[d] += 1;
                break;
            }
            self.cur[d] = self.b.lo[d];
            d += 1;
        }
        Some(out)
    }
}

/// The index domain of one level: its box and which directions are periodic.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Domain<const D: usize> {
    /// All cells of the level.
    pub cells: IBox<D>,
    /// Periodic directions (the ring's angular direction, for instance).
    pub periodic: [bool; D],
}

impl<const D: usize> Domain<D> {
    /// Whether cell `g` lies in the domain (any index along a periodic
    /// direction: its image does).
    pub fn holds_cell(&self, g: IVec<D>) -> bool {
        (0..D).all(|d| self.periodic[d] || (g[d] >= self.cells.lo[d] && g[d] <= self.cells.hi[d]))
    }

    /// Whether node `g` lies in the domain (its faces included).
    pub fn holds_node(&self, g: IVec<D>) -> bool {
        (0..D)
            .all(|d| self.periodic[d] || (g[d] >= self.cells.lo[d] && g[d] <= self.cells.hi[d] + 1))
    }

    /// Period (number of cells) in direction `d`.
    pub fn period(&self, d: usize) -> i64 {
        self.cells.len(d)
    }

    /// The shifts by whole periods under which a box of ghost width `g` around
    /// `b` can meet the domain's periodic images, including the zero shift first.
    pub fn periodic_shifts(&self) -> Vec<IVec<D>> {
        let mut shifts: Vec<IVec<D>> = vec![[0; D]];
        for d in 0..D {
            if !self.periodic[d] {
                continue;
            }
            let p = self.period(d);
            let mut more = Vec::new();
            for s in &shifts {
                for k in [-1, 1] {
                    let mut t = *s;
                    t[d] += k * p;
                    more.push(t);
                }
            }
            shifts.extend(more);
        }
        shifts
    }

    /// The domain refined by ratio `r` (the index domain of the next finer level).
    pub fn refine(&self, r: i64) -> Self {
        Self {
            cells: self.cells.refine(r),
            periodic: self.periodic,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_domain_holds_its_cells_and_nodes_and_every_periodic_image() {
        let d = Domain {
            cells: IBox::new([0, 0], [3, 5]),
            periodic: [true, false],
        };
        assert!(d.holds_cell([0, 0]) && d.holds_cell([3, 5]));
        assert!(!d.holds_cell([0, 6]) && !d.holds_cell([0, -1]));
        assert!(d.holds_cell([-7, 2]) && d.holds_cell([40, 2]));
        assert!(d.holds_node([0, 6]) && !d.holds_node([0, 7]) && !d.holds_node([0, -1]));
        assert!(d.holds_node([4, 0]) && d.holds_node([-1, 0]));
    }

    fn arb_box() -> impl Strategy<Value = IBox<2>> {
        (-20i64..20, -20i64..20, 0i64..15, 0i64..15)
            .prop_map(|(x, y, w, h)| IBox::new([x, y], [x + w, y + h]))
    }

    fn set(b: &IBox<2>) -> std::collections::BTreeSet<[i64; 2]> {
        b.iter().collect()
    }

    #[test]
    fn empty_box_is_default_and_has_no_cells() {
        let e = IBox::<3>::default();
        assert!(e.is_empty());
        assert_eq!(e.num_cells(), 0);
        assert_eq!(e.iter().count(), 0);
        assert!(e.refine(3).is_empty());
    }

    #[test]
    fn iteration_is_direction_zero_fastest() {
        let b = IBox::new([0, 0], [1, 1]);
        let v: Vec<_> = b.iter().collect();
        assert_eq!(v, vec![[0, 0], [1, 0], [0, 1], [1, 1]]);
    }

    #[test]
    fn coarsen_rounds_towards_minus_infinity() {
        let b = IBox::new([-4, -1], [-1, 2]);
        assert_eq!(b.coarsen(3), IBox::new([-2, -1], [-1, 0]));
    }

    #[test]
    fn chop_respects_max_and_covers() {
        let b = IBox::new([0, 0], [99, 9]);
        let parts = b.chop([32, 32]);
        assert_eq!(parts.len(), 4);
        assert!(parts.iter().all(|p| p.len(0) <= 32));
        let total: i64 = parts.iter().map(|p| p.num_cells()).sum();
        assert_eq!(total, b.num_cells());
    }

    #[test]
    fn periodic_shifts_include_images() {
        let d = Domain {
            cells: IBox::new([0, 0], [3, 9]),
            periodic: [false, true],
        };
        let s = d.periodic_shifts();
        assert_eq!(s, vec![[0, 0], [0, -10], [0, 10]]);
    }

    proptest! {
        #[test]
        fn refine_then_coarsen_is_identity(b in arb_box(), r in 1i64..5) {
            prop_assert_eq!(b.refine(r).coarsen(r), b);
            prop_assert_eq!(b.refine(r).num_cells(), b.num_cells() * r * r);
            prop_assert!(b.refine(r).is_coarsenable(r));
        }

        #[test]
        fn coarsen_covers(b in arb_box(), r in 1i64..5) {
            let c = b.coarsen(r);
            prop_assert!(c.refine(r).contains_box(&b));
        }

        #[test]
        fn intersect_is_set_intersection(a in arb_box(), b in arb_box()) {
            let expect: std::collections::BTreeSet<_> = set(&a).intersection(&set(&b)).copied().collect();
            let got = a.intersect(&b).map(|c| set(&c)).unwrap_or_default();
            prop_assert_eq!(got, expect);
            prop_assert_eq!(a.intersect(&b), b.intersect(&a));
        }

        #[test]
        fn difference_is_disjoint_and_exact(a in arb_box(), b in arb_box()) {
            let parts = a.difference(&b);
            let mut seen = std::collections::BTreeSet::new();
            for p in &parts {
                prop_assert!(!p.is_empty());
                for i in p.iter() {
                    prop_assert!(seen.insert(i), "overlap at {:?}", i);
                }
            }
            let expect: std::collections::BTreeSet<_> = set(&a).difference(&set(&b)).copied().collect();
            prop_assert_eq!(seen, expect);
            prop_assert!(parts.len() <= 4);
        }

        #[test]
        fn grow_shrink_roundtrip(a in arb_box(), n in 0i64..4) {
            prop_assert_eq!(a.grow(n).grow(-n), a);
            prop_assert!(a.grow(n).contains_box(&a));
        }

        #[test]
        fn chop_partitions(a in arb_box(), m in 1i64..7) {
            let parts = a.chop([m, m]);
            let mut seen = std::collections::BTreeSet::new();
            for p in &parts {
                prop_assert!(p.len(0) <= m && p.len(1) <= m);
                for i in p.iter() { prop_assert!(seen.insert(i)); }
            }
            prop_assert_eq!(seen, set(&a));
        }

        #[test]
        fn bounding_contains_both(a in arb_box(), b in arb_box()) {
            let c = a.bounding(&b);
            prop_assert!(c.contains_box(&a) && c.contains_box(&b));
        }
    }
}
