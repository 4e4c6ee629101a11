//! Regridding (paper §4; Berger & Colella 1989 §4): tag on each level, buffer
//! the tags, keep them properly nested inside the level, cluster them
//! (Berger–Rigoutsos), refine the boxes, and build the next finer level —
//! copying the old fine data where the new patches overlap it and refining
//! the coarse data (eq. 16–20) elsewhere.

use super::cluster::{ClusterParams, TagMap, clip_to, cluster};
use super::interlevel::{
    coarse_links, copy_overlap, fill_ghosts_from_coarse, interface_targets, refine_cells,
    refine_kinetic_energy, refine_velocities,
};
use super::level::{Level, LevelShape};
use super::tag::{Indicator, share_tags, tag_level, tag_static};
use super::view::{LevelView, Reads};
use crate::bc::{Boundaries, build_constraints};
use crate::boxes::{Domain, IBox};
use crate::kernels::quad::lagrange::accelerate::update_nodal_mass;
use crate::material::Material;
use crate::mesh::fields::Carried;
use crate::mesh::patch::{LocalBox, Patch};
use rayon::prelude::*;

/// A static refinement box: refine to `level` wherever a cell's centroid lies
/// in [lo, hi] (physical coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaticBox {
    /// The finest level to refine to.
    pub level: usize,
    /// Lower corner.
    pub lo: [f64; 2],
    /// Upper corner.
    pub hi: [f64; 2],
}

/// The AMR settings of a run (the scene's `[amr]`); indicators and thresholds
/// may change between steps.
#[derive(Clone, Debug, PartialEq)]
pub struct AmrParams {
    /// Number of levels (1: no refinement).
    pub max_levels: usize,
    /// Refinement ratio (odd).
    pub ratio: i64,
    /// Coarse steps between regrids.
    pub regrid_interval: u64,
    /// Cells of buffer around tags.
    pub buffer: i64,
    /// Clustering: efficiency, smallest and largest box (coarse cells).
    pub cluster: ClusterParams,
    /// Largest fine patch side (fine cells).
    pub max_patch: i64,
    /// Finer levels take `ratio` steps per coarser step (else all levels share
    /// the finest step).
    pub subcycle: bool,
    /// Leave the cells deep under a finer level out of the Lagrange step
    /// ([`skip_deep_cells`]).
    pub skip_covered: bool,
    /// How synchronisation coarsens a fine level.
    pub coarsen: super::integrate::Coarsening,
    /// Error indicators (eq. 22).
    pub indicators: Vec<Indicator>,
    /// Static refinement boxes.
    pub statics: Vec<StaticBox>,
    /// Coarse cells between a fine level's edge and its coarser level's edge.
    pub nest: i64,
    /// Whether regridding runs (the workbench toggles it).
    pub enabled: bool,
}

/// What the regrid needs besides the levels.
pub struct RegridContext<'a> {
    /// Materials.
    pub materials: &'a [Material],
    /// Axisymmetric geometry.
    pub rz: bool,
    /// The optional fields patches carry.
    pub carried: Carried,
    /// Boundary constraints of every level.
    pub boundaries: &'a Boundaries,
}

/// A flag per cell of a box of level indices (direction 0 fastest).
struct BoxMask {
    window: IBox<2>,
    bits: Vec<bool>,
}

impl BoxMask {
    /// Every cell of `window` unset.
    fn new(window: IBox<2>) -> Self {
        Self {
            window,
            bits: vec![false; window.num_cells() as usize],
        }
    }

    fn at(&self, c: [i64; 2]) -> usize {
        let w = &self.window;
        ((c[1] - w.lo[1]) * w.len(0) + c[0] - w.lo[0]) as usize
    }

    /// The flag of cell `c` (in the window).
    fn get(&self, c: [i64; 2]) -> bool {
        self.bits[self.at(c)]
    }

    /// Set the flag of cell `c` (in the window).
    fn set(&mut self, c: [i64; 2], on: bool) {
        let k = self.at(c);
        self.bits[k] = on;
    }

    /// The cells whose neighbours within `n` along direction `d` (clipped
    /// to the window) are all set.
    fn eroded(&self, n: i64, d: usize) -> Self {
        let w = self.window;
        let mut out = Self::new(w);
        for g in w.iter() {
            let (lo, hi) = ((g[d] - n).max(w.lo[d]), (g[d] + n).min(w.hi[d]));
            let all = (lo..=hi).all(|x| {
                let mut h = g;
                h[d] = x;
                self.get(h)
            });
            out.set(g, all);
        }
        out
    }
}

