//! Audits and observations of a running simulation: total energy and mass,
//! field maxima, probes, and the per-cell and per-node tables written at the
//! end of a run.
//!
//! Each rank reads the patches it owns. Sums run over owned nodes and
//! interior cells in a fixed order (patch by patch, row by row) and combine
//! in patch order over the ranks, so they depend neither on the thread count
//! nor on the rank count; the tables are streamed to rank 0 band by band and
//! the fragment count is joined across ranks.

pub mod hex;
pub mod view;

use crate::amr::level::Level;
use crate::comm::{Wire, all_gather, decode_all, exchange_per_rank, ordered_sum};
use crate::kernels::quad::lagrange::volume::cell_centroid;
use crate::mesh::patch::Patch;

/// Energies of the whole problem (physical units: in axisymmetric geometry the
/// full 2π; in planar geometry per unit depth).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Energies {
    /// Kinetic energy Σ ½ m̃ |u|².
    pub kinetic: f64,
    /// Internal energy Σ m e.
    pub internal: f64,
}

impl Energies {
    /// Kinetic plus internal.
    pub fn total(&self) -> f64 {
        self.kinetic + self.internal
    }
}

/// Largest values over the leaf cells.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Maxima {
    /// Equivalent plastic strain.
    pub eps_p: f64,
    /// Damage.
    pub damage: f64,
    /// Pressure.
    pub pressure: f64,
    /// Density.
    pub density: f64,
    /// Failed leaf cells (D ≥ 1, eq. 11), counted in the same pass.
    pub failed_cells: u64,
}

/// Whether cell `g` of level `l` is a leaf (no finer level covers it).
#[inline]
pub fn is_leaf(levels: &[Level], l: usize, g: [i64; 2], r: i64) -> bool {
    l + 1 >= levels.len() || levels[l + 1].locate_cell([g[0] * r, g[1] * r]).is_none()
}

/// Call `f(level, patch, i, j)` for every leaf cell of the patches this
/// rank owns, level by level, patch by patch, row by row (a fixed order).
pub fn for_each_leaf(levels: &[Level], r: i64, mut f: impl FnMut(usize, &Patch, isize, isize)) {
    for (l, lv) in levels.iter().enumerate() {
        for (_, p) in lv.owned() {
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    if is_leaf(levels, l, p.global(i, j), r) {
                        f(l, p, i, j);
                    }
                }
            }
        }
    }
}

/// Call `f(patch, j, i0, i1)` for every run `i0..i1` (half-open) of leaf cells
/// in row `j` of every patch this rank owns, in the order of
/// [`for_each_leaf`]: the maxima read whole row slices (the finest level's
/// rows are single runs).
pub fn for_each_leaf_run(levels: &[Level], r: i64, mut f: impl FnMut(&Patch, isize, usize, usize)) {
    for (l, lv) in levels.iter().enumerate() {
        for (_, p) in lv.owned() {
            leaf_runs_of(levels, l, p, r, &mut f);
        }
    }
}

/// The leaf runs of patch `p` of level `l`, row by row ([`for_each_leaf_run`]).
fn leaf_runs_of(
    levels: &[Level],
    l: usize,
    p: &Patch,
    r: i64,
    mut f: impl FnMut(&Patch, isize, usize, usize),
) {
    let finest = l + 1 >= levels.len();
    let nx = p.ext.nx;
    for j in 0..p.ext.ny as isize {
        if finest {
            f(p, j, 0, nx);
            continue;
        }
        let leaf = |i: usize| is_leaf(levels, l, p.global(i as isize, j), r);
        let mut i = 0;
        while i < nx {
            if !leaf(i) {
                i += 1;
                continue;
            }
            let i0 = i;
            while i < nx && leaf(i) {
                i += 1;
            }
            f(p, j, i0, i);
        }
    }
}

/// One value per patch this rank owns (level by level, patch by patch),
/// each from `init()` updated by `f(value, patch, j, i0, i1)` over the
/// patch's leaf runs, computed in parallel, with its position in that order
/// over all patches of all ranks: the per-cycle sums add these in order
/// ([`crate::comm::ordered_sum`]), so they depend neither on the number of
/// threads nor on the number of ranks.
fn per_patch<T: Send>(
    levels: &[Level],
    r: i64,
    init: impl Fn() -> T + Sync,
    f: impl Fn(&mut T, &Patch, isize, usize, usize) + Sync,
) -> Vec<(u64, T)> {
    use rayon::prelude::*;
    let mut first = 0u64;
    let mut all: Vec<(u64, usize, &Patch)> = Vec::new();
    for (l, lv) in levels.iter().enumerate() {
        for (k, p) in lv.patches.iter().enumerate() {
            if lv.owns(k) {
                all.push((first + k as u64, l, p));
            }
        }
        first += lv.patches.len() as u64;
    }
    all.par_iter()
        .map(|&(key, l, p)| {
            let mut v = init();
            leaf_runs_of(levels, l, p, r, |p, j, i0, i1| f(&mut v, p, j, i0, i1));
            (key, v)
        })
        .collect()
}

