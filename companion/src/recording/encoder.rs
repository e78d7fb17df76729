//! The JPEG encoder pool, off the control path.

use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};

use aircap_protocol::ImageEncoding;

use super::writer::WriterMsg;
use super::{RecordMessage, RecorderOptions, RecorderStats, schemas, topics};
use crate::camera::CapturedFrame;

pub struct ImageJob {
    pub frame: CapturedFrame,
    pub frame_id: String,
}

pub fn spawn_pool(
    opts: &RecorderOptions,
    writer: SyncSender<WriterMsg>,
    stats: Arc<RecorderStats>,
) -> (SyncSender<ImageJob>, Vec<std::thread::JoinHandle<()>>) {
    let (tx, rx) = sync_channel::<ImageJob>(opts.image_queue_len.max(1));
    let rx = Arc::new(Mutex::new(rx));
    let quality = opts.jpeg_quality;
    let handles = (0..opts.encoder_threads.max(1))
        .map(|k| {
            let rx = rx.clone();
            let writer = writer.clone();
            let stats = stats.clone();
            std::thread::Builder::new()
                .name(format!("mcap-jpeg-{k}"))
                .spawn(move || encode_loop(&rx, &writer, &stats, quality))
                .expect("spawning a thread only fails when the OS is out of resources")
        })
        .collect();
    (tx, handles)
}

fn encode_loop(rx: &Mutex<Receiver<ImageJob>>, writer: &SyncSender<WriterMsg>, stats: &RecorderStats, quality: u8) {
    loop {
        let job = {
            let Ok(g) = rx.lock() else { return };
            match g.recv() {
                Ok(j) => j,
                Err(_) => return,
            }
        };
        if stats.failed.load(Ordering::Relaxed) {
            continue;
        }
        let f = &job.frame;
        let jpeg = match f.encoding {
            ImageEncoding::Jpeg => Ok(f.data.clone()),
            ImageEncoding::Rgb8 => encode_jpeg(&f.data, f.width_px, f.height_px, quality),
        };
        let jpeg = match jpeg {
            Ok(j) => j,
            Err(e) => {
                tracing::warn!(seq = f.seq, %e, "image not encoded; skipped");
                stats.images_dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
        };
        let img = schemas::compressed_image(f.stamp, &job.frame_id, &jpeg);
        if let Some(m) = RecordMessage::json(topics::IMAGE, schemas::COMPRESSED_IMAGE, f.stamp, &img) {
            // Blocking here only throttles this encoder thread, never the control path.
            if writer.send(WriterMsg::Image(m)).is_err() {
                return;
            }
        }
    }
}

pub fn encode_jpeg(rgb: &[u8], w: u32, h: u32, quality: u8) -> Result<Vec<u8>, String> {
    if rgb.len() != (w as usize) * (h as usize) * 3 {
        return Err(format!("RGB8 buffer is {} bytes, expected {}×{}×3", rgb.len(), w, h));
    }
    let mut out = Vec::with_capacity(rgb.len() / 8);
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode(rgb, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(out)
}
