//! Tagged cells and their clustering into patches (the regrid step of
//! block-structured AMR), for any dimension.
//!
//! A [`TagMap`] marks the cells of a level that need refinement; after
//! [`TagMap::buffered`] has dilated the tags by a few cells (so that a moving
//! feature stays inside the fine level until the next regrid), [`cluster`]
//! covers the tags with disjoint, reasonably efficient boxes by the algorithm of
//!
//! * \[BR91\] M. Berger, I. Rigoutsos, "An algorithm for point clustering and
//!   grid generation", IEEE Trans. Systems, Man and Cybernetics 21 (1991)
//!   1278–1286.
//!
//! [`clip_to`] and [`box_union_contains`] serve proper nesting: the boxes of a
//! fine level must lie inside the (refined, shrunk) boxes of the next coarser one.
//!
//! Everything here is deterministic: no hashing, and every list returned is
//! sorted by the lower corner with direction `D − 1` slowest.

// Loops over `0..D` index several arrays at once; iterators would obscure that.
#![allow(clippy::needless_range_loop)]

use std::cmp::Ordering;
use std::collections::BTreeSet;
use std::fmt;

use crate::boxes::{IBox, IVec};

// ---------------------------------------------------------------------------
// Tag map
// ---------------------------------------------------------------------------

/// The tagged cells of a box (the `region`, usually a level's domain or the
/// bounding box of its patches), kept sparse: a regrid tags a small part of
/// a level, and a map dense over the level's index space would be 27 times
/// larger per refinement in 3D. Cells outside the region are never tagged.
#[derive(Clone, PartialEq, Eq)]
pub struct TagMap<const D: usize> {
    /// The cells that can carry a tag.
    region: IBox<D>,
    /// The tagged cells by [`key`]: in the order of [`IBox::iter`]
    /// (direction 0 fastest).
    tags: BTreeSet<IVec<D>>,
}

/// The ordering key of cell `p`: its indices, direction `D − 1` first, so
/// keys sort in the order of [`IBox::iter`].
fn key<const D: usize>(p: IVec<D>) -> IVec<D> {
    std::array::from_fn(|d| p[D - 1 - d])
}

impl<const D: usize> fmt::Debug for TagMap<D> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "TagMap({:?}, {} tagged)", self.region, self.tags.len())
    }
}

impl<const D: usize> TagMap<D> {
    /// A map over `region` with no cell tagged.
    pub fn new(region: IBox<D>) -> Self {
        Self {
            region,
            tags: BTreeSet::new(),
        }
    }

    /// The cells that can carry a tag.
    pub fn region(&self) -> IBox<D> {
        self.region
    }

    /// Tag cell `p`. A cell outside the region is ignored (it cannot be refined
    /// on this level anyway).
    pub fn set(&mut self, p: IVec<D>) {
        if self.region.contains(p) {
            self.tags.insert(key(p));
        }
    }

    /// Tag every cell of `b` that lies in the region.
    pub fn set_box(&mut self, b: &IBox<D>) {
        if let Some(c) = b.intersect(&self.region) {
            for p in c.iter() {
                self.tags.insert(key(p));
            }
        }
    }

    /// Whether cell `p` is tagged (`false` outside the region).
    pub fn get(&self, p: IVec<D>) -> bool {
        self.tags.contains(&key(p))
    }

    /// Number of tagged cells.
    pub fn count(&self) -> i64 {
        self.tags.len() as i64
    }

    /// Number of tagged cells in `b` (cells of `b` outside the region count as
    /// untagged): the tags between `b`'s first and last cell in order, those
    /// inside `b`.
    pub fn count_in(&self, b: &IBox<D>) -> i64 {
        let Some(c) = b.intersect(&self.region) else {
            return 0;
        };
        self.tags
            .range(key(c.lo)..=key(c.hi))
            .filter(|k| c.contains(key(**k)))
            .count() as i64
    }

    /// Whether no cell is tagged.
    pub fn is_empty(&self) -> bool {
        self.tags.is_empty()
    }

    /// The tagged cells, direction 0 fastest.
    pub fn tagged(&self) -> impl Iterator<Item = IVec<D>> + '_ {
        // The key reversed is the cell.
        self.tags.iter().map(|k| key(*k))
    }

    /// The tags dilated by `n` cells in every direction (diagonals included:
    /// every cell within max-norm distance `n` of a tag is tagged), clipped to
    /// the region. This is the buffer zone of AMR regridding. `n ≤ 0` returns a
    /// copy.
    pub fn buffered(&self, n: i64) -> TagMap<D> {
        let mut out = self.clone();
        if n <= 0 {
            return out;
        }
        // The max-norm ball is a box: each tag's, clipped.
        for p in self.tagged() {
            out.set_box(&IBox::new(p, p).grow(n));
        }
        out
    }
}

// ---------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------

