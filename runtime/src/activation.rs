//! The GRU's non-linearities and the points its tables hold.
//!
//! One definition for two users: the predictor (`crate::predictor`) and the
//! runtime's build script, which tabulates these functions at build time so
//! that the tables sit in flash, not in RAM (`predictor::SIGMOID_TABLE`).
//! Nothing here names the crate, so the build script can compile it too.

/// Half the range of a table: its cells cover [-8, 8].
pub const LUT_HALF_RANGE: f32 = 8.0;
/// Cells per unit of the argument.
pub const LUT_CELLS_PER_UNIT: f32 = 64.0;
/// Cells of a table.
pub const LUT_CELLS: usize = 1024;

/// sigmoid(x) = 1 / (1 + exp(-x)), with `libm`.
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-x))
}

/// tanh(x), with `libm`.
pub fn tanh(x: f32) -> f32 {
    libm::tanhf(x)
}

/// The `LUT_CELLS` values of a table of `f`: f at the middle of each cell,
/// f((i + 1/2) / 64 - 8).
pub fn cells(f: fn(f32) -> f32) -> [f32; LUT_CELLS] {
    let mut values = [0.0; LUT_CELLS];
    for (i, v) in values.iter_mut().enumerate() {
        *v = f((i as f32 + 0.5) / LUT_CELLS_PER_UNIT - LUT_HALF_RANGE);
    }
    values
}
