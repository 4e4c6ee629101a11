//! Communication between the processes that share a hierarchy, behind a
//! small trait so that the distributed build (rsmpi) plugs in without
//! touching the numerics: [`Serial`] (one process), [`threads::ThreadComm`]
//! (ranks as threads of one process, which the tests use to run the
//! distributed code paths), and MPI.
//!
//! The trait has four primitives on bytes: an all-gather, a broadcast, a
//! sparse point-to-point exchange, and a barrier. Everything the solver
//! reduces is built on them here ([`ordered_sum`], [`min_loc`],
//! [`all_gather`]) so that results do not depend on the number of ranks:
//! each partial result carries the global position it belongs to (its
//! level and patch), and the partials are combined in that order on every
//! rank, exactly as one process would combine them.

#[cfg(feature = "mpi")]
pub mod mpi;
pub mod threads;

/// Communication between the processes that share a hierarchy.
pub trait Comm: Send + Sync + std::fmt::Debug {
    /// This process's rank.
    fn rank(&self) -> usize;
    /// Number of processes.
    fn size(&self) -> usize;
    /// Every rank's `local`, indexed by rank (on every rank).
    fn all_gather(&self, local: &[u8]) -> Vec<Vec<u8>>;
    /// Rank `root`'s `data`, on every rank.
    fn broadcast(&self, root: usize, data: &mut Vec<u8>);
    /// Every rank's `local`, indexed by rank, on rank `root`; nothing on
    /// the others (so only `root` ever holds the whole).
    fn gather(&self, root: usize, local: &[u8]) -> Vec<Vec<u8>> {
        let all = self.all_gather(local);
        if self.rank() == root { all } else { Vec::new() }
    }
    /// Send each `(destination, message)` and receive what the others sent
    /// here: `(source, message)`, sorted by source, then in the order each
    /// source sent them. Every rank calls it (with nothing to send, too).
    fn exchange(&self, outgoing: Vec<(usize, Vec<u8>)>) -> Vec<(usize, Vec<u8>)>;
    /// Wait until every rank has called it.
    fn barrier(&self);
    /// What this rank has communicated so far, when the communicator counts
    /// it ([`Metered`]).
    fn stats(&self) -> Option<CommStats> {
        None
    }
    /// Global minimum (exact in any order).
    fn min(&self, x: f64) -> f64 {
        if self.size() == 1 {
            return x;
        }
        self.all_gather(&x.to_le_bytes())
            .iter()
            .map(|b| f64::decode(&mut b.as_slice()))
            .fold(f64::INFINITY, f64::min)
    }
}

/// One process owns every patch.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Comm for Serial {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn all_gather(&self, local: &[u8]) -> Vec<Vec<u8>> {
        vec![local.to_vec()]
    }
    fn broadcast(&self, _root: usize, _data: &mut Vec<u8>) {}
    fn exchange(&self, outgoing: Vec<(usize, Vec<u8>)>) -> Vec<(usize, Vec<u8>)> {
        debug_assert!(outgoing.iter().all(|(d, _)| *d == 0));
        outgoing
    }
    fn barrier(&self) {}
}

/// What one rank has communicated: the counts a performance model needs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommStats {
    /// Collective calls (each all-gather, gather, broadcast, exchange and
    /// barrier).
    pub collectives: u64,
    /// All-gathers among them (the ordered reductions, minima with
    /// location, tag lists).
    pub all_gathers: u64,
    /// Sparse exchanges among them (ghost copies, coarse-fine transfers,
    /// regrid windows).
    pub exchanges: u64,
    /// Messages sent to other ranks: one per rank with data in an exchange,
    /// one per other rank in an all-gather, one per other rank in a
    /// broadcast from here, one in a gather to another rank.
    pub messages: u64,
    /// Bytes sent to other ranks, as counted for `messages`.
    pub bytes: u64,
    /// The exchanges' share of `messages`.
    pub exchange_messages: u64,
    /// The exchanges' share of `bytes`.
    pub exchange_bytes: u64,
    /// Wall time inside the communicator (transfers and waiting for the
    /// other ranks), seconds.
    pub seconds: f64,
}

