//! The Armv7E-M SIMD instructions the runtime's kernels are built on, each
//! behind a safe function with a portable twin of the same result.
//!
//! On `thumbv7em-*` targets (Cortex-M4, M7), each function is its one
//! instruction (stable inline assembly: the intrinsics of `core::arch::arm`
//! are not stable), and [`gather_pairs`] one loop of them; elsewhere it is
//! plain Rust. The two give the same value for every input: the
//! instructions are exact integer arithmetic, the firmware's parity test
//! (`tests/tests/firmware_qemu.rs`) checks the runtime's decisions on the
//! target against the host's, byte for byte, and the QEMU board's
//! `kernels` example checks [`gather_pairs`] against its twin,
//! [`gather_pairs_portably`], on the target.
//!
//! ```
//! use runtime_dsp::{dual_multiply_add, pack_cell, pack_i16, sad_u8x2};
//! // |3 - 7| + |9 - 2|: the Manhattan distance of two cells.
//! assert_eq!(sad_u8x2(pack_cell(3, 9), pack_cell(7, 2)), 11);
//! // 2 * -3 + -4 * 5 + 100.
//! assert_eq!(dual_multiply_add(pack_i16(2, -4), pack_i16(-3, 5), 100), 74);
//! ```
#![no_std]
#![deny(missing_docs)]
#![deny(unsafe_op_in_unsafe_fn)]

/// Two bytes (a cell's column `x` in the low byte, its row `y` in the
/// high), the form [`sad_u8x2`] takes.
#[inline(always)]
pub const fn pack_cell(x: u8, y: u8) -> u16 {
    x as u16 | (y as u16) << 8
}

/// Two halfwords in a word, `low` in bits 0-15: the form
/// [`dual_multiply_add`] takes.
#[inline(always)]
pub const fn pack_i16(low: i16, high: i16) -> u32 {
    low as u16 as u32 | (high as u16 as u32) << 16
}

/// int8 values widened to i16 and packed in pairs ([`pack_i16`]), as
/// [`dual_multiply_add`] takes them: `x[2k]` low and `x[2k + 1]` high in
/// word k; a missing value (an odd length, or fewer than 2 PAIRS values)
/// is 0, values beyond 2 PAIRS are left out.
///
/// ```
/// assert_eq!(runtime_dsp::pack_i8_pairs::<2>(&[1, -1, 2]), [0xffff_0001, 0x0000_0002]);
/// ```
#[inline(always)]
pub fn pack_i8_pairs<const PAIRS: usize>(x: &[i8]) -> [u32; PAIRS] {
    let mut out = [0u32; PAIRS];
    for (word, pair) in out.iter_mut().zip(x.chunks(2)) {
        let low = pair.first().copied().unwrap_or(0);
        let high = pair.get(1).copied().unwrap_or(0);
        *word = pack_i16(low.into(), high.into());
    }
    out
}

/// |a0 - b0| + |a1 - b1| of the bytes of `a` and `b` (cells packed by
/// [`pack_cell`]): the Manhattan distance of two cells, at most 510.
///
/// On Armv7E-M, `USAD8` (which adds the absolute differences of the four
/// bytes of two words; the upper two are zero here).
///
/// The compiler is told the bound, so that a table of 512 entries needs no
/// mask or check of the distance.
#[inline(always)]
pub fn sad_u8x2(a: u16, b: u16) -> u32 {
    let d = sad_u8x4(u32::from(a), u32::from(b));
    // SAFETY: two bytes of each word are zero, so the sum has two terms
    // of at most 255 each (for the instruction as for its twin).
    unsafe { core::hint::assert_unchecked(d <= 510) };
    d
}

/// The sum of the absolute differences of the four bytes of `a` and `b`:
/// for cells packed by [`pack_cell`] (upper bytes zero), the same as
/// [`sad_u8x2`], for a caller that keeps them in words.
///
/// ```
/// use runtime_dsp::{pack_cell, sad_u8x2, sad_u8x4};
/// let (a, b) = (pack_cell(3, 250), pack_cell(200, 7));
/// assert_eq!(sad_u8x4(a.into(), b.into()), sad_u8x2(a, b));
/// assert_eq!(sad_u8x4(0x0102_0304, 0x0403_0201), 3 + 1 + 1 + 3);
/// ```
///
/// On Armv7E-M, `USAD8`. At most 1,020 (four terms of at most 255 each),
/// which the compiler is told.
#[inline(always)]
pub fn sad_u8x4(a: u32, b: u32) -> u32 {
    let d = sad_u8x4_unbounded(a, b);
    // SAFETY: the sum of four absolute differences of bytes, each at most
    // 255 (for the instruction as for its twin).
    unsafe { core::hint::assert_unchecked(d <= 1020) };
    d
}