/// Cells of `level` at least `nest` cells inside the union of its patches.
///
/// A cell is in when the box of cells within `nest` of it, clipped to the
/// domain, lies in the union: per patch, the union's coverage of the patch
/// grown by `nest` (from the boxes meeting it) eroded by `nest` one
/// direction after the other (the clipped box is a product of intervals,
/// and the window is the domain's part of the neighbourhoods of b's cells).
fn nested_region(level: &Level, nest: i64) -> Vec<IBox<2>> {
    let domain = level.domain.cells;
    let mut allowed = TagMap::new(domain);
    for b in level.boxes() {
        let Some(w) = b.grow(nest.max(0)).intersect(&domain) else {
            continue;
        };
        let mut cov = BoxMask::new(w);
        for (_, c) in level.box_array().intersecting(&w) {
            c.iter().for_each(|g| cov.set(g, true));
        }
        let inner = cov.eroded(nest, 0).eroded(nest, 1);
        for g in b.iter().filter(|g| inner.get(*g)) {
            allowed.set(g);
        }
    }
    cluster(
        &allowed,
        &ClusterParams {
            efficiency: 1.0,
            min_patch: 1,
            max_patch: i64::MAX / 4,
        },
    )
}

/// Mark on every level the cells that no finer level covers (the leaves of the
/// composite solution; the finest level's mask stays empty, meaning all), and
/// the cells the Lagrange step may leave out ([`skip_deep_cells`]) when `skip`.
pub fn mark_leaves(levels: &mut [Level], r: i64, skip: bool) {
    for l in 0..levels.len() {
        let (lo, hi) = levels.split_at_mut(l + 1);
        let level = &mut lo[l];
        let finer = hi.first();
        let domain = level.domain;
        for p in &mut level.patches {
            p.leaf.clear();
            p.compute = None;
            p.frozen.clear();
            p.sync_skip_cells.clear();
            p.sync_skip_nodes.clear();
            let Some(f) = finer else { continue };
            // Another rank's patch (a shell) is marked by its owner, but for
            // the cells a synchronisation from this rank's fine patches may
            // leave out on it.
            let mine = p.holds_fields();
            let under_mine = || {
                f.box_array()
                    .intersecting(&p.cells.refine(r))
                    .iter()
                    .any(|&(k, _)| f.owns(k))
            };
            if !(mine || skip && under_mine()) {
                continue;
            }
            let ext = p.ext;
            let g = ext.ng as isize;
            let window = p.cells.grow((DEEP + 2).max(g) as i64);
            let cov = finer_coverage(f, r, &domain, &window);
            let covered = |c: [i64; 2]| cov.get(c);
            if skip {
                skip_deep_cells(p, &domain, covered);
            }
            if !mine {
                continue;
            }
            p.leaf = vec![false; ext.cell_len()];
            for j in -g..ext.ny as isize + g {
                for i in -g..ext.nx as isize + g {
                    let c = ext.cell(i, j);
                    p.leaf[c] = p.acts.get(c).copied().unwrap_or(false) && !covered(p.global(i, j));
                }
            }
        }
        level.share_computed_cells();
    }
}

/// Which cells of `window` (indices of the level `finer` refines by `r`,
/// over `domain`) the finer level covers, as `finer.locate_cell` finds the
/// fine cell at `r` times the index, direction 0 fastest: the cells in the
/// domain from the finer boxes meeting the window, the others (periodic
/// images, beyond a face) by search.
fn finer_coverage(finer: &Level, r: i64, domain: &Domain<2>, window: &IBox<2>) -> BoxMask {
    let mut cov = BoxMask::new(*window);
    for (_, b) in finer.box_array().intersecting(&window.refine(r)) {
        // The cells whose fine cell (r·i, r·j) lies in b.
        let lo = b.lo.map(|x| -(-x).div_euclid(r));
        let hi = b.hi.map(|x| x.div_euclid(r));
        IBox::new(lo, hi).iter().for_each(|c| cov.set(c, true));
    }
    for c in window.iter().filter(|c| !domain.cells.contains(*c)) {
        cov.set(c, finer.locate_cell([c[0] * r, c[1] * r]).is_some());
    }
    cov
}

/// How far (in cells) a left-out cell lies inside the finer level's coverage
/// at least.
const DEEP: isize = 2;

