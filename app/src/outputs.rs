//! The files a run writes while it steps: `history.csv` rows
//! every `history_every` cycles, `checkpoint_<cycle>.h5` every
//! `checkpoint_every` µs (and on the `checkpoint` command), `fields_<n>.h5`
//! every `fields_every` µs with `fields.xdmf` rewritten after each dump.
//!
//! On a distributed run every rank keeps the same schedules and takes part
//! in gathering what a file holds (the history row's sums, the Rerun frame's
//! cells); rank 0 writes, except checkpoints and field dumps, of which every
//! rank writes its part in parallel. Whether a write failed reaches every rank
//! ([`spall_solver::comm::first_error`]), so all stop at the same step.

use crate::steer::Observer;
use spall_solver::comm::{Comm, all_gather, first_error};
use spall_solver::{Scene, Simulation};
use spall_viz::h5::{
    DumpEntry, DumpPart, fields_part_name, write_checkpoint, write_checkpoint_part,
    write_fields_part, write_xdmf,
};
use spall_viz::plots::{PlotSeries, write_plots};
use spall_viz::record::Recorder;
use spall_viz::{HistoryRow, HistoryWriter};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A periodic schedule in simulated time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Every {
    every: f64,
    next: f64,
}

impl Every {
    /// The first due time strictly after `t`.
    pub(crate) fn after(every: f64, t: f64) -> Self {
        let k = (t / every * (1.0 + 1e-12)).floor() + 1.0;
        Every {
            every,
            next: k * every,
        }
    }

    /// Whether a file is due at `t`; advances the schedule past `t`.
    pub(crate) fn due(&mut self, t: f64) -> bool {
        if t < self.next * (1.0 - 1e-12) {
            return false;
        }
        *self = Every::after(self.every, t);
        true
    }
}

/// The run's output files.
pub struct Outputs {
    out: PathBuf,
    comm: Arc<dyn Comm>,
    /// `history.csv` (rank 0's; the other ranks write nothing).
    history: Option<HistoryWriter>,
    history_every: u64,
    scene_toml: String,
    checkpoints: Option<Every>,
    fields: Option<Every>,
    dumps: Vec<DumpEntry>,
    /// Time spent writing files.
    pub io_time: Duration,
    /// Largest number of cells seen.
    pub max_cells: u64,
    /// Checkpoints written (paths).
    pub written: Vec<PathBuf>,
    /// What the end-of-run plots draw.
    series: PlotSeries,
    /// The Rerun recording (rank 0's) and its frame schedule (every rank's).
    recorder: Option<Recorder>,
    frames: Option<Every>,
    /// When the last frame was logged.
    last_frame_t: Option<f64>,
}

impl Outputs {
    /// Create `history.csv` and the schedules; write the first history row and,
    /// when field dumps are asked for, the first dump. `recording` says that
    /// the run is recorded (rank 0 holds the `recorder`).
    pub fn start(
        out: &Path,
        scene: &Scene,
        sim: &mut Simulation,
        recorder: Option<Recorder>,
        recording: bool,
    ) -> Result<Outputs, String> {
        let started = Instant::now();
        let comm = sim.comm();
        let history = if comm.rank() == 0 {
            HistoryWriter::create(&out.join("history.csv"), &sim.probe_columns())
                .map(Some)
                .map_err(|e| e.to_string())
        } else {
            Ok(None)
        };
        let history = first_error(&*comm, history)?;
        let t = sim.time();
        let mut o = Outputs {
            out: out.to_path_buf(),
            comm,
            history,
            history_every: scene.output.history_every.max(1),
            scene_toml: spall_solver::scene::to_toml(scene),
            checkpoints: scene
                .output
                .checkpoint_every
                .map(|q| Every::after(q.get(), t)),
            fields: scene.output.fields_every.map(|q| Every::after(q.get(), t)),
            dumps: Vec::new(),
            io_time: Duration::ZERO,
            max_cells: sim.hierarchy().num_cells() as u64,
            written: Vec::new(),
            series: PlotSeries::default(),
            frames: (recording || recorder.is_some()).then(|| {
                let every = scene
                    .output
                    .rerun_every
                    .map_or(sim.t_end() / 100.0, |q| q.get());
                Every::after(every, t)
            }),
            recorder,
            last_frame_t: None,
        };
        o.frame(sim)?;
        o.record(sim)?;
        if o.fields.is_some() {
            o.dump(sim)?;
        }
        o.io_time += started.elapsed();
        Ok(o)
    }

