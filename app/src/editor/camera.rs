//! The viewport's orbit camera (f64, mm): orbit, pan, zoom, frame-all, standard views, and
//! the projections the overlays and picking need.

use glam::{DMat4, DVec2, DVec3, DVec4};

/// Which world axis points up in the view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpAxis {
    /// +Y up (most OBJ files, the demo bear).
    Y,
    /// +Z up (most STL files, printers).
    Z,
}

/// Standard views.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StdView {
    /// Looking at the front.
    Front,
    /// Looking at the back.
    Back,
    /// From the left.
    Left,
    /// From the right.
    Right,
    /// From above.
    Top,
    /// From below.
    Bottom,
    /// Isometric.
    Iso,
}

/// An orbit camera around `target`.
///
/// Invariant: `distance_mm > 0`, `|pitch_rad| < π/2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// The point orbited, mm.
    pub target: DVec3,
    /// Angle about the up axis, radians.
    pub yaw_rad: f64,
    /// Elevation above the horizontal, radians.
    pub pitch_rad: f64,
    /// Distance from eye to target, mm.
    pub distance_mm: f64,
    /// Vertical field of view, radians.
    pub fov_y_rad: f64,
    /// Up axis.
    pub up: UpAxis,
    /// Radius of the scene, mm (for the clip planes).
    pub scene_radius_mm: f64,
}

impl OrbitCamera {
    /// A camera looking at a box from the front-isometric direction.
    pub fn framing(min: DVec3, max: DVec3, up: UpAxis) -> OrbitCamera {
        let mut c = OrbitCamera {
            target: DVec3::ZERO,
            yaw_rad: 0.6,
            pitch_rad: 0.35,
            distance_mm: 1.0,
            fov_y_rad: 35f64.to_radians(),
            up,
            scene_radius_mm: 1.0,
        };
        c.frame(min, max);
        c
    }

    /// Fits the box in view, keeping the direction.
    pub fn frame(&mut self, min: DVec3, max: DVec3) {
        self.target = (min + max) * 0.5;
        let r = ((max - min).length() * 0.5).max(1.0);
        self.scene_radius_mm = r;
        self.distance_mm = r / (self.fov_y_rad * 0.5).sin() * 1.05;
    }

    /// The up vector.
    pub fn up_vec(&self) -> DVec3 {
        match self.up {
            UpAxis::Y => DVec3::Y,
            UpAxis::Z => DVec3::Z,
        }
    }

    /// Unit vector from target to eye.
    pub fn back(&self) -> DVec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        match self.up {
            UpAxis::Y => DVec3::new(cp * sy, sp, cp * cy),
            UpAxis::Z => DVec3::new(cp * sy, -cp * cy, sp),
        }
    }

    /// The eye position, mm.
    pub fn eye(&self) -> DVec3 {
        self.target + self.back() * self.distance_mm
    }

    /// Near and far clip distances, mm.
    pub fn near_far(&self) -> (f64, f64) {
        let far = self.distance_mm + self.scene_radius_mm * 4.0;
        ((far / 2000.0).max(0.1), far)
    }

    /// View matrix.
    pub fn view(&self) -> DMat4 {
        glam::dcamera::rh::view::look_at_mat4(self.eye(), self.target, self.up_vec())
    }

    /// Projection matrix for a viewport of `aspect` (width / height), OpenGL depth.
    pub fn proj(&self, aspect: f64) -> DMat4 {
        let (n, f) = self.near_far();
        glam::dcamera::rh::proj::opengl::perspective(self.fov_y_rad, aspect.max(1e-3), n, f)
    }

    /// Orbits by a pointer drag of `delta_px`.
    pub fn orbit(&mut self, delta_px: DVec2) {
        self.yaw_rad -= delta_px.x * 0.008;
        self.pitch_rad = (self.pitch_rad + delta_px.y * 0.008).clamp(-1.55, 1.55);
    }

    /// Pans by a pointer drag of `delta_px` in a viewport `height_px` tall.
    pub fn pan(&mut self, delta_px: DVec2, height_px: f64) {
        let per_px = 2.0 * self.distance_mm * (self.fov_y_rad * 0.5).tan() / height_px.max(1.0);
        let back = self.back();
        let right = self.up_vec().cross(back).normalize_or_zero();
        let up = back.cross(right);
        self.target += (-right * delta_px.x + up * delta_px.y) * per_px;
    }

    /// Zooms by wheel `steps` (positive: closer).
    pub fn zoom(&mut self, steps: f64) {
        self.distance_mm = (self.distance_mm * (-steps * 0.1).exp()).clamp(1.0, 1e6);
    }

    /// Looks from a standard direction.
    pub fn set_view(&mut self, v: StdView) {
        let (yaw, pitch) = match v {
            StdView::Front => (0.0, 0.0),
            StdView::Back => (std::f64::consts::PI, 0.0),
            StdView::Left => (-std::f64::consts::FRAC_PI_2, 0.0),
            StdView::Right => (std::f64::consts::FRAC_PI_2, 0.0),
            StdView::Top => (0.0, 1.55),
            StdView::Bottom => (0.0, -1.55),
            StdView::Iso => (0.785, 0.615),
        };
        self.yaw_rad = yaw;
        self.pitch_rad = pitch;
    }

    /// Projects world point `p` into a viewport of `size` pixels (origin top-left); `None`
    /// behind the eye.
    pub fn project(&self, p: DVec3, size: DVec2) -> Option<DVec2> {
        let clip = self.proj(size.x / size.y) * self.view() * DVec4::new(p.x, p.y, p.z, 1.0);
        if clip.w <= 1e-9 {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        Some(DVec2::new(
            (ndc.x + 1.0) * 0.5 * size.x,
            (1.0 - ndc.y) * 0.5 * size.y,
        ))
    }

    /// The ray (origin, unit direction) through pixel `px` of a viewport of `size`.
    pub fn ray(&self, px: DVec2, size: DVec2) -> (DVec3, DVec3) {
        let inv = (self.proj(size.x / size.y) * self.view()).inverse();
        let ndc = DVec2::new(px.x / size.x * 2.0 - 1.0, 1.0 - px.y / size.y * 2.0);
        let a = inv * DVec4::new(ndc.x, ndc.y, -1.0, 1.0);
        let b = inv * DVec4::new(ndc.x, ndc.y, 1.0, 1.0);
        let a = a.truncate() / a.w;
        let b = b.truncate() / b.w;
        (a, (b - a).normalize())
    }

    /// World length of one pixel at the target's depth, mm.
    pub fn mm_per_px(&self, height_px: f64) -> f64 {
        2.0 * self.distance_mm * (self.fov_y_rad * 0.5).tan() / height_px.max(1.0)
    }
}

impl OrbitCamera {
    /// The renderer's view of a viewport of `size` pixels.
    pub fn render_view(&self, size: DVec2) -> screwsplit_render::View {
        screwsplit_render::View {
            view: self.view(),
            projection: self.proj(size.x / size.y.max(1.0)),
            near_far_mm: self.near_far(),
        }
    }
}