/// Energies of the composite solution (leaf cells) at time level n, times
/// `measure`. Kinetic energy is counted by cell corners, ½ (m/4) |u|² at each
/// corner of each leaf cell (SW, SE, NE, NW): on one level this is
/// Σ ½ m̃ |u|² over the nodes.
pub fn energies(levels: &[Level], r: i64, measure: f64) -> Energies {
    let parts = per_patch(levels, r, Energies::default, |e, p, j, i0, i1| {
        let c0 = p.ext.cell(0, j);
        let mass = &p.cell.mass[c0 + i0..c0 + i1];
        let energy = &p.cell.energy_0[c0 + i0..c0 + i1];
        let corners = p.row_corners(i0 as isize, j, i1 - i0);
        for k in 0..i1 - i0 {
            let m = mass[k];
            e.internal += m * energy[k];
            for (u, v) in corners.of(k) {
                e.kinetic += 0.125 * m * (u * u + v * v);
            }
        }
    });
    let parts: Vec<(u64, [f64; 2])> = parts
        .into_iter()
        .map(|(k, e)| (k, [e.kinetic, e.internal]))
        .collect();
    let [kinetic, internal] = ordered_sum(levels[0].comm(), &parts);
    Energies {
        kinetic: kinetic * measure,
        internal: internal * measure,
    }
}

/// Total mass of the leaf cells, times `measure`.
pub fn mass(levels: &[Level], r: i64, measure: f64) -> f64 {
    let parts = per_patch(
        levels,
        r,
        || 0.0,
        |m, p, j, i0, i1| {
            let c0 = p.ext.cell(0, j);
            for &mc in &p.cell.mass[c0 + i0..c0 + i1] {
                *m += mc;
            }
        },
    );
    let parts: Vec<(u64, [f64; 1])> = parts.into_iter().map(|(k, m)| (k, [m])).collect();
    ordered_sum(levels[0].comm(), &parts)[0] * measure
}

/// Field maxima over the leaf cells (over the patches of every rank).
pub fn maxima(levels: &[Level], r: i64) -> Maxima {
    let mut m = Maxima {
        eps_p: 0.0,
        damage: 0.0,
        pressure: f64::NEG_INFINITY,
        density: 0.0,
        failed_cells: 0,
    };
    for_each_leaf_run(levels, r, |p, j, i0, i1| {
        let c0 = p.ext.cell(0, j);
        let cells = c0 + i0..c0 + i1;
        for &v in &p.cell.pressure_0[cells.clone()] {
            m.pressure = m.pressure.max(v);
        }
        for &v in &p.cell.density_0[cells.clone()] {
            m.density = m.density.max(v);
        }
        if let Some(s) = &p.cell.strength {
            for &v in &s.eps_p_0[cells.clone()] {
                m.eps_p = m.eps_p.max(v);
            }
            // Damage only where a material can fail (else every cell's is 0).
            let damage = if s.has_damage() {
                &s.damage_0[cells]
            } else {
                &[]
            };
            for &d in damage {
                m.damage = m.damage.max(d);
                m.failed_cells += u64::from(crate::material::failure::failed(d));
            }
        }
    });
    let comm = levels[0].comm();
    if comm.size() == 1 {
        return m;
    }
    // Maxima and a count: any order gives the same bits.
    let all = all_gather(
        comm,
        &[([m.eps_p, m.damage, m.pressure, m.density], m.failed_cells)],
    );
    all.into_iter().fold(
        Maxima {
            failed_cells: 0,
            ..m
        },
        |a, ([e, d, p, rho], n)| Maxima {
            eps_p: a.eps_p.max(e),
            damage: a.damage.max(d),
            pressure: a.pressure.max(p),
            density: a.density.max(rho),
            failed_cells: a.failed_cells + n,
        },
    )
}

/// Damage of leaf cell `c` of `p` (0 without strength fields).
#[inline]
fn damage_of(p: &Patch, c: usize) -> f64 {
    p.cell.strength.as_ref().map_or(0.0, |s| s.damage(c))
}

