//! [`HexSimulation`]: a 3D scene (`geometry = "3d"`) run on one level of
//! hexahedral blocks ([`HexLevel`]: one block, or the box cut by
//! `mesh.max_patch`, the fields the same bit for bit), with the same step
//! control, retries, audits and
//! observations as the 2D [`super::Simulation`]: the paper's
//! predictor–corrector in 3D (`kernels::hex::lagrange`), Δt from the
//! stable limit with the growth factor, `dt_max` and the end time, a
//! faulted step redone from the last good state with a smaller Δt, the
//! energy audit against the work of pistons and loads, maxima, failure,
//! fragments and probes.
//!
//! With `[ale]` in Eulerian mode the level is remapped back onto its
//! initial mesh after every due step ([`HexLevel::remap`]).
//!
//! What is not here yet is refused by the scene's validation: finer levels
//! (AMR), ALE relaxation, annulus meshes and Rerun recordings. A 3D run becomes a hierarchy of
//! patches once the hierarchy is dimension-generic.

use super::{AleRun, EnergyAudit, RetryPolicy, TimeControl, Timers};
use crate::amr::hex_hierarchy::HexHierarchy;
use crate::amr::hex_level::{HexLevel, LevelFault, storage_index};
use crate::amr::remap::AleTally;
use crate::checkpoint::{HEX_CELL_ARRAYS, HEX_NODE_ARRAYS, HEX_STRESS_ARRAYS, HexState};
use crate::comm::{all_gather, any};
use crate::diagnostics::hex::{self as diag, CellRecord3, NodeRecord3};
use crate::diagnostics::{Energies, Maxima};
use crate::error::{CellLoc3, SolverError};
use crate::kernels::hex::geometry::hex_centroid;
use crate::kernels::hex::lagrange::{DtLimit3, Fault, Params};
use std::time::Instant;

/// What a 3D probe watches: a node or cell of the level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ProbeTarget3 {
    /// A node (columns `x,y,z,u,v,w`).
    Node([i64; 3]),
    /// A cell (columns `p,rho,eps_p,damage`).
    Cell([i64; 3]),
}

/// A named 3D probe.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe3 {
    /// Column prefix.
    pub name: String,
    /// Target.
    pub target: ProbeTarget3,
}

/// A 3D run: one level of blocks, its step control and its audits.
#[derive(Debug)]
pub struct HexSimulation {
    title: String,
    /// The levels: one, or a base level and finer ones
    /// (`amr::hex_hierarchy`).
    hier: HexHierarchy,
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
    /// The level whose cell `limit` names.
    limit_level: usize,
    initial_energy: f64,
    max_energy: f64,
    initial_mass: f64,
    zone_cycles: u64,
    retries: u64,
    timers: Timers,
    first_failure: Option<f64>,
    /// The remap's settings and tally, when the scene remaps.
    ale: Option<AleRun>,
}

impl HexSimulation {
    /// A run of `level` (its blocks built and initialised) with these step
    /// parameters, time controls and probes; the first step `dt0`. Checks
    /// the mesh (every corner Jacobian positive) and the initial state
    /// (finite pressure and sound speed).
    pub fn new(
        title: String,
        level: HexLevel,
        prm: Params,
        control: TimeControl,
        dt0: f64,
        probes: Vec<Probe3>,
    ) -> Result<Self, SolverError> {
        Self::with_levels(
            title,
            HexHierarchy::single(level),
            prm,
            control,
            dt0,
            probes,
        )
    }

