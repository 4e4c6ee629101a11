//! What a study reads from a finished run's folder (`summary.json`,
//! `history.csv`, `cells.csv`) and the quantities of interest it computes
//! from them: summary figures, probe values, and L1 norms of cell fields
//! against a reference run on a coinciding mesh or against an exact
//! solution.

use serde_json::Value;
use spall_solver::exact::{noh, riemann, sedov};
use spall_solver::scene::study::MetricKind;
use spall_solver::scene::{Axis, ExactSpec, Symmetry};
use std::collections::HashMap;
use std::path::Path;

/// A CSV table of numbers with its header.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows (non-numbers read as NaN).
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Read `path`.
    pub fn read(path: &Path) -> Result<Table, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| format!("{} is empty", path.display()))?
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .filter(|l| !l.is_empty())
            .map(|l| {
                l.split(',')
                    .map(|x| x.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Ok(Table { header, rows })
    }

    /// Index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }
}

/// What one finished run left in its folder.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// `summary.json`.
    pub summary: Value,
    /// `history.csv`, when the run wrote it.
    pub history: Option<Table>,
    /// `cells.csv`, when the run wrote it and an L1 metric needs it.
    pub cells: Option<Table>,
}

impl RunOutput {
    /// Read the run in `dir` (its cells only when `need_cells`).
    pub fn read(dir: &Path, need_cells: bool) -> Result<RunOutput, String> {
        let path = dir.join("summary.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let summary: Value = serde_json::from_str(&text)
            .map_err(|e| format!("{} is not JSON: {e}", path.display()))?;
        let history = Table::read(&dir.join("history.csv")).ok();
        let cells = if need_cells {
            Table::read(&dir.join("cells.csv")).ok()
        } else {
            None
        };
        Ok(RunOutput {
            summary,
            history,
            cells,
        })
    }

    /// A number of the summary (`section.key`, or `key` at the top).
    pub fn figure(&self, path: &[&str]) -> Option<f64> {
        let mut v = &self.summary;
        for p in path {
            v = v.get(p)?;
        }
        v.as_f64()
    }

    /// `"completed"` or `"failed"`.
    pub fn status(&self) -> &str {
        self.summary["status"].as_str().unwrap_or("failed")
    }

    /// The run's error message, if it failed.
    pub fn error(&self) -> Option<String> {
        self.summary["error"].as_str().map(str::to_string)
    }

    /// The run's wall time without writing its files: `wall_s − io_s`
    /// (for a small run the output files can take longer than the steps).
    pub fn compute_wall(&self) -> Option<f64> {
        let wall = self.figure(&["wall_s"])?;
        let io = self.figure(&["timers", "io_s"]).unwrap_or(0.0);
        Some((wall - io).max(0.0))
    }

    /// Fraction of the wall time in the regrid and the interlevel transfers.
    pub fn amr_overhead(&self) -> Option<f64> {
        let wall = self.compute_wall()?;
        let amr =
            self.figure(&["timers", "regrid_s"])? + self.figure(&["timers", "interlevel_s"])?;
        (wall > 0.0).then(|| amr / wall)
    }

    /// The value of a scalar metric (not an L1 norm): `None` when the run
    /// does not have it (no failure yet, no such probe column).
    pub fn scalar(&self, kind: &MetricKind) -> Option<f64> {
        let column = |name: &str| -> Option<Vec<f64>> {
            let h = self.history.as_ref()?;
            let c = h.column(name)?;
            Some(h.rows.iter().filter_map(|r| r.get(c).copied()).collect())
        };
        match kind {
            MetricKind::Summary(section, key) => self.figure(&[section, key]),
            MetricKind::ProbeFinal(c) => column(c)?.last().copied(),
            MetricKind::ProbeMax(c) => column(c)?.into_iter().reduce(f64::max),
            MetricKind::ProbeMin(c) => column(c)?.into_iter().reduce(f64::min),
            MetricKind::L1(_) => None,
        }
    }

    /// The index layout of the run's mesh (`summary.json` `mesh`).
    fn layout(&self) -> Result<Layout, String> {
        let m = &self.summary["mesh"];
        let base: Option<Vec<i128>> = m["base_cells"].as_array().map(|a| {
            a.iter()
                .filter_map(|x| x.as_u64())
                .map(i128::from)
                .collect()
        });
        match (base, m["ratio"].as_u64()) {
            (Some(base), Some(ratio)) if !base.is_empty() && ratio > 0 => Ok(Layout {
                base,
                ratio: ratio as i128,
            }),
            _ => Err("its summary.json has no mesh layout (written by an older spall?)".into()),
        }
    }
}

/// Level-0 cells per direction and the refinement ratio of a run.
#[derive(Clone, Debug)]
struct Layout {
    base: Vec<i128>,
    ratio: i128,
}

impl Layout {
    /// Cells per direction on `level`.
    fn cells(&self, level: i128) -> Vec<i128> {
        let f = self.ratio.pow(level.clamp(0, 12) as u32);
        self.base.iter().map(|b| b * f).collect()
    }
}

/// A signed error of `value` against `reference`: relative, (v − r)/|r|,
/// or the difference where the reference is zero.
pub fn scalar_error(value: f64, reference: f64) -> f64 {
    if reference != 0.0 {
        (value - reference) / reference.abs()
    } else {
        value - reference
    }
}

/// The weight an L1 norm's block average of field `f` uses: volume for
/// density and pressure, mass for the specific quantities.
fn by_volume(field: &str) -> bool {
    matches!(field, "rho" | "p")
}

/// The leaf cells of a `cells.csv`: level, index, volume, mass, field
/// value, centroid.
struct Cells {
    dims: usize,
    level: usize,
    index: [usize; 3],
    volume: usize,
    mass: usize,
    field: usize,
    centroid: [usize; 3],
}

impl Cells {
    fn of(table: &Table, field: &str) -> Result<Cells, String> {
        let col = |n: &str| {
            table
                .column(n)
                .ok_or_else(|| format!("cells.csv has no column `{n}`"))
        };
        let dims = if table.column("k").is_some() { 3 } else { 2 };
        let idx = |names: [&str; 3]| -> Result<[usize; 3], String> {
            let mut out = [usize::MAX; 3];
            for (d, n) in names.iter().enumerate().take(dims) {
                out[d] = col(n)?;
            }
            Ok(out)
        };
        Ok(Cells {
            dims,
            level: col("level")?,
            index: idx(["i", "j", "k"])?,
            volume: col("volume")?,
            mass: col("mass")?,
            field: col(field)?,
            centroid: idx(["x", "y", "z"])?,
        })
    }

