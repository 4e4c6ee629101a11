//! 3D files: checkpoints (`checkpoint_<cycle>.h5`, format
//! [`CHECKPOINT3_FORMAT`]) that restart bit-identically, field dumps
//! (`fields_<n>.h5`, format [`FIELDS3_FORMAT`]) and their XDMF series with
//! `Hexahedron` topology, which ParaView and VisIt open.
//!
//! Checkpoint layout: root attributes hold the clock, the step control and
//! the audits' accumulators, `cells` (`[nx, ny, nz]`), `ng`, the resolved
//! `scene` TOML and the writer's version; datasets `node_<name>` over the
//! owned nodes and `cell_<name>`, `stress_<name>` over the interior cells
//! (x fastest), named as in `spall_solver::checkpoint::HEX_*_ARRAYS`, and
//! for a run with `[ale]` the dataset `ale` of its remap tallies (as in 2D).
//!
//! Layout: `xyz` (`[N, 3]`, every node of the block, x fastest), `uvw`
//! (`[N, 3]`, their velocities), `hexes` (`[C, 8]`, each cell's nodes in
//! the XDMF/VTK hexahedron order: the bottom face (k) counter-clockwise
//! from (i, j), then the top face (k + 1) the same way), the root
//! attributes `t`, `cycle` and `cells` (`[nx, ny, nz]`), and one `[C]`
//! dataset per cell field of [`DUMP_FIELDS`](super::DUMP_FIELDS), cells in
//! the order of `cells.csv`.

use super::{DUMP_FIELDS, R, W, format_of, h5err, open};
use crate::{VizError, atomic, atomic_h5};
use spall_solver::checkpoint::{
    AleTally, HEX_CELL_ARRAYS, HEX_NODE_ARRAYS, HEX_STRESS_ARRAYS, HexState,
};
use spall_solver::diagnostics::hex::{CellRecord3, NodeRecord3};
use std::fmt::Write as _;
use std::path::Path;

/// The `format` attribute of a 3D checkpoint.
pub const CHECKPOINT3_FORMAT: &str = "spall-checkpoint-3d";
/// Version of the 3D checkpoint layout.
pub const CHECKPOINT3_VERSION: u64 = 1;

