//! A field view: what the workbench draws of the composite solution — the
//! leaf cells as quadrilaterals in physical space with their fields, the
//! value of every AMR indicator (eq. 22) and whether a regrid would tag them,
//! and the outline of every patch. Built on demand between two steps (the
//! TUI and the web page ask for one at most every 50 ms); reading it changes
//! nothing the run computes.
//!
//! Large hierarchies are decimated: when the leaf cells outnumber the budget,
//! each patch is drawn in blocks of `b × b` cells (aligned on the level's
//! index grid, `b` the same for every level), each block one quadrilateral
//! through its corner nodes that carries the mean density, pressure and
//! energy of its leaf cells and the largest εp, damage and indicator value
//! among them (so a band of localisation or of failed cells never vanishes
//! from the picture), tagged when any of its cells is.

use crate::amr::level::Level;
use crate::amr::tag::Indicator;
use crate::comm::{Comm, Wire};
use crate::mesh::patch::Patch;

/// The fields a view cell carries, in [`ViewCell::fields`] order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewField {
    /// Density ρ.
    Density,
    /// Pressure p.
    Pressure,
    /// Specific internal energy e.
    Energy,
    /// Equivalent plastic strain εp.
    EpsP,
    /// Damage D (eq. 11; failed at 1).
    Damage,
}

impl ViewField {
    /// Every field with its name (the web API's `field`, the scene's names).
    pub const ALL: [(&'static str, ViewField); 5] = [
        ("density", ViewField::Density),
        ("pressure", ViewField::Pressure),
        ("internal_energy", ViewField::Energy),
        ("eps_p", ViewField::EpsP),
        ("damage", ViewField::Damage),
    ];

    /// Position in [`ViewCell::fields`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The field's name.
    pub fn name(self) -> &'static str {
        Self::ALL[self.index()].0
    }

    /// The field of a name.
    pub fn from_name(name: &str) -> Option<ViewField> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
    }
}

/// What a field view is coloured by (the TUI's `v`, the web API's `field`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colouring {
    /// The level of each cell.
    Levels,
    /// A field of the cells.
    Field(ViewField),
    /// Indicator `k`'s value C (eq. 22).
    Indicator(usize),
}

impl Colouring {
    /// Its name (`levels`, a field's name, `indicator`).
    pub fn name(self) -> &'static str {
        match self {
            Colouring::Levels => "levels",
            Colouring::Field(f) => f.name(),
            Colouring::Indicator(_) => "indicator",
        }
    }
}

/// One drawn cell: a leaf cell, or a block of a decimated view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewCell {
    /// Level (0 = base).
    pub level: u8,
    /// Patch number on its level.
    pub patch: u32,
    /// Index (i, j) on its level of the block's first cell (the cell itself
    /// when the view is not decimated).
    pub index: [i64; 2],
    /// Corner positions, counter-clockwise from the lower left (x, y; r, z in
    /// axisymmetric runs).
    pub corners: [[f32; 2]; 4],
    /// Density, pressure, energy, εp, damage ([`ViewField`] order).
    pub fields: [f32; 5],
    /// Failed (D ≥ 1, eq. 11).
    pub failed: bool,
    /// Whether a regrid now would tag it (some indicator over its threshold,
    /// on a level that may be refined).
    pub tagged: bool,
}

impl ViewCell {
    /// The value of a field.
    pub fn get(&self, f: ViewField) -> f32 {
        self.fields[f.index()]
    }

    /// Whether the point (x, y) lies inside the quadrilateral (edges
    /// included), for either orientation of its corners.
    pub fn contains(&self, x: f32, y: f32) -> bool {
        let c = &self.corners;
        let mut pos = false;
        let mut neg = false;
        for k in 0..4 {
            let a = c[k];
            let b = c[(k + 1) % 4];
            let cross = (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]);
            pos |= cross > 0.0;
            neg |= cross < 0.0;
        }
        !(pos && neg)
    }

    /// The centre (mean of the corners).
    pub fn centre(&self) -> [f32; 2] {
        let mut s = [0.0f32; 2];
        for c in &self.corners {
            s[0] += c[0] / 4.0;
            s[1] += c[1] / 4.0;
        }
        s
    }
}

