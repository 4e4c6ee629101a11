//! Error indicators (paper §4.4, eq. 22): the gradient detector
//!
//!   C = ‖ (φ_{α+1} − 2φ_α + φ_{α−1}) / max(φ₀, ε₀) ‖₂
//!
//! over the logical directions α of a cell, with φ₀ the largest |φ| on the
//! level (the global normalisation) and ε₀ a floor that keeps a quiet field
//! from being amplified. A cell is tagged when C exceeds the indicator's
//! threshold; several indicators combine by "or". The fields are plain data
//! (the workbench changes thresholds between steps). Static refinement boxes
//! (the paper's hybrid static + dynamic strategy) tag every cell whose centroid
//! lies in them at the start of the run.

use super::cluster::TagMap;
use super::level::Level;
use crate::boxes::{Domain, IBox};
use crate::kernels::quad::lagrange::volume::cell_centroid;
use crate::mesh::patch::Patch;

/// The field an indicator watches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TagField {
    /// Specific internal energy e (the paper's default).
    InternalEnergy,
    /// Equivalent plastic strain.
    EpsP,
    /// Damage.
    Damage,
    /// Pressure.
    Pressure,
    /// Density.
    Density,
    /// Speed |u| (the mean over the cell's nodes).
    Velocity,
}

impl TagField {
    /// Every field by its scene name.
    pub const ALL: [(&'static str, TagField); 6] = [
        ("internal_energy", TagField::InternalEnergy),
        ("eps_p", TagField::EpsP),
        ("damage", TagField::Damage),
        ("pressure", TagField::Pressure),
        ("density", TagField::Density),
        ("velocity", TagField::Velocity),
    ];

    /// The field of a scene name.
    pub fn from_name(name: &str) -> Option<TagField> {
        by_name(&Self::ALL, name)
    }

    /// The next field of [`TagField::ALL`], wrapping around (the TUI's `f`).
    pub fn next(self) -> TagField {
        let k = Self::ALL.iter().position(|(_, f)| *f == self).unwrap_or(0);
        Self::ALL[(k + 1) % Self::ALL.len()].1
    }

    /// The scene name.
    pub fn name(self) -> &'static str {
        name_in(&Self::ALL, self)
    }
}

