//! A simulated OpenXR 1.0 runtime for screwsplit's tests (no headset exists on CI).
//!
//! The `cdylib` (`libscrewsplit_xr_test_runtime.so`) is loaded by the real Khronos loader
//! through a runtime manifest named by `XR_RUNTIME_JSON`; the `rlib` gives tests the
//! helpers to find that library ([`find_built_library`]), write its manifest
//! ([`write_manifest`]) and its settings ([`Settings`], [`write_settings`]).
//!
//! It is a faithful, small runtime, not one tuned to screwsplit: Khronos's `hello_xr -g
//! OpenGL` runs on it, and the core validation layer reports nothing for a correct app.
//!
//! The crate's README.md has the details; in short:
//!
//! # What it implements
//! - Loader negotiation only (`xrNegotiateLoaderRuntimeInterface`, interface 1, API 1.0);
//!   `xrGetInstanceProcAddr` is handed out through negotiation, never exported.
//! - Every OpenXR 1.0 core function, and `XR_KHR_opengl_enable` with the Xlib binding
//!   (`xrGetOpenGLGraphicsRequirementsKHR` must be called before `xrCreateSession`, as
//!   the spec says).
//! - One head-mounted system, `PRIMARY_STEREO` (two views), `OPAQUE` blending, reference
//!   spaces VIEW, LOCAL and STAGE (1.6 m below LOCAL, 3 m × 3 m bounds).
//! - The session lifecycle with state events: IDLE → READY on creation; SYNCHRONIZED at the
//!   first `xrWaitFrame` after `xrBeginSession`; VISIBLE → FOCUSED after the first
//!   `xrEndFrame`; VISIBLE → SYNCHRONIZED → STOPPING when the runtime ends the session
//!   (`end_after_frames`, `end_file`) or the app calls `xrRequestExitSession`; IDLE →
//!   EXITING after `xrEndSession`. Wrong-state calls get the spec's errors.
//! - `xrWaitFrame` sleeps to the next display-period boundary (CLOCK_MONOTONIC, `XrTime`
//!   in ns) and predicts display one period later.
//! - Swapchains are GL textures made in the app's context (3 images; 1 for static ones).
//!   Formats: `GL_SRGB8_ALPHA8`, `GL_SRGB8`, then (unless `srgb_only`) `GL_RGBA8`,
//!   `GL_RGB10_A2`, `GL_RGBA16F`, then depth formats.
//! - Views, controller poses and inputs from a [`trace::Trace`]; interaction profiles
//!   `khr/simple_controller` (the default "controllers in use"), `oculus/touch_controller`,
//!   `valve/index_controller`, `htc/vive_controller`, `microsoft/motion_controller`.
//! - Each frame's projection views can be read back and written as PNG, with a JSON-lines
//!   frames log (see Output below).
//!
//! # Settings
//! One JSON file named by `SCREWSPLIT_XR_RUNTIME_CONFIG` (unset: all defaults); every
//! field optional, unknown fields an error. See [`Settings`] for each field:
//!
//! ```json
//! { "period_ms": 11.111, "eye_size": [640, 480], "ipd_m": 0.063,
//!   "fov": {"left": [-0.785, 0.785, 0.785, -0.785], "right": [-0.785, 0.785, 0.785, -0.785]},
//!   "srgb_only": false, "profile": "khr/simple_controller",
//!   "form_factor_unavailable": false, "refuse_session": false,
//!   "end_after_frames": null, "end_file": null,
//!   "out_dir": null, "write_every": 0, "write_frames": [], "write_last": false,
//!   "trace": null }
//! ```
//!
//! # Input
//! The trace's hand fields feed the profile's components: `trigger` → `trigger/value`,
//! `select/click` and `trigger/click` (> 0.5); `squeeze` → `squeeze/value`,
//! `squeeze/force`, `squeeze/click` (> 0.5); `thumbstick` → `thumbstick` and `trackpad`
//! (and their `x`, `y`); `menu` → `menu/click`; `grip` / `aim` → `grip/pose` /
//! `aim/pose`. Other buttons read as released. An action bound to several sources reports
//! the strongest (OR for booleans). The current interaction profile (after
//! `xrAttachSessionActionSets`, announced with `XrEventDataInteractionProfileChanged`) is
//! the `profile` setting when the app suggested bindings for it, else none, and then
//! nothing is active. Actions are active only for bound sources on an active hand while
//! the session is FOCUSED.
//!
//! # Output
//! With `out_dir` set: `frames.jsonl` gets one line per `xrEndFrame`: `session`, `frame`
//! (index), `predicted_display_time_ns` (from `xrWaitFrame`), `display_time_ns` (the
//! app's), `submit_time_ns` (runtime clock), `submit_unix_ns` (wall clock), `layers`
//! (types) and `views` (`format`, `format_name`, `srgb`, `rect`, `image_index`, `png`);
//! `events.jsonl` one line per state change. Frames selected by `write_every`,
//! `write_frames` get `frame-<5-digit index>-view<i>.png`; `write_last` writes
//! `last-view<i>.png` when the session ends. A PNG shows what the headset would: sRGB
//! images' bytes as stored, linear images sRGB-encoded.

