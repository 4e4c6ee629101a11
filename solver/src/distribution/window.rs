//! Windows: a box of one patch's storage (interior and ghosts) packed into a
//! message by the rank that owns the patch and unpacked by another into a
//! patch of its own over that box. A rebuild of a level reads its sources
//! this way (the coarse cells a new fine patch refines, the old fine cells it
//! keeps): the reader indexes the window exactly as it would the source
//! patch, by level index, so what it computes does not depend on who owns
//! the source.
//!
//! A window carries a patch's state at time level n: node positions,
//! velocities and masses; cell material, mass, volume, density, energy,
//! pressure, sound speed and volume defect; with strength, the deviator,
//! εp, hardening, damage and the failure scatter.

use crate::boxes::IBox;
use crate::comm::Wire;
use crate::mesh::fields::Carried;
use crate::mesh::patch::Patch;

/// The storage box of patch `p` in level indices: its cells grown by its
/// ghost layers (the nodes of a box of cells run to `hi + 1`).
pub fn storage(p: &Patch) -> IBox<2> {
    p.cells.grow(p.ext.ng as i64)
}

/// The node arrays a window carries, in order: the state, then the mass.
fn node_arrays(p: &Patch) -> [&Vec<f64>; 5] {
    let [x, y, u, v] = p.node.state();
    [x, y, u, v, &p.node.mass]
}

/// Storage indices of the cells (`node` false) or nodes of box `b` (level
/// indices) in patch `p`, row by row.
fn indices(p: &Patch, b: IBox<2>, node: bool) -> impl Iterator<Item = usize> + '_ {
    let e = i64::from(node);
    let (lo, hi) = (b.lo, [b.hi[0] + e, b.hi[1] + e]);
    (lo[1]..=hi[1]).flat_map(move |j| {
        (lo[0]..=hi[0]).map(move |i| {
            let (li, lj) = p.local([i, j]);
            if node {
                p.ext.node(li, lj)
            } else {
                p.ext.cell(li, lj)
            }
        })
    })
}

/// Append box `b` (level indices, inside [`storage`]`(p)`) of patch `p`'s
/// state to `out`.
pub fn encode(p: &Patch, b: &IBox<2>, out: &mut Vec<u8>) {
    debug_assert!(storage(p).contains_box(b), "window {b:?} beyond the patch");
    let strength = p.cell.strength.as_ref();
    let defect = !p.cell.volume_defect.is_empty();
    let carried = p.carried();
    (b.lo, b.hi, [carried.strength(), carried.damage()], defect).encode(out);
    for a in node_arrays(p) {
        indices(p, *b, true).for_each(|n| a[n].encode(out));
    }
    for a in p.cell.state() {
        indices(p, *b, false).for_each(|c| a[c].encode(out));
    }
    indices(p, *b, false).for_each(|c| p.cell.material[c].encode(out));
    if defect {
        indices(p, *b, false).for_each(|c| p.cell.volume_defect[c].encode(out));
    }
    if let Some(s) = strength {
        for a in s.carried_state() {
            indices(p, *b, false).for_each(|c| a[c].encode(out));
        }
        if s.has_damage() {
            indices(p, *b, false).for_each(|c| s.failure_scale[c].encode(out));
        }
    }
}

