//! Helpers shared by the crate's unit tests.

/// The next number of the xorshift sequence (shifts 13, 17, 5) at `state`
/// (not 0).
pub(crate) fn xorshift(state: &mut u32) -> u32 {
    *state ^= *state << 13;
    *state ^= *state >> 17;
    *state ^= *state << 5;
    *state
}

/// The xorshift sequence from `seed` (not 0), as a generator.
pub(crate) fn xorshift_from(seed: u32) -> impl FnMut() -> u32 {
    let mut state = seed;
    move || xorshift(&mut state)
}
