//! HDF5 files: checkpoints that restart bit-exactly (`checkpoint_<cycle>.h5`,
//! written atomically: a temporary file, then a rename; every HDF5 file ends
//! in the integrity record of [`crate::integrity`], checked before the HDF5
//! library reads it), field dumps
//! (`fields_<n>.h5`) with one `fields.xdmf` describing the whole series for
//! ParaView and VisIt, and a summary of either kind for `spall inspect`.
//!
//! Checkpoint layout (format `spall-checkpoint`, version
//! [`FORMAT_VERSION`]): root attributes hold the clock, the audit
//! accumulators and the steering state, `scene` the resolved scene TOML;
//! `drive` the boundary drives; `indicators/{threshold,epsilon}` with the
//! fields in the `fields` attribute; `level_<l>/boxes` (`[n, 4]`: lo x, lo y,
//! hi x, hi y) and `level_<l>/patch_<k>/{node_*, cell_*, strength_*,
//! material}` (whole arrays, ghost layers included). A distributed run's
//! checkpoint is written by every rank at once: the file itself holds rank
//! 0's patches, a `parts` attribute and per level an `owner` dataset (the
//! rank of each patch), and rank r's patches are in
//! `checkpoint_<cycle>.part<r>.h5` (format `spall-checkpoint-part`, with the
//! cycle and time to tell a stale part), under the same group names.
//!
//! Field dump layout: `xy` (`[4n, 2]`, the corners of every leaf cell),
//! `quads` (`[n, 4]`, indices into `xy`), and one `[n]` dataset per cell field
//! (`level`, `rho`, `p`, `e`, `eps_p`, `damage`, `volume`, `mass`).

pub mod hex;

use crate::{VizError, atomic, atomic_h5};
use hdf5::types::VarLenUnicode;
use spall_solver::boxes::IBox;
use spall_solver::checkpoint::{
    AleTally, CELL_ARRAYS, CoarseningTally, FORMAT_VERSION, IndicatorState, LevelState,
    NODE_ARRAYS, PatchData, RunState, STRENGTH_ARRAYS,
};
use spall_solver::diagnostics::CellRecord;
use std::fmt::Write as _;
use std::path::Path;

/// The `format` attribute of a checkpoint.
pub const CHECKPOINT_FORMAT: &str = "spall-checkpoint";
/// The `format` attribute of a field dump.
pub const FIELDS_FORMAT: &str = "spall-fields";
/// The cell fields of a dump, in order.
pub const DUMP_FIELDS: [&str; 8] = [
    "level", "rho", "p", "e", "eps_p", "damage", "volume", "mass",
];

pub(crate) fn h5err(path: &Path, what: impl std::fmt::Display) -> VizError {
    VizError::Hdf5 {
        path: path.to_path_buf(),
        what: what.to_string(),
    }
}

fn vlu(path: &Path, s: &str) -> Result<VarLenUnicode, VizError> {
    s.parse::<VarLenUnicode>()
        .map_err(|e| h5err(path, format!("cannot store text: {e}")))
}

pub(crate) struct W<'a> {
    pub(crate) path: &'a Path,
}

impl W<'_> {
    pub(crate) fn attr_f64(
        &self,
        loc: &hdf5::Location,
        name: &str,
        v: f64,
    ) -> Result<(), VizError> {
        loc.new_attr::<f64>()
            .create(name)
            .and_then(|a| a.write_scalar(&v))
            .map_err(|e| h5err(self.path, format!("attribute {name}: {e}")))
    }
    pub(crate) fn attr_u64(
        &self,
        loc: &hdf5::Location,
        name: &str,
        v: u64,
    ) -> Result<(), VizError> {
        loc.new_attr::<u64>()
            .create(name)
            .and_then(|a| a.write_scalar(&v))
            .map_err(|e| h5err(self.path, format!("attribute {name}: {e}")))
    }
    pub(crate) fn attr_str(
        &self,
        loc: &hdf5::Location,
        name: &str,
        v: &str,
    ) -> Result<(), VizError> {
        let s = vlu(self.path, v)?;
        loc.new_attr::<VarLenUnicode>()
            .create(name)
            .and_then(|a| a.write_scalar(&s))
            .map_err(|e| h5err(self.path, format!("attribute {name}: {e}")))
    }
    pub(crate) fn data<T: hdf5::H5Type>(
        &self,
        g: &hdf5::Group,
        name: &str,
        shape: &[usize],
        v: &[T],
    ) -> Result<(), VizError> {
        g.new_dataset::<T>()
            .shape(shape.to_vec())
            .create(name)
            .and_then(|d| d.write_raw(v))
            .map_err(|e| h5err(self.path, format!("dataset {name}: {e}")))
    }
}

pub(crate) struct R<'a> {
    pub(crate) path: &'a Path,
}

impl R<'_> {
    pub(crate) fn attr_f64(&self, loc: &hdf5::Location, name: &str) -> Result<f64, VizError> {
        loc.attr(name)
            .and_then(|a| a.read_scalar::<f64>())
            .map_err(|e| {
                h5err(
                    self.path,
                    format!("attribute {name} missing or unreadable: {e}"),
                )
            })
    }
    pub(crate) fn attr_u64(&self, loc: &hdf5::Location, name: &str) -> Result<u64, VizError> {
        loc.attr(name)
            .and_then(|a| a.read_scalar::<u64>())
            .map_err(|e| {
                h5err(
                    self.path,
                    format!("attribute {name} missing or unreadable: {e}"),
                )
            })
    }
    pub(crate) fn attr_str(&self, loc: &hdf5::Location, name: &str) -> Result<String, VizError> {
        loc.attr(name)
            .and_then(|a| a.read_scalar::<VarLenUnicode>())
            .map(|s| s.as_str().to_string())
            .map_err(|e| {
                h5err(
                    self.path,
                    format!("attribute {name} missing or unreadable: {e}"),
                )
            })
    }
    pub(crate) fn data<T: hdf5::H5Type>(
        &self,
        g: &hdf5::Group,
        name: &str,
    ) -> Result<Vec<T>, VizError> {
        g.dataset(name)
            .and_then(|d| d.read_raw::<T>())
            .map_err(|e| {
                h5err(
                    self.path,
                    format!("dataset {name} missing or unreadable: {e}"),
                )
            })
    }
    pub(crate) fn group(&self, g: &hdf5::Group, name: &str) -> Result<hdf5::Group, VizError> {
        g.group(name)
            .map_err(|e| h5err(self.path, format!("group {name} missing: {e}")))
    }
}

