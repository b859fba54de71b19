//! Instance, system, view configurations, events, strings and paths.

use std::ffi::c_char;
use std::sync::Arc;

use openxr_sys as xr;
use openxr_sys::Handle;

use crate::capture::PendingPng;
use crate::config::Settings;
use crate::ffi::{
    check_type, copy_str, cstr, fixed_str, guard, in_ref, out_mut, two_call, two_call_str,
    two_call_with,
};
use crate::state::{self, Event, Instance, Kind, SYSTEM_ID};
use crate::trace::Trace;

/// The one extension (and the version of it the runtime implements).
pub(crate) const EXTENSIONS: &[(&str, u32)] = &[("XR_KHR_opengl_enable", 10)];

/// What `xrGetInstanceProperties` reports.
pub const RUNTIME_NAME: &str = "screwsplit test runtime";

pub(crate) const MAX_LAYERS: u32 = 16;

pub(crate) extern "system" fn enumerate_api_layer_properties(
    cap: u32,
    count: *mut u32,
    props: *mut xr::ApiLayerProperties,
) -> xr::Result {
    // SAFETY: the app's count and array pointers (checked for null by two_call_with).
    guard(|| unsafe { two_call_with(cap, count, props, 0, |_, _| Ok(())) })
}

pub(crate) extern "system" fn enumerate_instance_extension_properties(
    layer_name: *const c_char,
    cap: u32,
    count: *mut u32,
    props: *mut xr::ExtensionProperties,
) -> xr::Result {
    guard(|| {
        if !layer_name.is_null() {
            return Err(xr::Result::ERROR_API_LAYER_NOT_PRESENT);
        }
        // SAFETY: the app's count and array pointers, `cap` elements long.
        unsafe {
            two_call_with(cap, count, props, EXTENSIONS.len(), |p, i| {
                let p = &mut *p;
                check_type(p.ty, xr::StructureType::EXTENSION_PROPERTIES)?;
                copy_str(&mut p.extension_name, EXTENSIONS[i].0);
                p.extension_version = EXTENSIONS[i].1;
                Ok(())
            })
        }
    })
}

