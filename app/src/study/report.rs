//! A study's files and its printed table: `study.csv` (a row per variant),
//! `study.json` (the rows, the reference and the command), and one
//! error-against-cost plot per metric.

use super::measure::RunOutput;
use super::{Measured, Metric, Row};
use serde_json::{Value, json};
use spall_viz::plots::{ParetoPoint, pareto_front, plain, write_pareto};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Everything a study found.
pub struct Study {
    /// The scene as named on the command line.
    pub scene: String,
    /// The command line.
    pub command: String,
    /// The varied keys.
    pub keys: Vec<String>,
    /// The metrics.
    pub metrics: Vec<Metric>,
    /// `uniform`, `exact` or the reference folder.
    pub reference: String,
    /// The reference run's folder.
    pub reference_dir: Option<PathBuf>,
    /// The uniform reference's overrides.
    pub reference_sets: Vec<String>,
    /// Why the reference has no results.
    pub reference_error: Option<String>,
    /// The reference run's output.
    pub reference_output: Option<RunOutput>,
    /// Each scalar metric's reference value.
    pub reference_figures: Vec<Option<f64>>,
    /// The wall time of each run of the reference (without writing files).
    pub reference_walls: Vec<f64>,
    /// A row per variant.
    pub rows: Vec<Row>,
}

impl Study {
    /// The reference's fastest wall time.
    pub fn reference_wall(&self) -> Option<f64> {
        self.reference_walls.iter().copied().reduce(f64::min)
    }

    /// Each row with a wall time and a finite error of metric `k`: its
    /// index and its point on the error-against-cost plot.
    pub fn points(&self, k: usize) -> Vec<(usize, ParetoPoint)> {
        self.rows
            .iter()
            .enumerate()
            .filter_map(|(n, r)| {
                let p = ParetoPoint {
                    cost: r.wall()?,
                    error: r.metrics[k].error?.abs(),
                    label: r.name.clone(),
                };
                (p.cost.is_finite() && p.error.is_finite()).then_some((n, p))
            })
            .collect()
    }