/// The scalars of a 3D checkpoint's root, by attribute name.
fn scalars(s: &HexState) -> [(&'static str, f64); 9] {
    [
        ("t", s.t),
        ("t_end", s.t_end),
        ("dt_last", s.dt_last),
        ("dt_next", s.dt_next),
        ("limit_dt", s.limit.0),
        ("boundary_work", s.boundary_work),
        ("initial_energy", s.initial_energy),
        ("max_energy", s.max_energy),
        ("initial_mass", s.initial_mass),
    ]
}

/// Write a 3D checkpoint atomically.
pub fn write_checkpoint3(path: &Path, state: &HexState, scene_toml: &str) -> Result<(), VizError> {
    atomic_h5(path, |tmp| {
        let w = W { path: tmp };
        let f = hdf5::File::create(tmp).map_err(|e| h5err(tmp, format!("cannot create: {e}")))?;
        w.attr_str(&f, "format", CHECKPOINT3_FORMAT)?;
        w.attr_u64(&f, "version", CHECKPOINT3_VERSION)?;
        w.attr_str(&f, "spall_version", env!("CARGO_PKG_VERSION"))?;
        w.attr_str(&f, "scene", scene_toml)?;
        for (name, v) in scalars(state) {
            w.attr_f64(&f, name, v)?;
        }
        // NaN: no cell has failed.
        w.attr_f64(&f, "first_failure", state.first_failure.unwrap_or(f64::NAN))?;
        for (name, v) in [
            ("cycle", state.cycle),
            ("zone_cycles", state.zone_cycles),
            ("retries", state.retries),
            ("ng", state.ng as u64),
        ] {
            w.attr_u64(&f, name, v)?;
        }
        let cells = state.cells.map(|c| c as u64);
        let limit_cell = state.limit.1;
        for (name, v) in [
            ("cells", cells.to_vec()),
            ("limit_cell", limit_cell.map(|c| c as u64).to_vec()),
        ] {
            f.new_attr::<u64>()
                .shape(3)
                .create(name)
                .and_then(|a| a.write_raw(&v))
                .map_err(|e| h5err(tmp, format!("attribute {name}: {e}")))?;
        }
        if let Some(a) = state.ale {
            w.data(&f, "ale", &[AleTally::LEN], &a.to_values())?;
        }
        for (prefix, names, arrays) in [
            ("node", &HEX_NODE_ARRAYS[..], &state.node),
            ("cell", &HEX_CELL_ARRAYS[..], &state.cell),
            ("stress", &HEX_STRESS_ARRAYS[..], &state.stress),
        ] {
            for (name, v) in names.iter().zip(arrays) {
                w.data(&f, &format!("{prefix}_{name}"), &[v.len()], v)?;
            }
        }
        f.flush()
            .map_err(|e| h5err(tmp, format!("cannot flush: {e}")))
    })
}

/// A 3D checkpoint read back: the state, the resolved scene that wrote
/// it, and the writer's version.
#[derive(Clone, Debug)]
pub struct Checkpoint3 {
    /// The run's state.
    pub state: HexState,
    /// The scene TOML.
    pub scene: String,
    /// The spall version that wrote it.
    pub spall_version: String,
    /// The file it was read from (named in the errors of a restart).
    pub file: std::path::PathBuf,
}

/// Read a 3D checkpoint written by [`write_checkpoint3`].
pub fn read_checkpoint3(path: &Path) -> Result<Checkpoint3, VizError> {
    let f = open(path)?;
    let format = format_of(path, &f)?;
    if format != CHECKPOINT3_FORMAT {
        return Err(h5err(path, format!("a {format} file, not a 3D checkpoint")));
    }
    let r = R { path };
    let version = r.attr_u64(&f, "version")?;
    if version != CHECKPOINT3_VERSION {
        return Err(h5err(
            path,
            format!("layout version {version}; this spall reads version {CHECKPOINT3_VERSION}"),
        ));
    }
    let triple = |name: &str| -> Result<[u64; 3], VizError> {
        let v: Vec<u64> = f
            .attr(name)
            .and_then(|a| a.read_raw::<u64>())
            .map_err(|e| h5err(path, format!("attribute {name} missing or unreadable: {e}")))?;
        <[u64; 3]>::try_from(v)
            .map_err(|_| h5err(path, format!("attribute {name} must have 3 entries")))
    };
    let cells = triple("cells")?.map(|c| c as usize);
    let limit_cell = triple("limit_cell")?.map(|c| c as i64);
    let arrays =
        |prefix: &str, names: &[&str], required: bool| -> Result<Vec<Vec<f64>>, VizError> {
            let first = format!("{prefix}_{}", names[0]);
            if !required && f.dataset(&first).is_err() {
                return Ok(Vec::new());
            }
            names
                .iter()
                .map(|n| r.data::<f64>(&f, &format!("{prefix}_{n}")))
                .collect()
        };
    let attr = |name: &str| r.attr_f64(&f, name);
    let first_failure = attr("first_failure")?;
    let state = HexState {
        cells,
        ng: r.attr_u64(&f, "ng")? as usize,
        t: attr("t")?,
        cycle: r.attr_u64(&f, "cycle")?,
        t_end: attr("t_end")?,
        dt_last: attr("dt_last")?,
        dt_next: attr("dt_next")?,
        limit: (attr("limit_dt")?, limit_cell),
        boundary_work: attr("boundary_work")?,
        initial_energy: attr("initial_energy")?,
        max_energy: attr("max_energy")?,
        initial_mass: attr("initial_mass")?,
        zone_cycles: r.attr_u64(&f, "zone_cycles")?,
        retries: r.attr_u64(&f, "retries")?,
        first_failure: (!first_failure.is_nan()).then_some(first_failure),
        node: arrays("node", &HEX_NODE_ARRAYS, true)?,
        cell: arrays("cell", &HEX_CELL_ARRAYS, true)?,
        stress: arrays("stress", &HEX_STRESS_ARRAYS, false)?,
        ale: super::read_ale(&r, &f)?,
    };
    Ok(Checkpoint3 {
        state,
        scene: r.attr_str(&f, "scene")?,
        spall_version: r.attr_str(&f, "spall_version")?,
        file: path.to_path_buf(),
    })
}

/// The `format` attribute of a 3D field dump.
pub const FIELDS3_FORMAT: &str = "spall-fields-3d";

/// The corner `a = a₀ + 2a₁ + 4a₂` of spall's hexahedron at each position
/// of the XDMF/VTK hexahedron.
pub const XDMF_HEX_ORDER: [usize; 8] = [0, 1, 3, 2, 4, 5, 7, 6];

/// Each cell's nodes (indices into the block's `(nx+1)(ny+1)(nz+1)` nodes,
/// x fastest) in the XDMF hexahedron order, cells x fastest.
pub fn hex_connectivity(n: [usize; 3]) -> Vec<[i64; 8]> {
    let node = |i: usize, j: usize, k: usize| (i + (n[0] + 1) * (j + (n[1] + 1) * k)) as i64;
    let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                out.push(
                    XDMF_HEX_ORDER.map(|a| node(i + (a & 1), j + ((a >> 1) & 1), k + (a >> 2))),
                );
            }
        }
    }
    out
}

