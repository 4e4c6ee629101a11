//! Rerun recordings (the `rerun` crate): to a `.rrd` file, served live with
//! the Rerun web viewer from this process, or streamed to a running viewer.
//!
//! Timelines: `sim_time` (the simulated time; 1 µs of simulation is logged as
//! 1 s of the timeline) and `cycle`. Entities, per recorded frame:
//! * `patches/level_<l>` — Boxes2D, each patch's physical extent, one colour
//!   per level ([`LEVEL_COLOURS`]);
//! * `mesh/level_<l>` — LineStrips2D, the outline of every leaf cell;
//! * `fields/<f>` for `eps_p`, `damage`, `pressure`, `density` — Mesh3D at
//!   z = 0, each leaf cell two triangles coloured by the viridis map over the
//!   range stated beside it in the same entity (`colour_range` = [min, max]),
//!   plus the raw per-cell values (`values`, in the order of `cells.csv`);
//! * `fields/indicator_<k>` — each AMR indicator's value C (eq. 22) per leaf
//!   cell, coloured from 0 to the larger of its maximum and its threshold,
//!   and `fields/tagged` — 1 where a regrid at that moment would tag the
//!   cell (a scene with indicators only): a replay shows why each regrid
//!   happened;
//! * `scalars/<name>` — Scalars: kinetic, internal and total energy, dt, max
//!   εp, cells, patches, fragments.
//!
//! A 3D run ([`Recorder::frame3`]) logs `patches/level_0` as Boxes3D (the
//! block's bounding box), `mesh/level_0` as LineStrips3D (the edges of the
//! cell faces on the block's outer surface) and `fields/<f>` as the outer
//! surface of the deformed mesh, each cell face two triangles coloured by
//! its cell's value (`values` per face, in the order of [`surface3`]).

use crate::{HistoryRow, VizError};
use rerun::components::Scalar;
use rerun::{
    AnyValues, Boxes2D, Boxes3D, Color, LineStrips2D, LineStrips3D, Mesh3D, RecordingStream,
    Scalars,
};
use spall_solver::Simulation;
use spall_solver::diagnostics::CellRecord;
use spall_solver::diagnostics::hex::{CellRecord3, NodeRecord3};
use spall_solver::simulation::PatchExtent;
use std::path::PathBuf;

/// One colour per level (RGB), shared with the TUI's and the page's palettes in spirit.
pub const LEVEL_COLOURS: [[u8; 3]; 6] = [
    [150, 150, 150],
    [60, 200, 200],
    [220, 220, 60],
    [220, 70, 220],
    [70, 220, 70],
    [220, 70, 70],
];

/// The cell fields recorded as coloured meshes.
pub const RECORDED_FIELDS: [&str; 4] = ["eps_p", "damage", "pressure", "density"];

/// Where the recording goes.
#[derive(Clone, Debug, Default)]
pub struct RecorderConfig {
    /// Write an `.rrd` file.
    pub file: Option<PathBuf>,
    /// Serve the Rerun web viewer (and its gRPC source) on 127.0.0.1.
    pub serve: Option<ServeConfig>,
    /// Stream to a running viewer at this gRPC URL
    /// (`rerun+http://127.0.0.1:9876/proxy`).
    pub connect: Option<String>,
}

/// Ports of `--rerun-serve`.
#[derive(Clone, Copy, Debug)]
pub struct ServeConfig {
    /// The web viewer's HTTP port (0: any free one).
    pub web_port: u16,
    /// The gRPC port the viewer reads from.
    pub grpc_port: u16,
}