/// A patch's outline: its boundary nodes in order around it.
#[derive(Clone, Debug, PartialEq)]
pub struct Outline {
    /// Level.
    pub level: u8,
    /// Patch number on its level.
    pub patch: u32,
    /// The owning rank.
    pub rank: u32,
    /// Boundary node positions, counter-clockwise from the lower-left corner
    /// (the loop closes back to the first point).
    pub points: Vec<[f32; 2]>,
}

/// What the workbench draws of the hierarchy at one moment.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldView {
    /// Cells per side of a drawn block (1: every leaf cell).
    pub block: usize,
    /// The drawn cells, level by level, patch by patch, row by row.
    pub cells: Vec<ViewCell>,
    /// Indicator values C (eq. 22) of the drawn cells: cell `c`'s value for
    /// indicator `k` at `c * indicators + k`.
    pub indicator: Vec<f32>,
    /// Number of indicators.
    pub indicators: usize,
    /// Every patch's outline, level by level.
    pub outlines: Vec<Outline>,
    /// Lower-left and upper-right corners of the cells' bounding box.
    pub bounds: [[f32; 2]; 2],
}

impl FieldView {
    /// Indicator `k`'s value in drawn cell `c` (0 without indicators).
    pub fn indicator_value(&self, c: usize, k: usize) -> f32 {
        if k < self.indicators {
            self.indicator[c * self.indicators + k]
        } else {
            0.0
        }
    }

    /// The finest drawn cell holding the point, if any.
    pub fn cell_at(&self, x: f32, y: f32) -> Option<usize> {
        let mut best: Option<usize> = None;
        for (k, c) in self.cells.iter().enumerate() {
            if best.is_some_and(|b| self.cells[b].level >= c.level) {
                continue;
            }
            if c.contains(x, y) {
                best = Some(k);
            }
        }
        best
    }

    /// The value drawn cell `c` is coloured by.
    pub fn value(&self, c: usize, by: Colouring) -> f32 {
        match by {
            Colouring::Levels => f32::from(self.cells[c].level),
            Colouring::Field(f) => self.cells[c].get(f),
            Colouring::Indicator(k) => self.indicator_value(c, k),
        }
    }

    /// The colour scale of a colouring: the levels from 0 to the finest
    /// drawn, damage from 0 to at least 1 (failure, eq. 11), an indicator
    /// from 0 (so its threshold has a place on the scale), any other field
    /// over its range.
    pub fn colour_range(&self, by: Colouring) -> (f32, f32) {
        match by {
            Colouring::Levels => (
                0.0,
                self.cells
                    .iter()
                    .map(|c| c.level)
                    .max()
                    .map_or(0.0, f32::from),
            ),
            Colouring::Field(ViewField::Damage) => (0.0, self.range(ViewField::Damage).1.max(1.0)),
            Colouring::Field(f) => self.range(f),
            Colouring::Indicator(k) => (0.0, self.indicator_range(k).1),
        }
    }

    /// The least and largest value of a field over the drawn cells.
    pub fn range(&self, f: ViewField) -> (f32, f32) {
        self.range_of(|c, _| c.get(f))
    }

    /// The least and largest value of indicator `k`.
    pub fn indicator_range(&self, k: usize) -> (f32, f32) {
        self.range_of(|_, i| self.indicator_value(i, k))
    }

