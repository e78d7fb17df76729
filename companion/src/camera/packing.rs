//! Strip row padding: drivers and GStreamer pad rows (e.g. to 4 bytes); `CapturedFrame`'s
//! RGB8 is packed. Pure.

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PackingError {
    #[error("stride {stride_bytes} B is shorter than a row ({row_bytes} B)")]
    ShortStride { stride_bytes: usize, row_bytes: usize },
    #[error("buffer has {got} B, {rows} rows of stride {stride_bytes} B need {need} B")]
    ShortBuffer {
        got: usize,
        need: usize,
        rows: usize,
        stride_bytes: usize,
    },
}

/// `rows` rows of `row_bytes` each, `stride_bytes` apart in `src`, packed back to back.
pub fn pack_rows(src: &[u8], row_bytes: usize, stride_bytes: usize, rows: usize) -> Result<Vec<u8>, PackingError> {
    if stride_bytes < row_bytes {
        return Err(PackingError::ShortStride {
            stride_bytes,
            row_bytes,
        });
    }
    let need = if rows == 0 {
        0
    } else {
        (rows - 1) * stride_bytes + row_bytes
    };
    if src.len() < need {
        return Err(PackingError::ShortBuffer {
            got: src.len(),
            need,
            rows,
            stride_bytes,
        });
    }
    if stride_bytes == row_bytes {
        return Ok(src[..need].to_vec());
    }
    let mut out = Vec::with_capacity(row_bytes * rows);
    for r in 0..rows {
        out.extend_from_slice(&src[r * stride_bytes..r * stride_bytes + row_bytes]);
    }
    Ok(out)
}
