//! Keeps glibc malloc from returning big blocks to the kernel between updates. Offered here, chosen
//! by the binary (`atoc learner` calls it; the update bench does too, to measure what runs): the
//! library never changes process-wide allocator settings on its own.
//!
//! Every burn-flex matmul output is a fresh zeroed allocation of up to a few MB. With glibc's
//! defaults (blocks ≥ 128 KiB come from `mmap`, freed ones are unmapped at once) each update pays
//! page faults and kernel zeroing for tens of MB; raising the mmap and trim thresholds lets freed
//! blocks be reused from the heap instead.

/// The thresholds set by [`keep_freed_memory`] (256 MiB: far above any tensor of an update).
pub const THRESHOLD_BYTES: i32 = 256 << 20;

/// Call once at process start, before the first update. Returns whether both settings took.
/// A no-op returning `false` on platforms other than Linux with glibc.
#[allow(unsafe_code)] // mallopt has no safe wrapper in libc or nix
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters; it is safe to call at any time.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, THRESHOLD_BYTES) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, THRESHOLD_BYTES) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
