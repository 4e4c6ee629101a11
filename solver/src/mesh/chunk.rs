//! Chunk buffers of the row kernels. A kernel whose results collect in a
//! local buffer of `N` values (which cannot alias its inputs, so its loop
//! compiles to vector code without run-time overlap checks) copies them
//! out into the field rows with [`store`].

/// Copy the first `dst.len()` (at most `N`) values of a chunk buffer into
/// `dst` (`N` a multiple of 32). A full chunk is copied as fixed-size
/// pieces of 32 values, which the compiler turns into inline vector moves;
/// a copy of run-time length
/// (the last, short chunk of a row) is a call to `memcpy`, whose fixed
/// cost at these sizes is about that of the copy itself (the force kernel
/// alone made 17 such calls per chunk).
#[inline(always)]
pub fn store<const N: usize>(dst: &mut [f64], src: &[f64; N]) {
    const PIECE: usize = 32;
    const { assert!(N.is_multiple_of(PIECE), "chunk buffers hold whole pieces") };
    let n = dst.len();
    if n == N {
        let (d, s) = (dst.as_chunks_mut::<PIECE>().0, src.as_chunks::<PIECE>().0);
        for (d, s) in d.iter_mut().zip(s) {
            *d = *s;
        }
    } else {
        dst.copy_from_slice(&src[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_and_partial_chunks_copy_exactly_their_values() {
        let src: [f64; 64] = std::array::from_fn(|k| k as f64 + 0.5);
        for n in 0..=64 {
            let mut dst = vec![-1.0; n + 3];
            store(&mut dst[1..1 + n], &src);
            assert_eq!(dst[0], -1.0);
            assert_eq!(&dst[1..1 + n], &src[..n]);
            assert!(dst[1 + n..].iter().all(|&v| v == -1.0), "n = {n}");
        }
    }
}
