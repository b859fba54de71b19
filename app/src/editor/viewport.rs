//! The 3D viewport: camera input, click-to-place, section handles, the overlays (build
//! volume, section disc, contour C, centre O, circle R, connector label) drawn with egui's
//! painter over the three-d picture, and the [`render::Frame`] the GPU draws.

use std::sync::Arc;

use egui::{Color32, Pos2, Sense, Shape, Stroke};
use glam::{DMat3, DMat4, DVec2, DVec3};

use screwsplit_core::connector::ConnectorKind;
use screwsplit_core::contour::Section;
use screwsplit_core::geom::{rotation_between, PlaneFrame};

use super::camera::{OrbitCamera, UpAxis};
use super::render::{self, Item};
use super::state::{EditTarget, Editor, Selection};

/// Part colours, sRGB, in tree order.
pub const PALETTE: [[u8; 3]; 8] = [
    [86, 156, 214],
    [230, 159, 0],
    [0, 158, 115],
    [204, 121, 167],
    [240, 228, 66],
    [213, 94, 0],
    [120, 190, 240],
    [150, 150, 150],
];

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

/// The viewport's own state (camera, an active handle drag).
pub struct Viewport {
    /// The camera.
    pub camera: OrbitCamera,
    framed: Option<String>,
    drag: Option<HandleDrag>,
    /// Size of the last drawn viewport, px.
    pub size_px: DVec2,
    /// Where the viewport was drawn last, in egui points.
    pub rect: egui::Rect,
}

impl Default for Viewport {
    fn default() -> Self {
        Viewport {
            camera: OrbitCamera::framing(DVec3::splat(-1.0), DVec3::splat(1.0), UpAxis::Y),
            framed: None,
            drag: None,
            size_px: DVec2::new(800.0, 600.0),
            rect: egui::Rect::NOTHING,
        }
    }
}

fn pos(rect: egui::Rect, p: DVec2) -> Pos2 {
    Pos2::new(rect.min.x + p.x as f32, rect.min.y + p.y as f32)
}