/// Leave out of the Lagrange step the cells of `p` that lie `DEEP` or more
/// cells inside the finer level's coverage (`covered`, on level indices): every
/// cell within `DEEP` of them is covered or beyond a physical face.
///
/// Why that is safe (one step of the predictor–corrector, whose information
/// moves one cell per stage): the finer level reads from this level only the
/// coarse–fine interface nodes and the uncovered cells beyond them. An
/// interface node's new velocity needs the corrector forces of the covered
/// cells touching it (depth 0), hence their predicted state, hence the
/// predicted velocities of their nodes, hence the forces at time n of the cells
/// around those nodes (depth ≤ 1). So the cells of depth ≤ 1 are computed, the
/// rest are not, and the nodes of the left-out cells coast at their velocity
/// (`frozen`), which keeps the depth-1 cells beside them well shaped; the
/// synchronisation after the step replaces every covered cell and node. The
/// result the composite solution sees is bit for bit the full computation's.
///
/// The test is on level indices, so two patches sharing a node agree on it.
pub fn skip_deep_cells(p: &mut Patch, domain: &Domain<2>, covered: impl Fn([i64; 2]) -> bool) {
    let (nx, ny) = (p.ext.nx as isize, p.ext.ny as isize);
    // Coverage over the patch grown by DEEP + 2 (the test for DEEP + 1 of the
    // ghost ring's cells, whose nodes the patch holds, reads that far): beyond a
    // physical face counts as covered, since no uncovered cell lies there.
    let m = DEEP + 2;
    let (wx, wy) = (nx + 2 * m, ny + 2 * m);
    let at = |i: isize, j: isize| ((j + m) * wx + (i + m)) as usize;
    let mut cov = vec![false; (wx * wy) as usize];
    let mut inside = vec![false; (wx * wy) as usize];
    for j in -m..ny + m {
        for i in -m..nx + m {
            let g = p.global(i, j);
            let d = domain.holds_cell(g);
            inside[at(i, j)] = d;
            cov[at(i, j)] = !d || covered(g);
        }
    }
    // Deep by k: an in-domain cell whose (2k + 1)² neighbourhood is covered
    // (the window's coverage eroded by k, one direction after the other;
    // valid wherever the window reaches, which includes the first ghost ring
    // for k ≤ DEEP + 1).
    let deep_by = |k: isize| {
        let erode = |src: &[bool], step: isize| {
            let mut out = vec![false; src.len()];
            for j in -m..ny + m {
                for i in -m..nx + m {
                    let (lo, hi) = if step == 1 { (i, nx + m) } else { (j, ny + m) };
                    if lo - k < -m || lo + k >= hi {
                        continue;
                    }
                    let c = at(i, j) as isize;
                    out[c as usize] = (-k..=k).all(|o| src[(c + o * step) as usize]);
                }
            }
            out
        };
        let mut d = erode(&erode(&cov, 1), wx);
        for (x, &inn) in d.iter_mut().zip(&inside) {
            *x &= inn;
        }
        d
    };
    let deep = deep_by(DEEP);
    let deeper = deep_by(DEEP + 1);
    let deep_cell = |i: isize, j: isize| deep[at(i, j)];
    let interior = (0..ny).any(|j| (0..nx).any(|i| deep_cell(i, j)));
    if !interior {
        return;
    }
    // Computed: the active cells that are not deep interior cells, as boxes of
    // equal row spans merged upwards.
    let act = p.active;
    let mut boxes: Vec<LocalBox> = Vec::new();
    let mut open: Vec<usize> = Vec::new();
    for j in act.j0..=act.j1 {
        let mut spans = Vec::new();
        let mut i = act.i0;
        while i <= act.i1 {
            let skip = |i: isize| i >= 0 && i < nx && j >= 0 && j < ny && deep_cell(i, j);
            if skip(i) {
                i += 1;
                continue;
            }
            let i0 = i;
            while i <= act.i1 && !skip(i) {
                i += 1;
            }
            spans.push((i0, i - 1));
        }
        let mut next_open = Vec::with_capacity(spans.len());
        for (i0, i1) in spans {
            match open
                .iter()
                .find(|&&k| boxes[k].i0 == i0 && boxes[k].i1 == i1 && boxes[k].j1 == j - 1)
            {
                Some(&k) => {
                    boxes[k].j1 = j;
                    next_open.push(k);
                }
                None => {
                    boxes.push(LocalBox {
                        i0,
                        i1,
                        j0: j,
                        j1: j,
                    });
                    next_open.push(boxes.len() - 1);
                }
            }
        }
        open = next_open;
    }
    p.compute = Some(boxes);
    // Frozen: every node of the patch with a deep cell around it. A node
    // whose in-domain cells all lie DEEP + 1 deep is out of reach of the
    // computed cells' edge limiters (they read the nodes of the cells beside
    // them).
    p.sync_skip_nodes = vec![false; p.ext.node_len()];
    for j in 0..=ny {
        for i in 0..=nx {
            let around = [(i - 1, j - 1), (i, j - 1), (i, j), (i - 1, j)];
            let n = p.ext.node(i, j);
            if around.iter().any(|&(a, b)| deep_cell(a, b)) {
                p.frozen.push(n);
            }
            p.sync_skip_nodes[n] = around
                .iter()
                .all(|&(a, b)| !inside[at(a, b)] || deeper[at(a, b)]);
        }
    }
    p.sync_skip_cells = vec![false; p.ext.cell_len()];
    for j in 0..ny {
        for i in 0..nx {
            p.sync_skip_cells[p.ext.cell(i, j)] = deep_cell(i, j);
        }
    }
}