/// The scalars logged per history row, by entity path.
pub type ScalarRow = Vec<(&'static str, f64)>;

/// The scalars of one history row (energies, dt, max εp, cells, patches,
/// fragments), by entity path: what `history.csv` says, as time series.
pub fn scalar_row(row: &HistoryRow) -> ScalarRow {
    vec![
        ("scalars/energy/kinetic", row.kinetic),
        ("scalars/energy/internal", row.internal),
        ("scalars/energy/total", row.kinetic + row.internal),
        ("scalars/dt", row.dt),
        ("scalars/max_eps_p", row.max_eps_p),
        ("scalars/cells", row.cells as f64),
        ("scalars/patches", row.patches as f64),
        // Connected bodies of unfailed cells: one until failure exists (issue 5).
        ("scalars/fragments", 1.0),
    ]
}

/// Work for the logging thread.
enum Job {
    Scalars {
        t: f64,
        cycle: u64,
        row: ScalarRow,
    },
    Frame {
        t: f64,
        cycle: u64,
        cells: Vec<CellRecord>,
        extents: Vec<Vec<([f64; 2], [f64; 2])>>,
        extra: Vec<ExtraField>,
    },
    Frame3 {
        t: f64,
        cycle: u64,
        faces: Vec<[[f64; 3]; 4]>,
        values: Vec<Vec<f64>>,
    },
    Flush(std::sync::mpsc::Sender<Result<(), String>>),
}

/// A live recording. The solver thread only copies what a frame needs (the
/// leaf cells and the patch extents) and hands it to a logging thread, which
/// builds the meshes and feeds the Rerun streams; the queue is bounded, so a
/// slow sink holds the solver back rather than filling the memory.
pub struct Recorder {
    jobs: Option<std::sync::mpsc::SyncSender<Job>>,
    worker: Option<std::thread::JoinHandle<()>>,
    error: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    // Dropping it stops the web viewer's HTTP server.
    _web: Option<Box<dyn std::any::Any + Send>>,
    /// The web viewer's address, when serving.
    pub viewer_url: Option<String>,
    /// Frames logged.
    pub frames: u64,
    /// Simulated time of the last frame.
    pub last_frame_t: Option<f64>,
}

fn rr(what: &str, e: impl std::fmt::Display) -> VizError {
    VizError::Recording(format!("{what}: {e}"))
}

struct Worker {
    streams: Vec<RecordingStream>,
    eps_max: f64,
    /// Levels of the previous frame (to clear the ones that vanished).
    levels: usize,
}

impl Worker {
    fn each(
        &self,
        f: impl Fn(&RecordingStream) -> Result<(), rerun::RecordingStreamError>,
    ) -> Result<(), String> {
        for s in &self.streams {
            f(s).map_err(|e| format!("cannot log: {e}"))?;
        }
        Ok(())
    }

    fn set_time(&self, t: f64, cycle: u64) {
        for s in &self.streams {
            s.set_duration_secs("sim_time", t);
            s.set_time_sequence("cycle", cycle as i64);
        }
    }

    fn run(&mut self, job: Job) -> Result<(), String> {
        match job {
            Job::Scalars { t, cycle, row } => {
                self.set_time(t, cycle);
                self.each(|s| {
                    for (path, v) in &row {
                        s.log(*path, &Scalars::single(*v))?;
                    }
                    Ok(())
                })
            }
            Job::Frame {
                t,
                cycle,
                cells,
                extents,
                extra,
            } => {
                self.set_time(t, cycle);
                self.frame(&cells, &extents, &extra)
            }
            Job::Frame3 {
                t,
                cycle,
                faces,
                values,
            } => {
                self.set_time(t, cycle);
                self.frame3(&faces, &values)
            }
            Job::Flush(reply) => {
                let mut r = Ok(());
                for s in &self.streams {
                    if let Err(e) = s.flush_blocking() {
                        r = Err(format!("cannot flush the recording: {e}"));
                    }
                }
                let _ = reply.send(r);
                Ok(())
            }
        }
    }

    fn frame(
        &mut self,
        cells: &[CellRecord],
        extents: &[Vec<([f64; 2], [f64; 2])>],
        extra: &[ExtraField],
    ) -> Result<(), String> {
        let levels = extents.len();
        let previous = self.levels;
        self.levels = levels;
        self.each(|s| {
            for (l, ex) in extents.iter().enumerate() {
                let c = LEVEL_COLOURS[l.min(LEVEL_COLOURS.len() - 1)];
                let mins: Vec<[f32; 2]> = ex
                    .iter()
                    .map(|(lo, _)| [lo[0] as f32, lo[1] as f32])
                    .collect();
                let sizes: Vec<[f32; 2]> = ex
                    .iter()
                    .map(|(lo, hi)| [(hi[0] - lo[0]) as f32, (hi[1] - lo[1]) as f32])
                    .collect();
                s.log(
                    format!("patches/level_{l}"),
                    &Boxes2D::from_mins_and_sizes(mins, sizes)
                        .with_colors([Color::from_rgb(c[0], c[1], c[2])])
                        .with_draw_order(10.0 + l as f32),
                )?;
                let strips: Vec<Vec<[f32; 2]>> = cells
                    .iter()
                    .filter(|r| r.level == l)
                    .map(|r| {
                        let q = r.corners;
                        [q[0], q[1], q[2], q[3], q[0]]
                            .iter()
                            .map(|p| [p[0] as f32, p[1] as f32])
                            .collect()
                    })
                    .collect();
                s.log(
                    format!("mesh/level_{l}"),
                    &LineStrips2D::new(strips)
                        .with_colors([Color::from_rgb(c[0], c[1], c[2])])
                        .with_radii([rerun::Radius::new_ui_points(0.5)]),
                )?;
            }
            // Levels that vanished since the last frame are cleared.
            for l in levels..previous {
                s.log(format!("patches/level_{l}"), &rerun::Clear::flat())?;
                s.log(format!("mesh/level_{l}"), &rerun::Clear::flat())?;
            }
            Ok(())
        })?;
        let max_eps = cells.iter().map(|c| c.eps_p).fold(0.0, f64::max);
        self.eps_max = self.eps_max.max(max_eps);
        for name in RECORDED_FIELDS {
            let values: Vec<f64> = cells.iter().map(|c| field(c, name)).collect();
            let range = colour_range(name, &values, self.eps_max);
            let quads = cells
                .iter()
                .map(|c| c.corners.map(|p| [p[0] as f32, p[1] as f32, 0.0]));
            self.log_field(name, &coloured_mesh(quads, &values, range), &values, range)?;
        }
        for f in extra.iter().filter(|f| f.values.len() == cells.len()) {
            let quads = cells
                .iter()
                .map(|c| c.corners.map(|p| [p[0] as f32, p[1] as f32, 0.0]));
            self.log_field(
                &f.name,
                &coloured_mesh(quads, &f.values, f.range),
                &f.values,
                f.range,
            )?;
            if let Some(t) = f.threshold {
                self.each(|s| {
                    s.log(
                        format!("fields/{}", f.name),
                        &AnyValues::default().with_component::<Scalar>("threshold", [t]),
                    )
                })?;
            }
        }
        Ok(())
    }

    /// Log field `name`'s coloured mesh with its values and colour range.
    fn log_field(
        &self,
        name: &str,
        mesh: &Mesh3D,
        values: &[f64],
        range: (f64, f64),
    ) -> Result<(), String> {
        self.each(|s| {
            s.log(format!("fields/{name}"), mesh)?;
            s.log(
                format!("fields/{name}"),
                &AnyValues::default()
                    .with_component::<Scalar>("values", values.iter().copied())
                    .with_component::<Scalar>("colour_range", [range.0, range.1]),
            )
        })
    }

    /// A 3D frame: the bounding box, the surface's cell edges and the
    /// coloured surface of every recorded field.
    fn frame3(&mut self, faces: &[[[f64; 3]; 4]], values: &[Vec<f64>]) -> Result<(), String> {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in faces.iter().flatten() {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let c = LEVEL_COLOURS[0];
        let colour = Color::from_rgb(c[0], c[1], c[2]);
        let strips = LineStrips3D::new(
            faces
                .iter()
                .map(|q| [q[0], q[1], q[2], q[3], q[0]].map(|p| p.map(|x| x as f32))),
        )
        .with_colors([colour])
        .with_radii([rerun::Radius::new_ui_points(0.5)]);
        let bounds = Boxes3D::from_mins_and_sizes(
            [lo.map(|x| x as f32)],
            [std::array::from_fn::<f32, 3, _>(|d| (hi[d] - lo[d]) as f32)],
        )
        .with_colors([colour]);
        self.each(|s| {
            s.log("patches/level_0", &bounds)?;
            s.log("mesh/level_0", &strips)
        })?;
        let eps = values
            .first()
            .map_or(0.0, |v| v.iter().copied().fold(0.0, f64::max));
        self.eps_max = self.eps_max.max(eps);
        for (name, v) in RECORDED_FIELDS.iter().zip(values) {
            let range = colour_range(name, v, self.eps_max);
            let quads = faces.iter().map(|q| q.map(|p| p.map(|x| x as f32)));
            self.log_field(name, &coloured_mesh(quads, v, range), v, range)?;
        }
        Ok(())
    }
}

/// The outer surface of a 3D block of `n` cells: every cell face on the
/// block's six faces (x−, x+, y−, y+, z−, z+ in turn, each row by row) as
/// its four corners, counter-clockwise seen from outside, with the index
/// of its cell in `cells` (the order of `cells.csv`, x fastest). `nodes` are
/// the block's nodes in the order of `nodes.csv`.
pub fn surface3(nodes: &[NodeRecord3], n: [usize; 3]) -> Vec<([[f64; 3]; 4], usize)> {
    let node = |p: [usize; 3]| nodes[p[0] + (n[0] + 1) * (p[1] + (n[1] + 1) * p[2])].x;
    let cell = |c: [usize; 3]| c[0] + n[0] * (c[1] + n[1] * c[2]);
    let mut out = Vec::new();
    for d in 0..3 {
        let (a, b) = ((d + 1) % 3, (d + 2) % 3);
        for side in 0..2 {
            let at = if side == 0 { 0 } else { n[d] };
            for s in 0..n[b] {
                for r in 0..n[a] {
                    let p = |da: usize, db: usize| {
                        let mut q = [0; 3];
                        q[d] = at;
                        q[a] = r + da;
                        q[b] = s + db;
                        node(q)
                    };
                    let mut c = [0; 3];
                    c[d] = if side == 0 { 0 } else { n[d] - 1 };
                    c[a] = r;
                    c[b] = s;
                    // (a, b) is right-handed about +d: counter-clockwise seen
                    // from +d, so the high face keeps it, the low one flips.
                    let quad = if side == 1 {
                        [p(0, 0), p(1, 0), p(1, 1), p(0, 1)]
                    } else {
                        [p(0, 0), p(0, 1), p(1, 1), p(1, 0)]
                    };
                    out.push((quad, cell(c)));
                }
            }
        }
    }
    out
}

impl Recorder {
    /// Open the sinks of `cfg` and start the logging thread.
    pub fn new(cfg: &RecorderConfig, app: &'static str) -> Result<Recorder, VizError> {
        let mut streams = Vec::new();
        let mut web = None;
        let mut viewer_url = None;
        if let Some(file) = &cfg.file {
            let rec = rerun::RecordingStreamBuilder::new(app)
                .save(file)
                .map_err(|e| rr(&format!("cannot record to {}", file.display()), e))?;
            streams.push(rec);
        }
        if let Some(s) = cfg.serve {
            let rec = rerun::RecordingStreamBuilder::new(app)
                .serve_grpc_opts(
                    "127.0.0.1",
                    s.grpc_port,
                    rerun::ServerOptions {
                        memory_limit: rerun::MemoryLimit::from_fraction_of_total(0.25),
                        ..Default::default()
                    },
                )
                .map_err(|e| rr("cannot serve the recording over gRPC", e))?;
            let server = rerun::web_viewer::WebViewerConfig {
                bind_ip: "127.0.0.1".to_string(),
                web_port: s.web_port.into(),
                connect_to: vec![format!("rerun+http://127.0.0.1:{}/proxy", s.grpc_port)],
                open_browser: false,
                ..Default::default()
            }
            .host_web_viewer()
            .map_err(|e| rr("cannot serve the Rerun web viewer", e))?;
            viewer_url = Some(format!(
                "{}?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{}%2Fproxy",
                server.server_url(),
                s.grpc_port
            ));
            web = Some(Box::new(server) as Box<dyn std::any::Any + Send>);
            streams.push(rec);
        }
        if let Some(url) = &cfg.connect {
            let rec = rerun::RecordingStreamBuilder::new(app)
                .connect_grpc_opts(url.clone())
                .map_err(|e| rr(&format!("cannot connect to the viewer at {url}"), e))?;
            streams.push(rec);
        }
        let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(4);
        let error = std::sync::Arc::new(std::sync::Mutex::new(None));
        let worker = {
            let error = error.clone();
            let mut w = Worker {
                streams,
                eps_max: 0.0,
                levels: 0,
            };
            std::thread::Builder::new()
                .name("spall-rerun".into())
                .spawn(move || {
                    for job in rx {
                        if let Err(e) = w.run(job)
                            && let Ok(mut slot) = error.lock()
                        {
                            slot.get_or_insert(e);
                        }
                    }
                })
                .map_err(|e| rr("cannot start the logging thread", e))?
        };
        Ok(Recorder {
            jobs: Some(tx),
            worker: Some(worker),
            error,
            _web: web,
            viewer_url,
            frames: 0,
            last_frame_t: None,
        })
    }

    fn send(&self, job: Job) -> Result<(), VizError> {
        if let Some(e) = self.error.lock().ok().and_then(|e| e.clone()) {
            return Err(VizError::Recording(e));
        }
        self.jobs
            .as_ref()
            .ok_or_else(|| VizError::Recording("the recording is closed".into()))?
            .send(job)
            .map_err(|_| VizError::Recording("the logging thread has stopped".into()))
    }

    /// Log the scalars of one history row (see [`scalar_row`]).
    pub fn scalars(&mut self, row: &HistoryRow) -> Result<(), VizError> {
        self.send(Job::Scalars {
            t: row.t,
            cycle: row.cycle,
            row: scalar_row(row),
        })
    }

    /// Log a whole frame: patches, the mesh and the cell fields.
    pub fn frame(&mut self, sim: &mut Simulation) -> Result<(), VizError> {
        let cells = sim.cell_records();
        let extra = indicator_fields(sim, &cells);
        self.frame_of(sim.time(), sim.cycle(), cells, sim.patch_extents(), extra)
    }

    /// Log a whole frame from what [`Simulation::cell_records`],
    /// [`Simulation::patch_extents`] and [`indicator_fields`] gave at time
    /// `t`, cycle `cycle` (on a distributed run every rank takes part in
    /// those, one rank records).
    pub fn frame_of(
        &mut self,
        t: f64,
        cycle: u64,
        cells: Vec<CellRecord>,
        extents: Vec<Vec<PatchExtent>>,
        extra: Vec<ExtraField>,
    ) -> Result<(), VizError> {
        self.send(Job::Frame {
            t,
            cycle,
            cells,
            extents,
            extra,
        })?;
        self.frames += 1;
        self.last_frame_t = Some(t);
        Ok(())
    }

    /// Log a 3D frame at time `t`, cycle `cycle`: the block of `n` cells
    /// from its `nodes.csv` and `cells.csv` records.
    pub fn frame3(
        &mut self,
        t: f64,
        cycle: u64,
        n: [usize; 3],
        nodes: &[NodeRecord3],
        cells: &[CellRecord3],
    ) -> Result<(), VizError> {
        let surface = surface3(nodes, n);
        let values = RECORDED_FIELDS
            .iter()
            .map(|name| {
                surface
                    .iter()
                    .map(|(_, c)| field3(&cells[*c], name))
                    .collect()
            })
            .collect();
        self.send(Job::Frame3 {
            t,
            cycle,
            faces: surface.into_iter().map(|(q, _)| q).collect(),
            values,
        })?;
        self.frames += 1;
        self.last_frame_t = Some(t);
        Ok(())
    }

    /// Wait until everything logged so far is written (at the end of a run).
    pub fn flush(&self) -> Result<(), VizError> {
        let (tx, rx) = std::sync::mpsc::channel();
        self.send(Job::Flush(tx))?;
        rx.recv()
            .map_err(|_| VizError::Recording("the logging thread has stopped".into()))?
            .map_err(VizError::Recording)?;
        match self.error.lock().ok().and_then(|e| e.clone()) {
            Some(e) => Err(VizError::Recording(e)),
            None => Ok(()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Close the queue, then let the thread finish what it has.
        self.jobs = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// A per-cell field recorded beside [`RECORDED_FIELDS`] (values in the
/// order of the frame's cells, with its colour range).
#[derive(Clone, Debug, PartialEq)]
pub struct ExtraField {
    /// Entity name under `fields/`.
    pub name: String,
    /// One value per cell of the frame.
    pub values: Vec<f64>,
    /// Colour range.
    pub range: (f64, f64),
    /// The indicator's threshold, logged beside its values.
    pub threshold: Option<f64>,
}

/// What a replay needs to see why each regrid happened: each AMR
/// indicator's value C (eq. 22) as `indicator_<k>` (colour range 0 to the
/// larger of its maximum and its threshold, the threshold logged beside it)
/// and the cells a regrid would tag now as `tagged` (0 or 1), in the order
/// of `cells` (the run's [`Simulation::cell_records`]). Empty for a scene
/// without indicators; every rank calls it (the others get nothing back).
pub fn indicator_fields(sim: &mut Simulation, cells: &[CellRecord]) -> Vec<ExtraField> {
    let thresholds: Vec<f64> = sim.indicators().iter().map(|i| i.threshold).collect();
    if thresholds.is_empty() {
        return Vec::new();
    }
    let Some(view) = sim.field_view(usize::MAX) else {
        return Vec::new();
    };
    let at: std::collections::HashMap<(u8, i64, i64), usize> = view
        .cells
        .iter()
        .enumerate()
        .map(|(k, c)| ((c.level, c.index[0], c.index[1]), k))
        .collect();
    let index: Vec<Option<usize>> = cells
        .iter()
        .map(|c| at.get(&(c.level as u8, c.i, c.j)).copied())
        .collect();
    let mut out: Vec<ExtraField> = thresholds
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let values: Vec<f64> = index
                .iter()
                .map(|i| i.map_or(0.0, |i| f64::from(view.indicator_value(i, k))))
                .collect();
            let hi = values.iter().copied().fold(t, f64::max);
            ExtraField {
                name: format!("indicator_{k}"),
                values,
                range: (0.0, hi),
                threshold: Some(t),
            }
        })
        .collect();
    out.push(ExtraField {
        name: "tagged".into(),
        values: index
            .iter()
            .map(|i| i.map_or(0.0, |i| f64::from(u8::from(view.cells[i].tagged))))
            .collect(),
        range: (0.0, 1.0),
        threshold: None,
    });
    out
}

/// A recorded field of a leaf cell.
pub fn field(c: &CellRecord, name: &str) -> f64 {
    match name {
        "eps_p" => c.eps_p,
        "damage" => c.damage,
        "pressure" => c.p,
        "density" => c.rho,
        _ => f64::NAN,
    }
}

/// A recorded field of a cell of a 3D block.
pub fn field3(c: &CellRecord3, name: &str) -> f64 {
    match name {
        "eps_p" => c.eps_p,
        "damage" => c.damage,
        "pressure" => c.p,
        "density" => c.rho,
        _ => f64::NAN,
    }
}

/// The colour range of a field: εp from 0 to the largest value seen so far
/// in the run, damage 0 to 1, pressure symmetric about 0, density its range
/// in the frame.
pub fn colour_range(name: &str, values: &[f64], eps_max: f64) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = match name {
        "eps_p" => (0.0, eps_max),
        "damage" => (0.0, 1.0),
        "pressure" => {
            let m = lo.abs().max(hi.abs());
            (-m, m)
        }
        _ => (lo, hi),
    };
    if hi > lo {
        (lo, hi)
    } else {
        // Empty, constant or non-finite: a unit range from the value.
        let m = if lo.is_finite() { lo } else { 0.0 };
        (m, m + 1.0)
    }
}

/// Viridis, from 9 control points, at s in [0, 1].
pub fn viridis(s: f64) -> [u8; 3] {
    const P: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    let s = if s.is_finite() {
        s.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = s * (P.len() - 1) as f64;
    let k = (x.floor() as usize).min(P.len() - 2);
    let f = x - k as f64;
    let mut out = [0u8; 3];
    for (c, o) in out.iter_mut().enumerate() {
        *o = (P[k][c] + f * (P[k + 1][c] - P[k][c])).round() as u8;
    }
    out
}

/// Quads (four corners each) as two triangles each, every quad coloured by
/// its value over `range` with viridis.
fn coloured_mesh(
    quads: impl ExactSizeIterator<Item = [[f32; 3]; 4]>,
    values: &[f64],
    range: (f64, f64),
) -> Mesh3D {
    let n = quads.len();
    let mut pos = Vec::with_capacity(4 * n);
    let mut tri = Vec::with_capacity(2 * n);
    let mut col = Vec::with_capacity(4 * n);
    for (k, (q, v)) in quads.zip(values).enumerate() {
        let rgb = viridis((v - range.0) / (range.1 - range.0));
        for p in q {
            pos.push(p);
            col.push(Color::from_rgb(rgb[0], rgb[1], rgb[2]));
        }
        let b = 4 * k as u32;
        tri.push([b, b + 1, b + 2]);
        tri.push([b, b + 2, b + 3]);
    }
    Mesh3D::new(pos)
        .with_triangle_indices(tri)
        .with_vertex_colors(col)
}

/// A summary of a `.rrd` recording (for `spall inspect`): entities, frames,
/// the `sim_time` and `cycle` ranges, levels and fields.
pub fn describe_rrd(path: &std::path::Path) -> Result<String, VizError> {
    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    use std::collections::{BTreeMap, BTreeSet};
    use std::fmt::Write as _;
    let bad = |what: String| VizError::Recording(format!("{}: {what}", path.display()));
    let f = std::fs::File::open(path).map_err(|e| bad(format!("cannot open: {e}")))?;
    let mut rows: BTreeMap<String, usize> = BTreeMap::new();
    let mut cycles: BTreeSet<i64> = BTreeSet::new();
    let mut sim_time = (i64::MAX, i64::MIN);
    let mut messages = 0usize;
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(f)) {
        let msg = msg.map_err(|e| bad(format!("not a readable Rerun recording: {e}")))?;
        messages += 1;
        if let LogMsg::ArrowMsg(_, arrow) = msg {
            let c = Chunk::from_arrow_msg(&arrow).map_err(|e| bad(format!("bad chunk: {e}")))?;
            *rows.entry(c.entity_path().to_string()).or_default() += c.num_rows();
            for (name, col) in c.timelines() {
                match name.as_str() {
                    "cycle" => cycles.extend(col.times_raw().iter().copied()),
                    "sim_time" => {
                        for &t in col.times_raw() {
                            sim_time = (sim_time.0.min(t), sim_time.1.max(t));
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    if messages == 0 {
        return Err(bad("empty: not a Rerun recording".into()));
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: Rerun recording, {messages} messages",
        path.display()
    );
    if sim_time.0 <= sim_time.1 {
        // 1 µs of simulation is 1 s of the sim_time timeline (stored in ns).
        let _ = writeln!(
            s,
            "sim_time {:.6e} .. {:.6e} us; cycles {} .. {} ({} logged)",
            sim_time.0 as f64 * 1e-9,
            sim_time.1 as f64 * 1e-9,
            cycles.first().copied().unwrap_or(0),
            cycles.last().copied().unwrap_or(0),
            cycles.len()
        );
    }
    let levels = rows
        .keys()
        .filter(|e| e.starts_with("/patches/level_"))
        .count();
    let frames = rows.get("/patches/level_0").copied().unwrap_or(0);
    let _ = writeln!(s, "frames: {frames}; levels recorded: {levels}");
    let fields: Vec<&str> = rows
        .keys()
        .filter_map(|e| e.strip_prefix("/fields/"))
        .collect();
    let _ = writeln!(s, "fields: {}", fields.join(", "));
    let _ = writeln!(s, "entities (rows):");
    for (e, n) in &rows {
        let _ = writeln!(s, "  {e} ({n})");
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use spall_solver::HexSimulation;

    /// The indicator fields follow the cells of `cells.csv` one to one: the
    /// tagged cells are those over the threshold on the refinable levels.
    #[test]
    fn the_indicator_fields_explain_the_tags_cell_by_cell() {
        let text = include_str!("../../inputs/paper/impact_2d.toml");
        let mut sim = Simulation::from_text(text, &[]).expect("impact");
        for _ in 0..30 {
            sim.step().expect("step");
        }
        let cells = sim.cell_records();
        let extra = indicator_fields(&mut sim, &cells);
        let names: Vec<&str> = extra.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["indicator_0", "tagged"]);
        let thr = sim.indicators()[0].threshold;
        assert_eq!(extra[0].threshold, Some(thr));
        assert!(extra[0].range.1 >= thr);
        let (c, tagged) = (&extra[0].values, &extra[1].values);
        assert_eq!((c.len(), tagged.len()), (cells.len(), cells.len()));
        let mut n = 0;
        for (k, r) in cells.iter().enumerate() {
            // C is stored in 32 bits: compare away from the threshold.
            if r.level < 2 && (c[k] / thr - 1.0).abs() > 1e-6 {
                assert_eq!(tagged[k] == 1.0, c[k] > thr, "cell {k} level {}", r.level);
            }
            if r.level == 2 {
                assert_eq!(tagged[k], 0.0, "the finest level is never tagged");
            }
            n += usize::from(tagged[k] == 1.0);
        }
        assert!(n > 0, "the impact has tagged cells after 30 steps");
        // A scene without indicators records none.
        let sod = include_str!("../../inputs/verify/sod.toml");
        let mut s = Simulation::from_text(sod, &[]).expect("sod");
        let cells = s.cell_records();
        assert!(indicator_fields(&mut s, &cells).is_empty());
    }

    /// The surface of a 3 × 4 × 5 block: one face per boundary cell face,
    /// each a planar quad of its cell's outer face, normals outward.
    #[test]
    fn the_3d_surface_is_the_blocks_outer_cell_faces_facing_out() {
        let text = include_str!("../../inputs/verify/noh_3d.toml");
        let sim = HexSimulation::from_text(text, &["mesh.cells=[3,4,5]".into()]).expect("noh");
        let n = [3, 4, 5];
        let faces = surface3(&sim.node_records(), n);
        assert_eq!(faces.len(), 2 * (3 * 4 + 4 * 5 + 5 * 3));
        let cells = sim.cell_records();
        for (q, c) in &faces {
            let centre: [f64; 3] =
                std::array::from_fn(|d| q.iter().map(|p| p[d]).sum::<f64>() / 4.0);
            // The face lies on the block's boundary and its normal (by the
            // corner order) points away from its cell's centroid.
            let e1: [f64; 3] = std::array::from_fn(|d| q[1][d] - q[0][d]);
            let e2: [f64; 3] = std::array::from_fn(|d| q[3][d] - q[0][d]);
            let nrm = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            let out: f64 = (0..3)
                .map(|d| nrm[d] * (centre[d] - cells[*c].centroid[d]))
                .sum();
            assert!(out > 0.0, "face of cell {:?} faces in", cells[*c].ijk);
            assert!(centre.iter().any(|&x| x == 0.0 || x == 1.0), "{centre:?}");
        }
    }

    #[test]
    fn colour_map_and_ranges() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(2.0), viridis(1.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(colour_range("eps_p", &[0.1, 0.3], 0.5), (0.0, 0.5));
        assert_eq!(colour_range("damage", &[0.1], 0.0), (0.0, 1.0));
        assert_eq!(colour_range("pressure", &[-0.2, 0.1], 0.0), (-0.2, 0.2));
        assert_eq!(colour_range("density", &[2.0, 3.0], 0.0), (2.0, 3.0));
        assert_eq!(colour_range("density", &[2.0, 2.0], 0.0), (2.0, 3.0));
        assert_eq!(colour_range("eps_p", &[0.0], 0.0), (0.0, 1.0));
    }
}
