//! The x86-64 forms of the sums (SSE2, which every x86-64 has), and the
//! exposures' symmetric sums with AVX2 where the processor has it (found
//! at run time).

use crate::Gathering;
use core::arch::x86_64::{
    __m128i, __m256, __m256i, _mm_add_epi32, _mm_add_ps, _mm_and_ps, _mm_castps_si128,
    _mm_castsi128_ps, _mm_cmpord_ps, _mm_cvtsi32_si128, _mm_cvtsi128_si32, _mm_cvttps_epi32,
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

/// [`crate::round_to_i8x4`]: a half with the lane's sign bit added (a
/// lane of -0 takes -0.5 where the scalar form's `y >= 0` test adds 0.5:
/// either truncates to 0), the NaN lanes of `y` set to 0 after the add
/// (their mask made beside it, off the chain of dependent operations),
/// the sum clamped to [-127, 127] (where the saturating conversion, the
/// `SSAT` and the maximum take any value beyond), truncated, and the four
/// narrowed to bytes by two saturating packs (exact: they are in range).
#[inline(always)]
pub(crate) fn round_to_i8x4(y: [f32; 4]) -> [i8; 4] {
    use core::arch::x86_64::{_mm_packs_epi16, _mm_packs_epi32};
    // SAFETY: the build enables SSE2, the intrinsics' one requirement;
    // the load reads the 16 bytes of `y`.
    unsafe {
        let y = _mm_loadu_ps(y.as_ptr());
        let ordered = _mm_cmpord_ps(y, y);
        let half = _mm_or_ps(_mm_set1_ps(0.5), _mm_and_ps(y, _mm_set1_ps(-0.0)));
        let rounded = _mm_and_ps(_mm_add_ps(y, half), ordered);
        let clamped = _mm_min_ps(_mm_max_ps(rounded, _mm_set1_ps(-127.0)), _mm_set1_ps(127.0));
        let wide = _mm_cvttps_epi32(clamped);
        let bytes = _mm_packs_epi16(_mm_packs_epi32(wide, wide), _mm_setzero_si128());
        _mm_cvtsi128_si32(bytes).to_le_bytes().map(|b| b as i8)
    }
}

/// [`crate::round_clamped4`]: the half with each lane's sign added (the
/// constant's bits with the lane's sign bit), NaN lanes to 0
/// (`CMPORDPS`; NaN stays NaN through the add), the sum clamped to
/// [`low`, 127] (`MAXPS`, `MINPS`: exact bounds in f32) and truncated.
#[inline(always)]
pub(crate) fn round_clamped4(v: [f32; 4], low: [i32; 4]) -> [i8; 4] {
    use core::arch::x86_64::{_mm_andnot_ps, _mm_cvtepi32_ps};
    // SAFETY: the build enables SSE2, the intrinsics' one requirement;
    // the loads read the 16 bytes of `v` and of `low`, the store writes
    // 16 of `out`.
    unsafe {
        let v = _mm_loadu_ps(v.as_ptr());
        let sign = _mm_set1_ps(-0.0);
        let half = _mm_or_ps(
            _mm_andnot_ps(sign, _mm_set1_ps(0.5 - 0.25 * f32::EPSILON)),
            _mm_and_ps(v, sign),
        );
        let t = _mm_add_ps(v, half);
        let t = _mm_and_ps(t, _mm_cmpord_ps(t, t));
        let low = _mm_cvtepi32_ps(_mm_loadu_si128(low.as_ptr().cast::<__m128i>()));
        let clamped = _mm_min_ps(_mm_max_ps(t, low), _mm_set1_ps(127.0));
        let mut out = [0i32; 4];
        _mm_storeu_si128(
            out.as_mut_ptr().cast::<__m128i>(),
            _mm_cvttps_epi32(clamped),
        );
        out.map(|w| w as i8)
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
        acc.wrapping_add(lanes_sum4(sum) as i32)
    }
}

/// [`crate::dot_pairs4`] for `N` a multiple of four: per row, the
/// `PMADDWD`s of its chunks of four words with `x`'s added into one
/// register; then the four registers' lanes added across (a 4 x 4
/// transposition by `PUNPCK`s, the sums of the rows in the four lanes)
/// and `acc` added. Wrapping sums, the same in any order.
#[inline(always)]
pub(crate) fn dot_pairs4<const N: usize>(
    rows: [&[u32; N]; 4],
    x: &[u32; N],
    acc: [i32; 4],
) -> [i32; 4] {
    use core::arch::x86_64::{
        _mm_unpackhi_epi32, _mm_unpackhi_epi64, _mm_unpacklo_epi32, _mm_unpacklo_epi64,
    };
    let (x4, _) = x.as_chunks::<4>();
    // SAFETY: the build enables SSE2, the intrinsics' one requirement;
    // each load reads the 16 bytes of one chunk of four words (unaligned
    // loads), the store the 16 of `out`.
    unsafe {
        let row_sum = |row: &[u32; N]| {
            let (w4, _) = row.as_chunks::<4>();
            let mut sum = _mm_setzero_si128();
            for (a, b) in w4.iter().zip(x4) {
                let a = _mm_loadu_si128(a.as_ptr().cast::<__m128i>());
                let b = _mm_loadu_si128(b.as_ptr().cast::<__m128i>());
                sum = _mm_add_epi32(sum, _mm_madd_epi16(a, b));
            }
            sum
        };
        let [a, b, c, d] = rows.map(row_sum);
        // [a0 + a2, b0 + b2, a1 + a3, b1 + b3] and the same of c and d.
        let ab = _mm_add_epi32(_mm_unpacklo_epi32(a, b), _mm_unpackhi_epi32(a, b));
        let cd = _mm_add_epi32(_mm_unpacklo_epi32(c, d), _mm_unpackhi_epi32(c, d));
        let sums = _mm_add_epi32(_mm_unpacklo_epi64(ab, cd), _mm_unpackhi_epi64(ab, cd));
        let acc = _mm_loadu_si128(acc.as_ptr().cast::<__m128i>());
        let mut out = [0i32; 4];
        _mm_storeu_si128(out.as_mut_ptr().cast::<__m128i>(), _mm_add_epi32(acc, sums));
        out
    }
}

/// The wrapping sum of the four lanes of `v` (two shuffles and adds).
#[inline(always)]
fn lanes_sum4(v: __m128i) -> u32 {
    // SAFETY: the build enables SSE2, the intrinsics' one requirement;
    // they read and write registers only.
    unsafe {
        let two = _mm_add_epi32(v, _mm_shuffle_epi32::<0b01_00_11_10>(v));
        let one = _mm_add_epi32(two, _mm_shuffle_epi32::<0b10_11_00_01>(two));
        _mm_cvtsi128_si32(one) as u32
    }
}

cpufeatures::new!(avx2, "avx2");

/// [`crate::Reciprocals::gather_quads`] over the points of `ys` eight at a
/// time where the processor has AVX2 (and the system its registers'
/// state); the points left (fewer than eight, or all without AVX2) for
/// the table's form. `scale` is 2^BITS of the reciprocals.
#[inline(always)]
pub(crate) fn gather_quads_by_quotients<'a>(
    xs: &mut [Gathering; 4],
    ys: &'a mut [Gathering],
    scale: f32,
) -> &'a mut [Gathering] {
    if ys.len() < 8 || !avx2::get() {
        return ys;
    }
    let (eights, rest) = ys.as_chunks_mut::<8>();
    // SAFETY: the processor has AVX2 (found above), the function's one
    // requirement.
    unsafe { gather_quads_avx2(xs, eights, scale) };
    rest
}

