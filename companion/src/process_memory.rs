//! The companion's heap policy (glibc).
//!
//! glibc serves blocks above its mmap threshold with `mmap` and returns them on `free`, but it
//! raises that threshold (up to 32 MiB) each time such a block is freed. After the first few
//! camera frames (0.9 MB at 640×480 RGB), JPEG buffers and detector tensors, those blocks come
//! from per-thread arenas that keep the freed memory resident. Measured on one companion
//! recording a 40 Hz camera with the detector running (`scripts/footprint.py --camera testsrc40`,
//! 60 s): 158 MiB resident with glibc's default, 124 MiB with the threshold fixed at 256 KiB.
//! Fixing it (which also stops the dynamic raising) keeps large blocks out of the arenas.

/// Blocks of at least this size are mmapped and returned to the system when freed.
pub const MMAP_THRESHOLD_BYTES: usize = 256 * 1024;

/// What [`bound_heap`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HeapPolicy {
    /// The threshold is fixed at [`MMAP_THRESHOLD_BYTES`].
    Fixed { mmap_threshold_bytes: usize },
    /// The operator set glibc's own `MALLOC_MMAP_THRESHOLD_`: theirs is kept.
    FromEnvironment(String),
    /// Not glibc, or glibc refused: the allocator's default stays.
    Default,
}

/// Apply the policy; call once at start-up, before the threads start.
pub fn bound_heap() -> HeapPolicy {
    if let Ok(v) = std::env::var("MALLOC_MMAP_THRESHOLD_") {
        return HeapPolicy::FromEnvironment(v);
    }
    fixed_threshold()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn fixed_threshold() -> HeapPolicy {
    // SAFETY: mallopt only changes allocator parameters; it is called before other threads run.
    let ok = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES as libc::c_int) };
    if ok == 1 {
        HeapPolicy::Fixed {
            mmap_threshold_bytes: MMAP_THRESHOLD_BYTES,
        }
    } else {
        HeapPolicy::Default
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn fixed_threshold() -> HeapPolicy {
    HeapPolicy::Default
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    #[test]
    fn glibc_takes_the_fixed_threshold() {
        // The test process has no MALLOC_MMAP_THRESHOLD_ unless the caller set one.
        let expected = match std::env::var("MALLOC_MMAP_THRESHOLD_") {
            Ok(v) => HeapPolicy::FromEnvironment(v),
            Err(_) => HeapPolicy::Fixed {
                mmap_threshold_bytes: MMAP_THRESHOLD_BYTES,
            },
        };
        assert_eq!(bound_heap(), expected);
    }
}