    /// A variant's cost against the reference's: (wall, cell updates).
    pub fn ratios(&self, r: &Row) -> (Option<f64>, Option<f64>) {
        let zc = self
            .reference_output
            .as_ref()
            .and_then(|o| o.figure(&["zone_cycles"]))
            .filter(|z| *z > 0.0);
        (
            r.wall().zip(self.reference_wall()).map(|(a, b)| a / b),
            r.zone_cycles.zip(zc).map(|(a, b)| a / b),
        )
    }
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn num(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{x}"))
        .unwrap_or_default()
}

/// The text of `study.csv`: `variant,status,<varied keys>,wall_s,
/// zone_cycles,peak_rss_mb`, each metric and its `_error`, then
/// `wall_s_median,repeats,amr_overhead,cycles`. Empty fields where there
/// is no value.
pub fn csv(s: &Study) -> String {
    let mut head: Vec<String> = vec!["variant".into(), "status".into()];
    head.extend(s.keys.iter().cloned());
    head.extend(["wall_s", "zone_cycles", "peak_rss_mb"].map(String::from));
    for m in &s.metrics {
        head.push(m.name.clone());
        head.push(format!("{}_error", m.name));
    }
    head.extend(
        [
            "wall_s_median",
            "repeats",
            "amr_overhead",
            "cycles",
            "wall_ratio",
            "zone_cycles_ratio",
        ]
        .map(String::from),
    );
    let mut out = head
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for r in &s.rows {
        let mut f: Vec<String> = vec![r.name.clone(), r.status.clone()];
        f.extend(r.values.iter().cloned());
        f.push(num(r.wall()));
        f.push(num(r.zone_cycles));
        f.push(num(r.peak_rss_mb));
        for m in &r.metrics {
            f.push(num(m.value));
            f.push(num(m.error));
        }
        f.push(num(r.wall_median()));
        f.push(r.walls.len().to_string());
        f.push(num(r.amr_overhead));
        f.push(num(r.cycles));
        let (w, z) = s.ratios(r);
        f.push(num(w));
        f.push(num(z));
        out.push_str(&f.iter().map(|x| csv_field(x)).collect::<Vec<_>>().join(","));
        out.push('\n');
    }
    out
}

fn opt(v: Option<f64>) -> Value {
    v.filter(|x| x.is_finite())
        .map_or(Value::Null, |x| json!(x))
}

fn measured(m: &Measured) -> Value {
    json!({
        "value": opt(m.value),
        "reference": opt(m.reference),
        "error": opt(m.error),
        "note": m.note,
    })
}

/// The document of `study.json`.
pub fn json_doc(s: &Study) -> Value {
    let reference = json!({
        "kind": match s.reference.as_str() {
            "uniform" | "exact" | "none" => s.reference.as_str(),
            _ => "dir",
        },
        "dir": s.reference_dir.as_ref().map(|d| d.display().to_string()),
        "sets": s.reference_sets,
        "status": s.reference_output.as_ref().map(|r| r.status().to_string()),
        "error": s.reference_error,
        "wall_s": opt(s.reference_wall()),
        "wall_s_runs": s.reference_walls,
        "zone_cycles": opt(s.reference_output.as_ref().and_then(|r| r.figure(&["zone_cycles"]))),
        "peak_rss_mb": opt(s.reference_output.as_ref().and_then(|r| r.figure(&["peak_rss_mb"]))),
        "metrics": s.metrics.iter().zip(&s.reference_figures)
            .map(|(m, v)| (m.name.clone(), opt(*v)))
            .collect::<serde_json::Map<_, _>>(),
    });
    let rows: Vec<Value> = s
        .rows
        .iter()
        .map(|r| {
            let (wall_ratio, zone_cycles_ratio) = s.ratios(r);
            json!({
                "variant": r.name,
                "status": r.status,
                "error": r.error,
                "values": s.keys.iter().zip(&r.values)
                    .map(|(k, v)| (k.clone(), json!(v)))
                    .collect::<serde_json::Map<_, _>>(),
                "sets": r.sets,
                "wall_s": opt(r.wall()),
                "wall_s_median": opt(r.wall_median()),
                "wall_s_runs": r.walls,
                "zone_cycles": opt(r.zone_cycles),
                "peak_rss_mb": opt(r.peak_rss_mb),
                "amr_overhead": opt(r.amr_overhead),
                "cycles": opt(r.cycles),
                "wall_ratio": opt(wall_ratio),
                "zone_cycles_ratio": opt(zone_cycles_ratio),
                "metrics": s.metrics.iter().zip(&r.metrics)
                    .map(|(m, v)| (m.name.clone(), measured(v)))
                    .collect::<serde_json::Map<_, _>>(),
            })
        })
        .collect();
    json!({
        "scene": s.scene,
        "command": s.command,
        "varied": s.keys,
        "metrics": s.metrics.iter().map(|m| m.name.clone()).collect::<Vec<_>>(),
        "reference": reference,
        "rows": rows,
    })
}

/// A metric's name as part of a file name.
pub fn file_part(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect::<String>()
        .trim_matches('_')
        .to_string()
}

/// Write `study.csv`, `study.json` and the plots into `dir`.
pub fn write(dir: &Path, s: &Study) -> Result<(), String> {
    let put = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))
    };
    put("study.csv", csv(s))?;
    let doc = serde_json::to_string_pretty(&json_doc(s)).map_err(|e| e.to_string())?;
    put("study.json", doc + "\n")?;
    for (k, m) in s.metrics.iter().enumerate() {
        let points: Vec<ParetoPoint> = s.points(k).into_iter().map(|(_, p)| p).collect();
        if points.is_empty() {
            continue;
        }
        let path = dir.join(format!("study_pareto_{}.png", file_part(&m.name)));
        write_pareto(
            &path,
            &format!("{}: error of {} against cost", s.scene, m.name),
            "wall time (s)",
            &format!("|error| of {}", m.name),
            &points,
            s.reference_wall(),
        )
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The printed table: a line per variant, the Pareto front's variants of
/// each metric marked `*`.
pub fn table(s: &Study) -> String {
    let mut head: Vec<String> = vec!["variant".into(), "status".into()];
    head.extend(s.keys.iter().cloned());
    let ratio = s.reference_wall().is_some();
    head.push("wall_s".into());
    if ratio {
        head.push("x ref".into());
    }
    head.extend(["zone_cycles", "rss_MB"].map(String::from));
    for m in &s.metrics {
        head.push(m.name.clone());
        head.push("error".into());
    }
    let fronts: Vec<Vec<usize>> = (0..s.metrics.len())
        .map(|k| {
            let (rows, pts): (Vec<usize>, Vec<ParetoPoint>) = s.points(k).into_iter().unzip();
            pareto_front(&pts).into_iter().map(|i| rows[i]).collect()
        })
        .collect();
    let cell = |v: Option<f64>| v.filter(|x| x.is_finite()).map_or("-".to_string(), plain);
    let mut rows: Vec<Vec<String>> = Vec::new();
    for (n, r) in s.rows.iter().enumerate() {
        let mut f: Vec<String> = vec![r.name.clone(), r.status.clone()];
        f.extend(r.values.iter().cloned());
        f.push(cell(r.wall()));
        if ratio {
            f.push(s.ratios(r).0.map_or("-".to_string(), |x| format!("{x:.3}")));
        }
        f.push(cell(r.zone_cycles));
        f.push(cell(r.peak_rss_mb.map(|x| x.round())));
        for (k, m) in r.metrics.iter().enumerate() {
            f.push(cell(m.value));
            let mark = if fronts[k].contains(&n) { "*" } else { "" };
            f.push(
                m.error
                    .filter(|e| e.is_finite())
                    .map_or("-".to_string(), |e| format!("{:+.3}%{mark}", 100.0 * e)),
            );
        }
        rows.push(f);
    }
    let widths: Vec<usize> = (0..head.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].chars().count())
                .chain([head[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    let line = |f: &[String], out: &mut String| {
        let cells: Vec<String> = f
            .iter()
            .zip(&widths)
            .map(|(x, w)| format!("{x:>w$}"))
            .collect();
        let _ = writeln!(out, "{}", cells.join("  ").trim_end());
    };
    let _ = writeln!(
        out,
        "study of {} against {}{}",
        s.scene,
        s.reference,
        match &s.reference_output {
            Some(r) => format!(
                " (wall {} s, {} cell updates)",
                cell(s.reference_wall()),
                cell(r.figure(&["zone_cycles"]))
            ),
            None => String::new(),
        }
    );
    line(&head, &mut out);
    for r in &rows {
        line(r, &mut out);
    }
    for r in s.rows.iter().filter(|r| r.status != "completed") {
        let _ = writeln!(
            out,
            "{} {}: {}",
            r.name,
            r.status,
            r.error.as_deref().unwrap_or("no reason given")
        );
    }
    for (k, m) in s.metrics.iter().enumerate() {
        let notes: Vec<String> = s
            .rows
            .iter()
            .filter_map(|r| Some(format!("{}: {}", r.name, r.metrics[k].note.as_ref()?)))
            .collect();
        if !notes.is_empty() && s.rows.iter().all(|r| r.metrics[k].error.is_none()) {
            let _ = writeln!(out, "{} has no error: {}", m.name, notes[0]);
        } else {
            for n in notes {
                let _ = writeln!(out, "{}: {n}", m.name);
            }
        }
    }
    if s.metrics
        .iter()
        .any(|m| matches!(m.kind, spall_solver::scene::study::MetricKind::L1(_)))
    {
        let _ = writeln!(
            out,
            "wall_s: without writing files. l1_<field>: volume-weighted mean |f - f_ref|; its error is that over the mean |f_ref|. Others: relative error. * the Pareto front (cost: wall_s)."
        );
    } else {
        let _ = writeln!(
            out,
            "wall_s: without writing files. Errors relative to the reference; * the Pareto front (cost: wall_s)."
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_with_commas_are_quoted() {
        assert_eq!(csv_field("[50, 1]"), "\"[50, 1]\"");
        assert_eq!(csv_field("a\"b,"), "\"a\"\"b,\"");
        assert_eq!(csv_field("0.5"), "0.5");
        assert_eq!(file_part("max(tip.y)"), "max_tip_y");
    }
}