/// The eight-at-a-time pass. Per eight points of `ys`, their 24 words by
/// three loads, each field gathered into a register of eight by two
/// blends and a permutation (and their gathered terms put back so before
/// three stores); per point of `xs`, the eight reciprocals of the
/// distances computed ([`reciprocals`]: the table's entries), and both
/// sides' terms as the high words of signed products ([`high_products`]):
/// the terms of [`crate::high_product`], added (wrapping) in another
/// order, so the same sums.
#[target_feature(enable = "avx2")]
fn gather_quads_avx2(xs: &mut [Gathering; 4], ys: &mut [[Gathering; 8]], scale: f32) {
    use core::arch::x86_64::{
        _mm256_add_epi32, _mm256_blend_epi32, _mm256_loadu_si256, _mm256_permutevar8x32_epi32,
        _mm256_set1_epi32, _mm256_set1_ps, _mm256_setr_epi32, _mm256_setzero_si256,
        _mm256_srli_epi64, _mm256_storeu_si256,
    };
    // Word k of point j of eight is word 3j + k of the three registers:
    // the lanes each field takes from each register, and the order that
    // the field's permutation puts them in (its own inverse for the
    // gathered terms).
    const CELL: (i32, i32, [i32; 8]) = (0b1001_0010, 0b0010_0100, [0, 3, 6, 1, 4, 7, 2, 5]);
    const WEIGHT: (i32, i32, [i32; 8]) = (0b0010_0100, 0b0100_1001, [1, 4, 7, 2, 5, 0, 3, 6]);
    const GATHERED: (i32, i32, [i32; 8]) = (0b0100_1001, 0b1001_0010, [2, 5, 0, 3, 6, 1, 4, 7]);
    let order = |[a, b, c, d, e, f, g, h]: [i32; 8]| _mm256_setr_epi32(a, b, c, d, e, f, g, h);
    let (cell_order, weight_order, gathered_order) =
        (order(CELL.2), order(WEIGHT.2), order(GATHERED.2));
    let zero = _mm256_setzero_si256();
    let scale = _mm256_set1_ps(scale);
    let x_cells = xs.each_ref().map(|x| _mm256_set1_epi32(x.cell as i32));
    let x_weights = xs.each_ref().map(|x| _mm256_set1_epi32(x.weight as i32));
    let mut x_gathered = [zero; 4];
    for eight in ys.iter_mut() {
        let words = eight.as_mut_ptr().cast::<__m256i>();
        // SAFETY: eight points of three `u32`s (`repr(C)`) are 96 bytes
        // from `words`: three unaligned loads of 32.
        let (v0, v1, v2) = unsafe {
            (
                _mm256_loadu_si256(words),
                _mm256_loadu_si256(words.add(1)),
                _mm256_loadu_si256(words.add(2)),
            )
        };
        let cell = _mm256_permutevar8x32_epi32(
            _mm256_blend_epi32::<{ CELL.1 }>(_mm256_blend_epi32::<{ CELL.0 }>(v0, v1), v2),
            cell_order,
        );
        let weight = _mm256_permutevar8x32_epi32(
            _mm256_blend_epi32::<{ WEIGHT.1 }>(_mm256_blend_epi32::<{ WEIGHT.0 }>(v0, v1), v2),
            weight_order,
        );
        let mut y_gathered = _mm256_permutevar8x32_epi32(
            _mm256_blend_epi32::<{ GATHERED.1 }>(_mm256_blend_epi32::<{ GATHERED.0 }>(v0, v1), v2),
            gathered_order,
        );
        let weight_odd = _mm256_srli_epi64::<32>(weight);
        for ((c, w), g) in x_cells.iter().zip(&x_weights).zip(&mut x_gathered) {
            let r = reciprocals(cell, *c, scale);
            let r_odd = _mm256_srli_epi64::<32>(r);
            *g = _mm256_add_epi32(*g, high_products(weight, weight_odd, r, r_odd));
            // A broadcast weight is its own odd half.
            y_gathered = _mm256_add_epi32(y_gathered, high_products(*w, *w, r, r_odd));
        }
        let back = _mm256_permutevar8x32_epi32(y_gathered, gathered_order);
        // SAFETY: the three stores write the 96 bytes the loads read.
        unsafe {
            _mm256_storeu_si256(
                words,
                _mm256_blend_epi32::<{ GATHERED.0 ^ GATHERED.1 ^ 0xff }>(v0, back),
            );
            _mm256_storeu_si256(words.add(1), _mm256_blend_epi32::<{ GATHERED.0 }>(v1, back));
            _mm256_storeu_si256(words.add(2), _mm256_blend_epi32::<{ GATHERED.1 }>(v2, back));
        }
    }
    for (x, g) in xs.iter_mut().zip(x_gathered) {
        x.gathered = x.gathered.wrapping_add(lanes_sum(g));
    }
}