/// What a regrid may do beyond tagging and refining. The initial hierarchy
/// uses it to add the look-ahead tags and to initialise each new level from
/// the scene; a regrid during the run uses [`NoHooks`].
pub trait RegridHooks {
    /// Add tags on the index space of `level` (after buffering, before
    /// clustering): the cells of `level` to be covered by `level + 1`.
    fn extra_tags(&mut self, _level: usize, _tags: &mut TagMap<2>) {}
    /// Level `fine` has just been built over `coarse` (its ghosts filled).
    fn new_level(&mut self, _coarse: &Level, _fine: &mut Level) {}
}

/// A regrid with nothing added.
pub struct NoHooks;

impl RegridHooks for NoHooks {}

/// Regrid every level above the base: returns whether the hierarchy changed.
/// The levels must be synchronised (coarse data under fine patches coarsened).
pub fn regrid(levels: &mut Vec<Level>, p: &AmrParams, ctx: &RegridContext<'_>) -> bool {
    regrid_with(levels, p, ctx, &mut NoHooks)
}

/// [`regrid`] with hooks.
pub fn regrid_with(
    levels: &mut Vec<Level>,
    p: &AmrParams,
    ctx: &RegridContext<'_>,
    hooks: &mut dyn RegridHooks,
) -> bool {
    let changed = regrid_levels(levels, p, ctx, hooks);
    // An unchanged hierarchy keeps its leaves, left-out cells and defects.
    if changed {
        mark_leaves(levels, p.ratio, p.skip_covered);
        drop_leaf_defects(levels, ctx.materials);
    }
    changed
}

/// A cell no finer level covers any more stands for itself: its volume is its
/// quadrilateral's again, and its density and pressure follow (mass and
/// specific energy unchanged, so the composite mass and energy are too).
pub fn drop_leaf_defects(levels: &mut [Level], materials: &[Material]) {
    for level in levels.iter_mut() {
        level.owned_mut().for_each(|(p, _)| {
            if p.cell.volume_defect.is_empty() {
                return;
            }
            let ext = p.ext;
            let all_leaves = p.leaf.is_empty();
            for j in 0..ext.ny as isize {
                for i in 0..ext.nx as isize {
                    let c = ext.cell(i, j);
                    let d = p.cell.volume_defect[c];
                    if d == 0.0 || !(all_leaves || p.leaf[c]) {
                        continue;
                    }
                    p.cell.volume_defect[c] = 0.0;
                    let v = p.cell.volume_0[c] - d;
                    let rho = p.cell.mass[c] / v;
                    let e = p.cell.energy_0[c];
                    let m = &materials[p.cell.material[c] as usize];
                    p.cell.volume_0[c] = v;
                    p.cell.density_0[c] = rho;
                    p.cell.pressure_0[c] = m.eos.state(rho, e).pressure;
                    p.cell.sound_speed_0[c] = m.longitudinal_c2(rho, e).max(0.0).sqrt();
                }
            }
            if all_leaves {
                p.cell.volume_defect = Vec::new();
            }
        });
    }
}

