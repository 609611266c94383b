//! Subnormal f32 values flushed to zero while the CPU engine marches.
//!
//! A decaying motion passes the smallest normal f32 (1.2e-38) after a few tens of seconds
//! far below the flutter speed. In IEEE arithmetic its f32 state then sticks at subnormal
//! values (a step `x + dt k x` rounds back to `x`), and on x86 every operation on a
//! subnormal takes a microcode assist: a 60 s sweep of such decays ran 32 times slower
//! (docs/performance-log.md). Physically these values are zero: the classification's
//! amplitude floor is 1e-8 rad by default, thirty orders of magnitude above. So the CPU
//! engine marches with the SSE control register's flush-to-zero (results) and
//! denormals-are-zero (inputs) bits set, the way GPUs commonly run f32 shaders, and
//! restores the register afterwards.
//!
//! The register is set and restored with `stmxcsr`/`ldmxcsr` in inline assembly. The
//! compiler assumes IEEE arithmetic when it folds constants; the march only computes with
//! values it reads at run time, and every path of the CPU engine (the vector blocks, fused
//! or exact, and the scalar mirror of the traced instances) runs under the same mode, so
//! they still agree to the bit. On other architectures this is a no-op: their cores
//! (ARM's among them) compute with subnormals at full speed.

/// Flush-to-zero (bit 15) and denormals-are-zero (bit 6) of MXCSR.
#[cfg(target_arch = "x86_64")]
const FLUSH_BITS: u32 = (1 << 15) | (1 << 6);

/// While alive, this thread's f32 and f64 arithmetic flushes subnormals to zero; dropped,
/// the thread's previous mode is back.
#[must_use = "the mode lasts only while the guard lives"]
pub struct FlushSubnormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushSubnormals {
    /// Sets the mode on this thread.
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let saved = read_mxcsr();
            write_mxcsr(saved | FLUSH_BITS);
            FlushSubnormals { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        FlushSubnormals {}
    }
}

impl Default for FlushSubnormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushSubnormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        write_mxcsr(self.saved);
    }
}

#[cfg(target_arch = "x86_64")]
fn read_mxcsr() -> u32 {
    let mut v: u32 = 0;
    // SAFETY: `stmxcsr` stores the 4-byte register at the address of `v`, which is valid
    // for writes; it touches nothing else.
    unsafe { std::arch::asm!("stmxcsr [{}]", in(reg) &mut v, options(nostack, preserves_flags)) };
    v
}

#[cfg(target_arch = "x86_64")]
fn write_mxcsr(v: u32) {
    // SAFETY: `ldmxcsr` loads the register from `v`, a value read from it with only the
    // flush bits changed (no reserved bit is set).
    unsafe { std::arch::asm!("ldmxcsr [{}]", in(reg) &v, options(nostack, preserves_flags, readonly)) };
}

/// Half the smallest normal f32, computed at run time: 0 while subnormals are flushed.
#[cfg(test)]
fn half_of_smallest_normal() -> f32 {
    std::hint::black_box(f32::MIN_POSITIVE) * std::hint::black_box(0.5f32)
}

/// Whether a subnormal result survives on this thread (IEEE arithmetic, no flushing).
#[cfg(test)]
pub(crate) fn subnormals_survive() -> bool {
    half_of_smallest_normal() != 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subnormals_are_zero_while_the_guard_lives_and_back_after() {
        assert!(subnormals_survive(), "IEEE arithmetic before");
        {
            let _flush = FlushSubnormals::new();
            #[cfg(target_arch = "x86_64")]
            {
                assert_eq!(half_of_smallest_normal(), 0.0, "a subnormal result is flushed");
                // An input that is subnormal is read as zero.
                let tiny = std::hint::black_box(f32::from_bits(1));
                assert_eq!(tiny * std::hint::black_box(2.0f32.powi(100)), 0.0);
                // Nested guards restore the flushing mode, not IEEE, when the inner one ends.
                drop(FlushSubnormals::new());
                assert_eq!(half_of_smallest_normal(), 0.0);
            }
        }
        assert!(subnormals_survive(), "IEEE arithmetic after");
    }
}