#[inline(always)]
fn sad_u8x4_unbounded(a: u32, b: u32) -> u32 {
    #[cfg(dsp)]
    {
        let d: u32;
        // SAFETY: USAD8 reads and writes only the named registers: no
        // memory, no stack, no flags.
        unsafe {
            core::arch::asm!(
                "usad8 {d}, {a}, {b}",
                d = lateout(reg) d,
                a = in(reg) a,
                b = in(reg) b,
                options(pure, nomem, nostack, preserves_flags)
            );
        }
        d
    }
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        // PSADBW: the same sum, over the low four bytes of each register
        // (the upper ones zero).
        use core::arch::x86_64::{_mm_cvtsi32_si128, _mm_cvtsi128_si32, _mm_sad_epu8};
        // SAFETY: the build enables SSE2 (every x86-64 has it), the
        // intrinsics' one requirement; they read only their arguments.
        unsafe {
            let d = _mm_sad_epu8(_mm_cvtsi32_si128(a as i32), _mm_cvtsi32_si128(b as i32));
            _mm_cvtsi128_si32(d) as u32
        }
    }
    #[cfg(all(not(dsp), not(all(target_arch = "x86_64", target_feature = "sse2"))))]
    {
        a.to_le_bytes()
            .iter()
            .zip(b.to_le_bytes())
            .map(|(x, y)| u32::from(x.abs_diff(y)))
            .sum()
    }
}

/// `acc + a_low * b_low + a_high * b_high`, the halves of `a` and `b`
/// signed 16-bit (words of [`pack_i16`]), wrapping in i32 as the
/// instruction does (callers keep their sums in range, where it is exact).
///
/// On Armv7E-M, `SMLAD`: two multiply-adds in one instruction.
#[inline(always)]
pub fn dual_multiply_add(a: u32, b: u32, acc: i32) -> i32 {
    #[cfg(dsp)]
    {
        let d: i32;
        // SAFETY: SMLAD reads and writes only the named registers (it sets
        // the Q flag on overflow, which nothing here reads).
        unsafe {
            core::arch::asm!(
                "smlad {d}, {a}, {b}, {acc}",
                d = lateout(reg) d,
                a = in(reg) a,
                b = in(reg) b,
                acc = in(reg) acc,
                options(pure, nomem, nostack)
            );
        }
        d
    }
    #[cfg(not(dsp))]
    {
        let half = |w: u32, shift: u32| i32::from((w >> shift) as u16 as i16);
        acc.wrapping_add(half(a, 0).wrapping_mul(half(b, 0)))
            .wrapping_add(half(a, 16).wrapping_mul(half(b, 16)))
    }
}

/// `acc` plus the dot product of `w` and `x`, words of two signed
/// halfwords each ([`pack_i16`]): [`dual_multiply_add`] over the words,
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
        x86::dot_pairs(w, x, acc)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        w.iter()
            .zip(x)
            .fold(acc, |acc, (w, x)| dual_multiply_add(*w, *x, acc))
    }
}

/// Two dot products of two words each, ([`dot_pairs`]`(w, x, b)`,
/// `dot_pairs(u, h, c)`): a GRU gate's input and recurrent sums.
///
/// ```
/// use runtime_dsp::{dot_pairs, dot_pairs_twice, pack_i16};
/// let (w, x) = ([pack_i16(1, 2), pack_i16(3, 4)], [pack_i16(5, 6), pack_i16(7, 8)]);
/// let (u, h) = ([pack_i16(-1, 9), pack_i16(0, 2)], [pack_i16(3, -3), pack_i16(1, 1)]);
/// assert_eq!(dot_pairs_twice((&w, &x, 10), (&u, &h, -10)), (dot_pairs(&w, &x, 10), dot_pairs(&u, &h, -10)));
/// ```
///
/// On Armv7E-M, four `SMLAD`s. On x86-64, one `PMADDWD` of the four
/// words side by side and one add of neighbouring lanes for both.
#[inline(always)]
pub fn dot_pairs_twice(
    (w, x, b): (&[u32; 2], &[u32; 2], i32),
    (u, h, c): (&[u32; 2], &[u32; 2], i32),
) -> (i32, i32) {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        x86::dot_pairs_twice((w, x, b), (u, h, c))
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        (dot_pairs(w, x, b), dot_pairs(u, h, c))
    }
}

