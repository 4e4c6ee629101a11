//! [`Comm`] over MPI (the `mpi` crate, rsmpi): the processes of an `mpirun`
//! job share one hierarchy. Every primitive is one MPI collective on the
//! world communicator (an all-gather of the lengths, then of the bytes; a
//! broadcast of the length, then of the bytes; an all-to-all of the byte
//! counts, then of the messages), so the ranks meet in the same order in
//! every call, as the solver's collectives require.
//!
//! MPI is initialised by the program (it owns the [`mpi::environment::Universe`]
//! and keeps it until the run ends) with at least
//! [`mpi::Threading::Serialized`]: the solver calls MPI from one thread at a
//! time (its driver thread; the kernels that run in parallel on a rank's
//! worker threads never communicate).

use super::Comm;
use mpi::Count;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::*;

/// This process's place in the MPI world communicator.
#[derive(Clone, Copy, Debug)]
pub struct MpiComm {
    rank: usize,
    size: usize,
}

impl MpiComm {
    /// The world communicator of an initialised MPI (`universe` proves it is,
    /// and must outlive every call).
    pub fn world(universe: &mpi::environment::Universe) -> Self {
        let w = universe.world();
        MpiComm {
            rank: w.rank() as usize,
            size: w.size() as usize,
        }
    }

    fn comm(&self) -> SimpleCommunicator {
        SimpleCommunicator::world()
    }
}

/// A byte count as MPI counts it; messages of 2 GiB and more do not fit one
/// MPI call, which no step of the solver comes near.
fn count(n: usize) -> Count {
    Count::try_from(n).expect("an MPI message under 2 GiB")
}

/// Real memory of no length, for an empty buffer.
static NOTHING: [u8; 1] = [0];

/// `bytes`, or, when empty, an empty slice of real memory: an empty
/// `&[u8]`'s dangling address is 1, which MPI reads as MPI_IN_PLACE.
fn addressed(bytes: &[u8]) -> &[u8] {
    if bytes.is_empty() {
        &NOTHING[..0]
    } else {
        bytes
    }
}

/// Receive one part per rank of the given byte counts, one after the other
/// in a buffer that `fill` (the MPI call) writes through its partition;
/// the parts, by rank.
fn receive_parts(
    counts: &[Count],
    fill: impl FnOnce(&mut PartitionMut<'_, [u8], &[Count], &[Count]>),
) -> Vec<Vec<u8>> {
    let displs = displacements(counts);
    let total: usize = counts.iter().map(|&c| c as usize).sum();
    // Never an empty buffer's dangling address (see `addressed`).
    let mut all = vec![0u8; total.max(1)];
    fill(&mut PartitionMut::new(
        &mut all[..total],
        counts,
        &displs[..],
    ));
    counts
        .iter()
        .zip(&displs)
        .map(|(&c, &d)| all[d as usize..(d + c) as usize].to_vec())
        .collect()
}

/// Displacements of consecutive parts of the given lengths.
fn displacements(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |at, &c| {
            let d = *at;
            *at += c;
            Some(d)
        })
        .collect()
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_gather(&self, local: &[u8]) -> Vec<Vec<u8>> {
        let w = self.comm();
        let mut counts: Vec<Count> = vec![0; self.size];
        w.all_gather_into(&count(local.len()), &mut counts[..]);
        receive_parts(&counts, |part| {
            w.all_gather_varcount_into(addressed(local), part)
        })
    }

    fn gather(&self, root: usize, local: &[u8]) -> Vec<Vec<u8>> {
        let w = self.comm();
        let r = w.process_at_rank(root as i32);
        if self.rank != root {
            r.gather_into(&count(local.len()));
            r.gather_varcount_into(addressed(local));
            return Vec::new();
        }
        let mut counts: Vec<Count> = vec![0; self.size];
        r.gather_into_root(&count(local.len()), &mut counts[..]);
        receive_parts(&counts, |part| {
            r.gather_varcount_into_root(addressed(local), part)
        })
    }

    fn broadcast(&self, root: usize, data: &mut Vec<u8>) {
        let w = self.comm();
        let r = w.process_at_rank(root as i32);
        let mut len = data.len() as u64;
        r.broadcast_into(&mut len);
        data.resize(len as usize, 0);
        if len > 0 {
            r.broadcast_into(&mut data[..]);
        }
    }

    fn exchange(&self, outgoing: Vec<(usize, Vec<u8>)>) -> Vec<(usize, Vec<u8>)> {
        let w = self.comm();
        // Per destination, its messages in the order given, each after its
        // length (8 bytes, little endian).
        let mut per: Vec<Vec<u8>> = vec![Vec::new(); self.size];
        for (dest, msg) in outgoing {
            let to = &mut per[dest];
            to.extend_from_slice(&(msg.len() as u64).to_le_bytes());
            to.extend_from_slice(&msg);
        }
        let send_counts: Vec<Count> = per.iter().map(|m| count(m.len())).collect();
        let mut recv_counts: Vec<Count> = vec![0; self.size];
        w.all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        let send: Vec<u8> = per.concat();
        let send_displs = displacements(&send_counts);
        let parts = receive_parts(&recv_counts, |part_in| {
            let part_out = Partition::new(addressed(&send), &send_counts[..], &send_displs[..]);
            w.all_to_all_varcount_into(&part_out, part_in)
        });
        let mut got = Vec::new();
        for (source, part) in parts.iter().enumerate() {
            let mut part = part.as_slice();
            while !part.is_empty() {
                let (len, rest) = part.split_at(8);
                let len = u64::from_le_bytes(len.try_into().expect("8 bytes")) as usize;
                let (msg, rest) = rest.split_at(len);
                got.push((source, msg.to_vec()));
                part = rest;
            }
        }
        got
    }

    fn barrier(&self) {
        self.comm().barrier();
    }
}
