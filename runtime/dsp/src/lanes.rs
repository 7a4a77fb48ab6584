//! Four lanes at once on x86-64 (SSE2), the plain form per lane
//! elsewhere: a table's cells at four positions and four int8 roundings.

#[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
use crate::round_to_i8;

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
        crate::x86::cells4(pos, last)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        pos.map(|p| (p as i32).clamp(0, i32::from(last)) as u32)
    }
}

/// [`round_to_i8`](crate::round_to_i8) of four values.
///
/// On x86-64 the four at once: NaN lanes set to 0, a half added with the
/// sign of each lane, the sum clamped to [-127, 127] and truncated (which
/// is where the saturating conversion and the integer clamp take it);
/// elsewhere four [`round_to_i8`](crate::round_to_i8).
#[inline(always)]
pub fn round_to_i8x4(y: [f32; 4]) -> [i8; 4] {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        crate::x86::round_to_i8x4(y)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        y.map(round_to_i8)
    }
}

/// `libm::roundf(v) as i32` clamped to [`low`, 127] (`low` in int8,
/// -128 to 127; NaN rounds to 0), as an int8, without the call: roundf is
/// `truncf(v + copysign(0.5 - 0.25 * EPSILON, v))`, and the conversion to
/// an integer truncates the same sum toward zero, saturating (NaN to 0).
/// The requantization of microflow's layers, whose ReLU is the clamp at
/// `low` (its zero point; -128 without one).
///
/// ```
/// use runtime_dsp::round_clamped;
/// assert_eq!([round_clamped(2.5, -128), round_clamped(-2.5, -128)], [3, -3]);
/// assert_eq!([round_clamped(0.49999997, -128), round_clamped(-7.0, -5)], [0, -5]);
/// assert_eq!([round_clamped(1e9, -128), round_clamped(f32::NAN, 3)], [127, 3]);
/// ```
#[inline(always)]
pub fn round_clamped(v: f32, low: i32) -> i8 {
    let t = v + (0.5 - 0.25 * f32::EPSILON).copysign(v);
    // In range by the clamp (low is at least -128): no bits are lost.
    (t as i32).clamp(low, i32::from(i8::MAX)) as i8
}

/// [`round_clamped`] of four values, each with its own `low` (each in
/// int8).
///
/// On x86-64 the four at once: the half with each value's sign added
/// (`ANDPS`, `ORPS`), NaN lanes then 0 (`CMPORDPS`), the sum clamped to
/// [`low`, 127] and truncated (where the saturating conversion and the
/// integer clamp take it: a value in (low - 1, low) truncates to low
/// either way, NaN to 0 and then to max(0, low)). Elsewhere four
/// [`round_clamped`].
#[inline(always)]
pub fn round_clamped4(v: [f32; 4], low: [i32; 4]) -> [i8; 4] {
    #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
    {
        crate::x86::round_clamped4(v, low)
    }
    #[cfg(not(all(not(dsp), target_arch = "x86_64", target_feature = "sse2")))]
    {
        let [a, b, c, d] = v;
        [
            round_clamped(a, low[0]),
            round_clamped(b, low[1]),
            round_clamped(c, low[2]),
            round_clamped(d, low[3]),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::round_to_i8;
    use crate::testing::floats;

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

    /// Values at and beside the roundings' ties, huge ones and the least
    /// normal ones, of both signs.
    const TIES: [f32; 11] = [
        0.5,
        -0.5,
        0.49999997,
        -0.49999997,
        126.5,
        1e30,
        -1e30,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        2.5,
        -2.5,
    ];

    #[test]
    fn four_clamped_roundings_are_the_clamped_rounding_of_each() {
        let ends = [
            127.49,
            127.5,
            -128.5,
            -128.49,
            -129.0,
            -5.5,
            -4.5,
            3.5,
            2147483648.0,
            -2147483904.0,
        ];
        let special = [&TIES[..], &ends].concat();
        let values = floats(&special, 0x5eed_1234, 200_000, |bits| {
            (bits % 80_000) as f32 / 200.0 - 200.0
        });
        for (k, four) in values.chunks_exact(4).enumerate() {
            let v = [four[0], four[1], four[2], four[3]];
            let low =
                [-128, -5, 0, 3].map(|l: i32| if k % 2 == 0 { l } else { -128 + (l + 128) / 2 });
            let want: [i8; 4] = core::array::from_fn(|j| round_clamped(v[j], low[j]));
            assert_eq!(round_clamped4(v, low), want, "{v:?} {low:?}");
        }
        let nan = [f32::NAN; 4];
        assert_eq!(round_clamped4(nan, [-128, -5, 0, 3]), [0, 0, 0, 3]);
    }

    #[test]
    fn four_roundings_are_the_rounding_of_each() {
        let ends = [-126.5, 127.49, -127.5, -127.6, -128.0];
        let special = [&TIES[..], &ends].concat();
        let values = floats(&special, 0x0bad_f00d, 200_000, |bits| {
            (bits % 60_000) as f32 / 200.0 - 150.0
        });
        for four in values.chunks_exact(4) {
            let y = [four[0], four[1], four[2], four[3]];
            assert_eq!(round_to_i8x4(y), y.map(round_to_i8), "{y:?}");
        }
    }
}
