//! The renderer: draws a [`Scene`] with three-d into a given render target of the GL
//! context it was made on. Each GL context owns its renderer and its GPU mesh cache (keyed
//! by mesh content); nothing is global, so the desktop's context and a headset's context
//! each have their own.

use std::collections::HashMap;
use std::sync::Arc;

use glam::{DMat4, DVec3};
use three_d::{
    AmbientLight, Blend, ClearState, ColorMapping, ColorMaterial, Context, CpuMaterial, CpuMesh,
    Cull, DepthTest, DirectionalLight, Gm, Mat4, Mesh, PhysicalMaterial, Positions, RenderStates,
    RenderTarget, ScissorBox, Srgba, Texture2D, Texture2DRef, ToneMapping, Vec2, Vec3, Viewer,
    Viewport, WriteMask,
};

use screwsplit_core::mesh::MeshKey;

use crate::mesh::RenderMesh;
use crate::scene::{Image, Rgba, Scene, View};

/// Bytes of GPU vertex data kept beyond what the last frame drew (least recently drawn
/// go first).
pub const GPU_CACHE_BYTES: usize = 256 << 20;

/// How a frame ends up in its target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSetup {
    /// The part of the target drawn into, pixels from the bottom left.
    pub viewport: Viewport,
    /// Pixels outside it are left alone.
    pub scissor: ScissorBox,
    /// Clear the colour to this first (`None`: keep what is there, as under egui).
    pub clear_color: Option<Rgba>,
    /// The shader writes sRGB-encoded colours (a linear target such as egui's or an
    /// `RGBA8` swapchain); `false` for an sRGB target that encodes on write.
    pub encode_srgb: bool,
}

impl FrameSetup {
    /// The whole of a `width` × `height` target, cleared to `clear`, sRGB encoded.
    pub fn whole(width: u32, height: u32, clear: Rgba) -> FrameSetup {
        let viewport = Viewport::new_at_origo(width.max(1), height.max(1));
        FrameSetup {
            viewport,
            scissor: viewport.into(),
            clear_color: Some(clear),
            encode_srgb: true,
        }
    }
}

/// A [`View`] as three-d's viewer.
struct Eye {
    view: View,
    viewport: Viewport,
    color: ColorMapping,
}

fn mat4(m: DMat4) -> Mat4 {
    Mat4::from(m.as_mat4().to_cols_array_2d())
}

