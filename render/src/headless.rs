//! An off-screen GL context with no window and no display server: EGL on a device
//! (`EGL_EXT_platform_device`; Mesa's software device where there is no GPU), made current
//! without a surface. The renderer draws into an [`Offscreen`] framebuffer on it, and the
//! pixels are read back: for tests, and for pictures made without a screen.
//!
//! The context is current on the thread that made it, and must be used only there.

use std::ffi::CString;
use std::sync::Arc;

use glutin::api::egl::context::PossiblyCurrentContext;
use glutin::api::egl::device::Device;
use glutin::api::egl::display::Display;
use glutin::config::{Api, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::display::GlDisplay as _;
use three_d::{DepthTexture2D, Interpolation, RenderTarget, Texture2D, Wrapping};

use crate::renderer::{FrameSetup, Renderer};
use crate::scene::{Rgba, Scene, View};

/// A GL 3.3 core context current on this thread, with no surface.
pub struct HeadlessGl {
    /// The glow context (share it with the renderer).
    pub gl: Arc<three_d::context::Context>,
    _context: PossiblyCurrentContext,
    _display: Display,
    /// The EGL device used, in words (`EGL_MESA_device_software`, a DRM node, …).
    pub device: String,
}

impl HeadlessGl {
    /// Makes the context on the first EGL device that gives one. Errors say what is
    /// missing (no EGL library, no device, no GL 3.3).
    #[allow(unsafe_code)]
    pub fn new() -> Result<HeadlessGl, String> {
        let devices: Vec<Device> = Device::query_devices()
            .map_err(|e| {
                format!("no EGL devices ({e}); install Mesa's EGL (libegl1, libegl-mesa0)")
            })?
            .collect();
        let mut last = String::from("no EGL device");
        for device in devices {
            let name = device
                .extensions()
                .iter()
                .find(|e| e.contains("device_software") || e.contains("device_drm"))
                .map_or_else(|| "an EGL device".to_string(), |e| e.to_string());
            // SAFETY: `with_device` with no raw display handle only queries EGL for a
            // display of the device; no pointer of ours crosses.
            let display = match unsafe { Display::with_device(&device, None) } {
                Ok(d) => d,
                Err(e) => {
                    last = format!("{name}: {e}");
                    continue;
                }
            };
            let template = ConfigTemplateBuilder::new()
                .with_api(Api::OPENGL)
                .with_surface_type(glutin::config::ConfigSurfaceTypes::empty())
                .build();
            // SAFETY: the template is plain data; the configs borrow the display.
            let config = match unsafe { display.find_configs(template) } {
                Ok(mut c) => c.next(),
                Err(e) => {
                    last = format!("{name}: {e}");
                    continue;
                }
            };
            let Some(config) = config else {
                last = format!("{name}: no OpenGL config");
                continue;
            };
            let attrs = ContextAttributesBuilder::new()
                .with_context_api(ContextApi::OpenGl(Some(Version::new(3, 3))))
                .with_profile(GlProfile::Core)
                .build(None);
            // SAFETY: no window handle is passed (`build(None)`); the config comes from
            // this display.
            let ctx = match unsafe { display.create_context(&config, &attrs) } {
                Ok(c) => c,
                Err(e) => {
                    last = format!("{name}: no GL 3.3 core context ({e})");
                    continue;
                }
            };
            let ctx = match ctx.make_current_surfaceless() {
                Ok(c) => c,
                Err(e) => {
                    last = format!("{name}: cannot make the context current ({e})");
                    continue;
                }
            };
            // SAFETY: the context is current on this thread; glow resolves GL functions
            // through EGL's loader for it.
            let gl = unsafe {
                three_d::context::Context::from_loader_function(|s| {
                    let s = CString::new(s).unwrap_or_default();
                    display.get_proc_address(s.as_c_str())
                })
            };
            return Ok(HeadlessGl {
                gl: Arc::new(gl),
                _context: ctx,
                _display: display,
                device: name,
            });
        }
        Err(format!(
            "no off-screen OpenGL 3.3 context: {last}; install Mesa (libegl1, libegl-mesa0, libgl1-mesa-dri)"
        ))
    }
}

/// A colour + depth framebuffer of a fixed size on a renderer's context.
pub struct Offscreen {
    color: Texture2D,
    depth: DepthTexture2D,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl Offscreen {
    /// A `width` × `height` RGBA8 target with a 32-bit depth buffer.
    pub fn new(renderer: &Renderer, width: u32, height: u32) -> Offscreen {
        let ctx = renderer.context();
        let (w, h) = (width.max(1), height.max(1));
        Offscreen {
            color: Texture2D::new_empty::<[u8; 4]>(
                ctx,
                w,
                h,
                Interpolation::Nearest,
                Interpolation::Nearest,
                None,
                Wrapping::ClampToEdge,
                Wrapping::ClampToEdge,
            ),
            depth: DepthTexture2D::new::<f32>(
                ctx,
                w,
                h,
                Wrapping::ClampToEdge,
                Wrapping::ClampToEdge,
            ),
            width: w,
            height: h,
        }
    }

    /// Draws `scene` seen by `view`, cleared to `clear`, and reads the picture back: rows
    /// top first, RGBA, sRGB.
    pub fn draw(
        &self,
        renderer: &mut Renderer,
        scene: &Scene,
        view: &View,
        clear: Rgba,
    ) -> Vec<[u8; 4]> {
        let target = RenderTarget::new(
            self.color.as_color_target(None),
            self.depth.as_depth_target(),
        );
        renderer.render(
            scene,
            view,
            &target,
            &FrameSetup::whole(self.width, self.height, clear),
        );
        // three-d reads GL's bottom-up rows and flips them: top row first.
        target.read_color()
    }
}
