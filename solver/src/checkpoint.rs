//! The state that continues a run: [`RunState`] is plain data (no I/O; the viz
//! crate writes it to HDF5). A run restored from it continues bit-identically:
//! it holds every persistent array of every patch (ghost layers included), the
//! hierarchy's boxes, the clock, the audits' accumulators, the boundary drives
//! and the steering state; everything else (links, constraints, masks) is
//! rebuilt from the boxes exactly as a regrid builds it.

use crate::SolverError;
use crate::boxes::IBox;
use crate::comm::Wire;
use crate::mesh::patch::Patch;

/// Version of the layout (bumped when a field is added or changes meaning).
pub const FORMAT_VERSION: u32 = 4;

/// Node arrays of a patch, in [`PatchData::node`] order.
pub const NODE_ARRAYS: [&str; 5] = ["x", "y", "u", "v", "mass"];
/// Cell arrays of a patch, in [`PatchData::cell`] order.
pub const CELL_ARRAYS: [&str; 7] = [
    "mass",
    "volume",
    "density",
    "energy",
    "pressure",
    "sound_speed",
    "volume_defect",
];
/// Strength arrays of a patch, in [`PatchData::strength`] order.
pub const STRENGTH_ARRAYS: [&str; 6] = [
    "stress_xx",
    "stress_yy",
    "stress_xy",
    "eps_p",
    "hardening",
    "damage",
];

/// One patch's persistent arrays (time level n, ghost layers included).
/// Empty (the default) for a patch whose data this process does not hold
/// (another rank's, in a distributed run's state).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PatchData {
    /// [`NODE_ARRAYS`].
    pub node: Vec<Vec<f64>>,
    /// [`CELL_ARRAYS`].
    pub cell: Vec<Vec<f64>>,
    /// [`STRENGTH_ARRAYS`] (empty without strength).
    pub strength: Vec<Vec<f64>>,
    /// Material index per cell.
    pub material: Vec<u16>,
}

impl PatchData {
    /// Whether this holds a patch's data (not the empty stand-in for a
    /// patch another rank holds).
    pub fn is_held(&self) -> bool {
        !self.node.is_empty()
    }
}

/// One level: its patch boxes (level index space) and their data, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelState {
    /// Patch boxes.
    pub boxes: Vec<IBox<2>>,
    /// Patch data, one per box.
    pub patches: Vec<PatchData>,
}

/// An AMR indicator's steering state.
#[derive(Clone, Debug, PartialEq)]
pub struct IndicatorState {
    /// Field name.
    pub field: String,
    /// Threshold.
    pub threshold: f64,
    /// ε₀ of eq. 22.
    pub epsilon: f64,
}

/// Everything needed to continue a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunState {
    /// Time (µs).
    pub t: f64,
    /// Completed cycles.
    pub cycle: u64,
    /// Last step (µs).
    pub dt_last: f64,
    /// Next step (µs).
    pub dt_next: f64,
    /// The stable step the last step found (µs).
    pub dt_stable: f64,
    /// The end time of the run that wrote the state (µs).
    pub t_end: f64,
    /// Energy at t = 0.
    pub initial_energy: f64,
    /// Largest |E| seen.
    pub max_energy: f64,
    /// Mass at t = 0.
    pub initial_mass: f64,
    /// Work done by the boundaries.
    pub boundary_work: f64,
    /// Work done across coarse–fine interfaces (diagnostic).
    pub interface_work: f64,
    /// Cell updates so far.
    pub zone_cycles: u64,
    /// Steps redone so far.
    pub retries: u64,
    /// Drive values of the velocity tables (NaN: none).
    pub drive: Vec<f64>,
    /// AMR indicators as steered.
    pub indicators: Vec<IndicatorState>,
    /// Whether periodic regridding runs.
    pub regridding: bool,
    /// Refinement ratio.
    pub ratio: i64,
    /// The levels.
    pub levels: Vec<LevelState>,
    /// ALE tallies, for a run with `[ale]` (the remap count also sets the
    /// order of the next remap's sweeps, so a restart continues bit for bit).
    pub ale: Option<AleTally>,
    /// When the first cell failed, if one has.
    pub first_failure: Option<f64>,
    /// What the coarsening remaps did so far.
    pub coarsening: crate::amr::integrate::CoarseningTally,
}

