//! The x86-64 forms of the sums (SSE2, which every x86-64 has).

use core::arch::x86_64::{
    __m128i, _mm_add_epi32, _mm_add_ps, _mm_and_ps, _mm_castps_si128, _mm_castsi128_ps,
    _mm_cmplt_ps, _mm_cmpord_ps, _mm_cvtsi32_si128, _mm_cvtsi128_si32, _mm_cvttps_epi32,
    _mm_loadl_epi64, _mm_loadu_ps, _mm_loadu_si128, _mm_madd_epi16, _mm_max_ps, _mm_min_ps,
    _mm_or_ps, _mm_set1_ps, _mm_setzero_ps, _mm_setzero_si128, _mm_shuffle_epi32, _mm_shuffle_ps,
    _mm_storeu_si128, _mm_unpacklo_epi64,
};

/// [`crate::dot_pairs_lanes`]: rows 0 and 1 in one register, 2 and 3
/// in another, `x` twice in a third; `PMADDWD` gives each row's two
/// halves of its sum in neighbouring lanes, which two `SHUFPS` gather
/// into the even and the odd halves of the four rows, added.
#[inline(always)]
pub(crate) fn dot_pairs_lanes(rows: &[[u32; 2]; 4], x: &[u32; 2], acc: [i32; 4]) -> [i32; 4] {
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

/// [`crate::round_to_i8x4`]: NaN lanes to 0 (`CMPORDPS`), then a half
/// with the lane's sign (one for 0 and above, as the scalar form's
/// `y >= 0` test; a NaN is 0 by then, and 0 + 0.5 truncates to 0 as
/// NaN converts to 0), the sum clamped to [-127, 127] (where the
/// saturating conversion, the `SSAT` and the maximum take any value
/// beyond) and truncated.
#[inline(always)]
pub(crate) fn round_to_i8x4(y: [f32; 4]) -> [i8; 4] {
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

/// [`crate::cells4`]: `MAXPS` with 0 first (it gives its second operand
/// for a NaN lane: 0), then `MINPS` with `last` (exact in f32), so that
/// `CVTTPS2DQ` truncates a value of [0, last]: what the saturating
/// conversion and the clamp give (a value in (-1, 0) truncates to 0
/// either way, one in (last, last + 1) to `last`).
#[inline(always)]
pub(crate) fn cells4(pos: [f32; 4], last: u16) -> [u32; 4] {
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

/// [`crate::dot_pairs`]: `PMADDWD` on four words (eight halfwords) at a
/// time, then two, then one; the lanes added at the end (wrapping, as
/// `PADDD` adds).
#[inline(always)]
pub(crate) fn dot_pairs<const N: usize>(w: &[u32; N], x: &[u32; N], acc: i32) -> i32 {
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
