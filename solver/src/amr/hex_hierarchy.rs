//! A hierarchy of 3D levels of hexahedral blocks on the moving mesh (paper
//! §4), for an odd refinement ratio r: every coarse node coincides with a
//! fine node, and the fine nodes r·I + {−h..h}³ (h = (r − 1)/2) belong to
//! coarse node I alone. Each finer level is a set of blocks inside the
//! coarser one (properly nested: one coarse cell of margin inside it, or
//! the domain's faces); the levels integrate as the 2D hierarchy does
//! (`amr::integrate`; Berger & Colella 1989 §3):
//!
//! ```text
//! advance(ℓ, Δt):  Lagrange step of level ℓ by Δt
//!                  for k in 0..n (n = r when subcycling, else 1):
//!                     ghosts of ℓ+1 beyond the interface from level ℓ at
//!                     θ = k/n (predicted ghosts at (k+1)/n), interface
//!                     velocities at θ = (k+1)/n
//!                     advance(ℓ+1, Δt/n), its interface impulses summed
//!                  reflux, then coarsen level ℓ+1 onto level ℓ (eq. 21)
//! ```
//!
//! * **Interface** (§4.3). The fine nodes on the boundary of a finer
//!   level's region move with the coarser level: their velocity is the
//!   trilinear interpolation in the coarse cell (bilinear on its face) of
//!   the coarse nodes' velocities, linear in time over the coarse step.
//!   The coarse nodes move by the trapezoid rule over the same interval, so
//!   the fine interface nodes stay on the interpolated coarse faces. Ghost
//!   nodes beyond the interface take the interpolated positions and
//!   velocities, ghost cells their coarse cell's fields; they feed stencils.
//! * **Reflux**. Over a coarse step the coarse level moved each interface
//!   node with the forces and nodal mass of the coarse cells on both sides;
//!   the composite node has the uncovered coarse cells' plus the fine
//!   cells': Δu = (m̃ Δu_c − Δt F̄_covered + G) / (m̃ − m_covered + M_f),
//!   with G and M_f the fine interface nodes' impulses and masses carried to
//!   the coarse nodes with the weights that drove them (the transpose of
//!   the interpolation). The faces' constraints are put back and the fine
//!   interface nodes take the corrected velocities.
//! * **Coarsening** (eq. 21). Coarse nodes whose cells the finer level all
//!   covers take their coincident fine node's position and their block's
//!   mass-weighted velocity (a constrained component keeps the coincident
//!   node's); covered coarse cells take the sums of mass and m e plus the
//!   kinetic energy the averaged velocities lose (corner by corner, m u²/16),
//!   the volume-weighted history, and the fine cells' total volume, the
//!   difference from the hexahedron's kept as the cell's volume defect.
//!   Mass and total energy of the covered cells are conserved to round-off.
//!
//! A level a finer one covers also advances under it; synchronisation
//! overwrites it there. The fine level's fields are built by the caller (a
//! static level at t = 0 from the scene's initial conditions on the fine
//! mesh, or [`refine_level`] from the coarser level, eq. 16–20) and the
//! coarser levels are synchronised from them at once. [`tag_level`] is eq.
//! 22 on a 3D level, for the regrids of dynamic AMR (not yet in scenes).
//! One process (threads inside the levels); the rank-distributed form is
//! the distributed issue's next step.

// Loops over `0..3` index several arrays at once.
#![allow(clippy::needless_range_loop)]

use super::cluster::TagMap;
use super::hex_level::{HexLevel, LevelFault, Slot3};
use super::tag::{Detector, Indicator, TagField};
use crate::boxes::IBox;
use crate::kernels::hex::geometry::hex_volume;
use crate::kernels::hex::interlevel::trilinear_weights;
use crate::kernels::hex::lagrange::{Block, DtLimit3, Params};
use crate::material::failure::failed;
use std::collections::BTreeMap;
use std::fmt;
use std::time::{Duration, Instant};

/// Values kept per coarse node: x, u at the coarse level's previous time
/// level, then at its current one.
const NODE_VALUES: usize = 12;
/// Values kept per coarse cell: density, pressure, sound speed, energy,
/// s (5), εp, hardening, damage at the current time level.
const CELL_VALUES: usize = 12;

/// Why a hierarchy cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum HierarchyError {
    /// The refinement ratio is not odd and at least 3.
    Ratio(i64),
    /// Level `level`'s domain is not its coarser level's refined by r.
    Domain {
        /// The level.
        level: usize,
    },
    /// A block of level `level` (its box in that level's cells) is not
    /// inside the coarser level with a coarse cell of margin.
    Nesting {
        /// The level.
        level: usize,
        /// The block's box.
        block: IBox<3>,
    },
    /// A block of a finer level is not a union of whole coarse cells.
    Alignment {
        /// The level.
        level: usize,
        /// The block's box.
        block: IBox<3>,
    },
    /// The levels are spread over more than one process.
    Distributed,
}

impl fmt::Display for HierarchyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HierarchyError::Ratio(r) => write!(f, "refinement ratio {r}: it must be odd and ≥ 3"),
            HierarchyError::Domain { level } => write!(
                f,
                "level {level}'s domain is not level {}'s refined by the ratio",
                level - 1
            ),
            HierarchyError::Nesting { level, block } => write!(
                f,
                "a box of level {level} ({:?}..{:?}) is not inside level {} with one coarse cell \
                 of margin (or the domain's faces)",
                block.lo,
                block.hi,
                level - 1
            ),
            HierarchyError::Alignment { level, block } => write!(
                f,
                "a box of level {level} ({:?}..{:?}) is not made of whole cells of level {}",
                block.lo,
                block.hi,
                level - 1
            ),
            HierarchyError::Distributed => {
                write!(
                    f,
                    "3D AMR runs on one process in this build (threads are fine)"
                )
            }
        }
    }
}

/// A failed hierarchy step: the level and its fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HierarchyFault {
    /// The level.
    pub level: usize,
    /// The level's fault.
    pub fault: LevelFault,
}

/// A fine node's coarse source: the coarse cell's eight nodes (entries of
/// [`Links::nodes`], corner a at offset (a & 1, (a >> 1) & 1, a >> 2)) and
/// the trilinear weights.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Source {
    /// The coarse cell (level index).
    cell: [i64; 3],
    nodes: [u32; 8],
    w: [f64; 8],
}

/// What a fine block reads of the coarser level, and its interface.
#[derive(Clone, Debug, Default)]
struct Links {
    /// Interface nodes (storage index, level index) and their sources.
    interface: Vec<(usize, [i64; 3], Source)>,
    /// Whether this block counts each interface node (each node of the
    /// level once: the first block holding it).
    counted: Vec<bool>,
    /// Per interface node, bit `a` set when the cell whose corner `a` it is
    /// lies in the level (the cells its impulse and mass come from; all in
    /// the block's computed range).
    covered: Vec<u8>,
    /// Ghost nodes no block of the level holds (storage index) and their
    /// sources.
    ghost_nodes: Vec<(usize, Source)>,
    /// Ghost cells no block of the level holds (storage index) and their
    /// coarse cell (an entry of `cells`).
    ghost_cells: Vec<(usize, u32)>,
    /// The coarse nodes read: (coarse block, storage index), each once.
    nodes: Vec<(u32, u32)>,
    /// The coarse cells read: (coarse block, storage index), each once.
    cells: Vec<(u32, u32)>,
    /// The coarse values, in the order of `nodes` and `cells`.
    halo_nodes: Vec<[f64; NODE_VALUES]>,
    /// See `halo_nodes`.
    halo_cells: Vec<[f64; CELL_VALUES]>,
    /// Impulse Δt F̄ of the covered fine cells on each interface node over
    /// the coarse step so far.
    impulse: Vec<[f64; 3]>,
    /// Per interface node and corner of its source, the entry of
    /// [`SyncPlan::reflux_nodes`] it adds to (`u32::MAX`: a zero weight or
    /// a node another block counts).
    targets: Vec<[u32; 8]>,
}

impl Links {
    /// Node field at offset `f` (0: x, 3: u) component `d`, at θ of the
    /// coarse step.
    #[inline]
    fn interp(&self, s: &Source, f: usize, d: usize, theta: f64) -> f64 {
        let mut v = 0.0;
        for a in 0..8 {
            if s.w[a] == 0.0 {
                continue;
            }
            let e = &self.halo_nodes[s.nodes[a] as usize];
            v += s.w[a] * ((1.0 - theta) * e[f + d] + theta * e[6 + f + d]);
        }
        v
    }
}

/// What the synchronisation of a coarser level with a finer one touches,
/// from the boxes alone, and its scratch (so a step allocates nothing).
#[derive(Clone, Debug, Default)]
struct SyncPlan {
    /// Coarse nodes eq. 21 injects (all their cells in the domain covered).
    nodes: Vec<[i64; 3]>,
    /// Covered coarse cells.
    cells: Vec<[i64; 3]>,
    /// Coarse nodes the fine interface nodes drive from, each once.
    reflux_nodes: Vec<[i64; 3]>,
    /// Per reflux node: fine impulse and mass, summed.
    reflux: Vec<[f64; 4]>,
    /// Mass per material of one coarse cell's fine cells.
    mat_mass: Vec<(u16, f64)>,
}

/// Statistics of a hierarchy step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HierarchyOutcome {
    /// The stable step of the next base step (every finer level's scaled
    /// by its steps per base step), and the level that sets it.
    pub stable: f64,
    /// The level whose limit is `stable`.
    pub limiting_level: usize,
    /// Its limiting cell (level index).
    pub limit: DtLimit3,
    /// Cell updates over the step, all levels.
    pub cell_updates: u64,
    /// The largest velocity change the reflux made.
    pub reflux: f64,
    /// Wall time in the interlevel operations.
    pub interlevel: Duration,
}

/// A hierarchy of 3D levels (see the module).
#[derive(Debug)]
pub struct HexHierarchy {
    levels: Vec<HexLevel>,
    ratio: i64,
    subcycle: bool,
    /// Per finer level (index ℓ − 1 for level ℓ), per block.
    links: Vec<Vec<Links>>,
    /// Per finer level (index ℓ − 1), its synchronisation.
    plans: Vec<SyncPlan>,
    /// Per level, the fraction of the coarser level's step at which its
    /// current step ends (its predicted ghosts are taken there).
    theta1: Vec<f64>,
    /// Whether synchronisations reflux.
    reflux: bool,
    /// The levels' blocks at the start of the last step, for
    /// [`HexHierarchy::step_or_restore`] (empty until its first call).
    saved: Vec<Vec<Block>>,
}

