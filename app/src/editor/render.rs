//! The desktop's paint callback: a thin adapter from egui_glow's callback on eframe's glow
//! context to the shared renderer (`screwsplit_render`). The viewport owns the renderer of
//! that context (made on the first frame drawn); nothing here is global.

use std::sync::{Arc, Mutex, PoisonError};

use three_d::{RenderTarget, ScissorBox, Viewport};

use screwsplit_render::{FrameSetup, Renderer, Scene, View};

/// The renderer of eframe's GL context, shared with the paint callbacks that run on that
/// context's thread.
#[derive(Clone, Default)]
pub struct ContextRenderer {
    slot: Arc<Mutex<Option<Renderer>>>,
}

impl ContextRenderer {
    /// GPU meshes uploaded so far (0 before the first frame drawn).
    pub fn uploads(&self) -> u64 {
        self.slot
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .as_ref()
            .map_or(0, Renderer::uploads)
    }

    /// The paint callback drawing `scene` seen by `view` into `rect` of the window.
    pub fn paint_callback(
        &self,
        rect: egui::Rect,
        scene: Arc<Scene>,
        view: View,
    ) -> egui::PaintCallback {
        let slot = self.slot.clone();
        egui::PaintCallback {
            rect,
            callback: Arc::new(egui_glow::CallbackFn::new(move |info, painter| {
                let mut slot = slot.lock().unwrap_or_else(PoisonError::into_inner);
                if slot.is_none() {
                    match Renderer::new(painter.gl().clone()) {
                        Ok(r) => *slot = Some(r),
                        Err(_) => return,
                    }
                }
                if let Some(r) = slot.as_mut() {
                    draw(r, &scene, &view, &info, painter);
                }
            })),
        }
    }
}

fn draw(
    r: &mut Renderer,
    scene: &Scene,
    view: &View,
    info: &egui::PaintCallbackInfo,
    painter: &egui_glow::Painter,
) {
    r.disable_framebuffer_srgb();
    let w = info.viewport.width() as u32;
    let h = info.viewport.height() as u32;
    let ctx = r.context().clone();
    let target = painter.intermediate_fbo().map_or_else(
        || RenderTarget::screen(&ctx, w, h),
        |fbo| RenderTarget::from_framebuffer(&ctx, w, h, fbo),
    );
    let vp = info.viewport_in_pixels();
    let clip = info.clip_rect_in_pixels();
    let setup = FrameSetup {
        viewport: Viewport {
            x: vp.left_px,
            y: vp.from_bottom_px,
            width: vp.width_px.max(1) as u32,
            height: vp.height_px.max(1) as u32,
        },
        scissor: ScissorBox {
            x: clip.left_px,
            y: clip.from_bottom_px,
            width: clip.width_px.max(0) as u32,
            height: clip.height_px.max(0) as u32,
        },
        clear_color: None,
        encode_srgb: true,
    };
    r.render(scene, view, &target, &setup);
    // Hand the framebuffer back to egui_glow, which keeps drawing into it.
    let _ = target.into_framebuffer();
}
