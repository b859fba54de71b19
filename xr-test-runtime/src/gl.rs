//! OpenGL through GLX in the app's own context: swapchain textures are made, deleted and
//! read back there. GL is loaded with `glXGetProcAddressARB` (x11-dl opens `libGL.so.1`).
//!
//! When another context (or none) is current on the calling thread, the binding's context
//! is made current for the call and the previous one restored afterwards, as Monado does.

use std::ffi::{c_int, c_uint, c_void};
use std::sync::OnceLock;

use openxr_sys as xr;
use x11_dl::glx::Glx;

use crate::ffi::XrRes;

pub(crate) const TEXTURE_2D: u32 = 0x0DE1;
pub(crate) const TEXTURE_2D_ARRAY: u32 = 0x8C1A;
const TEXTURE_BINDING_2D: u32 = 0x8069;
const TEXTURE_BINDING_2D_ARRAY: u32 = 0x8C1D;
const TEXTURE_MIN_FILTER: u32 = 0x2801;
const TEXTURE_MAG_FILTER: u32 = 0x2800;
const TEXTURE_WRAP_S: u32 = 0x2802;
const TEXTURE_WRAP_T: u32 = 0x2803;
const TEXTURE_MAX_LEVEL: u32 = 0x813D;
const LINEAR: i32 = 0x2601;
const NEAREST: i32 = 0x2600;
const CLAMP_TO_EDGE: i32 = 0x812F;
const PACK_ALIGNMENT: u32 = 0x0D05;
const PACK_ROW_LENGTH: u32 = 0x0D02;
const PACK_SKIP_ROWS: u32 = 0x0D03;
const PACK_SKIP_PIXELS: u32 = 0x0D04;
const PACK_IMAGE_HEIGHT: u32 = 0x806C;
const PACK_SKIP_IMAGES: u32 = 0x806B;
const PIXEL_PACK_BUFFER: u32 = 0x88EB;
const PIXEL_PACK_BUFFER_BINDING: u32 = 0x88ED;
const RGBA: u32 = 0x1908;
const UNSIGNED_BYTE: u32 = 0x1401;
const FLOAT: u32 = 0x1406;

/// The swapchain formats, in the runtime's order of preference.
pub(crate) mod format {
    pub const SRGB8_ALPHA8: i64 = 0x8C43;
    pub const SRGB8: i64 = 0x8C41;
    pub const RGBA8: i64 = 0x8058;
    pub const RGB10_A2: i64 = 0x8059;
    pub const RGBA16F: i64 = 0x881A;
    pub const DEPTH_COMPONENT16: i64 = 0x81A5;
    pub const DEPTH_COMPONENT24: i64 = 0x81A6;
    pub const DEPTH_COMPONENT32F: i64 = 0x8CAC;
    pub const DEPTH24_STENCIL8: i64 = 0x88F0;

    /// What the runtime offers: sRGB first (what a compositor prefers), then linear.
    pub fn offered(srgb_only: bool) -> Vec<i64> {
        let mut v = vec![SRGB8_ALPHA8, SRGB8];
        if !srgb_only {
            v.extend([RGBA8, RGB10_A2, RGBA16F]);
        }
        v.extend([
            DEPTH_COMPONENT24,
            DEPTH_COMPONENT32F,
            DEPTH_COMPONENT16,
            DEPTH24_STENCIL8,
        ]);
        v
    }

    pub fn is_srgb(f: i64) -> bool {
        f == SRGB8_ALPHA8 || f == SRGB8
    }

    pub fn is_depth(f: i64) -> bool {
        matches!(
            f,
            DEPTH_COMPONENT16 | DEPTH_COMPONENT24 | DEPTH_COMPONENT32F | DEPTH24_STENCIL8
        )
    }

    pub fn name(f: i64) -> &'static str {
        match f {
            SRGB8_ALPHA8 => "GL_SRGB8_ALPHA8",
            SRGB8 => "GL_SRGB8",
            RGBA8 => "GL_RGBA8",
            RGB10_A2 => "GL_RGB10_A2",
            RGBA16F => "GL_RGBA16F",
            DEPTH_COMPONENT16 => "GL_DEPTH_COMPONENT16",
            DEPTH_COMPONENT24 => "GL_DEPTH_COMPONENT24",
            DEPTH_COMPONENT32F => "GL_DEPTH_COMPONENT32F",
            DEPTH24_STENCIL8 => "GL_DEPTH24_STENCIL8",
            _ => "unknown",
        }
    }
}