/// The reciprocals 2^BITS / d of the distances d between the eight cells
/// of `cells` and those of `other` (`scale` is 2^BITS in every lane): the
/// bytes' absolute differences (`VPSUBUSB` both ways) summed by
/// `VPMADDUBSW` and `VPMADDWD` with ones, the quotients by `VDIVPS`
/// truncated (`VCVTTPS2DQ`), and 0 where d is 0 (`VPSIGND`, d never
/// negative): the table's entries.
#[target_feature(enable = "avx2")]
#[inline]
fn reciprocals(cells: __m256i, other: __m256i, scale: __m256) -> __m256i {
    use core::arch::x86_64::{
        _mm256_cvtepi32_ps, _mm256_cvttps_epi32, _mm256_div_ps, _mm256_madd_epi16,
        _mm256_maddubs_epi16, _mm256_or_si256, _mm256_set1_epi8, _mm256_set1_epi16,
        _mm256_sign_epi32, _mm256_subs_epu8,
    };
    let bytes = _mm256_or_si256(
        _mm256_subs_epu8(cells, other),
        _mm256_subs_epu8(other, cells),
    );
    let d = _mm256_madd_epi16(
        _mm256_maddubs_epi16(bytes, _mm256_set1_epi8(1)),
        _mm256_set1_epi16(1),
    );
    let quotient = _mm256_cvttps_epi32(_mm256_div_ps(scale, _mm256_cvtepi32_ps(d)));
    _mm256_sign_epi32(quotient, d)
}

