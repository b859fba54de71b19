//! What the tests read: `frames.jsonl` (one line per `xrEndFrame`), `events.jsonl` (one
//! line per session-state change) and the eye images as PNG, all under `out_dir`.
//!
//! A PNG shows what the headset would show: an sRGB-format image's bytes as stored (they
//! are already sRGB-encoded), a linear-format image encoded with the sRGB transfer
//! function (a compositor does the same when it scans a linear image out). Rows are
//! flipped from GL's bottom-up order to the PNG's top-down one.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use openxr_sys as xr;
use serde_json::{json, Value};

use crate::config::Settings;
use crate::gl::Pixels;

/// An eye image ready to encode: RGBA8, sRGB-encoded, rows top-down.
pub(crate) struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

/// Linear [0, 1] → sRGB-encoded byte.
pub(crate) fn linear_to_srgb8(v: f32) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    let s = if v <= 0.003_130_8 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round().clamp(0.0, 255.0) as u8
}

impl Image {
    /// From a read-back texture region: `(x, y, w, h)` of a `tex_w`-wide texture.
    pub fn from_pixels(p: &Pixels, tex_w: u32, rect: (u32, u32, u32, u32)) -> Image {
        let (x0, y0, w, h) = rect;
        let mut rgba = Vec::with_capacity(w as usize * h as usize * 4);
        for row in (0..h).rev() {
            let y = (y0 + row) as usize;
            for col in 0..w {
                let i = (y * tex_w as usize + (x0 + col) as usize) * 4;
                match p {
                    Pixels::Srgb8(b) => rgba.extend_from_slice(&b[i..i + 4]),
                    Pixels::Linear(f) => {
                        rgba.push(linear_to_srgb8(f[i]));
                        rgba.push(linear_to_srgb8(f[i + 1]));
                        rgba.push(linear_to_srgb8(f[i + 2]));
                        let a = if f[i + 3].is_nan() { 0.0 } else { f[i + 3] };
                        rgba.push((a.clamp(0.0, 1.0) * 255.0).round() as u8);
                    }
                }
            }
        }
        Image {
            width: w,
            height: h,
            rgba,
        }
    }

    pub fn write_png(&self, path: &Path) -> Result<(), String> {
        let file = File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut w = enc
            .write_header()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        w.write_image_data(&self.rgba)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        w.finish().map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// A PNG to write once the runtime's lock is released.
pub(crate) struct PendingPng {
    pub path: PathBuf,
    pub image: Image,
}

impl PendingPng {
    pub fn write(self) {
        if let Err(e) = self.image.write_png(&self.path) {
            eprintln!("screwsplit test runtime: cannot write an eye image: {e}");
        }
    }
}

/// One session's output files.
#[derive(Default)]
pub(crate) struct SessionCapture {
    pub out_dir: Option<PathBuf>,
    frames: Option<File>,
    events: Option<File>,
    /// The last frame's eye images (for `write_last`).
    pub last: Vec<Image>,
}

fn open_append(path: &Path) -> Option<File> {
    match OpenOptions::new().create(true).append(true).open(path) {
        Ok(f) => Some(f),
        Err(e) => {
            eprintln!(
                "screwsplit test runtime: cannot open {}: {e}",
                path.display()
            );
            None
        }
    }
}

fn state_name(s: xr::SessionState) -> String {
    format!("{s:?}")
}

impl SessionCapture {
    pub fn new(settings: &Settings) -> SessionCapture {
        let Some(dir) = settings.out_dir.clone() else {
            return SessionCapture::default();
        };
        if let Err(e) = std::fs::create_dir_all(&dir) {
            eprintln!(
                "screwsplit test runtime: cannot create {}: {e}",
                dir.display()
            );
            return SessionCapture::default();
        }
        SessionCapture {
            frames: open_append(&dir.join("frames.jsonl")),
            events: open_append(&dir.join("events.jsonl")),
            out_dir: Some(dir),
            last: Vec::new(),
        }
    }

    fn line(file: &mut Option<File>, v: &Value) {
        if let Some(f) = file {
            // One write per line, so a reader never sees half of one.
            if let Err(e) = f.write_all(format!("{v}\n").as_bytes()) {
                eprintln!("screwsplit test runtime: cannot write a log line: {e}");
            }
        }
    }

    pub fn log_state(&mut self, session: u64, state: xr::SessionState, time: i64) {
        let v = json!({
            "session": session,
            "state": state_name(state),
            "time_ns": time,
            "unix_ns": crate::state::unix_ns(),
        });
        Self::line(&mut self.events, &v);
    }

    pub fn log_frame(&mut self, v: &Value) {
        Self::line(&mut self.frames, v);
    }

    /// The path of frame `index`'s image of view `view`.
    pub fn frame_path(&self, index: u64, view: usize) -> Option<PathBuf> {
        self.out_dir
            .as_ref()
            .map(|d| d.join(format!("frame-{index:05}-view{view}.png")))
    }

    /// The last frame's images, to write when the session ends.
    pub fn take_last(&mut self) -> Vec<PendingPng> {
        let Some(dir) = &self.out_dir else {
            return Vec::new();
        };
        std::mem::take(&mut self.last)
            .into_iter()
            .enumerate()
            .map(|(i, image)| PendingPng {
                path: dir.join(format!("last-view{i}.png")),
                image,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_encoding() {
        assert_eq!(linear_to_srgb8(0.0), 0);
        assert_eq!(linear_to_srgb8(1.0), 255);
        assert_eq!(linear_to_srgb8(0.5), 188);
        assert_eq!(linear_to_srgb8(f32::NAN), 0);
    }

    #[test]
    fn images_flip_to_top_down_and_crop() {
        // A 2x2 texture, bottom row (0) red, top row (1) green; crop the right column.
        let b = vec![
            255, 0, 0, 255, 255, 0, 0, 255, 0, 255, 0, 255, 0, 255, 0, 255,
        ];
        let img = Image::from_pixels(&Pixels::Srgb8(b), 2, (1, 0, 1, 2));
        assert_eq!(img.rgba, vec![0, 255, 0, 255, 255, 0, 0, 255]);
        let f = vec![0.5f32; 4];
        let img = Image::from_pixels(&Pixels::Linear(f), 1, (0, 0, 1, 1));
        assert_eq!(img.rgba, vec![188, 188, 188, 128]);
    }
}
