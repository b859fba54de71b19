//! The export's painter: draws core's picture [`Shot`]s with the shared renderer on an
//! off-screen GL context ([`HeadlessGl`]) and encodes them as PNG. Made on, and used on,
//! one thread (the context is current there).

use std::collections::HashMap;
use std::sync::Arc;

use glam::{DMat4, DVec3};
use screwsplit_core::mesh::MeshKey;
use screwsplit_core::picture::{Painter, PainterFactory, Shot, BACKGROUND};

use crate::headless::{HeadlessGl, Offscreen};
use crate::{MeshItem, RenderMesh, Renderer, Scene, View};

/// Vertical field of view of every picture, radians.
const FOV_Y_RAD: f64 = 0.5;

/// Paints shots off screen. Field order is drop order: the targets and the renderer go
/// before the context they live in.
pub struct HeadlessPainter {
    targets: HashMap<[u32; 2], Offscreen>,
    meshes: HashMap<MeshKey, Arc<RenderMesh>>,
    renderer: Renderer,
    _gl: HeadlessGl,
}

impl HeadlessPainter {
    /// A painter on a new off-screen context of this thread; the error says what is
    /// missing (no EGL, no GL 3.3).
    pub fn new() -> Result<HeadlessPainter, String> {
        let gl = HeadlessGl::new()?;
        let renderer = Renderer::new(gl.gl.clone())?;
        Ok(HeadlessPainter {
            targets: HashMap::new(),
            meshes: HashMap::new(),
            renderer,
            _gl: gl,
        })
    }
}

/// The factory the CLI and the editor hand to the export: a [`HeadlessPainter`] on the
/// thread that exports.
pub fn painter_factory() -> PainterFactory {
    Arc::new(|| HeadlessPainter::new().map(|p| Box::new(p) as Box<dyn Painter>))
}

/// The view that frames every item of `shot`: looking along `shot.toward`, the bounding
/// sphere of the items (posed) just inside the narrower side of the picture.
pub fn framing(shot: &Shot) -> View {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for it in &shot.items {
        for &p in &it.mesh.positions {
            let q = it.pose.apply(p);
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        (lo, hi) = (DVec3::splat(-1.0), DVec3::splat(1.0));
    }
    let center = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1.0);
    let [w, h] = shot.size_px.map(|v| v.max(1) as f64);
    let aspect = w / h;
    // The half-angle of the narrower side.
    let half = if aspect >= 1.0 {
        FOV_Y_RAD * 0.5
    } else {
        ((FOV_Y_RAD * 0.5).tan() * aspect).atan()
    };
    let dist = radius / half.sin() * 1.02;
    let dir = shot.toward.try_normalize().unwrap_or(-DVec3::Z);
    let up = if dir.cross(shot.up).length() < 1e-6 {
        dir.any_orthonormal_vector()
    } else {
        shot.up
    };
    View::look_at(
        center - dir * dist,
        center,
        up,
        FOV_Y_RAD,
        aspect,
        ((dist - radius * 1.1).max(dist * 1e-3), dist + radius * 1.1),
    )
}

impl Painter for HeadlessPainter {
    fn paint(&mut self, shot: &Shot) -> Result<Vec<u8>, String> {
        let [w, h] = shot.size_px.map(|v| v.max(1));
        let mut scene = Scene::default();
        for it in &shot.items {
            let mesh = self
                .meshes
                .entry(it.key)
                .or_insert_with(|| Arc::new(RenderMesh::new(&it.mesh)))
                .clone();
            scene.meshes.push(MeshItem {
                key: it.key,
                mesh,
                model: DMat4::from_translation(it.pose.offset_mm)
                    * DMat4::from_mat3(it.pose.rotation),
                color: it.color,
                highlight: false,
            });
        }
        let view = framing(shot);
        let renderer = &mut self.renderer;
        let target = self
            .targets
            .entry([w, h])
            .or_insert_with(|| Offscreen::new(renderer, w, h));
        let px = target.draw(renderer, &scene, &view, BACKGROUND);
        encode_png(&px, w, h)
    }
}

/// `px` (rows top first, RGBA, sRGB) as a PNG file.
pub fn encode_png(px: &[[u8; 4]], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    // fdeflate: 640 × 480 in ~3 ms instead of ~17 ms (Balanced), files ~20 % larger.
    enc.set_compression(png::Compression::Fast);
    enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut writer = enc
        .write_header()
        .map_err(|e| format!("cannot encode the picture: {e}"))?;
    writer
        .write_image_data(px.as_flattened())
        .map_err(|e| format!("cannot encode the picture: {e}"))?;
    writer
        .finish()
        .map_err(|e| format!("cannot encode the picture: {e}"))?;
    Ok(out)
}

/// A tetrahedron in a small picture: painting it compiles the renderer's shaders.
fn warm_up_shot() -> Shot {
    let mesh = screwsplit_core::Mesh {
        positions: vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
        triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    };
    Shot {
        items: vec![screwsplit_core::picture::ShotItem {
            key: mesh.key(),
            mesh: Arc::new(mesh),
            pose: screwsplit_core::picture::Pose::IDENTITY,
            color: [128, 128, 128, 255],
        }],
        size_px: [8, 8],
        toward: -DVec3::ONE,
        up: DVec3::Z,
    }
}

type Job = (Shot, std::sync::mpsc::Sender<Result<Vec<u8>, String>>);

/// A [`HeadlessPainter`] on a thread of its own, started at once: the off-screen context
/// and its shaders get ready while the caller loads and cuts (about 0.2 s on Mesa's
/// software GL), and painting then runs there. `Send`; dropping it ends the thread.
pub struct ThreadPainter {
    jobs: Option<std::sync::mpsc::Sender<Job>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ThreadPainter {
    /// Starts the thread; a painter that cannot be made answers every shot with why.
    pub fn spawn() -> ThreadPainter {
        let (tx, rx) = std::sync::mpsc::channel::<Job>();
        let thread = std::thread::Builder::new()
            .name("screwsplit-painter".into())
            .spawn(move || {
                let mut painter = HeadlessPainter::new();
                if let Ok(p) = &mut painter {
                    // Compile the shaders now, on a small picture of a tetrahedron.
                    let _ = p.paint(&warm_up_shot());
                }
                for (shot, reply) in rx {
                    let r = match &mut painter {
                        Ok(p) => p.paint(&shot),
                        Err(why) => Err(why.clone()),
                    };
                    let _ = reply.send(r);
                }
            })
            .ok();
        ThreadPainter {
            jobs: thread.is_some().then_some(tx),
            thread,
        }
    }
}

impl Painter for ThreadPainter {
    fn paint(&mut self, shot: &Shot) -> Result<Vec<u8>, String> {
        let jobs = self
            .jobs
            .as_ref()
            .ok_or("the painter thread could not be started")?;
        let (tx, rx) = std::sync::mpsc::channel();
        jobs.send((shot.clone(), tx))
            .map_err(|_| "the painter thread stopped".to_string())?;
        rx.recv()
            .map_err(|_| "the painter thread stopped".to_string())?
    }
}

impl Drop for ThreadPainter {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