/// [`dot_pairs`] of four rows with the same `x`, each from its own start
/// in `acc`.
///
/// On Armv7E-M, a pass over `x` for the four (each word of `x` read once,
/// four `SMLAD`s); elsewhere four [`dot_pairs`].
#[inline(always)]
pub fn dot_pairs4<const N: usize>(rows: [&[u32; N]; 4], x: &[u32; N], acc: [i32; 4]) -> [i32; 4] {
    #[cfg(dsp)]
    {
        let mut acc = acc;
        for (k, x) in x.iter().enumerate() {
            let [a, b, c, d] = rows.map(|row| row.get(k).copied().unwrap_or(0));
            acc = [
                dual_multiply_add(a, *x, acc[0]),
                dual_multiply_add(b, *x, acc[1]),
                dual_multiply_add(c, *x, acc[2]),
                dual_multiply_add(d, *x, acc[3]),
            ];
        }
        acc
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

/// The x86-64 forms of the sums (SSE2, which every x86-64 has).
#[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
mod x86 {
    use core::arch::x86_64::{
        __m128i, _mm_add_epi32, _mm_add_ps, _mm_and_ps, _mm_castps_si128, _mm_castsi128_ps,
        _mm_cmplt_ps, _mm_cmpord_ps, _mm_cvtsi32_si128, _mm_cvtsi128_si32, _mm_cvttps_epi32,
        _mm_loadl_epi64, _mm_loadu_ps, _mm_loadu_si128, _mm_madd_epi16, _mm_max_ps, _mm_min_ps,
        _mm_or_ps, _mm_set1_ps, _mm_setzero_ps, _mm_setzero_si128, _mm_shuffle_epi32,
        _mm_shuffle_ps, _mm_storeu_si128, _mm_unpacklo_epi64,
    };

    /// [`super::dot_pairs_lanes`]: rows 0 and 1 in one register, 2 and 3
    /// in another, `x` twice in a third; `PMADDWD` gives each row's two
    /// halves of its sum in neighbouring lanes, which two `SHUFPS` gather
    /// into the even and the odd halves of the four rows, added.
    #[inline(always)]
    pub(super) fn dot_pairs_lanes(rows: &[[u32; 2]; 4], x: &[u32; 2], acc: [i32; 4]) -> [i32; 4] {
        // SAFETY: the build enables SSE2, the intrinsics' one requirement;
        // the loads read the 32 bytes of `rows` (two halves of 16), the 8
        // of `x` and the 16 of `acc`, the store writes the 16 of `out`.
        unsafe {
            let rows = rows.as_ptr().cast::<__m128i>();
            let low = _mm_loadu_si128(rows);
            let high = _mm_loadu_si128(rows.add(1));
            let x = _mm_loadl_epi64(x.as_ptr().cast::<__m128i>());
            let x = _mm_unpacklo_epi64(x, x);
            let (low, high) = (
                _mm_castsi128_ps(_mm_madd_epi16(low, x)),
                _mm_castsi128_ps(_mm_madd_epi16(high, x)),
            );
            let even = _mm_castps_si128(_mm_shuffle_ps::<0b10_00_10_00>(low, high));
            let odd = _mm_castps_si128(_mm_shuffle_ps::<0b11_01_11_01>(low, high));
            let acc = _mm_loadu_si128(acc.as_ptr().cast::<__m128i>());
            let mut out = [0i32; 4];
            let sum = _mm_add_epi32(acc, _mm_add_epi32(even, odd));
            _mm_storeu_si128(out.as_mut_ptr().cast::<__m128i>(), sum);
            out
        }
    }

    /// [`super::round_to_i8x4`]: NaN lanes to 0 (`CMPORDPS`), then a half
    /// with the lane's sign (one for 0 and above, as the scalar form's
    /// `y >= 0` test; a NaN is 0 by then, and 0 + 0.5 truncates to 0 as
    /// NaN converts to 0), the sum clamped to [-127, 127] (where the
    /// saturating conversion, the `SSAT` and the maximum take any value
    /// beyond) and truncated.
    #[inline(always)]
    pub(super) fn round_to_i8x4(y: [f32; 4]) -> [i8; 4] {
        // SAFETY: the build enables SSE2, the intrinsics' one requirement;
        // the load reads the 16 bytes of `y`, the store writes 16 of `out`.
        unsafe {
            let y = _mm_loadu_ps(y.as_ptr());
            let y = _mm_and_ps(y, _mm_cmpord_ps(y, y));
            let negative = _mm_cmplt_ps(y, _mm_setzero_ps());
            let half = _mm_or_ps(_mm_set1_ps(0.5), _mm_and_ps(negative, _mm_set1_ps(-0.0)));
            let rounded = _mm_add_ps(y, half);
            let clamped = _mm_min_ps(_mm_max_ps(rounded, _mm_set1_ps(-127.0)), _mm_set1_ps(127.0));
            let mut wide = [0i32; 4];
            _mm_storeu_si128(
                wide.as_mut_ptr().cast::<__m128i>(),
                _mm_cvttps_epi32(clamped),
            );
            wide.map(|w| w as i8)
        }
    }

    /// [`super::cells4`]: `MAXPS` with 0 first (it gives its second operand
    /// for a NaN lane: 0), then `MINPS` with `last` (exact in f32), so that
    /// `CVTTPS2DQ` truncates a value of [0, last]: what the saturating
    /// conversion and the clamp give (a value in (-1, 0) truncates to 0
    /// either way, one in (last, last + 1) to `last`).
    #[inline(always)]
    pub(super) fn cells4(pos: [f32; 4], last: u16) -> [u32; 4] {
        // SAFETY: the build enables SSE2, the intrinsics' one requirement;
        // the loads and the store are of the four-lane arrays themselves.
        unsafe {
            let p = _mm_loadu_ps(pos.as_ptr());
            let clamped = _mm_min_ps(
                _mm_max_ps(p, _mm_setzero_ps()),
                _mm_set1_ps(f32::from(last)),
            );
            let mut out = [0u32; 4];
            _mm_storeu_si128(
                out.as_mut_ptr().cast::<__m128i>(),
                _mm_cvttps_epi32(clamped),
            );
            out
        }
    }

    /// [`super::dot_pairs_twice`]: `w` and `u` side by side, `x` and `h`
    /// side by side, one `PMADDWD`; lanes 0 + 1 and 2 + 3.
    #[inline(always)]
    pub(super) fn dot_pairs_twice(
        (w, x, b): (&[u32; 2], &[u32; 2], i32),
        (u, h, c): (&[u32; 2], &[u32; 2], i32),
    ) -> (i32, i32) {
        // SAFETY: the build enables SSE2, the intrinsics' one requirement;
        // each load reads the 8 bytes of one array of two words.
        unsafe {
            let pair = |a: &[u32; 2], b: &[u32; 2]| {
                _mm_unpacklo_epi64(
                    _mm_loadl_epi64(a.as_ptr().cast::<__m128i>()),
                    _mm_loadl_epi64(b.as_ptr().cast::<__m128i>()),
                )
            };
            let products = _mm_madd_epi16(pair(w, u), pair(x, h));
            let sums = _mm_add_epi32(products, _mm_shuffle_epi32::<0b10_11_00_01>(products));
            let first = _mm_cvtsi128_si32(sums);
            let second = _mm_cvtsi128_si32(_mm_shuffle_epi32::<0b00_00_00_10>(sums));
            (b.wrapping_add(first), c.wrapping_add(second))
        }
    }

    /// [`super::dot_pairs`]: `PMADDWD` on four words (eight halfwords) at a
    /// time, then two, then one; the lanes added at the end (wrapping, as
    /// `PADDD` adds).
    #[inline(always)]
    pub(super) fn dot_pairs<const N: usize>(w: &[u32; N], x: &[u32; N], acc: i32) -> i32 {
        let (w4, w_rest) = w.as_chunks::<4>();
        let (x4, x_rest) = x.as_chunks::<4>();
        let (w2, w1) = w_rest.as_chunks::<2>();
        let (x2, x1) = x_rest.as_chunks::<2>();
        // SAFETY: the build enables SSE2, the intrinsics' one requirement;
        // each load reads the 16 or 8 bytes of one chunk (unaligned loads).
        unsafe {
            let mut sum = _mm_setzero_si128();
            for (a, b) in w4.iter().zip(x4) {
                let a = _mm_loadu_si128(a.as_ptr().cast::<__m128i>());
                let b = _mm_loadu_si128(b.as_ptr().cast::<__m128i>());
                sum = _mm_add_epi32(sum, _mm_madd_epi16(a, b));
            }
            for (a, b) in w2.iter().zip(x2) {
                let a = _mm_loadl_epi64(a.as_ptr().cast::<__m128i>());
                let b = _mm_loadl_epi64(b.as_ptr().cast::<__m128i>());
                sum = _mm_add_epi32(sum, _mm_madd_epi16(a, b));
            }
            for (a, b) in w1.iter().zip(x1) {
                let a = _mm_cvtsi32_si128(*a as i32);
                let b = _mm_cvtsi32_si128(*b as i32);
                sum = _mm_add_epi32(sum, _mm_madd_epi16(a, b));
            }
            let sum = _mm_add_epi32(sum, _mm_shuffle_epi32::<0b01_00_11_10>(sum));
            let sum = _mm_add_epi32(sum, _mm_shuffle_epi32::<0b10_11_00_01>(sum));
            acc.wrapping_add(_mm_cvtsi128_si32(sum))
        }
    }
}

/// Per lane, `(pos as i32).clamp(0, last)`: the cell of a table of
/// `last + 1` cells at each of four positions (NaN at cell 0).
///
/// ```
/// let cells = runtime_dsp::cells4([-3.5, 2.9, f32::NAN, 1e9], 1023);
/// assert_eq!(cells, [0, 2, 0, 1023]);
/// ```
///
/// On x86-64, the four at once (`MAXPS` with 0, which also takes NaN to
/// 0, `MINPS` with `last`, `CVTTPS2DQ`), where the conversion of each lane
/// with Rust's saturating semantics is about seven instructions. Elsewhere
/// the plain form.
#[inline(always)]
pub fn cells4(pos: [f32; 4], last: u16) -> [u32; 4] {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        x86::cells4(pos, last)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        pos.map(|p| (p as i32).clamp(0, i32::from(last)) as u32)
    }
}

/// Per lane j, [`dot_pairs`]`(rows[j], x, acc[j])`: four rows of two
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
/// four; elsewhere four [`dot_pairs`].
#[inline(always)]
pub fn dot_pairs_lanes(rows: &[[u32; 2]; 4], x: &[u32; 2], acc: [i32; 4]) -> [i32; 4] {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        x86::dot_pairs_lanes(rows, x, acc)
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

/// `y` rounded to the nearest integer (halves away from zero) and clamped
/// to [-127, 127], the symmetric int8 range; NaN gives 0.
///
/// ```
/// use runtime_dsp::round_to_i8;
/// assert_eq!([round_to_i8(2.5), round_to_i8(-2.5), round_to_i8(-0.4)], [3, -3, 0]);
/// assert_eq!([round_to_i8(1e9), round_to_i8(-300.0), round_to_i8(f32::NAN)], [127, -127, 0]);
/// ```
///
/// The clamp is made on the integer: rounding first and clamping after
/// give the same int8 as clamping first (a value beyond either end rounds
/// to that end or past it; the conversion to i32 saturates and takes NaN
/// to 0), and on the Cortex-M4 it is one [`saturate_i8`] and a maximum.
#[inline(always)]
pub fn round_to_i8(y: f32) -> i8 {
    let rounded = if y >= 0.0 { y + 0.5 } else { y - 0.5 };
    // In range by the clamp: no bits are lost.
    saturate_i8(rounded as i32).max(-127) as i8
}

/// [`round_to_i8`] of four values.
///
/// On x86-64 the four at once: NaN lanes set to 0, a half added with the
/// sign of each lane, the sum clamped to [-127, 127] and truncated (which
/// is where the saturating conversion and the integer clamp take it);
/// elsewhere four [`round_to_i8`].
#[inline(always)]
pub fn round_to_i8x4(y: [f32; 4]) -> [i8; 4] {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        x86::round_to_i8x4(y)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        y.map(round_to_i8)
    }
}

/// `x` saturated to the range of i8, [-128, 127].
///
/// ```
/// assert_eq!(runtime_dsp::saturate_i8(300), 127);
/// assert_eq!(runtime_dsp::saturate_i8(-300), -128);
/// assert_eq!(runtime_dsp::saturate_i8(-5), -5);
/// ```
///
/// On Armv7E-M, `SSAT #8`: one instruction where a clamp is two
/// comparisons and two moves.
#[inline(always)]
pub fn saturate_i8(x: i32) -> i32 {
    #[cfg(dsp)]
    {
        let d: i32;
        // SAFETY: SSAT reads and writes only the named registers (it sets
        // the Q flag when it saturates, which nothing here reads).
        unsafe {
            core::arch::asm!(
                "ssat {d}, #8, {x}",
                d = lateout(reg) d,
                x = in(reg) x,
                options(pure, nomem, nostack)
            );
        }
        d
    }
    #[cfg(not(dsp))]
    {
        x.clamp(-128, 127)
    }
}

/// The square root of `x`, correctly rounded (IEEE 754), as
/// `libm::sqrtf` computes it: the same float for every `x` that is not
/// NaN, and a NaN for a NaN or a negative `x`.
///
/// ```
/// assert_eq!(runtime_dsp::sqrt(0.25), 0.5);
/// assert_eq!(runtime_dsp::sqrt(2.0), libm::sqrtf(2.0));
/// assert!(runtime_dsp::sqrt(-1.0).is_nan());
/// ```
///
/// On the Cortex-M4F, `VSQRT.F32` (correctly rounded, as IEEE 754 requires
/// of a square root, so the same float as the library's; subnormals are
/// kept, the FPU's flush-to-zero being off): five instructions where the
/// library's computation takes about 35. (The value passes through a core
/// register and `s15`, saved and restored around it: stable inline
/// assembly names no floating-point register on this target.)
#[inline(always)]
pub fn sqrt(x: f32) -> f32 {
    #[cfg(fpu)]
    {
        let bits: u32;
        // SAFETY: the instructions read and write the named register and
        // s15, which they restore, and push and pop one word of the stack
        // (VSQRT sets the FPSCR's exception flags, which nothing here
        // reads).
        unsafe {
            core::arch::asm!(
                "vpush {{s15}}",
                "vmov s15, {x}",
                "vsqrt.f32 s15, s15",
                "vmov {x}, s15",
                "vpop {{s15}}",
                x = inout(reg) x.to_bits() => bits,
                options(pure, nomem, preserves_flags)
            );
        }
        f32::from_bits(bits)
    }
    #[cfg(not(fpu))]
    {
        libm::sqrtf(x)
    }
}

/// A point of a symmetric sum of [`gather_pairs`]: its cell (packed by
/// [`pack_cell`], in a word), its weight, and the terms it gathered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct Gathering {
    /// The cell, upper bytes zero.
    pub cell: u32,
    /// The weight w, as an `i32` at most `i32::MAX`.
    pub weight: u32,
    /// The terms gathered so far (wrapping).
    pub gathered: u32,
}

