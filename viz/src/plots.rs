//! PNG plots of a run's history (plotters): energies, Δt, max εp and cells
//! per level against time, written at the end of a run beside `history.csv`.

use crate::VizError;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The history the plots draw (one entry per recorded row).
#[derive(Clone, Debug, Default)]
pub struct PlotSeries {
    /// Time (µs).
    pub t: Vec<f64>,
    /// Kinetic energy.
    pub kinetic: Vec<f64>,
    /// Internal energy.
    pub internal: Vec<f64>,
    /// Total energy minus the boundary work (constant for an exact audit).
    pub total: Vec<f64>,
    /// Step (µs).
    pub dt: Vec<f64>,
    /// Max εp over the leaf cells.
    pub max_eps_p: Vec<f64>,
    /// Cells per level.
    pub cells_per_level: Vec<Vec<usize>>,
}

impl PlotSeries {
    /// Append one point.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        t: f64,
        kinetic: f64,
        internal: f64,
        total: f64,
        dt: f64,
        max_eps_p: f64,
        cells_per_level: Vec<usize>,
    ) {
        self.t.push(t);
        self.kinetic.push(kinetic);
        self.internal.push(internal);
        self.total.push(total);
        self.dt.push(dt);
        self.max_eps_p.push(max_eps_p);
        self.cells_per_level.push(cells_per_level);
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// A number in plain notation where it fits (`1.6`, `0.045`, `2300`: four
/// significant digits), else in scientific notation (`1.25e-7`): the axis
/// labels of the plots, the TUI and the web page.
pub fn plain(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((m, e)) if m.contains('.') => {
                format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
            }
            _ => s,
        }
    }
}

