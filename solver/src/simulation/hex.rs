//! [`HexSimulation`]: a 3D scene (`geometry = "3d"`) run on one block of
//! hexahedra, one level, with the same step control, retries, audits and
//! observations as the 2D [`super::Simulation`]: the paper's
//! predictor–corrector in 3D (`kernels::hex::lagrange`), Δt from the
//! stable limit with the growth factor, `dt_max` and the end time, a
//! faulted step redone from the last good state with a smaller Δt, the
//! energy audit against the work of pistons and loads, maxima, failure,
//! fragments and probes.
//!
//! What is not here yet is refused by the scene's validation: finer levels
//! (AMR), the ALE remap, annulus meshes and Rerun recordings. A 3D run becomes a hierarchy of
//! patches once the hierarchy is dimension-generic.

use super::{EnergyAudit, RetryPolicy, TimeControl, Timers};
use crate::checkpoint::{HEX_CELL_ARRAYS, HEX_NODE_ARRAYS, HEX_STRESS_ARRAYS, HexState};
use crate::diagnostics::hex::{self as diag, CellRecord3, NodeRecord3};
use crate::diagnostics::{Energies, Maxima};
use crate::error::{CellLoc3, SolverError};
use crate::kernels::hex::geometry::hex_centroid;
use crate::kernels::hex::lagrange::{Block, DtLimit3, Fault, Params};
use std::time::Instant;

/// What a 3D probe watches: a storage index of the block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ProbeTarget3 {
    /// A node (columns `x,y,z,u,v,w`).
    Node(usize),
    /// A cell (columns `p,rho,eps_p,damage`).
    Cell(usize),
}

/// A named 3D probe.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe3 {
    /// Column prefix.
    pub name: String,
    /// Target.
    pub target: ProbeTarget3,
}

/// A 3D run: one block, its step control and its audits.
#[derive(Debug)]
pub struct HexSimulation {
    title: String,
    block: Block,
    prm: Params,
    control: TimeControl,
    retry: RetryPolicy,
    probes: Vec<Probe3>,
    /// Whether the material has a failure model (for the first failure).
    fails: bool,
    cycle: u64,
    dt_last: f64,
    dt_next: f64,
    limit: DtLimit3,
    initial_energy: f64,
    max_energy: f64,
    initial_mass: f64,
    zone_cycles: u64,
    retries: u64,
    timers: Timers,
    first_failure: Option<f64>,
}

impl HexSimulation {
    /// A run of `block` (built and initialised) with these step parameters,
    /// time controls and probes; the first step `dt0`. Checks the mesh
    /// (every corner Jacobian positive) and the initial state (finite
    /// pressure and sound speed).
    pub fn new(
        title: String,
        block: Block,
        prm: Params,
        control: TimeControl,
        dt0: f64,
        probes: Vec<Probe3>,
    ) -> Result<Self, SolverError> {
        let mut sim = HexSimulation {
            title,
            fails: block.fails(),
            block,
            prm,
            control,
            retry: RetryPolicy::default(),
            probes,
            cycle: 0,
            dt_last: 0.0,
            dt_next: dt0,
            limit: DtLimit3 {
                dt: f64::INFINITY,
                cell: [0; 3],
            },
            initial_energy: 0.0,
            max_energy: 0.0,
            initial_mass: 0.0,
            zone_cycles: 0,
            retries: 0,
            timers: Timers::default(),
            first_failure: None,
        };
        if let Err(f) = sim.block.check_mesh() {
            return Err(sim.fault_error(f, 0.0));
        }
        let b = &sim.block;
        if let Some((i, j, k)) = b.interior().find(|&(i, j, k)| {
            let c = b.ext.cell(i, j, k);
            !(b.cell.pressure[c].is_finite() && b.cell.sound_speed[c].is_finite())
        }) {
            let c = b.ext.cell(i, j, k);
            return Err(SolverError::scene(
                format!("material[{}]", b.material[c]),
                format!(
                    "the initial state of cell ({i}, {j}, {k}) (density {}, energy {}) is outside the equation of state's range",
                    b.cell.density[c], b.cell.energy[c]
                ),
            ));
        }
        let e = sim.energies();
        sim.initial_energy = e.total();
        sim.max_energy = e.total().abs();
        sim.initial_mass = sim.block.total_mass();
        Ok(sim)
    }

