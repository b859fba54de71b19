//! `xrGetInstanceProcAddr`: every OpenXR 1.0 core function, and the extension's function
//! when the instance enabled it. Handed to the loader only through negotiation (never
//! exported: a symbol named `xrGetInstanceProcAddr` would shadow the loader's own in apps
//! that link the loader, and it would call itself).

use std::ffi::c_char;

use openxr_sys as xr;
use openxr_sys::pfn;
use openxr_sys::Handle;

use crate::ffi::{cstr, guard, out_mut};
use crate::{input, instance, session, space, state, swapchain};

macro_rules! entry {
    ($name:literal, $pfn:ty, $f:path) => {{
        let f: $pfn = $f;
        // SAFETY: a function pointer cast to the loader's generic `PFN_xrVoidFunction`;
        // the loader casts it back to `$pfn`, the signature it has, before calling it.
        ($name, unsafe {
            std::mem::transmute::<$pfn, pfn::VoidFunction>(f)
        })
    }};
}

/// The core OpenXR 1.0 functions (all 55 besides `xrGetInstanceProcAddr` itself).
fn core() -> [(&'static str, pfn::VoidFunction); 56] {
    [
        entry!(
            "xrGetInstanceProcAddr",
            pfn::GetInstanceProcAddr,
            get_instance_proc_addr
        ),
        entry!(
            "xrEnumerateApiLayerProperties",
            pfn::EnumerateApiLayerProperties,
            instance::enumerate_api_layer_properties
        ),
        entry!(
            "xrEnumerateInstanceExtensionProperties",
            pfn::EnumerateInstanceExtensionProperties,
            instance::enumerate_instance_extension_properties
        ),
        entry!(
            "xrCreateInstance",
            pfn::CreateInstance,
            instance::create_instance
        ),
        entry!(
            "xrDestroyInstance",
            pfn::DestroyInstance,
            instance::destroy_instance
        ),
        entry!(
            "xrGetInstanceProperties",
            pfn::GetInstanceProperties,
            instance::get_instance_properties
        ),
        entry!("xrPollEvent", pfn::PollEvent, instance::poll_event),
        entry!(
            "xrResultToString",
            pfn::ResultToString,
            instance::result_to_string
        ),
        entry!(
            "xrStructureTypeToString",
            pfn::StructureTypeToString,
            instance::structure_type_to_string
        ),
        entry!("xrGetSystem", pfn::GetSystem, instance::get_system),
        entry!(
            "xrGetSystemProperties",
            pfn::GetSystemProperties,
            instance::get_system_properties
        ),
        entry!(
            "xrEnumerateEnvironmentBlendModes",
            pfn::EnumerateEnvironmentBlendModes,
            instance::enumerate_environment_blend_modes
        ),
        entry!(
            "xrCreateSession",
            pfn::CreateSession,
            session::create_session
        ),
        entry!(
            "xrDestroySession",
            pfn::DestroySession,
            session::destroy_session
        ),
        entry!(
            "xrEnumerateReferenceSpaces",
            pfn::EnumerateReferenceSpaces,
            space::enumerate_reference_spaces
        ),
        entry!(
            "xrCreateReferenceSpace",
            pfn::CreateReferenceSpace,
            space::create_reference_space
        ),
        entry!(
            "xrGetReferenceSpaceBoundsRect",
            pfn::GetReferenceSpaceBoundsRect,
            space::get_reference_space_bounds_rect
        ),
        entry!(
            "xrCreateActionSpace",
            pfn::CreateActionSpace,
            space::create_action_space
        ),
        entry!("xrLocateSpace", pfn::LocateSpace, space::locate_space),
        entry!("xrDestroySpace", pfn::DestroySpace, space::destroy_space),
        entry!(
            "xrEnumerateViewConfigurations",
            pfn::EnumerateViewConfigurations,
            instance::enumerate_view_configurations
        ),
        entry!(
            "xrGetViewConfigurationProperties",
            pfn::GetViewConfigurationProperties,
            instance::get_view_configuration_properties
        ),
        entry!(
            "xrEnumerateViewConfigurationViews",
            pfn::EnumerateViewConfigurationViews,
            instance::enumerate_view_configuration_views
        ),
        entry!(
            "xrEnumerateSwapchainFormats",
            pfn::EnumerateSwapchainFormats,
            swapchain::enumerate_swapchain_formats
        ),
        entry!(
            "xrCreateSwapchain",
            pfn::CreateSwapchain,
            swapchain::create_swapchain
        ),
        entry!(
            "xrDestroySwapchain",
            pfn::DestroySwapchain,
            swapchain::destroy_swapchain
        ),
        entry!(
            "xrEnumerateSwapchainImages",
            pfn::EnumerateSwapchainImages,
            swapchain::enumerate_swapchain_images
        ),
        entry!(
            "xrAcquireSwapchainImage",
            pfn::AcquireSwapchainImage,
            swapchain::acquire_swapchain_image
        ),
        entry!(
            "xrWaitSwapchainImage",
            pfn::WaitSwapchainImage,
            swapchain::wait_swapchain_image
        ),
        entry!(
            "xrReleaseSwapchainImage",
            pfn::ReleaseSwapchainImage,
            swapchain::release_swapchain_image
        ),
        entry!("xrBeginSession", pfn::BeginSession, session::begin_session),
        entry!("xrEndSession", pfn::EndSession, session::end_session),
        entry!(
            "xrRequestExitSession",
            pfn::RequestExitSession,
            session::request_exit_session
        ),
        entry!("xrWaitFrame", pfn::WaitFrame, session::wait_frame),
        entry!("xrBeginFrame", pfn::BeginFrame, session::begin_frame),
        entry!("xrEndFrame", pfn::EndFrame, session::end_frame),
        entry!("xrLocateViews", pfn::LocateViews, session::locate_views),
        entry!(
            "xrStringToPath",
            pfn::StringToPath,
            instance::string_to_path
        ),
        entry!(
            "xrPathToString",
            pfn::PathToString,
            instance::path_to_string
        ),
        entry!(
            "xrCreateActionSet",
            pfn::CreateActionSet,
            input::create_action_set
        ),
        entry!(
            "xrDestroyActionSet",
            pfn::DestroyActionSet,
            input::destroy_action_set
        ),
        entry!("xrCreateAction", pfn::CreateAction, input::create_action),
        entry!("xrDestroyAction", pfn::DestroyAction, input::destroy_action),
        entry!(
            "xrSuggestInteractionProfileBindings",
            pfn::SuggestInteractionProfileBindings,
            input::suggest_interaction_profile_bindings
        ),
        entry!(
            "xrAttachSessionActionSets",
            pfn::AttachSessionActionSets,
            input::attach_session_action_sets
        ),
        entry!(
            "xrGetCurrentInteractionProfile",
            pfn::GetCurrentInteractionProfile,
            input::get_current_interaction_profile
        ),
        entry!(
            "xrGetActionStateBoolean",
            pfn::GetActionStateBoolean,
            input::get_action_state_boolean
        ),
        entry!(
            "xrGetActionStateFloat",
            pfn::GetActionStateFloat,
            input::get_action_state_float
        ),
        entry!(
            "xrGetActionStateVector2f",
            pfn::GetActionStateVector2f,
            input::get_action_state_vector2f
        ),
        entry!(
            "xrGetActionStatePose",
            pfn::GetActionStatePose,
            input::get_action_state_pose
        ),
        entry!("xrSyncActions", pfn::SyncActions, input::sync_actions),
        entry!(
            "xrEnumerateBoundSourcesForAction",
            pfn::EnumerateBoundSourcesForAction,
            input::enumerate_bound_sources_for_action
        ),
        entry!(
            "xrGetInputSourceLocalizedName",
            pfn::GetInputSourceLocalizedName,
            input::get_input_source_localized_name
        ),
        entry!(
            "xrApplyHapticFeedback",
            pfn::ApplyHapticFeedback,
            input::apply_haptic_feedback
        ),
        entry!(
            "xrStopHapticFeedback",
            pfn::StopHapticFeedback,
            input::stop_haptic_feedback
        ),
        entry!(
            "xrGetOpenGLGraphicsRequirementsKHR",
            pfn::GetOpenGLGraphicsRequirementsKHR,
            instance::get_opengl_graphics_requirements
        ),
    ]
}

/// The functions of `XR_KHR_opengl_enable`, resolved only for instances that enabled it.
const OPENGL_FUNCTIONS: &[&str] = &["xrGetOpenGLGraphicsRequirementsKHR"];

/// The functions that may be resolved with `XR_NULL_HANDLE`.
const GLOBAL_FUNCTIONS: &[&str] = &[
    "xrEnumerateApiLayerProperties",
    "xrEnumerateInstanceExtensionProperties",
    "xrCreateInstance",
];

/// The runtime's `xrGetInstanceProcAddr`.
pub(crate) extern "system" fn get_instance_proc_addr(
    instance: xr::Instance,
    name: *const c_char,
    function: *mut Option<pfn::VoidFunction>,
) -> xr::Result {
    guard(|| {
        // SAFETY: the caller's output pointer.
        let out = unsafe { out_mut(function)? };
        *out = None;
        // SAFETY: the caller's NUL-terminated function name.
        let name = unsafe { cstr(name)? };
        if instance.into_raw() == 0 {
            if !GLOBAL_FUNCTIONS.contains(&name) {
                return Err(xr::Result::ERROR_HANDLE_INVALID);
            }
        } else {
            let rt = state::lock();
            let i = rt.instance(instance)?;
            if OPENGL_FUNCTIONS.contains(&name) && !i.opengl_enabled {
                return Err(xr::Result::ERROR_FUNCTION_UNSUPPORTED);
            }
        }
        let f = core()
            .into_iter()
            .find(|(n, _)| *n == name)
            .map(|(_, f)| f)
            .ok_or(xr::Result::ERROR_FUNCTION_UNSUPPORTED)?;
        *out = Some(f);
        Ok(xr::Result::SUCCESS)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every core 1.0 function the `openxr` crate resolves at instance creation.
    const CORE_1_0: &[&str] = &[
        "xrAcquireSwapchainImage",
        "xrApplyHapticFeedback",
        "xrAttachSessionActionSets",
        "xrBeginFrame",
        "xrBeginSession",
        "xrCreateAction",
        "xrCreateActionSet",
        "xrCreateActionSpace",
        "xrCreateInstance",
        "xrCreateReferenceSpace",
        "xrCreateSession",
        "xrCreateSwapchain",
        "xrDestroyAction",
        "xrDestroyActionSet",
        "xrDestroyInstance",
        "xrDestroySession",
        "xrDestroySpace",
        "xrDestroySwapchain",
        "xrEndFrame",
        "xrEndSession",
        "xrEnumerateApiLayerProperties",
        "xrEnumerateBoundSourcesForAction",
        "xrEnumerateEnvironmentBlendModes",
        "xrEnumerateInstanceExtensionProperties",
        "xrEnumerateReferenceSpaces",
        "xrEnumerateSwapchainFormats",
        "xrEnumerateSwapchainImages",
        "xrEnumerateViewConfigurationViews",
        "xrEnumerateViewConfigurations",
        "xrGetActionStateBoolean",
        "xrGetActionStateFloat",
        "xrGetActionStatePose",
        "xrGetActionStateVector2f",
        "xrGetCurrentInteractionProfile",
        "xrGetInputSourceLocalizedName",
        "xrGetInstanceProcAddr",
        "xrGetInstanceProperties",
        "xrGetReferenceSpaceBoundsRect",
        "xrGetSystem",
        "xrGetSystemProperties",
        "xrGetViewConfigurationProperties",
        "xrLocateSpace",
        "xrLocateViews",
        "xrPathToString",
        "xrPollEvent",
        "xrReleaseSwapchainImage",
        "xrRequestExitSession",
        "xrResultToString",
        "xrStringToPath",
        "xrStructureTypeToString",
        "xrSuggestInteractionProfileBindings",
        "xrSyncActions",
        "xrWaitFrame",
        "xrWaitSwapchainImage",
        "xrStopHapticFeedback",
    ];

    #[test]
    fn every_core_function_is_in_the_table_once() {
        let table = core();
        for name in CORE_1_0 {
            assert_eq!(table.iter().filter(|(n, _)| n == name).count(), 1, "{name}");
        }
        assert_eq!(table.len(), CORE_1_0.len() + OPENGL_FUNCTIONS.len());
    }

    #[test]
    fn global_lookups() {
        let mut f = None;
        let r = get_instance_proc_addr(
            xr::Instance::from_raw(0),
            c"xrCreateInstance".as_ptr(),
            &mut f,
        );
        assert_eq!(r, xr::Result::SUCCESS);
        assert!(f.is_some());
        let r = get_instance_proc_addr(xr::Instance::from_raw(0), c"xrGetSystem".as_ptr(), &mut f);
        assert_eq!(r, xr::Result::ERROR_HANDLE_INVALID);
        assert!(f.is_none());
        let r = get_instance_proc_addr(
            xr::Instance::from_raw(0),
            c"xrNoSuchFunction".as_ptr(),
            &mut f,
        );
        assert_eq!(r, xr::Result::ERROR_HANDLE_INVALID);
    }
}