/// Connected bodies of `solid` cells on an `nx` × `ny` grid (row by row),
/// face neighbours joined, wrapping around along the periodic directions.
pub fn count_bodies(nx: usize, ny: usize, periodic: [bool; 2], solid: &[bool]) -> u64 {
    fn find(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    let mut parent: Vec<usize> = (0..nx * ny).collect();
    let mut join = |a: usize, b: usize| {
        if solid[a] && solid[b] {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
    };
    for j in 0..ny {
        for i in 0..nx {
            let c = i + j * nx;
            if i + 1 < nx {
                join(c, c + 1);
            } else if periodic[0] && nx > 1 {
                join(c, j * nx);
            }
            if j + 1 < ny {
                join(c, c + nx);
            } else if periodic[1] && ny > 1 {
                join(c, i);
            }
        }
    }
    (0..nx * ny)
        .filter(|&c| solid[c] && find(&mut parent, c) == c)
        .count() as u64
}

/// Fragments: connected bodies of unfailed leaf cells (face neighbours,
/// across patches, levels and periodic boundaries), counted by union-find
/// over the leaf cells themselves (nothing dense over a level's index
/// space). Two leaf cells touch when their regions share a face: cells of
/// one level across a face, and a leaf cell and the coarser leaf cell that
/// holds the level's cell across its face (proper nesting puts it one level
/// down; a cell across a face that a finer level covers connects from the
/// finer cells' side). The same bodies as painting the composite mesh onto
/// the finest level's index space.
///
/// Over ranks: each rank joins the leaf cells of the patches it owns; for
/// each face to a cell another rank owns it asks that rank (one message per
/// rank each way) whether the cell is solid and which of its bodies holds
/// it (named by the body's root cell), and every rank joins the bodies so
/// paired, all-gathered, in the same order: each join that unites two
/// bodies takes one from the sum of the ranks' counts.
pub fn fragments(levels: &[Level], r: i64) -> u64 {
    // Each of this rank's leaf cells' number, per level and owned patch, by
    // storage index, and who it is over all ranks.
    let mut index: Vec<Vec<Vec<u32>>> = Vec::with_capacity(levels.len());
    let mut solid: Vec<bool> = Vec::new();
    let mut who: Vec<CellId> = Vec::new();
    for (l, lv) in levels.iter().enumerate() {
        let mut per_patch = Vec::with_capacity(lv.patches.len());
        for (k, p) in lv.patches.iter().enumerate() {
            if !lv.owns(k) {
                per_patch.push(Vec::new());
                continue;
            }
            let mut at = vec![u32::MAX; p.ext.cell_len()];
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    if is_leaf(levels, l, p.global(i, j), r) {
                        let c = p.ext.cell(i, j);
                        at[c] = solid.len() as u32;
                        solid.push(!crate::material::failure::failed(damage_of(p, c)));
                        who.push((l, k, c));
                    }
                }
            }
            per_patch.push(at);
        }
        index.push(per_patch);
    }
    let mut parent: Vec<u32> = (0..solid.len() as u32).collect();
    fn find(parent: &mut [u32], mut a: u32) -> u32 {
        while parent[a as usize] != a {
            parent[a as usize] = parent[parent[a as usize] as usize];
            a = parent[a as usize];
        }
        a
    }
    // The leaf cell holding level `l`'s cell `g` (in the domain), if it is a
    // leaf there or on a coarser level: this rank's number for it, or who
    // it is on the rank that owns it.
    let leaf_at = |mut l: usize, mut g: [i64; 2]| -> Option<Result<u32, CellId>> {
        loop {
            let lv = &levels[l];
            if !lv.domain.holds_cell(g) {
                return None;
            }
            if let Some((k, i, j)) = lv.locate_cell(g) {
                let c = lv.patches[k].ext.cell(i, j);
                if !lv.owns(k) {
                    let leaf = is_leaf(levels, l, lv.patches[k].global(i, j), r);
                    return leaf.then_some(Err((l, k, c)));
                }
                let n = index[l][k][c];
                return (n != u32::MAX).then_some(Ok(n));
            }
            if l == 0 {
                return None;
            }
            l -= 1;
            g = [g[0].div_euclid(r), g[1].div_euclid(r)];
        }
    };
    // Faces between this rank's solid cells and the others' leaf cells.
    let mut across: Vec<(u32, CellId)> = Vec::new();
    for (l, lv) in levels.iter().enumerate() {
        for (k, p) in lv.patches.iter().enumerate() {
            if !lv.owns(k) {
                continue;
            }
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    let a = index[l][k][p.ext.cell(i, j)];
                    if a == u32::MAX || !solid[a as usize] {
                        continue;
                    }
                    let g = p.global(i, j);
                    for step in [[1, 0], [-1, 0], [0, 1], [0, -1]] {
                        let b = match leaf_at(l, [g[0] + step[0], g[1] + step[1]]) {
                            None => continue,
                            Some(Err(other)) => {
                                across.push((a, other));
                                continue;
                            }
                            Some(Ok(b)) => b,
                        };
                        if b == a || !solid[b as usize] {
                            continue;
                        }
                        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                        if ra != rb {
                            parent[ra.max(rb) as usize] = ra.min(rb);
                        }
                    }
                }
            }
        }
    }
    let bodies = (0..solid.len() as u32)
        .filter(|&c| solid[c as usize] && find(&mut parent, c) == c)
        .count() as u64;
    let comm = levels[0].comm();
    if comm.size() == 1 {
        return bodies;
    }
    // Ask the owners of the cells across whether they are solid and which
    // body of theirs (named by its root cell) holds them.
    let owner = |(l, k, _): CellId| levels[l].distribution().owner(k);
    let mut asks: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
    for &(_, b) in &across {
        b.encode(&mut asks[owner(b)]);
    }
    let mut answers: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
    for (from, bytes) in exchange_per_rank(comm, asks) {
        let mut rest = bytes.as_slice();
        while !rest.is_empty() {
            let (l, k, c) = CellId::decode(&mut rest);
            let n = index[l][k][c];
            let body = solid[n as usize].then(|| who[find(&mut parent, n) as usize]);
            (body.is_some(), body.unwrap_or_default()).encode(&mut answers[from]);
        }
    }
    // Answers come back per owner in the order asked.
    let mut replies: Vec<std::vec::IntoIter<(bool, CellId)>> =
        (0..comm.size()).map(|_| Vec::new().into_iter()).collect();
    for (from, bytes) in exchange_per_rank(comm, answers) {
        replies[from] = decode_all::<(bool, CellId)>(&bytes).into_iter();
    }
    let mut joins: Vec<(CellId, CellId)> = Vec::new();
    for &(a, b) in &across {
        if let Some((true, body)) = replies[owner(b)].next() {
            joins.push((who[find(&mut parent, a) as usize], body));
        }
    }
    // Every rank joins the same bodies across ranks: each join that unites
    // two takes one away.
    let total: u64 = all_gather(comm, &[bodies]).iter().sum();
    let mut roots: std::collections::BTreeMap<CellId, CellId> = Default::default();
    fn root(roots: &std::collections::BTreeMap<CellId, CellId>, mut a: CellId) -> CellId {
        while let Some(&p) = roots.get(&a) {
            if p == a {
                break;
            }
            a = p;
        }
        a
    }
    let mut united = 0u64;
    for (a, b) in all_gather(comm, &joins) {
        let (ra, rb) = (root(&roots, a), root(&roots, b));
        if ra != rb {
            roots.insert(ra.max(rb), ra.min(rb));
            united += 1;
        }
    }
    total - united
}