/// The app's GL binding (`XrGraphicsBindingOpenGLXlibKHR`), kept as plain numbers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Binding {
    pub display: usize,
    pub drawable: u64,
    pub context: usize,
}

/// Pixels read back from a colour texture, rows bottom-up (GL's order).
pub(crate) enum Pixels {
    /// sRGB-encoded RGBA8, exactly the stored bytes.
    Srgb8(Vec<u8>),
    /// Linear RGBA floats.
    Linear(Vec<f32>),
}

type GenTextures = unsafe extern "system" fn(c_int, *mut c_uint);
type DeleteTextures = unsafe extern "system" fn(c_int, *const c_uint);
type BindTexture = unsafe extern "system" fn(c_uint, c_uint);
type TexParameteri = unsafe extern "system" fn(c_uint, c_uint, c_int);
type TexStorage2D = unsafe extern "system" fn(c_uint, c_int, c_uint, c_int, c_int);
type TexStorage3D = unsafe extern "system" fn(c_uint, c_int, c_uint, c_int, c_int, c_int);
type GetIntegerv = unsafe extern "system" fn(c_uint, *mut c_int);
type PixelStorei = unsafe extern "system" fn(c_uint, c_int);
type BindBuffer = unsafe extern "system" fn(c_uint, c_uint);
type GetTexImage = unsafe extern "system" fn(c_uint, c_int, c_uint, c_uint, *mut c_void);

struct Fns {
    gen_textures: GenTextures,
    delete_textures: DeleteTextures,
    bind_texture: BindTexture,
    tex_parameteri: TexParameteri,
    tex_storage_2d: TexStorage2D,
    tex_storage_3d: TexStorage3D,
    get_integerv: GetIntegerv,
    pixel_storei: PixelStorei,
    bind_buffer: BindBuffer,
    get_tex_image: GetTexImage,
}

/// GLX and the GL functions the runtime uses.
pub(crate) struct Gl {
    glx: Glx,
    f: Fns,
}

static GL: OnceLock<Result<Gl, String>> = OnceLock::new();

/// GL, loaded once per process.
pub(crate) fn gl() -> XrRes<&'static Gl> {
    match GL.get_or_init(Gl::load) {
        Ok(g) => Ok(g),
        Err(e) => {
            eprintln!("screwsplit test runtime: {e}");
            Err(xr::Result::ERROR_GRAPHICS_DEVICE_INVALID)
        }
    }
}

macro_rules! load_fn {
    ($glx:expr, $name:literal, $ty:ty) => {{
        // SAFETY: glXGetProcAddressARB takes a NUL-terminated name and returns a pointer
        // to the named GL entry point (or null), callable with the C signature we cast to.
        let p = unsafe { ($glx.glXGetProcAddressARB)(concat!($name, "\0").as_ptr()) };
        match p {
            // SAFETY: the pointer is the named GL function; its C signature is the type
            // the field is declared with.
            Some(f) => unsafe { std::mem::transmute::<unsafe extern "C" fn(), $ty>(f) },
            None => return Err(format!("GL has no {}", $name)),
        }
    }};
}

impl Gl {
    fn load() -> Result<Gl, String> {
        let glx = Glx::open().map_err(|e| format!("cannot load libGL.so.1 for GLX: {e}"))?;
        let f = Fns {
            gen_textures: load_fn!(glx, "glGenTextures", GenTextures),
            delete_textures: load_fn!(glx, "glDeleteTextures", DeleteTextures),
            bind_texture: load_fn!(glx, "glBindTexture", BindTexture),
            tex_parameteri: load_fn!(glx, "glTexParameteri", TexParameteri),
            tex_storage_2d: load_fn!(glx, "glTexStorage2D", TexStorage2D),
            tex_storage_3d: load_fn!(glx, "glTexStorage3D", TexStorage3D),
            get_integerv: load_fn!(glx, "glGetIntegerv", GetIntegerv),
            pixel_storei: load_fn!(glx, "glPixelStorei", PixelStorei),
            bind_buffer: load_fn!(glx, "glBindBuffer", BindBuffer),
            get_tex_image: load_fn!(glx, "glGetTexImage", GetTexImage),
        };
        Ok(Gl { glx, f })
    }

