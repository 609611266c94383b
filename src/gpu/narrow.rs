//! The host's wide numbers turned into the shader's 32-bit ones, in one place. The GPU
//! side denies `clippy::cast_possible_truncation`: every narrowing goes through here.

use crate::error::{Error, Result};

/// An f64 rounded to the shader's f32: the one rounding a value gets on its way to the GPU.
#[allow(clippy::cast_possible_truncation)]
pub fn f32_of(v: f64) -> f32 {
    v as f32
}

/// Each component rounded to f32.
pub fn f32s_of<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(f32_of)
}

/// A count, index or byte offset as the shader's u32. The batch planner bounds every
/// such number (`engine::plan`), so an error here names a planner bug, not bad input.
pub fn u32_of<T: TryInto<u32> + Copy + std::fmt::Display>(v: T, what: &str) -> Result<u32> {
    v.try_into().map_err(|_| Error::Gpu(format!("{what} = {v} does not fit the shader's 32 bits")))
}

/// A host count (u64) as an index into host memory.
pub fn usize_of(v: u64, what: &str) -> Result<usize> {
    usize::try_from(v).map_err(|_| Error::Gpu(format!("{what} = {v} does not fit this machine's addresses")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn narrowing_rounds_floats_and_refuses_integers_that_do_not_fit() {
        assert_eq!(f32_of(0.1), 0.1f32);
        assert_eq!(f32s_of([1.0, f64::MAX]), [1.0, f32::INFINITY]);
        assert_eq!(u32_of(u64::from(u32::MAX), "n").unwrap(), u32::MAX);
        let e = u32_of(u64::from(u32::MAX) + 1, "steps").unwrap_err().to_string();
        assert!(e.contains("steps = 4294967296"), "{e}");
        assert_eq!(usize_of(7, "n").unwrap(), 7);
    }
}