impl Wire for CommStats {
    fn encode(&self, out: &mut Vec<u8>) {
        (
            self.collectives,
            self.all_gathers,
            self.exchanges,
            self.messages,
        )
            .encode(out);
        (
            self.bytes,
            self.exchange_messages,
            self.exchange_bytes,
            self.seconds,
        )
            .encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (collectives, all_gathers, exchanges, messages) = Wire::decode(input);
        let (bytes, exchange_messages, exchange_bytes, seconds) = Wire::decode(input);
        CommStats {
            collectives,
            all_gathers,
            exchanges,
            messages,
            bytes,
            exchange_messages,
            exchange_bytes,
            seconds,
        }
    }
}

/// The kinds of collective [`Metered`] tells apart.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    AllGather,
    Exchange,
    Other,
}

/// A communicator that counts what passes through another one
/// ([`CommStats`]); the results are the other one's.
#[derive(Debug)]
pub struct Metered<C: Comm> {
    inner: C,
    stats: std::sync::Mutex<CommStats>,
}

impl<C: Comm> Metered<C> {
    /// Count what `inner` communicates.
    pub fn new(inner: C) -> Self {
        Metered {
            inner,
            stats: std::sync::Mutex::new(CommStats::default()),
        }
    }

    fn count<R>(&self, kind: Kind, messages: u64, bytes: u64, f: impl FnOnce(&C) -> R) -> R {
        let t = std::time::Instant::now();
        let r = f(&self.inner);
        let dt = t.elapsed().as_secs_f64();
        // A poisoned lock only loses counts, never results.
        if let Ok(mut s) = self.stats.lock() {
            s.collectives += 1;
            s.messages += messages;
            s.bytes += bytes;
            s.seconds += dt;
            match kind {
                Kind::AllGather => s.all_gathers += 1,
                Kind::Exchange => {
                    s.exchanges += 1;
                    s.exchange_messages += messages;
                    s.exchange_bytes += bytes;
                }
                Kind::Other => {}
            }
        }
        r
    }
}

impl<C: Comm> Comm for Metered<C> {
    fn rank(&self) -> usize {
        self.inner.rank()
    }
    fn size(&self) -> usize {
        self.inner.size()
    }
    fn all_gather(&self, local: &[u8]) -> Vec<Vec<u8>> {
        let others = self.size() as u64 - 1;
        self.count(Kind::AllGather, others, others * local.len() as u64, |c| {
            c.all_gather(local)
        })
    }
    fn gather(&self, root: usize, local: &[u8]) -> Vec<Vec<u8>> {
        let (m, b) = if root == self.rank() {
            (0, 0)
        } else {
            (1, local.len() as u64)
        };
        self.count(Kind::Other, m, b, |c| c.gather(root, local))
    }
    fn broadcast(&self, root: usize, data: &mut Vec<u8>) {
        let (m, b) = if root == self.rank() {
            let others = self.size() as u64 - 1;
            (others, others * data.len() as u64)
        } else {
            (0, 0)
        };
        self.count(Kind::Other, m, b, |c| c.broadcast(root, data))
    }
    fn exchange(&self, outgoing: Vec<(usize, Vec<u8>)>) -> Vec<(usize, Vec<u8>)> {
        let me = self.rank();
        let mut to: Vec<usize> = outgoing
            .iter()
            .filter(|(d, _)| *d != me)
            .map(|(d, _)| *d)
            .collect();
        to.sort_unstable();
        to.dedup();
        let bytes: usize = outgoing
            .iter()
            .filter(|(d, _)| *d != me)
            .map(|(_, m)| m.len())
            .sum();
        self.count(Kind::Exchange, to.len() as u64, bytes as u64, |c| {
            c.exchange(outgoing)
        })
    }
    fn barrier(&self) {
        self.count(Kind::Other, 0, 0, |c| c.barrier())
    }
    fn stats(&self) -> Option<CommStats> {
        self.stats.lock().ok().map(|s| *s)
    }
}

