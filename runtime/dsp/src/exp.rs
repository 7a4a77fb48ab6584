//! `expf` of non-positive arguments, one or four at a time.

/// 2^k as a float, for k in -126..=127 (its bits made directly).
///
/// ```
/// assert_eq!(runtime_dsp::power_of_two(-3), 0.125);
/// assert_eq!(runtime_dsp::power_of_two(10), 1024.0);
/// ```
#[inline(always)]
pub const fn power_of_two(k: i32) -> f32 {
    f32::from_bits(((127 + k) as u32) << 23)
}

// The library's constants, by their bits.
const LN2_HI: f32 = f32::from_bits(0x3f31_7200);
const LN2_LO: f32 = f32::from_bits(0x35bf_be8e);
const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
const P1: f32 = f32::from_bits(0x3e2a_aa8f);
const P2: f32 = f32::from_bits(0xbb35_5215);

/// `libm::expf(x)`, the same bits for every `x` (the runtime's tests check
/// every float that is not positive; a positive `x` is the library's
/// call), written for the exponentials of the runtime's belief, whose
/// arguments are minus a hazard: the library's steps for a non-positive
/// argument (FreeBSD's `e_expf.c`: a reduction by k ln 2, a rational
/// approximation, a scaling by 2^k), inlined, without its branches for a
/// positive argument and for the floating-point flags, which nothing
/// reads. About 30 instructions on the Cortex-M4F where the call takes
/// about 45.
///
/// ```
/// use runtime_dsp::exp_of_nonpositive;
/// for x in [0.0, -0.0, -1e-9, -0.3, -1.0, -20.0, -88.0, -104.0, f32::NEG_INFINITY] {
///     assert_eq!(exp_of_nonpositive(x).to_bits(), libm::expf(x).to_bits());
/// }
/// ```
#[inline(always)]
pub fn exp_of_nonpositive(x: f32) -> f32 {
    if x > 0.0 {
        return libm::expf(x);
    }
    let hx = x.to_bits() & 0x7fff_ffff;
    if hx >= 0x42ae_ac50 {
        // NaN, or x <= -87.34 (a subnormal result; 0 from -103.97).
        if hx > 0x7f80_0000 {
            return x;
        }
        if hx >= 0x42cf_f1b5 {
            return 0.0;
        }
    }
    // x = k ln 2 + r, |r| <= ln 2 / 2: r as hi - lo.
    let (k, hi, lo) = if hx > 0x3eb1_7218 {
        let k = if hx > 0x3f85_1592 {
            (INV_LN2 * x - 0.5) as i32
        } else {
            -1
        };
        let kf = k as f32;
        (k, x - kf * LN2_HI, kf * LN2_LO)
    } else if hx > 0x3900_0000 {
        (0, x, 0.0)
    } else {
        return 1.0 + x;
    };
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (P1 + rr * P2);
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    // y 2^k as `scalbnf` makes it: below 2^-126 in two factors.
    match k {
        0 => y,
        k if k < -126 => y * (power_of_two(-126) * power_of_two(24)) * power_of_two(k + 102),
        k => y * power_of_two(k),
    }
}

/// [`exp_of_nonpositive`] of four values.
///
/// On x86-64 the four at once (SSE2): every lane takes the reduction, the
/// approximation and the scaling (each with its lane's k: -1 or the
/// rounded quotient where the argument is past ln 2 / 2, 0 below it), and
/// the lanes of the other cases (NaN, 0 past -103.97, 1 + x near 0) are
/// chosen by masks: the same operations on each lane as the one-value
/// form, so the same bits. A positive lane is the library's call.
/// Elsewhere four [`exp_of_nonpositive`].
///
/// ```
/// use runtime_dsp::{exp_of_nonpositive, exp_of_nonpositive4};
/// let x = [-0.5, -3.0, -1e-30, -100.0];
/// assert_eq!(exp_of_nonpositive4(x), x.map(exp_of_nonpositive));
/// ```
#[inline(always)]
pub fn exp_of_nonpositive4(x: [f32; 4]) -> [f32; 4] {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        if x.iter().any(|x| *x > 0.0) {
            return x.map(exp_of_nonpositive);
        }
        sse2::exp_of_nonpositive4(x)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        x.map(exp_of_nonpositive)
    }
}

