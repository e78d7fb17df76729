//! The recorder's state for the heartbeat (the operator's per-MAV panel): the current
//! recording's frame counters and the free space of the recording directory. The mapping is
//! pure; [`free_disk_bytes`] is the one syscall (statvfs).

use std::path::Path;
use std::sync::atomic::Ordering;

use aircap_protocol::RecorderStatus;

use super::RecorderStats;

/// The status from the current recording's counters (`None`: not recording) and the disk.
pub fn recorder_status(stats: Option<&RecorderStats>, free_disk_bytes: Option<u64>) -> RecorderStatus {
    RecorderStatus {
        frames_recorded: stats.map_or(0, |s| s.images_written.load(Ordering::Relaxed)),
        frames_dropped: stats.map_or(0, |s| s.images_dropped.load(Ordering::Relaxed)),
        free_disk_bytes,
    }
}

/// Bytes an unprivileged writer may still use on the file system holding `dir` (its nearest
/// existing ancestor before the first recording creates it); `None` if it cannot be read.
pub fn free_disk_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let existing = dir
        .ancestors()
        .map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p })
        .find(|p| p.exists())?;
    let c = std::ffi::CString::new(existing.as_os_str().as_bytes()).ok()?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a NUL-terminated path and `st` a valid statvfs to fill.
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut st) };
    (rc == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_of_the_recording_or_zero_without_one() {
        let s = RecorderStats::default();
        s.images_written.store(120, Ordering::Relaxed);
        s.images_dropped.store(3, Ordering::Relaxed);
        assert_eq!(
            recorder_status(Some(&s), Some(5)),
            RecorderStatus {
                frames_recorded: 120,
                frames_dropped: 3,
                free_disk_bytes: Some(5)
            }
        );
        assert_eq!(recorder_status(None, None), RecorderStatus::default());
    }

    #[test]
    fn free_space_of_a_directory_and_of_one_not_created_yet() {
        let d = tempfile::tempdir().unwrap();
        let here = free_disk_bytes(d.path()).expect("statvfs of a temp dir");
        assert!(here > 0);
        let later = free_disk_bytes(&d.path().join("recordings/not/yet")).expect("its ancestor");
        // Same file system; other writers may change it a little in between.
        assert!(later.abs_diff(here) < 1 << 30, "{here} vs {later}");
        assert_eq!(
            free_disk_bytes(Path::new("relative-dir-that-does-not-exist")),
            free_disk_bytes(Path::new("."))
        );
    }
}
