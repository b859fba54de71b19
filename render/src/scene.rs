//! What one frame shows, as plain data (`Send + Sync`): meshes, polylines, markers and
//! discs in world coordinates (mm), and the view that looks at them. Front ends build a
//! [`Scene`]; the [`crate::Renderer`] of whatever GL context they draw into draws it.

use std::sync::Arc;

use glam::{DMat4, DVec3, DVec4};

use screwsplit_core::mesh::MeshKey;

use crate::mesh::RenderMesh;

/// A colour, sRGB with straight (not premultiplied) alpha.
pub type Rgba = [u8; 4];

/// A mesh to draw, lit.
#[derive(Clone)]
pub struct MeshItem {
    /// Content key of the mesh (the GPU cache's key).
    pub key: MeshKey,
    /// The mesh data.
    pub mesh: Arc<RenderMesh>,
    /// Model matrix (model mm → world mm).
    pub model: DMat4,
    /// Base colour; alpha below 255 draws it blended after the opaque items, without
    /// writing depth (the swept volume S).
    pub color: Rgba,
    /// Drawn brighter (selected, or the collision region I).
    pub highlight: bool,
}

/// A polyline drawn on top of the meshes (no depth test), `width_px` wide on screen.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    /// Its points, world mm.
    pub points: Vec<DVec3>,
    /// Whether the last point joins the first.
    pub closed: bool,
    /// Its colour.
    pub color: Rgba,
    /// Width on screen, pixels.
    pub width_px: f64,
}

/// A round dot drawn on top of the meshes, `radius_px` on screen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Marker {
    /// Its centre, world mm.
    pub center: DVec3,
    /// Radius on screen, pixels.
    pub radius_px: f64,
    /// Its colour.
    pub color: Rgba,
}

/// A flat disc (the section), translucent, drawn on top of the meshes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disc {
    /// Centre, world mm.
    pub center: DVec3,
    /// Unit normal.
    pub normal: DVec3,
    /// Radius, world mm.
    pub radius_mm: f64,
    /// Fill colour (alpha for translucency).
    pub color: Rgba,
}

/// A picture on a flat quad (the VR panel), drawn over the meshes and discs.
#[derive(Clone, Debug)]
pub struct Image {
    /// Identifies the pixels: equal keys, equal pixels (the GPU texture is kept by key).
    pub key: u64,
    /// Width and height, pixels.
    pub size: [u32; 2],
    /// RGBA, sRGB-encoded, rows top first (`size[0] * size[1]` of them).
    pub pixels: Arc<Vec<[u8; 4]>>,
    /// The quad's corners in world units: top left, top right, bottom right, bottom left.
    pub corners: [DVec3; 4],
}

/// Everything one frame draws. World units are whatever the view's are: millimetres on
/// the desktop, metres in the headset (the `_mm` names of the overlay fields follow the
/// desktop).
#[derive(Clone, Default)]
pub struct Scene {
    /// Lit meshes (parts, S, I).
    pub meshes: Vec<MeshItem>,
    /// Discs, drawn over the meshes.
    pub discs: Vec<Disc>,
    /// Pictures, drawn over the discs.
    pub images: Vec<Image>,
    /// Lines, drawn over the discs.
    pub lines: Vec<Polyline>,
    /// Dots, drawn last.
    pub markers: Vec<Marker>,
}

/// How a frame looks at the scene: world → eye and eye → clip, both right-handed
/// OpenGL conventions (clip z in −1…1). Any projection works, an off-centre (asymmetric)
/// one included, as OpenXR gives per eye.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// World → eye (the inverse of the eye's pose).
    pub view: DMat4,
    /// Eye → clip.
    pub projection: DMat4,
    /// Near and far plane distances, mm.
    pub near_far_mm: (f64, f64),
}

impl View {
    /// A view from `eye` toward `target` with `up`, and a symmetric perspective of
    /// vertical field of view `fov_y_rad` at aspect `aspect` (width / height).
    pub fn look_at(
        eye: DVec3,
        target: DVec3,
        up: DVec3,
        fov_y_rad: f64,
        aspect: f64,
        near_far_mm: (f64, f64),
    ) -> View {
        View {
            view: glam::dcamera::rh::view::look_at_mat4(eye, target, up),
            projection: glam::dcamera::rh::proj::opengl::perspective(
                fov_y_rad,
                aspect.max(1e-6),
                near_far_mm.0,
                near_far_mm.1,
            ),
            near_far_mm,
        }
    }

    /// The off-centre perspective of a frustum whose sides make angles `left_rad`,
    /// `right_rad`, `down_rad`, `up_rad` with the view direction (left and down negative,
    /// as OpenXR's `XrFovf`), for the view `view`.
    pub fn frustum(
        view: DMat4,
        left_rad: f64,
        right_rad: f64,
        down_rad: f64,
        up_rad: f64,
        near_far_mm: (f64, f64),
    ) -> View {
        let (n, f) = near_far_mm;
        let (l, r) = (left_rad.tan() * n, right_rad.tan() * n);
        let (b, t) = (down_rad.tan() * n, up_rad.tan() * n);
        // glFrustum.
        let projection = DMat4::from_cols(
            DVec4::new(2.0 * n / (r - l), 0.0, 0.0, 0.0),
            DVec4::new(0.0, 2.0 * n / (t - b), 0.0, 0.0),
            DVec4::new(
                (r + l) / (r - l),
                (t + b) / (t - b),
                -(f + n) / (f - n),
                -1.0,
            ),
            DVec4::new(0.0, 0.0, -2.0 * f * n / (f - n), 0.0),
        );
        View {
            view,
            projection,
            near_far_mm,
        }
    }

    /// The eye's position, world mm.
    pub fn eye(&self) -> DVec3 {
        self.view.inverse().w_axis.truncate()
    }

    /// World mm per pixel at `p`, for a target `height_px` tall: how wide a line of one
    /// pixel is there.
    pub fn mm_per_px(&self, p: DVec3, height_px: f64) -> f64 {
        let depth = -(self.view * p.extend(1.0)).z;
        let sy = self.projection.y_axis.y.abs().max(1e-9);
        (2.0 * depth.max(self.near_far_mm.0) / (sy * height_px.max(1.0))).abs()
    }

    /// Where `p` lands on a target of `size_px` (x right, y down, pixels), or `None`
    /// behind the eye.
    pub fn project(&self, p: DVec3, size_px: (f64, f64)) -> Option<(f64, f64)> {
        let c = self.projection * self.view * p.extend(1.0);
        if c.w <= 1e-9 {
            return None;
        }
        let ndc = c.truncate() / c.w;
        Some((
            (ndc.x + 1.0) * 0.5 * size_px.0,
            (1.0 - ndc.y) * 0.5 * size_px.1,
        ))
    }
}