/// The high word of the signed product `a * b`: `SMMLA`'s term.
#[inline(always)]
pub fn high_product(a: u32, b: u32) -> u32 {
    ((i64::from(a as i32) * i64::from(b as i32)) >> 32) as u32
}

/// The two points of `xs` and each point y of `ys` take each other's
/// terms: with r = `table[d]` at their distance d (the [`sad_u8x4`] of
/// their cells), x gathers [`high_product`]`(w_y, r)` and y gathers
/// `high_product(w_x, r)`, added (wrapping) to their `gathered`.
///
/// ```
/// use runtime_dsp::{gather_pairs, high_product, pack_cell, Gathering};
/// let table: [u32; 1024] = core::array::from_fn(|d| (1 << 30) / (d as u32 + 1));
/// let point = |x, y, weight| Gathering { cell: pack_cell(x, y).into(), weight, gathered: 7 };
/// let mut xs = [point(0, 0, 1 << 28), point(5, 1, 1 << 27)];
/// let mut ys = [point(2, 2, 1 << 26)];
/// gather_pairs(&mut xs, &mut ys, &table);
/// assert_eq!(xs[0].gathered, 7 + high_product(1 << 26, table[4]));
/// assert_eq!(xs[1].gathered, 7 + high_product(1 << 26, table[4]));
/// assert_eq!(ys[0].gathered, 7 + high_product(1 << 28, table[4]) + high_product(1 << 27, table[4]));
/// ```
///
/// On Armv7E-M, a loop of 12 instructions a point of `ys` (one `LDM`, two
/// `USAD8`, two loads of the table, four `SMMLA`, a store, the loop's
/// compare and branch) with the points of `xs` in registers: the
/// compiler's loop spills a register (it needs 13 and takes the frame
/// pointer's neighbours for the loop's state), and its loads of `xs`
/// around the loop took about 40 instructions a call where these take 10.
#[inline(always)]
pub fn gather_pairs(xs: &mut [Gathering; 2], ys: &mut [Gathering], table: &[u32; 1024]) {
    #[cfg(dsp)]
    {
        if ys.is_empty() {
            return;
        }
        let range = ys.as_mut_ptr_range();
        // SAFETY: the code reads and writes the two points of `xs` (24
        // bytes from `xs`) and those of `ys` (from `range.start`, 12 bytes
        // each, until `range.end`, which is past the start: `ys` is not
        // empty), and reads `table` at a sum of four byte differences, at
        // most 1,020: within its 1,024 entries. It keeps the pointer to
        // `xs` on the stack (pushed and popped) while its register holds
        // x1's gathered terms; it clobbers the registers named as outputs.
        unsafe {
            core::arch::asm!(
                "ldrd {c0}, {w0}, [{x}]",
                "ldrd {g0}, {c1}, [{x}, #8]",
                "ldr {w1}, [{x}, #16]",
                "str {x}, [sp, #-8]!",
                "ldr {x}, [{x}, #20]",
                "2:",
                "ldm {p}!, {{r1, r2, r3}}",
                "usad8 r12, {c0}, r1",
                "usad8 r1, {c1}, r1",
                "ldr r12, [{table}, r12, lsl #2]",
                "ldr r1, [{table}, r1, lsl #2]",
                "smmla {g0}, r2, r12, {g0}",
                "smmla {x}, r2, r1, {x}",
                "smmla r3, {w0}, r12, r3",
                "smmla r3, {w1}, r1, r3",
                "str r3, [{p}, #-4]",
                "cmp {p}, {end}",
                "bne 2b",
                "ldr r1, [sp], #8",
                "str {g0}, [r1, #8]",
                "str {x}, [r1, #20]",
                x = inout(reg) xs.as_mut_ptr() => _,
                p = inout(reg) range.start => _,
                end = in(reg) range.end,
                table = in(reg) table.as_ptr(),
                c0 = out(reg) _,
                w0 = out(reg) _,
                c1 = out(reg) _,
                w1 = out(reg) _,
                g0 = out(reg) _,
                out("r1") _,
                out("r2") _,
                out("r3") _,
                out("r12") _,
            );
        }
    }
    #[cfg(not(dsp))]
    {
        gather_pairs_portably(xs, ys, table)
    }
}