/// Values that travel in messages: a fixed little-endian encoding.
pub trait Wire: Sized {
    /// Append the encoding of `self`.
    fn encode(&self, out: &mut Vec<u8>);
    /// Read one value from the front of `input`, advancing it.
    fn decode(input: &mut &[u8]) -> Self;
}

fn take<const N: usize>(input: &mut &[u8]) -> [u8; N] {
    let (head, rest) = input.split_at(N);
    *input = rest;
    head.try_into().expect("length checked by split_at")
}

macro_rules! wire_number {
    ($($t:ty),*) => {$(
        impl Wire for $t {
            fn encode(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn decode(input: &mut &[u8]) -> Self {
                <$t>::from_le_bytes(take(input))
            }
        }
    )*};
}
wire_number!(f64, u64, i64, u32, u16);

impl Wire for usize {
    fn encode(&self, out: &mut Vec<u8>) {
        (*self as u64).encode(out)
    }
    fn decode(input: &mut &[u8]) -> Self {
        u64::decode(input) as usize
    }
}

impl Wire for bool {
    fn encode(&self, out: &mut Vec<u8>) {
        out.push(u8::from(*self));
    }
    fn decode(input: &mut &[u8]) -> Self {
        take::<1>(input)[0] != 0
    }
}

impl<T: Wire, const N: usize> Wire for [T; N] {
    fn encode(&self, out: &mut Vec<u8>) {
        self.iter().for_each(|v| v.encode(out));
    }
    fn decode(input: &mut &[u8]) -> Self {
        std::array::from_fn(|_| T::decode(input))
    }
}

impl<A: Wire, B: Wire> Wire for (A, B) {
    fn encode(&self, out: &mut Vec<u8>) {
        self.0.encode(out);
        self.1.encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let a = A::decode(input);
        (a, B::decode(input))
    }
}

impl<A: Wire, B: Wire, C: Wire> Wire for (A, B, C) {
    fn encode(&self, out: &mut Vec<u8>) {
        self.0.encode(out);
        self.1.encode(out);
        self.2.encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let a = A::decode(input);
        let b = B::decode(input);
        (a, b, C::decode(input))
    }
}

impl<A: Wire, B: Wire, C: Wire, D: Wire> Wire for (A, B, C, D) {
    fn encode(&self, out: &mut Vec<u8>) {
        self.0.encode(out);
        self.1.encode(out);
        self.2.encode(out);
        self.3.encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let a = A::decode(input);
        let b = B::decode(input);
        let c = C::decode(input);
        (a, b, c, D::decode(input))
    }
}

/// Encode a slice of values.
pub fn encode_all<T: Wire>(values: &[T]) -> Vec<u8> {
    let mut out = Vec::new();
    values.iter().for_each(|v| v.encode(&mut out));
    out
}

/// Decode a whole message of values.
pub fn decode_all<T: Wire>(mut input: &[u8]) -> Vec<T> {
    let mut out = Vec::new();
    while !input.is_empty() {
        out.push(T::decode(&mut input));
    }
    out
}

/// Send `out[r]` to each rank `r` it holds something for (one message per
/// rank, built by the caller) and receive what the others sent here (by
/// source, as [`Comm::exchange`]).
pub fn exchange_per_rank(comm: &dyn Comm, out: Vec<Vec<u8>>) -> Vec<(usize, Vec<u8>)> {
    comm.exchange(
        out.into_iter()
            .enumerate()
            .filter(|(_, m)| !m.is_empty())
            .collect(),
    )
}

/// Every rank's items, concatenated in rank order (on every rank).
pub fn all_gather<T: Wire>(comm: &dyn Comm, local: &[T]) -> Vec<T> {
    if comm.size() == 1 {
        return decode_all(&encode_all(local));
    }
    comm.all_gather(&encode_all(local))
        .iter()
        .flat_map(|b| decode_all::<T>(b))
        .collect()
}

/// Every rank's items, concatenated in rank order, on rank `root`; empty on
/// the others.
pub fn gather<T: Wire>(comm: &dyn Comm, root: usize, local: &[T]) -> Vec<T> {
    if comm.size() == 1 {
        return decode_all(&encode_all(local));
    }
    comm.gather(root, &encode_all(local))
        .iter()
        .flat_map(|b| decode_all::<T>(b))
        .collect()
}

/// The sum of partial results that each belong to a global position `key`
/// (a level and patch number, say; each key once over all ranks), added in
/// the order of the keys on every rank, from −0 (the identity of floating
/// point addition, as `Iterator::sum`): the same bits as one process adding
/// its patches in order, for any number of ranks. One process with its
/// partials in key order (as the solver makes them) allocates nothing.
pub fn ordered_sum<const N: usize>(comm: &dyn Comm, partials: &[(u64, [f64; N])]) -> [f64; N] {
    if comm.size() == 1 && partials.windows(2).all(|w| w[0].0 < w[1].0) {
        return add_in_order(partials);
    }
    sum_in_key_order(all_gather(comm, partials))
}

/// The sum of every rank's partials, gathered by the caller (each key once),
/// as [`ordered_sum`] adds them: sorted by key, added from −0.
pub fn sum_in_key_order<const N: usize>(mut all: Vec<(u64, [f64; N])>) -> [f64; N] {
    all.sort_by_key(|(k, _)| *k);
    debug_assert!(all.windows(2).all(|w| w[0].0 < w[1].0), "keys repeat");
    add_in_order(&all)
}

/// Partials added in the order given, from −0.
fn add_in_order<const N: usize>(parts: &[(u64, [f64; N])]) -> [f64; N] {
    let mut sum = [-0.0; N];
    for (_, v) in parts {
        for (s, x) in sum.iter_mut().zip(v) {
            *s += x;
        }
    }
    sum
}

/// The smallest value over all ranks and where it is, ties broken by the
/// smaller key (a level, patch and cell, say), so every rank agrees and the
/// answer does not depend on the rank count. `None` when no rank has one.
pub fn min_loc<K: Wire + Ord + Copy>(comm: &dyn Comm, local: Option<(f64, K)>) -> Option<(f64, K)> {
    let mine: Vec<(f64, K)> = local.into_iter().collect();
    let all = if comm.size() == 1 {
        mine
    } else {
        all_gather(comm, &mine)
    };
    all.into_iter().reduce(|a, b| {
        if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) {
            b
        } else {
            a
        }
    })
}