pub(crate) fn open(path: &Path) -> Result<hdf5::File, VizError> {
    if !path.exists() {
        return Err(h5err(path, "no such file"));
    }
    crate::integrity::verify(path)?;
    hdf5::File::open(path).map_err(|e| {
        h5err(
            path,
            format!("not a readable HDF5 file (truncated or foreign?): {e}"),
        )
    })
}

pub(crate) fn format_of(path: &Path, f: &hdf5::File) -> Result<String, VizError> {
    R { path }.attr_str(f, "format").map_err(|_| {
        h5err(
            path,
            "an HDF5 file, but not one spall wrote (no format attribute)",
        )
    })
}

/// Write a checkpoint atomically (a temporary file beside `path`, then a
/// rename), so a crash never leaves a half-written checkpoint under the name.
pub fn write_checkpoint(path: &Path, state: &RunState, scene_toml: &str) -> Result<(), VizError> {
    write_main(path, state, scene_toml, None)
}

/// The file that holds rank `rank`'s share of a file every rank writes its
/// part of (`checkpoint_<cycle>.h5` → `checkpoint_<cycle>.part<rank>.h5`,
/// likewise a field dump's).
pub fn part_path(path: &Path, rank: usize) -> std::path::PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "checkpoint".into(), |s| s.to_string_lossy().into_owned());
    path.with_file_name(format!("{stem}.part{rank}.h5"))
}

/// Rank `rank`'s share of a checkpoint written by every one of the `ranks`
/// ranks of a distributed run. Ranks other than 0 write the patches they own
/// (`owners[level][patch]`; `state` holds their data) to
/// [`part_path`]`(path, rank)`; then, once every part is written, rank 0
/// writes `path` itself: the whole state's metadata, an `owner` dataset per
/// level saying which part holds each patch (0: this file) and its own
/// patches. `path` is written last, so a checkpoint under its name is
/// complete; each file is written atomically.
pub fn write_checkpoint_part(
    path: &Path,
    (rank, ranks): (usize, usize),
    state: &RunState,
    scene_toml: &str,
    owners: &[Vec<usize>],
) -> Result<(), VizError> {
    if rank == 0 {
        return write_main(path, state, scene_toml, Some((owners, ranks)));
    }
    let part = part_path(path, rank);
    atomic_h5(&part, |tmp| {
        let w = W { path: tmp };
        let f = hdf5::File::create(tmp).map_err(|e| h5err(tmp, format!("cannot create: {e}")))?;
        w.attr_str(&f, "format", PART_FORMAT)?;
        w.attr_u64(&f, "version", u64::from(FORMAT_VERSION))?;
        w.attr_u64(&f, "cycle", state.cycle)?;
        w.attr_f64(&f, "t", state.t)?;
        w.attr_u64(&f, "rank", rank as u64)?;
        for (l, lv) in state.levels.iter().enumerate() {
            let g = f
                .create_group(&format!("level_{l}"))
                .map_err(|e| h5err(tmp, format!("group level_{l}: {e}")))?;
            for (k, p) in lv.patches.iter().enumerate() {
                if owners.get(l).and_then(|o| o.get(k)) == Some(&rank) {
                    write_patch(&w, &g, k, p)?;
                }
            }
        }
        f.flush()
            .map_err(|e| h5err(tmp, format!("cannot flush: {e}")))
    })
}

/// The `format` attribute of a part file of a distributed checkpoint.
pub const PART_FORMAT: &str = "spall-checkpoint-part";

fn write_patch(w: &W, g: &hdf5::Group, k: usize, p: &PatchData) -> Result<(), VizError> {
    if !p.is_held() {
        return Err(h5err(
            w.path,
            format!("patch {k}: its data is not on this process"),
        ));
    }
    let pg = g
        .create_group(&format!("patch_{k}"))
        .map_err(|e| h5err(w.path, format!("group patch_{k}: {e}")))?;
    for (name, v) in NODE_ARRAYS.iter().zip(&p.node) {
        w.data(&pg, &format!("node_{name}"), &[v.len()], v)?;
    }
    for (name, v) in CELL_ARRAYS.iter().zip(&p.cell) {
        w.data(&pg, &format!("cell_{name}"), &[v.len()], v)?;
    }
    for (name, v) in STRENGTH_ARRAYS.iter().zip(&p.strength) {
        w.data(&pg, &format!("strength_{name}"), &[v.len()], v)?;
    }
    w.data(&pg, "material", &[p.material.len()], &p.material)
}

/// The checkpoint file proper: with `owners`, the patches of part 0 only
/// and the index of the parts.
fn write_main(
    path: &Path,
    state: &RunState,
    scene_toml: &str,
    owners: Option<(&[Vec<usize>], usize)>,
) -> Result<(), VizError> {
    let (owners, ranks) = (owners.map(|o| o.0), owners.map_or(1, |o| o.1));
    atomic_h5(path, |tmp| {
        let w = W { path: tmp };
        let f = hdf5::File::create(tmp).map_err(|e| h5err(tmp, format!("cannot create: {e}")))?;
        w.attr_str(&f, "format", CHECKPOINT_FORMAT)?;
        w.attr_u64(&f, "version", u64::from(FORMAT_VERSION))?;
        w.attr_str(&f, "spall_version", env!("CARGO_PKG_VERSION"))?;
        w.attr_str(&f, "scene", scene_toml)?;
        for (name, v) in [
            ("t", state.t),
            ("dt_last", state.dt_last),
            ("dt_next", state.dt_next),
            ("dt_stable", state.dt_stable),
            ("t_end", state.t_end),
            ("initial_energy", state.initial_energy),
            ("max_energy", state.max_energy),
            ("initial_mass", state.initial_mass),
            ("boundary_work", state.boundary_work),
            ("interface_work", state.interface_work),
            // NaN: no cell has failed.
            ("first_failure", state.first_failure.unwrap_or(f64::NAN)),
        ] {
            w.attr_f64(&f, name, v)?;
        }
        for (name, v) in [
            ("cycle", state.cycle),
            ("zone_cycles", state.zone_cycles),
            ("retries", state.retries),
            ("regridding", u64::from(state.regridding)),
            ("ratio", state.ratio as u64),
            ("levels", state.levels.len() as u64),
        ] {
            w.attr_u64(&f, name, v)?;
        }
        w.data(&f, "drive", &[state.drive.len()], &state.drive)?;
        if let Some(a) = state.ale {
            w.data(&f, "ale", &[AleTally::LEN], &a.to_values())?;
        }
        w.data(
            &f,
            "coarsening",
            &[CoarseningTally::LEN],
            &state.coarsening.to_values(),
        )?;
        let ind = f
            .create_group("indicators")
            .map_err(|e| h5err(tmp, format!("group indicators: {e}")))?;
        let fields: Vec<&str> = state.indicators.iter().map(|i| i.field.as_str()).collect();
        w.attr_str(&ind, "fields", &fields.join(","))?;
        let th: Vec<f64> = state.indicators.iter().map(|i| i.threshold).collect();
        let ep: Vec<f64> = state.indicators.iter().map(|i| i.epsilon).collect();
        w.data(&ind, "threshold", &[th.len()], &th)?;
        w.data(&ind, "epsilon", &[ep.len()], &ep)?;
        for (l, lv) in state.levels.iter().enumerate() {
            let g = f
                .create_group(&format!("level_{l}"))
                .map_err(|e| h5err(tmp, format!("group level_{l}: {e}")))?;
            let boxes: Vec<i64> = lv
                .boxes
                .iter()
                .flat_map(|b| [b.lo[0], b.lo[1], b.hi[0], b.hi[1]])
                .collect();
            w.data(&g, "boxes", &[lv.boxes.len(), 4], &boxes)?;
            let owner = owners.map(|o| o.get(l).cloned().unwrap_or_default());
            if let Some(o) = &owner {
                let o: Vec<u64> = o.iter().map(|&r| r as u64).collect();
                w.data(&g, "owner", &[o.len()], &o)?;
            }
            for (k, p) in lv.patches.iter().enumerate() {
                if owner.as_ref().is_none_or(|o| o.get(k) == Some(&0)) {
                    write_patch(&w, &g, k, p)?;
                }
            }
        }
        if owners.is_some() {
            w.attr_u64(&f, "parts", ranks as u64)?;
        }
        f.flush()
            .map_err(|e| h5err(tmp, format!("cannot flush: {e}")))
    })
}