    /// [`HexSimulation::new`] of a hierarchy of levels (its finer levels'
    /// fields set, the coarser ones synchronised): outputs read the base
    /// level, which every base step synchronises with the finer ones (eq.
    /// 21); the audits and maxima read the leaf cells.
    pub fn with_levels(
        title: String,
        hier: HexHierarchy,
        prm: Params,
        control: TimeControl,
        dt0: f64,
        probes: Vec<Probe3>,
    ) -> Result<Self, SolverError> {
        let fails = hier
            .levels()
            .iter()
            .any(|level| any(level.comm(), level.owned().any(|(_, b)| b.fails())));
        let mut sim = HexSimulation {
            title,
            fails,
            hier,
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
            limit_level: 0,
            initial_energy: 0.0,
            max_energy: 0.0,
            initial_mass: 0.0,
            zone_cycles: 0,
            retries: 0,
            timers: Timers::default(),
            first_failure: None,
            ale: None,
        };
        for l in 0..sim.hier.levels().len() {
            if let Err(f) = sim.hier.levels()[l].check_mesh() {
                return Err(sim.fault_error(l, f, 0.0));
            }
        }
        // The first cell in the level's storage order whose initial state
        // the equation of state does not take: (plane, row, cell), its
        // material, density and energy.
        let bad: Vec<BadCell> = sim
            .hier
            .levels()
            .iter()
            .flat_map(|level| level.owned())
            .filter_map(|(_, b)| {
                b.interior()
                    .find(|&(i, j, k)| {
                        let c = b.ext.cell(i, j, k);
                        !(b.cell.pressure[c].is_finite() && b.cell.sound_speed[c].is_finite())
                    })
                    .map(|(i, j, k)| {
                        let c = b.ext.cell(i, j, k);
                        let [gi, gj, gk] = b.global([i, j, k]).map(|v| v as i64);
                        let what = [b.cell.density[c], b.cell.energy[c]];
                        ([gk, gj, gi], (u64::from(b.material[c]), what))
                    })
            })
            .collect();
        let bad = if sim.hier.base().comm().size() == 1 {
            bad
        } else {
            all_gather(sim.hier.base().comm(), &bad)
        };
        if let Some(([k, j, i], (mat, [rho, e]))) = bad.into_iter().min_by_key(|(key, _)| *key) {
            return Err(SolverError::scene(
                format!("material[{mat}]"),
                format!(
                    "the initial state of cell ({i}, {j}, {k}) (density {rho}, energy {e}) is outside the equation of state's range"
                ),
            ));
        }
        let e = sim.energies();
        sim.initial_energy = e.total();
        sim.max_energy = e.total().abs();
        sim.initial_mass = sim.hier.total_mass();
        Ok(sim)
    }

    /// The run remapped as `ale` says (Eulerian mode): the level's blocks
    /// get their remap data (they must have been built with
    /// [`crate::kernels::hex::remap::ALE_GHOSTS`] ghost layers).
    pub fn with_ale(mut self, ale: AleRun) -> Self {
        self.hier.base_mut().prepare_ale();
        self.ale = Some(ale);
        self
    }

    /// What the remaps have done, when the scene remaps.
    pub fn ale(&self) -> Option<&AleTally> {
        self.ale.as_ref().map(|a| &a.tally)
    }

    /// The remap's settings and tally, when the scene remaps.
    pub fn ale_run(&self) -> Option<&AleRun> {
        self.ale.as_ref()
    }

    /// Remap now (paper §3, eq. 12–15, Eulerian): on failure the state
    /// after the last Lagrange step is kept and the error names the cell.
    pub fn remap_now(&mut self) -> Result<(), SolverError> {
        let started = Instant::now();
        let Some(ale) = self.ale.as_ref() else {
            return Err(SolverError::Steering("this run has no ALE".into()));
        };
        let params = ale.params;
        let parity = ale.tally.remaps % 2 == 1;
        let result = self.hier.base_mut().remap(&params, parity);
        self.timers.remap += started.elapsed();
        match result {
            Ok(o) => {
                if let Some(a) = self.ale.as_mut().map(|a| &mut a.tally) {
                    a.remaps += 1;
                    a.unreached += u64::from(!o.reached);
                    a.cell_updates += o.cell_updates;
                    a.kinetic_dissipated += o.kinetic_dissipated;
                    if !params.return_kinetic {
                        a.kinetic_lost += o.kinetic_dissipated;
                    }
                }
                Ok(())
            }
            Err(f) => Err(SolverError::Remap(Box::new(self.fault_error(
                0,
                f,
                self.hier.base().time(),
            )))),
        }
    }

    /// Remap if the scene's trigger says so after this cycle.
    fn maybe_remap(&mut self) -> Result<(), SolverError> {
        let Some(ale) = self.ale.as_ref() else {
            return Ok(());
        };
        if !ale.tally.advection || !ale.params.due(self.cycle, || 0.0) {
            return Ok(());
        }
        self.remap_now()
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
        let o = loop {
            match self.hier.step_or_restore(dt, &self.prm) {
                Ok(o) => break o,
                Err(f) => match self.retry.retry(dt, attempt, self.control.dt_min) {
                    Some(next) => {
                        attempt += 1;
                        self.retries += 1;
                        dt = next;
                    }
                    None => {
                        self.timers.lagrange += started.elapsed();
                        let t = self.hier.time() + dt;
                        return Err(self.fault_error(f.level, f.fault, t));
                    }
                },
            }
        };
        self.cycle += 1;
        self.dt_last = dt;
        self.limit = o.limit;
        self.limit_level = o.limiting_level;
        self.zone_cycles += o.cell_updates;
        self.dt_next = self.control.next_step(self.hier.time(), o.stable, dt);
        self.timers.lagrange += started.elapsed() - o.interlevel;
        self.timers.interlevel += o.interlevel;
        // ALE: back to the initial mesh when due (paper §3, eq. 12–15).
        self.maybe_remap()?;
        if self.fails && self.first_failure.is_none() && self.failed_cells() > 0 {
            self.first_failure = Some(self.hier.base().time());
        }
        Ok(())
    }