pub use crate::amr::integrate::CoarseningTally;
pub use crate::amr::remap::AleTally;

/// The persistent arrays of a patch.
pub fn capture(p: &Patch) -> PatchData {
    let (n, c) = (&p.node, &p.cell);
    let node = n.state().into_iter().chain([&n.mass]);
    let cell = c.state().into_iter().chain([&c.volume_defect]);
    PatchData {
        node: node.cloned().collect(),
        cell: cell.cloned().collect(),
        // Damage is written (as zeros) also where no material can fail, so
        // the layout does not depend on the physics.
        strength: c.strength.as_ref().map_or_else(Vec::new, |s| {
            let mut v: Vec<Vec<f64>> = s.state().into_iter().cloned().collect();
            for a in &mut v[s.carried_len()..] {
                *a = vec![0.0; c.mass.len()];
            }
            v
        }),
        material: c.material.clone(),
    }
}

/// Arrays in a message: their count, then each as its length and values.
fn encode_arrays<T: Wire>(arrays: &[Vec<T>], out: &mut Vec<u8>) {
    arrays.len().encode(out);
    for a in arrays {
        a.len().encode(out);
        a.iter().for_each(|v| v.encode(out));
    }
}

/// See [`encode_arrays`].
fn decode_arrays<T: Wire>(input: &mut &[u8]) -> Vec<Vec<T>> {
    let n = usize::decode(input);
    (0..n)
        .map(|_| {
            let len = usize::decode(input);
            (0..len).map(|_| T::decode(input)).collect()
        })
        .collect()
}