/// A leaf cell over all ranks: (level, patch, storage index).
type CellId = (usize, usize, usize);

/// [`fragments`] as the composite mesh painted onto the finest level's
/// index space (each leaf cell covering ratio^(levels above it) fine cells)
/// and counted there: the definition the union-find over leaf cells is
/// tested against.
#[cfg(test)]
pub fn fragments_painted(levels: &[Level], r: i64) -> u64 {
    let top = levels.len() - 1;
    let b = levels[top].domain.cells;
    let (nx, ny) = (b.len(0) as usize, b.len(1) as usize);
    let mut solid = vec![false; nx * ny];
    for_each_leaf(levels, r, |l, p, i, j| {
        let f = r.pow((top - l) as u32);
        let g = p.global(i, j);
        let s = !crate::material::failure::failed(damage_of(p, p.ext.cell(i, j)));
        for bj in 0..f {
            for ai in 0..f {
                let (x, y) = (g[0] * f + ai - b.lo[0], g[1] * f + bj - b.lo[1]);
                solid[x as usize + y as usize * nx] = s;
            }
        }
    });
    count_bodies(nx, ny, levels[top].domain.periodic, &solid)
}

/// One row of `cells.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellRecord {
    /// Level.
    pub level: usize,
    /// Corner node positions, counter-clockwise from (i, j): (i, j), (i+1, j),
    /// (i+1, j+1), (i, j+1).
    pub corners: [[f64; 2]; 4],
    /// Cell index i on its level.
    pub i: i64,
    /// Cell index j on its level.
    pub j: i64,
    /// Centroid x.
    pub x: f64,
    /// Centroid y.
    pub y: f64,
    /// Volume (physical).
    pub volume: f64,
    /// Mass (physical).
    pub mass: f64,
    /// Density.
    pub rho: f64,
    /// Pressure.
    pub p: f64,
    /// Specific internal energy.
    pub e: f64,
    /// Equivalent plastic strain.
    pub eps_p: f64,
    /// Damage.
    pub damage: f64,
    /// Failed.
    pub failed: bool,
}