    /// Where cell `cell` of level `level` is at the last good state.
    fn loc(&self, level: usize, cell: [isize; 3]) -> CellLoc3 {
        let g = cell.map(|c| c as i64);
        let lv = &self.hier.levels()[level];
        let mine = lv.cell_at(g).map(|(b, _)| {
            let l: [isize; 3] = std::array::from_fn(|d| cell[d] - b.origin[d] as isize);
            let p = b
                .ext
                .cell_nodes(l[0], l[1], l[2])
                .map(|m| [0, 1, 2].map(|d| b.node.x[d][m]));
            hex_centroid(&p)
        });
        let centroid = lv.share(mine).unwrap_or([f64::NAN; 3]);
        CellLoc3 { cell: g, centroid }
    }

    fn fault_error(&self, level: usize, f: LevelFault, t: f64) -> SolverError {
        let (cell, what) = match f.fault {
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
            loc: self.loc(level, cell),
            t,
            what,
        }
    }

    fn collapse(&self, dt: f64) -> SolverError {
        SolverError::TimestepCollapse3 {
            loc: self.loc(self.limit_level, self.limit.cell),
            t: self.hier.base().time(),
            dt,
            dt_min: self.control.dt_min,
        }
    }

    /// Whether the run reached `t_end` (or `max_cycles`).
    pub fn finished(&self) -> bool {
        self.control.finished(self.hier.base().time(), self.cycle)
    }
    /// Whether the run ended by reaching `t_end`.
    pub fn reached_end(&self) -> bool {
        self.control.reached_end(self.hier.base().time())
    }
    /// Current time (µs).
    pub fn time(&self) -> f64 {
        self.hier.base().time()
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
    /// The levels (one, or a base level and its static finer levels).
    pub fn hierarchy(&self) -> &HexHierarchy {
        &self.hier
    }
    /// The base level of blocks (the only one without AMR).
    pub fn level(&self) -> &HexLevel {
        self.hier.base()
    }
    /// Cells of the level per direction.
    pub fn shape(&self) -> [usize; 3] {
        self.hier.base().domain.cells.shape().map(|n| n as usize)
    }
    /// Cells of the level.
    pub fn cells(&self) -> u64 {
        self.hier.base().num_cells()
    }
    /// Every cell update so far.
    pub fn zone_cycles(&self) -> u64 {
        self.zone_cycles
    }
    /// Steps redone with a smaller Δt.
    pub fn retries(&self) -> u64 {
        self.retries
    }
    /// Phase timers (Lagrange, remap, and with finer levels the interlevel
    /// operations).
    pub fn timers(&self) -> Timers {
        self.timers
    }

    /// Kinetic and internal energy now.
    pub fn energies(&self) -> Energies {
        let (kinetic, internal) = self.hier.energies();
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
            self.hier.boundary_work(),
            self.ale.as_ref().map_or(0.0, |a| a.tally.kinetic_lost),
        )
    }

    /// Total mass at t = 0 and now.
    pub fn masses(&self) -> (f64, f64) {
        (self.initial_mass, self.hier.total_mass())
    }

    /// Field maxima over the cells.
    pub fn maxima(&self) -> Maxima {
        if self.hier.levels().len() == 1 {
            return diag::maxima(self.hier.base());
        }
        // A covered cell holds its fine cells' volume-weighted means, so
        // the maxima over every level are those of the leaf cells; the
        // failed cells are counted on the leaves.
        let mut m = self
            .hier
            .levels()
            .iter()
            .map(diag::maxima)
            .reduce(|a, b| Maxima {
                eps_p: a.eps_p.max(b.eps_p),
                damage: a.damage.max(b.damage),
                pressure: a.pressure.max(b.pressure),
                density: a.density.max(b.density),
                failed_cells: 0,
            })
            .unwrap_or_default();
        let mut failed_cells = 0;
        self.hier.for_each_leaf(|b, c| {
            let d = b.stress.as_ref().map_or(0.0, |s| s.damage[c]);
            failed_cells += u64::from(crate::material::failure::failed(d));
        });
        m.failed_cells = failed_cells;
        m
    }