/// The model matrix of a part motion (x' = R (x − c) + c + t).
pub fn motion_matrix(rot: DMat3, pivot: DVec3, offset: DVec3) -> DMat4 {
    DMat4::from_translation(pivot + offset)
        * DMat4::from_mat3(rot)
        * DMat4::from_translation(-pivot)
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

impl Viewport {
    /// Frames the whole model.
    pub fn frame_all(&mut self, ed: &Editor) {
        if let Some(root) = ed.tree.parts.get("root") {
            let b = root.mesh.bbox();
            self.camera.frame(b.min, b.max);
        }
    }

    /// Where handle `h` of the edited section is on screen (egui points), if shown.
    pub fn handle_pos(&self, ed: &Editor, h: Handle) -> Option<Pos2> {
        let e = ed.edit.as_ref()?;
        let (r, c, t) = ed.edit_motion();
        let (_, p) = handle_points(&self.camera, &e.params.section, self.size_px.y)
            .into_iter()
            .find(|(k, _)| *k == h)?;
        let w = r * (p - c) + c + t;
        self.camera
            .project(w, self.size_px)
            .map(|q| pos(self.rect, q))
    }

    /// Draws the viewport into the rest of `ui` and handles its input. `gpu` is false where
    /// there is no GL context (tests): the overlays and input still work.
    pub fn show(&mut self, ui: &mut egui::Ui, ed: &mut Editor, gpu: bool) {
        let (rect, resp) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        let size = DVec2::new(rect.width().max(1.0) as f64, rect.height().max(1.0) as f64);
        self.size_px = size;
        self.rect = rect;
        let model_key = format!("{}:{}", ed.model, ed.project.source.sha256);
        if self.framed.as_deref() != Some(model_key.as_str()) {
            self.camera.up = if ed.model.to_ascii_lowercase().ends_with(".obj")
                || ed.model == crate::open::DEMO_ARG
            {
                UpAxis::Y
            } else {
                UpAxis::Z
            };
            self.frame_all(ed);
            self.framed = Some(model_key);
        }
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, BACKGROUND);

        let leaves: Vec<_> = ed.tree.leaves().into_iter().map(|p| p.id.clone()).collect();
        let selected_leaves: Vec<String> = match &ed.selection {
            Selection::Part(id) => leaves
                .iter()
                .filter(|l| is_under(ed, l, id))
                .cloned()
                .collect(),
            _ => Vec::new(),
        };

        // ---- Input ----
        let pointer = resp.interact_pointer_pos().or(resp.hover_pos());
        let local =
            pointer.map(|p| DVec2::new((p.x - rect.min.x) as f64, (p.y - rect.min.y) as f64));
        let edit_motion = ed.edit_motion();
        let to_world =
            |p: DVec3| edit_motion.0 * (p - edit_motion.1) + edit_motion.1 + edit_motion.2;
        let from_world = |p: DVec3| {
            edit_motion.0.transpose() * (p - edit_motion.1 - edit_motion.2) + edit_motion.1
        };

        if resp.drag_started_by(egui::PointerButton::Primary) {
            if let (Some(e), Some(m)) = (&ed.edit, local) {
                let hs = handle_points(&self.camera, &e.params.section, size.y);
                let hit = hs.iter().find(|(_, p)| {
                    self.camera
                        .project(to_world(*p), size)
                        .is_some_and(|q| (q - m).length() < 12.0)
                });
                if let Some((h, p)) = hit {
                    let (o, d) = self.camera.ray(m, size);
                    let w = to_world(*p);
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
                if let (Some(m), Some(e)) = (local, &mut ed.edit) {
                    let (o, d) = self.camera.ray(m, size);
                    let view_n = self.camera.back();
                    let t = (hd.handle_world - o).dot(view_n) / d.dot(view_n);
                    let disp = (o + d * t) - hd.grab_world;
                    let target = from_world(hd.handle_world + disp);
                    let s0 = hd.start;
                    let f = PlaneFrame::new(s0.center_mm, s0.normal);
                    let mut s = s0;
                    match hd.handle {
                        Handle::Move => {
                            let dl = (target - from_world(hd.handle_world)).dot(s0.normal);
                            s.center_mm = s0.center_mm + s0.normal * dl;
                        }
                        Handle::Resize => {
                            let q = target - s0.center_mm;
                            let q = q - s0.normal * q.dot(s0.normal);
                            s.radius_mm = q.length().max(1.0);
                        }
                        Handle::Tilt => {
                            let q = (target - s0.center_mm).normalize_or_zero();
                            if q != DVec3::ZERO {
                                s.normal = (rotation_between(f.v, q) * s0.normal).normalize();
                            }
                        }
                    }
                    e.params.section = s;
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
            if let Some(m) = local {
                let (o, d) = self.camera.ray(m, size);
                let mut best: Option<(f64, String, DVec3, DVec3)> = None;
                for id in &leaves {
                    if !ed.visible(id) {
                        continue;
                    }
                    let Some(p) = ed.tree.parts.get(id) else {
                        continue;
                    };
                    let mesh = p.mesh.clone();
                    let (r, c, t) = ed.part_motion(id);
                    let lo = r.transpose() * (o - c - t) + c;
                    let ld = r.transpose() * d;
                    let bvh = ed.bvh(&mesh);
                    if let Some(h) = bvh.ray_cast(&mesh, lo, ld, 0.0) {
                        if best.as_ref().is_none_or(|b| h.t_mm < b.0) {
                            best = Some((h.t_mm, id.clone(), h.point, ld));
                        }
                    }
                }
                match best {
                    Some((_, id, hit, dir)) => {
                        if ui.input(|i| i.modifiers.command) {
                            ed.select(Selection::Part(id));
                        } else {
                            ed.place_at(&id, hit, dir);
                        }
                    }
                    None => ed.select(Selection::None),
                }
            }
        }
        ed.update_preview();

        let shown = ed.collision_display();

        // ---- 3D ----
        if gpu {
            let mut items = Vec::new();
            for (i, id) in leaves.iter().enumerate() {
                if !ed.visible(id) {
                    continue;
                }
                let Some(p) = ed.tree.parts.get(id) else {
                    continue;
                };
                let key = super::state::mesh_key(&p.mesh);
                let Some(mesh) = ed.meshes.get(&key) else {
                    continue;
                };
                let (r, c, t) = ed.part_motion(id);
                let mut color = PALETTE[i % PALETTE.len()];
                if ed.infos.get(id).is_some_and(|x| !x.fits) {
                    color = [
                        ((color[0] as u16 + 230) / 2) as u8,
                        (color[1] as u16 / 3) as u8,
                        (color[2] as u16 / 3) as u8,
                    ];
                }
                items.push(Item {
                    key,
                    mesh: mesh.clone(),
                    model: motion_matrix(r, c, t),
                    color,
                    highlight: selected_leaves.contains(id),
                    alpha: 255,
                });
            }
            // The collision region I (red), then the swept set S (translucent, last).
            let m = motion_matrix(edit_motion.0, edit_motion.1, edit_motion.2);
            if let Some((key, mesh)) = shown.region {
                items.push(Item {
                    key,
                    mesh,
                    model: m,
                    color: [240, 40, 40],
                    highlight: true,
                    alpha: 255,
                });
            }
            if let Some((key, mesh)) = shown.swept {
                items.push(Item {
                    key,
                    mesh,
                    model: m,
                    color: if shown.collides {
                        [255, 150, 120]
                    } else {
                        [150, 200, 255]
                    },
                    highlight: false,
                    alpha: 70,
                });
            }
            let frame = render::Frame {
                eye: self.camera.eye(),
                target: self.camera.target,
                up: self.camera.up_vec(),
                fov_y_rad: self.camera.fov_y_rad,
                near_far: self.camera.near_far(),
                items,
            };
            painter.add(render::paint_callback(rect, Arc::new(frame)));
        }

        // ---- Overlays ----
        let cam = self.camera;
        let proj = |p: DVec3| cam.project(p, size).map(|q| pos(rect, q));
        let line = |a: DVec3, b: DVec3, stroke: Stroke| {
            if let (Some(a), Some(b)) = (proj(a), proj(b)) {
                painter.line_segment([a, b], stroke);
            }
        };
        // Build volume as a wire box standing under the model's centre.
        if let Some(root) = ed.tree.parts.get("root") {
            let b = root.mesh.bbox();
            let [w, d, h] = ed.project.printer.build_volume_mm;
            let c = b.center();
            let (lo, hi) = match cam.up {
                UpAxis::Y => (
                    DVec3::new(c.x - w / 2.0, b.min.y, c.z - d / 2.0),
                    DVec3::new(c.x + w / 2.0, b.min.y + h, c.z + d / 2.0),
                ),
                UpAxis::Z => (
                    DVec3::new(c.x - w / 2.0, c.y - d / 2.0, b.min.z),
                    DVec3::new(c.x + w / 2.0, c.y + d / 2.0, b.min.z + h),
                ),
            };
            let st = Stroke::new(1.0, Color32::from_rgb(110, 120, 135));
            let corner = |i: u8| {
                DVec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                )
            };
            for i in 0u8..8 {
                for bit in [1u8, 2, 4] {
                    if i & bit == 0 {
                        line(corner(i), corner(i | bit), st);
                    }
                }
            }
        }
        // Points of the collision region I.
        for p in &shown.points {
            if let Some(q) = proj(to_world(*p)) {
                painter.circle_filled(q, 2.5, Color32::from_rgb(255, 40, 40));
            }
        }
        if let Some(e) = &ed.edit {
            let s = e.params.section;
            let f = PlaneFrame::new(s.center_mm, s.normal);
            // A circle in the section plane on screen; empty if any point is behind the eye.
            let circle = |c: DVec3, r: f64, n: usize| -> Vec<Pos2> {
                let pts: Vec<Pos2> = (0..n)
                    .filter_map(|k| {
                        let a = k as f64 / n as f64 * std::f64::consts::TAU;
                        proj(to_world(c + (f.u * a.cos() + f.v * a.sin()) * r))
                    })
                    .collect();
                if pts.len() == n {
                    pts
                } else {
                    Vec::new()
                }
            };
            let ring = circle(s.center_mm, s.radius_mm, 64);
            let disc_col = if e.preview.is_ok() {
                Color32::from_rgba_unmultiplied(90, 200, 255, 40)
            } else {
                Color32::from_rgba_unmultiplied(255, 90, 90, 40)
            };
            if !ring.is_empty() {
                painter.add(Shape::convex_polygon(
                    ring,
                    disc_col,
                    Stroke::new(1.5, disc_col.to_opaque()),
                ));
            }
            let label = match &e.preview {
                Ok(pv) => {
                    for (li, l) in pv.loops.iter().enumerate() {
                        let chosen = pv.region_loops.contains(&li);
                        let st = if chosen {
                            Stroke::new(2.5, Color32::from_rgb(255, 230, 60))
                        } else {
                            Stroke::new(1.0, Color32::from_gray(160))
                        };
                        let pts: Vec<Pos2> = l.iter().filter_map(|p| proj(to_world(*p))).collect();
                        if pts.len() == l.len() && pts.len() > 1 {
                            painter.add(Shape::closed_line(pts, st));
                        }
                    }
                    let r_circle = circle(pv.center_mm, pv.radius_mm, 48);
                    if !r_circle.is_empty() {
                        painter.add(Shape::closed_line(
                            r_circle,
                            Stroke::new(1.5, Color32::from_rgb(255, 140, 40)),
                        ));
                    }
                    if let Some(o) = proj(to_world(pv.center_mm)) {
                        painter.circle_filled(o, 4.0, Color32::from_rgb(255, 140, 40));
                    }
                    let c = &pv.connector;
                    match c.kind {
                        ConnectorKind::Dowel => {
                            format!("dowel Ø{:.1} × {:.0} mm", c.diameter_mm, c.length_mm)
                        }
                        k => format!(
                            "{} M{:.0}×{} × {:.0} mm",
                            if k == ConnectorKind::Stud {
                                "stud"
                            } else {
                                "bolt"
                            },
                            c.diameter_mm,
                            trim(c.pitch_mm),
                            c.length_mm
                        ),
                    }
                }
                Err(why) => why.clone(),
            };
            // Handles.
            for (h, p) in handle_points(&cam, &s, size.y) {
                let col = match h {
                    Handle::Move => Color32::from_rgb(90, 220, 120),
                    Handle::Resize => Color32::from_rgb(90, 200, 255),
                    Handle::Tilt => Color32::from_rgb(230, 120, 255),
                };
                if h == Handle::Move {
                    line(to_world(s.center_mm), to_world(p), Stroke::new(2.0, col));
                }
                if let Some(q) = proj(to_world(p)) {
                    painter.circle(q, 6.0, col, Stroke::new(1.0, Color32::BLACK));
                }
            }
            if let Some(c) = proj(to_world(s.center_mm)) {
                let col = if e.preview.is_ok() {
                    Color32::WHITE
                } else {
                    Color32::from_rgb(255, 120, 120)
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
        if ed.tree.parts.len() == 1 && ed.edit.is_none() {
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

fn trim(x: f64) -> String {
    let s = format!("{x:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// True when part `leaf` is `id` or lies under it in the tree.
pub fn is_under(ed: &Editor, leaf: &str, id: &str) -> bool {
    let mut cur = Some(leaf.to_string());
    while let Some(c) = cur {
        if c == id {
            return true;
        }
        cur = ed.tree.parts.get(&c).and_then(|p| p.parent.clone());
    }
    false
}
