//! The pure decisions of V4L2 capture: is this a capture device, which pixel format to ask
//! for, did the driver accept what we asked, which clock stamped a buffer.

use serde::Deserialize;

use super::abi::{
    PixFormat, V4L2_BUF_FLAG_TIMESTAMP_MASK, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, V4L2_BUF_FLAG_TSTAMP_SRC_MASK,
    V4L2_BUF_FLAG_TSTAMP_SRC_SOE, V4L2_CAP_DEVICE_CAPS, V4L2_CAP_STREAMING, V4L2_CAP_VIDEO_CAPTURE, V4L2_PIX_FMT_JPEG,
    V4L2_PIX_FMT_MJPEG, V4L2_PIX_FMT_YUYV, fourcc_str,
};

/// The pixel format the config asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FormatPreference {
    /// Compressed frames, passed through to the recorder untouched.
    Mjpeg,
    /// Raw 4:2:2, converted to RGB8 here (more USB bandwidth, no JPEG artefacts).
    Yuyv,
    /// MJPEG when the device offers it, else YUYV.
    #[default]
    Auto,
}

/// What the capture loop receives per buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureFormat {
    /// Motion-JPEG (fourcc `MJPG` or `JPEG`); the fourcc as the device names it.
    Mjpeg {
        fourcc: u32,
    },
    Yuyv,
}

impl CaptureFormat {
    pub fn fourcc(self) -> u32 {
        match self {
            CaptureFormat::Mjpeg { fourcc } => fourcc,
            CaptureFormat::Yuyv => V4L2_PIX_FMT_YUYV,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NegotiationError {
    #[error("lacks {0} (capabilities 0x{1:08x})")]
    MissingCapability(&'static str, u32),
    #[error("offers none of the formats asked for ({wanted}); it offers: {offered}")]
    NoUsableFormat { wanted: &'static str, offered: String },
    #[error("driver changed the format to {got_w}×{got_h} px {got_fourcc} (asked {want_w}×{want_h} px {want_fourcc})")]
    FormatRejected {
        want_w: u32,
        want_h: u32,
        want_fourcc: String,
        got_w: u32,
        got_h: u32,
        got_fourcc: String,
    },
    #[error("frame rate {0} fps is not positive and finite")]
    BadFps(f64),
}

/// The capabilities of the opened node: `device_caps` when the driver reports it
/// (a multi-node driver's `capabilities` describe the whole device).
pub fn node_capabilities(capabilities: u32, device_caps: u32) -> u32 {
    if capabilities & V4L2_CAP_DEVICE_CAPS != 0 {
        device_caps
    } else {
        capabilities
    }
}

/// A usable node captures video and streams (mmap I/O).
pub fn check_capabilities(capabilities: u32, device_caps: u32) -> Result<(), NegotiationError> {
    let caps = node_capabilities(capabilities, device_caps);
    if caps & V4L2_CAP_VIDEO_CAPTURE == 0 {
        return Err(NegotiationError::MissingCapability(
            "V4L2_CAP_VIDEO_CAPTURE (not a single-planar video capture node)",
            caps,
        ));
    }
    if caps & V4L2_CAP_STREAMING == 0 {
        return Err(NegotiationError::MissingCapability(
            "V4L2_CAP_STREAMING (no mmap streaming I/O)",
            caps,
        ));
    }
    Ok(())
}

/// Pick the format from the device's list (VIDIOC_ENUM_FMT order).
pub fn choose_format(pref: FormatPreference, offered: &[u32]) -> Result<CaptureFormat, NegotiationError> {
    let mjpeg = offered
        .iter()
        .copied()
        .find(|&f| f == V4L2_PIX_FMT_MJPEG || f == V4L2_PIX_FMT_JPEG)
        .map(|fourcc| CaptureFormat::Mjpeg { fourcc });
    let yuyv = offered.contains(&V4L2_PIX_FMT_YUYV).then_some(CaptureFormat::Yuyv);
    let (found, wanted) = match pref {
        FormatPreference::Mjpeg => (mjpeg, "MJPG/JPEG"),
        FormatPreference::Yuyv => (yuyv, "YUYV"),
        FormatPreference::Auto => (mjpeg.or(yuyv), "MJPG/JPEG or YUYV"),
    };
    found.ok_or_else(|| NegotiationError::NoUsableFormat {
        wanted,
        offered: if offered.is_empty() {
            "nothing".into()
        } else {
            offered.iter().map(|&f| fourcc_str(f)).collect::<Vec<_>>().join(", ")
        },
    })
}

/// S_FMT may silently adjust size or format; our calibration is for one size, so any
/// change is an error.
pub fn check_negotiated(
    want_w: u32,
    want_h: u32,
    want: CaptureFormat,
    got: &PixFormat,
) -> Result<(), NegotiationError> {
    if got.width == want_w && got.height == want_h && got.pixelformat == want.fourcc() {
        Ok(())
    } else {
        Err(NegotiationError::FormatRejected {
            want_w,
            want_h,
            want_fourcc: fourcc_str(want.fourcc()),
            got_w: got.width,
            got_h: got.height,
            got_fourcc: fourcc_str(got.pixelformat),
        })
    }
}

/// The frame interval to request for `fps`, as V4L2's fraction (seconds per frame):
/// integer rates exactly (30 → 1/30), others to 1/1000 fps (29.97 → 100/2997 s).
pub fn frame_interval(fps: f64) -> Result<(u32, u32), NegotiationError> {
    if !fps.is_finite() || fps <= 0.0 || fps > 10_000.0 {
        return Err(NegotiationError::BadFps(fps));
    }
    if (fps - fps.round()).abs() < 1e-9 {
        return Ok((1, fps.round() as u32));
    }
    let milli = (fps * 1000.0).round() as u32;
    let g = gcd(1000, milli);
    Ok((1000 / g, milli / g))
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// Which clock a dequeued buffer's timestamp is on, from its flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BufferClock {
    /// `CLOCK_MONOTONIC`; `start_of_exposure` when the driver stamps exposure start
    /// (otherwise the stamp is end of frame, the UVC default).
    Monotonic { start_of_exposure: bool },
    /// Unknown or copied from the application: unusable as a capture time.
    Other,
}

pub fn buffer_clock(flags: u32) -> BufferClock {
    if flags & V4L2_BUF_FLAG_TIMESTAMP_MASK == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC {
        BufferClock::Monotonic {
            start_of_exposure: flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK == V4L2_BUF_FLAG_TSTAMP_SRC_SOE,
        }
    } else {
        BufferClock::Other
    }
}

/// The capture instant on `CLOCK_MONOTONIC` for a buffer: the driver's stamp when it is
/// monotonic, else the time we dequeued it (later than capture by the driver's latency —
/// the shell warns once). Returns whether the driver's stamp was used.
pub fn capture_monotonic_ns(flags: u32, buffer_stamp_ns: u64, dequeued_ns: u64) -> (u64, bool) {
    match buffer_clock(flags) {
        // A zero stamp means the driver did not fill it in despite the flag.
        BufferClock::Monotonic { .. } if buffer_stamp_ns > 0 => (buffer_stamp_ns, true),
        _ => (dequeued_ns, false),
    }
}
