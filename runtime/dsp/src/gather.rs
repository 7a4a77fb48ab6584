//! The symmetric sums of the exposures' build: each of two (or four)
//! points and each point of a block take each other's terms, a product of
//! weight and reciprocal distance. On the target one loop of inline
//! assembly, [`gather_pairs`]; its plain twin, [`gather_pairs_portably`],
//! is the oracle of its test there (the QEMU board's `kernels` example).

use crate::sad_u8x4;

/// A point of a symmetric sum of [`gather_pairs`]: its cell (packed by
/// [`pack_cell`](crate::pack_cell), in a word), its weight, and the terms it gathered.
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
/// terms: with r = `table[d]` at their distance d (the [`sad_u8x4`](crate::sad_u8x4) of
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
pub fn gather_pairs(xs: &mut [Gathering; 2], ys: &mut [Gathering], table: &[u32; RECIPROCALS]) {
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
pub fn gather_quads(xs: &mut [Gathering; 4], ys: &mut [Gathering], table: &[u32; RECIPROCALS]) {
    #[cfg(dsp)]
    {
        if let ([low, high], _) = xs.as_chunks_mut::<2>() {
            gather_pairs(low, ys, table);
            gather_pairs(high, ys, table);
        }
    }
    #[cfg(not(dsp))]
    {
        let r = |a: u32, b: u32| {
            table
                .get(sad_u8x4(a, b) as usize & (RECIPROCALS - 1))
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

/// Entries of a table of reciprocals: a power of two above the largest
/// [`sad_u8x4`](crate::sad_u8x4) (1,020), so that a distance indexes it
/// with no check.
pub const RECIPROCALS: usize = 1024;

/// The table of fixed-point reciprocals `r(d)` = 2^BITS / d, the `f32`
/// quotient truncated, and `r(0)` = 0, that the sums of [`gather_pairs`]
/// take, made by [`Reciprocals::new`] only: so that a kernel may compute
/// an entry where that is cheaper than reading it ([`Reciprocals::gather_quads`]
/// on x86-64 with AVX2). The quotient of two exact floats is correctly
/// rounded, the same on every IEEE 754 machine and in the compiler's
/// evaluation, so the computed entries are the table's.
///
/// `BITS` is at most 30 (a larger one fails the build), so that every
/// entry is an `i32`.
///
/// ```
/// use runtime_dsp::Reciprocals;
/// const R: Reciprocals<27> = Reciprocals::new();
/// assert_eq!(R.table()[0], 0);
/// assert_eq!(R.table()[1], 1 << 27);
/// // 2^27 / 3 is 44,739,242.67, whose nearest f32 is 44,739,244.
/// assert_eq!(R.table()[3], 44_739_244);
/// ```
#[derive(Clone, Debug)]
pub struct Reciprocals<const BITS: u32> {
    table: [u32; RECIPROCALS],
}

impl<const BITS: u32> Reciprocals<BITS> {
    /// The table, made at compile time where it is a constant.
    pub const fn new() -> Self {
        const { assert!(BITS <= 30, "a reciprocal of 2^BITS must be an i32") };
        let mut table = [0u32; RECIPROCALS];
        let mut d = 1;
        while d < RECIPROCALS {
            table[d] = Self::quotient(d as u32);
            d += 1;
        }
        Self { table }
    }

    /// 2^BITS, exact in an `f32`.
    const SCALE: f32 = (1u64 << BITS) as f32;

    /// r(d) for d >= 1: 2^BITS / d in `f32`, truncated (exact: below 2^31).
    const fn quotient(d: u32) -> u32 {
        (Self::SCALE / d as f32) as u32
    }

    /// The table: r(d) at index d.
    pub const fn table(&self) -> &[u32; RECIPROCALS] {
        &self.table
    }

    /// [`gather_quads`] with this table: on x86-64 with AVX2 (found at
    /// run time), eight points of `ys` at a time with their reciprocals
    /// computed (`VDIVPS`) rather than read, and the rest with the table;
    /// elsewhere, [`gather_quads`]. The same sums.
    #[inline(always)]
    pub fn gather_quads(&self, xs: &mut [Gathering; 4], ys: &mut [Gathering]) {
        #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
        let ys = crate::x86::gather_quads_by_quotients(xs, ys, Self::SCALE);
        gather_quads(xs, ys, &self.table);
    }

    /// Changes each point of `changes` from its old weight to its new one
    /// in every sum of `sums`, the sum of the point whose cell is at the
    /// same index of `cells`: with r = r(d) at the distance d of the two
    /// cells ([`sad_u8x4`](crate::sad_u8x4)), `sums[i]` gains
    /// [`high_product`]`(new, r)` and loses `high_product(old, r)` of
    /// each change (wrapping). On x86-64 with AVX2 (found at run time),
    /// eight sums at a time with the reciprocals computed, the rest (and
    /// all elsewhere) one at a time from the table: the same sums, as
    /// wrapping sums are the same in any order.
    ///
    /// ```
    /// use runtime_dsp::{Change, Reciprocals, high_product, pack_cell};
    /// const R: Reciprocals<27> = Reciprocals::new();
    /// let cells: [u32; 3] = [pack_cell(0, 0).into(), pack_cell(3, 1).into(), pack_cell(9, 9).into()];
    /// let mut sums = [10, 20, 30];
    /// let change = Change { cell: cells[1], old: 1 << 20, new: 3 << 20 };
    /// R.change(&mut sums, &cells, &[change]);
    /// let term = |w, d: usize| high_product(w, R.table()[d]);
    /// assert_eq!(sums[0], 10 + term(3 << 20, 4) - term(1 << 20, 4));
    /// assert_eq!(sums[1], 20); // r(0) is 0: a point's own sum is left
    /// ```
    #[inline(always)]
    pub fn change(&self, sums: &mut [u32], cells: &[u32], changes: &[Change]) {
        let n = sums.len().min(cells.len());
        let (sums, cells) = (
            sums.get_mut(..n).unwrap_or(&mut []),
            cells.get(..n).unwrap_or(&[]),
        );
        #[cfg(all(not(dsp), target_arch = "x86_64", target_feature = "sse2"))]
        let (sums, cells) = crate::x86::change_by_quotients(sums, cells, changes, Self::SCALE);
        for (sum, cell) in sums.iter_mut().zip(cells) {
            *sum = self.changed(*sum, *cell, changes);
        }
    }

    /// One sum of [`Reciprocals::change`], from the table: `sum`, the sum
    /// of the point at `cell`, with `changes` made (for a caller that
    /// keeps its cells elsewhere than in an array).
    #[inline(always)]
    pub fn changed(&self, sum: u32, cell: u32, changes: &[Change]) -> u32 {
        changes.iter().fold(sum, |sum, c| {
            let r = self
                .table
                .get(sad_u8x4(cell, c.cell) as usize & (RECIPROCALS - 1))
                .copied()
                .unwrap_or(0);
            sum.wrapping_add(high_product(c.new, r))
                .wrapping_sub(high_product(c.old, r))
        })
    }
}

/// A point whose weight changes, for [`Reciprocals::change`]: its cell,
/// its old weight and its new one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Change {
    /// The cell, upper bytes zero.
    pub cell: u32,
    /// The weight the sums hold.
    pub old: u32,
    /// The weight they are to hold.
    pub new: u32,
}

impl<const BITS: u32> Default for Reciprocals<BITS> {
    fn default() -> Self {
        Self::new()
    }
}

/// [`gather_pairs`] in plain Rust: its twin, and the oracle of its test
/// on the target.
#[inline(always)]
pub fn gather_pairs_portably(
    xs: &mut [Gathering; 2],
    ys: &mut [Gathering],
    table: &[u32; RECIPROCALS],
) {
    let r = |a: u32, b: u32| {
        table
            .get(sad_u8x4(a, b) as usize & (RECIPROCALS - 1))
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
    use super::*;
    use crate::testing::draws;

    /// Four points and forty drawn by `next`, their weights below 2^31
    /// when `narrow` (else over it too, where the products are signed).
    fn drawn(next: &mut impl FnMut() -> u32, narrow: bool) -> ([Gathering; 4], [Gathering; 40]) {
        let shift = if narrow { 1 } else { 0 };
        let mut point = || Gathering {
            cell: next(),
            weight: next() >> shift,
            gathered: next(),
        };
        (
            [point(), point(), point(), point()],
            core::array::from_fn(|_| point()),
        )
    }

    /// What the four points and the first `len` of `ys` gather by two
    /// pairs of the portable twin.
    fn by_pairs(
        (mut xs, mut ys): ([Gathering; 4], [Gathering; 40]),
        len: usize,
        table: &[u32; RECIPROCALS],
    ) -> ([Gathering; 4], [Gathering; 40]) {
        let (low, high) = xs.split_at_mut(2);
        gather_pairs_portably(low.try_into().unwrap(), &mut ys[..len], table);
        gather_pairs_portably(high.try_into().unwrap(), &mut ys[..len], table);
        (xs, ys)
    }

    #[test]
    fn gathering_four_points_is_gathering_two_pairs() {
        let mut next = draws(0x9e37_79b9);
        // Reciprocals to i32::MAX, and (the second half of the lengths)
        // over it, where the products are signed.
        let table: [u32; 1024] = core::array::from_fn(|_| next() >> 1);
        let wide: [u32; 1024] = core::array::from_fn(|_| next());
        for case in 0..80 {
            let len = case % 40;
            let table = if case < 40 { &table } else { &wide };
            let (mut xs, mut ys) = drawn(&mut next, case < 40);
            let want = by_pairs((xs, ys), len, table);
            gather_quads(&mut xs, &mut ys[..len], table);
            assert_eq!((xs, ys), want, "{len} points");
        }
    }

    /// The reciprocals' gathering (on x86-64 with AVX2, the computed
    /// quotients eight points at a time) against the table's twin, on
    /// every length to 40 (the eights and what is left of them), with
    /// cells of four arbitrary bytes (distances to 1,020), some shared
    /// (distance 0), and weights over `i32::MAX` (signed products).
    fn check_reciprocals<const BITS: u32>(seed: u32) {
        let reciprocals = Reciprocals::<BITS>::new();
        let mut next = draws(seed);
        for case in 0..120 {
            let len = case % 40;
            let (mut xs, mut ys) = drawn(&mut next, case < 80);
            if case % 3 == 0 {
                ys[len / 2].cell = xs[case % 4].cell;
            }
            let want = by_pairs((xs, ys), len, reciprocals.table());
            reciprocals.gather_quads(&mut xs, &mut ys[..len]);
            assert_eq!((xs, ys), want, "2^{BITS}, {len} points");
        }
    }

    #[test]
    fn gathering_by_the_reciprocals_is_gathering_by_their_table() {
        check_reciprocals::<27>(0x2545_f491);
        check_reciprocals::<30>(0x6c07_8965);
        check_reciprocals::<0>(0x9908_b0df);
    }

    /// The changes (on x86-64 with AVX2, eight sums at a time with the
    /// quotients computed) against one sum at a time from the table, on
    /// every length to 40, cells of four arbitrary bytes (some shared:
    /// distance 0), weights over `i32::MAX` (signed products), and up to
    /// nine changes.
    fn check_changes<const BITS: u32>(seed: u32) {
        let reciprocals = Reciprocals::<BITS>::new();
        let mut next = draws(seed);
        for case in 0..120 {
            let len = case % 40;
            let cells: [u32; 40] = core::array::from_fn(|_| next());
            let sums: [u32; 40] = core::array::from_fn(|_| next());
            let shift = if case < 80 { 1 } else { 0 };
            let changes: [Change; 9] = core::array::from_fn(|k| Change {
                cell: if k == 0 { cells[len / 2] } else { next() },
                old: next() >> shift,
                new: next() >> shift,
            });
            let changes = &changes[..case % 10];
            let mut want = sums;
            for (sum, cell) in want.iter_mut().zip(&cells).take(len) {
                *sum = reciprocals.changed(*sum, *cell, changes);
            }
            let mut got = sums;
            reciprocals.change(&mut got[..len], &cells[..len], changes);
            assert_eq!(got, want, "2^{BITS}, {len} sums, {} changes", changes.len());
        }
    }

    #[test]
    fn changing_by_the_reciprocals_is_changing_by_their_table() {
        check_changes::<27>(0x2545_f491);
        check_changes::<30>(0x6c07_8965);
        check_changes::<0>(0x9908_b0df);
    }

    #[test]
    fn the_reciprocals_are_the_quotients_truncated() {
        let table = *Reciprocals::<27>::new().table();
        assert_eq!(table[0], 0);
        for (d, r) in table.iter().enumerate().skip(1) {
            let exact = f64::from(1u32 << 27) / d as f64;
            // The f32 quotient is within half its unit (2^-24 of it) of
            // the exact one, and an integer at most 1 below it.
            let (low, high) = (exact * (1.0 - 1e-7) - 1.0, exact * (1.0 + 1e-7));
            assert!((low..=high).contains(&f64::from(*r)), "d = {d}: {r}");
        }
        assert_eq!(Reciprocals::<30>::new().table()[1], 1 << 30);
    }
}