    /// Advance one cycle (paper §3 steps 1–18 on the block); a faulted step
    /// is redone with a smaller Δt as the [`RetryPolicy`] says. On error the
    /// state is the last good one.
    pub fn step(&mut self) -> Result<(), SolverError> {
        let started = Instant::now();
        let mut dt = self.dt_next;
        if dt < self.control.dt_min && !self.finished() {
            return Err(self.collapse(dt));
        }
        let mut attempt = 0;
        let limit = loop {
            match self.block.step(dt, &self.prm) {
                Ok(limit) => break limit,
                Err(f) => match self.retry.retry(dt, attempt, self.control.dt_min) {
                    Some(next) => {
                        attempt += 1;
                        self.retries += 1;
                        dt = next;
                    }
                    None => {
                        self.timers.lagrange += started.elapsed();
                        return Err(self.fault_error(f, self.block.t + dt));
                    }
                },
            }
        };
        self.cycle += 1;
        self.dt_last = dt;
        self.limit = limit;
        self.zone_cycles += self.block.ext.interior_cells() as u64;
        self.dt_next = self.control.next_step(self.block.t, limit.dt, dt);
        if self.fails && self.first_failure.is_none() && self.failed_cells() > 0 {
            self.first_failure = Some(self.block.t);
        }
        self.timers.lagrange += started.elapsed();
        Ok(())
    }

    /// Where storage cell `cell` is at the last good state.
    fn loc(&self, cell: [isize; 3]) -> CellLoc3 {
        let b = &self.block;
        let p = b
            .ext
            .cell_nodes(cell[0], cell[1], cell[2])
            .map(|m| [0, 1, 2].map(|d| b.node.x[d][m]));
        CellLoc3 {
            cell: cell.map(|c| c as i64),
            centroid: hex_centroid(&p),
        }
    }

    fn fault_error(&self, f: Fault, t: f64) -> SolverError {
        let (cell, what) = match f {
            Fault::NegativeVolume { cell, volume } => (
                cell,
                format!("non-positive cell volume {volume:.6e}: the mesh tangled"),
            ),
            Fault::InvertedCorner {
                cell,
                corner,
                jacobian,
            } => (
                cell,
                format!("corner {corner} inverted (Jacobian {jacobian:.6e}): the mesh is tangled"),
            ),
            Fault::NonFinite {
                cell,
                energy,
                pressure,
            } => (
                cell,
                format!("non-finite state (energy {energy}, pressure {pressure})"),
            ),
        };
        SolverError::Cell3 {
            loc: self.loc(cell),
            t,
            what,
        }
    }

    fn collapse(&self, dt: f64) -> SolverError {
        SolverError::TimestepCollapse3 {
            loc: self.loc(self.limit.cell),
            t: self.block.t,
            dt,
            dt_min: self.control.dt_min,
        }
    }

    /// Whether the run reached `t_end` (or `max_cycles`).
    pub fn finished(&self) -> bool {
        self.control.finished(self.block.t, self.cycle)
    }
    /// Whether the run ended by reaching `t_end`.
    pub fn reached_end(&self) -> bool {
        self.control.reached_end(self.block.t)
    }
    /// Current time (µs).
    pub fn time(&self) -> f64 {
        self.block.t
    }
    /// Completed cycles.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }
    /// Last step taken (µs); before the first step, the step to be taken.
    pub fn dt(&self) -> f64 {
        if self.cycle == 0 {
            self.dt_next
        } else {
            self.dt_last
        }
    }
    /// The step the next cycle will take.
    pub fn dt_next(&self) -> f64 {
        self.dt_next
    }
    /// End time.
    pub fn t_end(&self) -> f64 {
        self.control.t_end
    }
    /// Scene title.
    pub fn title(&self) -> &str {
        &self.title
    }
    /// The block.
    pub fn block(&self) -> &Block {
        &self.block
    }
    /// Cells of the block.
    pub fn cells(&self) -> u64 {
        self.block.ext.interior_cells() as u64
    }
    /// Every cell update so far.
    pub fn zone_cycles(&self) -> u64 {
        self.zone_cycles
    }
    /// Steps redone with a smaller Δt.
    pub fn retries(&self) -> u64 {
        self.retries
    }
    /// Phase timers (a block has only the Lagrange phase).
    pub fn timers(&self) -> Timers {
        self.timers
    }