/// Parameters of [`cluster`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusterParams {
    /// Minimum fraction of tagged cells in an accepted box (0..=1). Higher
    /// values give tighter but more numerous and smaller boxes; Berger and
    /// Rigoutsos report 0.7–0.8 as a good compromise. NaN is treated as 1.
    pub efficiency: f64,
    /// Shortest side a cut may produce, in cells (at least 1). A cut is only
    /// made where both halves are at least this long in the cut direction, so a
    /// box whose every side is shorter than `2 * min_patch` is never cut for
    /// efficiency. Re-bounding a half to its tags can still make it shorter
    /// (a lone tag gives a 1-cell box); growing boxes to a minimum size is the
    /// caller's business.
    pub min_patch: i64,
    /// Longest side of a returned box, in cells (at least 1); longer boxes are
    /// split evenly. This bound is absolute: with `max_patch < 2 * min_patch`
    /// the splits may produce sides shorter than `min_patch`.
    pub max_patch: i64,
}

impl Default for ClusterParams {
    /// Efficiency 0.7, sides from 3 to 64 cells.
    fn default() -> Self {
        Self {
            efficiency: 0.7,
            min_patch: 3,
            max_patch: 64,
        }
    }
}

// ---------------------------------------------------------------------------
// Clustering
// ---------------------------------------------------------------------------

/// The tags inside `b` of `cells` (tagged cells), bounded: the smallest box
/// holding them, its signatures (the tag count of each plane across each
/// direction, as [BR91] defines them) and those cells. `None` when `b`
/// holds no tag. The cost is linear in `cells`, so the recursion costs the
/// tags times its depth, whatever the size of the region.
fn bound<const D: usize>(b: &IBox<D>, cells: &[IVec<D>]) -> Option<Node<D>> {
    let inside: Vec<IVec<D>> = cells.iter().copied().filter(|p| b.contains(*p)).collect();
    if inside.is_empty() {
        return None;
    }
    let mut bx = IBox::new(inside[0], inside[0]);
    for p in &inside {
        for d in 0..D {
            bx.lo[d] = bx.lo[d].min(p[d]);
            bx.hi[d] = bx.hi[d].max(p[d]);
        }
    }
    let mut sig: [Vec<i64>; D] = std::array::from_fn(|d| vec![0; bx.len(d) as usize]);
    for p in &inside {
        for d in 0..D {
            sig[d][(p[d] - bx.lo[d]) as usize] += 1;
        }
    }
    Some(Node {
        bx,
        sig,
        tags: inside.len() as i64,
        cells: inside,
    })
}

/// A candidate box, bounded to its tags, with its signatures and tag count.
struct Node<const D: usize> {
    bx: IBox<D>,
    sig: [Vec<i64>; D],
    tags: i64,
    /// The tagged cells in `bx`.
    cells: Vec<IVec<D>>,
}

/// A cut of a box in direction `dir`: the upper part starts at the plane
/// `lo[dir] + at` (a local offset in `1..len`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cut {
    dir: usize,
    at: i64,
}

/// Whether cutting a side of `n` cells at local offset `at` leaves both parts
/// at least `m` long.
fn legal(n: i64, at: i64, m: i64) -> bool {
    at >= m && n - at >= m
}

/// Keep the candidate with the largest key (strict, so the first of equals wins).
fn keep_best<K: Ord>(best: &mut Option<(K, Cut)>, key: K, cut: Cut) {
    if best.as_ref().is_none_or(|(k, _)| key > *k) {
        *best = Some((key, cut));
    }
}

/// Rule 1 of \[BR91\]: cut at a hole, a plane with no tag. The halves are then
/// re-bounded, so every position inside a run of empty planes gives the same
/// boxes; a run qualifies when some position in it (or on its edges) is legal.
/// Preference: the widest run, then the one nearest the box centre, then the
/// longer side, then the lower direction.
fn hole_cut<const D: usize>(node: &Node<D>, m: i64) -> Option<Cut> {
    let mut best = None;
    for d in 0..D {
        let sig = &node.sig[d];
        let n = sig.len() as i64;
        let mut k = 0usize;
        while k < sig.len() {
            if sig[k] != 0 {
                k += 1;
                continue;
            }
            let a = k as i64;
            while k < sig.len() && sig[k] == 0 {
                k += 1;
            }
            let b = k as i64 - 1;
            // Cutting at any offset in a..=b+1 removes the run from both halves.
            let (lo, hi) = (a.max(m), (b + 1).min(n - m));
            if lo <= hi {
                let at = (n / 2).clamp(lo, hi);
                let key = (b - a + 1, -(2 * at - n).abs(), n, -(d as i64));
                keep_best(&mut best, key, Cut { dir: d, at });
            }
        }
    }
    best.map(|(_, c)| c)
}

