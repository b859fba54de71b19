//! The Xlib/GLX platform binding of the VR session (the one module that knows the
//! platform; WGL on Windows would be its sibling): a GL 3.3 core context of the VR thread's
//! own, with a small pbuffer as its drawable, on a separate X connection — never eframe's
//! context, which is private and may be EGL — and the raw handles OpenXR's
//! `XrGraphicsBindingOpenGLXlibKHR` needs.
//!
//! The context is current on the thread that made it and must be used only there.

use std::ffi::{c_int, c_void, CString};
use std::num::NonZeroU32;
use std::ptr::NonNull;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

use glutin::api::glx::config::Config;
use glutin::api::glx::context::PossiblyCurrentContext;
use glutin::api::glx::display::Display;
use glutin::api::glx::surface::Surface;
use glutin::config::{Api, AsRawConfig, ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{AsRawContext, ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::display::{AsRawDisplay, GlDisplay, RawDisplay};
use glutin::platform::x11::X11GlConfigExt;
use glutin::prelude::*;
use glutin::surface::{AsRawSurface, PbufferSurface, RawSurface, SurfaceAttributesBuilder};
use raw_window_handle::{RawDisplayHandle, XlibDisplayHandle};
use x11_dl::xlib::{self, Xlib};

/// The raw handles of `XrGraphicsBindingOpenGLXlibKHR`.
#[derive(Clone, Copy, Debug)]
pub struct XlibBinding {
    /// The X connection (`Display*`).
    pub x_display: *mut c_void,
    /// The visual of the config.
    pub visual_id: u32,
    /// The `GLXFBConfig`.
    pub glx_fb_config: *mut c_void,
    /// The `GLXDrawable` (the pbuffer).
    pub glx_drawable: u64,
    /// The `GLXContext`.
    pub glx_context: *mut c_void,
}

type Hook = Box<dyn Fn(*mut c_void, *mut c_void) -> bool + Send + Sync>;

/// glutin's X error hooks: an X error during context creation must come back as an error,
/// not end the process (Xlib's default handler exits).
fn hooks() -> &'static Mutex<Vec<Hook>> {
    static HOOKS: OnceLock<Mutex<Vec<Hook>>> = OnceLock::new();
    HOOKS.get_or_init(|| Mutex::new(Vec::new()))
}

#[allow(unsafe_code)]
unsafe extern "C" fn on_x_error(
    display: *mut xlib::Display,
    event: *mut xlib::XErrorEvent,
) -> c_int {
    let hooks = hooks().lock().unwrap_or_else(PoisonError::into_inner);
    for h in hooks.iter() {
        if h(display as *mut c_void, event as *mut c_void) {
            return 0;
        }
    }
    // Not glutin's: ignore rather than exit (the desktop keeps running).
    0
}

/// The GLX objects, dropped before the X connection closes.
struct Glx {
    context: PossiblyCurrentContext,
    surface: Surface<PbufferSurface>,
    config: Config,
    display: Display,
}

/// The VR thread's GL context.
pub struct GlxContext {
    /// The glow context (for the renderer and the panel painter).
    pub gl: Arc<glow::Context>,
    glx: Option<Glx>,
    xlib: Xlib,
    x_display: *mut xlib::Display,
}

impl GlxContext {
    /// Opens a connection to `$DISPLAY`, makes a GL 3.3 core context with a 16×16 pbuffer
    /// and makes it current on this thread. The error says what is missing.
    #[allow(unsafe_code)]
    pub fn new() -> Result<GlxContext, String> {
        let xlib = Xlib::open().map_err(|e| format!("no Xlib ({e}); VR needs an X11 desktop"))?;
        // SAFETY: XOpenDisplay with a null name opens $DISPLAY; a null return is handled.
        let x_display = unsafe { (xlib.XOpenDisplay)(std::ptr::null()) };
        let Some(dpy) = NonNull::new(x_display as *mut c_void) else {
            return Err("cannot open the X display ($DISPLAY); VR needs an X11 desktop".into());
        };
        // SAFETY: the display is open; the handler only reads its arguments.
        unsafe { (xlib.XSetErrorHandler)(Some(on_x_error)) };
        // SAFETY: plain query of the open display.
        let screen = unsafe { (xlib.XDefaultScreen)(x_display) };
        let fail = |what: String, xlib: &Xlib| {
            // SAFETY: the display was opened above and nothing else holds it.
            unsafe { (xlib.XCloseDisplay)(x_display) };
            what
        };
        let raw = RawDisplayHandle::Xlib(XlibDisplayHandle::new(Some(dpy), screen));
        let registrar = Box::new(|h: Hook| {
            hooks()
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(h);
        });
        // SAFETY: the display handle is valid for the life of this struct (closed in Drop
        // after every GLX object).
        let display = match unsafe { Display::new(raw, registrar) } {
            Ok(d) => d,
            Err(e) => return Err(fail(format!("no GLX on this X display ({e})"), &xlib)),
        };
        let template = ConfigTemplateBuilder::new()
            .with_api(Api::OPENGL)
            .with_surface_type(ConfigSurfaceTypes::PBUFFER)
            .build();
        // SAFETY: the template is plain data.
        let config = match unsafe { display.find_configs(template) }.map(|mut c| c.next()) {
            Ok(Some(c)) => c,
            Ok(None) => return Err(fail("no GLX config with a pbuffer".into(), &xlib)),
            Err(e) => return Err(fail(format!("no GLX configs ({e})"), &xlib)),
        };
        let attrs = ContextAttributesBuilder::new()
            .with_context_api(ContextApi::OpenGl(Some(Version::new(3, 3))))
            .with_profile(GlProfile::Core)
            .build(None);
        // SAFETY: no window handle (`build(None)`); the config is this display's.
        let context = match unsafe { display.create_context(&config, &attrs) } {
            Ok(c) => c,
            Err(e) => return Err(fail(format!("no OpenGL 3.3 core context ({e})"), &xlib)),
        };
        let size = NonZeroU32::new(16).unwrap_or(NonZeroU32::MIN);
        let sattrs = SurfaceAttributesBuilder::<PbufferSurface>::new().build(size, size);
        // SAFETY: the config supports pbuffers (asked for above).
        let surface = match unsafe { display.create_pbuffer_surface(&config, &sattrs) } {
            Ok(s) => s,
            Err(e) => return Err(fail(format!("no pbuffer ({e})"), &xlib)),
        };
        let context = match context.make_current(&surface) {
            Ok(c) => c,
            Err(e) => {
                return Err(fail(
                    format!("cannot make the context current ({e})"),
                    &xlib,
                ))
            }
        };
        // SAFETY: the context is current on this thread; glow resolves GL functions
        // through GLX for it.
        let gl = unsafe {
            glow::Context::from_loader_function(|s| {
                let s = CString::new(s).unwrap_or_default();
                display.get_proc_address(s.as_c_str())
            })
        };
        Ok(GlxContext {
            gl: Arc::new(gl),
            glx: Some(Glx {
                context,
                surface,
                config,
                display,
            }),
            xlib,
            x_display,
        })
    }

    /// The raw handles for OpenXR's Xlib graphics binding.
    pub fn binding(&self) -> XlibBinding {
        let Some(g) = &self.glx else {
            return XlibBinding {
                x_display: std::ptr::null_mut(),
                visual_id: 0,
                glx_fb_config: std::ptr::null_mut(),
                glx_drawable: 0,
                glx_context: std::ptr::null_mut(),
            };
        };
        let glx_fb_config = match g.config.raw_config() {
            glutin::config::RawConfig::Glx(c) => c as *mut c_void,
            #[allow(unreachable_patterns)]
            _ => std::ptr::null_mut(),
        };
        let glx_context = match g.context.raw_context() {
            glutin::context::RawContext::Glx(c) => c as *mut c_void,
            #[allow(unreachable_patterns)]
            _ => std::ptr::null_mut(),
        };
        let glx_drawable = match g.surface.raw_surface() {
            RawSurface::Glx(d) => d,
            #[allow(unreachable_patterns)]
            _ => 0,
        };
        let x_display = match g.display.raw_display() {
            RawDisplay::Glx(d) => d as *mut c_void,
            #[allow(unreachable_patterns)]
            _ => self.x_display as *mut c_void,
        };
        XlibBinding {
            x_display,
            visual_id: g.config.x11_visual().map_or(0, |v| v.visual_id() as u32),
            glx_fb_config,
            glx_drawable,
            glx_context,
        }
    }

    /// Makes the context current on this thread again (after a runtime switched it).
    pub fn make_current(&self) -> Result<(), String> {
        let g = self.glx.as_ref().ok_or("the VR context is gone")?;
        g.context
            .make_current(&g.surface)
            .map_err(|e| format!("cannot make the VR context current ({e})"))
    }
}

impl Drop for GlxContext {
    #[allow(unsafe_code)]
    fn drop(&mut self) {
        if let Some(g) = self.glx.take() {
            let _ = g.context.make_not_current_in_place();
            drop(g);
        }
        // SAFETY: every GLX object of this connection is gone; nothing else uses it.
        unsafe { (self.xlib.XCloseDisplay)(self.x_display) };
    }
}