/// One row of `nodes.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeRecord {
    /// Node index i.
    pub i: i64,
    /// Node index j.
    pub j: i64,
    /// Position x.
    pub x: f64,
    /// Position y.
    pub y: f64,
    /// Velocity u.
    pub u: f64,
    /// Velocity v.
    pub v: f64,
}

/// The leaf cells this rank owns, sorted by level, then row, then column
/// (nothing is exchanged).
pub fn local_cell_records(levels: &[Level], r: i64, measure: f64) -> Vec<CellRecord> {
    let mut out = Vec::new();
    for l in 0..levels.len() {
        local_cell_band(levels, r, measure, (l, i64::MIN, i64::MAX), &mut out);
    }
    out
}

/// The local rows of patch `p` among the level rows `j0..=j1`, of the
/// patch's rows `0..=last`.
fn patch_rows(p: &Patch, (j0, j1): (i64, i64), last: i64) -> std::ops::RangeInclusive<isize> {
    let lo = p.cells.lo[1];
    let (a, b) = (
        j0.saturating_sub(lo).max(0),
        j1.saturating_sub(lo).min(last),
    );
    a as isize..=b as isize
}

/// The `cells.csv` record of local cell (i, j) of patch `p` on level `l`.
fn cell_record(l: usize, p: &Patch, i: isize, j: isize, measure: f64) -> CellRecord {
    let c = p.ext.cell(i, j);
    let g = p.global(i, j);
    let [x, y] = cell_centroid(p, i, j);
    let corner = |a: isize, b: isize| {
        let n = p.ext.node(i + a, j + b);
        [p.node.x_0[n], p.node.y_0[n]]
    };
    CellRecord {
        level: l,
        corners: [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)],
        i: g[0],
        j: g[1],
        x,
        y,
        volume: p.cell.volume_0[c] * measure,
        mass: p.cell.mass[c] * measure,
        rho: p.cell.density_0[c],
        p: p.cell.pressure_0[c],
        e: p.cell.energy_0[c],
        eps_p: p.cell.strength.as_ref().map_or(0.0, |s| s.eps_p_0[c]),
        damage: damage_of(p, c),
        failed: crate::material::failure::failed(damage_of(p, c)),
    }
}

/// The `nodes.csv` record of local node (i, j) of patch `p`.
fn node_record(p: &Patch, i: isize, j: isize) -> NodeRecord {
    let n = p.ext.node(i, j);
    let g = p.global(i, j);
    NodeRecord {
        i: g[0],
        j: g[1],
        x: p.node.x_0[n],
        y: p.node.y_0[n],
        u: p.node.u_0[n],
        v: p.node.v_0[n],
    }
}

/// Append to `out` the leaf cells this rank owns on level `l` in rows
/// `j0..=j1` of its index space, sorted by row, then column.
fn local_cell_band(
    levels: &[Level],
    r: i64,
    measure: f64,
    (l, j0, j1): (usize, i64, i64),
    out: &mut Vec<CellRecord>,
) {
    let from = out.len();
    for (_, p) in levels[l].owned() {
        for j in patch_rows(p, (j0, j1), p.ext.ny as i64 - 1) {
            for i in 0..p.ext.nx as isize {
                if is_leaf(levels, l, p.global(i, j), r) {
                    out.push(cell_record(l, p, i, j, measure));
                }
            }
        }
    }
    out[from..].sort_by_key(|r| (r.j, r.i));
}

/// The leaf cells of the hierarchy, sorted by level, then row, then column,
/// on rank 0 (each read by its owner; the other ranks get none).
pub fn cell_records(levels: &[Level], r: i64, measure: f64) -> Vec<CellRecord> {
    let mut out = Vec::new();
    stream_cell_records(levels, r, measure, usize::MAX, &mut |piece| {
        out.extend_from_slice(piece);
    });
    out
}

/// Append to `out` the level-0 nodes this rank owns in rows `j0..=j1`,
/// sorted by row then column.
fn local_node_band(level: &Level, rows: (i64, i64), out: &mut Vec<NodeRecord>) {
    let from = out.len();
    for (_, p) in level.owned() {
        for j in patch_rows(p, rows, p.ext.ny as i64) {
            for i in 0..=p.ext.nx as isize {
                if p.owns(i, j) {
                    out.push(node_record(p, i, j));
                }
            }
        }
    }
    out[from..].sort_by_key(|r| (r.j, r.i));
}

/// The level-0 nodes sorted by row then column, on rank 0 (each read by its
/// owner; the other ranks get none).
pub fn node_records(level: &Level) -> Vec<NodeRecord> {
    let mut out = Vec::new();
    stream_node_records(level, usize::MAX, &mut |piece| out.extend_from_slice(piece));
    out
}

