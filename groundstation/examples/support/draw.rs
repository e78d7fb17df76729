//! Tiny RGB8 drawing helpers for overlay images (included with `#[path]`).

#![allow(dead_code)]

use aircap_protocol::PixelRect;

pub struct Canvas {
    pub width_px: u32,
    pub height_px: u32,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(width_px: u32, height_px: u32, rgb: Vec<u8>) -> Self {
        Canvas {
            width_px,
            height_px,
            rgb,
        }
    }

    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && x < self.width_px as i64 && y < self.height_px as i64 {
            let i = ((y as usize) * self.width_px as usize + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    pub fn dot(&mut self, x: f64, y: f64, r: i64, c: [u8; 3]) {
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.put(cx + dx, cy + dy, c);
                }
            }
        }
    }

    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], c: [u8; 3]) {
        let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).clamp(1, 10_000);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
            self.put(x.round() as i64, y.round() as i64, c);
            self.put(x.round() as i64 + 1, y.round() as i64, c);
        }
    }

    pub fn rect(&mut self, r: &PixelRect, c: [u8; 3]) {
        let (x0, y0, x1, y1) = (r.x_min_px, r.y_min_px, r.x_max_px, r.y_max_px);
        self.line([x0, y0], [x1, y0], c);
        self.line([x1, y0], [x1, y1], c);
        self.line([x1, y1], [x0, y1], c);
        self.line([x0, y1], [x0, y0], c);
    }

    /// Paste `other` at (x0, y0).
    pub fn paste(&mut self, other: &Canvas, x0: u32, y0: u32) {
        for y in 0..other.height_px {
            for x in 0..other.width_px {
                let i = ((y * other.width_px + x) * 3) as usize;
                self.put(
                    (x0 + x) as i64,
                    (y0 + y) as i64,
                    [other.rgb[i], other.rgb[i + 1], other.rgb[i + 2]],
                );
            }
        }
    }

    pub fn save_png(&self, path: &std::path::Path) -> Result<(), String> {
        image::save_buffer(
            path,
            &self.rgb,
            self.width_px,
            self.height_px,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// MediaPipe-33 limb segments for drawing.
pub const MEDIAPIPE_BONES: [(usize, usize); 16] = [
    (11, 12),
    (11, 13),
    (13, 15),
    (12, 14),
    (14, 16),
    (11, 23),
    (12, 24),
    (23, 24),
    (23, 25),
    (25, 27),
    (24, 26),
    (26, 28),
    (27, 31),
    (28, 32),
    (0, 11),
    (0, 12),
];