/// The most levels a checkpoint may claim (a scene allows 8).
const MAX_LEVELS: usize = 8;

/// A checkpoint read back: the state and the resolved scene that wrote it.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// The state.
    pub state: RunState,
    /// The resolved scene TOML.
    pub scene: String,
    /// The spall version that wrote it.
    pub spall_version: String,
    /// The file it was read from (named in the errors of a restart).
    pub file: std::path::PathBuf,
}

/// The `ale` dataset of a checkpoint (2D or 3D): the remap tallies of a run
/// with `[ale]`, `None` without.
pub(crate) fn read_ale(r: &R<'_>, f: &hdf5::File) -> Result<Option<AleTally>, VizError> {
    if !f.link_exists("ale") {
        return Ok(None);
    }
    let v: Vec<f64> = r.data(f, "ale")?;
    AleTally::from_values(&v).map(Some).ok_or_else(|| {
        h5err(
            r.path,
            format!("ale: {} values, expected {}", v.len(), AleTally::LEN),
        )
    })
}

/// Read a checkpoint; truncated, foreign or inconsistent files are refused
/// with the reason. A distributed run's checkpoint is read whole, its part
/// files included.
pub fn read_checkpoint(path: &Path) -> Result<Checkpoint, VizError> {
    read_checkpoint_selected(path, &|_, boxes| vec![true; boxes.len()])
}

/// Read a checkpoint, the data of the patches `select(level, boxes)` picks
/// only (the others' left empty): what one rank of a distributed restart
/// needs. Patches in part files are read from there; a missing or stale
/// part file (another cycle) is refused with its name.
pub fn read_checkpoint_selected(
    path: &Path,
    select: &dyn Fn(usize, &[IBox<2>]) -> Vec<bool>,
) -> Result<Checkpoint, VizError> {
    let f = open(path)?;
    let format = format_of(path, &f)?;
    if format != CHECKPOINT_FORMAT {
        return Err(h5err(
            path,
            format!("a {format} file, not a checkpoint (spall writes checkpoint_<cycle>.h5)"),
        ));
    }
    let r = R { path };
    let version = r.attr_u64(&f, "version")?;
    if version != u64::from(FORMAT_VERSION) {
        return Err(h5err(
            path,
            format!(
                "checkpoint format version {version}; this spall reads version {FORMAT_VERSION}"
            ),
        ));
    }
    let ind = r.group(&f, "indicators")?;
    let fields = r.attr_str(&ind, "fields")?;
    let th: Vec<f64> = r.data(&ind, "threshold")?;
    let ep: Vec<f64> = r.data(&ind, "epsilon")?;
    let names: Vec<&str> = if fields.is_empty() {
        Vec::new()
    } else {
        fields.split(',').collect()
    };
    if names.len() != th.len() || th.len() != ep.len() {
        return Err(h5err(
            path,
            "indicators: fields, thresholds and epsilons differ in number",
        ));
    }
    let indicators = names
        .iter()
        .zip(th.iter().zip(&ep))
        .map(|(f, (t, e))| IndicatorState {
            field: f.to_string(),
            threshold: *t,
            epsilon: *e,
        })
        .collect();
    let nlev = r.attr_u64(&f, "levels")? as usize;
    if !(1..=MAX_LEVELS).contains(&nlev) {
        return Err(h5err(
            path,
            format!("{nlev} levels: a checkpoint holds 1 to {MAX_LEVELS}"),
        ));
    }
    let mut levels = Vec::with_capacity(nlev);
    // The part files opened so far, by rank.
    let mut parts: std::collections::BTreeMap<u64, (std::path::PathBuf, hdf5::File)> =
        Default::default();
    for l in 0..nlev {
        let g = r.group(&f, &format!("level_{l}"))?;
        let flat: Vec<i64> = r.data(&g, "boxes")?;
        if !flat.len().is_multiple_of(4) {
            return Err(h5err(path, format!("level_{l}/boxes is not [n, 4]")));
        }
        let boxes: Vec<IBox<2>> = flat
            .chunks_exact(4)
            .map(|b| IBox {
                lo: [b[0], b[1]],
                hi: [b[2], b[3]],
            })
            .collect();
        let wanted = select(l, &boxes);
        let owner: Vec<u64> = if g.link_exists("owner") {
            r.data(&g, "owner")?
        } else {
            vec![0; boxes.len()]
        };
        if owner.len() != boxes.len() {
            return Err(h5err(path, format!("level_{l}/owner: not one per patch")));
        }
        let mut patches = Vec::with_capacity(boxes.len());
        for (k, &o) in owner.iter().enumerate() {
            if !wanted.get(k).copied().unwrap_or(false) {
                patches.push(PatchData::default());
                continue;
            }
            patches.push(if o == 0 {
                read_patch(&r, &r.group(&g, &format!("patch_{k}"))?)?
            } else {
                let (pp, pf) = match parts.entry(o) {
                    std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::btree_map::Entry::Vacant(e) => {
                        let pp = part_path(path, o as usize);
                        let pf = open_part(&pp, &f, path)?;
                        e.insert((pp, pf))
                    }
                };
                let pr = R { path: pp };
                let lg = pr.group(pf, &format!("level_{l}"))?;
                read_patch(&pr, &pr.group(&lg, &format!("patch_{k}"))?)?
            });
        }
        levels.push(LevelState { boxes, patches });
    }
    let state = RunState {
        t: r.attr_f64(&f, "t")?,
        cycle: r.attr_u64(&f, "cycle")?,
        dt_last: r.attr_f64(&f, "dt_last")?,
        dt_next: r.attr_f64(&f, "dt_next")?,
        dt_stable: r.attr_f64(&f, "dt_stable")?,
        t_end: r.attr_f64(&f, "t_end")?,
        initial_energy: r.attr_f64(&f, "initial_energy")?,
        max_energy: r.attr_f64(&f, "max_energy")?,
        initial_mass: r.attr_f64(&f, "initial_mass")?,
        boundary_work: r.attr_f64(&f, "boundary_work")?,
        interface_work: r.attr_f64(&f, "interface_work")?,
        zone_cycles: r.attr_u64(&f, "zone_cycles")?,
        retries: r.attr_u64(&f, "retries")?,
        drive: r.data(&f, "drive")?,
        indicators,
        regridding: r.attr_u64(&f, "regridding")? != 0,
        ratio: r.attr_u64(&f, "ratio")? as i64,
        levels,
        first_failure: Some(r.attr_f64(&f, "first_failure")?).filter(|t| !t.is_nan()),
        ale: read_ale(&r, &f)?,
        coarsening: {
            let v: Vec<f64> = r.data(&f, "coarsening")?;
            CoarseningTally::from_values(&v).ok_or_else(|| {
                h5err(
                    path,
                    format!(
                        "coarsening: {} values, expected {}",
                        v.len(),
                        CoarseningTally::LEN
                    ),
                )
            })?
        },
    };
    Ok(Checkpoint {
        state,
        scene: r.attr_str(&f, "scene")?,
        spall_version: r.attr_str(&f, "spall_version")?,
        file: path.to_path_buf(),
    })
}

