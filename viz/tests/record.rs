//! A Rerun recording read back with Rerun's own decoder: the entity paths,
//! the patch boxes per level (against the hierarchy), a field's values
//! (against cells.csv's order and values), the timelines and the scalars.

use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use spall_solver::Simulation;
use spall_viz::HistoryRow;
use spall_viz::record::{Recorder, RecorderConfig};
use std::collections::BTreeMap;

const IMPACT: &str = include_str!("../../inputs/paper/impact_2d.toml");

fn chunks(path: &std::path::Path) -> Vec<Chunk> {
    let f = std::fs::File::open(path).expect("the recording exists");
    let mut out = Vec::new();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(f)) {
        if let LogMsg::ArrowMsg(_, arrow) = msg.expect("a decodable message") {
            out.push(Chunk::from_arrow_msg(&arrow).expect("a chunk"));
        }
    }
    out
}

/// Per entity, per component: the instance count of every logged row, in order.
fn rows(chunks: &[Chunk]) -> BTreeMap<(String, String), Vec<usize>> {
    let mut m: BTreeMap<(String, String), Vec<usize>> = BTreeMap::new();
    for c in chunks {
        for d in c.component_descriptors() {
            let id = d.component;
            let counts: Vec<usize> = c.iter_component_offsets(id).map(|s| s.len).collect();
            m.entry((c.entity_path().to_string(), id.to_string()))
                .or_default()
                .extend(counts);
        }
    }
    m
}

fn last_f64(chunks: &[Chunk], entity: &str, component: &str) -> Vec<f64> {
    let mut last = Vec::new();
    for c in chunks
        .iter()
        .filter(|c| c.entity_path().to_string() == entity)
    {
        for d in c.component_descriptors() {
            if d.component.as_str() == component {
                for s in c.iter_slices::<f64>(d.component) {
                    last = s.to_vec();
                }
            }
        }
    }
    last
}

#[test]
fn a_recording_reads_back_with_rerun_decoder() {
    let dir = std::env::temp_dir().join(format!("spall-rrd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("run.rrd");
    let mut sim = Simulation::from_text(IMPACT, &["time.t_end=6.0".to_string()]).expect("scene");
    {
        let mut rec = Recorder::new(
            &RecorderConfig {
                file: Some(path.clone()),
                ..Default::default()
            },
            "spall-test",
        )
        .expect("recorder");
        rec.frame(&mut sim).expect("frame");
        let mut frames = 1;
        while !sim.finished() {
            sim.step().expect("step");
            rec.scalars(&HistoryRow::observe(&mut sim))
                .expect("scalars");
            if sim.cycle().is_multiple_of(20) {
                rec.frame(&mut sim).expect("frame");
                frames += 1;
            }
        }
        rec.frame(&mut sim).expect("frame");
        frames += 1;
        assert_eq!(rec.frames, frames);
        rec.flush().expect("flush");
    }
    let chunks = chunks(&path);
    assert!(!chunks.is_empty());
    let rows = rows(&chunks);
    let entities: std::collections::BTreeSet<&str> = rows.keys().map(|(e, _)| e.as_str()).collect();
    let levels = sim.patch_boxes().len();
    assert_eq!(levels, 3);
    for l in 0..levels {
        assert!(
            entities.contains(format!("/patches/level_{l}").as_str()),
            "{entities:?}"
        );
        assert!(
            entities.contains(format!("/mesh/level_{l}").as_str()),
            "{entities:?}"
        );
    }
    for f in ["eps_p", "damage", "pressure", "density"] {
        assert!(
            entities.contains(format!("/fields/{f}").as_str()),
            "{entities:?}"
        );
    }
    for s in [
        "energy/kinetic",
        "energy/internal",
        "energy/total",
        "dt",
        "max_eps_p",
        "cells",
        "patches",
        "fragments",
    ] {
        assert!(
            entities.contains(format!("/scalars/{s}").as_str()),
            "{entities:?}"
        );
    }
    // Patch boxes per level in the last frame: one box per patch.
    let per_level = sim.hierarchy().patches_per_level();
    for (l, n) in per_level.iter().enumerate() {
        let key = rows
            .keys()
            .find(|(e, c)| e == &format!("/patches/level_{l}") && c.contains("half_sizes"))
            .unwrap_or_else(|| panic!("no Boxes2D half sizes on level {l}: {:?}", rows.keys()));
        let counts = &rows[key];
        assert_eq!(counts.last().copied(), Some(*n), "level {l}: {counts:?}");
    }
    // The field values of the last frame are the leaf cells' eps_p, in cells.csv order.
    let cells = sim.cell_records();
    let eps = last_f64(&chunks, "/fields/eps_p", "values");
    assert_eq!(eps.len(), cells.len());
    for (a, c) in eps.iter().zip(&cells) {
        assert_eq!(a.to_bits(), c.eps_p.to_bits());
    }
    let range = last_f64(&chunks, "/fields/eps_p", "colour_range");
    assert_eq!(range.len(), 2);
    assert_eq!(range[0], 0.0);
    assert!(range[1] >= eps.iter().copied().fold(0.0, f64::max));
    // Scalars: one per step, on both timelines.
    let dt_rows = rows
        .iter()
        .find(|((e, _), _)| e == "/scalars/dt")
        .map(|(_, v)| v.len())
        .expect("dt rows");
    assert_eq!(dt_rows as u64, sim.cycle());
    let c = chunks
        .iter()
        .find(|c| c.entity_path().to_string() == "/scalars/dt")
        .expect("a dt chunk");
    let timelines: Vec<String> = c.timelines().keys().map(|t| t.to_string()).collect();
    assert!(
        timelines.contains(&"sim_time".to_string()) && timelines.contains(&"cycle".to_string()),
        "{timelines:?}"
    );
}