/// A patch's data travels from its owner to the rank that writes the
/// checkpoint.
impl Wire for PatchData {
    fn encode(&self, out: &mut Vec<u8>) {
        encode_arrays(&self.node, out);
        encode_arrays(&self.cell, out);
        encode_arrays(&self.strength, out);
        encode_arrays(std::slice::from_ref(&self.material), out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        Self {
            node: decode_arrays(input),
            cell: decode_arrays(input),
            strength: decode_arrays(input),
            material: decode_arrays(input).pop().unwrap_or_default(),
        }
    }
}

/// A checkpoint that does not fit the scene it is restored into.
pub fn mismatch(what: String) -> SolverError {
    SolverError::Restart(what)
}

fn put(dst: &mut [f64], src: &[f64], what: &str, at: &str) -> Result<(), SolverError> {
    if dst.len() != src.len() {
        return Err(mismatch(format!(
            "{at}: {what} has {} values, this scene's patch needs {}",
            src.len(),
            dst.len()
        )));
    }
    dst.copy_from_slice(src);
    Ok(())
}

/// The first value of `v` (at the indices `at`) that breaks `ok`, as a
/// message naming the array `what` and the index.
pub fn first_bad(
    v: &[f64],
    at: impl IntoIterator<Item = usize>,
    ok: impl Fn(f64) -> bool,
    what: &str,
    rule: &str,
) -> Result<(), String> {
    match at.into_iter().find(|&k| !ok(v[k])) {
        Some(k) => Err(format!("{what}[{k}] = {} ({what} must be {rule})", v[k])),
        None => Ok(()),
    }
}

/// Whether the restored patch `p` holds a state a step can take: finite
/// node positions and velocities, positive finite mass, volume and density
/// and finite energy, pressure, sound speed and stresses in its interior
/// cells, εp and damage ≥ 0, and material indices below
/// `materials` everywhere (they index the scene's material table).
fn check_patch(p: &Patch, materials: usize) -> Result<(), String> {
    let e = p.ext;
    let (nx, ny) = (e.nx as isize, e.ny as isize);
    let cells = || (0..ny).flat_map(move |j| (0..nx).map(move |i| e.cell(i, j)));
    let nodes = || (0..=ny).flat_map(move |j| (0..=nx).map(move |i| e.node(i, j)));
    let finite = |x: f64| x.is_finite();
    let positive = |x: f64| x > 0.0 && x.is_finite();
    let n = &p.node;
    for (v, name) in n.state().into_iter().zip(NODE_ARRAYS) {
        first_bad(v, nodes(), finite, name, "finite")?;
    }
    first_bad(
        &n.mass,
        nodes(),
        |m| m >= 0.0 && m.is_finite(),
        "node mass",
        ">= 0",
    )?;
    let c = &p.cell;
    for (k, (v, name)) in c.state().into_iter().zip(CELL_ARRAYS).enumerate() {
        // mass, volume and density positive; energy, pressure, sound speed finite.
        if k < 3 {
            first_bad(v, cells(), positive, name, "> 0 and finite")?;
        } else {
            first_bad(v, cells(), finite, name, "finite")?;
        }
    }
    if let Some(s) = &c.strength {
        for (v, name) in s.carried_state().zip(STRENGTH_ARRAYS) {
            let rule: (&dyn Fn(f64) -> bool, &str) = match name {
                // Damage passes 1 in the step a cell fails.
                "eps_p" | "hardening" | "damage" => {
                    (&|x: f64| x >= 0.0 && x.is_finite(), ">= 0 and finite")
                }
                _ => (&finite, "finite"),
            };
            first_bad(v, cells(), rule.0, name, rule.1)?;
        }
    }
    if let Some((k, m)) = c
        .material
        .iter()
        .enumerate()
        .find(|(_, m)| usize::from(**m) >= materials)
    {
        return Err(format!(
            "material[{k}] = {m}, but the scene has {materials} material(s)"
        ));
    }
    Ok(())
}

/// Put the arrays `d` back into patch `p` (built from the same scene over the
/// same box, whose scene has `materials` materials); `at` names the patch in
/// errors. Every value is checked before the patch is used: a checkpoint
/// damaged past its integrity record, or edited, is refused naming the
/// array and index, never stepped.
pub fn restore_patch(
    p: &mut Patch,
    d: &PatchData,
    materials: usize,
    at: &str,
) -> Result<(), SolverError> {
    if d.node.len() != NODE_ARRAYS.len() || d.cell.len() != CELL_ARRAYS.len() {
        return Err(mismatch(format!("{at}: incomplete patch data")));
    }
    let n = &mut p.node;
    let mut sources = d.node.iter().zip(NODE_ARRAYS);
    for (dst, (src, name)) in n.state_mut().into_iter().zip(sources.by_ref()) {
        put(dst, src, name, at)?;
    }
    for (dst, (src, name)) in [&mut n.mass].into_iter().zip(sources) {
        put(dst, src, name, at)?;
    }
    let c = &mut p.cell;
    for ((dst, src), name) in c.state_mut().into_iter().zip(&d.cell).zip(CELL_ARRAYS) {
        put(dst, src, name, at)?;
    }
    // The volume defect is allocated only where a finer level covers cells.
    let defect = &d.cell[6];
    if !(defect.is_empty() || defect.len() == c.mass.len()) {
        return Err(mismatch(format!(
            "{at}: volume_defect has {} values, this scene's patch needs 0 or {}",
            defect.len(),
            c.mass.len()
        )));
    }
    c.volume_defect.clone_from(defect);
    match (c.strength.as_mut(), d.strength.len()) {
        (Some(s), 6) => {
            let carried = s.carried_len();
            let arrays = s.carried_state_mut().zip(&d.strength);
            for ((dst, src), name) in arrays.zip(STRENGTH_ARRAYS) {
                put(dst, src, name, at)?;
            }
            // Damage not carried (no material of this scene can fail): the
            // file's must be the zeros such a run writes.
            for (src, name) in d.strength.iter().zip(STRENGTH_ARRAYS).skip(carried) {
                if let Some(k) = src.iter().position(|&x| x != 0.0) {
                    return Err(mismatch(format!(
                        "{at}: {name}[{k}] = {} in the checkpoint, but no material of this scene can fail",
                        src[k]
                    )));
                }
            }
        }
        (None, 0) => {}
        (Some(_), _) => {
            return Err(mismatch(format!(
                "{at}: the checkpoint has no strength fields but this scene's materials have strength"
            )));
        }
        (None, _) => {
            return Err(mismatch(format!(
                "{at}: the checkpoint has strength fields but this scene's materials have none"
            )));
        }
    }
    if c.material.len() != d.material.len() {
        return Err(mismatch(format!("{at}: material has the wrong length")));
    }
    c.material.copy_from_slice(&d.material);
    check_patch(p, materials).map_err(|e| mismatch(format!("{at}: {e}")))?;
    p.rebuild_runs();
    Ok(())
}

/// Node arrays of a 3D block's state, in [`HexState::node`] order.
pub const HEX_NODE_ARRAYS: [&str; 7] = ["x", "y", "z", "u", "v", "w", "mass"];
/// Cell arrays of a 3D block's state, in [`HexState::cell`] order.
pub const HEX_CELL_ARRAYS: [&str; 7] = [
    "mass",
    "volume",
    "density",
    "energy",
    "pressure",
    "sound_speed",
    "failure_scale",
];
/// Stress arrays of a 3D block's state (solids), in [`HexState::stress`]
/// order: the five deviator components, εp, the cached hardening, damage.
pub const HEX_STRESS_ARRAYS: [&str; 8] = [
    "s_xx",
    "s_yy",
    "s_xy",
    "s_yz",
    "s_zx",
    "eps_p",
    "hardening",
    "damage",
];

/// Everything needed to continue a 3D run (one block of hexahedra): the
/// block's persistent arrays at time level n over its owned nodes and
/// interior cells (x fastest; the step refills the ghosts), the
/// clock, the step control and the audits' accumulators. The faces, tables,
/// loads and materials come from the scene, which must be the one that
/// wrote the state.
#[derive(Clone, Debug, PartialEq)]
pub struct HexState {
    /// Interior cells per direction.
    pub cells: [usize; 3],
    /// Ghost layers.
    pub ng: usize,
    /// Time (µs).
    pub t: f64,
    /// Completed cycles.
    pub cycle: u64,
    /// The end time of the run that wrote it (µs).
    pub t_end: f64,
    /// Last step (µs).
    pub dt_last: f64,
    /// Next step (µs), fitted to that end time.
    pub dt_next: f64,
    /// The stable step the last step found and its cell.
    pub limit: (f64, [i64; 3]),
    /// Work of pistons and loads so far.
    pub boundary_work: f64,
    /// Total energy at t = 0.
    pub initial_energy: f64,
    /// Largest |total energy| the audits have seen.
    pub max_energy: f64,
    /// Mass at t = 0.
    pub initial_mass: f64,
    /// Cell updates so far.
    pub zone_cycles: u64,
    /// Steps redone with a smaller Δt.
    pub retries: u64,
    /// When the first cell failed.
    pub first_failure: Option<f64>,
    /// Node arrays, [`HEX_NODE_ARRAYS`].
    pub node: Vec<Vec<f64>>,
    /// Cell arrays, [`HEX_CELL_ARRAYS`].
    pub cell: Vec<Vec<f64>>,
    /// Stress arrays, [`HEX_STRESS_ARRAYS`] (empty for a fluid).
    pub stress: Vec<Vec<f64>>,
    /// ALE tallies, for a run with `[ale]` (the remap count also sets the
    /// order of the next remap's sweeps).
    pub ale: Option<AleTally>,
}