/// Whether `x` holds on every rank.
pub fn all(comm: &dyn Comm, x: bool) -> bool {
    if comm.size() == 1 {
        return x;
    }
    all_gather(comm, &[x]).into_iter().all(|v| v)
}

/// Whether `x` holds on some rank.
pub fn any(comm: &dyn Comm, x: bool) -> bool {
    if comm.size() == 1 {
        return x;
    }
    all_gather(comm, &[x]).into_iter().any(|v| v)
}

/// Every rank's outcome, on every rank: `local` where every rank succeeded,
/// else the first failure by rank (rank 0's as it is, another's named by
/// its rank), so all ranks go on or stop together. One process: `local`.
pub fn first_error<T>(comm: &dyn Comm, local: Result<T, String>) -> Result<T, String> {
    if comm.size() == 1 {
        return local;
    }
    let mine = match &local {
        Ok(_) => Vec::new(),
        Err(e) => e.as_bytes().to_vec(),
    };
    let all = comm.all_gather(&mine);
    match all.iter().position(|m| !m.is_empty()) {
        None => local,
        Some(0) => Err(String::from_utf8_lossy(&all[0]).into_owned()),
        Some(r) => Err(format!("rank {r}: {}", String::from_utf8_lossy(&all[r]))),
    }
}

/// Rank `root`'s values, on every rank.
pub fn broadcast<T: Wire>(comm: &dyn Comm, root: usize, values: &mut Vec<T>) {
    if comm.size() == 1 {
        return;
    }
    let mut bytes = encode_all(values);
    comm.broadcast(root, &mut bytes);
    *values = decode_all(&bytes);
}

#[cfg(test)]
mod tests {
    use super::threads::ThreadComm;
    use super::*;