/// Records that rank 0 holds at most at once (and a little more: a band
/// is never cut inside a row) when the tables are streamed.
pub const STREAM_BATCH: usize = 1 << 14;

/// Runs of consecutive rows `(level, first row, last row)` of about `batch`
/// records each, from the boxes every rank holds (`rows(l)` lists each box's
/// rows and the records a row of it can hold): the same bands on every rank,
/// agreed without a message.
fn bands(
    levels: usize,
    rows: impl Fn(usize) -> Vec<(i64, i64, usize)>,
    batch: usize,
) -> Vec<(usize, i64, i64)> {
    let mut out = Vec::new();
    for l in 0..levels {
        let mut per_row = std::collections::BTreeMap::<i64, usize>::new();
        for (j0, j1, n) in rows(l) {
            for j in j0..=j1 {
                *per_row.entry(j).or_default() += n;
            }
        }
        let mut band: Option<(i64, i64, usize)> = None;
        for (&j, &n) in &per_row {
            band = match band {
                Some((a, _, m)) if m + n <= batch => Some((a, j, m + n)),
                Some((a, b, _)) => {
                    out.push((l, a, b));
                    Some((j, j, n))
                }
                None => Some((j, j, n)),
            };
        }
        if let Some((a, b, _)) = band {
            out.push((l, a, b));
        }
    }
    out
}

/// Hand rank 0's `sink` the records of every rank, band by band, in the
/// order of `key`: `local(band, out)` appends a band's records this rank
/// holds to `out`, sorted by `key`. Each rank builds one band at a time and
/// rank 0 holds one band of every rank's records at a time; the other
/// ranks' sinks are never called.
fn stream<T: Wire + Clone, K: Ord>(
    comm: &dyn crate::comm::Comm,
    bands: &[(usize, i64, i64)],
    mut local: impl FnMut((usize, i64, i64), &mut Vec<T>),
    key: impl Fn(&T) -> K,
    sink: &mut dyn FnMut(&[T]),
) {
    let mut mine = Vec::new();
    for &band in bands {
        mine.clear();
        local(band, &mut mine);
        if comm.size() == 1 {
            if !mine.is_empty() {
                sink(&mine);
            }
            continue;
        }
        let mut piece = crate::comm::gather(comm, 0, &mine);
        if comm.rank() == 0 && !piece.is_empty() {
            piece.sort_by_key(&key);
            sink(&piece);
        }
    }
}

/// The leaf cells of [`cell_records`], streamed: rank 0's `sink` gets them
/// in pieces of about `batch` records, in the same order, each rank sending
/// its own; no rank holds more than its own records and one piece.
pub fn stream_cell_records(
    levels: &[Level],
    r: i64,
    measure: f64,
    batch: usize,
    sink: &mut dyn FnMut(&[CellRecord]),
) {
    let rows = |l: usize| {
        let bs = levels[l].boxes();
        bs.iter()
            .map(|b| (b.lo[1], b.hi[1], b.len(0) as usize))
            .collect()
    };
    let bands = bands(levels.len(), rows, batch);
    stream(
        levels[0].comm(),
        &bands,
        |band, out| local_cell_band(levels, r, measure, band, out),
        |c| (c.level, c.j, c.i),
        sink,
    );
}

/// The level-0 nodes of [`node_records`], streamed as
/// [`stream_cell_records`] streams the cells.
pub fn stream_node_records(level: &Level, batch: usize, sink: &mut dyn FnMut(&[NodeRecord])) {
    let rows = |_: usize| {
        level
            .boxes()
            .iter()
            .map(|b| (b.lo[1], b.hi[1] + 1, b.len(0) as usize + 1))
            .collect()
    };
    let bands = bands(1, rows, batch);
    stream(
        level.comm(),
        &bands,
        |(_, j0, j1), out| local_node_band(level, (j0, j1), out),
        |n| (n.j, n.i),
        sink,
    );
}

impl Wire for CellRecord {
    fn encode(&self, out: &mut Vec<u8>) {
        (self.level, self.corners, self.i, self.j).encode(out);
        [
            self.x,
            self.y,
            self.volume,
            self.mass,
            self.rho,
            self.p,
            self.e,
            self.eps_p,
            self.damage,
        ]
        .encode(out);
        self.failed.encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (level, corners, i, j) = Wire::decode(input);
        let [x, y, volume, mass, rho, p, e, eps_p, damage] = <[f64; 9]>::decode(input);
        Self {
            level,
            corners,
            i,
            j,
            x,
            y,
            volume,
            mass,
            rho,
            p,
            e,
            eps_p,
            damage,
            failed: bool::decode(input),
        }
    }
}

