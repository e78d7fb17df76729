//! Recording cost of one camera frame: what the recorder does today (JPEG → base64 inside a
//! JSON `foxglove.CompressedImage`, jsonschema encoding) against what the Foxglove protobuf
//! `foxglove.CompressedImage` would cost (raw JPEG bytes in a protobuf message), both into a
//! zstd-chunked MCAP like the recorder's. Per frame: CPU (thread time, so the result does not
//! depend on other load) of wrapping + MCAP write + compression, and bytes on disk; then the
//! bytes/s at 40 Hz. The JPEG encode itself (the same for both) is measured separately.
//!
//! `cargo bench -p aircap-campaign --bench recording_cost` (FRAMES=N, default 200).
//! The protobuf body is hand-encoded (field numbers from foxglove/schemas CompressedImage.proto:
//! timestamp = 1, data = 2, format = 3, frame_id = 4) so that no new dependency is needed to
//! measure; a switch would use the `foxglove` crate's generated types.

use std::io::Cursor;
use std::time::Duration;

use aircap_companion::recording::schemas;
use aircap_protocol::Timestamp;

/// CPU time of the calling thread (Linux `CLOCK_THREAD_CPUTIME_ID`).
fn thread_cpu() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through the valid pointer we pass.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// The same textured frame generator as companion/benches/recording_load.rs.
fn texture(seq: u64) -> Vec<u8> {
    let (w, h) = (640u64, 480u64);
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15 ^ seq;
    let mut out = Vec::with_capacity((w * h * 3) as usize);
    for r in 0..h {
        for c in 0..w {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let grain = (x % 40) as u8;
            if r < h / 3 {
                out.extend_from_slice(&[120 + (r / 4) as u8, 160 + (r / 4) as u8, 230]);
            } else {
                let g = 90 + ((c + seq * 3) % 64) as u8 / 2 + grain;
                out.extend_from_slice(&[40 + grain / 2, g, 30 + grain / 3]);
            }
        }
    }
    out
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn field_bytes(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    varint(out, ((field << 3) | 2) as u64);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// foxglove.CompressedImage in protobuf wire format.
fn compressed_image_protobuf(stamp: Timestamp, frame_id: &str, jpeg: &[u8]) -> Vec<u8> {
    let ns = stamp.as_nanos();
    let mut ts = Vec::new();
    varint(&mut ts, 1 << 3);
    varint(&mut ts, (ns / 1_000_000_000) as u64);
    varint(&mut ts, 2 << 3);
    varint(&mut ts, (ns % 1_000_000_000) as u64);
    let mut out = Vec::with_capacity(jpeg.len() + 64);
    field_bytes(&mut out, 1, &ts);
    field_bytes(&mut out, 2, jpeg);
    field_bytes(&mut out, 3, b"jpeg");
    field_bytes(&mut out, 4, frame_id.as_bytes());
    out
}

struct Cost {
    cpu_per_frame: Duration,
    bytes_per_frame: f64,
    payload_per_frame: f64,
}

fn record(jpegs: &[Vec<u8>], protobuf: bool) -> Cost {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4 << 20))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let (name, enc, data, msg_enc) = if protobuf {
        // The real schema would be the FileDescriptorSet; its size is a one-off per file.
        (
            "foxglove.CompressedImage".to_string(),
            "protobuf",
            vec![0u8; 600],
            "protobuf",
        )
    } else {
        let s = schemas::COMPRESSED_IMAGE;
        (s.name.to_string(), s.encoding, s.data.as_bytes().to_vec(), "json")
    };
    let schema = w.add_schema(&name, enc, &data).unwrap();
    let ch = w
        .add_channel(schema, "/camera/image", msg_enc, &Default::default())
        .unwrap();
    let t0 = Timestamp::from_secs_f64(1_700_000_000.0);
    let mut payload = 0usize;
    let cpu0 = thread_cpu();
    for (k, jpeg) in jpegs.iter().enumerate() {
        let stamp = t0.plus_secs(k as f64 / 40.0);
        let body = if protobuf {
            compressed_image_protobuf(stamp, "cam0", jpeg)
        } else {
            serde_json::to_vec(&schemas::compressed_image(stamp, "cam0", jpeg)).unwrap()
        };
        payload += body.len();
        let t = stamp.as_nanos() as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: t,
                publish_time: t,
            },
            &body,
        )
        .unwrap();
    }
    w.finish().unwrap();
    let cpu = thread_cpu() - cpu0;
    let bytes = w.into_inner().into_inner().len();
    let n = jpegs.len() as f64;
    Cost {
        cpu_per_frame: cpu.div_f64(n),
        bytes_per_frame: bytes as f64 / n,
        payload_per_frame: payload as f64 / n,
    }
}

fn main() {
    let frames: usize = std::env::var("FRAMES").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    // Every frame distinct: repeated frames would let zstd match whole JPEGs across frames
    // within a chunk and make the on-disk size meaningless (an earlier version cycled 8).
    let mut jpeg_cpu = Duration::ZERO;
    let jpegs: Vec<Vec<u8>> = (0..frames)
        .map(|k| {
            let raw = texture(k as u64);
            let mut out = Vec::new();
            let cpu0 = thread_cpu();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90)
                .encode(&raw, 640, 480, image::ExtendedColorType::Rgb8)
                .unwrap();
            jpeg_cpu += thread_cpu() - cpu0;
            out
        })
        .collect();
    let jpeg_cpu = jpeg_cpu.div_f64(frames as f64);
    let jpeg_bytes = jpegs.iter().map(|j| j.len()).sum::<usize>() as f64 / frames as f64;
    println!("640×480 textured frames (each distinct), JPEG quality 90, {frames} frames, zstd chunks of 4 MiB");
    println!(
        "JPEG encode (both variants): {:.2} ms CPU/frame, {:.1} KiB/frame",
        jpeg_cpu.as_secs_f64() * 1e3,
        jpeg_bytes / 1024.0
    );
    println!(
        "{:<34} {:>12} {:>14} {:>14} {:>12}",
        "variant", "CPU ms/frame", "payload KiB/f", "on disk KiB/f", "MB/s @40 Hz"
    );
    for (label, pb) in [
        ("json+base64 (today)", false),
        ("protobuf (foxglove.CompressedImage)", true),
    ] {
        let c = record(&jpegs, pb);
        println!(
            "{:<34} {:>12.3} {:>14.1} {:>14.1} {:>12.2}",
            label,
            c.cpu_per_frame.as_secs_f64() * 1e3,
            c.payload_per_frame / 1024.0,
            c.bytes_per_frame / 1024.0,
            c.bytes_per_frame * 40.0 / 1e6
        );
    }
}