fn regrid_levels(
    levels: &mut Vec<Level>,
    p: &AmrParams,
    ctx: &RegridContext<'_>,
    hooks: &mut dyn RegridHooks,
) -> bool {
    let r = p.ratio;
    let mut changed = false;
    for l in 0..p.max_levels.saturating_sub(1) {
        if l >= levels.len() {
            break;
        }
        levels[l].fill_ghosts();
        let coarse = &levels[l];
        let mut tags = TagMap::new(coarse.domain.cells);
        tag_level(coarse, &p.indicators, &mut tags);
        let statics: Vec<([f64; 2], [f64; 2])> = p
            .statics
            .iter()
            .filter(|s| s.level > l)
            .map(|s| (s.lo, s.hi))
            .collect();
        tag_static(coarse, &statics, &mut tags);
        share_tags(coarse, &mut tags);
        let mut tags = tags.buffered(p.buffer);
        hooks.extra_tags(l, &mut tags);
        let mut boxes = cluster(&tags, &p.cluster);
        if l >= 1 {
            boxes = clip_to(&boxes, &nested_region(coarse, p.nest));
        }
        // Fine patches no longer than max_patch fine cells, on whole coarse cells.
        let m = (p.max_patch / r).max(1);
        let fine: Vec<IBox<2>> = boxes
            .iter()
            .flat_map(|b| b.chop([m, m]))
            .map(|b| b.refine(r))
            .collect();
        let old = levels.get(l + 1);
        // A level whose coarser level was rebuilt is rebuilt too (copying all
        // its data), since its links point into the coarser level's patches.
        if !changed
            && let Some(o) = old
            && o.boxes() == fine
        {
            continue;
        }
        changed = true;
        if fine.is_empty() {
            levels.truncate(l + 1);
            break;
        }
        let scale = r.pow((l + 1) as u32);
        let mut new = build_fine_level(&levels[l], levels.get(l + 1), &fine, r, scale, ctx);
        hooks.new_level(&levels[l], &mut new);

        if l + 1 < levels.len() {
            levels[l + 1] = new;
        } else {
            levels.push(new);
        }
    }
    changed
}

/// Positions and velocities of the nodes of `p` marked in `keep` from the
/// old level's owner of each (a node of a copied cell that
/// [`copy_overlap`] did not reach because another patch holds that cell).
fn copy_kept_nodes(old: &LevelView<'_>, p: &mut Patch, keep: &[bool]) {
    // A node strictly inside an old patch's node box is that patch's: copied
    // from it without a search; the rest are located one by one.
    let mut done = vec![false; keep.len()];
    let level = old.level();
    for (q, _) in level.box_array().intersecting(&p.cells) {
        let Some(inner) = level.boxes()[q]
            .nodes()
            .grow(-1)
            .intersect(&p.cells.nodes())
        else {
            continue;
        };
        let src = old.patch(q);
        for g in inner.iter() {
            let (i, j) = p.local(g);
            let n = p.ext.node(i, j);
            if !keep[n] {
                continue;
            }
            let (qi, qj) = src.local(g);
            let m = src.ext.node(qi, qj);
            p.node.x_0[n] = src.node.x_0[m];
            p.node.y_0[n] = src.node.y_0[m];
            p.node.u_0[n] = src.node.u_0[m];
            p.node.v_0[n] = src.node.v_0[m];
            done[n] = true;
        }
    }
    for j in 0..=p.ext.ny as isize {
        for i in 0..=p.ext.nx as isize {
            let n = p.ext.node(i, j);
            if !keep[n] || done[n] {
                continue;
            }
            let Some((src, qi, qj)) = old.node(p.global(i, j)) else {
                continue;
            };
            let m = src.ext.node(qi, qj);
            p.node.x_0[n] = src.node.x_0[m];
            p.node.y_0[n] = src.node.y_0[m];
            p.node.u_0[n] = src.node.u_0[m];
            p.node.v_0[n] = src.node.v_0[m];
        }
    }
}

/// What refining the fine patch over `cells` reads of the coarse level: the
/// cells around each coarse cell under it (the slopes of eq. 16) and the
/// nodes around each of their nodes (the velocity slopes).
fn coarse_reads(coarse: &Level, r: i64, cells: &IBox<2>, reads: &mut Reads) {
    let cbox = cells.coarsen(r);
    for cg in cbox.iter() {
        if let Some(at) = coarse.locate_cell(cg) {
            reads.around_cell(coarse, at, 1);
        }
    }
    for cn in cbox.nodes().iter() {
        if let Some(at) = coarse.locate_node(cn) {
            reads.around_node(coarse, at, 1);
        }
    }
}

/// What the new patch `p` keeps of the old fine level: the cells it overlaps
/// and the owners of the nodes marked in `keep`.
fn old_reads(old: &Level, p: &Patch, keep: &[bool], reads: &mut Reads) {
    for (q, common) in old.box_array().intersecting(&p.cells) {
        let lo = old.boxes()[q].lo;
        let local = |g: [i64; 2]| [(g[0] - lo[0]) as isize, (g[1] - lo[1]) as isize];
        reads.cells(old, q, local(common.lo), local(common.hi));
    }
    for j in 0..=p.ext.ny as isize {
        for i in 0..=p.ext.nx as isize {
            if keep[p.ext.node(i, j)]
                && let Some(at) = old.locate_node(p.global(i, j))
            {
                reads.around_node(old, at, 0);
            }
        }
    }
}