use std::path::{Path, PathBuf};

use openxr_sys as xr;

mod capture;
mod config;
mod dispatch;
mod ffi;
mod gl;
mod input;
mod instance;
mod math;
mod session;
mod space;
mod state;
mod swapchain;
pub mod trace;

pub use config::{Fov, FovAngles, Settings, CONFIG_ENV, MAX_IMAGE_SIZE, OFFERED_PROFILES};
pub use instance::RUNTIME_NAME;
pub use space::{STAGE_BOUNDS_M, STAGE_HEIGHT_M};

/// The file name of the built runtime library.
pub const LIBRARY_FILE_NAME: &str = "libscrewsplit_xr_test_runtime.so";

/// The loader's negotiation entry point: the only symbol the runtime exports.
///
/// # Safety
/// Called by the OpenXR loader with pointers to its negotiation structs (null or valid).
#[no_mangle]
pub unsafe extern "system" fn xrNegotiateLoaderRuntimeInterface(
    loader_info: *const xr::NegotiateLoaderInfo,
    runtime_request: *mut xr::NegotiateRuntimeRequest,
) -> xr::Result {
    ffi::guard(|| {
        // SAFETY: the loader's structs, null or valid per this function's contract.
        let (info, req) = unsafe { (loader_info.as_ref(), runtime_request.as_mut()) };
        let (Some(info), Some(req)) = (info, req) else {
            return Err(xr::Result::ERROR_INITIALIZATION_FAILED);
        };
        let ok_info = info.struct_type == xr::NegotiateLoaderInfo::TYPE
            && info.struct_version == xr::NegotiateLoaderInfo::VERSION
            && info.struct_size == std::mem::size_of::<xr::NegotiateLoaderInfo>()
            && info.min_interface_version <= 1
            && info.max_interface_version >= 1
            && info.min_api_version.major() <= 1
            && info.max_api_version.major() >= 1;
        let ok_req = req.struct_type == xr::NegotiateRuntimeRequest::TYPE
            && req.struct_version == xr::NegotiateRuntimeRequest::VERSION
            && req.struct_size == std::mem::size_of::<xr::NegotiateRuntimeRequest>();
        if !ok_info || !ok_req {
            return Err(xr::Result::ERROR_INITIALIZATION_FAILED);
        }
        req.runtime_interface_version = 1;
        req.runtime_api_version = xr::Version::new(1, 0, 0);
        req.get_instance_proc_addr = Some(dispatch::get_instance_proc_addr);
        Ok(xr::Result::SUCCESS)
    })
}