    /// Failed cells (D ≥ 1, eq. 11).
    pub fn failed_cells(&self) -> u64 {
        self.maxima().failed_cells
    }

    /// Face-connected bodies of unfailed cells.
    pub fn fragments(&self) -> u64 {
        diag::fragments(self.hier.base())
    }

    /// When the first cell failed (end of that step), if one has.
    pub fn first_failure_time(&self) -> Option<f64> {
        self.first_failure
    }

    /// The rows of `cells.csv`.
    pub fn cell_records(&self) -> Vec<CellRecord3> {
        diag::cell_records(self.hier.base())
    }

    /// The rows of `nodes.csv`.
    pub fn node_records(&self) -> Vec<NodeRecord3> {
        diag::node_records(self.hier.base())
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
        let mut out = Vec::new();
        for p in &self.probes {
            match p.target {
                ProbeTarget3::Node(g) => {
                    let mine = self.hier.base().node_at(g).map(|(b, m)| {
                        let (x, u) = (&b.node.x, &b.node.u);
                        [x[0][m], x[1][m], x[2][m], u[0][m], u[1][m], u[2][m]]
                    });
                    out.extend(self.hier.base().share(mine).unwrap_or([f64::NAN; 6]));
                }
                ProbeTarget3::Cell(g) => {
                    let mine = self.hier.base().cell_at(g).map(|(b, c)| {
                        let (eps, d) = b
                            .stress
                            .as_ref()
                            .map_or((0.0, 0.0), |s| (s.eps_p[c], s.damage[c]));
                        [b.cell.pressure[c], b.cell.density[c], eps, d]
                    });
                    out.extend(self.hier.base().share(mine).unwrap_or([f64::NAN; 4]));
                }
            }
        }
        out
    }
}

impl HexSimulation {
    /// The state that continues this run ([`HexSimulation::restore`]): the
    /// level's nodes' and cells' arrays in the level's storage order (x
    /// fastest; ghosts are refilled by the step), the clock and the audits'
    /// accumulators. The same whatever the blocks, so a run continues on
    /// another `mesh.max_patch`.
    pub fn run_state(&self) -> HexState {
        let [nx, ny, nz] = self.shape();
        let solid = any(
            self.hier.base().comm(),
            self.hier.base().owned().any(|(_, b)| b.stress.is_some()),
        );
        let node = transpose(self.hier.base().gather_nodes(|b, m| {
            let (x, u) = (&b.node.x, &b.node.u);
            [
                x[0][m],
                x[1][m],
                x[2][m],
                u[0][m],
                u[1][m],
                u[2][m],
                b.node_mass[m],
            ]
        }));
        let cell = transpose(self.hier.base().gather_cells(|b, c| {
            let q = &b.cell;
            [
                b.mass[c],
                q.volume[c],
                q.density[c],
                q.energy[c],
                q.pressure[c],
                q.sound_speed[c],
                b.failure_scale[c],
            ]
        }));
        let stress = if solid {
            transpose(self.hier.base().gather_cells(|b, c| {
                let s = b
                    .stress
                    .as_ref()
                    .expect("a solid level's blocks carry stress");
                [
                    s.s[0][c],
                    s.s[1][c],
                    s.s[2][c],
                    s.s[3][c],
                    s.s[4][c],
                    s.eps_p[c],
                    s.hardening[c],
                    s.damage[c],
                ]
            }))
        } else {
            Vec::new()
        };
        HexState {
            cells: [nx, ny, nz],
            ng: self.hier.base().ghosts(),
            t: self.hier.base().time(),
            cycle: self.cycle,
            t_end: self.control.t_end,
            dt_last: self.dt_last,
            dt_next: self.dt_next,
            limit: (self.limit.dt, self.limit.cell.map(|c| c as i64)),
            boundary_work: self.hier.base().boundary_work(),
            initial_energy: self.initial_energy,
            max_energy: self.max_energy,
            initial_mass: self.initial_mass,
            zone_cycles: self.zone_cycles,
            retries: self.retries,
            first_failure: self.first_failure,
            node,
            cell,
            stress,
            ale: self.ale.as_ref().map(|a| a.tally),
        }
    }