/// Every block of `level` holding node `g` (level index) and its storage
/// index there.
fn holders(level: &HexLevel, g: [i64; 3]) -> impl Iterator<Item = (usize, usize)> + '_ {
    level.blocks.iter().enumerate().filter_map(move |(k, b)| {
        let l: [i64; 3] = std::array::from_fn(|d| g[d] - b.origin[d]);
        let n = [b.ext.nx, b.ext.ny, b.ext.nz];
        (0..3)
            .all(|d| l[d] >= 0 && l[d] <= n[d] as i64)
            .then(|| (k, b.ext.node(l[0] as isize, l[1] as isize, l[2] as isize)))
    })
}

/// The block of `level` holding cell `g` and its storage index there.
fn cell_holder(level: &HexLevel, g: [i64; 3]) -> Option<(usize, usize)> {
    let k = level.layout().boxes().find(g)?;
    let b = &level.blocks[k];
    let l: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
    Some((k, b.ext.cell(l[0], l[1], l[2])))
}

/// The storage index in `b` of the cell whose corner `a` is node `g`
/// (level index).
#[inline]
fn corner_cell(b: &Block, g: [i64; 3], a: usize) -> usize {
    let bit = [a & 1, (a >> 1) & 1, a >> 2];
    let l: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize - bit[d] as isize);
    b.ext.cell(l[0], l[1], l[2])
}

/// The coarse cell and trilinear coordinates of fine node `g`: the cell
/// at floor(g / r), or the one below on the coarse domain's high faces.
fn node_in_coarse(g: [i64; 3], r: i64, coarse_cells: [i64; 3]) -> ([i64; 3], [f64; 3]) {
    let mut c = [0; 3];
    let mut xi = [0.0; 3];
    for d in 0..3 {
        c[d] = g[d].div_euclid(r).min(coarse_cells[d] - 1);
        xi[d] = (g[d] - c[d] * r) as f64 / r as f64;
    }
    (c, xi)
}

impl HexHierarchy {
    /// The hierarchy of `levels` (level 0 covers the domain; each finer
    /// level's domain is the coarser one's refined by `ratio`, its blocks
    /// unions of whole coarse cells nested as the module says), the finer
    /// levels' fields already set: builds every fine block's coarse links
    /// and synchronises the coarser levels from the finest down (eq. 21).
    pub fn new(levels: Vec<HexLevel>, ratio: i64, subcycle: bool) -> Result<Self, HierarchyError> {
        if ratio < 3 || ratio % 2 == 0 {
            return Err(HierarchyError::Ratio(ratio));
        }
        if levels.len() > 1 && levels.iter().any(|l| l.comm().size() > 1) {
            return Err(HierarchyError::Distributed);
        }
        for l in 1..levels.len() {
            let (c, f) = (&levels[l - 1], &levels[l]);
            if f.domain.cells != c.domain.cells.refine(ratio) {
                return Err(HierarchyError::Domain { level: l });
            }
            for b in f.boxes() {
                if b.coarsen(ratio).refine(ratio) != *b {
                    return Err(HierarchyError::Alignment {
                        level: l,
                        block: *b,
                    });
                }
                let around = b.coarsen(ratio).grow(1).intersect(&c.domain.cells);
                let nested =
                    around.is_some_and(|a| a.iter().all(|g| c.layout().boxes().find(g).is_some()));
                if !nested {
                    return Err(HierarchyError::Nesting {
                        level: l,
                        block: *b,
                    });
                }
            }
        }
        let mut h = HexHierarchy {
            levels,
            ratio,
            subcycle,
            links: Vec::new(),
            plans: Vec::new(),
            theta1: Vec::new(),
            reflux: true,
            saved: Vec::new(),
        };
        h.theta1 = vec![1.0; h.levels.len()];
        for l in 1..h.levels.len() {
            let links = (0..h.levels[l].blocks.len())
                .map(|k| h.build_links(l, k))
                .collect();
            h.links.push(links);
            let plan = h.build_plan(l);
            h.plans.push(plan);
        }
        for l in 0..h.levels.len().saturating_sub(1) {
            for b in &mut h.levels[l].blocks {
                b.defect = vec![0.0; b.mass.len()];
            }
        }
        for l in (1..h.levels.len()).rev() {
            h.coarsen(l);
            h.refresh(l);
            h.interface_velocities(l);
        }
        Ok(h)
    }

    /// Turn the momentum reflux off (`false`) or on: for the audits that
    /// measure what it buys (on by default).
    pub fn set_reflux(&mut self, on: bool) {
        self.reflux = on;
    }

    /// One level as a hierarchy (its step is the level's).
    pub fn single(level: HexLevel) -> Self {
        Self::new(vec![level], 3, true).expect("one level nests trivially")
    }

    /// The base level.
    pub fn base(&self) -> &HexLevel {
        &self.levels[0]
    }

    /// The base level, to change.
    pub fn base_mut(&mut self) -> &mut HexLevel {
        &mut self.levels[0]
    }

    /// The levels, coarsest first.
    pub fn levels(&self) -> &[HexLevel] {
        &self.levels
    }

    /// The levels, to set their fields (a restart) or read them.
    pub fn levels_mut(&mut self) -> &mut [HexLevel] {
        &mut self.levels
    }

    /// The refinement ratio.
    pub fn ratio(&self) -> i64 {
        self.ratio
    }

    /// Whether finer levels take r steps per coarser step.
    pub fn subcycles(&self) -> bool {
        self.subcycle
    }

    /// Time of the base level.
    pub fn time(&self) -> f64 {
        self.levels[0].time()
    }

    /// The coarse links of block `k` of level `l` and its interface: from
    /// the boxes alone.
    fn build_links(&self, l: usize, k: usize) -> Links {
        let (coarse, fine) = (&self.levels[l - 1], &self.levels[l]);
        let r = self.ratio;
        let b = &fine.blocks[k];
        let ccells = coarse.domain.cells.shape();
        let fdom = fine.domain.cells;
        let g = b.ext.ng as i64;
        let n = [b.ext.nx, b.ext.ny, b.ext.nz].map(|v| v as i64);
        let mut raw_nodes: Vec<(u32, u32)> = Vec::new();
        let mut source = |gf: [i64; 3]| -> ([i64; 3], [(u32, u32); 8], [f64; 8]) {
            let (c, xi) = node_in_coarse(gf, r, ccells);
            // The block holding the cell holds its nodes.
            let (cb, _) = cell_holder(coarse, c).expect("nesting checked at build");
            let cbk = &coarse.blocks[cb];
            let mut ns = [(0, 0); 8];
            for (a, n) in ns.iter_mut().enumerate() {
                let gc = [
                    c[0] + (a as i64 & 1),
                    c[1] + ((a as i64 >> 1) & 1),
                    c[2] + (a as i64 >> 2),
                ];
                let lc: [isize; 3] = std::array::from_fn(|d| (gc[d] - cbk.origin[d]) as isize);
                *n = (cb as u32, cbk.ext.node(lc[0], lc[1], lc[2]) as u32);
            }
            let w = trilinear_weights(xi);
            raw_nodes.extend(ns.iter().copied());
            (c, ns, w)
        };
        let covered = |c: [i64; 3]| fine.layout().boxes().find(c).is_some();
        let mut interface = Vec::new();
        let mut counted = Vec::new();
        let mut mask = Vec::new();
        let mut ghost_nodes = Vec::new();
        let box_nodes = IBox::new([-g; 3], [n[0] + g, n[1] + g, n[2] + g]);
        for lg in box_nodes.iter() {
            let gn: [i64; 3] = std::array::from_fn(|d| lg[d] + b.origin[d]);
            let in_domain = (0..3).all(|d| gn[d] >= fdom.lo[d] && gn[d] <= fdom.hi[d] + 1);
            if !in_domain {
                continue;
            }
            let owned = (0..3).all(|d| lg[d] >= 0 && lg[d] <= n[d]);
            let storage = b.ext.node(lg[0] as isize, lg[1] as isize, lg[2] as isize);
            if owned {
                // An interface node: an adjacent cell in the domain that no
                // block of the level covers.
                let open = (0..8).any(|a| {
                    let c = [gn[0] - (a & 1), gn[1] - ((a >> 1) & 1), gn[2] - (a >> 2)];
                    fdom.contains(c) && !covered(c)
                });
                if open {
                    let first = holders(fine, gn).next().map(|(q, _)| q);
                    interface.push((storage, gn, source(gn)));
                    counted.push(first == Some(k));
                    mask.push((0..8).fold(0u8, |m, a| {
                        let c = [gn[0] - (a & 1), gn[1] - ((a >> 1) & 1), gn[2] - (a >> 2)];
                        m | (u8::from(covered(c)) << a)
                    }));
                }
            } else if node_holder(fine, gn).is_none() {
                ghost_nodes.push((storage, source(gn)));
            }
        }
        let mut ghost_cells = Vec::new();
        let box_cells = IBox::new([-g; 3], [n[0] + g - 1, n[1] + g - 1, n[2] + g - 1]);
        for lg in box_cells.iter() {
            let gc: [i64; 3] = std::array::from_fn(|d| lg[d] + b.origin[d]);
            let interior = (0..3).all(|d| lg[d] >= 0 && lg[d] < n[d]);
            if interior || !fdom.contains(gc) || covered(gc) {
                continue;
            }
            let cc = gc.map(|v| v.div_euclid(r));
            let (cb, ci) = cell_holder(coarse, cc).expect("nesting checked at build");
            ghost_cells.push((
                b.ext.cell(lg[0] as isize, lg[1] as isize, lg[2] as isize),
                (cb as u32, ci as u32),
            ));
        }
        let mut nodes = raw_nodes;
        nodes.sort_unstable();
        nodes.dedup();
        let mut cells: Vec<(u32, u32)> = ghost_cells.iter().map(|(_, c)| *c).collect();
        cells.sort_unstable();
        cells.dedup();
        let entry =
            |list: &[(u32, u32)], key: (u32, u32)| list.partition_point(|e| *e < key) as u32;
        let to_source = |(c, ns, w): &([i64; 3], [(u32, u32); 8], [f64; 8])| Source {
            cell: *c,
            nodes: ns.map(|key| entry(&nodes, key)),
            w: *w,
        };
        let m = interface.len();
        Links {
            interface: interface
                .iter()
                .map(|(s, gn, src)| (*s, *gn, to_source(src)))
                .collect(),
            counted,
            covered: mask,
            ghost_nodes: ghost_nodes
                .iter()
                .map(|(s, src)| (*s, to_source(src)))
                .collect(),
            ghost_cells: ghost_cells
                .iter()
                .map(|(s, key)| (*s, entry(&cells, *key)))
                .collect(),
            halo_nodes: vec![[0.0; NODE_VALUES]; nodes.len()],
            halo_cells: vec![[0.0; CELL_VALUES]; cells.len()],
            nodes,
            cells,
            impulse: vec![[0.0; 3]; m],
            targets: Vec::new(),
        }
    }