    /// Kinetic and internal energy now.
    pub fn energies(&self) -> Energies {
        let (kinetic, internal) = self.block.energies();
        Energies { kinetic, internal }
    }

    /// The energy audit now; also records the largest total seen (call it
    /// at points that do not depend on the wall clock, as in 2D).
    pub fn audit_energy(&mut self) -> EnergyAudit {
        let audit = self.energy_audit();
        self.max_energy = self.max_energy.max(audit.now.total().abs());
        audit
    }

    /// The energy audit now, without recording: |E − E₀ − W| over the
    /// larger of |E₀| and the largest |E| seen.
    pub fn energy_audit(&self) -> EnergyAudit {
        EnergyAudit::new(
            self.initial_energy,
            self.max_energy,
            self.energies(),
            self.block.boundary_work,
            0.0,
        )
    }

    /// Total mass at t = 0 and now.
    pub fn masses(&self) -> (f64, f64) {
        (self.initial_mass, self.block.total_mass())
    }

    /// Field maxima over the cells.
    pub fn maxima(&self) -> Maxima {
        diag::maxima(&self.block)
    }

    /// Failed cells (D ≥ 1, eq. 11).
    pub fn failed_cells(&self) -> u64 {
        self.maxima().failed_cells
    }

    /// Face-connected bodies of unfailed cells.
    pub fn fragments(&self) -> u64 {
        diag::fragments(&self.block)
    }

    /// When the first cell failed (end of that step), if one has.
    pub fn first_failure_time(&self) -> Option<f64> {
        self.first_failure
    }

    /// The rows of `cells.csv`.
    pub fn cell_records(&self) -> Vec<CellRecord3> {
        diag::cell_records(&self.block)
    }

    /// The rows of `nodes.csv`.
    pub fn node_records(&self) -> Vec<NodeRecord3> {
        diag::node_records(&self.block)
    }

    /// Names of the probe columns of the history, in order.
    pub fn probe_columns(&self) -> Vec<String> {
        let mut cols = Vec::new();
        for p in &self.probes {
            let q: &[&str] = match p.target {
                ProbeTarget3::Node(_) => &["x", "y", "z", "u", "v", "w"],
                ProbeTarget3::Cell(_) => &["p", "rho", "eps_p", "damage"],
            };
            cols.extend(q.iter().map(|s| format!("{}.{s}", p.name)));
        }
        cols
    }

    /// Probe values now, in the order of [`HexSimulation::probe_columns`].
    pub fn probe_values(&self) -> Vec<f64> {
        let b = &self.block;
        let mut out = Vec::new();
        for p in &self.probes {
            match p.target {
                ProbeTarget3::Node(m) => {
                    out.extend((0..3).map(|d| b.node.x[d][m]));
                    out.extend((0..3).map(|d| b.node.u[d][m]));
                }
                ProbeTarget3::Cell(c) => {
                    let (eps, d) = b
                        .stress
                        .as_ref()
                        .map_or((0.0, 0.0), |s| (s.eps_p[c], s.damage[c]));
                    out.extend([b.cell.pressure[c], b.cell.density[c], eps, d]);
                }
            }
        }
        out
    }
}