impl Wire for NodeRecord {
    fn encode(&self, out: &mut Vec<u8>) {
        (self.i, self.j, [self.x, self.y, self.u, self.v]).encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (i, j, [x, y, u, v]) = Wire::decode(input);
        Self { i, j, x, y, u, v }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The union-find over leaf cells counts the bodies of the painted
    /// composite mesh: on the 3-level impact (levels of 1, several and many
    /// patches) and the expanding ring (periodic), with failed cells strewn
    /// at random densities, from one body to many; and over 2, 3 and 5
    /// ranks it counts the same.
    #[test]
    fn fragments_of_leaf_cells_are_the_bodies_of_the_painted_mesh() {
        use crate::comm::threads::ThreadComm;
        use std::sync::Arc;
        let scenes = [
            (include_str!("../../../inputs/paper/impact_2d.toml"), 30),
            (include_str!("../../../inputs/paper/expanding_ring.toml"), 0),
        ];
        let mut counts = std::collections::BTreeSet::new();
        for (text, steps) in scenes {
            let mut sim = crate::Simulation::from_text(text, &[]).expect("scene");
            for _ in 0..steps {
                sim.step().expect("step");
            }
            let r = sim.hierarchy.ratio;
            let mut seed = 0x9e3779b97f4a7c15u64;
            for density in [0.0, 0.05, 0.2, 0.35, 0.5, 0.65] {
                for lv in &mut sim.hierarchy.levels {
                    for p in &mut lv.patches {
                        let s = p.cell.strength.as_mut().expect("strength");
                        for d in &mut s.damage_0 {
                            seed ^= seed << 13;
                            seed ^= seed >> 7;
                            seed ^= seed << 17;
                            let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
                            *d = if u < density { 1.0 } else { 0.0 };
                        }
                    }
                }
                let levels = &sim.hierarchy.levels;
                let (got, want) = (fragments(levels, r), fragments_painted(levels, r));
                assert_eq!(got, want, "{} levels, density {density}", levels.len());
                counts.insert(got);
                // Over ranks, each holding the fields of its own patches
                // only (a read of another's is out of bounds).
                for ranks in [2, 3, 5] {
                    let per_rank = ThreadComm::run(ranks, |c| {
                        let mut levels = levels.clone();
                        for lv in &mut levels {
                            lv.distribute(Arc::new(c.clone()));
                        }
                        fragments(&levels, r)
                    });
                    assert!(
                        per_rank.iter().all(|&n| n == got),
                        "{ranks} ranks: {per_rank:?}, one process {got}"
                    );
                }
            }
        }
        assert!(
            counts.len() >= 5 && counts.iter().any(|&c| c > 20),
            "{counts:?}"
        );
    }

    /// Every leaf cell, once, in order, when patches start above row 0 of
    /// their level (the whole-level band reaches every patch's rows).
    #[test]
    fn local_records_hold_every_leaf_cell_of_patches_at_any_row() {
        let text = include_str!("../../../inputs/paper/impact_2d.toml");
        let set = ["mesh.max_patch=4".to_string()];
        let mut sim = crate::Simulation::from_text(text, &set).expect("scene");
        for _ in 0..12 {
            sim.step().expect("step");
        }
        let (r, measure) = (sim.hierarchy.ratio, sim.measure);
        let levels = &sim.hierarchy.levels;
        assert!(levels[0].patches.iter().any(|p| p.cells.lo[1] > 0));
        let mut keys = Vec::new();
        for_each_leaf(levels, r, |l, p, i, j| {
            let g = p.global(i, j);
            keys.push((l, g[1], g[0]));
        });
        keys.sort();
        let got: Vec<_> = local_cell_records(levels, r, measure)
            .iter()
            .map(|c| (c.level, c.j, c.i))
            .collect();
        assert_eq!(got, keys);
    }

    /// The streamed tables are one process's tables, in the same order, for
    /// bands of one row up to the whole level and over 1, 2 and 3 ranks
    /// (the 3-level impact after its first regrids: levels of one, several
    /// and many patches); rank 0 never holds more than a band, and the
    /// other ranks' sinks stay silent.
    #[test]
    fn streamed_tables_are_one_process_tables_band_by_band() {
        use crate::comm::threads::ThreadComm;
        use std::sync::Arc;
        let text = include_str!("../../../inputs/paper/impact_2d.toml");
        let mut sim = crate::Simulation::from_text(text, &[]).expect("scene");
        for _ in 0..12 {
            sim.step().expect("step");
        }
        assert_eq!(sim.hierarchy.levels.len(), 3);
        let (r, measure) = (sim.hierarchy.ratio, sim.measure);
        let levels = &sim.hierarchy.levels;
        // The reference: every leaf cell (whole-level bands, which
        // `local_records_hold_every_leaf_cell_of_patches_at_any_row` checks
        // against `for_each_leaf`) and every owned level-0 node, one
        // process holding them all, sorted.
        let cells = local_cell_records(levels, r, measure);
        let mut nodes = Vec::new();
        for (_, p) in levels[0].owned() {
            for j in 0..=p.ext.ny as isize {
                for i in (0..=p.ext.nx as isize).filter(|&i| p.owns(i, j)) {
                    nodes.push(node_record(p, i, j));
                }
            }
        }
        nodes.sort_by_key(|n| (n.j, n.i));
        // The most records one row of a level can hold (nodes: one more
        // per box), the piece a band of one row may reach.
        let row_most = levels
            .iter()
            .flat_map(|l| {
                let bs = l.boxes();
                bs.iter().flat_map(move |b| {
                    (b.lo[1]..=b.hi[1] + 1).map(move |j| {
                        bs.iter()
                            .filter(|c| c.lo[1] <= j && j <= c.hi[1] + 1)
                            .map(|c| c.len(0) as usize + 1)
                            .sum::<usize>()
                    })
                })
            })
            .max()
            .expect("boxes");
        for batch in [1, 97, 5000, usize::MAX] {
            for ranks in [1, 2, 3] {
                let per_rank = ThreadComm::run(ranks, |c| {
                    let mut levels = levels.clone();
                    for lv in &mut levels {
                        lv.distribute(Arc::new(c.clone()));
                    }
                    let (mut got_c, mut got_n, mut most) = (Vec::new(), Vec::new(), 0);
                    stream_cell_records(&levels, r, measure, batch, &mut |piece| {
                        most = most.max(piece.len());
                        got_c.extend_from_slice(piece);
                    });
                    stream_node_records(&levels[0], batch, &mut |piece| {
                        most = most.max(piece.len());
                        got_n.extend_from_slice(piece);
                    });
                    (got_c, got_n, most)
                });
                for (k, (got_c, got_n, most)) in per_rank.iter().enumerate() {
                    if k > 0 {
                        assert!(got_c.is_empty() && got_n.is_empty(), "rank {k} got records");
                        continue;
                    }
                    assert!(*got_c == cells, "cells: batch {batch}, {ranks} ranks");
                    assert!(*got_n == nodes, "nodes: batch {batch}, {ranks} ranks");
                    // A band is whole rows: at most the batch, or one row.
                    assert!(
                        *most <= batch.max(row_most),
                        "batch {batch}: a piece of {most} (a row holds {row_most})"
                    );
                }
            }
        }
    }

    fn grid(rows: &[&str]) -> (usize, usize, Vec<bool>) {
        // Rows top to bottom as drawn; '#' solid, '.' failed.
        let ny = rows.len();
        let nx = rows[0].len();
        let mut v = vec![false; nx * ny];
        for (r, row) in rows.iter().enumerate() {
            let j = ny - 1 - r;
            for (i, ch) in row.chars().enumerate() {
                v[i + j * nx] = ch == '#';
            }
        }
        (nx, ny, v)
    }

    #[test]
    fn bodies_are_counted_by_face_neighbours() {
        let (nx, ny, v) = grid(&["##..#", "#..##", "..#..", "#...#"]);
        // {(0,3),(1,3),(0,2)}, {(4,3),(3,2),(4,2)}, {(2,1)}, {(0,0)}, {(4,0)}:
        // diagonal contact does not join.
        assert_eq!(count_bodies(nx, ny, [false, false], &v), 5);
        let (nx, ny, v) = grid(&["....", "...."]);
        assert_eq!(count_bodies(nx, ny, [false, false], &v), 0);
        let (nx, ny, v) = grid(&["####", "####"]);
        assert_eq!(count_bodies(nx, ny, [false, false], &v), 1);
    }

    #[test]
    fn periodic_directions_wrap() {
        // A ring cut in two places along a periodic i: two bodies, not three.
        let (nx, ny, v) = grid(&["##.##.##"]);
        assert_eq!(count_bodies(nx, ny, [false, false], &v), 3);
        assert_eq!(count_bodies(nx, ny, [true, false], &v), 2);
        let (nx, ny, v) = grid(&["#", ".", "#"]);
        assert_eq!(count_bodies(nx, ny, [false, true], &v), 1);
        // One cut of a periodic ring leaves one body.
        let (nx, ny, v) = grid(&["###.####"]);
        assert_eq!(count_bodies(nx, ny, [true, false], &v), 1);
    }
}
