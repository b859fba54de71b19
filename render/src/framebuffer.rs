//! A framebuffer around a colour texture someone else made (an OpenXR swapchain image),
//! with a depth buffer of its own, to draw a scene into.

use glow::HasContext as _;
use three_d::RenderTarget;

use crate::renderer::{FrameSetup, Renderer};
use crate::scene::{Scene, View};

/// A framebuffer drawing into GL texture `texture` (`width` × `height`).
pub struct TextureTarget {
    fbo: glow::NativeFramebuffer,
    depth: glow::NativeRenderbuffer,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl TextureTarget {
    /// A framebuffer with texture name `texture` (a `GL_TEXTURE_2D` of the renderer's
    /// context) as its colour and a new 24-bit depth buffer. Errors when GL refuses it.
    #[allow(unsafe_code)]
    pub fn new(
        r: &Renderer,
        texture: u32,
        width: u32,
        height: u32,
    ) -> Result<TextureTarget, String> {
        let gl = r.context();
        let tex = std::num::NonZeroU32::new(texture)
            .map(glow::NativeTexture)
            .ok_or("the swapchain image is texture 0")?;
        // SAFETY: plain GL object creation and binding on the renderer's context, which is
        // current on this thread (the renderer's precondition); the texture is the caller's
        // and outlives this target.
        unsafe {
            let fbo = gl.create_framebuffer()?;
            let depth = gl.create_renderbuffer()?;
            gl.bind_renderbuffer(glow::RENDERBUFFER, Some(depth));
            gl.renderbuffer_storage(
                glow::RENDERBUFFER,
                glow::DEPTH_COMPONENT24,
                width as i32,
                height as i32,
            );
            gl.bind_framebuffer(glow::FRAMEBUFFER, Some(fbo));
            gl.framebuffer_texture_2d(
                glow::FRAMEBUFFER,
                glow::COLOR_ATTACHMENT0,
                glow::TEXTURE_2D,
                Some(tex),
                0,
            );
            gl.framebuffer_renderbuffer(
                glow::FRAMEBUFFER,
                glow::DEPTH_ATTACHMENT,
                glow::RENDERBUFFER,
                Some(depth),
            );
            let status = gl.check_framebuffer_status(glow::FRAMEBUFFER);
            gl.bind_framebuffer(glow::FRAMEBUFFER, None);
            if status != glow::FRAMEBUFFER_COMPLETE {
                gl.delete_framebuffer(fbo);
                gl.delete_renderbuffer(depth);
                return Err(format!(
                    "the swapchain image cannot be drawn into (framebuffer status {status:#x})"
                ));
            }
            Ok(TextureTarget {
                fbo,
                depth,
                width,
                height,
            })
        }
    }

    /// Draws `scene` seen by `view` into the texture, cleared to `setup`'s colour.
    pub fn draw(&self, r: &mut Renderer, scene: &Scene, view: &View, setup: &FrameSetup) {
        let ctx = r.context().clone();
        let target = RenderTarget::from_framebuffer(&ctx, self.width, self.height, self.fbo);
        r.render(scene, view, &target, setup);
        let _ = target.into_framebuffer();
    }

    /// Frees the framebuffer and the depth buffer (not the texture).
    #[allow(unsafe_code)]
    pub fn delete(self, r: &Renderer) {
        let gl = r.context();
        // SAFETY: these objects were made on this context and are no longer bound.
        unsafe {
            gl.delete_framebuffer(self.fbo);
            gl.delete_renderbuffer(self.depth);
        }
    }
}
