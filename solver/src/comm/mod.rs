//! Ownership of patches across processes, behind a small trait so that the
//! distributed build (rsmpi, the `mpi` feature) plugs in without touching the
//! numerics. The serial implementation owns everything and reduces trivially.
//!
//! Reductions must be deterministic: implementations combine per-rank partial
//! results in rank order, so results do not depend on timing.

/// Communication between the processes that share a hierarchy.
pub trait Comm: Send + Sync + std::fmt::Debug {
    /// This process's rank.
    fn rank(&self) -> usize;
    /// Number of processes.
    fn size(&self) -> usize;
    /// Which rank owns patch `patch` of level `level` (load balance by cells).
    fn owner(&self, level: usize, patch: usize) -> usize;
    /// Global minimum.
    fn min(&self, x: f64) -> f64;
    /// Element-wise global sums, in place, combined in rank order.
    fn sum(&self, xs: &mut [f64]);
    /// Whether this process owns the patch.
    fn owns(&self, level: usize, patch: usize) -> bool {
        self.owner(level, patch) == self.rank()
    }
}

/// One process owns every patch.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Comm for Serial {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn owner(&self, _level: usize, _patch: usize) -> usize {
        0
    }
    fn min(&self, x: f64) -> f64 {
        x
    }
    fn sum(&self, _xs: &mut [f64]) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serial_owns_everything_and_reduces_to_itself() {
        let c = Serial;
        assert!(c.owns(3, 17));
        assert_eq!(c.min(2.5), 2.5);
        let mut v = [1.0, 2.0];
        c.sum(&mut v);
        assert_eq!(v, [1.0, 2.0]);
        assert_eq!((c.rank(), c.size()), (0, 1));
    }
}
