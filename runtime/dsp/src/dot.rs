//! Dot products of words of two signed halfwords ([`crate::pack_i16`]):
//! `SMLAD`s on the target, `PMADDWD` on x86-64.

/// `acc` plus the dot product of `w` and `x`, words of two signed
/// halfwords each ([`pack_i16`](crate::pack_i16)): [`dual_multiply_add`](crate::dual_multiply_add) over the words,
/// wrapping in i32 (exact where the caller keeps the sum in range; a
/// wrapping sum is the same in any order).
///
/// ```
/// use runtime_dsp::{dot_pairs, pack_i16};
/// let w = [pack_i16(1, -2), pack_i16(3, 4), pack_i16(-5, 6)];
/// let x = [pack_i16(7, 8), pack_i16(-9, 10), pack_i16(11, 12)];
/// assert_eq!(dot_pairs(&w, &x, 100), 100 + 7 - 16 - 27 + 40 - 55 + 72);
/// ```
///
/// On Armv7E-M, one `SMLAD` a word. On x86-64, `PMADDWD` (SSE2) four
/// words at a time: the same products and sums, where the twin of
/// `SMLAD` takes about eight instructions a word.
#[inline(always)]
pub fn dot_pairs<const N: usize>(w: &[u32; N], x: &[u32; N], acc: i32) -> i32 {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        crate::x86::dot_pairs(w, x, acc)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        w.iter()
            .zip(x)
            .fold(acc, |acc, (w, x)| crate::dual_multiply_add(*w, *x, acc))
    }
}

/// [`dot_pairs`](crate::dot_pairs) of four rows with the same `x`, each from its own start
/// in `acc`.
///
/// On Armv7E-M, a pass over `x` for the four (each word of `x` read once,
/// four `SMLAD`s); on x86-64, for a multiple of four words, `PMADDWD`s
/// into one register per row and the four rows' lanes added across by
/// one transposition (where four [`dot_pairs`](crate::dot_pairs) each add
/// their own lanes); elsewhere four [`dot_pairs`](crate::dot_pairs).
#[inline(always)]
pub fn dot_pairs4<const N: usize>(rows: [&[u32; N]; 4], x: &[u32; N], acc: [i32; 4]) -> [i32; 4] {
    #[cfg(dsp)]
    {
        let mut acc = acc;
        for (k, x) in x.iter().enumerate() {
            let [a, b, c, d] = rows.map(|row| row.get(k).copied().unwrap_or(0));
            acc = [
                crate::dual_multiply_add(a, *x, acc[0]),
                crate::dual_multiply_add(b, *x, acc[1]),
                crate::dual_multiply_add(c, *x, acc[2]),
                crate::dual_multiply_add(d, *x, acc[3]),
            ];
        }
        acc
    }
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    if N.is_multiple_of(4) {
        return crate::x86::dot_pairs4(rows, x, acc);
    }
    #[cfg(not(dsp))]
    {
        let [a, b, c, d] = rows;
        [
            dot_pairs(a, x, acc[0]),
            dot_pairs(b, x, acc[1]),
            dot_pairs(c, x, acc[2]),
            dot_pairs(d, x, acc[3]),
        ]
    }
}