/// One patch group's arrays.
fn read_patch(r: &R, pg: &hdf5::Group) -> Result<PatchData, VizError> {
    let mut node = Vec::new();
    for name in NODE_ARRAYS {
        node.push(r.data::<f64>(pg, &format!("node_{name}"))?);
    }
    let mut cell = Vec::new();
    for name in CELL_ARRAYS {
        cell.push(r.data::<f64>(pg, &format!("cell_{name}"))?);
    }
    let mut strength = Vec::new();
    if pg.link_exists("strength_eps_p") {
        for name in STRENGTH_ARRAYS {
            strength.push(r.data::<f64>(pg, &format!("strength_{name}"))?);
        }
    }
    let material = r.data::<u16>(pg, "material")?;
    Ok(PatchData {
        node,
        cell,
        strength,
        material,
    })
}

/// Open the part file `pp` of checkpoint `main` (its file `f`), checking it
/// belongs to it (same cycle and time).
fn open_part(pp: &Path, f: &hdf5::File, main: &Path) -> Result<hdf5::File, VizError> {
    if !pp.exists() {
        return Err(h5err(
            pp,
            format!(
                "no such file: a part of the distributed checkpoint {} (every rank wrote one)",
                main.display()
            ),
        ));
    }
    let part = open(pp)?;
    let (r, m) = (R { path: pp }, R { path: main });
    if format_of(pp, &part)? != PART_FORMAT {
        return Err(h5err(pp, "not a part of a spall checkpoint"));
    }
    let (c, t) = (r.attr_u64(&part, "cycle")?, r.attr_f64(&part, "t")?);
    let (mc, mt) = (m.attr_u64(f, "cycle")?, m.attr_f64(f, "t")?);
    if c != mc || t.to_bits() != mt.to_bits() {
        return Err(h5err(
            pp,
            format!(
                "a part written at cycle {c}, t = {t:e}, but {} is of cycle {mc}, t = {mt:e} (a stale part?)",
                main.display()
            ),
        ));
    }
    Ok(part)
}

/// Write a field dump of the leaf cells (see the module doc for the layout).
pub fn write_fields(path: &Path, t: f64, cycle: u64, cells: &[CellRecord]) -> Result<(), VizError> {
    write_fields_part(path, t, cycle, (0, 1), cells)
}

/// Write one rank's part of a field dump: the leaf cells it owns, with the
/// attributes `part` and `parts` (rank and rank count) when there are
/// several. Each rank writes its own file at the same time as the others;
/// `fields.xdmf` ties the parts of one time together ([`xdmf_text`]).
pub fn write_fields_part(
    path: &Path,
    t: f64,
    cycle: u64,
    (rank, ranks): (usize, usize),
    cells: &[CellRecord],
) -> Result<(), VizError> {
    atomic_h5(path, |tmp| {
        let w = W { path: tmp };
        let f = hdf5::File::create(tmp).map_err(|e| h5err(tmp, format!("cannot create: {e}")))?;
        w.attr_str(&f, "format", FIELDS_FORMAT)?;
        w.attr_f64(&f, "t", t)?;
        w.attr_u64(&f, "cycle", cycle)?;
        if ranks > 1 {
            w.attr_u64(&f, "part", rank as u64)?;
            w.attr_u64(&f, "parts", ranks as u64)?;
        }
        let n = cells.len();
        let xy: Vec<f64> = cells
            .iter()
            .flat_map(|c| c.corners.iter().flat_map(|p| [p[0], p[1]]))
            .collect();
        let quads: Vec<i64> = (0..4 * n as i64).collect();
        w.data(&f, "xy", &[4 * n, 2], &xy)?;
        w.data(&f, "quads", &[n, 4], &quads)?;
        let columns: [Vec<f64>; 8] = [
            cells.iter().map(|c| c.level as f64).collect(),
            cells.iter().map(|c| c.rho).collect(),
            cells.iter().map(|c| c.p).collect(),
            cells.iter().map(|c| c.e).collect(),
            cells.iter().map(|c| c.eps_p).collect(),
            cells.iter().map(|c| c.damage).collect(),
            cells.iter().map(|c| c.volume).collect(),
            cells.iter().map(|c| c.mass).collect(),
        ];
        for (name, v) in DUMP_FIELDS.iter().zip(&columns) {
            w.data(&f, name, &[n], v)?;
        }
        f.flush()
            .map_err(|e| h5err(tmp, format!("cannot flush: {e}")))
    })
}

/// The name of rank `rank`'s part of dump `n`: `fields_<n>.h5` for rank 0
/// (the whole dump on one rank), `fields_<n>.part<rank>.h5` for the others.
pub fn fields_part_name(n: usize, rank: usize) -> String {
    let whole = format!("fields_{n}.h5");
    if rank == 0 {
        return whole;
    }
    part_path(Path::new(&whole), rank)
        .to_string_lossy()
        .into_owned()
}