/// [`gather_pairs`] for the four points of `xs`: the same sums.
///
/// On Armv7E-M, [`gather_pairs`] of each half (the loop has no register
/// for more). On x86-64, one pass over `ys` for the four, so that each
/// point of `ys` is loaded and stored once for them.
#[inline(always)]
pub fn gather_quads(xs: &mut [Gathering; 4], ys: &mut [Gathering], table: &[u32; 1024]) {
    #[cfg(dsp)]
    {
        let (low, high) = xs.split_at_mut(2);
        if let (Ok(low), Ok(high)) = (
            <&mut [Gathering; 2]>::try_from(low),
            <&mut [Gathering; 2]>::try_from(high),
        ) {
            gather_pairs(low, ys, table);
            gather_pairs(high, ys, table);
        }
    }
    #[cfg(not(dsp))]
    {
        let r = |a: u32, b: u32| {
            table
                .get(sad_u8x4(a, b) as usize & 1023)
                .copied()
                .unwrap_or(0)
        };
        let [x0, x1, x2, x3] = xs;
        let (c, w) = (
            [x0.cell, x1.cell, x2.cell, x3.cell],
            [x0.weight, x1.weight, x2.weight, x3.weight],
        );
        let mut g = [x0.gathered, x1.gathered, x2.gathered, x3.gathered];
        for y in ys.iter_mut() {
            let rs = c.map(|c| r(c, y.cell));
            let mut to_y = y.gathered;
            for k in 0..4 {
                g[k] = g[k].wrapping_add(high_product(y.weight, rs[k]));
                to_y = to_y.wrapping_add(high_product(w[k], rs[k]));
            }
            y.gathered = to_y;
        }
        [x0.gathered, x1.gathered, x2.gathered, x3.gathered] = g;
    }
}

