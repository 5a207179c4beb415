//! Run-time dispatch to AVX2 for the loops the compiler vectorises: the same source compiled
//! twice, once for the baseline x86-64 target and once with 256-bit lanes. Only AVX2 is
//! enabled, never FMA: without fused multiply-adds both builds round every operation alike,
//! so their results are bit-identical and a dataset's output does not depend on the CPU.

use std::sync::atomic::{AtomicBool, Ordering};

static BASELINE_ONLY: AtomicBool = AtomicBool::new(false);

/// Whether this CPU runs the AVX2 builds (and they are not turned off).
#[inline]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !BASELINE_ONLY.load(Ordering::Relaxed) && std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs the baseline builds only (from now on, in the whole process): to check that both
/// builds give the same bits.
pub fn set_baseline_only(on: bool) {
    BASELINE_ONLY.store(on, Ordering::Relaxed);
}