    /// Whether this process writes the files.
    fn writes(&self) -> bool {
        self.comm.rank() == 0
    }

    /// Write a history row now.
    pub fn record(&mut self, sim: &mut Simulation) -> Result<(), String> {
        let t = Instant::now();
        let row = HistoryRow::observe(sim);
        if self.series.t.last().is_none_or(|&t| row.t > t) {
            self.series.push(
                row.t,
                row.kinetic,
                row.internal,
                row.kinetic + row.internal - row.boundary_work,
                row.dt,
                row.max_eps_p,
                sim.hierarchy().cells_per_level(),
            );
        }
        let mut r = match self.history.as_mut() {
            Some(h) => h.write(&row).map_err(|e| e.to_string()),
            None => Ok(()),
        };
        if let Some(rec) = self.recorder.as_mut()
            && r.is_ok()
        {
            r = rec.scalars(&row).map_err(|e| e.to_string());
        }
        self.io_time += t.elapsed();
        first_error(&*self.comm, r)
    }

    /// Log a Rerun frame (patches, mesh, fields) now, when recording.
    pub fn frame(&mut self, sim: &mut Simulation) -> Result<(), String> {
        if self.frames.is_none() {
            return Ok(());
        }
        let t = Instant::now();
        let (cells, extents) = (sim.cell_records(), sim.patch_extents());
        let extra = spall_viz::record::indicator_fields(sim, &cells);
        let r = match self.recorder.as_mut() {
            Some(rec) => rec
                .frame_of(sim.time(), sim.cycle(), cells, extents, extra)
                .map_err(|e| e.to_string()),
            None => Ok(()),
        };
        self.io_time += t.elapsed();
        self.last_frame_t = Some(sim.time());
        first_error(&*self.comm, r)
    }

