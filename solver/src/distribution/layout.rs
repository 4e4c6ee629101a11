//! A level's patches as every rank sees them, in any dimension: their boxes
//! (indexed for intersection queries), who owns each, the ranks, and the
//! same-level ghost plan with its message buffers. The 2D level
//! (`amr::level::Level`) and the 3D level of blocks (`amr::hex_level`) hold
//! one beside their patches' data and run their ghost copies through it.

use super::DistributionMap;
use super::ghost::{ExchangeBuffers, GhostPlan, GhostStore, exchange};
use crate::boxes::{BoxArray, Domain, IBox};
use crate::comm::Comm;
use std::sync::Arc;

/// The boxes, owners, ranks and ghost plan of one level.
#[derive(Clone, Debug)]
pub struct Layout<const D: usize> {
    boxes: BoxArray<D>,
    dist: DistributionMap,
    comm: Arc<dyn Comm>,
    plan: GhostPlan<D>,
    buffers: ExchangeBuffers,
}

impl<const D: usize> Layout<D> {
    /// The layout of patches with interiors `boxes` (disjoint, in `domain`)
    /// and `ng` ghost layers, spread over the ranks of `comm` along a
    /// space-filling curve balanced by cell count.
    pub fn new(boxes: &[IBox<D>], domain: &Domain<D>, ng: usize, comm: Arc<dyn Comm>) -> Self {
        let dist = DistributionMap::for_level(boxes, comm.size());
        let boxes = BoxArray::new(boxes.to_vec());
        let plan = GhostPlan::build(&boxes, domain, ng as i64);
        Layout {
            boxes,
            dist,
            comm,
            plan,
            buffers: ExchangeBuffers::default(),
        }
    }

    /// The patch boxes, indexed.
    pub fn boxes(&self) -> &BoxArray<D> {
        &self.boxes
    }

    /// Who owns which patch.
    pub fn dist(&self) -> &DistributionMap {
        &self.dist
    }

    /// The ranks.
    pub fn comm(&self) -> &dyn Comm {
        &*self.comm
    }

    /// A handle on the ranks, to spread another level over them.
    pub fn shared_comm(&self) -> Arc<dyn Comm> {
        self.comm.clone()
    }

    /// Whether this rank owns patch `k`.
    #[inline]
    pub fn owns(&self, k: usize) -> bool {
        self.dist.owns(self.comm.rank(), k)
    }

    /// The same patches spread over the ranks of `comm` instead.
    pub fn spread_over(&mut self, comm: Arc<dyn Comm>) {
        self.dist = DistributionMap::for_level(self.boxes.boxes(), comm.size());
        self.comm = comm;
    }

    /// The same-level copies of `slots` into the patches this rank owns
    /// ([`exchange`]).
    pub fn exchange<P: GhostStore<D>>(&mut self, patches: &mut [P], slots: &[P::Slot]) {
        exchange(
            patches,
            &self.plan,
            &self.dist,
            &*self.comm,
            &mut self.buffers,
            slots,
        );
    }

    /// The copies of another `plan` (with its own `buffers`) over this
    /// layout's owners and ranks.
    pub fn exchange_with<P: GhostStore<D>>(
        &self,
        patches: &mut [P],
        plan: &GhostPlan<D>,
        buffers: &mut ExchangeBuffers,
        slots: &[P::Slot],
    ) {
        exchange(patches, plan, &self.dist, &*self.comm, buffers, slots);
    }
}