/// [`gather_pairs`] in plain Rust: its twin, and the oracle of its test
/// on the target.
#[inline(always)]
pub fn gather_pairs_portably(xs: &mut [Gathering; 2], ys: &mut [Gathering], table: &[u32; 1024]) {
    let r = |a: u32, b: u32| {
        table
            .get(sad_u8x4(a, b) as usize & 1023)
            .copied()
            .unwrap_or(0)
    };
    let [x0, x1] = xs;
    for y in ys.iter_mut() {
        let (r0, r1) = (r(x0.cell, y.cell), r(x1.cell, y.cell));
        x0.gathered = x0.gathered.wrapping_add(high_product(y.weight, r0));
        x1.gathered = x1.gathered.wrapping_add(high_product(y.weight, r1));
        y.gathered = y
            .gathered
            .wrapping_add(high_product(x0.weight, r0))
            .wrapping_add(high_product(x1.weight, r1));
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec::Vec;

    /// xorshift32 from `seed`: the tests' draws, the same on every run.
    fn draws(mut seed: u32) -> impl FnMut() -> u32 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        }
    }

    /// NaNs, infinities and zeros of both signs, `special`, and then, per
    /// draw of `count`, a float of random bits and one of `around(bits)`.
    fn floats(special: &[f32], seed: u32, count: usize, around: impl Fn(u32) -> f32) -> Vec<f32> {
        let mut next = draws(seed);
        let mut values = std::vec![
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -0.0,
            0.0
        ];
        values.extend_from_slice(special);
        for _ in 0..count {
            let bits = next();
            values.push(f32::from_bits(bits));
            values.push(around(bits));
        }
        values
    }

    #[test]
    fn the_distance_of_two_cells() {
        for (ax, ay, bx, by) in [
            (0, 0, 0, 0),
            (255, 0, 0, 255),
            (10, 200, 200, 10),
            (7, 7, 8, 6),
        ] {
            let want = u32::from(u8::abs_diff(ax, bx)) + u32::from(u8::abs_diff(ay, by));
            assert_eq!(sad_u8x2(pack_cell(ax, ay), pack_cell(bx, by)), want);
        }
        assert_eq!(sad_u8x2(pack_cell(255, 255), pack_cell(0, 0)), 510);
    }

    #[test]
    fn two_multiply_adds_of_signed_halves() {
        let values = [i16::MIN, -128, -1, 0, 1, 127, i16::MAX];
        for a in values {
            for b in values {
                for (c, d) in [(3, -5), (-128, 127), (i16::MAX, i16::MIN)] {
                    let want = 7i32
                        .wrapping_add(i32::from(a) * i32::from(c))
                        .wrapping_add(i32::from(b) * i32::from(d));
                    assert_eq!(dual_multiply_add(pack_i16(a, b), pack_i16(c, d), 7), want);
                }
            }
        }
    }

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
                .fold(-5, |acc, (w, x)| dual_multiply_add(*w, *x, acc));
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
        check::<11>(&word);
        let (w, x) = ([word(0, 0), word(1, 0)], [word(2, 1), word(3, 1)]);
        let (u, h) = ([word(4, 1), word(5, 0)], [word(6, 0), word(7, 1)]);
        assert_eq!(
            dot_pairs_twice((&w, &x, 3), (&u, &h, i32::MAX)),
            (dot_pairs(&w, &x, 3), dot_pairs(&u, &h, i32::MAX))
        );
        let wrapping = [pack_i16(i16::MIN, i16::MIN); 4];
        assert_eq!(dot_pairs(&wrapping, &wrapping, 0), 0);
    }

    #[test]
    fn gathering_four_points_is_gathering_two_pairs() {
        let mut next = draws(0x9e37_79b9);
        // Weights and reciprocals to i32::MAX, and (the second half of
        // the lengths) over it, where the products are signed.
        let table: [u32; 1024] = core::array::from_fn(|_| next() >> 1);
        let wide: [u32; 1024] = core::array::from_fn(|_| next());
        for case in 0..80 {
            let (len, shift) = (case % 40, if case < 40 { 1 } else { 0 });
            let table = if case < 40 { &table } else { &wide };
            let mut point = || Gathering {
                cell: next(),
                weight: next() >> shift,
                gathered: next(),
            };
            let mut xs = [point(), point(), point(), point()];
            let mut ys: [Gathering; 40] = core::array::from_fn(|_| point());
            let (mut want_xs, mut want_ys) = (xs, ys);
            gather_quads(&mut xs, &mut ys[..len], table);
            let (low, high) = want_xs.split_at_mut(2);
            gather_pairs_portably(low.try_into().unwrap(), &mut want_ys[..len], table);
            gather_pairs_portably(high.try_into().unwrap(), &mut want_ys[..len], table);
            assert_eq!((xs, ys), (want_xs, want_ys), "{len} points");
        }
    }

    #[test]
    fn four_cells_are_the_saturating_conversion_clamped() {
        let special = [
            -0.5,
            -1.0,
            0.999,
            1022.9,
            1023.0,
            1023.5,
            1024.0,
            2147483648.0,
            -2147483648.0,
            f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
        ];
        let values = floats(&special, 0x1234_5678, 100_000, |bits| {
            (bits % 3000) as f32 / 2.5 - 100.0
        });
        for last in [0u16, 1, 1023, u16::MAX] {
            for four in values.chunks_exact(4) {
                let pos = [four[0], four[1], four[2], four[3]];
                let want = pos.map(|p| (p as i32).clamp(0, i32::from(last)) as u32);
                assert_eq!(cells4(pos, last), want, "{pos:?}");
            }
        }
    }

    #[test]
    fn four_roundings_are_the_rounding_of_each() {
        let special = [
            0.5,
            -0.5,
            0.49999997,
            -0.49999997,
            126.5,
            -126.5,
            127.49,
            -127.5,
            -127.6,
            -128.0,
            1e30,
            -1e30,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
        ];
        let values = floats(&special, 0x0bad_f00d, 200_000, |bits| {
            (bits % 60_000) as f32 / 200.0 - 150.0
        });
        for four in values.chunks_exact(4) {
            let y = [four[0], four[1], four[2], four[3]];
            assert_eq!(round_to_i8x4(y), y.map(round_to_i8), "{y:?}");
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

    #[test]
    fn saturation_to_i8() {
        for x in [
            i32::MIN,
            -129,
            -128,
            -127,
            -1,
            0,
            1,
            126,
            127,
            128,
            i32::MAX,
        ] {
            assert_eq!(saturate_i8(x), x.clamp(-128, 127));
        }
    }
}
