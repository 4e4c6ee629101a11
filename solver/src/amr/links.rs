//! Where a fine patch takes its values on the coarser level (paper §4.3):
//! the coarse cell and bilinear weights of each interface node and of each
//! ghost node no patch of the fine level covers, and the coarse cell of each
//! such ghost cell. Built by `interlevel::coarse_links` at every regrid.

/// A value interpolated from a coarse cell's four nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoarseSource {
    /// Coarse patch.
    pub patch: usize,
    /// Storage indices of the coarse cell's nodes (SW, SE, NE, NW).
    pub nodes: [usize; 4],
    /// Bilinear weights.
    pub w: [f64; 4],
}

/// The coarse sources of a fine patch: of its interface nodes (whose motion
/// the coarse level prescribes), and of its ghost nodes and ghost cells that no
/// patch of the fine level covers but that lie in the domain.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoarseLinks {
    /// The source of each interface node, in the order of the patch's
    /// [`crate::bc::Interface::nodes`].
    pub interface: Vec<CoarseSource>,
    /// Ghost node storage index and its source.
    pub ghost_nodes: Vec<(usize, CoarseSource)>,
    /// Ghost cell storage index, coarse patch and coarse cell storage index.
    pub ghost_cells: Vec<(usize, usize, usize)>,
}