/// Write a 3D field dump of a block of `cells` (`nx × ny × nz`) from its
/// `cells.csv` and `nodes.csv` records (atomically).
pub fn write_fields3(
    path: &Path,
    t: f64,
    cycle: u64,
    cells: [usize; 3],
    nodes: &[NodeRecord3],
    records: &[CellRecord3],
) -> Result<(), VizError> {
    let (nn, nc) = (
        (cells[0] + 1) * (cells[1] + 1) * (cells[2] + 1),
        cells[0] * cells[1] * cells[2],
    );
    if nodes.len() != nn || records.len() != nc {
        return Err(h5err(
            path,
            format!(
                "a {cells:?} block has {nn} nodes and {nc} cells, not {} and {}",
                nodes.len(),
                records.len()
            ),
        ));
    }
    atomic_h5(path, |tmp| {
        let w = W { path: tmp };
        let f = hdf5::File::create(tmp).map_err(|e| h5err(tmp, format!("cannot create: {e}")))?;
        w.attr_str(&f, "format", FIELDS3_FORMAT)?;
        w.attr_f64(&f, "t", t)?;
        w.attr_u64(&f, "cycle", cycle)?;
        f.new_attr::<u64>()
            .shape(3)
            .create("cells")
            .and_then(|a| a.write_raw(&cells.map(|c| c as u64)))
            .map_err(|e| h5err(tmp, format!("attribute cells: {e}")))?;
        let xyz: Vec<f64> = nodes.iter().flat_map(|n| n.x).collect();
        let uvw: Vec<f64> = nodes.iter().flat_map(|n| n.u).collect();
        let hexes: Vec<i64> = hex_connectivity(cells).into_iter().flatten().collect();
        w.data(&f, "xyz", &[nn, 3], &xyz)?;
        w.data(&f, "uvw", &[nn, 3], &uvw)?;
        w.data(&f, "hexes", &[nc, 8], &hexes)?;
        let columns: [Vec<f64>; 8] = [
            records.iter().map(|c| c.level as f64).collect(),
            records.iter().map(|c| c.rho).collect(),
            records.iter().map(|c| c.p).collect(),
            records.iter().map(|c| c.e).collect(),
            records.iter().map(|c| c.eps_p).collect(),
            records.iter().map(|c| c.damage).collect(),
            records.iter().map(|c| c.volume).collect(),
            records.iter().map(|c| c.mass).collect(),
        ];
        for (name, v) in DUMP_FIELDS.iter().zip(&columns) {
            w.data(&f, name, &[nc], v)?;
        }
        f.flush()
            .map_err(|e| h5err(tmp, format!("cannot flush: {e}")))
    })
}

