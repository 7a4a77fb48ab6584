//! `f32` minimum and maximum by comparisons, and the step of a predicate
//! over the non-negative floats (the tables made at start-up that replace
//! a function of a float: [`crate::spread::IncidentClock`] and
//! [`crate::features::XiLevels`]).
//!
//! The Cortex-M4F has no VMINNM/VMAXNM, so `f32::min` and `f32::max` are
//! calls to `fminf` and `fmaxf` there (about fifteen instructions with the
//! call). These are the same functions inlined: the same value as the
//! library's on that core in every case (NaN included: a NaN argument gives
//! the other one), and the same on every host, so a decision does not
//! depend on how a platform orders two zeros.
//!
//! ```
//! use runtime::float::{max, min};
//!
//! assert_eq!(min(0.5, 1.0), 0.5);
//! assert_eq!(max(-2.0, 0.0), 0.0);
//! assert_eq!(min(f32::NAN, 1.0), 1.0);
//! assert_eq!(max(f32::NAN, 0.0), 0.0);
//! ```

/// The smaller of `x` and `y`; the other one when one is NaN (`fminf` of
/// the Cortex-M4F's runtime library: `y` unless `x < y` or `y` is NaN).
#[inline(always)]
pub fn min(x: f32, y: f32) -> f32 {
    if x < y || y.is_nan() { x } else { y }
}

/// The larger of `x` and `y`; the other one when one is NaN (`fmaxf` of
/// the Cortex-M4F's runtime library: `x` unless `x < y` or `x` is NaN).
#[inline(always)]
pub fn max(x: f32, y: f32) -> f32 {
    if x < y || x.is_nan() { y } else { x }
}

/// `ceilf(x)` as a count of steps, at least `least`: `u16::MAX` when the
/// ceiling is 65,535 or more, `least` when it is below `least` or `x` is
/// NaN. The same count as `libm::ceilf` then the comparisons (tested on
/// every kind of float), from the conversion's truncation: `ceilf` is a
/// library call of about 90 instructions on the Cortex-M4F, which has no
/// rounding instruction.
///
/// ```
/// use runtime::float::ceil_steps;
///
/// assert_eq!(ceil_steps(2.25, 1), 3);
/// assert_eq!(ceil_steps(0.0, 1), 1);
/// assert_eq!(ceil_steps(65534.5, 0), u16::MAX);
/// assert_eq!(ceil_steps(f32::NAN, 0), 0);
/// ```
#[inline]
pub fn ceil_steps(x: f32, least: u16) -> u16 {
    // The ceiling is 65,535 or more exactly when x is above 65,534.
    if x > f32::from(u16::MAX - 1) {
        return u16::MAX;
    }
    // At most 65,534 here (or NaN, or negative: both truncate to 0), so
    // the truncation and its float are exact, and one comparison says
    // whether x had a fraction to round up.
    let t = x as u32;
    let ceiling = t + u32::from((t as f32) < x);
    u16::try_from(ceiling).unwrap_or(u16::MAX).max(least)
}

/// Where `holds` stops holding between the bits `low` (where it holds)
/// and `high` (where it does not), by bisection over the bits of the
/// non-negative floats, whose order is the integers': the adjacent pair
/// (the last bits it holds at, the first it does not). Right when `holds`
/// steps once in between; [`step_checked`] checks a window around it.
pub(crate) fn float_step(low: u32, high: u32, holds: impl Fn(u32) -> bool) -> (u32, u32) {
    let (mut yes, mut no) = (low, high);
    while no.saturating_sub(yes) > 1 {
        let mid = yes + (no - yes) / 2;
        if holds(mid) {
            yes = mid;
        } else {
            no = mid;
        }
    }
    (yes, no)
}

/// Whether `holds` holds on every bits within `window` below `yes` (and
/// at it) and on none from `no` to `window` above it, within
/// `low..=high`: the step [`float_step`] found, checked around.
pub(crate) fn step_checked(
    (yes, no): (u32, u32),
    window: u32,
    (low, high): (u32, u32),
    holds: impl Fn(u32) -> bool,
) -> bool {
    let below = yes.saturating_sub(window).max(low)..=yes;
    let above = no..=no.saturating_add(window).min(high);
    below.into_iter().all(&holds) && !above.into_iter().any(&holds)
}

/// 2^k as a float, for k in -126..=127 (`runtime_dsp`'s, which its
/// exponentials scale by).
pub(crate) use runtime_dsp::power_of_two;

