//! The Armv7E-M SIMD instructions the runtime's kernels are built on, each
//! behind a safe function with a portable twin of the same result.
//!
//! On `thumbv7em-*` targets (Cortex-M4, M7), each function is its one
//! instruction (stable inline assembly: the intrinsics of `core::arch::arm`
//! are not stable), and [`gather_pairs`] one loop of them; elsewhere it is
//! plain Rust, and on x86-64 the sums use SSE2 (`PSADBW`, `PMADDWD`, four
//! lanes of floats) where that is cheaper than the plain form, and the
//! symmetric sums AVX2 where the processor has it
//! ([`Reciprocals::gather_quads`], found at run time), each tested
//! against it. They give the same value for every input: the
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

mod dot;
mod exp;
mod gather;
mod lanes;
#[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
mod x86;

pub use dot::{dot_pairs, dot_pairs_lanes, dot_pairs4};
pub use exp::{exp_of_nonpositive, exp_of_nonpositive4, power_of_two};
pub use gather::{
    Change, Gathering, RECIPROCALS, Reciprocals, gather_pairs, gather_pairs_portably, gather_quads,
    high_product,
};
pub use lanes::{cells4, round_clamped, round_clamped4, round_to_i8x4};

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

/// The tests' draws and floats.
#[cfg(test)]
mod testing {
    extern crate std;
    use std::vec::Vec;

    /// xorshift32 from `seed`: the tests' draws, the same on every run.
    pub(crate) fn draws(mut seed: u32) -> impl FnMut() -> u32 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        }
    }

    /// NaNs, infinities and zeros of both signs, `special`, and then, per
    /// draw of `count`, a float of random bits and one of `around(bits)`.
    pub(crate) fn floats(
        special: &[f32],
        seed: u32,
        count: usize,
        around: impl Fn(u32) -> f32,
    ) -> Vec<f32> {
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
}

#[cfg(test)]
mod tests {
    use super::*;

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