impl HexSimulation {
    /// The state that continues this run ([`HexSimulation::restore`]): the
    /// owned nodes' and interior cells' arrays (ghosts are refilled by the
    /// step), the clock and the audits' accumulators.
    pub fn run_state(&self) -> HexState {
        let b = &self.block;
        let nodes: Vec<usize> = b
            .owned_nodes()
            .map(|(i, j, k)| b.ext.node(i, j, k))
            .collect();
        let cells: Vec<usize> = b.interior().map(|(i, j, k)| b.ext.cell(i, j, k)).collect();
        let pick = |v: &[f64], at: &[usize]| -> Vec<f64> { at.iter().map(|&m| v[m]).collect() };
        let mut node: Vec<Vec<f64>> = b.node.x.iter().map(|v| pick(v, &nodes)).collect();
        node.extend(b.node.u.iter().map(|v| pick(v, &nodes)));
        node.push(pick(&b.node_mass, &nodes));
        let c = &b.cell;
        let cell = [
            &b.mass,
            &c.volume,
            &c.density,
            &c.energy,
            &c.pressure,
            &c.sound_speed,
            &b.failure_scale,
        ]
        .map(|v| pick(v, &cells))
        .to_vec();
        let stress = b.stress.as_ref().map_or(Vec::new(), |s| {
            let mut v: Vec<Vec<f64>> = s.s.iter().map(|a| pick(a, &cells)).collect();
            v.extend([&s.eps_p, &s.hardening, &s.damage].map(|a| pick(a, &cells)));
            v
        });
        HexState {
            cells: [b.ext.nx, b.ext.ny, b.ext.nz],
            ng: b.ext.ng,
            t: b.t,
            cycle: self.cycle,
            t_end: self.control.t_end,
            dt_last: self.dt_last,
            dt_next: self.dt_next,
            limit: (self.limit.dt, self.limit.cell.map(|c| c as i64)),
            boundary_work: b.boundary_work,
            initial_energy: self.initial_energy,
            max_energy: self.max_energy,
            initial_mass: self.initial_mass,
            zone_cycles: self.zone_cycles,
            retries: self.retries,
            first_failure: self.first_failure,
            node,
            cell,
            stress,
        }
    }

    /// Put `state` (from [`HexSimulation::run_state`] of a run of the same
    /// scene) into this freshly built run: it continues bit-identically.
    pub fn restore(mut self, state: &HexState) -> Result<Self, SolverError> {
        let b = &mut self.block;
        if state.cells != [b.ext.nx, b.ext.ny, b.ext.nz] || state.ng != b.ext.ng {
            return Err(SolverError::Restart(format!(
                "the checkpoint holds a {:?} block with {} ghost layers, the scene a {:?} block with {}",
                state.cells,
                state.ng,
                [b.ext.nx, b.ext.ny, b.ext.nz],
                b.ext.ng
            )));
        }
        let nodes: Vec<usize> = b
            .owned_nodes()
            .map(|(i, j, k)| b.ext.node(i, j, k))
            .collect();
        let cells: Vec<usize> = b.interior().map(|(i, j, k)| b.ext.cell(i, j, k)).collect();
        let sized = |arrays: &[Vec<f64>], names: &[&str], len: usize, what: &str| {
            if arrays.len() != names.len() {
                return Err(SolverError::Restart(format!(
                    "{} {what} arrays, not {}",
                    arrays.len(),
                    names.len()
                )));
            }
            match arrays.iter().zip(names).find(|(a, _)| a.len() != len) {
                Some((a, n)) => Err(SolverError::Restart(format!(
                    "{what} array {n} has {} values, not {len}",
                    a.len()
                ))),
                None => Ok(()),
            }
        };
        sized(&state.node, &HEX_NODE_ARRAYS, nodes.len(), "node")?;
        sized(&state.cell, &HEX_CELL_ARRAYS, cells.len(), "cell")?;
        check_hex_values(state).map_err(SolverError::Restart)?;
        let put = |v: &mut [f64], at: &[usize], from: &[f64]| {
            for (&m, &x) in at.iter().zip(from) {
                v[m] = x;
            }
        };
        match b.stress.as_mut() {
            Some(s) => {
                sized(&state.stress, &HEX_STRESS_ARRAYS, cells.len(), "stress")?;
                for d in 0..5 {
                    put(&mut s.s[d], &cells, &state.stress[d]);
                }
                put(&mut s.eps_p, &cells, &state.stress[5]);
                put(&mut s.hardening, &cells, &state.stress[6]);
                put(&mut s.damage, &cells, &state.stress[7]);
            }
            None if !state.stress.is_empty() => {
                return Err(SolverError::Restart(
                    "the checkpoint has stress, the scene's material none".into(),
                ));
            }
            None => {}
        }
        for d in 0..3 {
            put(&mut b.node.x[d], &nodes, &state.node[d]);
            put(&mut b.node.u[d], &nodes, &state.node[3 + d]);
        }
        put(&mut b.node_mass, &nodes, &state.node[6]);
        let c = &mut b.cell;
        for (v, from) in [
            &mut b.mass,
            &mut c.volume,
            &mut c.density,
            &mut c.energy,
            &mut c.pressure,
            &mut c.sound_speed,
            &mut b.failure_scale,
        ]
        .into_iter()
        .zip(&state.cell)
        {
            put(v, &cells, from);
        }
        b.t = state.t;
        b.boundary_work = state.boundary_work;
        self.cycle = state.cycle;
        self.dt_last = state.dt_last;
        self.dt_next = if state.t_end == self.control.t_end || state.cycle == 0 {
            state.dt_next.min(self.control.t_end - state.t)
        } else {
            // A continuation to another end time: the next step is fitted to it.
            self.control
                .next_step(state.t, state.limit.0, state.dt_last)
        };
        self.limit = DtLimit3 {
            dt: state.limit.0,
            cell: state.limit.1.map(|c| c as isize),
        };
        self.initial_energy = state.initial_energy;
        self.max_energy = state.max_energy;
        self.initial_mass = state.initial_mass;
        self.zone_cycles = state.zone_cycles;
        self.retries = state.retries;
        self.first_failure = state.first_failure;
        Ok(self)
    }
}