/// A 3D field dump read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Fields3 {
    /// Time (µs).
    pub t: f64,
    /// Cycle.
    pub cycle: u64,
    /// Cells per direction.
    pub cells: [usize; 3],
    /// Node positions.
    pub xyz: Vec<[f64; 3]>,
    /// Node velocities.
    pub uvw: Vec<[f64; 3]>,
    /// Each cell's nodes, XDMF order.
    pub hexes: Vec<[i64; 8]>,
    /// The columns of [`DUMP_FIELDS`](super::DUMP_FIELDS), one value per cell.
    pub columns: Vec<Vec<f64>>,
}

/// Read a dump written by [`write_fields3`].
pub fn read_fields3(path: &Path) -> Result<Fields3, VizError> {
    let f = open(path)?;
    let format = format_of(path, &f)?;
    if format != FIELDS3_FORMAT {
        return Err(h5err(path, format!("a {format} file, not a 3D field dump")));
    }
    let r = R { path };
    let cells: Vec<u64> = f
        .attr("cells")
        .and_then(|a| a.read_raw::<u64>())
        .map_err(|e| h5err(path, format!("attribute cells missing or unreadable: {e}")))?;
    let [nx, ny, nz] = cells[..] else {
        return Err(h5err(path, "attribute cells must have 3 entries"));
    };
    let cells = [nx as usize, ny as usize, nz as usize];
    let triples =
        |v: Vec<f64>| -> Vec<[f64; 3]> { v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect() };
    let xyz = triples(r.data(&f, "xyz")?);
    let uvw = triples(r.data(&f, "uvw")?);
    let hexes: Vec<[i64; 8]> = r
        .data::<i64>(&f, "hexes")?
        .chunks_exact(8)
        .map(|c| std::array::from_fn(|a| c[a]))
        .collect();
    let columns = DUMP_FIELDS
        .iter()
        .map(|name| r.data::<f64>(&f, name))
        .collect::<Result<Vec<_>, _>>()?;
    let (nn, nc) = (
        (cells[0] + 1) * (cells[1] + 1) * (cells[2] + 1),
        cells[0] * cells[1] * cells[2],
    );
    if xyz.len() != nn
        || uvw.len() != nn
        || hexes.len() != nc
        || columns.iter().any(|c| c.len() != nc)
    {
        return Err(h5err(
            path,
            format!("a {cells:?} block needs {nn} nodes and {nc} cells; the datasets disagree"),
        ));
    }
    Ok(Fields3 {
        t: r.attr_f64(&f, "t")?,
        cycle: r.attr_u64(&f, "cycle")?,
        cells,
        xyz,
        uvw,
        hexes,
        columns,
    })
}

/// One 3D dump of a series: its time, file (beside the XDMF), cells and
/// nodes.
#[derive(Clone, Debug, PartialEq)]
pub struct Dump3 {
    /// Time (µs).
    pub t: f64,
    /// File name.
    pub file: String,
    /// Cells.
    pub cells: usize,
    /// Nodes.
    pub nodes: usize,
}

