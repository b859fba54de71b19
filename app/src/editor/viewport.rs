//! The 3D viewport: camera input, clicks (sent to the preview worker), the section's
//! handles, the scene handed to the shared renderer, and the few overlays that are desktop
//! UI rather than scene (the handles, the section's label, the hint).

use std::sync::Arc;

use egui::{Color32, Pos2, Sense, Stroke};
use glam::{DVec2, DVec3};

use screwsplit_core::contour::Section;
use screwsplit_core::geom::{rotation_between, PlaneFrame};
use screwsplit_core::preview::PickIntent;

use super::camera::{OrbitCamera, UpAxis};
use super::edit::EditTarget;
use super::render::ContextRenderer;
use super::state::Editor;

pub use super::scene::PALETTE;

/// Background colour of the viewport.
pub const BACKGROUND: Color32 = Color32::from_rgb(38, 40, 46);

/// The section's handles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handle {
    /// Moves the section along its normal.
    Move,
    /// Resizes the brush.
    Resize,
    /// Tilts the normal.
    Tilt,
}

#[derive(Clone, Copy, Debug)]
struct HandleDrag {
    handle: Handle,
    start: Section,
    grab_world: DVec3,
    handle_world: DVec3,
}

/// The viewport's own state (camera, an active handle drag, the renderer of its GL
/// context).
pub struct Viewport {
    /// The camera.
    pub camera: OrbitCamera,
    framed: Option<(u64, String)>,
    drag: Option<HandleDrag>,
    /// Size of the last drawn viewport, px.
    pub size_px: DVec2,
    /// Where the viewport was drawn last, in egui points.
    pub rect: egui::Rect,
    /// The renderer of eframe's GL context.
    pub renderer: ContextRenderer,
}

impl Default for Viewport {
    fn default() -> Self {
        Viewport {
            camera: OrbitCamera::framing(DVec3::splat(-1.0), DVec3::splat(1.0), UpAxis::Y),
            framed: None,
            drag: None,
            size_px: DVec2::new(800.0, 600.0),
            rect: egui::Rect::NOTHING,
            renderer: ContextRenderer::default(),
        }
    }
}

fn pos(rect: egui::Rect, p: DVec2) -> Pos2 {
    Pos2::new(rect.min.x + p.x as f32, rect.min.y + p.y as f32)
}

fn handle_points(cam: &OrbitCamera, s: &Section, height_px: f64) -> [(Handle, DVec3); 3] {
    let f = PlaneFrame::new(s.center_mm, s.normal);
    let r = s.radius_mm.max(cam.mm_per_px(height_px) * 20.0);
    let len = r.max(cam.mm_per_px(height_px) * 60.0) * 0.8;
    [
        (Handle::Move, s.center_mm + s.normal * len),
        (Handle::Resize, s.center_mm + f.u * r),
        (Handle::Tilt, s.center_mm + f.v * r),
    ]
}

/// The section as handle `h` dragged from `start` to the model point `target` makes it.
fn dragged(h: Handle, start: Section, from: DVec3, target: DVec3) -> Section {
    let f = PlaneFrame::new(start.center_mm, start.normal);
    let mut s = start;
    match h {
        Handle::Move => {
            let dl = (target - from).dot(start.normal);
            s.center_mm = start.center_mm + start.normal * dl;
        }
        Handle::Resize => {
            let q = target - start.center_mm;
            let q = q - start.normal * q.dot(start.normal);
            s.radius_mm = q.length().max(1.0);
        }
        Handle::Tilt => {
            let q = (target - start.center_mm).normalize_or_zero();
            if q != DVec3::ZERO {
                s.normal = (rotation_between(f.v, q) * start.normal).normalize();
            }
        }
    }
    s
}

impl Viewport {
    /// Frames the whole model (and, in VR, the headset and the hands too).
    pub fn frame_all(&mut self, ed: &Editor) {
        if ed.snap().tree.root().is_none() {
            return;
        }
        let mut b = ed.snap().model_box;
        if let Some(st) = ed.vr.status.as_ref().filter(|_| ed.vr.active()) {
            for p in st
                .head_mm
                .iter()
                .map(|h| h.0)
                .chain(st.rays_mm.iter().map(|r| r.0))
            {
                b.grow(p);
            }
        }
        self.camera.frame(b.min, b.max);
    }

    /// Where handle `h` of the edited section is on screen (egui points), if shown.
    pub fn handle_pos(&self, ed: &Editor, h: Handle) -> Option<Pos2> {
        let e = ed.edit.as_ref()?;
        let m = ed.edit_motion();
        let (_, p) = handle_points(&self.camera, &e.params.section, self.size_px.y)
            .into_iter()
            .find(|(k, _)| *k == h)?;
        self.camera
            .project(m.apply(p), self.size_px)
            .map(|q| pos(self.rect, q))
    }

    /// Frames a newly opened model, with Y up for OBJ files and the demo, Z otherwise.
    fn frame_new_document(&mut self, ed: &Editor) {
        let snap = ed.snap();
        let key = (snap.document, snap.project.source.sha256.clone());
        if self.framed.as_ref() == Some(&key) {
            return;
        }
        self.camera.up = if screwsplit_core::picture::model_up(ed.model()) == DVec3::Y {
            UpAxis::Y
        } else {
            UpAxis::Z
        };
        self.frame_all(ed);
        self.framed = Some(key);
    }