/// Rule 2 of \[BR91\]: cut at an inflection of the signature, where the
/// discrete Laplacian `Δ_k = σ_{k−1} − 2σ_k + σ_{k+1}` (interior planes only)
/// changes sign between planes `k` and `k + 1`: the edge of a step in the tag
/// density, such as the inner corner of an L. The cut goes between the two
/// planes. The strongest crossing, largest `|Δ_{k+1} − Δ_k|`, wins; ties go to
/// the one nearest the centre, then the longer side, then the lower direction.
fn inflection_cut<const D: usize>(node: &Node<D>, m: i64) -> Option<Cut> {
    let mut best = None;
    for d in 0..D {
        let sig = &node.sig[d];
        let n = sig.len() as i64;
        if sig.len() < 4 {
            continue;
        }
        // lap[j] is Δ at plane j + 1.
        let lap: Vec<i64> = sig.windows(3).map(|w| w[0] - 2 * w[1] + w[2]).collect();
        for (j, w) in lap.windows(2).enumerate() {
            let crosses = (w[0] > 0 && w[1] < 0) || (w[0] < 0 && w[1] > 0);
            // Between planes j + 1 and j + 2: the upper part starts at j + 2.
            let at = j as i64 + 2;
            if crosses && legal(n, at, m) {
                let key = ((w[1] - w[0]).abs(), -(2 * at - n).abs(), n, -(d as i64));
                keep_best(&mut best, key, Cut { dir: d, at });
            }
        }
    }
    best.map(|(_, c)| c)
}

/// Rule 3 of \[BR91\]: bisect the longest side (the lowest direction among
/// equals) when both halves keep `min_patch` cells; if the longest side cannot
/// be bisected, no side can.
fn bisect_cut<const D: usize>(node: &Node<D>, m: i64) -> Option<Cut> {
    let mut dir = 0;
    for d in 1..D {
        if node.bx.len(d) > node.bx.len(dir) {
            dir = d;
        }
    }
    let n = node.bx.len(dir);
    let at = n / 2;
    (D > 0 && legal(n, at, m)).then_some(Cut { dir, at })
}

/// Order of returned boxes: by lower corner, direction `D − 1` slowest, then by
/// upper corner likewise.
fn box_order<const D: usize>(a: &IBox<D>, b: &IBox<D>) -> Ordering {
    for d in (0..D).rev() {
        match a.lo[d].cmp(&b.lo[d]) {
            Ordering::Equal => {}
            o => return o,
        }
    }
    for d in (0..D).rev() {
        match a.hi[d].cmp(&b.hi[d]) {
            Ordering::Equal => {}
            o => return o,
        }
    }
    Ordering::Equal
}

/// Cover the tagged cells with disjoint boxes by the Berger–Rigoutsos algorithm
/// \[BR91\].
///
/// Starting from the bounding box of all tags, each box is, in turn:
/// * **accepted** when its efficiency (tagged cells / cells) is at least
///   `p.efficiency` and no side exceeds `p.max_patch`;
/// * otherwise, if it is inefficient, **cut** in two by the first rule that
///   finds a legal cut — one leaving both halves at least `p.min_patch` long in
///   the cut direction:
///   1. at a *hole* of a signature (a plane with no tag; see `hole_cut`),
///   2. at the strongest *inflection* of a signature (the largest zero crossing
///      of its discrete Laplacian; see `inflection_cut`),
///   3. by *bisecting* the longest side;
/// * otherwise, if a side exceeds `p.max_patch` (an efficient box, or one that
///   cannot be cut), **split** evenly into pieces of at most `p.max_patch`
///   cells per side, as by [`IBox::chop`];
/// * otherwise (inefficient but every side shorter than `2 * p.min_patch`)
///   **accepted** as it is.
///
/// Every half or piece is shrunk to the bounding box of its tags (dropped if it
/// has none) and treated the same way. Signatures are histograms of the
/// box's tags, so each box costs its tags plus its sides, whatever the size
/// of the region.
///
/// The result covers every tag, is pairwise disjoint, lies in `tags.region()`,
/// has a tag in every box and no side longer than `max_patch`; a box below the
/// efficiency threshold has every side shorter than `2 * min_patch`. It is
/// deterministic and sorted by lower corner, direction `D − 1` slowest. Boxes
/// may be smaller than `min_patch` (a lone tag gives a one-cell box).
pub fn cluster<const D: usize>(tags: &TagMap<D>, p: &ClusterParams) -> Vec<IBox<D>> {
    if tags.is_empty() {
        return Vec::new();
    }
    let threshold = if p.efficiency.is_nan() {
        1.0
    } else {
        p.efficiency.clamp(0.0, 1.0)
    };
    let min_patch = p.min_patch.max(1);
    let max_patch = p.max_patch.max(1);
    let all: Vec<IVec<D>> = tags.tagged().collect();

    let mut out = Vec::new();
    // Work list instead of recursion: hole cuts can peel thin slices one at a
    // time, and the depth must not be limited by the call stack.
    let mut work: Vec<Node<D>> = bound(&tags.region, &all).into_iter().collect();
    while let Some(node) = work.pop() {
        let fits = (0..D).all(|d| node.bx.len(d) <= max_patch);
        let efficient = node.tags as f64 / node.bx.num_cells() as f64 >= threshold;
        if efficient && fits {
            out.push(node.bx);
            continue;
        }
        let cut = if efficient {
            None
        } else {
            hole_cut(&node, min_patch)
                .or_else(|| inflection_cut(&node, min_patch))
                .or_else(|| bisect_cut(&node, min_patch))
        };
        if let Some(Cut { dir, at }) = cut {
            let mut lower = node.bx;
            lower.hi[dir] = node.bx.lo[dir] + at - 1;
            let mut upper = node.bx;
            upper.lo[dir] = node.bx.lo[dir] + at;
            work.extend(bound(&lower, &node.cells));
            work.extend(bound(&upper, &node.cells));
        } else if !fits {
            for piece in node.bx.chop([max_patch; D]) {
                work.extend(bound(&piece, &node.cells));
            }
        } else {
            out.push(node.bx);
        }
    }
    out.sort_by(box_order);
    out
}

