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
        let displs = displacements(&counts);
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        // Empty slices must point at memory: an empty `&[u8]`'s dangling
        // address is 1, which MPI reads as MPI_IN_PLACE.
        let pad = [0u8; 1];
        let send = if local.is_empty() { &pad[..0] } else { local };
        let mut all = vec![0u8; total.max(1)];
        {
            let mut part = PartitionMut::new(&mut all[..total], &counts[..], &displs[..]);
            w.all_gather_varcount_into(send, &mut part);
        }
        counts
            .iter()
            .zip(&displs)
            .map(|(&c, &d)| all[d as usize..(d + c) as usize].to_vec())
            .collect()
    }

    fn gather(&self, root: usize, local: &[u8]) -> Vec<Vec<u8>> {
        let w = self.comm();
        let r = w.process_at_rank(root as i32);
        let pad = [0u8; 1];
        let send = if local.is_empty() { &pad[..0] } else { local };
        if self.rank != root {
            r.gather_into(&count(local.len()));
            r.gather_varcount_into(send);
            return Vec::new();
        }
        let mut counts: Vec<Count> = vec![0; self.size];
        r.gather_into_root(&count(local.len()), &mut counts[..]);
        let displs = displacements(&counts);
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        let mut all = vec![0u8; total.max(1)];
        {
            let mut part = PartitionMut::new(&mut all[..total], &counts[..], &displs[..]);
            r.gather_varcount_into_root(send, &mut part);
        }
        counts
            .iter()
            .zip(&displs)
            .map(|(&c, &d)| all[d as usize..(d + c) as usize].to_vec())
            .collect()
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
        let mut send: Vec<u8> = per.concat();
        // Never an empty buffer's dangling address (see `all_gather`).
        let sent = send.len();
        send.push(0);
        let send_displs = displacements(&send_counts);
        let recv_displs = displacements(&recv_counts);
        let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
        let mut recv = vec![0u8; total.max(1)];
        {
            let part_out = Partition::new(&send[..sent], &send_counts[..], &send_displs[..]);
            let mut part_in =
                PartitionMut::new(&mut recv[..total], &recv_counts[..], &recv_displs[..]);
            w.all_to_all_varcount_into(&part_out, &mut part_in);
        }
        let mut got = Vec::new();
        for (source, (&c, &d)) in recv_counts.iter().zip(&recv_displs).enumerate() {
            let mut part = &recv[d as usize..(d + c) as usize];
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
