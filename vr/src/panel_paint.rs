//! The panel's picture: egui draws the section's facts and the buttons (at the rectangles
//! of [`crate::panel::BUTTONS`], so a click hits what is drawn) into a texture on the VR
//! thread's GL context with `egui_glow`'s painter; the pixels become a scene
//! [`Image`] on the panel's quad. Drawn again only when its text or the button under the
//! ray changes.

use std::sync::Arc;

use three_d::{ClearState, Interpolation, Texture2D, Wrapping};

use screwsplit_render::{Image, Renderer};

use crate::panel::{Button, Placement, BUTTONS};

/// Panel picture size, pixels.
pub const PANEL_PX: [u32; 2] = [720, 480];
const POINTS_PER_PX: f32 = 0.5;

/// What the panel says.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PanelText {
    /// The title line.
    pub title: String,
    /// The facts, one per line.
    pub lines: Vec<String>,
    /// A line shown in red (why a section is invalid, a failed request).
    pub warning: Option<String>,
}

/// Draws the panel.
pub struct PanelPainter {
    ctx: egui::Context,
    painter: egui_glow::Painter,
    texture: Texture2D,
    drawn: Option<(PanelText, Option<Button>)>,
    image: Option<Image>,
    version: u64,
}

impl PanelPainter {
    /// A painter on `renderer`'s GL context (`gl` is the same context).
    pub fn new(renderer: &Renderer, gl: Arc<glow::Context>) -> Result<PanelPainter, String> {
        let painter = egui_glow::Painter::new(gl, "", None, false)
            .map_err(|e| format!("the panel cannot be drawn ({e})"))?;
        let texture = Texture2D::new_empty::<[u8; 4]>(
            renderer.context(),
            PANEL_PX[0],
            PANEL_PX[1],
            Interpolation::Linear,
            Interpolation::Linear,
            None,
            Wrapping::ClampToEdge,
            Wrapping::ClampToEdge,
        );
        Ok(PanelPainter {
            ctx: egui::Context::default(),
            painter,
            texture,
            drawn: None,
            image: None,
            version: 0,
        })
    }

    /// The panel at `at` saying `text`, with the button `hot` under the ray highlighted.
    pub fn image(&mut self, text: &PanelText, hot: Option<Button>, at: &Placement) -> Image {
        if self.drawn.as_ref() != Some(&(text.clone(), hot)) || self.image.is_none() {
            let pixels = self.paint(text, hot);
            self.version += 1;
            self.image = Some(Image {
                key: 0x5053_0000_0000_0000 | self.version,
                size: PANEL_PX,
                pixels: Arc::new(pixels),
                corners: [0.0; 4].map(|_| glam::DVec3::ZERO),
            });
            self.drawn = Some((text.clone(), hot));
        }
        let mut im = self.image.clone().unwrap_or(Image {
            key: 0,
            size: [1, 1],
            pixels: Arc::new(vec![[0, 0, 0, 0]]),
            corners: [glam::DVec3::ZERO; 4],
        });
        im.corners = [
            at.point(glam::DVec2::new(0.0, 0.0)),
            at.point(glam::DVec2::new(1.0, 0.0)),
            at.point(glam::DVec2::new(1.0, 1.0)),
            at.point(glam::DVec2::new(0.0, 1.0)),
        ];
        im
    }

    fn paint(&mut self, text: &PanelText, hot: Option<Button>) -> Vec<[u8; 4]> {
        let size = egui::vec2(
            PANEL_PX[0] as f32 * POINTS_PER_PX,
            PANEL_PX[1] as f32 * POINTS_PER_PX,
        );
        let ppp = 1.0 / POINTS_PER_PX;
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, size)),
            ..Default::default()
        };
        self.ctx.set_pixels_per_point(ppp);
        let text = text.clone();
        let out = self.ctx.run_ui(input, |ui| {
            let bg = egui::Color32::from_rgba_unmultiplied(28, 30, 36, 235);
            ui.painter()
                .rect_filled(egui::Rect::from_min_size(egui::Pos2::ZERO, size), 8.0, bg);
            let mut y = 10.0;
            let mut line = |ui: &egui::Ui, s: &str, px: f32, c: egui::Color32| {
                ui.painter().text(
                    egui::pos2(12.0, y),
                    egui::Align2::LEFT_TOP,
                    s,
                    egui::FontId::proportional(px),
                    c,
                );
                y += px + 6.0;
            };
            line(ui, &text.title, 18.0, egui::Color32::WHITE);
            for l in &text.lines {
                line(ui, l, 13.0, egui::Color32::from_gray(220));
            }
            if let Some(w) = &text.warning {
                line(ui, w, 13.0, egui::Color32::from_rgb(255, 120, 120));
            }
            for (b, label, r) in BUTTONS {
                let rect = egui::Rect::from_min_max(
                    egui::pos2(r[0] as f32 * size.x, r[1] as f32 * size.y),
                    egui::pos2(r[2] as f32 * size.x, r[3] as f32 * size.y),
                );
                let fill = if hot == Some(b) {
                    egui::Color32::from_rgb(90, 140, 220)
                } else {
                    egui::Color32::from_rgb(60, 64, 74)
                };
                ui.painter().rect_filled(rect, 6.0, fill);
                ui.painter().text(
                    rect.center(),
                    egui::Align2::CENTER_CENTER,
                    label,
                    egui::FontId::proportional(14.0),
                    egui::Color32::WHITE,
                );
            }
        });
        let prims = self.ctx.tessellate(out.shapes, ppp);
        let mut delta = out.textures_delta;
        let target = self.texture.as_color_target(None);
        target.clear(ClearState::color(0.0, 0.0, 0.0, 0.0));
        let painter = &mut self.painter;
        let _ = target.write::<std::convert::Infallible>(|| {
            painter.paint_and_update_textures(PANEL_PX, ppp, &prims, &mut delta);
            Ok(())
        });
        // egui_glow draws for a y-down screen: read back, the rows come bottom first.
        let mut px = target.read::<[u8; 4]>();
        let w = PANEL_PX[0] as usize;
        let rows: Vec<&[[u8; 4]]> = px.chunks(w).rev().collect();
        let flipped: Vec<[u8; 4]> = rows.into_iter().flatten().copied().collect();
        px.clear();
        flipped
    }
}

impl Drop for PanelPainter {
    fn drop(&mut self) {
        self.painter.destroy();
    }
}
