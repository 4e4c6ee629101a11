//! Ranks as threads of one process: [`ThreadComm`] implements [`Comm`] over
//! shared memory, so the distributed code paths (ownership, copy plans,
//! ordered reductions) run and are tested without an MPI launcher. Each
//! collective is a rendezvous: every rank deposits its part, the last one to
//! arrive publishes the whole, and every rank reads it before the next
//! collective can complete.

use super::Comm;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

/// One rank of a group of threads that communicate through shared memory.
#[derive(Debug, Clone)]
pub struct ThreadComm {
    rank: usize,
    hub: Arc<Hub>,
}

#[derive(Debug)]
struct Hub {
    size: usize,
    state: Mutex<State>,
    wake: Condvar,
}

#[derive(Debug, Default)]
struct State {
    /// Completed collectives.
    generation: u64,
    /// Parts deposited for the collective in progress, by rank.
    parts: Vec<Option<Vec<u8>>>,
    arrived: usize,
    /// The parts of the last completed collective.
    result: Arc<Vec<Vec<u8>>>,
    /// A rank panicked: the others stop instead of waiting for it.
    failed: bool,
}

impl ThreadComm {
    /// The `size` ranks of a new group.
    pub fn group(size: usize) -> Vec<ThreadComm> {
        assert!(size >= 1, "a group has at least one rank");
        let hub = Arc::new(Hub {
            size,
            state: Mutex::new(State {
                parts: vec![None; size],
                ..State::default()
            }),
            wake: Condvar::new(),
        });
        (0..size)
            .map(|rank| ThreadComm {
                rank,
                hub: hub.clone(),
            })
            .collect()
    }

    /// Run `f` on `size` ranks, each on a thread of its own, and return
    /// their results by rank. A panic on one rank stops the others and is
    /// passed on.
    pub fn run<R: Send>(size: usize, f: impl Fn(&ThreadComm) -> R + Sync) -> Vec<R> {
        let comms = Self::group(size);
        std::thread::scope(|s| {
            let handles: Vec<_> = comms
                .iter()
                .map(|c| {
                    let f = &f;
                    s.spawn(move || {
                        let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(c)));
                        if out.is_err() {
                            let mut st = c.lock();
                            st.failed = true;
                            c.hub.wake.notify_all();
                        }
                        out
                    })
                })
                .collect();
            let results: Vec<_> = handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|e| Err(e)))
                .collect();
            results
                .into_iter()
                .map(|r| r.unwrap_or_else(|e| std::panic::resume_unwind(e)))
                .collect()
        })
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A rank that panicked while holding the lock leaves it poisoned;
        // the state is still consistent (every write completes under it).
        self.hub.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Deposit `part`, wait for every rank's, and return them all by rank.
    fn collective(&self, part: Vec<u8>) -> Arc<Vec<Vec<u8>>> {
        let mut st = self.lock();
        assert!(!st.failed, "another rank panicked");
        let generation = st.generation;
        st.parts[self.rank] = Some(part);
        st.arrived += 1;
        if st.arrived == self.hub.size {
            let all: Vec<Vec<u8>> = st
                .parts
                .iter_mut()
                .map(|p| p.take().unwrap_or_default())
                .collect();
            st.result = Arc::new(all);
            st.arrived = 0;
            st.generation += 1;
            self.hub.wake.notify_all();
            return st.result.clone();
        }
        while st.generation == generation {
            assert!(!st.failed, "another rank panicked");
            st = self.hub.wake.wait(st).unwrap_or_else(|e| e.into_inner());
        }
        st.result.clone()
    }
}

impl Comm for ThreadComm {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.hub.size
    }

    fn all_gather(&self, local: &[u8]) -> Vec<Vec<u8>> {
        self.collective(local.to_vec()).as_ref().clone()
    }

    fn broadcast(&self, root: usize, data: &mut Vec<u8>) {
        let part = if self.rank == root {
            std::mem::take(data)
        } else {
            Vec::new()
        };
        *data = self.collective(part)[root].clone();
    }

    fn exchange(&self, outgoing: Vec<(usize, Vec<u8>)>) -> Vec<(usize, Vec<u8>)> {
        // Each rank's part: its messages as (destination, length, bytes).
        let mut part = Vec::new();
        for (dest, msg) in &outgoing {
            part.extend_from_slice(&(*dest as u64).to_le_bytes());
            part.extend_from_slice(&(msg.len() as u64).to_le_bytes());
            part.extend_from_slice(msg);
        }
        let all = self.collective(part);
        let mut got = Vec::new();
        for (source, part) in all.iter().enumerate() {
            let mut rest = part.as_slice();
            while !rest.is_empty() {
                let dest = u64::from_le_bytes(rest[..8].try_into().expect("8 bytes")) as usize;
                let len = u64::from_le_bytes(rest[8..16].try_into().expect("8 bytes")) as usize;
                if dest == self.rank {
                    got.push((source, rest[16..16 + len].to_vec()));
                }
                rest = &rest[16 + len..];
            }
        }
        got
    }

    fn barrier(&self) {
        self.collective(Vec::new());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn many_collectives_in_a_row_stay_in_step() {
        let out = ThreadComm::run(4, |c| {
            let mut sum = 0u64;
            for round in 0..200u64 {
                let parts = c.all_gather(&(round * 10 + c.rank() as u64).to_le_bytes());
                sum += parts
                    .iter()
                    .map(|b| u64::from_le_bytes(b[..8].try_into().expect("8")))
                    .sum::<u64>();
            }
            sum
        });
        let want: u64 = (0..200u64).map(|r| 4 * r * 10 + 6).sum();
        assert!(out.iter().all(|&s| s == want), "{out:?}");
    }

    #[test]
    fn a_panic_on_one_rank_stops_the_group() {
        let r = std::panic::catch_unwind(|| {
            ThreadComm::run(3, |c| {
                if c.rank() == 1 {
                    panic!("rank 1 fails");
                }
                c.barrier();
                c.barrier();
            })
        });
        assert!(r.is_err());
    }
}
