//! What a rank reads of a level while it builds another over it (regrid,
//! paper §4): the level's patches it owns, and [`window`]s of the others'.
//! The builder lists the boxes it reads of each source patch (in level
//! indices, ghosts included: a slope reads the neighbours of a cell), the
//! owners are asked for them in one message per rank and answer in one
//! more, and the reads go through [`LevelView::cell`] and
//! [`LevelView::node`], which locate a level index as [`Level::locate_cell`]
//! and [`Level::locate_node`] do and answer from the patch itself or from
//! its window at the same level index. So every value read is the bits the
//! source patch holds on its owner, and a level is built the same on any
//! number of ranks. One process owns every patch and exchanges nothing.

use super::level::Level;
use crate::boxes::IBox;
use crate::comm::{Wire, exchange_per_rank};
use crate::distribution::window;
use crate::mesh::patch::Patch;
use std::collections::BTreeMap;

/// The boxes a builder reads of the patches of a level: per patch, the
/// bounding box of what it asked for (level indices of cells; a cell's
/// nodes come with it).
#[derive(Clone, Debug, Default)]
pub struct Reads {
    boxes: BTreeMap<usize, IBox<2>>,
}

impl Reads {
    /// Nothing read yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Read cells `lo..=hi` (local indices, ghosts allowed) of patch `k` of
    /// `level`, with their nodes.
    pub fn cells(&mut self, level: &Level, k: usize, lo: [isize; 2], hi: [isize; 2]) {
        let base = level.boxes()[k].lo;
        let b = IBox::new(
            [base[0] + lo[0] as i64, base[1] + lo[1] as i64],
            [base[0] + hi[0] as i64, base[1] + hi[1] as i64],
        );
        self.boxes
            .entry(k)
            .and_modify(|e| *e = e.bounding(&b))
            .or_insert(b);
    }

    /// Read the cells `(i ± reach, j ± reach)` around local cell `(i, j)` of
    /// patch `k`, with their nodes.
    pub fn around_cell(&mut self, level: &Level, (k, i, j): (usize, isize, isize), reach: isize) {
        self.cells(level, k, [i - reach, j - reach], [i + reach, j + reach]);
    }

    /// Read the nodes `(i ± reach, j ± reach)` around local node `(i, j)` of
    /// patch `k`.
    pub fn around_node(&mut self, level: &Level, (k, i, j): (usize, isize, isize), reach: isize) {
        // The nodes of cells lo..=hi run to hi + 1.
        let hi = (reach - 1).max(0);
        self.cells(level, k, [i - reach, j - reach], [i + hi, j + hi]);
    }
}

/// A level as one rank reads it while building another: its own patches and
/// windows of the ones other ranks own.
pub struct LevelView<'a> {
    level: &'a Level,
    windows: Vec<Option<Patch>>,
}

impl<'a> LevelView<'a> {
    /// Fetch what `reads` lists of patches other ranks own (every rank calls
    /// it, with its own reads). Boxes are clipped to the patch's storage.
    pub fn fetch(level: &'a Level, reads: &Reads) -> Self {
        let mut windows: Vec<Option<Patch>> = (0..level.patches.len()).map(|_| None).collect();
        let comm = level.comm();
        if comm.size() == 1 {
            return Self { level, windows };
        }
        let dist = level.distribution();
        let mut asks: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
        for (&k, b) in &reads.boxes {
            if level.owns(k) {
                continue;
            }
            let Some(b) = b.intersect(&level.boxes()[k].grow(level.ng as i64)) else {
                continue;
            };
            (k, b.lo, b.hi).encode(&mut asks[dist.owner(k)]);
        }
        let mut answers: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
        for (from, bytes) in exchange_per_rank(comm, asks) {
            let mut rest = bytes.as_slice();
            while !rest.is_empty() {
                let (k, lo, hi) = <(usize, [i64; 2], [i64; 2])>::decode(&mut rest);
                k.encode(&mut answers[from]);
                window::encode(&level.patches[k], &IBox::new(lo, hi), &mut answers[from]);
            }
        }
        for (_, bytes) in exchange_per_rank(comm, answers) {
            let mut rest = bytes.as_slice();
            while !rest.is_empty() {
                let k = usize::decode(&mut rest);
                windows[k] = Some(window::decode(&mut rest));
            }
        }
        Self { level, windows }
    }

    /// The level viewed.
    pub fn level(&self) -> &'a Level {
        self.level
    }

    /// Patch `k`'s data as this rank reads it: the patch if this rank owns
    /// it, else its window (indexed by level index like the patch: read it
    /// through [`Patch::local`]).
    pub fn patch(&self, k: usize) -> &Patch {
        if self.level.owns(k) {
            &self.level.patches[k]
        } else {
            self.windows[k].as_ref().unwrap_or_else(|| {
                panic!("patch {k} of level {} was not fetched", self.level.index)
            })
        }
    }

    /// Local index `(i, j)` of patch `k` as the patch or window that holds it.
    fn at(&self, (k, i, j): (usize, isize, isize)) -> (&Patch, isize, isize) {
        if self.level.owns(k) {
            return (&self.level.patches[k], i, j);
        }
        let lo = self.level.boxes()[k].lo;
        let w = self.patch(k);
        let (wi, wj) = w.local([lo[0] + i as i64, lo[1] + j as i64]);
        (w, wi, wj)
    }

    /// The patch (or window) holding interior cell `g`, as
    /// [`Level::locate_cell`] finds it, and the cell's local index there.
    pub fn cell(&self, g: [i64; 2]) -> Option<(&Patch, isize, isize)> {
        Some(self.at(self.level.locate_cell(g)?))
    }

    /// The patch (or window) holding node `g`, as [`Level::locate_node`]
    /// finds its owner, and the node's local index there.
    pub fn node(&self, g: [i64; 2]) -> Option<(&Patch, isize, isize)> {
        Some(self.at(self.level.locate_node(g)?))
    }
}
