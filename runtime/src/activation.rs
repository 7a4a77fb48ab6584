//! The GRU's non-linearities and the points its tables hold.
//!
//! One definition for two users: the predictor (`crate::predictor`) and the
//! runtime's build script, which tabulates these functions at build time so
//! that the tables sit in flash, not in RAM (`predictor::SIGMOID_TABLE`).
//! Nothing here names the crate, so the build script can compile it too.

/// Lower end of a table: its points run from -8 to 8.
pub const LUT_HALF_RANGE: f32 = 8.0;
/// Points per unit of the argument.
pub const LUT_STEPS_PER_UNIT: f32 = 16.0;
/// Points of a table.
pub const LUT_POINTS: usize = 257;

/// sigmoid(x) = 1 / (1 + exp(-x)), with `libm`.
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-x))
}

/// tanh(x), with `libm`.
pub fn tanh(x: f32) -> f32 {
    libm::tanhf(x)
}

/// The `LUT_POINTS` points of a table of `f`: f(i / 16 - 8).
pub fn points(f: fn(f32) -> f32) -> [f32; LUT_POINTS] {
    let mut values = [0.0; LUT_POINTS];
    for (i, v) in values.iter_mut().enumerate() {
        *v = f(i as f32 / LUT_STEPS_PER_UNIT - LUT_HALF_RANGE);
    }
    values
}