/// The high words of the eight signed products of `a` and `b`, where
/// `a_odd` and `b_odd` are a and b shifted down a word in each half of 64
/// bits (`VPMULDQ` on the even and the odd lanes, blended).
#[target_feature(enable = "avx2")]
#[inline]
fn high_products(a: __m256i, a_odd: __m256i, b: __m256i, b_odd: __m256i) -> __m256i {
    use core::arch::x86_64::{_mm256_blend_epi32, _mm256_mul_epi32, _mm256_srli_epi64};
    let even = _mm256_srli_epi64::<32>(_mm256_mul_epi32(a, b));
    _mm256_blend_epi32::<0b1010_1010>(even, _mm256_mul_epi32(a_odd, b_odd))
}

/// [`crate::Reciprocals::change`] over the sums eight at a time where the
/// processor has AVX2; the sums and cells left (fewer than eight, or all
/// without AVX2) for the table's form. `scale` is 2^BITS of the
/// reciprocals.
#[inline(always)]
pub(crate) fn change_by_quotients<'a, 'b>(
    sums: &'a mut [u32],
    cells: &'b [u32],
    changes: &[crate::Change],
    scale: f32,
) -> (&'a mut [u32], &'b [u32]) {
    if sums.len() < 8 || changes.is_empty() || !avx2::get() {
        return (sums, cells);
    }
    let (sum_eights, sums) = sums.as_chunks_mut::<8>();
    let (cell_eights, cells) = cells.as_chunks::<8>();
    // SAFETY: the processor has AVX2 (found above), the function's one
    // requirement.
    unsafe { change_avx2(sum_eights, cell_eights, changes, scale) };
    (sums, cells)
}

/// The eight-at-a-time pass: per eight sums and their cells, per change,
/// the eight reciprocals and high words of the products (as
/// [`gather_quads_avx2`] takes them), the new weight's terms added and the
/// old one's taken away.
#[target_feature(enable = "avx2")]
fn change_avx2(sums: &mut [[u32; 8]], cells: &[[u32; 8]], changes: &[crate::Change], scale: f32) {
    use core::arch::x86_64::{
        _mm256_add_epi32, _mm256_loadu_si256, _mm256_set1_epi32, _mm256_set1_ps, _mm256_srli_epi64,
        _mm256_storeu_si256, _mm256_sub_epi32,
    };
    let scale = _mm256_set1_ps(scale);
    for (sum, cell) in sums.iter_mut().zip(cells) {
        // SAFETY: each load reads the 32 bytes of an array of eight words.
        let (mut acc, cell) = unsafe {
            (
                _mm256_loadu_si256(sum.as_ptr().cast::<__m256i>()),
                _mm256_loadu_si256(cell.as_ptr().cast::<__m256i>()),
            )
        };
        for change in changes {
            let r = reciprocals(cell, _mm256_set1_epi32(change.cell as i32), scale);
            let r_odd = _mm256_srli_epi64::<32>(r);
            let (new, old) = (
                _mm256_set1_epi32(change.new as i32),
                _mm256_set1_epi32(change.old as i32),
            );
            // A broadcast weight is its own odd half.
            acc = _mm256_sub_epi32(
                _mm256_add_epi32(acc, high_products(new, new, r, r_odd)),
                high_products(old, old, r, r_odd),
            );
        }
        // SAFETY: the store writes the 32 bytes the first load read.
        unsafe { _mm256_storeu_si256(sum.as_mut_ptr().cast::<__m256i>(), acc) };
    }
}

/// The wrapping sum of the eight lanes of `v`: its halves added, then
/// [`lanes_sum4`].
#[target_feature(enable = "avx2")]
fn lanes_sum(v: __m256i) -> u32 {
    use core::arch::x86_64::_mm256_extracti128_si256;
    lanes_sum4(_mm_add_epi32(
        _mm256_extracti128_si256::<0>(v),
        _mm256_extracti128_si256::<1>(v),
    ))
}