/// The value a scene name stands for in a table of (name, value).
fn by_name<T: Copy>(table: &[(&'static str, T)], name: &str) -> Option<T> {
    table.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

/// The scene name of `v` in a table of (name, value).
fn name_in<T: PartialEq>(table: &[(&'static str, T)], v: T) -> &'static str {
    table.iter().find(|(_, t)| *t == v).map_or("?", |(n, _)| n)
}

/// How an indicator measures a field's roughness.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Detector {
    /// The paper's gradient detector, eq. 22: the second differences over
    /// the level's largest |φ|. It scales as h² φ'' on a smooth field, so a
    /// finer level tags less of the same feature.
    #[default]
    SecondDifference,
    /// Löhner's normalised second difference (R. Löhner, "An adaptive
    /// finite element scheme for transient problems in CFD", Comput.
    /// Methods Appl. Mech. Eng. 61 (1987) 323–338), along the logical
    /// directions α:
    ///
    ///   E = √( Σ_α |φ_{α+1} − 2φ + φ_{α−1}|² / Σ_α (|φ_{α+1} − φ| + |φ − φ_{α−1}|
    ///          + ε (|φ_{α+1}| + 2|φ| + |φ_{α−1}|))² ),
    ///
    /// in [0, 1]: near 1 at a jump on any level, ~h on a smooth field; ε
    /// (the indicator's `epsilon`) filters ripples small against the field.
    Lohner,
}

impl Detector {
    /// Every detector by its scene name.
    pub const ALL: [(&'static str, Detector); 2] = [
        ("second_difference", Detector::SecondDifference),
        ("lohner", Detector::Lohner),
    ];

    /// The detector of a scene name.
    pub fn from_name(name: &str) -> Option<Detector> {
        by_name(&Self::ALL, name)
    }

    /// The scene name.
    pub fn name(self) -> &'static str {
        name_in(&Self::ALL, self)
    }

    /// The `epsilon` an indicator of this kind takes when the scene gives
    /// none: eq. 22's floor, or Löhner's noise filter.
    pub fn default_epsilon(self) -> f64 {
        match self {
            Detector::SecondDifference => 1e-12,
            Detector::Lohner => 0.02,
        }
    }
}

/// One error indicator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Indicator {
    /// The watched field.
    pub field: TagField,
    /// Tag when the indicator's value exceeds this.
    pub threshold: f64,
    /// ε₀ of eq. 22, or Löhner's filter ε.
    pub epsilon: f64,
    /// How the field is measured.
    pub detector: Detector,
    /// The threshold on level l is `threshold × level_factor^l` (1: the
    /// same on every level).
    pub level_factor: f64,
}

impl Indicator {
    /// The threshold that tags cells of level `level`.
    #[inline]
    pub fn threshold_on(&self, level: usize) -> f64 {
        level_threshold(self.threshold, self.level_factor, level)
    }

    /// The level's φ₀ this indicator divides by ([`normalisation`]; 1 for
    /// Löhner's form, which needs none, so no pass over the level is made
    /// and no reduction across ranks).
    pub fn normalisation(&self, level: &Level) -> f64 {
        match self.detector {
            Detector::SecondDifference => normalisation(level, self.field),
            Detector::Lohner => 1.0,
        }
    }

    /// The indicator's value in local cell (i, j) of a patch, given the
    /// level's normalisation φ₀ ([`normalisation`]; Löhner's form needs
    /// none). Reads the first ghost layer.
    #[inline]
    pub fn value(&self, p: &Patch, domain: &Domain<2>, i: isize, j: isize, phi0: f64) -> f64 {
        match self.detector {
            Detector::SecondDifference => detector(p, self.field, i, j, phi0, self.epsilon),
            Detector::Lohner => lohner(p, domain, self.field, i, j, self.epsilon),
        }
    }
}

/// The threshold that tags cells of level `level`: `threshold ×
/// level_factor^level` (the one rule of the regrid, the field views and the
/// workbench's readouts).
#[inline]
pub fn level_threshold(threshold: f64, level_factor: f64, level: usize) -> f64 {
    threshold * level_factor.powi(level as i32)
}

/// Value of `field` in local cell (i, j) of a patch (time level n).
#[inline]
fn value(p: &Patch, field: TagField, i: isize, j: isize) -> f64 {
    let c = p.ext.cell(i, j);
    match field {
        TagField::InternalEnergy => p.cell.energy_0[c],
        TagField::Pressure => p.cell.pressure_0[c],
        TagField::Density => p.cell.density_0[c],
        TagField::EpsP => p.cell.strength.as_ref().map_or(0.0, |s| s.eps_p_0[c]),
        TagField::Damage => p.cell.strength.as_ref().map_or(0.0, |s| s.damage(c)),
        TagField::Velocity => {
            let n = p.ext.cell_nodes(i, j);
            n.iter()
                .map(|&k| p.node.u_0[k].hypot(p.node.v_0[k]))
                .sum::<f64>()
                / 4.0
        }
    }
}

/// Largest |φ| over the level's interior cells (over every rank: a maximum
/// is exact in any order).
pub fn normalisation(level: &Level, field: TagField) -> f64 {
    let mut m: f64 = 0.0;
    for (_, p) in level.owned() {
        for j in 0..p.ext.ny as isize {
            for i in 0..p.ext.nx as isize {
                m = m.max(value(p, field, i, j).abs());
            }
        }
    }
    -level.comm().min(-m)
}

/// The indicator C of eq. 22 in local cell (i, j), given φ₀. Reads the first
/// ghost layer (the level's ghosts must be filled).
#[inline]
pub fn detector(p: &Patch, field: TagField, i: isize, j: isize, phi0: f64, epsilon: f64) -> f64 {
    let c = value(p, field, i, j);
    let dx = value(p, field, i + 1, j) - 2.0 * c + value(p, field, i - 1, j);
    let dy = value(p, field, i, j + 1) - 2.0 * c + value(p, field, i, j - 1);
    dx.hypot(dy) / phi0.max(epsilon)
}

/// Löhner's normalised second difference in local cell (i, j)
/// ([`Detector::Lohner`]) with filter `epsilon`. Reads the first ghost
/// layer; a direction in which a neighbour lies beyond a physical face of
/// `domain` (a mirror image, whose kink is not the field's) does not count.
#[inline]
pub fn lohner(
    p: &Patch,
    domain: &Domain<2>,
    field: TagField,
    i: isize,
    j: isize,
    epsilon: f64,
) -> f64 {
    let c = value(p, field, i, j);
    let g = p.global(i, j);
    let inside = |d: usize| {
        let (mut a, mut b) = (g, g);
        a[d] += 1;
        b[d] -= 1;
        domain.holds_cell(a) && domain.holds_cell(b)
    };
    let (mut num, mut den) = (0.0, 0.0);
    for (d, (a, b)) in [
        (value(p, field, i + 1, j), value(p, field, i - 1, j)),
        (value(p, field, i, j + 1), value(p, field, i, j - 1)),
    ]
    .into_iter()
    .enumerate()
    {
        if !inside(d) {
            continue;
        }
        let d2 = a - 2.0 * c + b;
        let d = (a - c).abs() + (c - b).abs() + epsilon * (a.abs() + 2.0 * c.abs() + b.abs());
        num += d2 * d2;
        den += d * d;
    }
    if den > 0.0 { (num / den).sqrt() } else { 0.0 }
}

/// Every rank's tags on every rank: each rank tagged the cells of the
/// patches it owns; the tagged cells travel as a list (a regrid tags a
/// small part of a level), so that every rank clusters the same map.
pub fn share_tags(level: &Level, tags: &mut TagMap<2>) {
    if level.comm().size() == 1 {
        return;
    }
    let mine: Vec<[i64; 2]> = tags.tagged().collect();
    for g in crate::comm::all_gather(level.comm(), &mine) {
        tags.set(g);
    }
}

/// Tag the cells of `level` where any indicator fires, into `tags` (a map over
/// the level's index space): the cells of the patches this rank owns
/// ([`share_tags`] brings the others'). The level's ghosts must be filled.
pub fn tag_level(level: &Level, indicators: &[Indicator], tags: &mut TagMap<2>) {
    for ind in indicators {
        let phi0 = ind.normalisation(level);
        let threshold = ind.threshold_on(level.index);
        for (_, p) in level.owned() {
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    if ind.value(p, &level.domain, i, j, phi0) > threshold {
                        tags.set(p.global(i, j));
                    }
                }
            }
        }
    }
}

/// Tag the cells of `level` whose centroid lies in one of the physical boxes
/// `boxes` (lo, hi corners).
pub fn tag_static(level: &Level, boxes: &[([f64; 2], [f64; 2])], tags: &mut TagMap<2>) {
    for (_, p) in level.owned() {
        for j in 0..p.ext.ny as isize {
            for i in 0..p.ext.nx as isize {
                let c = cell_centroid(p, i, j);
                if boxes.iter().any(|(lo, hi)| {
                    c[0] >= lo[0] && c[0] <= hi[0] && c[1] >= lo[1] && c[1] <= hi[1]
                }) {
                    tags.set(p.global(i, j));
                }
            }
        }
    }
}

/// The bounding box of a level's cells, for sizing a tag map.
pub fn level_region(level: &Level) -> IBox<2> {
    level.domain.cells
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bc::FaceFill;
    use crate::boxes::Domain;

    fn level_with(f: impl Fn(i64, i64) -> f64) -> Level {
        let domain = Domain {
            cells: IBox::new([0, 0], [19, 9]),
            periodic: [false, false],
        };
        let boxes = domain.cells.chop([8, 8]);
        let mut l = Level::new(0, domain, [FaceFill::Free; 4], &boxes, 2, false, false);
        for p in &mut l.patches {
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    let g = p.global(i, j);
                    let c = p.ext.cell(i, j);
                    p.cell.energy_0[c] = f(g[0], g[1]);
                }
            }
        }
        l.fill_ghosts();
        l
    }

    #[test]
    fn linear_fields_raise_no_tags_and_a_jump_does() {
        let ind = [Indicator {
            field: TagField::InternalEnergy,
            threshold: 0.05,
            epsilon: 1e-10,
            detector: Detector::SecondDifference,
            level_factor: 1.0,
        }];
        let l = level_with(|i, j| 1.0 + 0.1 * i as f64 + 0.05 * j as f64);
        let mut tags = TagMap::new(l.domain.cells);
        tag_level(&l, &ind, &mut tags);
        // Interior second differences of a linear field vanish; the boundary
        // cells see the mirrored ghost (zero slope), not a jump worth tagging.
        assert_eq!(tags.count(), 0);
        let l = level_with(|i, _| if i < 10 { 1.0 } else { 2.0 });
        let mut tags = TagMap::new(l.domain.cells);
        tag_level(&l, &ind, &mut tags);
        assert_eq!(
            tags.count(),
            2 * 10,
            "the two columns at the jump, every row"
        );
        assert!(tags.get([9, 3]) && tags.get([10, 3]) && !tags.get([8, 3]));
    }

    #[test]
    fn normalisation_makes_the_detector_scale_free() {
        let ind = |t| Indicator {
            field: TagField::InternalEnergy,
            threshold: t,
            epsilon: 1e-10,
            detector: Detector::SecondDifference,
            level_factor: 1.0,
        };
        let a = level_with(|i, _| if i < 10 { 1.0 } else { 2.0 });
        let b = level_with(|i, _| if i < 10 { 1000.0 } else { 2000.0 });
        let p = &a.patches[0];
        let q = &b.patches[0];
        let (ca, cb) = (
            detector(p, TagField::InternalEnergy, 7, 2, 2.0, 1e-10),
            detector(q, TagField::InternalEnergy, 7, 2, 2000.0, 1e-10),
        );
        assert_eq!(ca, cb);
        let _ = ind(0.1);
    }

    #[test]
    fn lohner_flags_a_jump_on_any_level_and_not_a_smooth_field() {
        let ind = |t| Indicator {
            field: TagField::InternalEnergy,
            threshold: t,
            epsilon: 0.02,
            detector: Detector::Lohner,
            level_factor: 1.0,
        };
        // Linear: zero, the boundary cells too (their mirrored ghosts do
        // not count); a jump: the two cells beside it, whatever its size.
        let l = level_with(|i, j| 1.0 + 0.1 * i as f64 + 0.05 * j as f64);
        let mut tags = TagMap::new(l.domain.cells);
        tag_level(&l, &[ind(1e-6)], &mut tags);
        assert_eq!(tags.count(), 0);
        for (lo, hi) in [(1.0, 2.0), (1000.0, 1001.0)] {
            let l = level_with(|i, _| if i < 10 { lo } else { hi });
            let p = l
                .patches
                .iter()
                .find(|p| p.cells.contains([9, 3]))
                .expect("a patch holds cell (9, 3)");
            let g = p.local([9, 3]);
            let e = lohner(p, &l.domain, TagField::InternalEnergy, g.0, g.1, 0.02);
            // At (9, 3): along x φ− = φ = lo, φ+ = hi: |Δ| over Δ + ε(hi + 3 lo);
            // along y no difference, only the filter's ε 4 lo.
            let dx = (hi - lo) + 0.02 * (hi + 3.0 * lo);
            let dy = 0.02 * 4.0 * lo;
            let want = (hi - lo) / (dx * dx + dy * dy).sqrt();
            assert!((e - want).abs() < 1e-14, "{e} vs {want}");
            assert!(e <= 1.0);
        }
        let l = level_with(|i, _| if i < 10 { 1.0 } else { 2.0 });
        let mut tags = TagMap::new(l.domain.cells);
        tag_level(&l, &[ind(0.5)], &mut tags);
        assert_eq!(tags.count(), 2 * 10);
        // A smooth sine at the same point x = 1/3 on a mesh and on one three
        // times finer: the value falls as h, where eq. 22's falls as h².
        let at = |n: f64, i: isize| {
            let l = level_with(|i, _| 2.0 + (i as f64 / n).sin());
            let p = &l.patches[0];
            (
                lohner(p, &l.domain, TagField::InternalEnergy, i, 3, 0.0),
                detector(p, TagField::InternalEnergy, i, 3, 3.0, 1e-12),
            )
        };
        let (coarse, fine) = (at(3.0, 1), at(9.0, 3));
        let order = |a: f64, b: f64| (a / b).ln() / 3f64.ln();
        assert!(
            (0.8..1.3).contains(&order(coarse.0, fine.0)),
            "{coarse:?} {fine:?}"
        );
        assert!(
            (1.8..2.3).contains(&order(coarse.1, fine.1)),
            "{coarse:?} {fine:?}"
        );
    }

    #[test]
    fn names_round_trip() {
        for (n, f) in TagField::ALL {
            assert_eq!(TagField::from_name(n), Some(f));
            assert_eq!(f.name(), n);
        }
        assert_eq!(TagField::from_name("nope"), None);
    }
}
