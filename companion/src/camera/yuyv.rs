//! YUYV 4:2:2 (V4L2 `YUYV`, GStreamer `YUY2`) → packed RGB8. Pure.
//!
//! UVC cameras send BT.601 limited-range ("studio swing", Y 16..235, Cb/Cr 16..240), the
//! V4L2 default for SDTV-style YUV; integer fixed-point coefficients (×256) as in the usual
//! reference implementations, rounded and clamped.

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum YuyvError {
    #[error("YUYV width {width_px} px must be even and > 0 (pixels come in pairs)")]
    OddWidth { width_px: u32 },
    #[error("YUYV stride {stride_bytes} B is shorter than a row of {width_px} px ({row} B)")]
    ShortStride {
        stride_bytes: usize,
        width_px: u32,
        row: usize,
    },
    #[error("YUYV buffer has {got} B, a {width_px}×{height_px} px image needs {need} B")]
    ShortBuffer {
        got: usize,
        need: usize,
        width_px: u32,
        height_px: u32,
    },
}

/// Convert a YUYV image with rows `stride_bytes` apart (V4L2 `bytesperline`).
pub fn yuyv_to_rgb8(src: &[u8], width_px: u32, height_px: u32, stride_bytes: usize) -> Result<Vec<u8>, YuyvError> {
    if width_px == 0 || !width_px.is_multiple_of(2) {
        return Err(YuyvError::OddWidth { width_px });
    }
    let row = width_px as usize * 2;
    if stride_bytes < row {
        return Err(YuyvError::ShortStride {
            stride_bytes,
            width_px,
            row,
        });
    }
    let h = height_px as usize;
    // The last row need not be padded to the full stride.
    let need = if h == 0 { 0 } else { (h - 1) * stride_bytes + row };
    if src.len() < need {
        return Err(YuyvError::ShortBuffer {
            got: src.len(),
            need,
            width_px,
            height_px,
        });
    }
    let mut out = Vec::with_capacity(width_px as usize * h * 3);
    for y in 0..h {
        let line = &src[y * stride_bytes..y * stride_bytes + row];
        for q in line.chunks_exact(4) {
            let (y0, u, y1, v) = (q[0], q[1], q[2], q[3]);
            out.extend_from_slice(&ycbcr_to_rgb(y0, u, v));
            out.extend_from_slice(&ycbcr_to_rgb(y1, u, v));
        }
    }
    Ok(out)
}

/// One BT.601 limited-range pixel.
pub fn ycbcr_to_rgb(y: u8, cb: u8, cr: u8) -> [u8; 3] {
    let c = 298 * (y as i32 - 16);
    let d = cb as i32 - 128;
    let e = cr as i32 - 128;
    let clamp = |x: i32| ((x + 128) >> 8).clamp(0, 255) as u8;
    [clamp(c + 409 * e), clamp(c - 100 * d - 208 * e), clamp(c + 516 * d)]
}