/// Per lane j, [`dot_pairs`](crate::dot_pairs)`(rows[j], x, acc[j])`: four rows of two
/// words against the same `x` (a GRU gate's sums for four units).
///
/// ```
/// use runtime_dsp::{dot_pairs, dot_pairs_lanes, pack_i16};
/// let rows = [[pack_i16(1, 2), pack_i16(3, 4)], [pack_i16(-5, 6), pack_i16(7, -8)],
///             [pack_i16(9, 0), pack_i16(0, 9)], [pack_i16(-1, -1), pack_i16(-1, -1)]];
/// let x = [pack_i16(2, 3), pack_i16(4, 5)];
/// let want: [i32; 4] = core::array::from_fn(|j| dot_pairs(&rows[j], &x, j as i32));
/// assert_eq!(dot_pairs_lanes(&rows, &x, [0, 1, 2, 3]), want);
/// ```
///
/// On x86-64, two `PMADDWD`s and an add of their lanes' halves for the
/// four; elsewhere four [`dot_pairs`](crate::dot_pairs).
#[inline(always)]
pub fn dot_pairs_lanes(rows: &[[u32; 2]; 4], x: &[u32; 2], acc: [i32; 4]) -> [i32; 4] {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        crate::x86::dot_pairs_lanes(rows, x, acc)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        let mut out = acc;
        for (o, row) in out.iter_mut().zip(rows) {
            *o = dot_pairs(row, x, *o);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pack_i16;
    use crate::testing::draws;

    #[test]
    fn dot_products_of_pairs_are_the_dual_multiply_adds_in_order() {
        // Every length to 11 (the x86 form's chunks of four, two and one),
        // halves at the ends of i16 (where the sums wrap).
        let halves = [i16::MIN, -129, -1, 0, 1, 77, 128, i16::MAX];
        let word = |k: usize, salt: usize| {
            let h = |i: usize| halves[(i * 7 + salt * 3) % halves.len()];
            pack_i16(h(2 * k), h(2 * k + 1 + salt))
        };
        fn check<const N: usize>(word: &impl Fn(usize, usize) -> u32) {
            let w: [u32; N] = core::array::from_fn(|k| word(k, 0));
            let x: [u32; N] = core::array::from_fn(|k| word(k, 1));
            let want = w
                .iter()
                .zip(&x)
                .fold(-5, |acc, (w, x)| crate::dual_multiply_add(*w, *x, acc));
            assert_eq!(dot_pairs(&w, &x, -5), want, "N = {N}");
            let rows = [&w, &x, &w, &x];
            let got = dot_pairs4(rows, &x, [1, 2, 3, 4]);
            let one = |row: &[u32; N], acc| dot_pairs(row, &x, acc);
            assert_eq!(got, [one(&w, 1), one(&x, 2), one(&w, 3), one(&x, 4)]);
        }
        check::<0>(&word);
        check::<1>(&word);
        check::<2>(&word);
        check::<3>(&word);
        check::<4>(&word);
        check::<5>(&word);
        check::<6>(&word);
        check::<7>(&word);
        check::<8>(&word);
        check::<11>(&word);
        check::<12>(&word);
        let wrapping = [pack_i16(i16::MIN, i16::MIN); 4];
        assert_eq!(dot_pairs(&wrapping, &wrapping, 0), 0);
    }

    /// The actor's rows (eight words), drawn: the four-row form (on x86-64
    /// its transposed sums) is four dot products.
    #[test]
    fn four_rows_of_eight_words_are_four_dot_products() {
        let mut next = draws(0x1357_9bdf);
        for _ in 0..10_000 {
            let rows: [[u32; 8]; 4] = core::array::from_fn(|_| core::array::from_fn(|_| next()));
            let x: [u32; 8] = core::array::from_fn(|_| next());
            let acc: [i32; 4] = core::array::from_fn(|_| next() as i32);
            let want: [i32; 4] = core::array::from_fn(|j| dot_pairs(&rows[j], &x, acc[j]));
            let [a, b, c, d] = &rows;
            assert_eq!(dot_pairs4([a, b, c, d], &x, acc), want);
        }
    }

    #[test]
    fn four_rows_of_pairs_are_four_dot_products() {
        let mut next = draws(0x7777_1111);
        for _ in 0..10_000 {
            let rows: [[u32; 2]; 4] = core::array::from_fn(|_| [next(), next()]);
            let x = [next(), next()];
            let acc: [i32; 4] = core::array::from_fn(|_| next() as i32);
            let want: [i32; 4] = core::array::from_fn(|j| dot_pairs(&rows[j], &x, acc[j]));
            assert_eq!(dot_pairs_lanes(&rows, &x, acc), want);
        }
    }
}