    /// Put `state` (from [`HexSimulation::run_state`] of a run of the same
    /// scene, on any blocks) into this freshly built run: it continues
    /// bit-identically. Each rank takes its blocks' part. The work of the
    /// faces so far goes to the first block (a sum of the blocks' shares
    /// continues it to round-off).
    pub fn restore(mut self, state: &HexState) -> Result<Self, SolverError> {
        if self.hier.levels().len() > 1 {
            return Err(SolverError::Restart(
                "the scene has finer levels ([amr]), and checkpoints of 3D AMR runs are not in this build".into(),
            ));
        }
        let shape = self.shape();
        let ng = self.hier.base().ghosts();
        if state.cells != shape || state.ng != ng {
            return Err(SolverError::Restart(format!(
                "the checkpoint holds a {:?} block with {} ghost layers, the scene a {:?} block with {}",
                state.cells, state.ng, shape, ng
            )));
        }
        let [nx, ny, nz] = shape;
        let ncell = nx * ny * nz;
        let nnode = (nx + 1) * (ny + 1) * (nz + 1);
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
        sized(&state.node, &HEX_NODE_ARRAYS, nnode, "node")?;
        sized(&state.cell, &HEX_CELL_ARRAYS, ncell, "cell")?;
        check_hex_values(state).map_err(SolverError::Restart)?;
        let solid = any(
            self.hier.base().comm(),
            self.hier.base().owned().any(|(_, b)| b.stress.is_some()),
        );
        if solid {
            sized(&state.stress, &HEX_STRESS_ARRAYS, ncell, "stress")?;
        } else if !state.stress.is_empty() {
            return Err(SolverError::Restart(
                "the checkpoint has stress, the scene's material none".into(),
            ));
        }
        let cells = self.hier.base().domain.cells;
        let cell_at = |g| storage_index(cells, false, g);
        let node_at = |g| storage_index(cells, true, g);
        let owned: Vec<usize> = self.hier.base().owned().map(|(k, _)| k).collect();
        for k in owned {
            let b = &mut self.hier.base_mut().blocks[k];
            for (i, j, kk) in b.owned_nodes() {
                let (m, g) = (b.ext.node(i, j, kk), node_at(b.global([i, j, kk])));
                for d in 0..3 {
                    b.node.x[d][m] = state.node[d][g];
                    b.node.u[d][m] = state.node[3 + d][g];
                }
                b.node_mass[m] = state.node[6][g];
            }
            for (i, j, kk) in b.interior() {
                let (m, g) = (b.ext.cell(i, j, kk), cell_at(b.global([i, j, kk])));
                let c = &mut b.cell;
                for (to, from) in [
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
                    to[m] = from[g];
                }
                if let Some(s) = b.stress.as_mut() {
                    let [s0, s1, s2, s3, s4] = &mut s.s;
                    let to = [
                        s0,
                        s1,
                        s2,
                        s3,
                        s4,
                        &mut s.eps_p,
                        &mut s.hardening,
                        &mut s.damage,
                    ];
                    for (to, from) in to.into_iter().zip(&state.stress) {
                        to[m] = from[g];
                    }
                }
            }
            b.boundary_work = if k == 0 { state.boundary_work } else { 0.0 };
        }
        self.hier.base_mut().set_time(state.t);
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
        match (self.ale.as_mut(), state.ale) {
            (Some(a), Some(t)) => a.tally = t,
            (None, None) => {}
            (Some(_), None) => {
                return Err(SolverError::Restart(
                    "the scene remaps ([ale]) but the checkpoint's run did not".into(),
                ));
            }
            (None, Some(_)) => {
                return Err(SolverError::Restart(
                    "the checkpoint's run remapped ([ale]) but the scene does not".into(),
                ));
            }
        }
        // The remaps changed the cell masses: the ghost layers' copies too.
        if self.hier.base().has_ale() {
            self.hier.base_mut().exchange_masses();
        }
        Ok(self)
    }
}

/// A cell whose initial state the equation of state does not take: its
/// (plane, row, cell) in the level, material, density and energy.
type BadCell = ([i64; 3], (u64, [f64; 2]));

/// The columns of rows of `N` values.
fn transpose<const N: usize>(rows: Vec<[f64; N]>) -> Vec<Vec<f64>> {
    (0..N)
        .map(|q| rows.iter().map(|r| r[q]).collect())
        .collect()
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
