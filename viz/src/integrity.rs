//! The integrity record of every HDF5 file spall writes (checkpoints, their
//! per-rank parts, field dumps): 32 bytes appended after the HDF5 data,
//!
//! ```text
//! "SPALLSUM" | length of the HDF5 data (u64 LE) | CRC-32 of it (u64 LE) | "SPALLEND"
//! ```
//!
//! written into the temporary file before the rename that gives the file its
//! name, so a file under its name is either whole and sealed or absent. A
//! reader checks the record before the HDF5 library opens the file: a
//! truncated, extended or damaged file (a flipped bit in its metadata used to
//! crash the library) is refused naming the file and what is wrong. The HDF5
//! library, h5py and ParaView ignore bytes after the end of the HDF5 data, so
//! sealed files stay ordinary HDF5 files.

use crate::VizError;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

/// First eight bytes of the record.
const HEAD: &[u8; 8] = b"SPALLSUM";
/// Last eight bytes of the record.
const TAIL: &[u8; 8] = b"SPALLEND";
/// Length of the record.
pub const RECORD_LEN: u64 = 32;

fn err(path: &Path, what: impl Into<String>) -> VizError {
    VizError::Hdf5 {
        path: path.to_path_buf(),
        what: what.into(),
    }
}

/// CRC-32 of the first `len` bytes of `file` (from its start).
fn crc_of(file: &mut std::fs::File, len: u64) -> std::io::Result<u32> {
    file.seek(SeekFrom::Start(0))?;
    let mut h = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut left = len;
    while left > 0 {
        let n = (left.min(buf.len() as u64)) as usize;
        file.read_exact(&mut buf[..n])?;
        h.update(&buf[..n]);
        left -= n as u64;
    }
    Ok(h.finalize())
}

/// Append the integrity record to the complete, closed HDF5 file `path`.
pub fn seal(path: &Path) -> Result<(), VizError> {
    let io = |e: std::io::Error| err(path, format!("cannot seal the file: {e}"));
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let crc = crc_of(&mut f, len).map_err(io)?;
    let mut rec = Vec::with_capacity(RECORD_LEN as usize);
    rec.extend_from_slice(HEAD);
    rec.extend_from_slice(&len.to_le_bytes());
    rec.extend_from_slice(&u64::from(crc).to_le_bytes());
    rec.extend_from_slice(TAIL);
    f.seek(SeekFrom::End(0)).map_err(io)?;
    f.write_all(&rec).map_err(io)?;
    f.sync_all().map_err(io)
}

/// Check the integrity record of `path` (before any HDF5 call touches it).
pub fn verify(path: &Path) -> Result<(), VizError> {
    let io = |e: std::io::Error| err(path, format!("cannot read: {e}"));
    let mut f = std::fs::File::open(path).map_err(io)?;
    let meta = f.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(err(path, "not a regular file"));
    }
    let size = meta.len();
    let unsealed = "no spall integrity record at its end: not a file spall wrote, or one cut short (a checkpoint or field dump ends in a record of its length and checksum)";
    if size < RECORD_LEN {
        return Err(err(path, unsealed));
    }
    let mut rec = [0u8; RECORD_LEN as usize];
    f.seek(SeekFrom::Start(size - RECORD_LEN)).map_err(io)?;
    f.read_exact(&mut rec).map_err(io)?;
    if &rec[..8] != HEAD || &rec[24..] != TAIL {
        return Err(err(path, unsealed));
    }
    let word = |k: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&rec[k..k + 8]);
        u64::from_le_bytes(b)
    };
    let (len, crc) = (word(8), word(16));
    if len != size - RECORD_LEN {
        return Err(err(
            path,
            format!(
                "damaged: its integrity record says {len} bytes of data, the file holds {}",
                size - RECORD_LEN
            ),
        ));
    }
    let now = crc_of(&mut f, len).map_err(io)?;
    if u64::from(now) != crc {
        return Err(err(
            path,
            format!(
                "damaged: its checksum is {now:08x}, the integrity record written with it says {crc:08x} (a byte changed since spall wrote it)"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sealed(dir: &Path, bytes: &[u8]) -> std::path::PathBuf {
        let p = dir.join("f.h5");
        std::fs::write(&p, bytes).expect("write");
        seal(&p).expect("seal");
        p
    }

    fn tmpdir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("spall-integrity-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        d
    }

    #[test]
    fn a_sealed_file_verifies_and_every_flipped_bit_is_found() {
        let d = tmpdir("flip");
        let data: Vec<u8> = (0..300u32).map(|i| (i * 7 % 251) as u8).collect();
        let p = sealed(&d, &data);
        verify(&p).expect("intact");
        let good = std::fs::read(&p).expect("read");
        assert_eq!(good.len() as u64, data.len() as u64 + RECORD_LEN);
        for byte in 0..good.len() {
            for bit in [0u8, 3, 7] {
                let mut bad = good.clone();
                bad[byte] ^= 1 << bit;
                std::fs::write(&p, &bad).expect("write");
                assert!(
                    verify(&p).is_err(),
                    "flip of bit {bit} in byte {byte} passed"
                );
            }
        }
    }

    #[test]
    fn truncated_extended_and_unsealed_files_are_refused_by_name() {
        let d = tmpdir("cut");
        let p = sealed(&d, &[1u8; 1000]);
        let good = std::fs::read(&p).expect("read");
        for cut in [1usize, 31, 32, 33, 500, good.len()] {
            std::fs::write(&p, &good[..good.len() - cut]).expect("write");
            let e = verify(&p).expect_err("cut").to_string();
            assert!(e.contains("f.h5"), "{e}");
        }
        let mut longer = good.clone();
        longer.extend_from_slice(&[0u8; 5]);
        std::fs::write(&p, &longer).expect("write");
        assert!(verify(&p).is_err());
        // A record copied from another file with another length.
        let mut moved = vec![9u8; 10];
        moved.extend_from_slice(&good[good.len() - 32..]);
        std::fs::write(&p, &moved).expect("write");
        let e = verify(&p).expect_err("moved").to_string();
        assert!(e.contains("1000 bytes"), "{e}");
    }
}