    fn range_of(&self, f: impl Fn(&ViewCell, usize) -> f32) -> (f32, f32) {
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for (i, c) in self.cells.iter().enumerate() {
            let v = f(c, i);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        if lo > hi { (0.0, 0.0) } else { (lo, hi) }
    }
}

/// The block size that keeps `leaf_cells` under `budget` drawn cells.
pub fn block_size(leaf_cells: usize, budget: usize) -> usize {
    let budget = budget.max(1);
    let mut b = 1usize;
    while leaf_cells.div_ceil(b * b) > budget {
        b += 1;
    }
    b
}

fn is_leaf(p: &Patch, c: usize) -> bool {
    p.leaf.is_empty() || p.leaf[c]
}

/// The view of the patches this rank owns (every rank calls it: the
/// indicators' normalisations are maxima over the ranks). The levels'
/// ghosts must be filled (as for tagging); `refinable` is the number of
/// levels whose cells a regrid tags (`max_levels − 1`).
pub fn local_view(
    levels: &[Level],
    indicators: &[Indicator],
    refinable: usize,
    block: usize,
) -> FieldView {
    let block = block.max(1);
    let ni = indicators.len();
    let mut cells = Vec::new();
    let mut ind = Vec::new();
    let mut outlines = Vec::new();
    let mut values = vec![0.0f64; ni];
    for (l, lv) in levels.iter().enumerate() {
        let phi0: Vec<f64> = indicators.iter().map(|i| i.normalisation(lv)).collect();
        let tags_here = l < refinable;
        for (k, p) in lv.owned() {
            outlines.push(Outline {
                level: l as u8,
                patch: k as u32,
                rank: lv.distribution().owner(k) as u32,
                points: outline(p, block),
            });
            let (nx, ny) = (p.ext.nx as i64, p.ext.ny as i64);
            let g0 = p.global(0, 0);
            // Blocks aligned on the level's index grid.
            let first = |g: i64| g.div_euclid(block as i64) * block as i64;
            let mut bj = first(g0[1]);
            while bj < g0[1] + ny {
                let j0 = (bj - g0[1]).max(0);
                let j1 = (bj + block as i64 - g0[1]).min(ny);
                let mut bi = first(g0[0]);
                while bi < g0[0] + nx {
                    let i0 = (bi - g0[0]).max(0);
                    let i1 = (bi + block as i64 - g0[0]).min(nx);
                    let mut n = 0usize;
                    let mut sums = [0.0f64; 3];
                    let mut maxes = [0.0f64; 2];
                    let mut failed = false;
                    let mut tagged = false;
                    values.iter_mut().for_each(|v| *v = 0.0);
                    for j in j0..j1 {
                        for i in i0..i1 {
                            let (i, j) = (i as isize, j as isize);
                            let c = p.ext.cell(i, j);
                            if !is_leaf(p, c) {
                                continue;
                            }
                            n += 1;
                            sums[0] += p.cell.density_0[c];
                            sums[1] += p.cell.pressure_0[c];
                            sums[2] += p.cell.energy_0[c];
                            if let Some(s) = &p.cell.strength {
                                maxes[0] = maxes[0].max(s.eps_p_0[c]);
                                maxes[1] = maxes[1].max(s.damage(c));
                                failed |= crate::material::failure::failed(s.damage(c));
                            }
                            for (m, d) in indicators.iter().enumerate() {
                                let v = d.value(p, &lv.domain, i, j, phi0[m]);
                                values[m] = values[m].max(v);
                                tagged |= tags_here && v > d.threshold_on(lv.index);
                            }
                        }
                    }
                    if n > 0 {
                        let corner = |i: i64, j: i64| {
                            let q = p.ext.node(i as isize, j as isize);
                            [p.node.x_0[q] as f32, p.node.y_0[q] as f32]
                        };
                        let nf = n as f64;
                        cells.push(ViewCell {
                            level: l as u8,
                            patch: k as u32,
                            index: [g0[0] + i0, g0[1] + j0],
                            corners: [
                                corner(i0, j0),
                                corner(i1, j0),
                                corner(i1, j1),
                                corner(i0, j1),
                            ],
                            fields: [
                                (sums[0] / nf) as f32,
                                (sums[1] / nf) as f32,
                                (sums[2] / nf) as f32,
                                maxes[0] as f32,
                                maxes[1] as f32,
                            ],
                            failed,
                            tagged,
                        });
                        ind.extend(values.iter().map(|&v| v as f32));
                    }
                    bi += block as i64;
                }
                bj += block as i64;
            }
        }
    }
    let mut v = FieldView {
        block,
        cells,
        indicator: ind,
        indicators: ni,
        outlines,
        bounds: [[0.0; 2]; 2],
    };
    v.bounds = bounds_of(&v.cells);
    v
}

fn bounds_of(cells: &[ViewCell]) -> [[f32; 2]; 2] {
    let mut lo = [f32::INFINITY; 2];
    let mut hi = [f32::NEG_INFINITY; 2];
    for c in cells {
        for p in &c.corners {
            for d in 0..2 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
    }
    if lo[0] > hi[0] {
        [[0.0; 2], [1.0; 2]]
    } else {
        [lo, hi]
    }
}

/// The boundary nodes of a patch, counter-clockwise from its lower-left
/// corner, every `step`-th node along each side (corners always).
fn outline(p: &Patch, step: usize) -> Vec<[f32; 2]> {
    let (nx, ny) = (p.ext.nx as isize, p.ext.ny as isize);
    let at = |i: isize, j: isize| {
        let q = p.ext.node(i, j);
        [p.node.x_0[q] as f32, p.node.y_0[q] as f32]
    };
    let side = |n: isize| -> Vec<isize> {
        let mut v: Vec<isize> = (0..n).step_by(step.max(1)).collect();
        if v.last() != Some(&n) {
            v.push(n);
        }
        v
    };
    let mut pts = Vec::new();
    let xs = side(nx);
    let ys = side(ny);
    pts.extend(xs[..xs.len() - 1].iter().map(|&i| at(i, 0)));
    pts.extend(ys[..ys.len() - 1].iter().map(|&j| at(nx, j)));
    pts.extend(xs[1..].iter().rev().map(|&i| at(i, ny)));
    pts.extend(ys[1..].iter().rev().map(|&j| at(0, j)));
    pts
}

/// Leaf cells this rank owns (for the block size).
pub fn local_leaf_cells(levels: &[Level]) -> usize {
    let mut n = 0;
    for lv in levels {
        for (_, p) in lv.owned() {
            n += (0..p.ext.ny as isize)
                .flat_map(|j| (0..p.ext.nx as isize).map(move |i| (i, j)))
                .filter(|&(i, j)| is_leaf(p, p.ext.cell(i, j)))
                .count();
        }
    }
    n
}

impl Wire for ViewCell {
    fn encode(&self, out: &mut Vec<u8>) {
        (u16::from(self.level), self.patch, self.index).encode(out);
        for c in &self.corners {
            c.map(f32::to_bits).encode(out);
        }
        self.fields.map(f32::to_bits).encode(out);
        (self.failed, self.tagged).encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (level, patch, index): (u16, u32, [i64; 2]) = Wire::decode(input);
        let corners: [[u32; 2]; 4] = Wire::decode(input);
        let fields: [u32; 5] = Wire::decode(input);
        let (failed, tagged) = Wire::decode(input);
        ViewCell {
            level: level as u8,
            patch,
            index,
            corners: corners.map(|c| c.map(f32::from_bits)),
            fields: fields.map(f32::from_bits),
            failed,
            tagged,
        }
    }
}

impl Wire for Outline {
    fn encode(&self, out: &mut Vec<u8>) {
        (u16::from(self.level), self.patch, self.rank).encode(out);
        self.points.len().encode(out);
        for p in &self.points {
            p.map(f32::to_bits).encode(out);
        }
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (level, patch, rank): (u16, u32, u32) = Wire::decode(input);
        let n = usize::decode(input);
        let points = (0..n)
            .map(|_| <[u32; 2]>::decode(input).map(f32::from_bits))
            .collect();
        Outline {
            level: level as u8,
            patch,
            rank,
            points,
        }
    }
}

/// The whole view on rank 0 (`None` on the others): each rank's part
/// gathered and put in the order one process makes (level, patch, row).
pub fn gather_view(comm: &dyn Comm, local: FieldView) -> Option<FieldView> {
    if comm.size() == 1 {
        return Some(local);
    }
    let ni = local.indicators;
    // Each cell travels with its indicator values (as bits).
    let flat: Vec<(ViewCell, Vec<u32>)> = local
        .cells
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let v = &local.indicator[k * ni..(k + 1) * ni];
            (*c, v.iter().map(|x| x.to_bits()).collect())
        })
        .collect();
    let cells = crate::comm::gather(comm, 0, &flat);
    let outlines = crate::comm::gather(comm, 0, &local.outlines);
    if comm.rank() != 0 {
        return None;
    }
    let mut cells = cells;
    cells.sort_by_key(|(c, _)| (c.level, c.patch));
    let mut outlines = outlines;
    outlines.sort_by_key(|o| (o.level, o.patch));
    let indicator = cells
        .iter()
        .flat_map(|(_, v)| v.iter().map(|&b| f32::from_bits(b)))
        .collect();
    let cells: Vec<ViewCell> = cells.into_iter().map(|(c, _)| c).collect();
    let bounds = bounds_of(&cells);
    Some(FieldView {
        block: local.block,
        cells,
        indicator,
        indicators: ni,
        outlines,
        bounds,
    })
}