#[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
mod sse2 {
    use super::{INV_LN2, LN2_HI, LN2_LO, P1, P2, power_of_two};
    use core::arch::x86_64::{
        __m128, __m128i, _mm_add_epi32, _mm_add_ps, _mm_and_ps, _mm_and_si128, _mm_andnot_ps,
        _mm_castps_si128, _mm_castsi128_ps, _mm_cmpgt_epi32, _mm_cmplt_epi32, _mm_cvtepi32_ps,
        _mm_cvttps_epi32, _mm_div_ps, _mm_loadu_ps, _mm_mul_ps, _mm_or_ps, _mm_set1_epi32,
        _mm_set1_ps, _mm_setzero_ps, _mm_slli_epi32, _mm_storeu_ps, _mm_sub_ps,
    };

    /// `yes` where `mask` is set, else `no`.
    #[inline(always)]
    fn select(mask: __m128i, yes: __m128, no: __m128) -> __m128 {
        // SAFETY: the build enables SSE2, the intrinsics' one requirement.
        unsafe {
            let mask = _mm_castsi128_ps(mask);
            _mm_or_ps(_mm_and_ps(mask, yes), _mm_andnot_ps(mask, no))
        }
    }

    /// The four lanes of a non-positive (or NaN) `x`.
    #[inline(always)]
    pub(super) fn exp_of_nonpositive4(x: [f32; 4]) -> [f32; 4] {
        // SAFETY: the build enables SSE2, the intrinsics' one requirement;
        // the load reads the 16 bytes of `x`, the store writes 16 of `out`.
        unsafe {
            let x = _mm_loadu_ps(x.as_ptr());
            let int = |v: u32| _mm_set1_epi32(v as i32);
            // |x|'s bits: at most 0x7fff_ffff, so compared as i32.
            let hx = _mm_and_si128(_mm_castps_si128(x), int(0x7fff_ffff));
            let above = |bits: u32| _mm_cmpgt_epi32(hx, int(bits));
            let reduced = above(0x3eb1_7218);
            let far = above(0x3f85_1592);
            let quotient = _mm_cvttps_epi32(_mm_sub_ps(
                _mm_mul_ps(_mm_set1_ps(INV_LN2), x),
                _mm_set1_ps(0.5),
            ));
            // -1 where not far (all bits set, as the mask's lanes).
            let k_reduced = _mm_castps_si128(select(
                far,
                _mm_castsi128_ps(quotient),
                _mm_castsi128_ps(int(u32::MAX)),
            ));
            let k = _mm_and_si128(k_reduced, reduced);
            let kf = _mm_cvtepi32_ps(k_reduced);
            let hi = select(
                reduced,
                _mm_sub_ps(x, _mm_mul_ps(kf, _mm_set1_ps(LN2_HI))),
                x,
            );
            let lo = select(
                reduced,
                _mm_mul_ps(kf, _mm_set1_ps(LN2_LO)),
                _mm_setzero_ps(),
            );
            let r = _mm_sub_ps(hi, lo);
            let rr = _mm_mul_ps(r, r);
            let c = _mm_sub_ps(
                r,
                _mm_mul_ps(
                    rr,
                    _mm_add_ps(_mm_set1_ps(P1), _mm_mul_ps(rr, _mm_set1_ps(P2))),
                ),
            );
            let one = _mm_set1_ps(1.0);
            let quotient = _mm_div_ps(_mm_mul_ps(r, c), _mm_sub_ps(_mm_set1_ps(2.0), c));
            let y = _mm_add_ps(one, _mm_add_ps(_mm_sub_ps(quotient, lo), hi));
            // y 2^k, or below 2^-126 in two factors (k + 102 then).
            let bits_of =
                |k: __m128i| _mm_castsi128_ps(_mm_slli_epi32::<23>(_mm_add_epi32(k, int(127))));
            let deep = _mm_cmplt_epi32(k, int((-126i32) as u32));
            let scaled = select(
                deep,
                _mm_mul_ps(
                    _mm_mul_ps(y, _mm_set1_ps(power_of_two(-126) * power_of_two(24))),
                    bits_of(_mm_add_epi32(k, int(102))),
                ),
                _mm_mul_ps(y, bits_of(k)),
            );
            // Near 0: 1 + x. Past -103.97: 0. NaN: itself.
            let near = _mm_cmpgt_epi32(int(0x3900_0001), hx);
            let result = select(near, _mm_add_ps(one, x), scaled);
            let result = select(above(0x42cf_f1b4), _mm_setzero_ps(), result);
            let result = select(above(0x7f80_0000), x, result);
            let mut out = [0.0f32; 4];
            _mm_storeu_ps(out.as_mut_ptr(), result);
            out
        }
    }
}