    /// Flush `history.csv`.
    pub fn flush(&mut self) -> Result<(), String> {
        match self.history.as_mut() {
            Some(h) => h.flush().map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }

    /// Write `checkpoint_<cycle>.h5` now. On a distributed run every rank
    /// writes the patches it owns in parallel, ranks other than 0 to their
    /// part files (`checkpoint_<cycle>.part<rank>.h5`), then rank 0 the
    /// checkpoint proper (metadata, the index of the parts, its patches).
    pub fn write_checkpoint(&mut self, sim: &Simulation) -> Result<PathBuf, String> {
        let t = Instant::now();
        let path = self.out.join(format!("checkpoint_{}.h5", sim.cycle()));
        if self.comm.size() == 1 {
            let r = write_checkpoint(&path, &sim.run_state(), &self.scene_toml)
                .map_err(|e| e.to_string());
            self.io_time += t.elapsed();
            r?;
            self.written.push(path.clone());
            return Ok(path);
        }
        let state = sim.local_run_state();
        let owners: Vec<Vec<usize>> = sim
            .hierarchy()
            .levels
            .iter()
            .map(|l| {
                (0..l.boxes().len())
                    .map(|k| l.distribution().owner(k))
                    .collect()
            })
            .collect();
        let (rank, ranks) = (self.comm.rank(), self.comm.size());
        let parts = if rank == 0 {
            Ok(())
        } else {
            write_checkpoint_part(&path, (rank, ranks), &state, &self.scene_toml, &owners)
                .map_err(|e| e.to_string())
        };
        // Every part is on disk (or some rank says why not) before rank 0
        // writes the file that makes the checkpoint.
        let parts = first_error(&*self.comm, parts);
        let r = match parts {
            Ok(()) if rank == 0 => {
                write_checkpoint_part(&path, (0, ranks), &state, &self.scene_toml, &owners)
                    .map_err(|e| e.to_string())
            }
            other => other,
        };
        self.io_time += t.elapsed();
        first_error(&*self.comm, r)?;
        self.written.push(path.clone());
        Ok(path)
    }

    /// Write the next `fields_<n>.h5` and rewrite `fields.xdmf`. On a
    /// distributed run every rank writes the leaf cells it owns to its part
    /// (`fields_<n>.part<rank>.h5` beside rank 0's `fields_<n>.h5`) at the
    /// same time; once all are on disk rank 0 rewrites the XDMF, which ties
    /// the parts of each time into one mesh.
    pub fn dump(&mut self, sim: &Simulation) -> Result<(), String> {
        let t = Instant::now();
        let cells = sim.local_cell_records();
        let (rank, ranks, n) = (self.comm.rank(), self.comm.size(), self.dumps.len());
        let r = write_fields_part(
            &self.out.join(fields_part_name(n, rank)),
            sim.time(),
            sim.cycle(),
            (rank, ranks),
            &cells,
        )
        .map_err(|e| e.to_string());
        let r = first_error(&*self.comm, r);
        let counts = all_gather(&*self.comm, &[cells.len() as u64]);
        self.dumps.push(DumpEntry {
            t: sim.time(),
            parts: counts
                .iter()
                .enumerate()
                .map(|(k, &c)| DumpPart {
                    file: fields_part_name(n, k),
                    cells: c as usize,
                })
                .collect(),
        });
        let r = match r {
            Ok(()) if self.writes() => {
                write_xdmf(&self.out.join("fields.xdmf"), &self.dumps).map_err(|e| e.to_string())
            }
            other => other,
        };
        self.io_time += t.elapsed();
        first_error(&*self.comm, r)
    }

    /// At the end of a run: a last field dump unless one was just written,
    /// and the last Rerun frame.
    pub fn finish(&mut self, sim: &mut Simulation) -> Result<(), String> {
        if self.fields.is_some() && self.dumps.last().is_none_or(|d| d.t < sim.time()) {
            self.dump(sim)?;
        }
        if self.frames.is_some() {
            // The last frame, unless the schedule just wrote it (every rank
            // knows: the frame times are the same on all).
            if self.last_frame_t != Some(sim.time()) {
                self.frame(sim)?;
            }
            let t = Instant::now();
            let r = match self.recorder.as_ref() {
                Some(rec) => rec.flush().map_err(|e| e.to_string()),
                None => Ok(()),
            };
            self.io_time += t.elapsed();
            first_error(&*self.comm, r)?;
        }
        Ok(())
    }

    /// Hand over the recorder (its servers must outlive the run when the
    /// web viewer is served).
    pub fn take_recorder(&mut self) -> Option<Recorder> {
        self.recorder.take()
    }

    /// The PNG plots of the history (`history_*.png`), when there are at least
    /// two points to draw.
    pub fn plots(&mut self) -> Result<Vec<PathBuf>, String> {
        if self.series.len() < 2 || !self.writes() {
            return Ok(Vec::new());
        }
        let t = Instant::now();
        let r = write_plots(&self.out, &self.series).map_err(|e| e.to_string());
        self.io_time += t.elapsed();
        r
    }
}

impl Observer for Outputs {
    fn after_step(&mut self, sim: &mut Simulation) -> Result<(), String> {
        let cells = sim.hierarchy().num_cells() as u64;
        self.max_cells = self.max_cells.max(cells);
        if sim.cycle().is_multiple_of(self.history_every) {
            self.record(sim)?;
        }
        let t = sim.time();
        if self.checkpoints.as_mut().is_some_and(|c| c.due(t)) {
            self.write_checkpoint(sim)?;
        }
        if self.fields.as_mut().is_some_and(|f| f.due(t)) {
            self.dump(sim)?;
        }
        if self.frames.as_mut().is_some_and(|e| e.due(t)) {
            self.frame(sim)?;
        }
        Ok(())
    }

    fn checkpoint(&mut self, sim: &mut Simulation) -> Result<String, String> {
        self.write_checkpoint(sim)
            .map(|p| format!("checkpoint written: {}", p.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_fire_once_per_interval_and_resume_after_a_restart() {
        let mut e = Every::after(1.0, 0.0);
        let mut fired = Vec::new();
        let mut t = 0.0;
        while t < 5.05 {
            t += 0.3;
            if e.due(t) {
                fired.push((t * 10.0f64).round() / 10.0);
            }
        }
        assert_eq!(fired, vec![1.2, 2.1, 3.0, 4.2, 5.1]);
        // Restarted at t = 2.1: the next file is due at 3.
        let e = Every::after(1.0, 2.1);
        assert_eq!(e.next, 3.0);
        // Exactly on a due time counts as past it.
        let e = Every::after(0.5, 1.0);
        assert_eq!(e.next, 1.5);
    }
}