// ---------------------------------------------------------------------------
// Box-list calculus for proper nesting
// ---------------------------------------------------------------------------

/// The part of `boxes` inside the union of `allowed`, as disjoint boxes sorted
/// like [`cluster`]'s output: each box is intersected with each allowed box.
/// With disjoint lists (the intended use: clustered boxes clipped to the next
/// coarser level's boxes, refined and shrunk by the nesting buffer) the pieces
/// are disjoint by construction; overlapping inputs are tolerated, pieces
/// already returned being subtracted, so the result is always disjoint and its
/// union is exactly `(∪ boxes) ∩ (∪ allowed)`. Pieces may hold no tag and be
/// smaller than a minimum patch size.
pub fn clip_to<const D: usize>(boxes: &[IBox<D>], allowed: &[IBox<D>]) -> Vec<IBox<D>> {
    let mut out: Vec<IBox<D>> = Vec::new();
    for b in boxes {
        for a in allowed {
            let Some(c) = b.intersect(a) else {
                continue;
            };
            let mut pieces = vec![c];
            for o in &out {
                if pieces.is_empty() {
                    break;
                }
                if o.intersects(&c) {
                    pieces = pieces.iter().flat_map(|q| q.difference(o)).collect();
                }
            }
            out.extend(pieces);
        }
    }
    out.sort_by(box_order);
    out
}