    #[test]
    fn serial_owns_everything_and_reduces_to_itself() {
        let c = Serial;
        assert_eq!(c.min(2.5), 2.5);
        assert_eq!((c.rank(), c.size()), (0, 1));
        assert_eq!(ordered_sum(&c, &[(3, [1.0]), (1, [2.0])]), [3.0]);
        assert_eq!(min_loc(&c, Some((2.0, 7u64))), Some((2.0, 7)));
        assert_eq!(min_loc::<u64>(&c, None), None);
        let got = c.exchange(vec![(0, vec![1, 2]), (0, vec![3])]);
        assert_eq!(got, vec![(0, vec![1, 2]), (0, vec![3])]);
    }

    #[test]
    fn values_survive_the_wire() {
        let v: Vec<(u64, [f64; 2])> =
            vec![(7, [1.5, -0.0]), (u64::MAX, [f64::MIN_POSITIVE, 3e300])];
        let back: Vec<(u64, [f64; 2])> = decode_all(&encode_all(&v));
        assert_eq!(back.len(), 2);
        for (a, b) in v.iter().zip(&back) {
            assert_eq!(a.0, b.0);
            assert_eq!(a.1.map(f64::to_bits), b.1.map(f64::to_bits));
        }
        let t: Vec<(usize, i64, bool)> = vec![(3, -9, true), (0, i64::MIN, false)];
        assert_eq!(decode_all::<(usize, i64, bool)>(&encode_all(&t)), t);
    }

    /// Partial sums of values whose order matters in floating point (a
    /// large value and many small ones), spread over 1 to 5 ranks in
    /// different ways: always the bits of the sum in key order.
    #[test]
    fn an_ordered_sum_is_the_same_for_any_rank_count_and_spread() {
        let n = 40u64;
        // A large first value: each later one is rounded away in key order,
        // not in reverse order.
        let value = |k: u64| {
            if k == 0 {
                1e16
            } else {
                0.9 + (k as f64).sin() * 1e-3
            }
        };
        let serial = ordered_sum(
            &Serial,
            &(0..n).map(|k| (k, [value(k)])).collect::<Vec<_>>(),
        );
        for ranks in 1..=5 {
            for spread in [0u64, 1, 2] {
                let owner = move |k: u64| match spread {
                    0 => (k % ranks as u64) as usize,
                    1 => ((k * ranks as u64) / n) as usize,
                    _ => ((k * 7 + 3) % ranks as u64) as usize,
                };
                let results = ThreadComm::run(ranks, move |c| {
                    let mine: Vec<(u64, [f64; 1])> = (0..n)
                        .filter(|&k| owner(k) == c.rank())
                        .map(|k| (k, [value(k)]))
                        .collect();
                    ordered_sum(c, &mine)
                });
                for r in results {
                    assert_eq!(
                        r[0].to_bits(),
                        serial[0].to_bits(),
                        "{ranks} ranks, spread {spread}"
                    );
                }
            }
        }
        // Not the same as adding in another order (so the test can fail).
        let mut reversed = 0.0;
        for k in (0..n).rev() {
            reversed += value(k);
        }
        assert_ne!(reversed.to_bits(), serial[0].to_bits());
    }

    #[test]
    fn a_metered_communicator_counts_messages_and_bytes_and_passes_results_on() {
        let results = ThreadComm::run(3, |c| {
            let m = Metered::new(c.clone());
            let r = m.rank();
            let gathered = all_gather(&m, &[r as u64]);
            let mut b = if r == 0 { vec![7u8; 10] } else { Vec::new() };
            m.broadcast(0, &mut b);
            // Rank r sends 4 bytes to each other rank and 2 to itself.
            let out: Vec<(usize, Vec<u8>)> = (0..3)
                .map(|d| (d, vec![0u8; if d == r { 2 } else { 4 }]))
                .collect();
            let got = m.exchange(out);
            m.barrier();
            (gathered, b, got.len(), m.stats().expect("counted"))
        });
        for (r, (gathered, b, got, st)) in results.into_iter().enumerate() {
            assert_eq!(gathered, vec![0, 1, 2]);
            assert_eq!(b, vec![7u8; 10]);
            assert_eq!(got, 3);
            assert_eq!(st.collectives, 4);
            assert_eq!((st.all_gathers, st.exchanges), (1, 1));
            assert_eq!((st.exchange_messages, st.exchange_bytes), (2, 8));
            // All-gather: 8 bytes to each of 2 others; broadcast from rank 0:
            // 10 bytes to each of 2 others; exchange: 4 bytes to 2 others.
            let bcast = if r == 0 { (2, 20) } else { (0, 0) };
            assert_eq!(st.messages, 2 + bcast.0 + 2, "rank {r}");
            assert_eq!(st.bytes, 16 + bcast.1 + 8, "rank {r}");
            assert!(st.seconds >= 0.0);
        }
        assert_eq!(Serial.stats(), None);
    }