    fn key(&self, r: &[f64]) -> (i128, [i128; 3]) {
        let mut ix = [0i128; 3];
        for (d, x) in ix.iter_mut().enumerate().take(self.dims) {
            *x = r[self.index[d]] as i128;
        }
        (r[self.level] as i128, ix)
    }
}

/// The L1 norm of `field`'s difference between a run and a reference run
/// on coinciding meshes, and that of the reference's field: each reference
/// leaf cell lies inside one leaf cell of the run (the reference is at
/// least as fine everywhere), whose value is compared with the block
/// average (by volume or mass) of the reference cells it holds; the norms
/// are volume-weighted means over the run's cells. Err says why the meshes
/// do not coincide.
pub fn l1_against_run(
    run: &RunOutput,
    reference: &RunOutput,
    field: &str,
) -> Result<(f64, f64), String> {
    let (Some(rt), Some(ft)) = (&run.cells, &reference.cells) else {
        return Err("no cells.csv".into());
    };
    let (lr, lf) = (run.layout()?, reference.layout()?);
    let (a, b) = (Cells::of(rt, field)?, Cells::of(ft, field)?);
    if a.dims != b.dims || lr.base.len() != lf.base.len() {
        return Err("the meshes have different dimensions".into());
    }
    let dims = a.dims;
    let mut leaf: HashMap<(i128, [i128; 3]), usize> = HashMap::new();
    let mut top = 0;
    for (n, r) in rt.rows.iter().enumerate() {
        let key = a.key(r);
        top = top.max(key.0);
        leaf.insert(key, n);
    }
    // Σ w f_ref and Σ w per cell of the run.
    let mut acc = vec![(0.0f64, 0.0f64); rt.rows.len()];
    for r in &ft.rows {
        let (lv, ix) = b.key(r);
        let nf = lf.cells(lv);
        let mut found = None;
        for l in 0..=top {
            let nr = lr.cells(l);
            let mut k = [0i128; 3];
            for d in 0..dims {
                k[d] = ((2 * ix[d] + 1) * nr[d]).div_euclid(2 * nf[d]);
            }
            if let Some(&n) = leaf.get(&(l, k)) {
                let inside = (0..dims).all(|d| {
                    ix[d] * nr[d] >= k[d] * nf[d] && (ix[d] + 1) * nr[d] <= (k[d] + 1) * nf[d]
                });
                if !inside {
                    return Err(format!(
                        "reference cell (level {lv}, {:?}) straddles cells of the run: the meshes do not coincide",
                        &ix[..dims]
                    ));
                }
                found = Some(n);
                break;
            }
        }
        let Some(n) = found else {
            return Err(format!(
                "reference cell (level {lv}, {:?}) lies in no leaf cell of the run",
                &ix[..dims]
            ));
        };
        let w = if by_volume(field) {
            r[b.volume]
        } else {
            r[b.mass]
        };
        acc[n].0 += w * r[b.field];
        acc[n].1 += w;
    }
    let (mut diff, mut norm, mut vol) = (0.0, 0.0, 0.0);
    for (r, &(wf, w)) in rt.rows.iter().zip(&acc) {
        if w.is_nan() || w <= 0.0 {
            return Err(
                "a cell of the run holds no reference cell: the reference is coarser there".into(),
            );
        }
        let fref = wf / w;
        let v = r[a.volume];
        diff += v * (r[a.field] - fref).abs();
        norm += v * fref.abs();
        vol += v;
    }
    Ok((diff / vol, norm / vol))
}

/// An exact solution, set up once, sampled at a point and time.
pub enum Exact {
    /// A Riemann problem along an axis.
    Riemann {
        /// The solution.
        solution: riemann::RiemannSolution,
        /// Ratio of specific heats.
        gamma: f64,
        /// Diaphragm position.
        x0: f64,
        /// The tube's axis.
        axis: usize,
    },
    /// Noh's implosion.
    Noh {
        /// 1, 2, 3.
        m: u32,
        /// Ratio of specific heats.
        gamma: f64,
        /// Initial density.
        rho0: f64,
        /// Inflow speed.
        speed: f64,
        /// Where the gas implodes to, and how distance is measured.
        place: Place,
    },
    /// The Sedov blast.
    Sedov {
        /// The solution.
        solution: Box<sedov::Sedov>,
        /// Ratio of specific heats.
        gamma: f64,
        /// Where the blast is, and how distance is measured.
        place: Place,
    },
}

/// An origin and a symmetry: how far a point is from a plane, an axis or a
/// centre.
pub struct Place {
    origin: [f64; 3],
    symmetry: Symmetry,
    axis: usize,
    axisymmetric: bool,
}

impl Place {
    fn distance(&self, x: [f64; 3], dims: usize) -> f64 {
        let d: Vec<f64> = (0..dims).map(|k| x[k] - self.origin[k]).collect();
        match self.symmetry {
            Symmetry::Planar => d[self.axis].abs(),
            Symmetry::Cylindrical if self.axisymmetric => d[0].abs(),
            Symmetry::Cylindrical => d[0].hypot(d[1]),
            Symmetry::Spherical => d.iter().map(|v| v * v).sum::<f64>().sqrt(),
        }
    }
}

fn axis_index(a: Axis) -> usize {
    match a {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    }
}

fn origin_of(
    o: &[spall_solver::scene::quantity::Q<spall_solver::scene::quantity::Length>],
) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (d, q) in o.iter().enumerate().take(3) {
        out[d] = q.get();
    }
    out
}