/// Read one window from the front of `input`: a patch over the window's box
/// with no ghost layers, holding what [`encode`] packed.
pub fn decode(input: &mut &[u8]) -> Patch {
    let (lo, hi, [strength, damage], defect) =
        <([i64; 2], [i64; 2], [bool; 2], bool)>::decode(input);
    let b = IBox::new(lo, hi);
    let carried = match (strength, damage) {
        (false, _) => Carried::Fluid,
        (true, false) => Carried::Strength,
        (true, true) => Carried::Failure,
    };
    let mut w = Patch::new(b, 0, carried);
    let cells: Vec<usize> = indices(&w, b, false).collect();
    let nodes: Vec<usize> = indices(&w, b, true).collect();
    {
        let n = &mut w.node;
        for a in n.state_mut() {
            nodes.iter().for_each(|&k| a[k] = f64::decode(input));
        }
        nodes.iter().for_each(|&k| n.mass[k] = f64::decode(input));
    }
    let c = &mut w.cell;
    for a in c.state_mut() {
        cells.iter().for_each(|&k| a[k] = f64::decode(input));
    }
    cells
        .iter()
        .for_each(|&k| c.material[k] = u16::decode(input));
    if defect {
        c.volume_defect = vec![0.0; c.mass.len()];
        cells
            .iter()
            .for_each(|&k| c.volume_defect[k] = f64::decode(input));
    }
    if let Some(s) = c.strength.as_mut() {
        for a in s.carried_state_mut() {
            cells.iter().for_each(|&k| a[k] = f64::decode(input));
        }
        if s.has_damage() {
            cells
                .iter()
                .for_each(|&k| s.failure_scale[k] = f64::decode(input));
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A window read back holds, at every level index of its box, the bits
    /// the source patch holds there (ghosts included), and the next window
    /// in the same message starts where the first ends.
    #[test]
    fn a_window_holds_the_source_values_at_the_same_level_indices() {
        let cells = IBox::new([3, -2], [9, 4]);
        let mut p = Patch::new(cells, 2, true);
        let f = |k: usize, s: usize| ((k * 7919 + s * 104_729) % 1_000_003) as f64 * 1e-3 + 0.5;
        for (s, a) in [
            &mut p.node.x_0,
            &mut p.node.v_0,
            &mut p.node.mass,
            &mut p.cell.energy_0,
            &mut p.cell.sound_speed_0,
        ]
        .into_iter()
        .enumerate()
        {
            a.iter_mut().enumerate().for_each(|(k, v)| *v = f(k, s));
        }
        let st = p.cell.strength.as_mut().expect("strength");
        st.failure_scale
            .iter_mut()
            .enumerate()
            .for_each(|(k, v)| *v = f(k, 9));
        p.cell.volume_defect = (0..p.cell.mass.len()).map(|k| f(k, 11)).collect();
        p.cell
            .material
            .iter_mut()
            .enumerate()
            .for_each(|(k, m)| *m = (k % 3) as u16);
        let b = IBox::new([1, -4], [11, 0]);
        let second = IBox::new([5, 1], [5, 3]);
        let mut out = Vec::new();
        encode(&p, &b, &mut out);
        encode(&p, &second, &mut out);
        let mut input = out.as_slice();
        let w = decode(&mut input);
        let w2 = decode(&mut input);
        assert!(input.is_empty());
        assert_eq!((w.cells, w2.cells), (b, second));
        for (win, bx) in [(&w, b), (&w2, second)] {
            for g in bx.iter() {
                let (i, j) = p.local(g);
                let (wi, wj) = win.local(g);
                let (c, wc) = (p.ext.cell(i, j), win.ext.cell(wi, wj));
                assert_eq!(win.cell.energy_0[wc], p.cell.energy_0[c]);
                assert_eq!(win.cell.sound_speed_0[wc], p.cell.sound_speed_0[c]);
                assert_eq!(win.cell.material[wc], p.cell.material[c]);
                assert_eq!(win.cell.volume_defect[wc], p.cell.volume_defect[c]);
                let ws = win.cell.strength.as_ref().expect("strength");
                let ps = p.cell.strength.as_ref().expect("strength");
                assert_eq!(ws.failure_scale[wc], ps.failure_scale[c]);
                for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (n, wn) = (p.ext.node(i + di, j + dj), win.ext.node(wi + di, wj + dj));
                    assert_eq!(win.node.x_0[wn], p.node.x_0[n]);
                    assert_eq!(win.node.v_0[wn], p.node.v_0[n]);
                    assert_eq!(win.node.mass[wn], p.node.mass[n]);
                }
            }
        }
        // Without strength or defect, nothing of them travels.
        let q = Patch::new(cells, 2, false);
        let mut out = Vec::new();
        encode(&q, &second, &mut out);
        let w = decode(&mut out.as_slice());
        assert!(w.cell.strength.is_none() && w.cell.volume_defect.is_empty());
        // A box of 1 x 3 cells has 2 x 4 nodes; the header is the box and
        // three flags.
        let fluid = 4 * 8 + 3 + (5 * 8 + 6 * 3) * 8 + 3 * 2;
        assert_eq!(out.len(), fluid);
        // Strength without failure: the deviator, εp and hardening travel,
        // damage and the scatter do not.
        let q = Patch::new(cells, 2, Carried::Strength);
        let mut out = Vec::new();
        encode(&q, &second, &mut out);
        let w = decode(&mut out.as_slice());
        assert_eq!(w.carried(), Carried::Strength);
        assert!(
            w.cell
                .strength
                .as_ref()
                .is_some_and(|s| s.damage_0.is_empty())
        );
        assert_eq!(out.len(), fluid + 5 * 3 * 8);
    }
}