/// The XDMF (version 3) text of a series of 3D dumps: a temporal
/// collection of unstructured `Hexahedron` grids with the cell fields and
/// the node velocity as a vector.
pub fn xdmf3_text(entries: &[Dump3]) -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n");
    s.push_str("<Xdmf Version=\"3.0\">\n  <Domain>\n");
    s.push_str("    <Grid Name=\"spall\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
    for e in entries {
        let (n, nn, file) = (e.cells, e.nodes, &e.file);
        let ind = "        ";
        let _ = writeln!(
            s,
            "      <Grid Name=\"t={:.6e}\" GridType=\"Uniform\">\n{ind}<Time Value=\"{:.17e}\"/>",
            e.t, e.t
        );
        let _ = writeln!(
            s,
            "{ind}<Topology TopologyType=\"Hexahedron\" NumberOfElements=\"{n}\">\n{ind}  <DataItem Dimensions=\"{n} 8\" NumberType=\"Int\" Precision=\"8\" Format=\"HDF\">{file}:/hexes</DataItem>\n{ind}</Topology>"
        );
        let _ = writeln!(
            s,
            "{ind}<Geometry GeometryType=\"XYZ\">\n{ind}  <DataItem Dimensions=\"{nn} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/xyz</DataItem>\n{ind}</Geometry>"
        );
        for f in DUMP_FIELDS {
            let _ = writeln!(
                s,
                "{ind}<Attribute Name=\"{f}\" AttributeType=\"Scalar\" Center=\"Cell\">\n{ind}  <DataItem Dimensions=\"{n}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/{f}</DataItem>\n{ind}</Attribute>"
            );
        }
        let _ = writeln!(
            s,
            "{ind}<Attribute Name=\"velocity\" AttributeType=\"Vector\" Center=\"Node\">\n{ind}  <DataItem Dimensions=\"{nn} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/uvw</DataItem>\n{ind}</Attribute>"
        );
        s.push_str("      </Grid>\n");
    }
    s.push_str("    </Grid>\n  </Domain>\n</Xdmf>\n");
    s
}