impl Exact {
    /// Set up the solution a scene declares (already validated).
    pub fn new(spec: &ExactSpec, axisymmetric: bool) -> Exact {
        match spec {
            ExactSpec::Riemann {
                gamma,
                diaphragm,
                left,
                right,
                direction,
            } => {
                let state = |g: &spall_solver::scene::GasState| {
                    riemann::Primitive::new(g.density.get(), g.velocity.get(), g.pressure.get())
                };
                Exact::Riemann {
                    solution: riemann::RiemannSolution::solve(state(left), state(right), *gamma),
                    gamma: *gamma,
                    x0: diaphragm.get(),
                    axis: axis_index(*direction),
                }
            }
            ExactSpec::Noh {
                symmetry,
                gamma,
                rho0,
                speed,
                origin,
                direction,
            } => Exact::Noh {
                m: symmetry.index(),
                gamma: *gamma,
                rho0: rho0.get(),
                speed: speed.get(),
                place: Place {
                    origin: origin_of(origin),
                    symmetry: *symmetry,
                    axis: axis_index(*direction),
                    axisymmetric,
                },
            },
            ExactSpec::Sedov {
                symmetry,
                gamma,
                rho0,
                energy,
                origin,
                direction,
            } => Exact::Sedov {
                solution: Box::new(sedov::Sedov::new(
                    symmetry.index(),
                    *gamma,
                    rho0.get(),
                    *energy,
                )),
                gamma: *gamma,
                place: Place {
                    origin: origin_of(origin),
                    symmetry: *symmetry,
                    axis: axis_index(*direction),
                    axisymmetric,
                },
            },
        }
    }

