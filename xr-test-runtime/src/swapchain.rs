//! Swapchains: GL textures in the app's context, and the acquire / wait / release order.

use openxr_sys as xr;
use openxr_sys::Handle;

use crate::config::MAX_IMAGE_SIZE;
use crate::ffi::{check_type, guard, in_ref, out_mut, two_call, two_call_with, XrRes};
use crate::gl::{self, format, Binding};
use crate::state::{self, Kind, Runtime, Swapchain};

/// Images per swapchain (a static swapchain has one).
pub const IMAGES: usize = 3;

pub(crate) extern "system" fn enumerate_swapchain_formats(
    session: xr::Session,
    cap: u32,
    count: *mut u32,
    out: *mut i64,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        let settings = crate::session::settings_of(&rt, session)?;
        // SAFETY: the app's count and array pointers.
        unsafe { two_call(cap, count, out, &format::offered(settings.srgb_only)) }
    })
}

pub(crate) extern "system" fn create_swapchain(
    session: xr::Session,
    info: *const xr::SwapchainCreateInfo,
    out: *mut xr::Swapchain,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let settings = crate::session::settings_of(&rt, session)?;
        let s = rt.session(session)?;
        // SAFETY: the app's create info and output pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::SWAPCHAIN_CREATE_INFO)?;
        if info
            .create_flags
            .contains(xr::SwapchainCreateFlags::PROTECTED_CONTENT)
        {
            return Err(xr::Result::ERROR_FEATURE_UNSUPPORTED);
        }
        if !format::offered(settings.srgb_only).contains(&info.format) {
            return Err(xr::Result::ERROR_SWAPCHAIN_FORMAT_UNSUPPORTED);
        }
        let (w, h) = (info.width, info.height);
        if w == 0 || h == 0 || info.array_size == 0 || info.mip_count == 0 || info.sample_count == 0
        {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        if w > MAX_IMAGE_SIZE || h > MAX_IMAGE_SIZE || info.array_size > 64 {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let max_levels = 32 - w.max(h).leading_zeros();
        if info.mip_count > max_levels {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        match info.face_count {
            1 => {}
            6 => return Err(xr::Result::ERROR_FEATURE_UNSUPPORTED),
            _ => return Err(xr::Result::ERROR_VALIDATION_FAILURE),
        }
        if info.sample_count != 1 {
            return Err(xr::Result::ERROR_FEATURE_UNSUPPORTED);
        }
        let is_static = info
            .create_flags
            .contains(xr::SwapchainCreateFlags::STATIC_IMAGE);
        let n = if is_static { 1 } else { IMAGES };
        let target = if info.array_size > 1 {
            gl::TEXTURE_2D_ARRAY
        } else {
            gl::TEXTURE_2D
        };
        let textures = gl::gl()?.create_textures(
            &s.binding,
            target,
            n,
            info.mip_count,
            info.format,
            w,
            h,
            info.array_size,
        )?;
        let handle = rt.new_handle(Kind::Swapchain);
        rt.swapchains.insert(
            handle,
            Swapchain {
                session: session.into_raw(),
                format: info.format,
                width: w,
                height: h,
                array_size: info.array_size,
                is_static,
                textures,
                target,
                next_acquire: 0,
                acquired: Default::default(),
                waited: None,
                last_released: None,
                static_acquired: false,
            },
        );
        *out = xr::Swapchain::from_raw(handle);
        Ok(xr::Result::SUCCESS)
    })
}

/// Deletes a swapchain's textures when the session's context is current (see
/// [`gl::Gl::delete_textures_if_current`]).
pub(crate) fn delete_textures(binding: &Binding, sc: &Swapchain) {
    if let Ok(g) = gl::gl() {
        g.delete_textures_if_current(binding, &sc.textures);
    }
}

pub(crate) extern "system" fn destroy_swapchain(swapchain: xr::Swapchain) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let sc = rt
            .swapchains
            .remove(&swapchain.into_raw())
            .ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        if let Some(s) = rt.sessions.get(&sc.session) {
            delete_textures(&s.binding, &sc);
        }
        Ok(xr::Result::SUCCESS)
    })
}