/// A field dump (or one rank's part of it) read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Fields {
    /// Time (µs).
    pub t: f64,
    /// Cycle.
    pub cycle: u64,
    /// Rank and rank count of a part (`(0, 1)` for a whole dump).
    pub part: (usize, usize),
    /// Each cell's four corners, counter-clockwise.
    pub corners: Vec<[[f64; 2]; 4]>,
    /// The columns of [`DUMP_FIELDS`], in that order, one value per cell.
    pub columns: Vec<Vec<f64>>,
}

/// Read a field dump written by [`write_fields`] or [`write_fields_part`].
pub fn read_fields(path: &Path) -> Result<Fields, VizError> {
    let f = open(path)?;
    let format = format_of(path, &f)?;
    if format != FIELDS_FORMAT {
        return Err(h5err(path, format!("a {format} file, not a field dump")));
    }
    let r = R { path };
    let part = match (r.attr_u64(&f, "part"), r.attr_u64(&f, "parts")) {
        (Ok(p), Ok(n)) => (p as usize, n as usize),
        _ => (0, 1),
    };
    let xy: Vec<f64> = r.data(&f, "xy")?;
    let columns = DUMP_FIELDS
        .iter()
        .map(|name| r.data::<f64>(&f, name))
        .collect::<Result<Vec<_>, _>>()?;
    let n = columns.first().map_or(0, Vec::len);
    if xy.len() != 8 * n || columns.iter().any(|c| c.len() != n) {
        return Err(h5err(
            path,
            format!("{n} cells but {} corner coordinates", xy.len()),
        ));
    }
    let corners = xy
        .chunks_exact(8)
        .map(|q| [[q[0], q[1]], [q[2], q[3]], [q[4], q[5]], [q[6], q[7]]])
        .collect();
    Ok(Fields {
        t: r.attr_f64(&f, "t")?,
        cycle: r.attr_u64(&f, "cycle")?,
        part,
        corners,
        columns,
    })
}

/// One file of a dump: its name (relative to the XDMF) and leaf cells.
#[derive(Clone, Debug, PartialEq)]
pub struct DumpPart {
    /// File name beside the XDMF.
    pub file: String,
    /// Leaf cells in the file.
    pub cells: usize,
}

/// One dump of a series: its time and its files (one per rank).
#[derive(Clone, Debug, PartialEq)]
pub struct DumpEntry {
    /// Time (µs).
    pub t: f64,
    /// The files, in rank order.
    pub parts: Vec<DumpPart>,
}

/// The XDMF (version 3) text describing every dump as a temporal collection
/// of quadrilateral grids with cell data; a dump in several parts is a
/// spatial collection of one grid per part (ParaView reads both).
pub fn xdmf_text(entries: &[DumpEntry]) -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n");
    s.push_str("<Xdmf Version=\"3.0\">\n  <Domain>\n");
    s.push_str("    <Grid Name=\"spall\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
    for e in entries {
        let name = format!("t={:.6e}", e.t);
        let time = format!("<Time Value=\"{:.17e}\"/>", e.t);
        if let [part] = &e.parts[..] {
            let _ = writeln!(s, "      <Grid Name=\"{name}\" GridType=\"Uniform\">");
            let _ = writeln!(s, "        {time}");
            xdmf_grid_body(&mut s, part, "        ");
            s.push_str("      </Grid>\n");
        } else {
            let _ = writeln!(
                s,
                "      <Grid Name=\"{name}\" GridType=\"Collection\" CollectionType=\"Spatial\">"
            );
            let _ = writeln!(s, "        {time}");
            for (r, part) in e.parts.iter().enumerate() {
                let _ = writeln!(s, "        <Grid Name=\"rank {r}\" GridType=\"Uniform\">");
                xdmf_grid_body(&mut s, part, "          ");
                s.push_str("        </Grid>\n");
            }
            s.push_str("      </Grid>\n");
        }
    }
    s.push_str("    </Grid>\n  </Domain>\n</Xdmf>\n");
    s
}

/// The topology, geometry and attributes of one part's grid, indented.
fn xdmf_grid_body(s: &mut String, part: &DumpPart, ind: &str) {
    let (n, file) = (part.cells, &part.file);
    let _ = writeln!(
        s,
        "{ind}<Topology TopologyType=\"Quadrilateral\" NumberOfElements=\"{n}\">\n{ind}  <DataItem Dimensions=\"{n} 4\" NumberType=\"Int\" Precision=\"8\" Format=\"HDF\">{file}:/quads</DataItem>\n{ind}</Topology>"
    );
    let _ = writeln!(
        s,
        "{ind}<Geometry GeometryType=\"XY\">\n{ind}  <DataItem Dimensions=\"{} 2\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/xy</DataItem>\n{ind}</Geometry>",
        4 * n
    );
    for f in DUMP_FIELDS {
        let _ = writeln!(
            s,
            "{ind}<Attribute Name=\"{f}\" AttributeType=\"Scalar\" Center=\"Cell\">\n{ind}  <DataItem Dimensions=\"{n}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/{f}</DataItem>\n{ind}</Attribute>"
        );
    }
}

/// Write `fields.xdmf` (atomically) for the dumps so far.
pub fn write_xdmf(path: &Path, entries: &[DumpEntry]) -> Result<(), VizError> {
    atomic(path, |tmp| {
        std::fs::write(tmp, xdmf_text(entries)).map_err(|source| VizError::Io {
            path: tmp.to_path_buf(),
            source,
        })
    })
}

/// The `title` of a resolved scene's text ("?" without one).
fn scene_title(scene: &str) -> &str {
    scene
        .lines()
        .find_map(|l| l.trim().strip_prefix("title = "))
        .unwrap_or("?")
}

