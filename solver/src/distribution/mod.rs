//! Who holds which patch ([`map`]), and the plans that move data between
//! patches: the same-level ghost copies ([`ghost`]), packed into messages
//! from the patches that own the sources and unpacked into the patches that
//! own the destinations, so that one code path serves one process and many;
//! and the [`window`]s a rebuild of a level reads of patches other ranks own.
//! A [`layout::Layout`] holds a level's boxes, owners, ranks and ghost plan
//! in any dimension.

pub mod ghost;
pub mod layout;
pub mod map;
pub mod window;

pub use map::DistributionMap;