    /// The synchronisation plan of level `l − 1` with level `l`, and the
    /// reflux targets of level `l`'s interface nodes.
    fn build_plan(&mut self, l: usize) -> SyncPlan {
        let r = self.ratio;
        let (coarse, fine) = (&self.levels[l - 1], &self.levels[l]);
        let covered = |cc: [i64; 3]| fine.layout().boxes().find(cc.map(|v| v * r)).is_some();
        let cdom = coarse.domain.cells;
        let mut nodes = Vec::new();
        let mut cells = Vec::new();
        for b in fine.boxes() {
            let cb = b.coarsen(r);
            cells.extend(cb.iter());
            for gn in cb.nodes().iter() {
                let inside = (0..8i64).all(|a| {
                    let cc = [gn[0] - (a & 1), gn[1] - ((a >> 1) & 1), gn[2] - (a >> 2)];
                    !cdom.contains(cc) || covered(cc)
                });
                if inside {
                    nodes.push([gn[2], gn[1], gn[0]]);
                }
            }
        }
        nodes.sort_unstable();
        nodes.dedup();
        let nodes = nodes.into_iter().map(|k| [k[2], k[1], k[0]]).collect();
        let corner = |s: &Source, a: usize| {
            [
                s.cell[0] + (a as i64 & 1),
                s.cell[1] + ((a as i64 >> 1) & 1),
                s.cell[2] + (a as i64 >> 2),
            ]
        };
        let mut reflux_nodes = Vec::new();
        for links in &self.links[l - 1] {
            for (q, (_, _, s)) in links.interface.iter().enumerate() {
                if links.counted[q] {
                    reflux_nodes.extend((0..8).filter(|&a| s.w[a] != 0.0).map(|a| corner(s, a)));
                }
            }
        }
        reflux_nodes.sort_unstable();
        reflux_nodes.dedup();
        for links in &mut self.links[l - 1] {
            links.targets = links
                .interface
                .iter()
                .enumerate()
                .map(|(q, (_, _, s))| {
                    std::array::from_fn(|a| {
                        if !links.counted[q] || s.w[a] == 0.0 {
                            return u32::MAX;
                        }
                        reflux_nodes.partition_point(|n| *n < corner(s, a)) as u32
                    })
                })
                .collect();
        }
        SyncPlan {
            nodes,
            cells,
            reflux: vec![[0.0; 4]; reflux_nodes.len()],
            reflux_nodes,
            mat_mass: Vec::new(),
        }
    }

    /// Copy into the links of every block of level `l` the coarse values
    /// they read (level `l − 1`'s previous and current nodes, current
    /// cells).
    fn refresh(&mut self, l: usize) {
        let coarse = &self.levels[l - 1];
        for links in &mut self.links[l - 1] {
            for (e, &(cb, n)) in links.nodes.iter().enumerate() {
                let b = &coarse.blocks[cb as usize];
                let n = n as usize;
                let v = &mut links.halo_nodes[e];
                for d in 0..3 {
                    v[d] = b.node_1.x[d][n];
                    v[3 + d] = b.node_1.u[d][n];
                    v[6 + d] = b.node.x[d][n];
                    v[9 + d] = b.node.u[d][n];
                }
            }
            for (e, &(cb, c)) in links.cells.iter().enumerate() {
                let b = &coarse.blocks[cb as usize];
                let c = c as usize;
                let v = &mut links.halo_cells[e];
                v[0] = b.cell.density[c];
                v[1] = b.cell.pressure[c];
                v[2] = b.cell.sound_speed[c];
                v[3] = b.cell.energy[c];
                if let Some(s) = b.stress.as_ref() {
                    for q in 0..5 {
                        v[4 + q] = s.s[q][c];
                    }
                    v[9] = s.eps_p[c];
                    v[10] = s.hardening[c];
                    v[11] = s.damage[c];
                }
            }
        }
    }

    /// Level `l`'s ghosts beyond the interface at θ0 of the coarse step,
    /// and its interface nodes' velocities at θ1.
    fn drive(&mut self, l: usize, theta0: f64, theta1: f64) {
        let level = &mut self.levels[l];
        for (b, links) in level.blocks.iter_mut().zip(&self.links[l - 1]) {
            for (m, s) in &links.ghost_nodes {
                for d in 0..3 {
                    b.node.x[d][*m] = links.interp(s, 0, d, theta0);
                    b.node.u[d][*m] = links.interp(s, 3, d, theta0);
                }
            }
            for &(c, e) in &links.ghost_cells {
                let v = &links.halo_cells[e as usize];
                b.cell.density[c] = v[0];
                b.cell.pressure[c] = v[1];
                b.cell.sound_speed[c] = v[2];
                b.cell.energy[c] = v[3];
                if let Some(s) = b.stress.as_mut() {
                    for q in 0..5 {
                        s.s[q][c] = v[4 + q];
                    }
                    s.eps_p[c] = v[9];
                    s.hardening[c] = v[10];
                    s.damage[c] = v[11];
                }
            }
            b.interface.clear();
            for (m, _, s) in &links.interface {
                let u = [0, 1, 2].map(|d| links.interp(s, 3, d, theta1));
                b.interface.push((*m, u));
            }
        }
    }

    /// The fine interface nodes of level `l` take the coarse level's
    /// current velocities (after a reflux or at the start).
    fn interface_velocities(&mut self, l: usize) {
        let level = &mut self.levels[l];
        for (b, links) in level.blocks.iter_mut().zip(&self.links[l - 1]) {
            for (m, _, s) in &links.interface {
                for d in 0..3 {
                    b.node.u[d][*m] = links.interp(s, 3, d, 1.0);
                }
            }
        }
    }

    /// The stable step of the base level for the next step: each level's
    /// limit times its steps per base step, the smallest.
    pub fn scaled(&self, limits: &[f64]) -> f64 {
        let n = if self.subcycle {
            self.ratio as f64
        } else {
            1.0
        };
        limits
            .iter()
            .enumerate()
            .map(|(l, dt)| dt * n.powi(l as i32))
            .fold(f64::INFINITY, f64::min)
    }