impl Wire for Vec<u32> {
    fn encode(&self, out: &mut Vec<u8>) {
        self.len().encode(out);
        self.iter().for_each(|v| v.encode(out));
    }
    fn decode(input: &mut &[u8]) -> Self {
        let n = usize::decode(input);
        (0..n).map(|_| u32::decode(input)).collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::Simulation;
    use crate::amr::cluster::TagMap;
    use crate::amr::tag::{level_region, tag_level};
    use crate::comm::threads::ThreadComm;
    use std::collections::BTreeMap;
    use std::sync::Arc;

    const IMPACT: &str = include_str!("../../../inputs/paper/impact_2d.toml");
    const ALE: &str = include_str!("../../../inputs/verify/impact_ale.toml");
    const STRIP: &str = include_str!("../../../inputs/verify/tension_strip.toml");

    fn sim(text: &str, set: &[&str]) -> Simulation {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        Simulation::from_scene(&crate::scene::load(text, &set).unwrap()).unwrap()
    }

    fn bits(s: &Simulation) -> (Vec<u64>, Vec<u64>) {
        let cells = s
            .cell_records()
            .iter()
            .flat_map(|r| [r.x, r.y, r.rho, r.p, r.e, r.eps_p, r.damage, r.mass])
            .map(f64::to_bits)
            .collect();
        let nodes = s
            .node_records()
            .iter()
            .flat_map(|r| [r.x, r.y, r.u, r.v])
            .map(f64::to_bits)
            .collect();
        (cells, nodes)
    }

    #[test]
    fn drawing_the_view_after_every_step_changes_nothing_the_run_computes() {
        for (text, set, steps) in [
            (IMPACT, &["amr.regrid_interval=1"][..], 40),
            (ALE, &[][..], 40),
            (STRIP, &["time.t_end=25.0"][..], 60),
        ] {
            let mut bare = sim(text, set);
            let mut drawn = sim(text, set);
            for _ in 0..steps {
                bare.step().unwrap();
                drawn.step().unwrap();
                assert!(drawn.field_view(500).is_some());
            }
            assert_eq!(bare.cycle(), drawn.cycle());
            assert!(bits(&bare) == bits(&drawn), "{}", bare.title());
            assert_eq!(
                bare.energy_audit().now.total().to_bits(),
                drawn.energy_audit().now.total().to_bits()
            );
        }
    }

    /// The strip just after its first cells failed.
    fn failed_strip() -> Simulation {
        let mut s = sim(STRIP, &[]);
        while s.failed_cells() == 0 && !s.finished() {
            s.step().unwrap();
        }
        for _ in 0..5 {
            s.step().unwrap();
        }
        s
    }

    #[test]
    fn an_undecimated_view_holds_every_leaf_cell_with_its_fields() {
        let mut s = failed_strip();
        let v = s.field_view(usize::MAX).unwrap();
        assert_eq!(v.block, 1);
        let recs = s.cell_records();
        assert_eq!(v.cells.len(), recs.len());
        let by_index: BTreeMap<(u8, i64, i64), &ViewCell> = v
            .cells
            .iter()
            .map(|c| ((c.level, c.index[0], c.index[1]), c))
            .collect();
        let mut failed = 0;
        for r in &recs {
            let c = by_index[&(r.level as u8, r.i, r.j)];
            for k in 0..4 {
                assert_eq!(c.corners[k], r.corners[k].map(|x| x as f32));
            }
            assert_eq!(c.get(ViewField::Density), r.rho as f32);
            assert_eq!(c.get(ViewField::Pressure), r.p as f32);
            assert_eq!(c.get(ViewField::Energy), r.e as f32);
            assert_eq!(c.get(ViewField::EpsP), r.eps_p as f32);
            assert_eq!(c.get(ViewField::Damage), r.damage as f32);
            assert_eq!(c.failed, r.failed);
            failed += usize::from(r.failed);
            // Every cell is found at its centroid.
            let at = v.cell_at(r.x as f32, r.y as f32).unwrap();
            assert_eq!(v.cells[at].index, [r.i, r.j]);
        }
        assert!(failed > 0, "the strip has failed cells by now");
        let m = s.maxima();
        assert_eq!(v.range(ViewField::EpsP).1, m.eps_p as f32);
        assert_eq!(v.range(ViewField::Damage).1, m.damage as f32);
        // The outlines go round every patch and close on its corners.
        let patches: usize = s.hierarchy().patches_per_level().iter().sum();
        assert_eq!(v.outlines.len(), patches);
    }

    #[test]
    fn the_tagged_cells_are_the_cells_a_regrid_tags() {
        let mut s = sim(IMPACT, &[]);
        for _ in 0..30 {
            s.step().unwrap();
        }
        let v = s.field_view(usize::MAX).unwrap();
        assert_eq!(v.indicators, s.indicators().len());
        let h = s.hierarchy();
        let mut tagged_any = false;
        for (l, lv) in h.levels.iter().enumerate() {
            let mut tags = TagMap::new(level_region(lv));
            if l + 1 < 3 {
                tag_level(lv, s.indicators(), &mut tags);
            }
            // Each leaf cell's tag is the regrid's; covered cells are not drawn.
            for c in v.cells.iter().filter(|c| c.level as usize == l) {
                assert_eq!(c.tagged, tags.get(c.index), "level {l} cell {:?}", c.index);
                tagged_any |= c.tagged;
            }
            // The values over the threshold are the tagged ones.
            for (k, c) in v
                .cells
                .iter()
                .enumerate()
                .filter(|(_, c)| c.level as usize == l)
            {
                let over = (0..v.indicators).any(|m| {
                    f64::from(v.indicator_value(k, m)) > s.indicators()[m].threshold * (1.0 + 1e-6)
                });
                if over && l + 1 < 3 {
                    assert!(c.tagged);
                }
            }
        }
        assert!(tagged_any, "the impact tags cells by 30 steps");
    }

    #[test]
    fn a_decimated_view_keeps_the_maxima_and_its_budget() {
        let mut s = failed_strip();
        let full = s.field_view(usize::MAX).unwrap();
        for budget in [10, full.cells.len() / 9, full.cells.len() / 2] {
            let v = s.field_view(budget).unwrap();
            let b = block_size(full.cells.len(), budget);
            assert_eq!(v.block, b);
            assert!(b > 1);
            // Blocks cut at patch edges may add some; never many.
            let patches = s.hierarchy().patches_per_level().iter().sum::<usize>();
            assert!(
                v.cells.len() <= budget + 4 * patches * (1 + 60 / b),
                "{}",
                v.cells.len()
            );
            assert_eq!(v.range(ViewField::EpsP).1, full.range(ViewField::EpsP).1);
            assert_eq!(
                v.range(ViewField::Damage).1,
                full.range(ViewField::Damage).1
            );
            assert_eq!(
                v.cells.iter().any(|c| c.failed),
                full.cells.iter().any(|c| c.failed)
            );
            // Mean density of a block lies within its cells' range.
            let (lo, hi) = full.range(ViewField::Density);
            for c in &v.cells {
                let d = c.get(ViewField::Density);
                assert!(d >= lo * (1.0 - 1e-6) && d <= hi * (1.0 + 1e-6));
            }
            assert_eq!(v.bounds, full.bounds);
        }
        for (leaf, budget) in [(1, 1), (100, 100), (101, 100), (10_000, 99), (7, 1)] {
            let b = block_size(leaf, budget);
            assert!(leaf.div_ceil(b * b) <= budget);
            assert!(b == 1 || leaf.div_ceil((b - 1) * (b - 1)) > budget);
        }
    }

    #[test]
    fn a_view_over_ranks_is_the_view_of_one_process() {
        let set = [
            "amr.regrid_interval=1",
            "mesh.cells=[12,36]",
            "mesh.max_patch=6",
        ];
        let mut one = sim(IMPACT, &set);
        for _ in 0..12 {
            one.step().unwrap();
        }
        let want = one.field_view(300).unwrap();
        for ranks in [2, 3] {
            let got = ThreadComm::run(ranks, |c| {
                let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
                let scene = crate::scene::load(IMPACT, &set).unwrap();
                let mut s = Simulation::from_scene_on(&scene, Arc::new(c.clone())).unwrap();
                for k in 0..12 {
                    s.step().unwrap();
                    // Drawn every other step: the run must not notice.
                    if k % 2 == 0 && k < 11 {
                        s.field_view(300);
                    }
                }
                let v = s.field_view(300);
                (v, bits(&s))
            });
            let (got, tables): (Vec<_>, Vec<_>) = got.into_iter().unzip();
            assert!(
                tables[0] == bits(&one),
                "{ranks} ranks: the drawn run differs"
            );
            let mut v = got[0].clone().unwrap();
            let ranks_seen: Vec<u32> = v.outlines.iter().map(|o| o.rank).collect();
            v.outlines.iter_mut().for_each(|o| o.rank = 0);
            assert!(v.cells == want.cells, "{ranks} ranks: cells");
            assert!(v.indicator == want.indicator, "{ranks} ranks: indicators");
            assert!(v == want, "{ranks} ranks");

            assert!(got[1..].iter().all(|v| v.is_none()));
            let owners: std::collections::BTreeSet<u32> = ranks_seen.into_iter().collect();
            assert!(owners.len() > 1, "outlines carry their owner");
        }
    }

    #[test]
    fn a_view_without_indicators_over_ranks_is_the_view_of_one_process() {
        // The strip in four patches, two per rank.
        let set = ["mesh.max_patch=10"];
        let mut one = sim(STRIP, &set);
        for _ in 0..50 {
            one.step().unwrap();
        }
        let cycles = one.cycle();
        let want = one.field_view(usize::MAX).unwrap();
        assert_eq!((want.indicators, want.outlines.len()), (0, 4));
        let got = ThreadComm::run(2, |c| {
            let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
            let scene = crate::scene::load(STRIP, &set).unwrap();
            let mut s = Simulation::from_scene_on(&scene, Arc::new(c.clone())).unwrap();
            while s.cycle() < cycles {
                s.step().unwrap();
            }
            s.field_view(usize::MAX)
        });
        let mut v = got[0].clone().unwrap();
        v.outlines.iter_mut().for_each(|o| o.rank = 0);
        assert_eq!(v.cells.len(), want.cells.len());
        assert!(v == want);
    }

    #[test]
    fn point_location_in_quadrilaterals() {
        let c = ViewCell {
            level: 0,
            patch: 0,
            index: [0, 0],
            corners: [[0.0, 0.0], [2.0, 0.5], [2.5, 2.0], [0.0, 1.0]],
            fields: [0.0; 5],
            failed: false,
            tagged: false,
        };
        assert!(c.contains(1.0, 0.6));
        assert!(c.contains(0.0, 0.5), "edges count");
        assert!(!c.contains(-0.1, 0.5));
        assert!(!c.contains(2.2, 0.4));
        let mut cw = c;
        cw.corners.reverse();
        assert!(cw.contains(1.0, 0.6) && !cw.contains(2.2, 0.4));
    }
}
