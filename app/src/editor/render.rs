//! The 3D viewport's GPU side: three-d drawing the parts inside egui's central panel through
//! an `egui_glow` paint callback on eframe's own glow context. Everything it draws arrives
//! as a [`Frame`] of plain data built by the UI; GPU meshes are cached by mesh identity.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Arc;

use glam::{DMat4, DVec3};
use three_d::{
    AmbientLight, Blend, Camera, ClearState, Context, CpuMaterial, CpuMesh, Cull, DirectionalLight,
    Gm, Mat4, Mesh, PhysicalMaterial, Positions, RenderStates, RenderTarget, ScissorBox, Srgba,
    Vec3, Viewport, WriteMask,
};

use super::render_mesh::RenderMesh;

/// One part to draw.
#[derive(Clone)]
pub struct Item {
    /// Cache key of the mesh (see [`super::state::mesh_key`]).
    pub key: usize,
    /// The mesh data.
    pub mesh: Arc<RenderMesh>,
    /// Model matrix (mm → world).
    pub model: DMat4,
    /// Base colour, sRGB.
    pub color: [u8; 3],
    /// Drawn brighter (selected).
    pub highlight: bool,
    /// Opacity: 255 opaque; less is drawn blended, after the opaque items, without
    /// writing depth (the swept volume S).
    pub alpha: u8,
}

/// What one frame draws: plain data, `Send + Sync`, captured by the paint callback.
#[derive(Clone)]
pub struct Frame {
    /// Camera eye, target and up (world, mm).
    pub eye: DVec3,
    /// Camera target.
    pub target: DVec3,
    /// Camera up.
    pub up: DVec3,
    /// Vertical field of view, radians.
    pub fov_y_rad: f64,
    /// Near and far planes, mm.
    pub near_far: (f64, f64),
    /// The parts.
    pub items: Vec<Item>,
}

struct Gpu {
    ctx: Context,
    meshes: HashMap<usize, Gm<Mesh, PhysicalMaterial>>,
}

thread_local! {
    // The GL context lives on the UI thread; the GPU objects stay with it.
    static GPU: RefCell<Option<Gpu>> = const { RefCell::new(None) };
}