/// `libm::expf` of a non-positive argument, the same bits, one or four
/// at a time (`runtime_dsp`'s, whose four-lane form is SSE2 on x86-64;
/// the tests below check both on every non-positive float).
pub use runtime_dsp::{exp_of_nonpositive, exp_of_nonpositive4};

#[cfg(test)]
mod tests {
    use super::*;

    /// [`ceil_steps`] as first written: `libm::ceilf`, then the
    /// comparisons of `IncidentParams`' step counts.
    fn ceil_steps_by_ceilf(x: f32, least: u16) -> u16 {
        let steps = libm::ceilf(x);
        if steps >= f32::from(u16::MAX) {
            u16::MAX
        } else {
            max(steps, f32::from(least)) as u16
        }
    }

    #[test]
    fn step_counts_equal_those_of_ceilf() {
        let patterns = (0..=u32::MAX).step_by(4093).map(f32::from_bits);
        let near = (-70_000i32..=70_000)
            .flat_map(|i| [i as f32, i as f32 + 0.5, i as f32 - 1e-3, i as f32 + 1e-3]);
        let special = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -0.0,
            65534.0,
            65534.004,
            65535.0,
            f32::MIN_POSITIVE,
            f32::MAX,
        ];
        for x in patterns.chain(near).chain(special) {
            for least in [0, 1, 7] {
                assert_eq!(
                    ceil_steps(x, least),
                    ceil_steps_by_ceilf(x, least),
                    "at {x:e}"
                );
            }
        }
    }

    /// Every pair of a set of values of every kind but two zeros of
    /// opposite sign (whose order `f32::min` leaves to the platform).
    fn pairs() -> impl Iterator<Item = (f32, f32)> {
        let values = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -1.0,
            1.0,
            0.5,
            -0.25,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            1e-42,
            7.0,
        ];
        let patterns = (0..=u32::MAX).step_by(16_777_259).map(f32::from_bits);
        let all: heapless::Vec<f32, 512> = values.into_iter().chain(patterns).collect();
        let all2 = all.clone();
        all.into_iter()
            .flat_map(move |x| all2.clone().into_iter().map(move |y| (x, y)))
    }

    #[test]
    fn min_and_max_agree_with_the_library() {
        for (x, y) in pairs() {
            let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
            assert!(same(min(x, y), x.min(y)), "min({x:e}, {y:e})");
            assert!(same(max(x, y), x.max(y)), "max({x:e}, {y:e})");
        }
    }

    #[test]
    fn zeros_order_as_on_the_target() {
        assert!(min(-0.0, 0.0).is_sign_positive());
        assert!(min(0.0, -0.0).is_sign_negative());
        assert!(max(-0.0, 0.0).is_sign_negative());
        assert!(max(0.0, -0.0).is_sign_positive());
    }

    /// The same bits, or both NaN.
    fn same(a: f32, b: f32) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// The exponential of a non-positive float is the library's, bit for
    /// bit, on every one of them (2^31 + 1: about 20 s; `libm` is
    /// optimized in test builds), and on the special values.
    #[test]
    fn the_exponential_of_every_nonpositive_float_is_the_library_s() {
        let wrong = (0x8000_0000u32..=u32::MAX)
            .chain([0, 0x3f80_0000, 0x7f80_0000, 0x7fc0_0000])
            .map(f32::from_bits)
            .find(|x| !same(exp_of_nonpositive(*x), libm::expf(*x)))
            .map(f32::to_bits);
        assert_eq!(wrong, None, "the first float whose exponential differs");
    }

    /// Four lanes at a time, the exponentials are the one-value form's on
    /// every non-positive float (four neighbours a call), and on special
    /// values among others.
    #[test]
    fn four_exponentials_at_once_are_each_one() {
        let check = |x: [f32; 4]| {
            let (four, each) = (exp_of_nonpositive4(x), x.map(exp_of_nonpositive));
            four.iter().zip(&each).all(|(a, b)| same(*a, *b))
        };
        let wrong = (0x8000_0000u32..=u32::MAX)
            .step_by(4)
            .map(|b| [b, b | 1, b | 2, b | 3].map(f32::from_bits))
            .find(|x| !check(*x));
        assert_eq!(wrong, None, "the first four whose exponentials differ");
        let special = [
            0.0,
            -0.0,
            f32::NAN,
            f32::NEG_INFINITY,
            1.5,
            -87.5,
            -103.97,
            -0.35,
        ];
        for x in special.windows(4) {
            assert!(check([x[0], x[1], x[2], x[3]]), "{x:?}");
        }
    }
}