fn range(vs: &[&[f64]]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in vs {
        for &x in v.iter().filter(|x| x.is_finite()) {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05)
        .max(hi.abs().max(lo.abs()) * 1e-6)
        .max(1e-300);
    (lo - pad, hi + pad)
}

fn plot(
    path: &Path,
    title: &str,
    y_label: &str,
    t: &[f64],
    series: &[(&str, &[f64])],
) -> Result<(), VizError> {
    let err = |e: &dyn std::fmt::Display| VizError::Plot {
        path: path.to_path_buf(),
        what: e.to_string(),
    };
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (t0, mut t1) = range(&[t]);
    if t.len() > 1 {
        t1 = t[t.len() - 1];
    }
    let t0 = t.first().copied().unwrap_or(t0);
    let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
    let ys: Vec<&[f64]> = series.iter().map(|s| s.1).collect();
    let (y0, y1) = range(&ys);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("t (us)")
        .y_desc(y_label)
        .y_label_formatter(&|v| plain(*v))
        .x_label_formatter(&|v| plain(*v))
        .draw()
        .map_err(|e| err(&e))?;
    for (k, (name, v)) in series.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                t.iter().zip(v.iter()).map(|(a, b)| (*a, *b)),
                c.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

/// Write `history_energy.png`, `history_dt.png`, `history_eps_p.png` and
/// `history_cells.png` into `dir`; returns their paths.
pub fn write_plots(dir: &Path, s: &PlotSeries) -> Result<Vec<PathBuf>, VizError> {
    let mut out = Vec::new();
    let p = dir.join("history_energy.png");
    plot(
        &p,
        "energy",
        "energy (Mbar cm^3)",
        &s.t,
        &[
            ("kinetic", &s.kinetic),
            ("internal", &s.internal),
            ("total - boundary work", &s.total),
        ],
    )?;
    out.push(p);
    let p = dir.join("history_dt.png");
    plot(&p, "time step", "dt (us)", &s.t, &[("dt", &s.dt)])?;
    out.push(p);
    let p = dir.join("history_eps_p.png");
    plot(
        &p,
        "max plastic strain",
        "max eps_p",
        &s.t,
        &[("max eps_p", &s.max_eps_p)],
    )?;
    out.push(p);
    let levels = s.cells_per_level.iter().map(Vec::len).max().unwrap_or(0);
    let per: Vec<Vec<f64>> = (0..levels)
        .map(|l| {
            s.cells_per_level
                .iter()
                .map(|c| c.get(l).copied().unwrap_or(0) as f64)
                .collect()
        })
        .collect();
    let names: Vec<String> = (0..levels).map(|l| format!("level {l}")).collect();
    let series: Vec<(&str, &[f64])> = names
        .iter()
        .zip(&per)
        .map(|(n, v)| (n.as_str(), v.as_slice()))
        .collect();
    let p = dir.join("history_cells.png");
    plot(&p, "cells per level", "cells", &s.t, &series)?;
    out.push(p);
    Ok(out)
}

/// One point of a study's error-against-cost plot.
#[derive(Clone, Debug, PartialEq)]
pub struct ParetoPoint {
    /// Cost (wall seconds).
    pub cost: f64,
    /// Magnitude of the error.
    pub error: f64,
    /// Label drawn beside the point (the variant's name).
    pub label: String,
}

/// The points of `points` on the Pareto front, cheapest first: each is
/// cheaper than every point with a smaller or equal error (ties in cost
/// keep the smaller error). Non-finite points are left out.
pub fn pareto_front(points: &[ParetoPoint]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&k| points[k].cost.is_finite() && points[k].error.is_finite())
        .collect();
    order.sort_by(|&a, &b| {
        points[a]
            .cost
            .total_cmp(&points[b].cost)
            .then(points[a].error.total_cmp(&points[b].error))
    });
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for k in order {
        if points[k].error < best {
            best = points[k].error;
            front.push(k);
        }
    }
    front
}

/// Write an error-against-cost plot on log axes: every point labelled, the
/// Pareto front ([`pareto_front`]) joined and ringed. Errors of exactly
/// zero are drawn at the bottom of the axis (a tenth of the smallest
/// non-zero error).
pub fn write_pareto(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[ParetoPoint],
    reference_cost: Option<f64>,
) -> Result<(), VizError> {
    let err = |e: &dyn std::fmt::Display| VizError::Plot {
        path: path.to_path_buf(),
        what: e.to_string(),
    };
    let finite: Vec<&ParetoPoint> = points
        .iter()
        .filter(|p| p.cost.is_finite() && p.cost > 0.0 && p.error.is_finite())
        .collect();
    let floor = finite
        .iter()
        .map(|p| p.error.abs())
        .filter(|e| *e > 0.0)
        .fold(f64::INFINITY, f64::min);
    let floor = if floor.is_finite() {
        floor / 10.0
    } else {
        1e-16
    };
    let y = |p: &ParetoPoint| p.error.abs().max(floor);
    // The axes are log10 of the values on linear coordinates (plotters'
    // log axes label only whole decades), padded by a fifth of the spread.
    let span = |lo: f64, hi: f64| {
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0) {
            (-3.0, 0.0)
        } else {
            let (a, b) = (lo.log10(), hi.log10());
            let pad = (0.2 * (b - a)).max(0.15);
            (a - pad, b + pad)
        }
    };
    let reference_cost = reference_cost.filter(|c| c.is_finite() && *c > 0.0);
    let (x0, x1) = span(
        finite
            .iter()
            .map(|p| p.cost)
            .chain(reference_cost)
            .fold(f64::INFINITY, f64::min),
        finite
            .iter()
            .map(|p| p.cost)
            .chain(reference_cost)
            .fold(f64::NEG_INFINITY, f64::max),
    );
    let (y0, y1) = span(
        finite.iter().map(|p| y(p)).fold(f64::INFINITY, f64::min),
        finite
            .iter()
            .map(|p| y(p))
            .fold(f64::NEG_INFINITY, f64::max),
    );
    let at = |p: &ParetoPoint| (p.cost.log10(), y(p).log10());
    // Grid lines every few hundredths of a decade; labels only at 1, 2
    // and 5 times a power of ten (10^0.3 is 2 to 0.25%).
    let label = |v: &f64| {
        let x = 10f64.powf(*v);
        let p = 10f64.powf(x.log10().floor());
        [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .find(|t| (x / p - t).abs() < 0.012 * t)
            .map_or(String::new(), |t| plain(t * p))
    };
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(format!("{x_label} (log scale)"))
        .y_desc(format!("{y_label} (log scale)"))
        .x_labels(40)
        .y_labels(40)
        .bold_line_style(RGBColor(236, 236, 236))
        .light_line_style(WHITE)
        .x_label_formatter(&label)
        .y_label_formatter(&label)
        .draw()
        .map_err(|e| err(&e))?;
    if let Some(c) = reference_cost {
        let grey = RGBColor(110, 110, 110);
        chart
            .draw_series(LineSeries::new(
                [(c.log10(), y0), (c.log10(), y1)],
                grey.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label("the reference's cost")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(2))
            });
    }
    let front: Vec<&ParetoPoint> = pareto_front(points)
        .into_iter()
        .map(|k| &points[k])
        .collect();
    let line = COLOURS[3];
    chart
        .draw_series(LineSeries::new(
            front.iter().map(|p| at(p)),
            line.stroke_width(2),
        ))
        .map_err(|e| err(&e))?
        .label("Pareto front")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], line.stroke_width(2)));
    chart
        .draw_series(
            front
                .iter()
                .map(|p| Circle::new(at(p), 9, line.stroke_width(2))),
        )
        .map_err(|e| err(&e))?;
    let dot = COLOURS[0];
    chart
        .draw_series(finite.iter().map(|p| {
            EmptyElement::at(at(p))
                + Circle::new((0, 0), 5, dot.filled())
                + Text::new(p.label.clone(), (8, -16), ("sans-serif", 15))
        }))
        .map_err(|e| err(&e))?
        .label("variant")
        .legend(move |(x, y)| Circle::new((x + 9, y), 5, dot.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Width and height from a PNG's IHDR chunk.
    fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR");
        let be =
            |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        (be(16), be(20))
    }

    #[test]
    fn plots_are_written_as_non_trivial_pngs() {
        let dir = std::env::temp_dir().join(format!("spall-plots-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let mut s = PlotSeries::default();
        for k in 0..200 {
            let t = 0.15 * k as f64;
            s.push(
                t,
                1.5e-3 * (-t / 10.0).exp(),
                1.5e-3 * (1.0 - (-t / 10.0).exp()),
                1.5e-3,
                0.05 + 0.01 * (t / 3.0).sin(),
                (t / 30.0).sqrt() * 1.6,
                vec![48, 252 + k, 1800 + 3 * k],
            );
        }
        let files = write_plots(&dir, &s).expect("plots");
        assert_eq!(files.len(), 4);
        let blank = {
            let p = dir.join("blank.png");
            let root = BitMapBackend::new(&p, (900, 540)).into_drawing_area();
            root.fill(&WHITE).expect("fill");
            root.present().expect("present");
            drop(root);
            std::fs::metadata(&p).expect("blank").len()
        };
        for f in files {
            let bytes = std::fs::read(&f).expect("read");
            assert_eq!(png_size(&bytes), (900, 540), "{}", f.display());
            // Axes, labels and curves: much more than a blank canvas compresses to.
            assert!(
                bytes.len() as u64 > 4 * blank,
                "{}: {} vs blank {blank}",
                f.display(),
                bytes.len()
            );
        }
    }

    #[test]
    fn the_pareto_front_is_every_point_no_cheaper_point_beats() {
        let p = |cost: f64, error: f64| ParetoPoint {
            cost,
            error,
            label: String::new(),
        };
        let pts = [
            p(1.0, 0.5),
            p(2.0, 0.6), // dominated by the first
            p(2.0, 0.2),
            p(4.0, 0.2), // as good as a cheaper one: not on the front
            p(8.0, 0.01),
            p(f64::NAN, 0.0),
            p(0.5, f64::INFINITY),
        ];
        assert_eq!(pareto_front(&pts), [0, 2, 4]);
        let dir = std::env::temp_dir().join(format!("spall-pareto-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("p.png");
        write_pareto(&path, "t", "wall (s)", "error", &pts, Some(3.0)).expect("plot");
        let bytes = std::fs::read(&path).expect("png");
        assert_eq!(png_size(&bytes), (900, 600));
        // A single point and an exact zero error still draw.
        write_pareto(&path, "t", "wall (s)", "error", &[p(1.0, 0.0)], None).expect("one point");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