fn v3(p: DVec3) -> Vec3 {
    Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

fn mat4(m: DMat4) -> Mat4 {
    let c = m.as_mat4().to_cols_array_2d();
    Mat4::from(c)
}

fn upload(ctx: &Context, m: &RenderMesh) -> Gm<Mesh, PhysicalMaterial> {
    let cpu = CpuMesh {
        positions: Positions::F32(
            m.positions
                .iter()
                .map(|p| Vec3::new(p.x, p.y, p.z))
                .collect(),
        ),
        normals: Some(m.normals.iter().map(|n| Vec3::new(n.x, n.y, n.z)).collect()),
        ..Default::default()
    };
    Gm::new(
        Mesh::new(ctx, &cpu),
        PhysicalMaterial::new_opaque(
            ctx,
            &CpuMaterial {
                albedo: Srgba::new(200, 200, 200, 255),
                roughness: 0.6,
                metallic: 0.0,
                ..Default::default()
            },
        ),
    )
}

/// The paint callback for `frame`, drawing into `rect` of the egui window.
pub fn paint_callback(rect: egui::Rect, frame: Arc<Frame>) -> egui::PaintCallback {
    egui::PaintCallback {
        rect,
        callback: Arc::new(egui_glow::CallbackFn::new(move |info, painter| {
            draw(&frame, &info, painter);
        })),
    }
}

fn draw(frame: &Frame, info: &egui::PaintCallbackInfo, painter: &egui_glow::Painter) {
    GPU.with(|g| {
        let mut g = g.borrow_mut();
        if g.is_none() {
            match Context::from_gl_context(painter.gl().clone()) {
                Ok(ctx) => {
                    *g = Some(Gpu {
                        ctx,
                        meshes: HashMap::new(),
                    })
                }
                Err(_) => return,
            }
        }
        let Some(gpu) = g.as_mut() else { return };
        render(gpu, frame, info, painter);
    });
}

#[allow(unsafe_code)]
fn disable_srgb(ctx: &Context) {
    use three_d::context::HasContext as _;
    // SAFETY: a plain GL state change on the current context, on the thread that owns it,
    // inside egui_glow's paint callback; egui_glow sets its own state again afterwards.
    unsafe { ctx.disable(three_d::context::FRAMEBUFFER_SRGB) };
}

fn render(
    gpu: &mut Gpu,
    frame: &Frame,
    info: &egui::PaintCallbackInfo,
    painter: &egui_glow::Painter,
) {
    let ctx = gpu.ctx.clone();
    disable_srgb(&ctx);
    // Upload new meshes; drop those no longer drawn.
    for it in &frame.items {
        gpu.meshes
            .entry(it.key)
            .or_insert_with(|| upload(&ctx, &it.mesh));
    }
    gpu.meshes
        .retain(|k, _| frame.items.iter().any(|i| i.key == *k));

    let w = info.viewport.width() as u32;
    let h = info.viewport.height() as u32;
    let screen = painter.intermediate_fbo().map_or_else(
        || RenderTarget::screen(&ctx, w, h),
        |fbo| RenderTarget::from_framebuffer(&ctx, w, h, fbo),
    );
    let vp = info.viewport_in_pixels();
    let viewport = Viewport {
        x: vp.left_px,
        y: vp.from_bottom_px,
        width: vp.width_px.max(1) as u32,
        height: vp.height_px.max(1) as u32,
    };
    let clip = info.clip_rect_in_pixels();
    let scissor = ScissorBox {
        x: clip.left_px,
        y: clip.from_bottom_px,
        width: clip.width_px.max(0) as u32,
        height: clip.height_px.max(0) as u32,
    };
    let camera = Camera::new_perspective(
        viewport,
        v3(frame.eye),
        v3(frame.target),
        v3(frame.up),
        three_d::radians(frame.fov_y_rad as f32),
        frame.near_far.0 as f32,
        frame.near_far.1 as f32,
    );
    let view_dir = (frame.target - frame.eye).normalize_or_zero();
    let ambient = AmbientLight::new(&ctx, 0.35, Srgba::WHITE);
    let key = DirectionalLight::new(&ctx, 1.6, Srgba::WHITE, v3(view_dir + frame.up * -0.3));
    let fill = DirectionalLight::new(&ctx, 0.5, Srgba::WHITE, v3(-frame.up));
    let mut objs = Vec::new();
    for it in &frame.items {
        if let Some(gm) = gpu.meshes.get_mut(&it.key) {
            let [r, g, b] = it.color;
            gm.material.albedo = Srgba::new(r, g, b, it.alpha);
            if it.alpha < 255 {
                gm.material.is_transparent = true;
                gm.material.render_states = RenderStates {
                    write_mask: WriteMask::COLOR,
                    blend: Blend::TRANSPARENCY,
                    cull: Cull::Back,
                    ..Default::default()
                };
            }
            gm.material.emissive = if it.highlight {
                Srgba::new(r / 4, g / 4, b / 4, 255)
            } else {
                Srgba::new(0, 0, 0, 255)
            };
            gm.set_transformation(mat4(it.model));
        }
    }
    // Opaque first, then the translucent ones over them.
    for opaque in [true, false] {
        for it in frame.items.iter().filter(|i| (i.alpha == 255) == opaque) {
            if let Some(gm) = gpu.meshes.get(&it.key) {
                objs.push(gm);
            }
        }
    }
    screen
        .clear_partially(scissor, ClearState::depth(1.0))
        .render_partially(scissor, &camera, objs, &[&ambient, &key, &fill]);
    // Hand the framebuffer back to egui_glow, which keeps drawing into it.
    let _ = screen.into_framebuffer();
}