/// The runtime manifest (JSON) for the library at `lib_path`.
pub fn manifest_json(lib_path: &Path) -> String {
    let v = serde_json::json!({
        "file_format_version": "1.0.0",
        "runtime": {
            "name": RUNTIME_NAME,
            "library_path": lib_path.to_string_lossy(),
        }
    });
    format!("{v:#}\n")
}

/// Writes the runtime manifest for the library at `lib_path` (made absolute) to
/// `out_path`; point `XR_RUNTIME_JSON` at `out_path`.
pub fn write_manifest(lib_path: &Path, out_path: &Path) -> std::io::Result<()> {
    let abs = std::path::absolute(lib_path)?;
    std::fs::write(out_path, manifest_json(&abs))
}

/// Writes a settings file; point `SCREWSPLIT_XR_RUNTIME_CONFIG` at `out_path`.
pub fn write_settings(settings: &Settings, out_path: &Path) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(settings).map_err(std::io::Error::other)?;
    std::fs::write(out_path, text)
}

/// Finds the built runtime library for a test: `SCREWSPLIT_XR_RUNTIME_LIB` if set, else
/// the newest `libscrewsplit_xr_test_runtime.so` in the running executable's folder or its
/// parent (a test binary is in `target/<profile>/deps/`; cargo builds the library there
/// whenever it builds this crate, and copies it to `target/<profile>/` when it is built
/// as a root crate).
pub fn find_built_library() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SCREWSPLIT_XR_RUNTIME_LIB") {
        return Some(PathBuf::from(p));
    }
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?;
    let candidates = [
        dir.join(LIBRARY_FILE_NAME),
        dir.parent()?.join(LIBRARY_FILE_NAME),
        dir.join("deps").join(LIBRARY_FILE_NAME),
    ];
    candidates
        .into_iter()
        .filter_map(|p| {
            let t = std::fs::metadata(&p).ok()?.modified().ok()?;
            Some((t, p))
        })
        .max_by_key(|(t, _)| *t)
        .map(|(_, p)| p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manifest_names_the_library() {
        let m: serde_json::Value =
            serde_json::from_str(&manifest_json(Path::new("/x/libfoo.so"))).unwrap();
        assert_eq!(m["file_format_version"], "1.0.0");
        assert_eq!(m["runtime"]["library_path"], "/x/libfoo.so");
    }

    #[test]
    fn negotiation() {
        let info = xr::NegotiateLoaderInfo {
            struct_type: xr::NegotiateLoaderInfo::TYPE,
            struct_version: xr::NegotiateLoaderInfo::VERSION,
            struct_size: std::mem::size_of::<xr::NegotiateLoaderInfo>(),
            min_interface_version: 1,
            max_interface_version: 1,
            min_api_version: xr::Version::new(1, 0, 0),
            max_api_version: xr::Version::new(1, 0x3ff, 0xfff),
        };
        let mut req = xr::NegotiateRuntimeRequest {
            struct_type: xr::NegotiateRuntimeRequest::TYPE,
            struct_version: xr::NegotiateRuntimeRequest::VERSION,
            struct_size: std::mem::size_of::<xr::NegotiateRuntimeRequest>(),
            runtime_interface_version: 0,
            runtime_api_version: xr::Version::new(0, 0, 0),
            get_instance_proc_addr: None,
        };
        // SAFETY: valid pointers to locals.
        let r = unsafe { xrNegotiateLoaderRuntimeInterface(&info, &mut req) };
        assert_eq!(r, xr::Result::SUCCESS);
        assert_eq!(req.runtime_interface_version, 1);
        assert_eq!(req.runtime_api_version.major(), 1);
        assert!(req.get_instance_proc_addr.is_some());
        // SAFETY: a null loader info is refused, not dereferenced.
        let r = unsafe { xrNegotiateLoaderRuntimeInterface(std::ptr::null(), &mut req) };
        assert_eq!(r, xr::Result::ERROR_INITIALIZATION_FAILED);
    }
}