fn v3(p: DVec3) -> Vec3 {
    Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

impl Viewer for Eye {
    fn position(&self) -> Vec3 {
        v3(self.view.eye())
    }
    fn view(&self) -> Mat4 {
        mat4(self.view.view)
    }
    fn projection(&self) -> Mat4 {
        mat4(self.view.projection)
    }
    fn viewport(&self) -> Viewport {
        self.viewport
    }
    fn z_near(&self) -> f32 {
        self.view.near_far_mm.0 as f32
    }
    fn z_far(&self) -> f32 {
        self.view.near_far_mm.1 as f32
    }
    fn color_mapping(&self) -> ColorMapping {
        self.color
    }
    fn tone_mapping(&self) -> ToneMapping {
        ToneMapping::default()
    }
}

struct GpuMesh {
    gm: Gm<Mesh, PhysicalMaterial>,
    bytes: usize,
    last_frame: u64,
}

/// The renderer of one GL context.
pub struct Renderer {
    ctx: Context,
    meshes: HashMap<MeshKey, GpuMesh>,
    /// Textures of the scene's images by key (the few most recent).
    images: Vec<(u64, Arc<Texture2D>)>,
    frame: u64,
    uploads: u64,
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

fn srgba(c: Rgba) -> Srgba {
    Srgba::new(c[0], c[1], c[2], c[3])
}

/// Unlit triangles in one colour, drawn over everything (overlays).
fn overlay(ctx: &Context, tris: Vec<Vec3>, color: Rgba) -> Gm<Mesh, ColorMaterial> {
    let cpu = CpuMesh {
        positions: Positions::F32(tris),
        ..Default::default()
    };
    Gm::new(
        Mesh::new(ctx, &cpu),
        ColorMaterial {
            color: srgba(color),
            texture: None,
            render_states: RenderStates {
                write_mask: WriteMask::COLOR,
                depth_test: DepthTest::Always,
                blend: Blend::TRANSPARENCY,
                cull: Cull::None,
            },
            is_transparent: true,
        },
    )
}

/// sRGB-encoded byte to linear.
fn linear(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// An image's quad, textured, unlit, over everything drawn before it.
fn picture(ctx: &Context, im: &Image, tex: Arc<Texture2D>) -> Gm<Mesh, ColorMaterial> {
    let [a, b, c, d] = im.corners.map(v3);
    let cpu = CpuMesh {
        positions: Positions::F32(vec![a, b, c, a, c, d]),
        uvs: Some(vec![
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 0.0),
        ]),
        ..Default::default()
    };
    Gm::new(
        Mesh::new(ctx, &cpu),
        ColorMaterial {
            color: Srgba::WHITE,
            texture: Some(Texture2DRef {
                texture: tex,
                transformation: three_d::Mat3::from_scale(1.0),
            }),
            render_states: RenderStates {
                write_mask: WriteMask::COLOR,
                depth_test: DepthTest::Always,
                blend: Blend::TRANSPARENCY,
                cull: Cull::None,
            },
            is_transparent: true,
        },
    )
}

/// A fan of `n` triangles around `c`: the circle `c + (u cos a + v sin a) r`.
fn fan(c: DVec3, u: DVec3, v: DVec3, r: f64, n: usize) -> Vec<Vec3> {
    let p = |k: usize| {
        let a = k as f64 / n as f64 * std::f64::consts::TAU;
        v3(c + (u * a.cos() + v * a.sin()) * r)
    };
    (0..n).flat_map(|k| [v3(c), p(k), p(k + 1)]).collect()
}

/// The overlays of `scene` as unlit triangles for a target `height_px` tall: discs, then
/// lines (quads facing the eye, their width in pixels), then markers (dots facing the
/// eye), in that order.
fn overlays(
    ctx: &Context,
    scene: &Scene,
    view: &View,
    height_px: f64,
) -> Vec<Gm<Mesh, ColorMaterial>> {
    let mut over = Vec::new();
    let eye = view.eye();
    let inv = view.view.inverse();
    let right = inv.x_axis.truncate().normalize_or_zero();
    let up = inv.y_axis.truncate().normalize_or_zero();
    for d in &scene.discs {
        let f = screwsplit_core::geom::PlaneFrame::new(d.center, d.normal);
        over.push(overlay(
            ctx,
            fan(d.center, f.u, f.v, d.radius_mm, 64),
            d.color,
        ));
    }
    for l in &scene.lines {
        let n = l.points.len();
        let segs = if l.closed { n } else { n.saturating_sub(1) };
        let mut tris = Vec::with_capacity(segs * 6);
        for i in 0..segs {
            let (a, b) = (l.points[i], l.points[(i + 1) % n]);
            let mid = (a + b) * 0.5;
            let side = (b - a).cross(eye - mid).normalize_or_zero()
                * (0.5 * l.width_px * view.mm_per_px(mid, height_px));
            let q = [a - side, a + side, b + side, b - side].map(v3);
            tris.extend([q[0], q[1], q[2], q[0], q[2], q[3]]);
        }
        if !tris.is_empty() {
            over.push(overlay(ctx, tris, l.color));
        }
    }
    for m in &scene.markers {
        let r = m.radius_px * view.mm_per_px(m.center, height_px);
        over.push(overlay(ctx, fan(m.center, right, up, r, 12), m.color));
    }
    over
}

impl Renderer {
    /// A renderer on the GL context `gl` (current on this thread whenever the renderer is
    /// used). Errors when three-d cannot use the context (too old a GL).
    pub fn new(gl: Arc<three_d::context::Context>) -> Result<Renderer, String> {
        let ctx = Context::from_gl_context(gl).map_err(|e| {
            format!("the GL context cannot draw the 3D view ({e}); it needs OpenGL 3.3")
        })?;
        Ok(Renderer {
            ctx,
            meshes: HashMap::new(),
            images: Vec::new(),
            frame: 0,
            uploads: 0,
        })
    }

    /// The three-d context (to make render targets on it).
    pub fn context(&self) -> &Context {
        &self.ctx
    }

    /// GPU meshes uploaded so far (for tests of the cache).
    pub fn uploads(&self) -> u64 {
        self.uploads
    }

    /// GPU meshes kept now.
    pub fn cached(&self) -> usize {
        self.meshes.len()
    }

    /// Turns off `GL_FRAMEBUFFER_SRGB` on the current context: the desktop's egui target
    /// is linear and the shader encodes sRGB itself.
    #[allow(unsafe_code)]
    pub fn disable_framebuffer_srgb(&self) {
        use three_d::context::HasContext as _;
        // SAFETY: a plain GL state change on the context this renderer was made on,
        // which the caller has current on this thread (the type's precondition).
        unsafe { self.ctx.disable(three_d::context::FRAMEBUFFER_SRGB) };
    }

    /// Turns `GL_FRAMEBUFFER_SRGB` on (an sRGB target that encodes on write; draw with
    /// `encode_srgb: false`) or off.
    #[allow(unsafe_code)]
    pub fn set_framebuffer_srgb(&self, on: bool) {
        use three_d::context::HasContext as _;
        // SAFETY: a plain GL state change on this renderer's context, current on this
        // thread (the type's precondition).
        unsafe {
            if on {
                self.ctx.enable(three_d::context::FRAMEBUFFER_SRGB)
            } else {
                self.ctx.disable(three_d::context::FRAMEBUFFER_SRGB)
            }
        };
    }

    /// Draws `scene` seen by `view` into `target` as `setup` says.
    pub fn render(
        &mut self,
        scene: &Scene,
        view: &View,
        target: &RenderTarget<'_>,
        setup: &FrameSetup,
    ) {
        self.frame += 1;
        let ctx = self.ctx.clone();
        for it in &scene.meshes {
            let frame = self.frame;
            let uploads = &mut self.uploads;
            let e = self.meshes.entry(it.key).or_insert_with(|| {
                *uploads += 1;
                GpuMesh {
                    gm: upload(&ctx, &it.mesh),
                    bytes: it.mesh.positions.len() * 24,
                    last_frame: frame,
                }
            });
            e.last_frame = frame;
        }
        self.evict();

        let eye = Eye {
            view: *view,
            viewport: setup.viewport,
            color: if setup.encode_srgb {
                ColorMapping::ComputeToSrgb
            } else {
                ColorMapping::None
            },
        };
        let inv = view.view.inverse();
        let forward = -inv.z_axis.truncate().normalize_or_zero();
        let up = inv.y_axis.truncate().normalize_or_zero();
        let ambient = AmbientLight::new(&ctx, 0.35, Srgba::WHITE);
        let key = DirectionalLight::new(&ctx, 1.6, Srgba::WHITE, v3(forward + up * -0.3));
        let fill = DirectionalLight::new(&ctx, 0.5, Srgba::WHITE, v3(-up));
        for it in &scene.meshes {
            if let Some(g) = self.meshes.get_mut(&it.key) {
                let [r, gr, b, a] = it.color;
                let gm = &mut g.gm;
                gm.material.albedo = Srgba::new(r, gr, b, a);
                let translucent = a < 255;
                gm.material.is_transparent = translucent;
                gm.material.render_states = if translucent {
                    RenderStates {
                        write_mask: WriteMask::COLOR,
                        blend: Blend::TRANSPARENCY,
                        cull: Cull::Back,
                        ..Default::default()
                    }
                } else {
                    RenderStates::default()
                };
                gm.material.emissive = if it.highlight {
                    Srgba::new(r / 4, gr / 4, b / 4, 255)
                } else {
                    Srgba::new(0, 0, 0, 255)
                };
                gm.set_transformation(mat4(it.model));
            }
        }
        let mut clear = ClearState::depth(1.0);
        if let Some(c) = setup.clear_color {
            // The clear colour is sRGB; an sRGB framebuffer (GL encodes) wants it linear.
            let f = |x: u8| {
                if setup.encode_srgb {
                    x as f32 / 255.0
                } else {
                    linear(x)
                }
            };
            clear =
                ClearState::color_and_depth(f(c[0]), f(c[1]), f(c[2]), c[3] as f32 / 255.0, 1.0);
        }
        target.clear_partially(setup.scissor, clear);
        // Opaque first, then the translucent ones over them.
        let mut objs = Vec::new();
        for opaque in [true, false] {
            for it in scene
                .meshes
                .iter()
                .filter(|i| (i.color[3] == 255) == opaque)
            {
                if let Some(g) = self.meshes.get(&it.key) {
                    objs.push(&g.gm);
                }
            }
        }
        target.render_partially(setup.scissor, &eye, objs, &[&ambient, &key, &fill]);

        let mut over = overlays(&ctx, scene, view, setup.viewport.height as f64);
        let pictures: Vec<Gm<Mesh, ColorMaterial>> = scene
            .images
            .iter()
            .map(|im| {
                let tex = self.texture_of(im);
                picture(&ctx, im, tex)
            })
            .collect();
        // Discs first, then the pictures, then lines and markers.
        let discs = scene.discs.len().min(over.len());
        let rest = over.split_off(discs);
        over.extend(pictures);
        over.extend(rest);
        if !over.is_empty() {
            target.render_partially(setup.scissor, &eye, over.iter(), &[]);
        }
    }

    /// The texture of `im`, uploaded once per key (linear floats, so the shader's colour
    /// handling gives back the image's own colours).
    fn texture_of(&mut self, im: &Image) -> Arc<Texture2D> {
        if let Some((_, t)) = self.images.iter().find(|(k, _)| *k == im.key) {
            return t.clone();
        }
        let [w, h] = im.size;
        let n = (w as usize) * (h as usize);
        let data: Vec<[f32; 4]> = (0..n)
            .map(|i| {
                let p = im.pixels.get(i).copied().unwrap_or([0, 0, 0, 0]);
                [
                    linear(p[0]),
                    linear(p[1]),
                    linear(p[2]),
                    p[3] as f32 / 255.0,
                ]
            })
            .collect();
        let cpu = three_d::CpuTexture {
            data: three_d::TextureData::RgbaF32(data),
            width: w.max(1),
            height: h.max(1),
            ..Default::default()
        };
        let t = Arc::new(Texture2D::new(&self.ctx, &cpu));
        self.images.insert(0, (im.key, t.clone()));
        self.images.truncate(4);
        t
    }

    /// Drops least recently drawn GPU meshes beyond [`GPU_CACHE_BYTES`] (never those of
    /// the frame being drawn).
    fn evict(&mut self) {
        let mut total: usize = self.meshes.values().map(|m| m.bytes).sum();
        if total <= GPU_CACHE_BYTES {
            return;
        }
        let mut old: Vec<(u64, MeshKey, usize)> = self
            .meshes
            .iter()
            .filter(|(_, m)| m.last_frame < self.frame)
            .map(|(k, m)| (m.last_frame, *k, m.bytes))
            .collect();
        old.sort();
        for (_, k, b) in old {
            if total <= GPU_CACHE_BYTES {
                break;
            }
            self.meshes.remove(&k);
            total -= b;
        }
    }
}