    #[test]
    fn the_first_error_by_rank_reaches_every_rank() {
        let got = ThreadComm::run(3, |c| {
            let r = c.rank();
            let mine: Result<usize, String> = if r == 0 { Ok(r) } else { Err(format!("e{r}")) };
            let all_ok = first_error(c, Ok::<usize, String>(r));
            (first_error(c, mine), all_ok)
        });
        for (r, (e, ok)) in got.into_iter().enumerate() {
            assert_eq!(e, Err("rank 1: e1".to_string()), "rank {r}");
            assert_eq!(ok, Ok(r));
        }
        let root = ThreadComm::run(2, |c| {
            first_error(
                c,
                if c.rank() == 0 {
                    Err("disk full".to_string())
                } else {
                    Ok(())
                },
            )
        });
        assert!(root.iter().all(|e| *e == Err("disk full".to_string())));
        assert_eq!(
            first_error(&Serial, Err::<(), _>("x".into())),
            Err("x".into())
        );
    }

    #[test]
    fn min_loc_breaks_ties_by_the_smaller_key_on_every_rank() {
        let results = ThreadComm::run(4, |c| {
            let r = c.rank() as u64;
            // Ranks 1 and 3 tie on the value; rank 2 has none.
            let local = match r {
                0 => Some((2.0, (0u64, 9u64))),
                1 => Some((1.0, (2, 5))),
                2 => None,
                _ => Some((1.0, (1, 7))),
            };
            min_loc(c, local)
        });
        assert!(
            results.iter().all(|r| *r == Some((1.0, (1, 7)))),
            "{results:?}"
        );
        let none = ThreadComm::run(3, |c| min_loc::<u64>(c, None));
        assert!(none.iter().all(Option::is_none));
    }

    #[test]
    fn all_gather_broadcast_and_the_sparse_exchange_deliver_in_order() {
        let results = ThreadComm::run(3, |c| {
            let r = c.rank();
            // Variable lengths: rank r sends r + 1 values.
            let gathered = all_gather(c, &vec![r as u64; r + 1]);
            let at_one = gather(c, 1, &vec![r as u64; r + 1]);
            assert_eq!(at_one.is_empty(), r != 1, "rank {r}");
            if r == 1 {
                assert_eq!(at_one, gathered);
            }
            let mut b = if r == 2 { vec![4.5, 6.5] } else { Vec::new() };
            broadcast(c, 2, &mut b);
            // Each rank sends two messages to the next one and one to itself.
            let next = (r + 1) % 3;
            let got = c.exchange(vec![
                (next, vec![r as u8, 0]),
                (r, vec![r as u8, 9]),
                (next, vec![r as u8, 1]),
            ]);
            let flags = (all(c, r != 1), any(c, r == 1), c.min(r as f64 - 0.5));
            (gathered, b, got, flags)
        });
        for (r, (gathered, b, got, flags)) in results.into_iter().enumerate() {
            assert_eq!(gathered, vec![0, 1, 1, 2, 2, 2]);
            assert_eq!(b, vec![4.5, 6.5]);
            let prev = (r + 2) % 3;
            let mut want = vec![
                (prev, vec![prev as u8, 0]),
                (prev, vec![prev as u8, 1]),
                (r, vec![r as u8, 9]),
            ];
            want.sort_by_key(|(s, _)| *s);
            assert_eq!(got, want, "rank {r}");
            assert_eq!(flags, (false, true, -0.5));
        }
    }
}