    /// Draws the viewport into the rest of `ui` and handles its input. `gpu` is false where
    /// there is no GL context (tests): the overlays and input still work.
    pub fn show(&mut self, ui: &mut egui::Ui, ed: &mut Editor, gpu: bool) {
        let (rect, resp) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        self.size_px = DVec2::new(rect.width().max(1.0) as f64, rect.height().max(1.0) as f64);
        self.rect = rect;
        self.frame_new_document(ed);
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, BACKGROUND);
        self.input(ui, &resp, ed);
        ed.update_preview();
        if gpu {
            let scene = super::scene::build(ed, self.camera.up);
            let view = self.camera.render_view(self.size_px);
            painter.add(self.renderer.paint_callback(rect, Arc::new(scene), view));
        }
        self.overlays(&painter, ed);
    }

    /// Pointer input: handle drags, orbit/pan/zoom, clicks.
    fn input(&mut self, ui: &egui::Ui, resp: &egui::Response, ed: &mut Editor) {
        let rect = self.rect;
        let size = self.size_px;
        let local = resp
            .interact_pointer_pos()
            .or(resp.hover_pos())
            .map(|p| DVec2::new((p.x - rect.min.x) as f64, (p.y - rect.min.y) as f64));
        let m = ed.edit_motion();
        if resp.drag_started_by(egui::PointerButton::Primary) {
            if let (Some(e), Some(px)) = (&ed.edit, local) {
                let hs = handle_points(&self.camera, &e.params.section, size.y);
                let hit = hs.iter().find(|(_, p)| {
                    self.camera
                        .project(m.apply(*p), size)
                        .is_some_and(|q| (q - px).length() < 12.0)
                });
                if let Some((h, p)) = hit {
                    let (o, d) = self.camera.ray(px, size);
                    let w = m.apply(*p);
                    let view_n = self.camera.back();
                    let t = (w - o).dot(view_n) / d.dot(view_n);
                    self.drag = Some(HandleDrag {
                        handle: *h,
                        start: e.params.section,
                        grab_world: o + d * t,
                        handle_world: w,
                    });
                }
            }
        }
        if let Some(hd) = self.drag {
            if resp.dragged_by(egui::PointerButton::Primary) {
                if let (Some(px), Some(e)) = (local, &mut ed.edit) {
                    let (o, d) = self.camera.ray(px, size);
                    let view_n = self.camera.back();
                    let t = (hd.handle_world - o).dot(view_n) / d.dot(view_n);
                    let disp = (o + d * t) - hd.grab_world;
                    let target = m.invert(hd.handle_world + disp);
                    let from = m.invert(hd.handle_world);
                    e.params.section = dragged(hd.handle, hd.start, from, target);
                }
            } else {
                self.drag = None;
            }
        } else if resp.dragged_by(egui::PointerButton::Middle)
            || (resp.dragged_by(egui::PointerButton::Primary) && ui.input(|i| i.modifiers.shift))
        {
            let d = resp.drag_delta();
            self.camera.pan(DVec2::new(d.x as f64, d.y as f64), size.y);
        } else if resp.dragged_by(egui::PointerButton::Primary) {
            let d = resp.drag_delta();
            self.camera.orbit(DVec2::new(d.x as f64, d.y as f64));
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom(scroll as f64 / 50.0);
            }
        }
        if resp.clicked() {
            if let Some(px) = local {
                let (o, d) = self.camera.ray(px, size);
                let intent = if ui.input(|i| i.modifiers.command) {
                    PickIntent::Select
                } else {
                    PickIntent::Place
                };
                ed.click(o, d, intent);
            }
        }
    }

    /// The handles, the section's label and the hint, over the 3D picture.
    fn overlays(&self, painter: &egui::Painter, ed: &Editor) {
        let (rect, size, cam) = (self.rect, self.size_px, self.camera);
        let proj = |p: DVec3| cam.project(p, size).map(|q| pos(rect, q));
        if let Some(e) = &ed.edit {
            let m = ed.edit_motion();
            let s = e.params.section;
            for (h, p) in handle_points(&cam, &s, size.y) {
                let col = match h {
                    Handle::Move => Color32::from_rgb(90, 220, 120),
                    Handle::Resize => Color32::from_rgb(90, 200, 255),
                    Handle::Tilt => Color32::from_rgb(230, 120, 255),
                };
                if let (Handle::Move, Some(a), Some(b)) =
                    (h, proj(m.apply(s.center_mm)), proj(m.apply(p)))
                {
                    painter.line_segment([a, b], Stroke::new(2.0, col));
                }
                if let Some(q) = proj(m.apply(p)) {
                    painter.circle(q, 6.0, col, Stroke::new(1.0, Color32::BLACK));
                }
            }
            if let Some(c) = proj(m.apply(s.center_mm)) {
                let (label, col) = match &e.preview {
                    Ok(pv) => (pv.connector.to_string(), Color32::WHITE),
                    Err(why) => (why.clone(), Color32::from_rgb(255, 120, 120)),
                };
                let what = match e.target {
                    EditTarget::New => "new section",
                    EditTarget::Cut(_) => "cut",
                };
                painter.text(
                    c + egui::vec2(14.0, -14.0),
                    egui::Align2::LEFT_BOTTOM,
                    format!("{what}: {label}"),
                    egui::FontId::proportional(14.0),
                    col,
                );
            }
        }
        if ed.snap().tree.parts.len() == 1 && ed.edit.is_none() {
            painter.text(
                rect.left_top() + egui::vec2(10.0, 10.0),
                egui::Align2::LEFT_TOP,
                "Click on the model to place a section · drag: orbit · shift/middle drag: pan · wheel: zoom · F: frame all",
                egui::FontId::proportional(13.0),
                Color32::from_gray(200),
            );
        }
    }
}