pub(crate) extern "system" fn create_instance(
    info: *const xr::InstanceCreateInfo,
    out: *mut xr::Instance,
) -> xr::Result {
    guard(|| {
        // SAFETY: the app's create info and output handle pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::INSTANCE_CREATE_INFO)?;
        let v = info.application_info.api_version;
        if v.major() != 1 || v.minor() != 0 {
            return Err(xr::Result::ERROR_API_VERSION_UNSUPPORTED);
        }
        match fixed_str(&info.application_info.application_name) {
            Some(n) if !n.is_empty() => {}
            _ => return Err(xr::Result::ERROR_NAME_INVALID),
        }
        if info.enabled_extension_count > 0 && info.enabled_extension_names.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let mut opengl_enabled = false;
        for i in 0..info.enabled_extension_count as usize {
            // SAFETY: the app's array of `enabled_extension_count` string pointers.
            let name = unsafe { cstr(*info.enabled_extension_names.add(i))? };
            if !EXTENSIONS.iter().any(|(e, _)| *e == name) {
                return Err(xr::Result::ERROR_EXTENSION_NOT_PRESENT);
            }
            opengl_enabled |= name == "XR_KHR_opengl_enable";
        }
        let settings = Settings::from_env().map_err(|e| {
            eprintln!("screwsplit test runtime: {e}");
            xr::Result::ERROR_RUNTIME_FAILURE
        })?;
        let trace = match &settings.trace {
            Some(p) => Trace::load(p).map_err(|e| {
                eprintln!("screwsplit test runtime: {e}");
                xr::Result::ERROR_RUNTIME_FAILURE
            })?,
            None => Trace::default(),
        };
        let mut rt = state::lock();
        let h = rt.new_handle(Kind::Instance);
        rt.instances.insert(
            h,
            Instance {
                settings: Arc::new(settings),
                trace: Arc::new(trace),
                opengl_enabled,
                paths: Default::default(),
                events: Default::default(),
                gl_requirements_queried: false,
                suggested: Default::default(),
                any_attached: false,
            },
        );
        *out = xr::Instance::from_raw(h);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn destroy_instance(instance: xr::Instance) -> xr::Result {
    guard(|| {
        let pngs: Vec<PendingPng>;
        {
            let mut rt = state::lock();
            rt.instance(instance)?;
            let h = instance.into_raw();
            let sessions: Vec<u64> = rt
                .sessions
                .iter()
                .filter(|(_, s)| s.instance == h)
                .map(|(k, _)| *k)
                .collect();
            let mut out = Vec::new();
            for s in sessions {
                if let Some(mut s) = rt.destroy_session(s) {
                    out.extend(s.capture.take_last());
                }
            }
            pngs = out;
            rt.actions.retain(|_, a| a.instance != h);
            rt.action_sets.retain(|_, a| a.instance != h);
            rt.instances.remove(&h);
        }
        pngs.into_iter().for_each(PendingPng::write);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn get_instance_properties(
    instance: xr::Instance,
    props: *mut xr::InstanceProperties,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        rt.instance(instance)?;
        // SAFETY: the app's output struct.
        let p = unsafe { out_mut(props)? };
        check_type(p.ty, xr::StructureType::INSTANCE_PROPERTIES)?;
        p.runtime_version = xr::Version::new(0, 1, 0);
        copy_str(&mut p.runtime_name, RUNTIME_NAME);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn poll_event(
    instance: xr::Instance,
    buffer: *mut xr::EventDataBuffer,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        rt.instance(instance)?;
        // SAFETY: the app's event buffer (an XrEventDataBuffer, 4016 bytes).
        let buf = unsafe { out_mut(buffer)? };
        check_type(buf.ty, xr::StructureType::EVENT_DATA_BUFFER)?;
        crate::session::check_end_file(&mut rt, instance.into_raw());
        let Some(ev) = rt.instance_mut(instance)?.events.pop_front() else {
            return Ok(xr::Result::EVENT_UNAVAILABLE);
        };
        let p = buf as *mut xr::EventDataBuffer;
        // SAFETY: both event structs are smaller than XrEventDataBuffer and share its
        // alignment; the buffer is the app's, writable.
        unsafe {
            match ev {
                Event::State {
                    session,
                    state,
                    time,
                } => p.cast::<xr::EventDataSessionStateChanged>().write(
                    xr::EventDataSessionStateChanged {
                        ty: xr::StructureType::EVENT_DATA_SESSION_STATE_CHANGED,
                        next: std::ptr::null(),
                        session: xr::Session::from_raw(session),
                        state,
                        time: xr::Time::from_nanos(time),
                    },
                ),
                Event::ProfileChanged { session } => p
                    .cast::<xr::EventDataInteractionProfileChanged>()
                    .write(xr::EventDataInteractionProfileChanged {
                        ty: xr::StructureType::EVENT_DATA_INTERACTION_PROFILE_CHANGED,
                        next: std::ptr::null(),
                        session: xr::Session::from_raw(session),
                    }),
            }
        }
        Ok(xr::Result::SUCCESS)
    })
}

/// `XR_` + the enumerant's name, when `name` is one (openxr-sys's `Debug` gives the name
/// without the prefix, or a description for unknown values).
fn enum_name(debug: String) -> Option<String> {
    let ok = !debug.is_empty()
        && debug
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_');
    ok.then_some(debug)
}

pub(crate) extern "system" fn result_to_string(
    instance: xr::Instance,
    value: xr::Result,
    buffer: *mut c_char,
) -> xr::Result {
    guard(|| {
        state::lock().instance(instance)?;
        if buffer.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let s = match enum_name(format!("{value:?}")) {
            Some(n) => format!("XR_{n}"),
            None if value.into_raw() >= 0 => format!("XR_UNKNOWN_SUCCESS_{}", value.into_raw()),
            None => format!("XR_UNKNOWN_FAILURE_{}", value.into_raw()),
        };
        // SAFETY: the spec's buffer is XR_MAX_RESULT_STRING_SIZE characters.
        let dst = unsafe { std::slice::from_raw_parts_mut(buffer, xr::MAX_RESULT_STRING_SIZE) };
        copy_str(dst, &s);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn structure_type_to_string(
    instance: xr::Instance,
    value: xr::StructureType,
    buffer: *mut c_char,
) -> xr::Result {
    guard(|| {
        state::lock().instance(instance)?;
        if buffer.is_null() {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let s = match enum_name(format!("{value:?}")) {
            Some(n) => format!("XR_TYPE_{n}"),
            None => format!("XR_UNKNOWN_STRUCTURE_TYPE_{}", value.into_raw()),
        };
        // SAFETY: the spec's buffer is XR_MAX_STRUCTURE_NAME_SIZE characters.
        let dst = unsafe { std::slice::from_raw_parts_mut(buffer, xr::MAX_STRUCTURE_NAME_SIZE) };
        copy_str(dst, &s);
        Ok(xr::Result::SUCCESS)
    })
}

/// Checks an instance handle and the system id.
fn check_system(instance: xr::Instance, system: xr::SystemId) -> Result<Arc<Settings>, xr::Result> {
    let rt = state::lock();
    let i = rt.instance(instance)?;
    if system.into_raw() != SYSTEM_ID {
        return Err(xr::Result::ERROR_SYSTEM_INVALID);
    }
    Ok(i.settings.clone())
}

pub(crate) extern "system" fn get_system(
    instance: xr::Instance,
    info: *const xr::SystemGetInfo,
    out: *mut xr::SystemId,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        let i = rt.instance(instance)?;
        // SAFETY: the app's get info and output pointers.
        let (info, out) = unsafe { (in_ref(info)?, out_mut(out)?) };
        check_type(info.ty, xr::StructureType::SYSTEM_GET_INFO)?;
        match info.form_factor {
            xr::FormFactor::HEAD_MOUNTED_DISPLAY => {}
            xr::FormFactor::HANDHELD_DISPLAY => {
                return Err(xr::Result::ERROR_FORM_FACTOR_UNSUPPORTED)
            }
            _ => return Err(xr::Result::ERROR_VALIDATION_FAILURE),
        }
        if i.settings.form_factor_unavailable {
            return Err(xr::Result::ERROR_FORM_FACTOR_UNAVAILABLE);
        }
        *out = xr::SystemId::from_raw(SYSTEM_ID);
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn get_system_properties(
    instance: xr::Instance,
    system: xr::SystemId,
    props: *mut xr::SystemProperties,
) -> xr::Result {
    guard(|| {
        check_system(instance, system)?;
        // SAFETY: the app's output struct.
        let p = unsafe { out_mut(props)? };
        check_type(p.ty, xr::StructureType::SYSTEM_PROPERTIES)?;
        p.system_id = system;
        p.vendor_id = 0;
        copy_str(&mut p.system_name, "screwsplit simulated headset");
        p.graphics_properties = xr::SystemGraphicsProperties {
            max_swapchain_image_height: crate::config::MAX_IMAGE_SIZE,
            max_swapchain_image_width: crate::config::MAX_IMAGE_SIZE,
            max_layer_count: MAX_LAYERS,
        };
        p.tracking_properties = xr::SystemTrackingProperties {
            orientation_tracking: xr::TRUE,
            position_tracking: xr::TRUE,
        };
        Ok(xr::Result::SUCCESS)
    })
}

fn check_view_config(ty: xr::ViewConfigurationType) -> Result<(), xr::Result> {
    match ty {
        xr::ViewConfigurationType::PRIMARY_STEREO => Ok(()),
        xr::ViewConfigurationType::PRIMARY_MONO => {
            Err(xr::Result::ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED)
        }
        _ => Err(xr::Result::ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED),
    }
}

pub(crate) extern "system" fn enumerate_view_configurations(
    instance: xr::Instance,
    system: xr::SystemId,
    cap: u32,
    count: *mut u32,
    out: *mut xr::ViewConfigurationType,
) -> xr::Result {
    guard(|| {
        check_system(instance, system)?;
        // SAFETY: the app's count and array pointers.
        unsafe {
            two_call(
                cap,
                count,
                out,
                &[xr::ViewConfigurationType::PRIMARY_STEREO],
            )
        }
    })
}

pub(crate) extern "system" fn get_view_configuration_properties(
    instance: xr::Instance,
    system: xr::SystemId,
    ty: xr::ViewConfigurationType,
    props: *mut xr::ViewConfigurationProperties,
) -> xr::Result {
    guard(|| {
        check_system(instance, system)?;
        check_view_config(ty)?;
        // SAFETY: the app's output struct.
        let p = unsafe { out_mut(props)? };
        check_type(p.ty, xr::StructureType::VIEW_CONFIGURATION_PROPERTIES)?;
        p.view_configuration_type = ty;
        p.fov_mutable = xr::TRUE;
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn enumerate_view_configuration_views(
    instance: xr::Instance,
    system: xr::SystemId,
    ty: xr::ViewConfigurationType,
    cap: u32,
    count: *mut u32,
    views: *mut xr::ViewConfigurationView,
) -> xr::Result {
    guard(|| {
        let settings = check_system(instance, system)?;
        check_view_config(ty)?;
        let [w, h] = settings.eye_size;
        // SAFETY: the app's count and array pointers, `cap` elements long.
        unsafe {
            two_call_with(cap, count, views, 2, |v, _| {
                let v = &mut *v;
                check_type(v.ty, xr::StructureType::VIEW_CONFIGURATION_VIEW)?;
                v.recommended_image_rect_width = w;
                v.recommended_image_rect_height = h;
                v.max_image_rect_width = crate::config::MAX_IMAGE_SIZE;
                v.max_image_rect_height = crate::config::MAX_IMAGE_SIZE;
                v.recommended_swapchain_sample_count = 1;
                v.max_swapchain_sample_count = 1;
                Ok(())
            })
        }
    })
}

pub(crate) extern "system" fn enumerate_environment_blend_modes(
    instance: xr::Instance,
    system: xr::SystemId,
    ty: xr::ViewConfigurationType,
    cap: u32,
    count: *mut u32,
    out: *mut xr::EnvironmentBlendMode,
) -> xr::Result {
    guard(|| {
        check_system(instance, system)?;
        check_view_config(ty)?;
        // SAFETY: the app's count and array pointers.
        unsafe { two_call(cap, count, out, &[xr::EnvironmentBlendMode::OPAQUE]) }
    })
}

pub(crate) extern "system" fn get_opengl_graphics_requirements(
    instance: xr::Instance,
    system: xr::SystemId,
    reqs: *mut xr::GraphicsRequirementsOpenGLKHR,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let i = rt.instance_mut(instance)?;
        if system.into_raw() != SYSTEM_ID {
            return Err(xr::Result::ERROR_SYSTEM_INVALID);
        }
        // SAFETY: the app's output struct.
        let r = unsafe { out_mut(reqs)? };
        check_type(r.ty, xr::StructureType::GRAPHICS_REQUIREMENTS_OPENGL_KHR)?;
        r.min_api_version_supported = xr::Version::new(3, 3, 0);
        r.max_api_version_supported = xr::Version::new(4, 6, 0);
        i.gl_requirements_queried = true;
        Ok(xr::Result::SUCCESS)
    })
}

/// Whether `s` is a well-formed OpenXR path: `/`-separated components of lower-case
/// letters, digits, `-`, `_` and `.`, none empty or made only of dots.
pub(crate) fn well_formed_path(s: &str) -> bool {
    if s.len() >= xr::MAX_PATH_LENGTH || !s.starts_with('/') || s.ends_with('/') {
        return false;
    }
    s[1..].split('/').all(|c| {
        !c.is_empty()
            && !c.bytes().all(|b| b == b'.')
            && c.bytes().all(|b| {
                b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_' || b == b'.'
            })
    })
}

pub(crate) extern "system" fn string_to_path(
    instance: xr::Instance,
    s: *const c_char,
    out: *mut xr::Path,
) -> xr::Result {
    guard(|| {
        let mut rt = state::lock();
        let i = rt.instance_mut(instance)?;
        // SAFETY: the app's NUL-terminated string and output pointer.
        let (s, out) = unsafe { (cstr(s)?, out_mut(out)?) };
        if !well_formed_path(s) {
            return Err(xr::Result::ERROR_PATH_FORMAT_INVALID);
        }
        *out = xr::Path::from_raw(i.paths.intern(s));
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) extern "system" fn path_to_string(
    instance: xr::Instance,
    path: xr::Path,
    cap: u32,
    count: *mut u32,
    buf: *mut c_char,
) -> xr::Result {
    guard(|| {
        let rt = state::lock();
        let i = rt.instance(instance)?;
        let s = i
            .paths
            .get(path.into_raw())
            .ok_or(xr::Result::ERROR_PATH_INVALID)?;
        // SAFETY: the app's count and `cap`-byte buffer.
        unsafe { two_call_str(cap, count, buf, s) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_syntax() {
        for ok in [
            "/user/hand/left",
            "/interaction_profiles/khr/simple_controller",
            "/a.b/c-d_e/9",
        ] {
            assert!(well_formed_path(ok), "{ok}");
        }
        for bad in [
            "", "/", "user", "/user/", "/User", "/a//b", "/a/../b", "/a/./b", "/a b",
        ] {
            assert!(!well_formed_path(bad), "{bad}");
        }
        assert!(!well_formed_path(&format!("/{}", "a".repeat(300))));
    }

    #[test]
    fn enum_names() {
        assert_eq!(
            enum_name(format!("{:?}", xr::Result::ERROR_HANDLE_INVALID)).as_deref(),
            Some("ERROR_HANDLE_INVALID")
        );
        assert_eq!(
            enum_name(format!("{:?}", xr::Result::from_raw(-987654))),
            None
        );
        assert_eq!(
            enum_name(format!("{:?}", xr::StructureType::SESSION_CREATE_INFO)).as_deref(),
            Some("SESSION_CREATE_INFO")
        );
    }
}