/// Write `fields.xdmf` (atomically) for the 3D dumps so far.
pub fn write_xdmf3(path: &Path, entries: &[Dump3]) -> Result<(), VizError> {
    atomic(path, |tmp| {
        std::fs::write(tmp, xdmf3_text(entries)).map_err(|source| VizError::Io {
            path: tmp.to_path_buf(),
            source,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use spall_solver::HexSimulation;
    use spall_solver::kernels::hex::geometry::{Hex, hex_volume};

    const NOH: &str = include_str!("../../../inputs/verify/noh_3d.toml");

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("spall-h5hex-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    /// The hexahedra of a dump, read back, have the volumes of
    /// `cells.csv`: the connectivity (XDMF order mapped back to spall's
    /// corners) and the node positions are the block's own.
    #[test]
    fn a_3d_dump_reads_back_with_the_volumes_of_its_cells() {
        let mut sim = HexSimulation::from_text(NOH, &["mesh.cells=[3,4,5]".into()]).expect("noh");
        for _ in 0..20 {
            sim.step().expect("step");
        }
        let (nodes, cells) = (sim.node_records(), sim.cell_records());
        let d = dir("dump");
        let path = d.join("fields_0.h5");
        write_fields3(&path, sim.time(), sim.cycle(), [3, 4, 5], &nodes, &cells).expect("write");
        let back = read_fields3(&path).expect("read");
        assert_eq!(
            (back.t, back.cycle, back.cells),
            (sim.time(), 20, [3, 4, 5])
        );
        assert_eq!(back.xyz, nodes.iter().map(|n| n.x).collect::<Vec<_>>());
        assert_eq!(back.uvw, nodes.iter().map(|n| n.u).collect::<Vec<_>>());
        for (h, c) in back.hexes.iter().zip(&cells) {
            let mut p: Hex = [[0.0; 3]; 8];
            for (pos, &a) in XDMF_HEX_ORDER.iter().enumerate() {
                p[a] = back.xyz[h[pos] as usize];
            }
            assert!(
                (hex_volume(&p) - c.volume).abs() < 1e-13 * c.volume,
                "{:?}: {} vs {}",
                c.ijk,
                hex_volume(&p),
                c.volume
            );
        }
        assert_eq!(
            back.columns[1],
            cells.iter().map(|c| c.rho).collect::<Vec<_>>()
        );
        // A wrong block shape is refused rather than written.
        assert!(write_fields3(&path, 0.0, 0, [3, 4, 6], &nodes, &cells).is_err());
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A 3D checkpoint reads back to the same state, bit for bit, with its
    /// scene; a foreign file is refused.
    #[test]
    fn a_3d_checkpoint_reads_back_to_the_same_state() {
        let mut sim = HexSimulation::from_text(NOH, &["mesh.cells=[3,4,5]".into()]).expect("noh");
        for _ in 0..7 {
            sim.step().expect("step");
        }
        let state = sim.run_state();
        let d = dir("checkpoint");
        let path = d.join("checkpoint_7.h5");
        write_checkpoint3(&path, &state, NOH).expect("write");
        let back = read_checkpoint3(&path).expect("read");
        assert_eq!(back.state, state);
        assert_eq!(back.scene, NOH);
        assert_eq!(back.state.first_failure, None);
        let dump = d.join("fields_0.h5");
        write_fields3(
            &dump,
            0.0,
            0,
            [3, 4, 5],
            &sim.node_records(),
            &sim.cell_records(),
        )
        .expect("dump");
        let e = read_checkpoint3(&dump).expect_err("a dump is not a checkpoint");
        assert!(e.to_string().contains("not a 3D checkpoint"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_xdmf_hexahedron_order_is_vtks_and_the_series_names_it() {
        // The VTK/XDMF hexahedron: the bottom face counter-clockwise seen
        // from above, then the top face above it. For the unit cube the
        // first three edges from node 0 are +x, +y (via node 3), +z.
        let c = hex_connectivity([1, 1, 1]);
        let pos = |n: i64| [(n & 1) as f64, ((n >> 1) & 1) as f64, ((n >> 2) & 1) as f64];
        let p = c[0].map(pos);
        assert_eq!(p[0], [0.0, 0.0, 0.0]);
        assert_eq!(p[1], [1.0, 0.0, 0.0]);
        assert_eq!(p[2], [1.0, 1.0, 0.0]);
        assert_eq!(p[3], [0.0, 1.0, 0.0]);
        assert_eq!(p[4], [0.0, 0.0, 1.0]);
        assert_eq!(p[6], [1.0, 1.0, 1.0]);
        // A real dump and its series: every DataItem names a dataset of its
        // dimensions.
        let mut sim = HexSimulation::from_text(NOH, &["mesh.cells=[3,4,5]".into()]).expect("noh");
        sim.step().expect("step");
        let d = dir("xdmf");
        write_fields3(
            &d.join("fields_0.h5"),
            sim.time(),
            1,
            [3, 4, 5],
            &sim.node_records(),
            &sim.cell_records(),
        )
        .expect("write");
        let text = xdmf3_text(&[Dump3 {
            t: sim.time(),
            file: "fields_0.h5".into(),
            cells: 60,
            nodes: 120,
        }]);
        let doc = crate::h5::tests::parse_xdmf(&text);
        let items = crate::h5::tests::data_items(doc.root(), &d);
        assert_eq!(items.len(), 3 + DUMP_FIELDS.len());
        let topo = doc
            .descendants()
            .find(|n| n.has_tag_name("Topology"))
            .expect("topology");
        assert_eq!(topo.attribute("TopologyType"), Some("Hexahedron"));
        assert_eq!(topo.attribute("NumberOfElements"), Some("60"));
        let geo = doc
            .descendants()
            .find(|n| n.has_tag_name("Geometry"))
            .expect("geometry");
        assert_eq!(geo.attribute("GeometryType"), Some("XYZ"));
        let vel = doc
            .descendants()
            .find(|n| n.attribute("Name") == Some("velocity"))
            .expect("velocity");
        assert_eq!(vel.attribute("Center"), Some("Node"));
        let _ = std::fs::remove_dir_all(&d);
    }
}