/// A human-readable summary of a checkpoint or a field dump (`spall inspect`).
pub fn describe(path: &Path) -> Result<String, VizError> {
    let f = open(path)?;
    let format = format_of(path, &f)?;
    let r = R { path };
    let mut s = String::new();
    match format.as_str() {
        CHECKPOINT_FORMAT => {
            let c = read_checkpoint(path)?;
            let st = &c.state;
            let title = scene_title(&c.scene);
            let _ = writeln!(
                s,
                "{}: spall checkpoint (format {FORMAT_VERSION}, written by spall {})",
                path.display(),
                c.spall_version
            );
            let _ = writeln!(s, "scene: {title}");
            let _ = writeln!(
                s,
                "t = {:.6e} us, cycle {}, next dt {:.4e} us",
                st.t, st.cycle, st.dt_next
            );
            let _ = writeln!(s, "levels: {} (ratio {})", st.levels.len(), st.ratio);
            if let Ok(parts) = r.attr_u64(&f, "parts") {
                let _ = writeln!(
                    s,
                    "written by {parts} ranks: this file and {}",
                    (1..parts)
                        .map(|k| part_path(path, k as usize).display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            for (l, lv) in st.levels.iter().enumerate() {
                let cells: i64 = lv.boxes.iter().map(|b| b.len(0) * b.len(1)).sum();
                let _ = writeln!(s, "  level {l}: {} patches, {cells} cells", lv.boxes.len());
            }
            let mut fields: Vec<String> = NODE_ARRAYS.iter().map(|n| format!("node_{n}")).collect();
            fields.extend(CELL_ARRAYS.iter().map(|n| format!("cell_{n}")));
            if st
                .levels
                .first()
                .and_then(|l| l.patches.first())
                .is_some_and(|p| !p.strength.is_empty())
            {
                fields.extend(STRENGTH_ARRAYS.iter().map(|n| format!("strength_{n}")));
            }
            fields.push("material".into());
            let _ = writeln!(s, "fields per patch: {}", fields.join(", "));
            let ind: Vec<String> = st
                .indicators
                .iter()
                .map(|i| format!("{} > {}", i.field, i.threshold))
                .collect();
            let _ = writeln!(
                s,
                "steering: regridding {}, indicators [{}]",
                if st.regridding { "on" } else { "off" },
                ind.join(", ")
            );
            if let Some(a) = st.ale {
                let _ = writeln!(
                    s,
                    "ALE: advection {}, {} remaps ({} short of their targets), kinetic energy dissipated {:.4e} (not returned {:.4e}), in through open faces: mass {:.4e}, energy {:.4e}",
                    if a.advection { "on" } else { "off" },
                    a.remaps,
                    a.unreached,
                    a.kinetic_dissipated,
                    a.kinetic_lost,
                    a.inflow_mass,
                    a.inflow_energy
                );
            }
            let c = st.coarsening;
            if c.remaps > 0 {
                let _ = writeln!(
                    s,
                    "coarsening: {} remaps onto the interpolated fine mesh ({} short of it), {} cell updates, kinetic energy dissipated {:.4e}",
                    c.remaps, c.unreached, c.cell_updates, c.kinetic_dissipated
                );
            }
            let _ = writeln!(
                s,
                "energy: initial {:.6e}, boundary work {:.6e}; cell updates {}",
                st.initial_energy, st.boundary_work, st.zone_cycles
            );
        }
        FIELDS_FORMAT => {
            let dump = read_fields(path)?;
            // The first column is the level.
            let levels = &dump.columns[0];
            let nlev = levels.iter().fold(0.0f64, |a, &b| a.max(b)) as usize + 1;
            let mut per = vec![0usize; if levels.is_empty() { 0 } else { nlev }];
            for l in levels {
                per[*l as usize] += 1;
            }
            let _ = writeln!(s, "{}: spall field dump", path.display());
            if let (part, parts @ 2..) = dump.part {
                let _ = writeln!(
                    s,
                    "part {part} of {parts} (the leaf cells rank {part} owns)"
                );
            }
            let _ = writeln!(s, "t = {:.6e} us, cycle {}", dump.t, dump.cycle);
            let _ = writeln!(s, "leaf cells: {} (per level {:?})", levels.len(), per);
            let _ = writeln!(s, "fields: xy, quads, {}", DUMP_FIELDS.join(", "));
        }
        hex::CHECKPOINT3_FORMAT => {
            let c = hex::read_checkpoint3(path)?;
            let st = &c.state;
            let title = scene_title(&c.scene);
            let _ = writeln!(
                s,
                "{}: spall 3D checkpoint (format {}, written by spall {})",
                path.display(),
                hex::CHECKPOINT3_VERSION,
                c.spall_version
            );
            let _ = writeln!(s, "scene: {title}");
            let _ = writeln!(
                s,
                "t = {:.6e} us, cycle {}, next dt {:.4e} us",
                st.t, st.cycle, st.dt_next
            );
            let [nx, ny, nz] = st.cells;
            let _ = writeln!(s, "block: {nx} x {ny} x {nz} hexahedra, one level");
            let _ = writeln!(
                s,
                "energy: initial {:.6e}, boundary work {:.6e}; cell updates {}",
                st.initial_energy, st.boundary_work, st.zone_cycles
            );
        }
        hex::FIELDS3_FORMAT => {
            let dump = hex::read_fields3(path)?;
            let _ = writeln!(s, "{}: spall 3D field dump", path.display());
            let _ = writeln!(s, "t = {:.6e} us, cycle {}", dump.t, dump.cycle);
            let _ = writeln!(
                s,
                "hexahedra: {} ({} nodes)",
                dump.hexes.len(),
                dump.xyz.len()
            );
            let _ = writeln!(s, "fields: xyz, uvw, hexes, {}", DUMP_FIELDS.join(", "));
        }
        other => {
            let _ = writeln!(s, "{}: format {other}", path.display());
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use spall_solver::Simulation;

    const IMPACT: &str = include_str!("../../inputs/paper/impact_2d.toml");

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("spall-h5-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    fn amr_run(cycles: u64) -> Simulation {
        let mut sim = Simulation::from_text(IMPACT, &[]).expect("scene");
        while sim.cycle() < cycles {
            sim.step().expect("step");
        }
        sim
    }

    #[test]
    fn a_checkpoint_reads_back_to_the_same_state() {
        let d = dir("roundtrip");
        let sim = amr_run(10);
        let state = sim.run_state();
        assert!(state.levels.len() > 1);
        let path = d.join("checkpoint_10.h5");
        write_checkpoint(&path, &state, "title = \"x\"\n").expect("write");
        assert!(
            !crate::temporary(&path).exists(),
            "the temporary file was renamed"
        );
        let back = read_checkpoint(&path).expect("read");
        assert_eq!(back.state, state);
        assert_eq!(back.scene, "title = \"x\"\n");
        let text = describe(&path).expect("describe");
        assert!(text.contains("cycle 10"), "{text}");
        assert!(text.contains("levels: 3"), "{text}");
        assert!(text.contains("cell_density"), "{text}");
    }

    /// A state as rank `rank` of `ranks` holds it: the data of its patches
    /// only (patches dealt in turn), and the owners.
    fn share(state: &RunState, rank: usize, ranks: usize) -> (RunState, Vec<Vec<usize>>) {
        let owners: Vec<Vec<usize>> = state
            .levels
            .iter()
            .map(|l| (0..l.boxes.len()).map(|k| (k + 1) % ranks).collect())
            .collect();
        let mut mine = state.clone();
        for (l, lv) in mine.levels.iter_mut().enumerate() {
            for (k, p) in lv.patches.iter_mut().enumerate() {
                if owners[l][k] != rank {
                    *p = PatchData::default();
                }
            }
        }
        (mine, owners)
    }

    #[test]
    fn a_checkpoint_in_parts_reads_back_whole_or_by_rank_and_refuses_a_bad_part() {
        let d = dir("parts");
        let set = [
            "mesh.max_patch=2".to_string(),
            "amr.max_patch=4".to_string(),
        ];
        let run = |cycles: u64| {
            let mut sim = Simulation::from_text(IMPACT, &set).expect("scene");
            while sim.cycle() < cycles {
                sim.step().expect("step");
            }
            sim.run_state()
        };
        let state = run(6);
        assert!(
            state.levels.iter().all(|l| l.boxes.len() >= 3),
            "several patches a level"
        );
        let path = d.join("checkpoint_6.h5");
        // Three ranks: the parts first, the checkpoint proper last.
        for rank in [1, 2, 0] {
            let (mine, owners) = share(&state, rank, 3);
            write_checkpoint_part(&path, (rank, 3), &mine, "title = \"x\"\n", &owners)
                .expect("part");
        }
        for rank in [1, 2] {
            assert!(part_path(&path, rank).exists(), "part {rank}");
        }
        // Whole: the very state.
        assert_eq!(read_checkpoint(&path).expect("read").state, state);
        // By rank (here rank 2 of 3): its patches only, the others empty.
        let pick = |_l: usize, b: &[IBox<2>]| (0..b.len()).map(|k| (k + 1) % 3 == 2).collect();
        let got = read_checkpoint_selected(&path, &pick).expect("read");
        assert_eq!(got.state, share(&state, 2, 3).0);
        let text = describe(&path).expect("describe");
        assert!(text.contains("written by 3 ranks"), "{text}");
        // A part from another cycle is refused, named.
        let other = run(7);
        let (mine, owners) = share(&other, 1, 3);
        write_checkpoint_part(&path, (1, 3), &mine, "", &owners).expect("stale part");
        let e = read_checkpoint(&path).expect_err("stale").to_string();
        assert!(e.contains("part1.h5") && e.contains("stale"), "{e}");
        // A missing part is refused, named.
        std::fs::remove_file(part_path(&path, 1)).expect("remove");
        let e = read_checkpoint(&path).expect_err("missing").to_string();
        assert!(e.contains("part1.h5") && e.contains("no such file"), "{e}");
        // ... unless this rank needs nothing from it.
        let none_from_1 =
            |_l: usize, b: &[IBox<2>]| (0..b.len()).map(|k| (k + 1) % 3 != 1).collect();
        assert!(read_checkpoint_selected(&path, &none_from_1).is_ok());
        // A rank cannot write a patch it does not hold.
        let (mine, owners) = share(&state, 1, 3);
        let wrong: Vec<Vec<usize>> = owners
            .iter()
            .map(|o| o.iter().map(|_| 1).collect())
            .collect();
        assert!(write_checkpoint_part(&path, (1, 3), &mine, "", &wrong).is_err());
    }

    #[test]
    fn an_ale_checkpoint_keeps_its_remap_tallies() {
        let d = dir("ale");
        let text = include_str!("../../inputs/verify/impact_ale.toml");
        let set = ["mesh.cells=[4,12]".to_string()];
        let mut sim = Simulation::from_text(text, &set).expect("scene");
        for _ in 0..7 {
            sim.step().expect("step");
        }
        let state = sim.run_state();
        let tally = state.ale.expect("ALE tallies");
        assert_eq!(tally.remaps, 7);
        assert!(tally.kinetic_dissipated != 0.0);
        let path = d.join("checkpoint_7.h5");
        write_checkpoint(&path, &state, text).expect("write");
        let back = read_checkpoint(&path).expect("read");
        assert_eq!(back.state, state);
        let text = describe(&path).expect("describe");
        assert!(text.contains("ALE: advection on, 7 remaps"), "{text}");
    }

    #[test]
    fn a_checkpoint_keeps_the_coarsening_tallies() {
        let d = dir("coarsening");
        let set = ["amr.coarsen=\"remap\"".to_string()];
        let mut sim = Simulation::from_text(IMPACT, &set).expect("scene");
        for _ in 0..6 {
            sim.step().expect("step");
        }
        let state = sim.run_state();
        let n = state.coarsening.remaps;
        assert!(n > 0 && state.coarsening.cell_updates > 0);
        let path = d.join("checkpoint_6.h5");
        write_checkpoint(&path, &state, IMPACT).expect("write");
        let back = read_checkpoint(&path).expect("read");
        assert_eq!(back.state, state);
        let text = describe(&path).expect("describe");
        assert!(text.contains(&format!("coarsening: {n} remaps")), "{text}");
    }

    #[test]
    fn truncated_and_foreign_files_are_refused() {
        let d = dir("bad");
        let sim = amr_run(2);
        let good = d.join("checkpoint_2.h5");
        write_checkpoint(&good, &sim.run_state(), "").expect("write");
        let bytes = std::fs::read(&good).expect("read");
        let cut = d.join("cut.h5");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
        let e = read_checkpoint(&cut).expect_err("truncated").to_string();
        assert!(e.contains("cut.h5"), "{e}");
        let junk = d.join("junk.h5");
        std::fs::write(&junk, b"not hdf5 at all").expect("write");
        let e = read_checkpoint(&junk).expect_err("junk").to_string();
        assert!(e.contains("not a file spall wrote"), "{e}");
        let foreign = d.join("foreign.h5");
        {
            let f = hdf5::File::create(&foreign).expect("create");
            f.new_dataset::<f64>()
                .shape([3])
                .create("data")
                .expect("dataset");
        }
        let e = read_checkpoint(&foreign).expect_err("foreign").to_string();
        assert!(e.contains("no spall integrity record"), "{e}");
        // Sealed, it opens, and has no format attribute.
        crate::integrity::seal(&foreign).expect("seal");
        let e = read_checkpoint(&foreign).expect_err("foreign").to_string();
        assert!(e.contains("not one spall wrote"), "{e}");
        let dump = d.join("fields_0.h5");
        write_fields(&dump, 0.0, 0, &sim.cell_records()).expect("dump");
        let e = read_checkpoint(&dump).expect_err("a dump").to_string();
        assert!(e.contains("not a checkpoint"), "{e}");
        let e = read_checkpoint(&d.join("missing.h5"))
            .expect_err("missing")
            .to_string();
        assert!(e.contains("no such file"), "{e}");
    }

    /// An XDMF text parsed (it declares its DTD).
    pub(crate) fn parse_xdmf(text: &str) -> roxmltree::Document<'_> {
        let opts = roxmltree::ParsingOptions {
            allow_dtd: true,
            ..Default::default()
        };
        roxmltree::Document::parse_with_options(text, opts).expect("well-formed XML")
    }

    /// Every `DataItem` under `node` as (file, dataset, dimensions), each
    /// checked to name a dataset of those dimensions in a file in `dir`.
    pub(crate) fn data_items(
        node: roxmltree::Node<'_, '_>,
        dir: &Path,
    ) -> Vec<(String, String, Vec<usize>)> {
        node.descendants()
            .filter(|n| n.has_tag_name("DataItem"))
            .map(|item| {
                let dims: Vec<usize> = item
                    .attribute("Dimensions")
                    .expect("Dimensions")
                    .split_whitespace()
                    .map(|x| x.parse().expect("a number"))
                    .collect();
                let (file, data) = item
                    .text()
                    .expect("path")
                    .trim()
                    .split_once(":/")
                    .expect("file:/dataset");
                let f = hdf5::File::open(dir.join(file)).expect("the file exists");
                let ds = f.dataset(data).expect("the dataset exists");
                assert_eq!(ds.shape(), dims, "{file}:/{data}");
                (file.to_string(), data.to_string(), dims)
            })
            .collect()
    }

    #[test]
    fn the_xdmf_names_datasets_that_exist_with_its_shapes() {
        let d = dir("xdmf");
        let mut sim = amr_run(0);
        let mut entries = Vec::new();
        for k in 0..3 {
            let cells = sim.cell_records();
            let file = format!("fields_{k}.h5");
            write_fields(&d.join(&file), sim.time(), sim.cycle(), &cells).expect("dump");
            entries.push(DumpEntry {
                t: sim.time(),
                parts: vec![DumpPart {
                    file,
                    cells: cells.len(),
                }],
            });
            for _ in 0..5 {
                sim.step().expect("step");
            }
        }
        let xdmf = d.join("fields.xdmf");
        write_xdmf(&xdmf, &entries).expect("xdmf");
        let text = std::fs::read_to_string(&xdmf).expect("read");
        let doc = parse_xdmf(&text);
        let grids: Vec<_> = doc
            .descendants()
            .filter(|n| n.has_tag_name("Grid") && n.attribute("GridType") == Some("Uniform"))
            .collect();
        assert_eq!(grids.len(), 3);
        let checked = data_items(doc.root(), &d).len();
        assert_eq!(checked, 3 * (2 + DUMP_FIELDS.len()));
        // The quadrilaterals are the leaf cells: their corners enclose each
        // cell's volume (planar: area per unit depth).
        let f = hdf5::File::open(d.join("fields_2.h5")).expect("open");
        let xy: Vec<f64> = f.dataset("xy").and_then(|x| x.read_raw()).expect("xy");
        let vol: Vec<f64> = f
            .dataset("volume")
            .and_then(|x| x.read_raw())
            .expect("volume");
        for (k, v) in vol.iter().enumerate() {
            let q = &xy[8 * k..8 * k + 8];
            let area = 0.5
                * ((q[0] * q[3] - q[2] * q[1])
                    + (q[2] * q[5] - q[4] * q[3])
                    + (q[4] * q[7] - q[6] * q[5])
                    + (q[6] * q[1] - q[0] * q[7]));
            assert!(
                (area - v).abs() <= 1e-12 * v.abs().max(1e-30),
                "cell {k}: {area} vs {v}"
            );
        }
        let text = describe(&d.join("fields_2.h5")).expect("describe");
        assert!(text.contains("cycle 10"), "{text}");
    }

    /// A dump in parts (one per rank) is a spatial collection per time whose
    /// grids name each part's file and shapes; the parts hold the cells of
    /// the whole dump, once each.
    #[test]
    fn a_dump_in_parts_is_a_spatial_collection_of_its_files() {
        let d = dir("xdmf-parts");
        let sim = amr_run(5);
        let cells = sim.cell_records();
        // Three parts of uneven sizes, one empty (a rank may own no leaf).
        let cuts = [0, cells.len() / 3, cells.len() / 3, cells.len()];
        let mut parts = Vec::new();
        for r in 0..3 {
            let file = fields_part_name(0, r);
            let mine = &cells[cuts[r]..cuts[r + 1]];
            write_fields_part(&d.join(&file), sim.time(), sim.cycle(), (r, 3), mine).expect("part");
            parts.push(DumpPart {
                file,
                cells: mine.len(),
            });
        }
        assert_eq!(parts[1].file, "fields_0.part1.h5");
        let entries = [DumpEntry {
            t: sim.time(),
            parts,
        }];
        let text = xdmf_text(&entries);
        let doc = parse_xdmf(&text);
        let spatial: Vec<_> = doc
            .descendants()
            .filter(|n| n.attribute("CollectionType") == Some("Spatial"))
            .collect();
        assert_eq!(spatial.len(), 1);
        let grids: Vec<_> = spatial[0]
            .children()
            .filter(|n| n.has_tag_name("Grid"))
            .collect();
        assert_eq!(grids.len(), 3);
        assert!(spatial[0].children().any(|n| n.has_tag_name("Time")));
        let mut total = 0;
        for (r, g) in grids.iter().enumerate() {
            let topo = g
                .children()
                .find(|n| n.has_tag_name("Topology"))
                .expect("topology");
            let n: usize = topo
                .attribute("NumberOfElements")
                .and_then(|x| x.parse().ok())
                .expect("count");
            total += n;
            for (file, data, dims) in data_items(*g, &d) {
                assert_eq!(file, fields_part_name(0, r));
                assert_eq!(dims[0], if data == "xy" { 4 * n } else { n });
            }
        }
        assert_eq!(total, cells.len());
        // Each part reads back as the cells it was given.
        for r in 0..3 {
            let back = read_fields(&d.join(fields_part_name(0, r))).expect("read");
            let mine = &cells[cuts[r]..cuts[r + 1]];
            assert_eq!(back.part, (r, 3));
            assert_eq!(back.cycle, sim.cycle());
            assert!(back.corners.iter().eq(mine.iter().map(|c| &c.corners)));
            assert!(back.columns[1].iter().eq(mine.iter().map(|c| &c.rho)));
            assert!(back.columns[7].iter().eq(mine.iter().map(|c| &c.mass)));
        }
        let text = describe(&d.join("fields_0.part2.h5")).expect("describe");
        assert!(text.contains("part 2 of 3"), "{text}");
        let want = cells.len() - cells.len() / 3;
        assert!(text.contains(&format!("leaf cells: {want} ")), "{text}");
    }
}