/// Whether the arrays and clock of a 3D state are ones a step can take:
/// finite positions and velocities, node masses ≥ 0, positive finite cell
/// mass, volume, density and failure scale, finite energy, pressure, sound
/// speed and stresses, εp, hardening and damage ≥ 0, a finite
/// time ≥ 0 and steps ≥ 0. A damaged or edited file is refused naming the
/// array and index, never stepped.
fn check_hex_values(state: &HexState) -> Result<(), String> {
    use crate::checkpoint::first_bad;
    let finite = |x: f64| x.is_finite();
    let positive = |x: f64| x > 0.0 && x.is_finite();
    let non_negative = |x: f64| x >= 0.0 && x.is_finite();
    for (v, name) in state.node.iter().zip(HEX_NODE_ARRAYS) {
        let (ok, rule): (&dyn Fn(f64) -> bool, _) = if name == "mass" {
            (&non_negative, ">= 0 and finite")
        } else {
            (&finite, "finite")
        };
        first_bad(v, 0..v.len(), ok, name, rule)?;
    }
    for (v, name) in state.cell.iter().zip(HEX_CELL_ARRAYS) {
        let (ok, rule): (&dyn Fn(f64) -> bool, _) = match name {
            "mass" | "volume" | "density" | "failure_scale" => (&positive, "> 0 and finite"),
            _ => (&finite, "finite"),
        };
        first_bad(v, 0..v.len(), ok, name, rule)?;
    }
    for (v, name) in state.stress.iter().zip(HEX_STRESS_ARRAYS) {
        let (ok, rule): (&dyn Fn(f64) -> bool, _) = match name {
            // Damage passes 1 in the step a cell fails.
            "eps_p" | "hardening" | "damage" => (&non_negative, ">= 0 and finite"),
            _ => (&finite, "finite"),
        };
        first_bad(v, 0..v.len(), ok, name, rule)?;
    }
    let clock = [
        ("t", state.t),
        ("dt_last", state.dt_last),
        ("dt_next", state.dt_next),
    ];
    if let Some((what, v)) = clock.iter().find(|(_, v)| !non_negative(*v)) {
        return Err(format!(
            "{what} = {v} in the checkpoint is not a time a run continues from"
        ));
    }
    let sums = [
        ("initial_energy", state.initial_energy),
        ("max_energy", state.max_energy),
        ("initial_mass", state.initial_mass),
        ("boundary_work", state.boundary_work),
    ];
    if let Some((what, v)) = sums.iter().find(|(_, v)| !v.is_finite()) {
        return Err(format!("{what} = {v} in the checkpoint is not a number"));
    }
    Ok(())
}
