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

/// Whether `x` is finite (neither infinite nor NaN), as `x × 0 = 0` (∞ × 0
/// and NaN × 0 are NaN): a multiply and a compare, which stay
/// floating-point vector instructions in a row loop (the compiler lowers
/// `f64::is_finite`, and `|x| < ∞`, which it rewrites to it, as a test of
/// the exponent bits: some twenty integer instructions per vector).
#[inline(always)]
pub fn finite(x: f64) -> bool {
    x * 0.0 == 0.0
}

/// `v[start..start + len]`, cut so that the compiler sees its length is
/// `len`: a row loop over `0..len` then needs no bounds check (a range
/// `start..start + len` does not tell it so, as the addition may wrap, and
/// a loop that keeps a bounds check ends its vector code with a vector's
/// worth of scalar iterations, several times the cost of the vector ones).
#[inline(always)]
pub fn cut(v: &[f64], start: usize, len: usize) -> &[f64] {
    &v[start..][..len]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finite_is_is_finite() {
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 2.0,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            f64::from_bits(0xfff8_0000_dead_beef),
            f64::from_bits(0x7fef_ffff_ffff_ffff),
        ];
        // And a sweep over exponents and signs with random mantissas.
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let sweep = (0..20_000).map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            f64::from_bits(state)
        });
        for x in specials.into_iter().chain(sweep) {
            assert_eq!(finite(x), x.is_finite(), "{x:e} ({:#x})", x.to_bits());
        }
    }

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