/// Whether `b` is covered by the union of `boxes` (an empty `b` always is).
/// The boxes are meant to be disjoint, as a level's are, but overlaps do not
/// make the answer wrong: `b` is reduced by set difference.
pub fn box_union_contains<const D: usize>(boxes: &[IBox<D>], b: &IBox<D>) -> bool {
    if b.is_empty() {
        return true;
    }
    // Necessary condition, cheap: the overlaps must add up to at least |b|.
    let overlap: i64 = boxes
        .iter()
        .filter_map(|a| a.intersect(b))
        .map(|c| c.num_cells())
        .sum();
    if overlap < b.num_cells() {
        return false;
    }
    let mut rest = vec![*b];
    for a in boxes {
        if rest.is_empty() {
            break;
        }
        if a.intersects(b) {
            rest = rest.iter().flat_map(|r| r.difference(a)).collect();
        }
    }
    rest.is_empty()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::BTreeSet;

    fn efficiency<const D: usize>(tags: &TagMap<D>, b: &IBox<D>) -> f64 {
        tags.count_in(b) as f64 / b.num_cells() as f64
    }

    /// Every guarantee of [`cluster`], checked by brute force.
    fn check<const D: usize>(
        tags: &TagMap<D>,
        p: &ClusterParams,
        boxes: &[IBox<D>],
    ) -> Result<(), String> {
        let region = tags.region();
        for b in boxes {
            if b.is_empty() || !region.contains_box(b) {
                return Err(format!("{b:?} empty or outside {region:?}"));
            }
            if tags.count_in(b) == 0 {
                return Err(format!("{b:?} has no tag"));
            }
            if (0..D).any(|d| b.len(d) > p.max_patch) {
                return Err(format!("{b:?} longer than {}", p.max_patch));
            }
            let could_cut = (0..D).any(|d| b.len(d) >= 2 * p.min_patch);
            if could_cut && efficiency(tags, b) < p.efficiency {
                return Err(format!(
                    "{b:?} has efficiency {} < {} but could be cut",
                    efficiency(tags, b),
                    p.efficiency
                ));
            }
        }
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[i + 1..] {
                if a.intersects(b) {
                    return Err(format!("{a:?} and {b:?} overlap"));
                }
            }
        }
        for t in tags.tagged() {
            if !boxes.iter().any(|b| b.contains(t)) {
                return Err(format!("tag {t:?} not covered"));
            }
        }
        let covered: i64 = boxes.iter().map(|b| tags.count_in(b)).sum();
        if covered != tags.count() {
            return Err(format!("boxes hold {covered} of {} tags", tags.count()));
        }
        if boxes
            .windows(2)
            .any(|w| box_order(&w[0], &w[1]) != Ordering::Less)
        {
            return Err(format!("not sorted: {boxes:?}"));
        }
        Ok(())
    }

    /// The same tags entered in the opposite order.
    fn reversed<const D: usize>(tags: &TagMap<D>) -> TagMap<D> {
        let mut t = TagMap::new(tags.region());
        let cells: Vec<_> = tags.tagged().collect();
        for p in cells.into_iter().rev() {
            t.set(p);
        }
        t
    }

    fn arb_tags_2d() -> impl Strategy<Value = TagMap<2>> {
        (
            (-10i64..10, -10i64..10, 1i64..=40, 1i64..=40),
            prop::collection::vec((0i64..40, 0i64..40, 0i64..12, 0i64..12), 0..5),
            prop::collection::vec((0i64..40, 0i64..40), 0..40),
        )
            .prop_map(|((x, y, w, h), rects, points)| {
                let region = IBox::new([x, y], [x + w - 1, y + h - 1]);
                let mut t = TagMap::new(region);
                for (a, b, rw, rh) in rects {
                    let lo = [x + a % w, y + b % h];
                    t.set_box(&IBox::new(lo, [lo[0] + rw, lo[1] + rh]));
                }
                for (a, b) in points {
                    t.set([x + a % w, y + b % h]);
                }
                t
            })
    }

    fn arb_tags_3d() -> impl Strategy<Value = TagMap<3>> {
        (
            (1i64..=12, 1i64..=12, 1i64..=12),
            prop::collection::vec((0i64..12, 0i64..12, 0i64..12, 0i64..5), 0..3),
            prop::collection::vec((0i64..12, 0i64..12, 0i64..12), 0..40),
        )
            .prop_map(|((w, h, l), rects, points)| {
                let region = IBox::new([0, -3, 5], [w - 1, h - 4, l + 4]);
                let mut t = TagMap::new(region);
                for (a, b, c, s) in rects {
                    let lo = [a % w, b % h - 3, c % l + 5];
                    t.set_box(&IBox::new(lo, [lo[0] + s, lo[1] + s, lo[2] + s]));
                }
                for (a, b, c) in points {
                    t.set([a % w, b % h - 3, c % l + 5]);
                }
                t
            })
    }

    fn arb_params() -> impl Strategy<Value = ClusterParams> {
        (0.3f64..0.95, 1i64..5, 1i64..40).prop_map(|(efficiency, min_patch, max_patch)| {
            ClusterParams {
                efficiency,
                min_patch,
                max_patch,
            }
        })
    }

    fn arb_boxes() -> impl Strategy<Value = Vec<IBox<2>>> {
        prop::collection::vec((-15i64..15, -15i64..15, 0i64..10, 0i64..10), 0..8).prop_map(|v| {
            v.into_iter()
                .map(|(x, y, w, h)| IBox::new([x, y], [x + w, y + h]))
                .collect()
        })
    }

    /// The boxes that do not meet an earlier one (a disjoint list).
    fn disjoint(boxes: &[IBox<2>]) -> Vec<IBox<2>> {
        let mut out: Vec<IBox<2>> = Vec::new();
        for b in boxes {
            if !out.iter().any(|o| o.intersects(b)) {
                out.push(*b);
            }
        }
        out
    }

    fn cells(boxes: &[IBox<2>]) -> BTreeSet<[i64; 2]> {
        boxes.iter().flat_map(|b| b.iter()).collect()
    }

    fn check_clip(boxes: &[IBox<2>], allowed: &[IBox<2>]) -> Result<(), TestCaseError> {
        let out = clip_to(boxes, allowed);
        let mut seen = BTreeSet::new();
        for o in &out {
            prop_assert!(!o.is_empty());
            prop_assert!(box_union_contains(allowed, o), "{:?} outside allowed", o);
            prop_assert!(box_union_contains(boxes, o), "{:?} outside input", o);
            for c in o.iter() {
                prop_assert!(seen.insert(c), "clipped boxes overlap at {:?}", c);
            }
        }
        let expect: BTreeSet<_> = cells(boxes)
            .intersection(&cells(allowed))
            .copied()
            .collect();
        prop_assert_eq!(seen, expect);
        prop_assert!(
            out.windows(2)
                .all(|w| box_order(&w[0], &w[1]) == Ordering::Less)
        );
        Ok(())
    }

    #[test]
    fn default_params() {
        let p = ClusterParams::default();
        assert_eq!((p.efficiency, p.min_patch, p.max_patch), (0.7, 3, 64));
    }

    /// A node along direction 0 with signature `sig` (one plane thick in y).
    fn line_node(sig: &[i64]) -> Node<2> {
        let tags = sig.iter().sum();
        Node {
            bx: IBox::new([0, 0], [sig.len() as i64 - 1, 0]),
            sig: [sig.to_vec(), vec![tags]],
            tags,
            cells: Vec::new(),
        }
    }

    #[test]
    fn cut_rules_on_signatures() {
        let cut = |at| Some(Cut { dir: 0, at });
        // Holes: runs 1..=2 (widest) and 5; a cut must leave m planes each side.
        let holes = line_node(&[3, 0, 0, 3, 3, 0, 3, 3, 3, 3]);
        assert_eq!(hole_cut(&holes, 1), cut(3));
        assert_eq!(hole_cut(&holes, 3), cut(3));
        assert_eq!(hole_cut(&holes, 4), cut(5)); // the wide run is too near x = 0
        assert_eq!(hole_cut(&holes, 5), cut(5));
        assert_eq!(hole_cut(&holes, 6), None);
        assert_eq!(hole_cut(&line_node(&[1, 2, 3]), 1), None);
        // A step: Δ = 0, −4, 4, 0, … crosses zero between planes 2 and 3.
        let step = line_node(&[5, 5, 5, 1, 1, 1, 1, 1]);
        assert_eq!(inflection_cut(&step, 3), cut(3));
        assert_eq!(inflection_cut(&step, 4), None);
        // Two steps: the stronger (|ΔΔ| = 12 at 9) beats the central one (2 at 5).
        let steps = line_node(&[2, 2, 2, 2, 2, 3, 3, 3, 3, 9, 9, 9]);
        assert_eq!(inflection_cut(&steps, 1), cut(9));
        assert_eq!(inflection_cut(&steps, 3), cut(9));
        assert_eq!(inflection_cut(&steps, 4), cut(5));
        // A ramp has Δ = 0, 4, 0, 0, −4, 0: no strict sign change, no cut.
        assert_eq!(
            inflection_cut(&line_node(&[1, 1, 1, 5, 9, 13, 13, 13]), 1),
            None
        );
        // Bisection of the longest side, lowest direction among equals.
        let mut node = line_node(&[1; 10]);
        node.bx = IBox::new([0, 0], [9, 11]);
        assert_eq!(bisect_cut(&node, 3), Some(Cut { dir: 1, at: 6 }));
        node.bx = IBox::new([0, 0], [9, 9]);
        assert_eq!(bisect_cut(&node, 5), cut(5));
        assert_eq!(bisect_cut(&node, 6), None);
    }

    #[test]
    fn tag_map_basics() {
        let mut t = TagMap::new(IBox::new([-2, 3], [5, 9]));
        assert!(t.is_empty());
        t.set([-2, 3]);
        t.set([-2, 3]);
        t.set([5, 9]);
        t.set([6, 9]); // outside: ignored
        assert_eq!(t.count(), 2);
        assert!(t.get([-2, 3]) && t.get([5, 9]));
        assert!(!t.get([6, 9]) && !t.get([0, 0]) && !t.get([0, 5]));
        assert_eq!(t.count_in(&IBox::new([-10, -10], [0, 5])), 1);
        assert_eq!(t.count_in(&IBox::new([100, 100], [101, 101])), 0);
        t.set_box(&IBox::new([4, 8], [20, 20]));
        // Clipped to [4, 5] x [8, 9]; (5, 9) was already tagged.
        assert_eq!(t.count(), 5);
        assert_eq!(t.tagged().count(), 5);
        assert!(TagMap::<3>::new(IBox::empty()).buffered(2).is_empty());
    }

    #[test]
    fn empty_tags_give_no_boxes() {
        let t = TagMap::new(IBox::new([0, 0, 0], [7, 7, 7]));
        assert!(cluster(&t, &ClusterParams::default()).is_empty());
    }

    #[test]
    fn buffered_dilates_and_clips() {
        let mut t = TagMap::new(IBox::new([0, 0], [9, 9]));
        t.set([0, 0]);
        t.set([5, 5]);
        let b1 = t.buffered(1);
        // The corner tag is clipped to 2x2, the interior one gives 3x3.
        assert_eq!(b1.count(), 4 + 9);
        assert!(b1.get([1, 1]) && b1.get([4, 6]) && b1.get([6, 4]));
        assert!(!b1.get([2, 0]) && !b1.get([3, 5]) && !b1.get([-1, 0]));
        let b2 = t.buffered(2);
        assert_eq!(b2.count_in(&IBox::new([0, 0], [2, 2])), 9);
        assert_eq!(b2.count(), b2.tagged().count() as i64);
        assert_eq!(t.buffered(0), t);
        assert_eq!(t.buffered(100).count(), 100);
    }

    #[test]
    fn two_separated_blobs_are_cut_at_the_hole() {
        let p = ClusterParams::default();
        let a = IBox::new([2, 3], [8, 9]);
        let b = IBox::new([18, 5], [25, 12]);
        let mut t = TagMap::new(IBox::new([0, 0], [29, 19]));
        t.set_box(&a);
        t.set_box(&b);
        let boxes = cluster(&t, &p);
        assert_eq!(boxes, vec![a, b]);
        check(&t, &p, &boxes).unwrap();

        // The same across direction 1, the blobs overlapping in x.
        let a = IBox::new([2, 1], [12, 6]);
        let b = IBox::new([6, 14], [20, 18]);
        let mut t = TagMap::new(IBox::new([0, 0], [29, 19]));
        t.set_box(&a);
        t.set_box(&b);
        assert_eq!(cluster(&t, &p), vec![a, b]);
    }

    #[test]
    fn holes_come_before_bisection() {
        // Two rows with x-ranges side by side: the x signature is flat (no hole,
        // no inflection), so only the hole of the y signature separates them
        // exactly; bisecting x first would split the upper row at x = 4.
        let p = ClusterParams::default();
        let a = IBox::new([0, 0], [2, 0]);
        let b = IBox::new([3, 7], [8, 7]);
        let mut t = TagMap::new(IBox::new([0, 0], [15, 15]));
        t.set_box(&a);
        t.set_box(&b);
        assert_eq!(cluster(&t, &p), vec![a, b]);
    }

    #[test]
    fn l_shape_is_cut_at_the_inflection() {
        let p = ClusterParams::default();
        let mut t = TagMap::new(IBox::new([0, 0], [31, 31]));
        t.set_box(&IBox::new([0, 0], [19, 4]));
        t.set_box(&IBox::new([0, 5], [4, 19]));
        let boxes = cluster(&t, &p);
        check(&t, &p, &boxes).unwrap();
        assert!(boxes.len() >= 2, "{boxes:?}");
        assert!(boxes.iter().all(|b| efficiency(&t, b) >= 0.7));
        // No hole anywhere: the inflection cut at x = 5 splits it exactly.
        assert_eq!(
            boxes,
            vec![IBox::new([0, 0], [4, 19]), IBox::new([5, 0], [19, 4])]
        );
    }

    #[test]
    fn single_tag_gives_one_cell_box() {
        let mut t = TagMap::new(IBox::new([-5, -5], [5, 5]));
        t.set([3, -4]);
        let boxes = cluster(&t, &ClusterParams::default());
        assert_eq!(boxes, vec![IBox::new([3, -4], [3, -4])]);
    }

    #[test]
    fn full_region_is_chopped_to_max_patch() {
        let p = ClusterParams {
            max_patch: 32,
            ..ClusterParams::default()
        };
        let region = IBox::new([0, 0], [99, 49]);
        let mut t = TagMap::new(region);
        t.set_box(&region);
        let boxes = cluster(&t, &p);
        check(&t, &p, &boxes).unwrap();
        // 100 = 4 x 25 and 50 = 2 x 25: even pieces, as IBox::chop.
        assert_eq!(boxes.len(), 8);
        assert!(boxes.iter().all(|b| b.shape() == [25, 25]));
        let mut expect = region.chop([32, 32]);
        expect.sort_by(box_order);
        assert_eq!(boxes, expect);
    }

    #[test]
    fn diagonal_is_bisected_down_to_min_patch() {
        // No holes, no inflections: only bisection applies, until the sides
        // fall below 2 * min_patch.
        let mut t = TagMap::new(IBox::new([0, 0], [15, 15]));
        for i in 0..16 {
            t.set([i, i]);
        }
        let p = ClusterParams {
            min_patch: 2,
            ..ClusterParams::default()
        };
        let boxes = cluster(&t, &p);
        check(&t, &p, &boxes).unwrap();
        let expect: Vec<_> = (0..8)
            .map(|k| IBox::new([2 * k, 2 * k], [2 * k + 1, 2 * k + 1]))
            .collect();
        assert_eq!(boxes, expect);
        let p1 = ClusterParams { min_patch: 1, ..p };
        assert_eq!(cluster(&t, &p1).len(), 16);
    }

    #[test]
    fn min_patch_forbids_short_cuts() {
        let mut t = TagMap::new(IBox::new([0, 0], [19, 19]));
        t.set([0, 0]);
        t.set([3, 3]);
        let p3 = ClusterParams::default();
        // A 4x4 box cannot be cut into sides of 3: kept, though inefficient.
        assert_eq!(cluster(&t, &p3), vec![IBox::new([0, 0], [3, 3])]);
        let p1 = ClusterParams { min_patch: 1, ..p3 };
        assert_eq!(
            cluster(&t, &p1),
            vec![IBox::new([0, 0], [0, 0]), IBox::new([3, 3], [3, 3])]
        );
    }

    #[test]
    fn two_blobs_in_3d() {
        let p = ClusterParams::default();
        let a = IBox::new([1, 1, 1], [5, 5, 5]);
        let b = IBox::new([12, 10, 2], [17, 15, 8]);
        let mut t = TagMap::new(IBox::new([0, 0, 0], [19, 19, 19]));
        t.set_box(&a);
        t.set_box(&b);
        let boxes = cluster(&t, &p);
        check(&t, &p, &boxes).unwrap();
        assert_eq!(boxes, vec![a, b]);
        // Buffered by 2 they are still apart (gap of 6 cells in x).
        let tb = t.buffered(2);
        let boxes = cluster(&tb, &p);
        check(&tb, &p, &boxes).unwrap();
        assert_eq!(
            boxes,
            vec![
                IBox::new([0, 0, 0], [7, 7, 7]),
                IBox::new([10, 8, 0], [19, 17, 10])
            ]
        );
    }

    #[test]
    fn union_contains_unit() {
        let b = IBox::new([0, 0], [9, 9]);
        let pieces = b.chop([4, 4]);
        assert!(box_union_contains(&pieces, &b));
        assert!(!box_union_contains(&pieces[1..], &b));
        assert!(box_union_contains(&pieces[1..], &pieces[1]));
        assert!(box_union_contains(&[], &IBox::<2>::empty()));
        assert!(!box_union_contains(&[], &b));
        assert!(!box_union_contains(&pieces, &b.grow(1)));
    }

    #[test]
    fn clip_to_unit() {
        let boxes = [IBox::new([0, 0], [9, 9]), IBox::new([20, 0], [29, 9])];
        let allowed = [IBox::new([5, 5], [24, 14])];
        assert_eq!(
            clip_to(&boxes, &allowed),
            vec![IBox::new([5, 5], [9, 9]), IBox::new([20, 5], [24, 9])]
        );
        assert!(clip_to(&boxes, &[]).is_empty());
    }

    proptest! {
        #[test]
        fn cluster_2d_meets_its_guarantees(tags in arb_tags_2d(), p in arb_params()) {
            let boxes = cluster(&tags, &p);
            check(&tags, &p, &boxes).map_err(TestCaseError::fail)?;
            prop_assert_eq!(&cluster(&tags, &p), &boxes);
            prop_assert_eq!(&cluster(&reversed(&tags), &p), &boxes);
        }

        #[test]
        fn cluster_2d_default_params(tags in arb_tags_2d()) {
            let p = ClusterParams::default();
            let boxes = cluster(&tags, &p);
            check(&tags, &p, &boxes).map_err(TestCaseError::fail)?;
        }

        #[test]
        fn cluster_3d_meets_its_guarantees(tags in arb_tags_3d(), p in arb_params()) {
            let boxes = cluster(&tags, &p);
            check(&tags, &p, &boxes).map_err(TestCaseError::fail)?;
            prop_assert_eq!(&cluster(&reversed(&tags), &p), &boxes);
        }

        #[test]
        fn buffered_is_max_norm_dilation(tags in arb_tags_2d(), n in 0i64..5) {
            let b = tags.buffered(n);
            prop_assert_eq!(b.region(), tags.region());
            let src: Vec<_> = tags.tagged().collect();
            for q in tags.region().iter() {
                let expect = src
                    .iter()
                    .any(|p| (p[0] - q[0]).abs() <= n && (p[1] - q[1]).abs() <= n);
                prop_assert_eq!(b.get(q), expect, "cell {:?}", q);
            }
            prop_assert_eq!(b.count(), b.tagged().count() as i64);
        }

        /// The sparse map answers as a dense one would: tagged cells in
        /// storage order (direction 0 fastest), counts in any box.
        #[test]
        fn sparse_tags_count_and_order_as_dense_ones(
            tags in arb_tags_2d(),
            (x, y, w, h) in (-20i64..40, -20i64..40, 1i64..30, 1i64..30),
        ) {
            let dense: Vec<_> = tags.region().iter().filter(|q| tags.get(*q)).collect();
            prop_assert_eq!(tags.tagged().collect::<Vec<_>>(), dense);
            let b = IBox::new([x, y], [x + w - 1, y + h - 1]);
            let brute = b.iter().filter(|q| tags.get(*q)).count() as i64;
            prop_assert_eq!(tags.count_in(&b), brute);
        }

        #[test]
        fn clip_to_is_the_exact_intersection(boxes in arb_boxes(), allowed in arb_boxes()) {
            check_clip(&disjoint(&boxes), &disjoint(&allowed))?;
            check_clip(&boxes, &allowed)?;
        }

        #[test]
        fn union_contains_matches_brute_force(
            boxes in arb_boxes(),
            (x, y, w, h) in (-16i64..16, -16i64..16, 0i64..8, 0i64..8),
        ) {
            let boxes = disjoint(&boxes);
            let inside = |c: [i64; 2]| boxes.iter().any(|a| a.contains(c));
            let mut probes = vec![IBox::new([x, y], [x + w, y + h])];
            for a in &boxes {
                probes.push(*a);
                probes.push(a.grow(1));
                probes.push(a.grow_dir(0, 0, 1));
            }
            for b in &probes {
                prop_assert_eq!(box_union_contains(&boxes, b), b.iter().all(inside), "{:?}", b);
            }
        }
    }
}