    /// Whether the binding's context is current on this thread.
    pub fn is_current(&self, b: &Binding) -> bool {
        // SAFETY: glXGetCurrentContext has no preconditions.
        let cur = unsafe { (self.glx.glXGetCurrentContext)() };
        !cur.is_null() && cur as usize == b.context
    }

    /// Runs `f` with the binding's context current, restoring the thread's previous
    /// context (or none) afterwards.
    fn with_context<R>(&self, b: &Binding, f: impl FnOnce(&Fns) -> R) -> XrRes<R> {
        if self.is_current(b) {
            return Ok(f(&self.f));
        }
        let g = &self.glx;
        // SAFETY: the glXGetCurrent* queries have no preconditions.
        let (prev_ctx, prev_dpy, prev_draw, prev_read) = unsafe {
            (
                (g.glXGetCurrentContext)(),
                (g.glXGetCurrentDisplay)(),
                (g.glXGetCurrentDrawable)(),
                (g.glXGetCurrentReadDrawable)(),
            )
        };
        let dpy = b.display as *mut x11_dl::xlib::Display;
        // SAFETY: the display, drawable and context are the app's live GLX objects from its
        // graphics binding (the spec requires them valid for the session's lifetime).
        let ok = unsafe {
            (g.glXMakeContextCurrent)(
                dpy,
                b.drawable,
                b.drawable,
                b.context as x11_dl::glx::GLXContext,
            )
        };
        if ok == 0 {
            eprintln!("screwsplit test runtime: cannot make the session's GLX context current");
            return Err(xr::Result::ERROR_RUNTIME_FAILURE);
        }
        let r = f(&self.f);
        // SAFETY: restores exactly what was current before (or releases the context on the
        // binding's display when nothing was).
        unsafe {
            if prev_ctx.is_null() {
                (g.glXMakeContextCurrent)(dpy, 0, 0, std::ptr::null_mut());
            } else {
                (g.glXMakeContextCurrent)(prev_dpy, prev_draw, prev_read, prev_ctx);
            }
        }
        Ok(r)
    }

    /// Makes `count` textures of the given format and size in the app's context.
    pub fn create_textures(
        &self,
        b: &Binding,
        target: u32,
        count: usize,
        levels: u32,
        internal_format: i64,
        width: u32,
        height: u32,
        layers: u32,
    ) -> XrRes<Vec<u32>> {
        self.with_context(b, |f| {
            let mut names = vec![0u32; count];
            let binding_query = if target == TEXTURE_2D_ARRAY {
                TEXTURE_BINDING_2D_ARRAY
            } else {
                TEXTURE_BINDING_2D
            };
            let filter = if format::is_depth(internal_format) {
                NEAREST
            } else {
                LINEAR
            };
            // SAFETY: a GL context is current (with_context); `names` holds `count`
            // elements; the sizes were checked against the runtime's limits; the app's
            // texture binding is saved and restored.
            unsafe {
                let mut prev = 0;
                (f.get_integerv)(binding_query, &mut prev);
                (f.gen_textures)(count as c_int, names.as_mut_ptr());
                for &t in &names {
                    (f.bind_texture)(target, t);
                    if target == TEXTURE_2D_ARRAY {
                        (f.tex_storage_3d)(
                            target,
                            levels as c_int,
                            internal_format as c_uint,
                            width as c_int,
                            height as c_int,
                            layers as c_int,
                        );
                    } else {
                        (f.tex_storage_2d)(
                            target,
                            levels as c_int,
                            internal_format as c_uint,
                            width as c_int,
                            height as c_int,
                        );
                    }
                    (f.tex_parameteri)(target, TEXTURE_MIN_FILTER, filter);
                    (f.tex_parameteri)(target, TEXTURE_MAG_FILTER, filter);
                    (f.tex_parameteri)(target, TEXTURE_WRAP_S, CLAMP_TO_EDGE);
                    (f.tex_parameteri)(target, TEXTURE_WRAP_T, CLAMP_TO_EDGE);
                    (f.tex_parameteri)(target, TEXTURE_MAX_LEVEL, levels as c_int - 1);
                }
                (f.bind_texture)(target, prev as c_uint);
            }
            names
        })
    }