    /// The sound-speed step of the initial state, for the first step (every
    /// level's, scaled as [`HexHierarchy::scaled`]).
    pub fn initial_dt(&self, cfl: f64) -> f64 {
        let limits: Vec<f64> = self
            .levels
            .iter()
            .map(|lv| {
                lv.owned()
                    .map(|(_, b)| b.initial_dt(cfl))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        self.scaled(&limits)
    }

    /// One base step of `dt`. On success every level holds its new state
    /// and the outcome gives the next stable base step; on failure the
    /// level and its fault (the levels may then hold a mix of times: the
    /// caller restores its copy).
    pub fn step(&mut self, dt: f64, prm: &Params) -> Result<HierarchyOutcome, HierarchyFault> {
        let mut out = HierarchyOutcome {
            stable: f64::INFINITY,
            ..Default::default()
        };
        self.advance(0, dt, prm, &mut out)?;
        Ok(out)
    }

    /// [`HexHierarchy::step`] that, on failure, puts every level back to
    /// its state at the step's start (one level needs no copy: its step
    /// keeps level n on failure), so the caller can retry with a smaller
    /// step or stop on the last good state. The copy's arrays are made at
    /// the first call and reused.
    pub fn step_or_restore(
        &mut self,
        dt: f64,
        prm: &Params,
    ) -> Result<HierarchyOutcome, HierarchyFault> {
        if self.levels.len() == 1 {
            return self.step(dt, prm);
        }
        if self.saved.is_empty() {
            self.saved = self.levels.iter().map(|l| l.blocks.clone()).collect();
        } else {
            for (saved, level) in self.saved.iter_mut().zip(&self.levels) {
                for (s, b) in saved.iter_mut().zip(&level.blocks) {
                    s.copy_state_from(b);
                }
            }
        }
        // Every level is at the base level's time between base steps.
        let t0 = self.time();
        let result = self.step(dt, prm);
        if result.is_err() {
            for (saved, level) in self.saved.iter().zip(&mut self.levels) {
                for (b, s) in level.blocks.iter_mut().zip(saved) {
                    b.copy_state_from(s);
                }
                level.set_time(t0);
            }
        }
        result
    }

    fn advance(
        &mut self,
        l: usize,
        dt: f64,
        prm: &Params,
        out: &mut HierarchyOutcome,
    ) -> Result<(), HierarchyFault> {
        let steps = if self.subcycle { self.ratio } else { 1 };
        let scale = (steps as f64).powi(l as i32);
        let limit = if l == 0 {
            self.levels[0].step(dt, prm)
        } else {
            let links = &self.links[l - 1];
            let theta1 = self.theta1[l];
            let predicted = |k: usize, b: &mut Block| {
                for (m, s) in &links[k].ghost_nodes {
                    for d in 0..3 {
                        b.node_1.x[d][*m] = links[k].interp(s, 0, d, theta1);
                        b.node_1.u[d][*m] = links[k].interp(s, 3, d, theta1);
                    }
                }
            };
            self.levels[l].step_with(dt, prm, &predicted)
        }
        .map_err(|fault| HierarchyFault { level: l, fault })?;
        out.cell_updates += self.levels[l].num_cells();
        if limit.dt * scale < out.stable {
            out.stable = limit.dt * scale;
            out.limiting_level = l;
            out.limit = limit;
        }
        if l > 0 {
            self.add_impulses(l, dt);
        }
        if l + 1 >= self.levels.len() {
            return Ok(());
        }
        let dtf = dt / steps as f64;
        let started = Instant::now();
        self.refresh(l + 1);
        for links in &mut self.links[l] {
            links.impulse.iter_mut().for_each(|i| *i = [0.0; 3]);
        }
        out.interlevel += started.elapsed();
        for k in 0..steps {
            let started = Instant::now();
            let (t0, t1) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
            self.drive(l + 1, t0, t1);
            self.theta1[l + 1] = t1;
            out.interlevel += started.elapsed();
            self.advance(l + 1, dtf, prm, out)?;
        }
        let started = Instant::now();
        if self.reflux {
            out.reflux = out.reflux.max(self.reflux(l + 1, dt));
        }
        self.coarsen(l + 1);
        self.refresh(l + 1);
        self.interface_velocities(l + 1);
        out.interlevel += started.elapsed();
        Ok(())
    }

    /// Add the impulses of level `l`'s step of `dt` on its interface
    /// nodes: Δt F̄ of the adjacent cells the level covers.
    fn add_impulses(&mut self, l: usize, dt: f64) {
        let level = &self.levels[l];
        for (b, links) in level.blocks.iter().zip(&mut self.links[l - 1]) {
            let f = b.corner_forces();
            for (q, (_, gn, _)) in links.interface.iter().enumerate() {
                if !links.counted[q] {
                    continue;
                }
                for a in (0..8).filter(|a| links.covered[q] & (1 << a) != 0) {
                    let fc = &f[corner_cell(b, *gn, a)][a];
                    for d in 0..3 {
                        links.impulse[q][d] += dt * fc[d];
                    }
                }
            }
        }
    }

    /// The reflux of level `l − 1`'s step of `dt` from level `l`'s
    /// interface impulses (see the module); returns the largest velocity
    /// change.
    fn reflux(&mut self, l: usize, dt: f64) -> f64 {
        let r = self.ratio;
        let (c, f) = self.levels.split_at_mut(l);
        let (coarse, fine) = (&mut c[l - 1], &f[0]);
        // Per coarse node: fine impulse and mass, in the order (fine block,
        // interface node, corner).
        let plan = &mut self.plans[l - 1];
        plan.reflux.iter_mut().for_each(|e| *e = [0.0; 4]);
        for (b, links) in fine.blocks.iter().zip(&self.links[l - 1]) {
            for (q, (_, gn, s)) in links.interface.iter().enumerate() {
                if !links.counted[q] {
                    continue;
                }
                let mf: f64 = (0..8)
                    .filter(|a| links.covered[q] & (1 << a) != 0)
                    .map(|a| b.mass[corner_cell(b, *gn, a)] / 8.0)
                    .sum();
                let imp = links.impulse[q];
                for (a, &t) in links.targets[q].iter().enumerate() {
                    if t == u32::MAX {
                        continue;
                    }
                    let e = &mut plan.reflux[t as usize];
                    for d in 0..3 {
                        e[d] += s.w[a] * imp[d];
                    }
                    e[3] += s.w[a] * mf;
                }
            }
        }
        let covered = |cc: [i64; 3]| fine.layout().boxes().find(cc.map(|v| v * r)).is_some();
        let mut largest: f64 = 0.0;
        for (&gn, &[gx, gy, gz, mf]) in plan.reflux_nodes.iter().zip(&plan.reflux) {
            let Some((k, m)) = holders(coarse, gn).next() else {
                continue;
            };
            let b = &coarse.blocks[k];
            let ln: [isize; 3] = std::array::from_fn(|d| (gn[d] - b.origin[d]) as isize);
            let (mut fin, mut min) = ([0.0; 3], 0.0);
            for a in 0..8usize {
                let cc = [
                    gn[0] - (a as i64 & 1),
                    gn[1] - ((a as i64 >> 1) & 1),
                    gn[2] - (a as i64 >> 2),
                ];
                if !coarse.domain.cells.contains(cc) || !covered(cc) {
                    continue;
                }
                let cs = b.ext.cell(
                    ln[0] - (a & 1) as isize,
                    ln[1] - ((a >> 1) & 1) as isize,
                    ln[2] - (a >> 2) as isize,
                );
                let fc = &b.corner_forces()[cs][a];
                for d in 0..3 {
                    fin[d] += fc[d];
                }
                min += b.mass[cs] / 8.0;
            }
            let mass = b.node_mass[m];
            let m_eff = mass - min + mf;
            if !(m_eff > 0.0) {
                continue;
            }
            let gimp = [gx, gy, gz];
            let fixed = b.prescribed_at(ln);
            let mut u = [0.0; 3];
            let mut change: f64 = 0.0;
            for d in 0..3 {
                let du_c = b.node.u[d][m] - b.node_1.u[d][m];
                let outside = mass * du_c - dt * fin[d];
                u[d] = fixed[d].unwrap_or(b.node_1.u[d][m] + (outside + gimp[d]) / m_eff);
                change = change.max((u[d] - b.node.u[d][m]).abs());
            }
            largest = largest.max(change);
            set_node(coarse, gn, |b, m| {
                for d in 0..3 {
                    b.node.u[d][m] = u[d];
                }
            });
        }
        largest
    }

    /// Synchronise level `l − 1` with level `l` (eq. 21, see the module).
    fn coarsen(&mut self, l: usize) {
        let r = self.ratio;
        let h = (r - 1) / 2;
        let (c, f) = self.levels.split_at_mut(l);
        let (coarse, fine) = (&mut c[l - 1], &f[0]);
        let fdom = fine.domain.cells;
        let plan = &mut self.plans[l - 1];
        for &gn in &plan.nodes {
            let fg = gn.map(|v| v * r);
            let Some((k, m)) = node_holder(fine, fg) else {
                continue;
            };
            let fb = &fine.blocks[k];
            let x = [0, 1, 2].map(|d| fb.node.x[d][m]);
            let u_coincident = [0, 1, 2].map(|d| fb.node.u[d][m]);
            let (mut mu, mut ms) = ([0.0; 3], 0.0);
            let around = IBox::new(fg.map(|v| v - h), fg.map(|v| v + h));
            for q in around.iter() {
                let in_domain = (0..3).all(|d| q[d] >= fdom.lo[d] && q[d] <= fdom.hi[d] + 1);
                if !in_domain {
                    continue;
                }
                let Some((qk, qm)) = node_holder(fine, q) else {
                    continue;
                };
                let qb = &fine.blocks[qk];
                let mass = qb.node_mass[qm];
                for d in 0..3 {
                    mu[d] += mass * qb.node.u[d][qm];
                }
                ms += mass;
            }
            let Some((ck, _)) = holders(coarse, gn).next() else {
                continue;
            };
            let cb = &coarse.blocks[ck];
            let ln: [isize; 3] = std::array::from_fn(|d| (gn[d] - cb.origin[d]) as isize);
            let fixed = cb.prescribed_at(ln);
            let u: [f64; 3] = std::array::from_fn(|d| {
                if fixed[d].is_some() || !(ms > 0.0) {
                    u_coincident[d]
                } else {
                    mu[d] / ms
                }
            });
            set_node(coarse, gn, |b, m| {
                for d in 0..3 {
                    b.node.x[d][m] = x[d];
                    b.node.u[d][m] = u[d];
                }
            });
        }
        for &cc in &plan.cells {
            let Some((ck, c)) = cell_holder(coarse, cc) else {
                continue;
            };
            let sums = fine_sums(fine, cc, r, &mut plan.mat_mass);
            finish_coarse_cell(&mut coarse.blocks[ck], cc, c, &sums);
        }
        coarse.exchange(&[Slot3::Mass, Slot3::Defect]);
        for b in &mut coarse.blocks {
            b.update_node_mass();
        }
    }

    /// Mass of the leaf cells (those no finer level covers); of one level,
    /// the level's own sum.
    pub fn total_mass(&self) -> f64 {
        if self.levels.len() == 1 {
            return self.levels[0].total_mass();
        }
        self.leaf_sums().0
    }

    /// Kinetic and internal energy of the leaf cells: m e per cell, and
    /// m |u|²/16 per cell and corner (½ m̃ u² of one level's nodes, m̃ =
    /// Σ m/8, regrouped by cell); of one level, the level's own sums.
    pub fn energies(&self) -> (f64, f64) {
        if self.levels.len() == 1 {
            return self.levels[0].energies();
        }
        let (_, ke, ie) = self.leaf_sums();
        (ke, ie)
    }

    /// Cells of every level.
    pub fn num_cells(&self) -> u64 {
        self.levels.iter().map(|l| l.num_cells()).sum()
    }

    /// Blocks of every level.
    pub fn num_blocks(&self) -> u64 {
        self.levels.iter().map(|l| l.blocks.len() as u64).sum()
    }

    /// Work done by the faces and loads so far: every level's (the scene
    /// build leaves the faces' work to the base level and counts each load
    /// on the finest level whose interior holds it).
    pub fn boundary_work(&self) -> f64 {
        self.levels.iter().map(|l| l.boundary_work()).sum()
    }

    /// `f(block, storage index)` on every leaf cell, coarsest level first.
    pub fn for_each_leaf(&self, mut f: impl FnMut(&Block, usize)) {
        let r = self.ratio;
        for (l, level) in self.levels.iter().enumerate() {
            let finer = self.levels.get(l + 1);
            for b in &level.blocks {
                for (i, j, k) in b.interior() {
                    let g = b.global([i, j, k]).map(|v| v as i64);
                    if finer.is_some_and(|f| f.layout().boxes().find(g.map(|v| v * r)).is_some()) {
                        continue;
                    }
                    f(b, b.ext.cell(i, j, k));
                }
            }
        }
    }

    fn leaf_sums(&self) -> (f64, f64, f64) {
        let (mut mass, mut ke, mut ie) = (0.0, 0.0, 0.0);
        self.for_each_leaf(|b, c| {
            let m = b.mass[c];
            mass += m;
            ie += m * b.cell.energy[c];
            let (i, j, k) = b.ext.cell_ijk(c);
            for n in b.ext.cell_nodes(i, j, k) {
                let u2: f64 = (0..3).map(|d| b.node.u[d][n] * b.node.u[d][n]).sum();
                ke += m * u2 / 16.0;
            }
        });
        (mass, ke, ie)
    }
}

/// Fill the cells and nodes of `fine` (a level of blocks inside `coarse`
/// refined by `r`, built with its faces, tables and loads) from `coarse` by
/// refinement (paper eq. 16–20, `kernels::hex::interlevel`): on every cell
/// each fine block computes (its interior and the ghost layer beyond its
/// interior faces) and the nodes of those cells.
///
/// * Positions: the trilinear map of the coarse cell.
/// * Cells: density and history by volume, energy by mass, van Leer slopes
///   from the coarse neighbours of the same material in each direction.
/// * Velocities: each coarse node's over its (2h + 1)³ fine nodes with
///   van Leer slopes between coarse nodes, measured from the block's
///   mass-weighted mean offset, so the block's mass-weighted mean is the
///   coarse velocity (eq. 21 inverts it exactly); the faces' constraints
///   then.
/// * The kinetic energy the fine velocities do not carry goes into the
///   fine cells' internal energy, coarse cell by coarse cell (total energy
///   conserved where the fine level holds all of a coarse cell's cells).
pub fn refine_level(coarse: &HexLevel, r: i64, fine: &mut HexLevel) {
    use crate::kernels::hex::interlevel::{self as il, CoarseCell};
    let ru = r as usize;
    let h = (r - 1) / 2;
    let cdom = coarse.domain.cells;
    let van_leer = crate::kernels::quad::interlevel::van_leer;
    // The nine cell fields of a coarse cell (as CoarseCell::values).
    let values = |b: &Block, c: usize| -> [f64; 9] {
        let mut v = [0.0; 9];
        v[il::RHO] = b.cell.density[c];
        v[il::E] = b.cell.energy[c];
        if let Some(s) = b.stress.as_ref() {
            for q in 0..5 {
                v[il::S + q] = s.s[q][c];
            }
            v[il::EPS_P] = s.eps_p[c];
            v[il::DAMAGE] = s.damage[c];
        }
        v
    };
    let mut out = Vec::new();
    for b in &mut fine.blocks {
        let (Some(first), Some(last)) = (b.computed_cells().next(), b.computed_cells().last())
        else {
            continue;
        };
        let lo = b.global([first.0, first.1, first.2]).map(|v| v as i64);
        let hi = b.global([last.0, last.1, last.2]).map(|v| v as i64);
        let inside_cell = |g: [i64; 3]| (0..3).all(|d| g[d] >= lo[d] && g[d] <= hi[d]);
        let inside_node = |g: [i64; 3]| (0..3).all(|d| g[d] >= lo[d] && g[d] <= hi[d] + 1);
        let cbox = IBox::new(lo.map(|v| v.div_euclid(r)), hi.map(|v| v.div_euclid(r)));
        for cc in cbox.iter() {
            let Some((ck, c)) = cell_holder(coarse, cc) else {
                continue;
            };
            let cb = &coarse.blocks[ck];
            let l: [isize; 3] = std::array::from_fn(|d| (cc[d] - cb.origin[d]) as isize);
            let corners = cb.node.hex(&cb.ext.cell_nodes(l[0], l[1], l[2]));
            let centre = values(cb, c);
            let mat = cb.material[c];
            let mut slopes = [[0.0; 3]; 9];
            for d in 0..3 {
                let mut e = [0i64; 3];
                e[d] = 1;
                let side = |sign: i64| {
                    let g: [i64; 3] = std::array::from_fn(|q| cc[q] + sign * e[q]);
                    cdom.contains(g).then_some(())?;
                    let (nk, n) = cell_holder(coarse, g)?;
                    let nb = &coarse.blocks[nk];
                    (nb.material[n] == mat).then(|| values(nb, n))
                };
                if let (Some(m), Some(p)) = (side(-1), side(1)) {
                    for q in 0..9 {
                        slopes[q][d] = van_leer(m[q], centre[q], p[q]);
                    }
                }
            }
            let coarse_cell = CoarseCell {
                corners,
                mass: cb.mass[c],
                values: centre,
                slopes,
            };
            il::refine_cell(&coarse_cell, ru, &mut out);
            let m = cb.materials[mat as usize];
            for f in &out {
                let g: [i64; 3] = std::array::from_fn(|d| cc[d] * r + f.at[d] as i64);
                if !inside_cell(g) {
                    continue;
                }
                let fl: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
                let q = b.ext.cell(fl[0], fl[1], fl[2]);
                b.material[q] = mat;
                b.failure_scale[q] = cb.failure_scale[c];
                b.mass[q] = f.mass;
                b.cell.volume[q] = f.volume;
                b.cell.density[q] = f.values[il::RHO];
                b.cell.energy[q] = f.values[il::E];
                if let Some(s) = b.stress.as_mut() {
                    for k in 0..5 {
                        s.s[k][q] = f.values[il::S + k];
                    }
                    s.eps_p[q] = f.values[il::EPS_P];
                    s.damage[q] = f.values[il::DAMAGE];
                    s.hardening[q] = m.strength.hardening(s.eps_p[q]);
                }
            }
            for nk in 0..=ru {
                for nj in 0..=ru {
                    for ni in 0..=ru {
                        let at = [ni, nj, nk];
                        let g: [i64; 3] = std::array::from_fn(|d| cc[d] * r + at[d] as i64);
                        if !inside_node(g) {
                            continue;
                        }
                        let fl: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
                        let n = b.ext.node(fl[0], fl[1], fl[2]);
                        let x = il::trilinear_point(&corners, at.map(|a| a as f64 / ru as f64));
                        for d in 0..3 {
                            b.node.x[d][n] = x[d];
                        }
                    }
                }
            }
        }
        b.update_node_mass();
    }
    // Velocities, from the fine nodal masses just made.
    let mut new_u: Vec<Vec<(usize, [f64; 3])>> = Vec::with_capacity(fine.blocks.len());
    for b in &fine.blocks {
        let mut mine = Vec::new();
        let (Some(first), Some(last)) = (b.computed_cells().next(), b.computed_cells().last())
        else {
            new_u.push(mine);
            continue;
        };
        let lo = b.global([first.0, first.1, first.2]).map(|v| v as i64);
        let hi = b.global([last.0, last.1, last.2]).map(|v| v as i64 + 1);
        for g in IBox::new(lo, hi).iter() {
            let cn = g.map(|v| (v + h).div_euclid(r));
            let Some((ck, cm)) = node_holder(coarse, cn) else {
                continue;
            };
            let cb = &coarse.blocks[ck];
            // The block's mass-weighted mean offset.
            let (mut sm, mut so) = (0.0, [0.0; 3]);
            let around = IBox::new(cn.map(|v| v * r - h), cn.map(|v| v * r + h));
            for q in around.iter() {
                let Some((qk, qm)) = node_holder(fine, q) else {
                    continue;
                };
                let mass = fine.blocks[qk].node_mass[qm];
                sm += mass;
                for d in 0..3 {
                    so[d] += mass * (q[d] - cn[d] * r) as f64 / r as f64;
                }
            }
            let mean = if sm > 0.0 {
                so.map(|v| v / sm)
            } else {
                [0.0; 3]
            };
            let off: [f64; 3] =
                std::array::from_fn(|d| (g[d] - cn[d] * r) as f64 / r as f64 - mean[d]);
            let reach = off.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let lim = if reach > 0.5 { 0.5 / reach } else { 1.0 };
            let mut u = [0.0; 3];
            for (c, uc) in u.iter_mut().enumerate() {
                let centre = cb.node.u[c][cm];
                let mut v = centre;
                for d in 0..3 {
                    let mut e = [0i64; 3];
                    e[d] = 1;
                    let side = |sign: i64| {
                        let q: [i64; 3] = std::array::from_fn(|k| cn[k] + sign * e[k]);
                        let (nk, nm) = node_holder(coarse, q)?;
                        Some(coarse.blocks[nk].node.u[c][nm])
                    };
                    if let (Some(m), Some(p)) = (side(-1), side(1)) {
                        v += lim * van_leer(m, centre, p) * off[d];
                    }
                }
                *uc = v;
            }
            let fl: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
            let owned =
                (0..3).all(|d| fl[d] >= 0 && fl[d] <= [b.ext.nx, b.ext.ny, b.ext.nz][d] as isize);
            if owned {
                for (d, v) in b.prescribed_at(fl).into_iter().enumerate() {
                    if let Some(v) = v {
                        u[d] = v;
                    }
                }
            }
            mine.push((b.ext.node(fl[0], fl[1], fl[2]), u));
        }
        new_u.push(mine);
    }
    for (b, mine) in fine.blocks.iter_mut().zip(new_u) {
        for (n, u) in mine {
            for d in 0..3 {
                b.node.u[d][n] = u[d];
            }
        }
    }
    // The kinetic energy balance, per coarse cell whose fine cells the level
    // all holds.
    let mut de: BTreeMap<[i64; 3], f64> = BTreeMap::new();
    for cb in fine.boxes().iter().map(|b| b.coarsen(r).grow(1)) {
        for cc in cb.iter() {
            if !cdom.contains(cc) || de.contains_key(&cc) {
                continue;
            }
            let Some((ck, c)) = cell_holder(coarse, cc) else {
                continue;
            };
            let b = &coarse.blocks[ck];
            let l: [isize; 3] = std::array::from_fn(|d| (cc[d] - b.origin[d]) as isize);
            let m_c = b.mass[c];
            let ke_c: f64 = b
                .ext
                .cell_nodes(l[0], l[1], l[2])
                .iter()
                .map(|&n| m_c * (0..3).map(|d| b.node.u[d][n].powi(2)).sum::<f64>() / 16.0)
                .sum();
            let cells = IBox::new(cc.map(|v| v * r), cc.map(|v| v * r + r - 1));
            let mut ke_f = 0.0;
            let mut all = true;
            for g in cells.iter() {
                let Some((fk, f)) = cell_holder(fine, g) else {
                    all = false;
                    break;
                };
                let fb = &fine.blocks[fk];
                let fl: [isize; 3] = std::array::from_fn(|d| (g[d] - fb.origin[d]) as isize);
                let m = fb.mass[f];
                for n in fb.ext.cell_nodes(fl[0], fl[1], fl[2]) {
                    ke_f += m * (0..3).map(|d| fb.node.u[d][n].powi(2)).sum::<f64>() / 16.0;
                }
            }
            if all && m_c > 0.0 {
                de.insert(cc, (ke_c - ke_f) / m_c);
            }
        }
    }
    for b in &mut fine.blocks {
        for (i, j, k) in b.computed_cells() {
            let g = b.global([i, j, k]).map(|v| v as i64);
            let cc = g.map(|v| v.div_euclid(r));
            let q = b.ext.cell(i, j, k);
            if let Some(d) = de.get(&cc) {
                b.cell.energy[q] += d;
            }
            let m = b.materials[b.material[q] as usize];
            let (rho, e) = (b.cell.density[q], b.cell.energy[q]);
            let st = m.eos.state(rho, e);
            let mut pressure = st.pressure;
            if let (Some(f), Some(s)) = (m.failure, b.stress.as_ref())
                && failed(s.damage[q])
            {
                pressure = f.failed_pressure(pressure);
            }
            b.cell.pressure[q] = pressure;
            let shear = 4.0 * m.strength.shear_modulus() / (3.0 * rho);
            b.cell.sound_speed[q] = (st.sound_speed2 + shear).max(0.0).sqrt();
        }
    }
}

/// Value of `field` in cell storage index `c` of block `b` (time level n).
fn field_value(b: &Block, field: TagField, c: usize) -> f64 {
    match field {
        TagField::InternalEnergy => b.cell.energy[c],
        TagField::Pressure => b.cell.pressure[c],
        TagField::Density => b.cell.density[c],
        TagField::EpsP => b.stress.as_ref().map_or(0.0, |s| s.eps_p[c]),
        TagField::Damage => b.stress.as_ref().map_or(0.0, |s| s.damage[c]),
        TagField::Velocity => {
            let (i, j, k) = b.ext.cell_ijk(c);
            b.ext
                .cell_nodes(i, j, k)
                .iter()
                .map(|&n| (0..3).map(|d| b.node.u[d][n].powi(2)).sum::<f64>().sqrt())
                .sum::<f64>()
                / 8.0
        }
    }
}

/// Tag the cells of 3D level `level` (level number `l`, for the
/// indicators' level factor) where any indicator fires (paper eq. 22, in
/// three logical directions), into `tags`: the second-difference detector
/// over the level's largest |φ| (beyond a physical face the cell mirrors
/// itself, as the 2D ghosts do), or Löhner's form (a direction reaching
/// beyond a physical face left out). Reads the neighbours through the
/// level's blocks, so no ghost fill is needed.
pub fn tag_level(level: &HexLevel, l: usize, indicators: &[Indicator], tags: &mut TagMap<3>) {
    let dom = level.domain.cells;
    for ind in indicators {
        let mut phi0: f64 = 0.0;
        if ind.detector == Detector::SecondDifference {
            for b in &level.blocks {
                for (i, j, k) in b.interior() {
                    phi0 = phi0.max(field_value(b, ind.field, b.ext.cell(i, j, k)).abs());
                }
            }
        }
        let threshold = ind.threshold_on(l);
        let at = |g: [i64; 3]| {
            cell_holder(level, g).map(|(k, c)| field_value(&level.blocks[k], ind.field, c))
        };
        for b in &level.blocks {
            for (i, j, k) in b.interior() {
                let g = b.global([i, j, k]).map(|v| v as i64);
                let c = field_value(b, ind.field, b.ext.cell(i, j, k));
                let (mut num, mut den) = (0.0, 0.0);
                for d in 0..3 {
                    let (mut gp, mut gm) = (g, g);
                    gp[d] += 1;
                    gm[d] -= 1;
                    let inside = dom.contains(gp) && dom.contains(gm);
                    let (p, m) = (at(gp).unwrap_or(c), at(gm).unwrap_or(c));
                    let d2 = p - 2.0 * c + m;
                    match ind.detector {
                        Detector::SecondDifference => num += d2 * d2,
                        Detector::Lohner if inside => {
                            let w = (p - c).abs()
                                + (c - m).abs()
                                + ind.epsilon * (p.abs() + 2.0 * c.abs() + m.abs());
                            num += d2 * d2;
                            den += w * w;
                        }
                        Detector::Lohner => {}
                    }
                }
                let value = match ind.detector {
                    Detector::SecondDifference => num.sqrt() / phi0.max(ind.epsilon),
                    Detector::Lohner if den > 0.0 => (num / den).sqrt(),
                    Detector::Lohner => 0.0,
                };
                if value > threshold {
                    tags.set(g);
                }
            }
        }
    }
}

/// Run `f(block, storage index)` on every block of `level` holding node
/// `g` (a node on faces between blocks has a copy in each).
fn set_node(level: &mut HexLevel, g: [i64; 3], f: impl Fn(&mut Block, usize)) {
    for b in &mut level.blocks {
        let l: [i64; 3] = std::array::from_fn(|d| g[d] - b.origin[d]);
        let n = [b.ext.nx, b.ext.ny, b.ext.nz];
        if (0..3).all(|d| l[d] >= 0 && l[d] <= n[d] as i64) {
            let m = b.ext.node(l[0] as isize, l[1] as isize, l[2] as isize);
            f(b, m);
        }
    }
}

/// A block of `level` holding node `g` (every block holding it computes
/// it alike), and its storage index there.
fn node_holder(level: &HexLevel, g: [i64; 3]) -> Option<(usize, usize)> {
    (0..8i64)
        .map(|a| [g[0] - (a & 1), g[1] - ((a >> 1) & 1), g[2] - (a >> 2)])
        .find_map(|c| level.layout().boxes().find(c))
        .map(|k| {
            let b = &level.blocks[k];
            let l: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
            (k, b.ext.node(l[0], l[1], l[2]))
        })
}

/// The sums eq. 21 takes over the r³ fine cells of coarse cell `cc`.
struct FineSums {
    mass: f64,
    mass_energy: f64,
    volume: f64,
    /// m |u|²/16 per cell and corner.
    kinetic: f64,
    /// Volume-weighted s (5), εp, damage.
    hist: [f64; 7],
    /// The heaviest material (the first on ties).
    material: u16,
}

fn fine_sums(fine: &HexLevel, cc: [i64; 3], r: i64, mat_mass: &mut Vec<(u16, f64)>) -> FineSums {
    let mut s = FineSums {
        mass: 0.0,
        mass_energy: 0.0,
        volume: 0.0,
        kinetic: 0.0,
        hist: [0.0; 7],
        material: 0,
    };
    mat_mass.clear();
    let cells = IBox::new(cc.map(|v| v * r), cc.map(|v| v * r + r - 1));
    for g in cells.iter() {
        let Some((k, c)) = cell_holder(fine, g) else {
            continue;
        };
        let b = &fine.blocks[k];
        let l: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
        let (m, v) = (b.mass[c], b.cell.volume[c]);
        s.mass += m;
        s.mass_energy += m * b.cell.energy[c];
        s.volume += v;
        for n in b.ext.cell_nodes(l[0], l[1], l[2]) {
            let u2: f64 = (0..3).map(|d| b.node.u[d][n] * b.node.u[d][n]).sum();
            s.kinetic += m * u2 / 16.0;
        }
        if let Some(st) = b.stress.as_ref() {
            for q in 0..5 {
                s.hist[q] += v * st.s[q][c];
            }
            s.hist[5] += v * st.eps_p[c];
            s.hist[6] += v * st.damage[c];
        }
        let mat = b.material[c];
        match mat_mass.iter_mut().find(|x| x.0 == mat) {
            Some(x) => x.1 += m,
            None => mat_mass.push((mat, m)),
        }
    }
    s.material = mat_mass
        .iter()
        .fold((0u16, -1.0), |best, x| if x.1 > best.1 { *x } else { best })
        .0;
    s
}

/// Coarse cell `cc` (storage index `c` of block `b`, whose nodes are
/// synchronised already) from the sums of its fine cells (eq. 21).
fn finish_coarse_cell(b: &mut Block, cc: [i64; 3], c: usize, s: &FineSums) {
    let l: [isize; 3] = std::array::from_fn(|d| (cc[d] - b.origin[d]) as isize);
    let nodes = b.ext.cell_nodes(l[0], l[1], l[2]);
    let hex = b.node.hex(&nodes);
    let ke_c: f64 = nodes
        .iter()
        .map(|&n| {
            let u2: f64 = (0..3).map(|d| b.node.u[d][n] * b.node.u[d][n]).sum();
            s.mass * u2 / 16.0
        })
        .sum();
    let m = s.mass;
    let v = s.volume;
    let e = (s.mass_energy + s.kinetic - ke_c) / m;
    let rho = m / v;
    b.defect[c] = v - hex_volume(&hex);
    b.mass[c] = m;
    b.material[c] = s.material;
    b.cell.volume[c] = v;
    b.cell.density[c] = rho;
    b.cell.energy[c] = e;
    let mat = b.materials[s.material as usize];
    let st = mat.eos.state(rho, e);
    let mut pressure = st.pressure;
    if let Some(stress) = b.stress.as_mut() {
        for q in 0..5 {
            stress.s[q][c] = s.hist[q] / v;
        }
        stress.eps_p[c] = s.hist[5] / v;
        stress.hardening[c] = mat.strength.hardening(stress.eps_p[c]);
        stress.damage[c] = s.hist[6] / v;
        if let Some(f) = mat.failure
            && failed(stress.damage[c])
        {
            pressure = f.failed_pressure(pressure);
        }
    }
    b.cell.pressure[c] = pressure;
    let shear = 4.0 * mat.strength.shear_modulus() / (3.0 * rho);
    b.cell.sound_speed[c] = (st.sound_speed2 + shear).max(0.0).sqrt();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::Serial;
    use crate::exact::riemann::{Primitive, RiemannSolution};
    use crate::kernels::hex::extent::Extent3;
    use crate::kernels::hex::lagrange::{Face, HexMaterial, Placement};
    use crate::material::eos::{IdealGas, Linear};
    use crate::material::strength::Elastic;
    use crate::material::{EosModel, StrengthModel};
    use std::sync::Arc;

    const PRM: Params = Params::SCENE_DEFAULTS;

    /// A level of `shape` cells over [0, hi] cut into `boxes`, one material,
    /// cells filled by `init(centre) -> (density, energy, velocity)`.
    fn level(
        shape: [i64; 3],
        boxes: Vec<IBox<3>>,
        hi: [f64; 3],
        faces: [Face; 6],
        mat: HexMaterial,
        init: &(dyn Fn([f64; 3]) -> (f64, f64, [f64; 3]) + Sync),
    ) -> HexLevel {
        let cells = IBox::new([0; 3], shape.map(|n| n - 1));
        let make = |place: Placement, ext: Extent3, f: [Face; 6]| {
            Block::materials_box_in(place, ext, [0.0; 3], hi, f, vec![mat], |_, x| {
                let (rho, e, u) = init(x);
                (0, rho, e, u)
            })
        };
        HexLevel::new(cells, boxes, faces, 2, Arc::new(Serial), make)
    }

    fn gas() -> HexMaterial {
        HexMaterial::new(
            EosModel::IdealGas(IdealGas { gamma: 1.4 }),
            StrengthModel::Fluid,
        )
    }

    fn whole(shape: [i64; 3]) -> Vec<IBox<3>> {
        vec![IBox::new([0; 3], shape.map(|n| n - 1))]
    }

    /// A hot sphere at `c` of radius 0.2 in a gas at rest.
    fn blast(c: [f64; 3]) -> impl Fn([f64; 3]) -> (f64, f64, [f64; 3]) + Sync {
        move |x| {
            let r2: f64 = (0..3).map(|d| (x[d] - c[d]).powi(2)).sum();
            (1.0, if r2 < 0.04 { 20.0 } else { 0.1 }, [0.0; 3])
        }
    }

    fn bits(level: &HexLevel) -> Vec<u64> {
        let mut out = Vec::new();
        for g in level.domain.cells.iter() {
            let (b, c) = level.cell_at(g).unwrap();
            out.extend([b.cell.density[c], b.cell.energy[c]].map(f64::to_bits));
        }
        for g in level.domain.cells.nodes().iter() {
            let (b, n) = level.node_at(g).unwrap();
            out.extend(
                (0..3)
                    .flat_map(|d| [b.node.x[d][n], b.node.u[d][n]])
                    .map(f64::to_bits),
            );
        }
        out
    }

    #[test]
    fn a_fine_level_over_the_whole_domain_is_the_uniform_fine_run_bit_for_bit() {
        // Nothing of the coarse level reaches a fine level without an
        // interface: subcycled (3 fine steps per coarse step) it is the
        // uniform fine mesh stepped alone, to the bit, and the coarse
        // level is its restriction (the leaf sums are the fine level's).
        let init = blast([0.3, 0.4, 0.5]);
        let coarse = level(
            [4; 3],
            whole([4; 3]),
            [1.0; 3],
            [Face::Wall; 6],
            gas(),
            &init,
        );
        let split = IBox::new([0; 3], [11; 3]).chop([12, 6, 12]);
        let fine = level([12; 3], split, [1.0; 3], [Face::Wall; 6], gas(), &init);
        let mut h = HexHierarchy::new(vec![coarse, fine], 3, true).unwrap();
        let mut uniform = level(
            [12; 3],
            whole([12; 3]),
            [1.0; 3],
            [Face::Wall; 6],
            gas(),
            &init,
        );
        let dt = 2e-3;
        for _ in 0..4 {
            h.step(3.0 * dt, &PRM).unwrap();
            for _ in 0..3 {
                uniform.step(dt, &PRM).unwrap();
            }
        }
        assert_eq!(bits(&h.levels()[1]), bits(&uniform));
        let (ke, ie) = h.energies();
        let (ke_u, ie_u) = uniform.energies();
        assert!((ke - ke_u).abs() <= 1e-14 * (ke_u + ie_u), "{ke} {ke_u}");
        assert!((ie - ie_u).abs() <= 1e-14 * (ke_u + ie_u), "{ie} {ie_u}");
        assert!((h.total_mass() - uniform.total_mass()).abs() <= 1e-13);
        // The coarse level holds the fine cells' sums.
        let coarse = &h.levels()[0];
        assert!((coarse.total_mass() - uniform.total_mass()).abs() <= 1e-13);
        let (cke, cie) = coarse.energies();
        assert!(
            ((cke + cie) - (ke_u + ie_u)).abs() <= 1e-13 * (ke_u + ie_u),
            "{} {}",
            cke + cie,
            ke_u + ie_u
        );
    }

    #[test]
    fn a_uniformly_translating_solid_stays_uniform_across_the_interfaces() {
        // Constant fields are preserved (paper §4.2, principle (a)): an
        // unstrained elastic block in uniform motion with free faces, a
        // fine patch in its middle and a finer one in that, moves on
        // unchanged through the interface drive, the reflux and eq. 21.
        let u0 = [0.11, -0.05, 0.03];
        let solid = HexMaterial::new(
            EosModel::Linear(Linear { k: 1.0, rho0: 2.0 }),
            StrengthModel::Elastic(Elastic { g: 0.4 }),
        );
        let init = move |_: [f64; 3]| (2.0, 0.0, u0);
        let hi = [1.0, 0.8, 0.6];
        let faces = [Face::Free; 6];
        let l0 = level([5, 4, 3], whole([5, 4, 3]), hi, faces, solid, &init);
        let b1 = vec![
            IBox::new([3, 3, 0], [5, 8, 8]),
            IBox::new([6, 3, 0], [11, 8, 8]),
        ];
        let l1 = level([15, 12, 9], b1, hi, faces, solid, &init);
        let b2 = IBox::new([12, 12, 0], [26, 20, 8]);
        let l2 = level([45, 36, 27], vec![b2], hi, faces, solid, &init);
        let mut h = HexHierarchy::new(vec![l0, l1, l2], 3, true).unwrap();
        let mut dt = h.initial_dt(0.5);
        for _ in 0..6 {
            dt = h.step(dt, &PRM).unwrap().stable.min(1.1 * dt);
        }
        for (l, level) in h.levels().iter().enumerate() {
            for b in &level.blocks {
                for (i, j, k) in b.owned_nodes() {
                    let n = b.ext.node(i, j, k);
                    for d in 0..3 {
                        let e = (b.node.u[d][n] - u0[d]).abs();
                        assert!(
                            e < 1e-14,
                            "level {l} node {:?}: u{d} off by {e}",
                            b.global([i, j, k])
                        );
                    }
                }
                for (i, j, k) in b.interior() {
                    let c = b.ext.cell(i, j, k);
                    let e = (b.cell.density[c] - 2.0).abs();
                    assert!(
                        e < 1e-13,
                        "level {l} cell {:?}: density off by {e}",
                        b.global([i, j, k])
                    );
                }
            }
        }
    }

    /// A blast from the middle of a walled box through the interface of a
    /// patch over its middle: (relative mass change, relative energy change,
    /// kinetic share of the energy) after 25 steps.
    fn blast_audit(reflux: bool) -> (f64, f64, f64) {
        let init = blast([0.5; 3]);
        let faces = [Face::Wall; 6];
        let l0 = level([6; 3], whole([6; 3]), [1.0; 3], faces, gas(), &init);
        let l1 = level(
            [18; 3],
            vec![IBox::new([3; 3], [11; 3])],
            [1.0; 3],
            faces,
            gas(),
            &init,
        );
        let mut h = HexHierarchy::new(vec![l0, l1], 3, true).unwrap();
        h.set_reflux(reflux);
        let m0 = h.total_mass();
        let (ke0, ie0) = h.energies();
        let mut dt = h.initial_dt(0.5);
        for _ in 0..25 {
            dt = h.step(dt, &PRM).unwrap().stable.min(1.1 * dt);
        }
        let (ke, ie) = h.energies();
        let e0 = ke0 + ie0;
        ((h.total_mass() - m0) / m0, (ke + ie - e0) / e0, ke / e0)
    }

    #[test]
    fn a_blast_through_an_interface_conserves_mass_exactly_and_the_reflux_balances_energy() {
        // Measured: energy +3.60e-3 with the reflux, −4.23e-2 without (the
        // coarse level then pushes the interface with the coarse cells'
        // forces and mass alone); mass exact either way.
        let (dm, de, ke) = blast_audit(true);
        let (dm_off, de_off, _) = blast_audit(false);
        eprintln!("mass {dm:e} energy {de:e} (no reflux {de_off:e}) kinetic share {ke}");
        assert!(
            dm.abs() < 1e-14 && dm_off.abs() < 1e-14,
            "mass {dm:e} {dm_off:e}"
        );
        assert!(ke > 0.05, "the blast moved: kinetic share {ke}");
        assert!(de.abs() < 4e-3, "energy {de:e}");
        assert!(
            de_off.abs() > 10.0 * de.abs(),
            "reflux {de:e}, none {de_off:e}"
        );
    }

    #[test]
    fn any_thread_count_gives_the_same_bits() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let init = blast([0.4, 0.5, 0.6]);
                let faces = [Face::Wall; 6];
                let l0 = level([6; 3], whole([6; 3]), [1.0; 3], faces, gas(), &init);
                let b1 = vec![
                    IBox::new([3; 3], [8, 11, 11]),
                    IBox::new([9, 3, 3], [11; 3]),
                ];
                let l1 = level([18; 3], b1, [1.0; 3], faces, gas(), &init);
                let mut h = HexHierarchy::new(vec![l0, l1], 3, true).unwrap();
                let mut dt = h.initial_dt(0.5);
                for _ in 0..8 {
                    dt = h.step(dt, &PRM).unwrap().stable.min(1.1 * dt);
                }
                (
                    bits(&h.levels()[0]),
                    h.levels()[1]
                        .blocks
                        .iter()
                        .map(|b| {
                            b.node.u[0]
                                .iter()
                                .chain(&b.cell.energy)
                                .map(|v| v.to_bits())
                                .collect::<Vec<_>>()
                        })
                        .collect::<Vec<_>>(),
                )
            })
        };
        assert!(run(1) == run(2), "1 and 2 threads differ");
    }

    /// The cell of `g` of `level`: (mass, energy, density, Σ corners m u²/16).
    fn cell_state(level: &HexLevel, g: [i64; 3]) -> [f64; 4] {
        let (b, c) = level.cell_at(g).unwrap();
        let (i, j, k) = b.ext.cell_ijk(c);
        let m = b.mass[c];
        let ke: f64 = b
            .ext
            .cell_nodes(i, j, k)
            .iter()
            .map(|&n| m * (0..3).map(|d| b.node.u[d][n].powi(2)).sum::<f64>() / 16.0)
            .sum();
        [m, b.cell.energy[c], b.cell.density[c], ke]
    }

    #[test]
    fn refinement_conserves_cell_by_cell_and_coarsening_inverts_it() {
        // A smooth moving gas on 6³ refined by 3 over its cells 1..4 in two
        // fine blocks (paper §4.2, principles (d) and (e)).
        let init = |x: [f64; 3]| {
            (
                1.0 + 0.3 * x[0] + 0.2 * x[1] * x[2],
                1.0 + 0.5 * x[1] * x[1],
                [0.2 * x[2], -0.1 * x[0] * x[0], 0.3 * x[1] * x[0]],
            )
        };
        let faces = [Face::Wall; 6];
        let coarse = level([6; 3], whole([6; 3]), [1.0; 3], faces, gas(), &init);
        let blocks = vec![
            IBox::new([3; 3], [8, 14, 14]),
            IBox::new([9, 3, 3], [14; 3]),
        ];
        let blank = |_: [f64; 3]| (1.0, 1.0, [0.0; 3]);
        let mut fine = level([18; 3], blocks, [1.0; 3], faces, gas(), &blank);
        refine_level(&coarse, 3, &mut fine);
        let (mut worst_m, mut worst_e): (f64, f64) = (0.0, 0.0);
        for cc in IBox::new([1; 3], [4; 3]).iter() {
            let [m_c, e_c, _, ke_c] = cell_state(&coarse, cc);
            let (mut m, mut e) = (0.0, 0.0);
            for g in IBox::new(cc.map(|v| 3 * v), cc.map(|v| 3 * v + 2)).iter() {
                let [mf, ef, _, kf] = cell_state(&fine, g);
                m += mf;
                e += mf * ef + kf;
            }
            worst_m = worst_m.max((m - m_c).abs() / m_c);
            worst_e = worst_e.max((e - m_c * e_c - ke_c).abs() / (m_c * e_c + ke_c));
        }
        assert!(worst_m < 1e-14, "mass {worst_m:e}");
        assert!(worst_e < 1e-14, "total energy {worst_e:e}");
        // The fine fields vary: the slopes were taken.
        let a = cell_state(&fine, [3; 3]);
        let b = cell_state(&fine, [5; 3]);
        assert!(a[2] != b[2] && a[1] != b[1]);
        // Eq. 21 on the refined level gives the coarse state back.
        let again = level([6; 3], whole([6; 3]), [1.0; 3], faces, gas(), &init);
        let h = HexHierarchy::new(vec![again, fine], 3, true).unwrap();
        let back = &h.levels()[0];
        for cc in IBox::new([1; 3], [4; 3]).iter() {
            let (want, got) = (cell_state(&coarse, cc), cell_state(back, cc));
            for q in 0..4 {
                let e = (got[q] - want[q]).abs() / want[q].abs().max(1e-300);
                assert!(
                    e < 1e-13,
                    "cell {cc:?} field {q}: {} {} ({e:e})",
                    got[q],
                    want[q]
                );
            }
        }
        for g in IBox::new([2; 3], [4; 3]).iter() {
            let ((b0, n0), (b1, n1)) = (coarse.node_at(g).unwrap(), back.node_at(g).unwrap());
            for d in 0..3 {
                let e = (b1.node.u[d][n1] - b0.node.u[d][n0]).abs();
                assert!(e < 1e-15, "node {g:?} u{d} off by {e:e}");
                assert_eq!(b1.node.x[d][n1], b0.node.x[d][n0], "node {g:?} x{d}");
            }
        }
    }

    #[test]
    fn eq_22_tags_the_cells_beside_a_jump_and_nothing_in_a_constant_field() {
        use crate::amr::cluster::{ClusterParams, cluster};
        // Density 2 for x < 0.5, 1 beyond, on 8×5×4 cells in two blocks:
        // C = |Δρ| / max ρ = 0.5 in the two columns beside the jump, 0
        // elsewhere (the faces mirror).
        let init = |x: [f64; 3]| (if x[0] < 0.5 { 2.0 } else { 1.0 }, 1.0, [0.0; 3]);
        let blocks = vec![
            IBox::new([0; 3], [2, 4, 3]),
            IBox::new([3, 0, 0], [7, 4, 3]),
        ];
        let lv = level([8, 5, 4], blocks, [1.0; 3], [Face::Wall; 6], gas(), &init);
        let ind = |field, threshold, detector| Indicator {
            field,
            threshold,
            epsilon: 1e-3,
            detector,
            level_factor: 1.0,
        };
        let mut tags = TagMap::new(lv.domain.cells);
        tag_level(
            &lv,
            0,
            &[ind(TagField::Density, 0.3, Detector::SecondDifference)],
            &mut tags,
        );
        assert_eq!(tags.count(), 2 * 5 * 4);
        assert!(tags.tagged().all(|g| g[0] == 3 || g[0] == 4), "{tags:?}");
        // Above the detector's value, and on the constant energy: nothing.
        let mut none = TagMap::new(lv.domain.cells);
        tag_level(
            &lv,
            0,
            &[ind(TagField::Density, 0.6, Detector::SecondDifference)],
            &mut none,
        );
        tag_level(
            &lv,
            0,
            &[ind(TagField::InternalEnergy, 1e-9, Detector::Lohner)],
            &mut none,
        );
        assert!(none.is_empty(), "{none:?}");
        // Löhner's form tags the same columns (its value is about 1 there,
        // 0 elsewhere).
        let mut lohner = TagMap::new(lv.domain.cells);
        tag_level(
            &lv,
            0,
            &[ind(TagField::Density, 0.4, Detector::Lohner)],
            &mut lohner,
        );
        assert!(lohner == tags, "{lohner:?}");
        // The level factor raises the threshold on finer levels.
        let mut finer = TagMap::new(lv.domain.cells);
        let mut strict = ind(TagField::Density, 0.3, Detector::SecondDifference);
        strict.level_factor = 2.0;
        tag_level(&lv, 1, &[strict], &mut finer);
        assert!(finer.is_empty());
        // Clustered, the tags make one slab box two cells thick.
        let boxes = cluster(&tags.buffered(0), &ClusterParams::default());
        assert_eq!(boxes, vec![IBox::new([3, 0, 0], [4, 4, 3])]);
    }

    /// Sod's problem along x in a 3D slab; `fine`: a patch over the middle
    /// third at ratio 3. Returns the L1 density error against the exact
    /// solution over the leaf cells, and the largest transverse velocity.
    fn sod(nx: i64, fine: bool) -> (f64, f64) {
        let hi = [1.0, 0.1, 0.1];
        let init = |x: [f64; 3]| {
            if x[0] < 0.5 {
                (1.0, 2.5, [0.0; 3])
            } else {
                (0.125, 2.0, [0.0; 3])
            }
        };
        let faces = [Face::Wall; 6];
        let shape = [nx, 3, 3];
        let mut levels = vec![level(shape, whole(shape), hi, faces, gas(), &init)];
        if fine {
            let b = IBox::new([nx, 0, 0], [2 * nx * 3 / 3 - 1, 8, 8]);
            levels.push(level(
                shape.map(|n| 3 * n),
                vec![b],
                hi,
                faces,
                gas(),
                &init,
            ));
        }
        let mut h = HexHierarchy::new(levels, 3, true).unwrap();
        let t_end = 0.09;
        let mut dt = h.initial_dt(0.5);
        while h.time() < t_end - 1e-12 {
            dt = dt.min(t_end - h.time());
            dt = h.step(dt, &PRM).unwrap().stable.min(1.1 * dt);
        }
        let exact = RiemannSolution::solve(
            Primitive::new(1.0, 0.0, 1.0),
            Primitive::new(0.125, 0.0, 0.1),
            1.4,
        );
        let (mut l1, mut transverse): (f64, f64) = (0.0, 0.0);
        let r = h.ratio();
        for (l, level) in h.levels().iter().enumerate() {
            let finer = h.levels().get(l + 1);
            for b in &level.blocks {
                for (i, j, k) in b.interior() {
                    let g = b.global([i, j, k]).map(|v| v as i64);
                    if finer.is_some_and(|f| f.layout().boxes().find(g.map(|v| v * r)).is_some()) {
                        continue;
                    }
                    let c = b.ext.cell(i, j, k);
                    let hex = b.node.hex(&b.ext.cell_nodes(i, j, k));
                    let xc = hex.iter().map(|p| p[0]).sum::<f64>() / 8.0;
                    let v = hex_volume(&hex);
                    let want = exact.sample_at(xc, t_end, 0.5).rho;
                    l1 += v * (b.cell.density[c] - want).abs();
                }
                for (i, j, k) in b.owned_nodes() {
                    let n = b.ext.node(i, j, k);
                    transverse = transverse
                        .max(b.node.u[1][n].abs())
                        .max(b.node.u[2][n].abs());
                }
            }
        }
        (l1 / (hi[1] * hi[2]), transverse)
    }

    #[test]
    fn sod_through_a_fine_patch_is_planar_and_nearer_the_exact_solution() {
        let (coarse, t_c) = sod(30, false);
        let (amr, t_a) = sod(30, true);
        let (fine, _) = sod(90, false);
        eprintln!("L1(rho) coarse {coarse:.4e} amr {amr:.4e} fine {fine:.4e}");
        assert!(
            t_c < 1e-15 && t_a < 5e-13,
            "transverse motion {t_c:e} {t_a:e}"
        );
        // Measured: 1.550e-2 (30 cells), 6.226e-3 (30 + the patch at 90),
        // 6.067e-3 (90): the patch holds the whole wave system, so the
        // composite is within 3% of the fine mesh.
        assert!(amr < 0.42 * coarse, "amr {amr:e} coarse {coarse:e}");
        assert!(amr < 1.05 * fine, "amr {amr:e} fine {fine:e}");
    }
}