/// What the velocities of new patch `k` read of the other new patches: the
/// nodal masses of the blocks of its nodes' coarse nodes, which reach `h` =
/// (r − 1)/2 fine nodes beyond the patch (its nodes strictly inside are
/// its own).
fn block_reads(fine: &Level, k: usize, r: i64, reads: &mut Reads) {
    let nodes = fine.boxes()[k].nodes();
    let inner = nodes.grow(-1);
    for g in nodes.grow((r - 1) / 2).iter() {
        if inner.contains(g) {
            continue;
        }
        if let Some(at) = fine.locate_node(g)
            && at.0 != k
        {
            reads.around_node(fine, at, 0);
        }
    }
}

/// Build a fine level over `boxes` (fine index space) from its coarse level
/// (whose ghosts must be filled) and, where they overlap, the old fine level.
/// The new level is spread over the coarse level's ranks (balanced by cell
/// count); each rank builds the patches it owns, reading the coarse and old
/// fine data it does not own through windows ([`LevelView`]).
pub fn build_fine_level(
    coarse: &Level,
    old: Option<&Level>,
    boxes: &[IBox<2>],
    r: i64,
    scale: i64,
    ctx: &RegridContext<'_>,
) -> Level {
    assert!(
        boxes.iter().all(|b| b.is_coarsenable(r)),
        "fine patches must be unions of whole coarse cells"
    );
    let domain = Domain {
        cells: coarse.domain.cells.refine(r),
        periodic: coarse.domain.periodic,
    };
    let shape = LevelShape {
        index: coarse.index + 1,
        domain,
        faces: coarse.faces,
        ng: coarse.ng,
        carried: ctx.carried,
        axisymmetric: ctx.rz,
    };
    let mut lv = Level::spread(shape, boxes, coarse.shared_comm());
    let owned: Vec<bool> = (0..lv.patches.len()).map(|k| lv.owns(k)).collect();
    let from_old =
        |cg: [i64; 2]| old.is_some_and(|o| o.locate_cell([cg[0] * r, cg[1] * r]).is_some());
    // A node is copied from the old level when any new cell around it is,
    // whichever patch holds that cell: every copy of a node shared by two
    // patches must start equal, and a refined cell next to a copied one
    // takes its volume from the copied corner.
    let kept: Vec<Vec<bool>> = lv
        .patches
        .iter()
        .zip(&owned)
        .map(|(p, &mine)| {
            if !mine {
                return Vec::new();
            }
            let mut keep = vec![false; p.ext.node_len()];
            if old.is_none() {
                return keep;
            }
            // Whether each coarse cell under the patch and its ring was
            // fine before, looked up once.
            let cb = p.cells.grow(1).coarsen(r);
            let was: Vec<bool> = cb.iter().map(from_old).collect();
            let was_fine = |c: [i64; 2]| {
                let cg = [c[0].div_euclid(r) - cb.lo[0], c[1].div_euclid(r) - cb.lo[1]];
                was[(cg[1] * cb.len(0) + cg[0]) as usize]
            };
            for j in 0..=p.ext.ny as isize {
                for i in 0..=p.ext.nx as isize {
                    let g = p.global(i, j);
                    keep[p.ext.node(i, j)] = [
                        [g[0] - 1, g[1] - 1],
                        [g[0], g[1] - 1],
                        [g[0], g[1]],
                        [g[0] - 1, g[1]],
                    ]
                    .iter()
                    .any(|c| {
                        was_fine(*c) && (p.cells.contains(*c) || lv.locate_cell(*c).is_some())
                    });
                }
            }
            keep
        })
        .collect();
    // The coarse data under this rank's new patches and the old fine data
    // they keep (one process owns it all and reads it in place).
    let distributed = lv.comm().size() > 1;
    let mut reads = (Reads::new(), Reads::new());
    let reading = |k: &usize| distributed && owned[*k];
    for (k, p) in lv.patches.iter().enumerate().filter(|(k, _)| reading(k)) {
        coarse_reads(coarse, r, &p.cells, &mut reads.0);
        if let Some(o) = old {
            old_reads(o, p, &kept[k], &mut reads.1);
        }
    }
    let coarse_view = LevelView::fetch(coarse, &reads.0);
    let old_view = old.map(|o| LevelView::fetch(o, &reads.1));
    let mut refined: Vec<Vec<[i64; 2]>> = vec![Vec::new(); lv.patches.len()];
    for (k, p) in lv.patches.iter_mut().enumerate().filter(|(k, _)| owned[*k]) {
        let keep = &kept[k];
        if let Some(o) = &old_view {
            copy_overlap(o, p);
            copy_kept_nodes(o, p, keep);
        }
        refined[k] = refine_cells(
            &coarse_view,
            r,
            ctx.materials,
            ctx.rz,
            p,
            |cg| !from_old(cg),
            |n| keep[n],
        );
    }
    drop(old_view);
    lv.fill_ghosts();
    // The links of this rank's patches and of the others' patches that read
    // a coarse patch this rank owns (read from the boxes alone: a rank learns
    // from them what to send). A patch's links read coarse cells and nodes
    // under its grown box and one coarse cell beyond, periodic images
    // included; a patch whose region meets none of this rank's coarse
    // patches gets no links here (its owner builds them).
    let mine_coarse: Vec<IBox<2>> = (0..coarse.patches.len())
        .filter(|&k| coarse.owns(k))
        .map(|k| coarse.patches[k].cells)
        .collect();
    let shifts = coarse.domain.periodic_shifts();
    let partner = |p: &Patch| {
        let region = p.cells.grow(p.ext.ng as i64 + 1).coarsen(r).grow(1);
        shifts
            .iter()
            .any(|&s| mine_coarse.iter().any(|b| b.intersects(&region.shift(s))))
    };
    let links: Vec<_> = lv
        .patches
        .iter()
        .enumerate()
        .map(|(k, p)| {
            if !distributed || owned[k] || partner(p) {
                coarse_links(coarse, r, &lv, p)
            } else {
                Default::default()
            }
        })
        .collect();
    for (w, (links, interface)) in lv.work.iter_mut().zip(links) {
        w.links = links;
        w.bc.interface = interface;
    }
    super::interlevel::refresh(coarse, &mut lv);
    lv.owned_mut().for_each(|(p, w)| {
        fill_ghosts_from_coarse(1.0, &w.links, &w.halo, p);
        update_nodal_mass(p);
    });
    // Velocities need the nodal masses of the blocks, which straddle patches.
    let mut reads = Reads::new();
    for k in (0..lv.patches.len()).filter(|k| distributed && owned[*k]) {
        block_reads(&lv, k, r, &mut reads);
    }
    let fine_view = LevelView::fetch(&lv, &reads);
    let mut velocities = vec![Vec::new(); lv.patches.len()];
    for (k, p) in lv.patches.iter().enumerate().filter(|(k, _)| owned[*k]) {
        let keep = &kept[k];
        velocities[k] = refine_velocities(&coarse_view, r, &fine_view, k, |g| {
            let (i, j) = p.local(g);
            !keep[p.ext.node(i, j)]
        });
    }
    drop(fine_view);
    let work = lv.patches.iter_mut().zip(&mut lv.work);
    for (k, ((p, w), vel)) in work.zip(velocities).enumerate() {
        if !owned[k] {
            continue;
        }
        for (n, u, v) in vel {
            p.node.u_0[n] = u;
            p.node.v_0[n] = v;
        }
        refine_kinetic_energy(&coarse_view, r, ctx.materials, p, &refined[k]);
        w.bc.constraints = build_constraints(p, &lv.domain, ctx.boundaries, scale);
        interface_targets(1.0, &w.links, &w.halo, &mut w.bc.interface.target);
    }
    lv.fill_ghosts();
    lv
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The nested region is, cell by cell, the cells whose clipped
    /// neighbourhood of `nest` the union of the patches covers.
    #[test]
    fn the_nested_region_is_the_cells_whose_neighbourhood_is_covered() {
        use crate::bc::FaceFill;
        let domain = Domain {
            cells: IBox::new([0, 0], [13, 10]),
            periodic: [false, false],
        };
        let boxes = [
            IBox::new([0, 0], [4, 3]),
            IBox::new([5, 0], [9, 5]),
            IBox::new([0, 4], [2, 10]),
            IBox::new([6, 7], [13, 10]),
            IBox::new([11, 2], [12, 4]),
        ];
        let level = Level::new(0, domain, [FaceFill::Free; 4], &boxes, 2, false, false);
        for nest in 0..=3 {
            let region = nested_region(&level, nest);
            let inside = |g: [i64; 2]| region.iter().filter(|b| b.contains(g)).count();
            for g in domain.cells.iter() {
                let near = IBox::new(g, g)
                    .grow(nest)
                    .intersect(&domain.cells)
                    .expect("in");
                let want = level.box_array().find(g).is_some() && level.box_array().covers(&near);
                assert_eq!(inside(g), usize::from(want), "cell {g:?}, nest {nest}");
            }
        }
    }

    /// The coverage mask of a window reaching beyond the domain is the
    /// search's answer cell by cell, across periodic images and faces.
    #[test]
    fn finer_coverage_is_the_search_cell_by_cell() {
        use crate::bc::FaceFill;
        let r = 3;
        for periodic in [[false, false], [true, false], [false, true], [true, true]] {
            let domain = Domain {
                cells: IBox::new([0, 0], [9, 7]),
                periodic,
            };
            let fine_domain = Domain {
                cells: domain.cells.refine(r),
                periodic,
            };
            let fine_boxes = [
                IBox::new([0, 0], [5, 8]),
                IBox::new([6, 3], [14, 8]),
                IBox::new([24, 18], [29, 23]),
                IBox::new([27, 0], [29, 2]),
            ];
            let finer = Level::new(
                1,
                fine_domain,
                [FaceFill::Free; 4],
                &fine_boxes,
                2,
                false,
                false,
            );
            for window in [
                IBox::new([-4, -4], [5, 5]),
                IBox::new([6, 3], [13, 11]),
                IBox::new([2, 2], [4, 3]),
            ] {
                let cov = finer_coverage(&finer, r, &domain, &window);
                for c in window.iter() {
                    let want = finer.locate_cell([c[0] * r, c[1] * r]).is_some();
                    assert_eq!(cov.get(c), want, "cell {c:?}, periodic {periodic:?}");
                }
            }
        }
    }

    fn patch(n: i64) -> (Patch, Domain<2>) {
        let cells = IBox::new([0, 0], [n - 1, n - 1]);
        let domain = Domain {
            cells,
            periodic: [false, false],
        };
        (Patch::new(cells, 2, false), domain)
    }

    /// Which interior cells the compute boxes hold, each at most once.
    fn computed(p: &Patch) -> Vec<Vec<bool>> {
        let n = p.ext.nx as isize;
        let mut seen = vec![vec![0; n as usize]; n as usize];
        for b in p.compute.as_ref().expect("boxes") {
            for j in b.j0..=b.j1 {
                for i in b.i0..=b.i1 {
                    seen[j as usize][i as usize] += 1;
                }
            }
        }
        assert!(seen.iter().flatten().all(|&k| k <= 1), "boxes overlap");
        seen.iter()
            .map(|r| r.iter().map(|&k| k == 1).collect())
            .collect()
    }

    #[test]
    fn a_band_under_the_finer_level_is_left_out_two_cells_from_its_edge() {
        // Columns 0..=5 covered over the whole height: beyond the faces counts
        // as covered, so columns 0..=3 are deep.
        let (mut p, dom) = patch(10);
        skip_deep_cells(&mut p, &dom, |g| g[0] <= 5);
        assert_eq!(
            p.compute,
            Some(vec![LocalBox {
                i0: 4,
                i1: 9,
                j0: 0,
                j1: 9
            }])
        );
        assert_eq!(p.num_computed_cells(), 60);
        // Nodes of the deep cells: columns 0..=4 of nodes, all 11 rows.
        assert_eq!(p.frozen.len(), 5 * 11);
        assert!(p.frozen.iter().all(|&n| p.ext.node_ij(n).0 <= 4));
    }

    #[test]
    fn a_hole_leaves_out_only_cells_two_deep() {
        // Cells 2..=8 covered in both directions inside 12x12: 4..=6 are deep.
        let (mut p, dom) = patch(12);
        skip_deep_cells(&mut p, &dom, |g| {
            (2..=8).contains(&g[0]) && (2..=8).contains(&g[1])
        });
        let seen = computed(&p);
        for j in 0..12 {
            for i in 0..12 {
                let deep = (4..=6).contains(&i) && (4..=6).contains(&j);
                assert_eq!(seen[j][i], !deep, "cell ({i}, {j})");
            }
        }
        assert_eq!(p.num_computed_cells(), 144 - 9);
        // The deep cells' 4x4 nodes.
        assert_eq!(p.frozen.len(), 16);
    }

    #[test]
    fn nothing_is_left_out_without_deep_cells() {
        let (mut p, dom) = patch(8);
        // Covered two columns wide at most: no cell has a covered 5x5 neighbourhood.
        skip_deep_cells(&mut p, &dom, |g| {
            g[0] >= 2 && g[0] <= 5 && g[1] >= 2 && g[1] <= 5
        });
        assert_eq!(p.compute, None);
        assert!(p.frozen.is_empty());
        assert_eq!(p.num_computed_cells(), 64);
    }
}