    /// Deletes textures, but only when the binding's context is current on this thread:
    /// the app may already have destroyed its context (which frees them anyway), and
    /// making a dead context current would be an X error.
    pub fn delete_textures_if_current(&self, b: &Binding, names: &[u32]) {
        if names.is_empty() || !self.is_current(b) {
            return;
        }
        // SAFETY: the binding's context is current; `names` are textures made in it.
        unsafe { (self.f.delete_textures)(names.len() as c_int, names.as_ptr()) };
    }

    /// Reads one layer of a colour texture's level 0 (`width × height`, rows bottom-up).
    pub fn read_texture(
        &self,
        b: &Binding,
        target: u32,
        texture: u32,
        width: u32,
        height: u32,
        layers: u32,
        layer: u32,
        srgb: bool,
    ) -> XrRes<Pixels> {
        self.with_context(b, |f| {
            let texels = width as usize * height as usize;
            let all = texels * layers.max(1) as usize;
            let binding_query = if target == TEXTURE_2D_ARRAY {
                TEXTURE_BINDING_2D_ARRAY
            } else {
                TEXTURE_BINDING_2D
            };
            // SAFETY: a GL context is current; the buffer holds the whole level 0 (every
            // layer) in the requested format and type, with pack state set to tight rows and
            // no pack buffer; every piece of app state touched is saved and restored.
            unsafe {
                let mut saved = [0 as c_int; 8];
                let queries = [
                    binding_query,
                    PACK_ALIGNMENT,
                    PACK_ROW_LENGTH,
                    PACK_SKIP_ROWS,
                    PACK_SKIP_PIXELS,
                    PACK_IMAGE_HEIGHT,
                    PACK_SKIP_IMAGES,
                    PIXEL_PACK_BUFFER_BINDING,
                ];
                for (s, q) in saved.iter_mut().zip(queries) {
                    (f.get_integerv)(q, s);
                }
                (f.bind_buffer)(PIXEL_PACK_BUFFER, 0);
                (f.pixel_storei)(PACK_ALIGNMENT, 1);
                for q in [
                    PACK_ROW_LENGTH,
                    PACK_SKIP_ROWS,
                    PACK_SKIP_PIXELS,
                    PACK_IMAGE_HEIGHT,
                    PACK_SKIP_IMAGES,
                ] {
                    (f.pixel_storei)(q, 0);
                }
                (f.bind_texture)(target, texture);
                let layer_start = texels * 4 * layer as usize;
                let pixels = if srgb {
                    let mut buf = vec![0u8; all * 4];
                    (f.get_tex_image)(target, 0, RGBA, UNSIGNED_BYTE, buf.as_mut_ptr().cast());
                    Pixels::Srgb8(buf[layer_start..layer_start + texels * 4].to_vec())
                } else {
                    let mut buf = vec![0f32; all * 4];
                    (f.get_tex_image)(target, 0, RGBA, FLOAT, buf.as_mut_ptr().cast());
                    Pixels::Linear(buf[layer_start..layer_start + texels * 4].to_vec())
                };
                (f.bind_texture)(target, saved[0] as c_uint);
                for (i, q) in [
                    PACK_ALIGNMENT,
                    PACK_ROW_LENGTH,
                    PACK_SKIP_ROWS,
                    PACK_SKIP_PIXELS,
                    PACK_IMAGE_HEIGHT,
                    PACK_SKIP_IMAGES,
                ]
                .into_iter()
                .enumerate()
                {
                    (f.pixel_storei)(q, saved[i + 1]);
                }
                (f.bind_buffer)(PIXEL_PACK_BUFFER, saved[7] as c_uint);
                pixels
            }
        })
    }
}
