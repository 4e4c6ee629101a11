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
}