fn swapchain_mut(rt: &mut Runtime, h: xr::Swapchain) -> XrRes<&mut Swapchain> {
    rt.swapchains
        .get_mut(&h.into_raw())
        .ok_or(xr::Result::ERROR_HANDLE_INVALID)
}

pub(crate) extern "system" fn enumerate_swapchain_images(
    swapchain: xr::Swapchain,
    cap: u32,
    count: *mut u32,
    images: *mut xr::SwapchainImageBaseHeader,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let sc = swapchain_mut(&mut rt, swapchain)?;
        let names = sc.textures.clone();
        let out = images as *mut xr::SwapchainImageOpenGLKHR;
        // SAFETY: for an OpenGL session the app's array holds `cap`
        // XrSwapchainImageOpenGLKHR structs (checked by their type field).
        unsafe {
            two_call_with(cap, count, out, names.len(), |img, i| {
                let img = &mut *img;
                check_type(img.ty, xr::StructureType::SWAPCHAIN_IMAGE_OPENGL_KHR)?;
                img.image = names[i];
                Ok(())
            })
        }
    })
}

pub(crate) extern "system" fn acquire_swapchain_image(
    swapchain: xr::Swapchain,
    info: *const xr::SwapchainImageAcquireInfo,
    index: *mut u32,
) -> xr::Result {
    guard(|| {
        // SAFETY: the acquire info is optional; the index output is required.
        let (info, index) = unsafe { (info.as_ref(), out_mut(index)?) };
        if let Some(info) = info {
            check_type(info.ty, xr::StructureType::SWAPCHAIN_IMAGE_ACQUIRE_INFO)?;
        }
        let mut rt = state::lock();
        let sc = swapchain_mut(&mut rt, swapchain)?;
        if sc.is_static && sc.static_acquired {
            return Err(xr::Result::ERROR_CALL_ORDER_INVALID);
        }
        let outstanding = sc.acquired.len() + usize::from(sc.waited.is_some());
        if outstanding >= sc.textures.len() {
            return Err(xr::Result::ERROR_CALL_ORDER_INVALID);
        }
        let i = sc.next_acquire;
        sc.next_acquire = (i + 1) % sc.textures.len();
        sc.acquired.push_back(i);
        sc.static_acquired = true;
        *index = i as u32;
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn wait_swapchain_image(
    swapchain: xr::Swapchain,
    info: *const xr::SwapchainImageWaitInfo,
) -> xr::Result {
    guard(|| {
        // SAFETY: the app's wait info.
        let info = unsafe { in_ref(info)? };
        check_type(info.ty, xr::StructureType::SWAPCHAIN_IMAGE_WAIT_INFO)?;
        let mut rt = state::lock();
        let sc = swapchain_mut(&mut rt, swapchain)?;
        if sc.waited.is_some() {
            return Err(xr::Result::ERROR_CALL_ORDER_INVALID);
        }
        let Some(i) = sc.acquired.pop_front() else {
            return Err(xr::Result::ERROR_CALL_ORDER_INVALID);
        };
        // The image is the app's as soon as it is acquired: nothing to wait for.
        sc.waited = Some(i);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn release_swapchain_image(
    swapchain: xr::Swapchain,
    info: *const xr::SwapchainImageReleaseInfo,
) -> xr::Result {
    guard(|| {
        // SAFETY: the release info is optional.
        if let Some(info) = unsafe { info.as_ref() } {
            check_type(info.ty, xr::StructureType::SWAPCHAIN_IMAGE_RELEASE_INFO)?;
        }
        let mut rt = state::lock();
        let sc = swapchain_mut(&mut rt, swapchain)?;
        let Some(i) = sc.waited.take() else {
            return Err(xr::Result::ERROR_CALL_ORDER_INVALID);
        };
        sc.last_released = Some(i);
        Ok(xr::Result::SUCCESS)
    })
}