    /// The exact value of cell field `field` (`rho`, `p`, `e`; 0 for
    /// `eps_p` and `damage`: the solutions are of gases) at point `x` at time
    /// `t > 0`; NaN where it is not finite (the centre of a blast).
    pub fn sample(&self, field: &str, x: [f64; 3], dims: usize, t: f64) -> f64 {
        let (rho, p, gamma, e) = match self {
            Exact::Riemann {
                solution,
                gamma,
                x0,
                axis,
            } => {
                let s = solution.sample_at(x[*axis], t, *x0);
                (s.rho, s.p, *gamma, None)
            }
            Exact::Noh {
                m,
                gamma,
                rho0,
                speed,
                place,
            } => {
                let s = noh::state(*m, *gamma, *rho0, *speed, place.distance(x, dims), t);
                (s.rho, s.p, *gamma, Some(s.e))
            }
            Exact::Sedov {
                solution,
                gamma,
                place,
            } => {
                let s = solution.state(place.distance(x, dims), t);
                (s.rho, s.p, *gamma, None)
            }
        };
        let v = match field {
            "rho" => rho,
            "p" => p,
            "e" => e.unwrap_or(p / ((gamma - 1.0) * rho)),
            _ => 0.0,
        };
        if v.is_finite() { v } else { f64::NAN }
    }
}

/// The L1 norm of `field`'s difference between a run and the exact
/// solution at the run's final time, sampled at the cell centroids, and
/// that of the exact field: volume-weighted means over the cells where the
/// exact value is finite.
pub fn l1_against_exact(run: &RunOutput, exact: &Exact, field: &str) -> Result<(f64, f64), String> {
    let Some(t) = run.cells.as_ref() else {
        return Err("no cells.csv".into());
    };
    let c = Cells::of(t, field)?;
    let time = run
        .figure(&["t_final"])
        .filter(|t| *t > 0.0)
        .ok_or("the run has no final time after 0")?;
    let (mut diff, mut norm, mut vol) = (0.0, 0.0, 0.0);
    for r in &t.rows {
        let mut x = [0.0; 3];
        for (d, v) in x.iter_mut().enumerate().take(c.dims) {
            *v = r[c.centroid[d]];
        }
        let f = exact.sample(field, x, c.dims, time);
        if !f.is_finite() {
            continue;
        }
        let v = r[c.volume];
        diff += v * (r[c.field] - f).abs();
        norm += v * f.abs();
        vol += v;
    }
    if vol.is_nan() || vol <= 0.0 {
        return Err("no cell where the exact solution is finite".into());
    }
    Ok((diff / vol, norm / vol))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn cells(header: &str, rows: &[Vec<f64>]) -> Table {
        Table {
            header: header.split(',').map(str::to_string).collect(),
            rows: rows.to_vec(),
        }
    }

    fn run(base: &[u64], ratio: u64, t: Table) -> RunOutput {
        RunOutput {
            summary: json!({"mesh": {"base_cells": base, "ratio": ratio}, "t_final": 1.0}),
            history: None,
            cells: Some(t),
        }
    }

    const H: &str = "level,i,j,x,y,volume,mass,rho,p,e,eps_p,damage,failed";

    /// `n × m` cells on the unit square at `level` with density f(x) at
    /// the centres.
    fn grid(n: usize, m: usize, level: f64, f: impl Fn(f64) -> f64) -> Vec<Vec<f64>> {
        let mut rows = Vec::new();
        for j in 0..m {
            for i in 0..n {
                let (x, y) = ((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / m as f64);
                let v = 1.0 / (n * m) as f64;
                rows.push(vec![
                    level,
                    i as f64,
                    j as f64,
                    x,
                    y,
                    v,
                    v * f(x),
                    f(x),
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ]);
            }
        }
        rows
    }

    #[test]
    fn l1_of_coinciding_meshes_averages_the_finer_cells() {
        // The reference at 4 x 2 cells: 1, 2, 3, 4 along x; the run at 2 x 1
        // cells: 1.5, 3.
        let step = |x: f64| (4.0 * x + 0.5).floor();
        let fine = run(&[4, 2], 2, cells(H, &grid(4, 2, 0.0, step)));
        let half = |x: f64| if x < 0.5 { 1.5 } else { 3.0 };
        let coarse = run(&[2, 1], 2, cells(H, &grid(2, 1, 0.0, half)));
        let (d, n) = l1_against_run(&coarse, &fine, "rho").expect("coincide");
        // Block averages 1.5 and 3.5: |0| and |0.5| over half the square each.
        assert!((d - 0.25).abs() < 1e-15, "{d}");
        assert!((n - 2.5).abs() < 1e-15, "{n}");
        // The same mesh against itself: zero.
        assert_eq!(l1_against_run(&fine, &fine, "rho").expect("same").0, 0.0);
        // A refined level: base 2 x 1 cells, cell (1, 0) refined into the
        // level-1 cells (2..3, 0..1), which hold the reference's values.
        let mut amr = grid(2, 1, 0.0, |_| 1.5);
        amr.truncate(1);
        amr.extend(grid(4, 2, 1.0, step).into_iter().filter(|r| r[1] >= 2.0));
        let amr = run(&[2, 1], 2, cells(H, &amr));
        let (d, _) = l1_against_run(&amr, &fine, "rho").expect("amr");
        assert!(d.abs() < 1e-15, "{d}");
        // 3 cells against 4: they straddle.
        let three = run(&[3, 1], 2, cells(H, &grid(3, 1, 0.0, |_| 1.0)));
        assert!(l1_against_run(&three, &fine, "rho").is_err());
        // The reference coarser than the run.
        assert!(l1_against_run(&fine, &coarse, "rho").is_err());
        // A run whose summary has no layout.
        let mut old = coarse.clone();
        old.summary = json!({"t_final": 1.0});
        assert!(l1_against_run(&old, &fine, "rho").is_err());
    }

    #[test]
    fn scalar_errors_are_relative_unless_the_reference_is_zero() {
        assert_eq!(scalar_error(1.1, 1.0), 1.1 - 1.0);
        assert_eq!(scalar_error(-0.9, -1.0), 0.09999999999999998);
        assert_eq!(scalar_error(0.25, 0.0), 0.25);
    }

    #[test]
    fn exact_riemann_sampling_matches_the_solver_module() {
        let spec: spall_solver::scene::StudySpec = toml::from_str(
            "exact = { kind = 'riemann', gamma = 1.4, diaphragm = 0.5, \
             left = { density = 1.0, pressure = 1.0 }, right = { density = 0.125, pressure = 0.1 } }",
        )
        .expect("spec");
        let ex = Exact::new(spec.exact.as_ref().expect("exact"), false);
        let s = riemann::RiemannSolution::solve(
            riemann::Primitive::new(1.0, 0.0, 1.0),
            riemann::Primitive::new(0.125, 0.0, 0.1),
            1.4,
        );
        for x in [0.1, 0.45, 0.7, 0.85, 0.99] {
            let want = s.sample((x - 0.5) / 0.25);
            assert_eq!(ex.sample("rho", [x, 0.0, 0.0], 2, 0.25), want.rho);
            assert_eq!(ex.sample("p", [x, 0.0, 0.0], 2, 0.25), want.p);
        }
    }
}
