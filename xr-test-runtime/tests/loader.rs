//! The runtime through the real Khronos loader (`libopenxr_loader.so.1`) and the `openxr`
//! crate, without graphics: instance, system, view configurations, actions, bindings and
//! paths; and the settings that make the system or the session unavailable.

mod common;

use std::time::Duration;

use common::{assert_success, run_child, Scratch, SCENARIO_ENV};
use openxr as xr;
use screwsplit_xr_test_runtime::{Settings, RUNTIME_NAME};

const CHILD: &str = "child";

fn run(name: &str, scenario: &str, settings: &Settings) {
    let scratch = Scratch::new(name, settings);
    let out = run_child(CHILD, scenario, &scratch.env(), Duration::from_secs(60));
    assert_success(scenario, &out);
}

#[test]
fn instance_system_views_actions_and_paths() {
    let settings = Settings {
        eye_size: [800, 600],
        ..Settings::default()
    };
    run("basics", "basics", &settings);
}

#[test]
fn form_factor_unavailable() {
    let settings = Settings {
        form_factor_unavailable: true,
        ..Settings::default()
    };
    run("no-hmd", "no_hmd", &settings);
}

#[test]
fn session_needs_graphics_requirements_and_a_binding() {
    run("no-binding", "no_binding", &Settings::default());
}

/// The control for the validation tests: the layer, enabled as they enable it, does
/// report a misuse into its log (so an empty log there means a clean run).
#[test]
fn the_validation_layer_reports_a_misuse() {
    let scratch = Scratch::new("validation-control", &Settings::default());
    let mut env = scratch.env();
    env.extend(scratch.validation_env());
    let out = run_child(CHILD, "misuse", &env, Duration::from_secs(60));
    assert_success("misuse", &out);
    let (errors, _, text) = common::validation_errors(&scratch.validation_log());
    assert!(
        errors >= 1,
        "the layer logged no error for a wrong struct type:\n{text}"
    );
    assert!(text.contains("VUID-XrSystemGetInfo-type-type"), "{text}");
}

/// The scenarios, run by the tests above in a child process each.
#[test]
#[ignore = "run by the other tests in a child process"]
fn child() {
    let scenario = std::env::var(SCENARIO_ENV).expect("run by the tests of this file");
    match scenario.as_str() {
        "basics" => basics(),
        "no_hmd" => no_hmd(),
        "no_binding" => no_binding(),
        "misuse" => misuse(),
        other => panic!("unknown scenario {other}"),
    }
}

fn entry_and_instance() -> (xr::Entry, xr::Instance) {
    // SAFETY: loads the system's OpenXR loader, a well-behaved C library.
    let entry = unsafe { xr::Entry::load(&()) }
        .expect("the OpenXR loader (apt-get install libopenxr-loader1)");
    let exts = entry
        .enumerate_extensions()
        .expect("enumerate the runtime's extensions");
    assert!(exts.khr_opengl_enable, "XR_KHR_opengl_enable is offered");
    let mut enabled = xr::ExtensionSet::default();
    enabled.khr_opengl_enable = true;
    let instance = entry
        .create_instance(
            &xr::ApplicationInfo {
                application_name: "xr-test-runtime tests",
                application_version: 1,
                engine_name: "none",
                engine_version: 0,
                api_version: xr::Version::new(1, 0, 0),
            },
            &enabled,
            &[],
            &(),
        )
        .expect("create an instance");
    (entry, instance)
}

fn basics() {
    let (_entry, instance) = entry_and_instance();
    let props = instance.properties().unwrap();
    assert_eq!(props.runtime_name, RUNTIME_NAME);

    let system = instance
        .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
        .unwrap();
    let sp = instance.system_properties(system).unwrap();
    assert!(sp.tracking_properties.position_tracking);
    assert!(sp.graphics_properties.max_layer_count >= 16);
    assert_eq!(
        instance
            .system(xr::FormFactor::HANDHELD_DISPLAY)
            .unwrap_err(),
        xr::sys::Result::ERROR_FORM_FACTOR_UNSUPPORTED
    );
    assert_eq!(
        instance.enumerate_view_configurations(system).unwrap(),
        vec![xr::ViewConfigurationType::PRIMARY_STEREO]
    );
    let views = instance
        .enumerate_view_configuration_views(system, xr::ViewConfigurationType::PRIMARY_STEREO)
        .unwrap();
    assert_eq!(views.len(), 2);
    for v in &views {
        assert_eq!(
            (
                v.recommended_image_rect_width,
                v.recommended_image_rect_height
            ),
            (800, 600),
            "eye_size setting"
        );
        assert_eq!(v.recommended_swapchain_sample_count, 1);
    }
    assert_eq!(
        instance
            .enumerate_environment_blend_modes(system, xr::ViewConfigurationType::PRIMARY_STEREO)
            .unwrap(),
        vec![xr::EnvironmentBlendMode::OPAQUE]
    );
    assert_eq!(
        instance
            .enumerate_view_configuration_views(system, xr::ViewConfigurationType::PRIMARY_MONO)
            .unwrap_err(),
        xr::sys::Result::ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED
    );
    let reqs = instance
        .graphics_requirements::<xr::OpenGL>(system)
        .unwrap();
    assert!(reqs.min_api_version_supported <= xr::Version::new(3, 3, 0));

    // Paths: a round trip, and the syntax rules.
    let left = instance.string_to_path("/user/hand/left").unwrap();
    let right = instance.string_to_path("/user/hand/right").unwrap();
    assert_ne!(left, right);
    assert_eq!(instance.string_to_path("/user/hand/left").unwrap(), left);
    assert_eq!(instance.path_to_string(left).unwrap(), "/user/hand/left");
    assert_eq!(
        instance.string_to_path("/User/Hand").unwrap_err(),
        xr::sys::Result::ERROR_PATH_FORMAT_INVALID
    );
    assert_eq!(
        instance
            .path_to_string(xr::Path::from_raw(987_654))
            .unwrap_err(),
        xr::sys::Result::ERROR_PATH_INVALID
    );

    // Actions and suggested bindings.
    let set = instance
        .create_action_set("gameplay", "Gameplay", 0)
        .unwrap();
    assert_eq!(
        instance.create_action_set("gameplay", "Other", 0).err(),
        Some(xr::sys::Result::ERROR_NAME_DUPLICATED)
    );
    assert_eq!(
        instance.create_action_set("Bad Name", "Bad", 0).err(),
        Some(xr::sys::Result::ERROR_NAME_INVALID)
    );
    let select = set
        .create_action::<bool>("select", "Select", &[left, right])
        .unwrap();
    let squeeze = set
        .create_action::<f32>("squeeze", "Squeeze", &[left, right])
        .unwrap();
    let stick = set
        .create_action::<xr::Vector2f>("stick", "Stick", &[left, right])
        .unwrap();
    let grip = set
        .create_action::<xr::Posef>("grip", "Grip", &[left, right])
        .unwrap();
    let menu = set.create_action::<bool>("menu", "Menu", &[]).unwrap();
    let buzz = set
        .create_action::<xr::Haptic>("buzz", "Buzz", &[left, right])
        .unwrap();
    let head = instance.string_to_path("/user/head").unwrap();
    let foot = instance.string_to_path("/user/foot").unwrap();
    assert_eq!(
        set.create_action::<bool>("kick", "Kick", &[foot]).err(),
        Some(xr::sys::Result::ERROR_PATH_UNSUPPORTED)
    );
    set.create_action::<bool>("nod", "Nod", &[head]).unwrap();

    let p = |s: &str| instance.string_to_path(s).unwrap();
    let simple = p("/interaction_profiles/khr/simple_controller");
    instance
        .suggest_interaction_profile_bindings(
            simple,
            &[
                xr::Binding::new(&select, p("/user/hand/left/input/select/click")),
                xr::Binding::new(&select, p("/user/hand/right/input/select/click")),
                xr::Binding::new(&grip, p("/user/hand/left/input/grip/pose")),
                xr::Binding::new(&grip, p("/user/hand/right/input/aim")),
                xr::Binding::new(&menu, p("/user/hand/left/input/menu/click")),
                xr::Binding::new(&buzz, p("/user/hand/right/output/haptic")),
            ],
        )
        .unwrap();
    assert_eq!(
        instance
            .suggest_interaction_profile_bindings(
                simple,
                &[xr::Binding::new(
                    &squeeze,
                    p("/user/hand/left/input/squeeze/value")
                )],
            )
            .unwrap_err(),
        xr::sys::Result::ERROR_PATH_UNSUPPORTED,
        "the simple controller has no squeeze"
    );
    let touch = p("/interaction_profiles/oculus/touch_controller");
    instance
        .suggest_interaction_profile_bindings(
            touch,
            &[
                xr::Binding::new(&select, p("/user/hand/right/input/trigger/value")),
                xr::Binding::new(&squeeze, p("/user/hand/left/input/squeeze/value")),
                xr::Binding::new(&stick, p("/user/hand/right/input/thumbstick")),
                xr::Binding::new(&menu, p("/user/hand/left/input/menu/click")),
                xr::Binding::new(&select, p("/user/hand/right/input/a/click")),
            ],
        )
        .unwrap();
    assert_eq!(
        instance
            .suggest_interaction_profile_bindings(
                touch,
                &[xr::Binding::new(
                    &menu,
                    p("/user/hand/right/input/menu/click")
                )],
            )
            .unwrap_err(),
        xr::sys::Result::ERROR_PATH_UNSUPPORTED,
        "the touch controller's menu button is on the left only"
    );
    assert_eq!(
        instance
            .suggest_interaction_profile_bindings(
                p("/interaction_profiles/acme/wand"),
                &[xr::Binding::new(
                    &select,
                    p("/user/hand/left/input/select/click")
                )],
            )
            .unwrap_err(),
        xr::sys::Result::ERROR_PATH_UNSUPPORTED
    );

    // Strings the runtime provides.
    let mut buf = [0 as std::ffi::c_char; 64];
    // SAFETY: the instance's own function table, a valid instance and a 64-char buffer.
    let r = unsafe {
        (instance.fp().result_to_string)(
            instance.as_raw(),
            xr::sys::Result::ERROR_SESSION_NOT_RUNNING,
            buf.as_mut_ptr(),
        )
    };
    assert_eq!(r, xr::sys::Result::SUCCESS);
    // SAFETY: the runtime NUL-terminated the buffer.
    let s = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) };
    assert_eq!(s.to_str().unwrap(), "XR_ERROR_SESSION_NOT_RUNNING");
    // SAFETY: as above.
    let r = unsafe {
        (instance.fp().structure_type_to_string)(
            instance.as_raw(),
            xr::sys::StructureType::SESSION_CREATE_INFO,
            buf.as_mut_ptr(),
        )
    };
    assert_eq!(r, xr::sys::Result::SUCCESS);
    // SAFETY: the runtime NUL-terminated the buffer.
    let s = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) };
    assert_eq!(s.to_str().unwrap(), "XR_TYPE_SESSION_CREATE_INFO");
}

fn no_hmd() {
    let (_entry, instance) = entry_and_instance();
    assert_eq!(
        instance
            .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
            .unwrap_err(),
        xr::sys::Result::ERROR_FORM_FACTOR_UNAVAILABLE
    );
}

fn no_binding() {
    let (_entry, instance) = entry_and_instance();
    let system = instance
        .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
        .unwrap();
    let info = xr::opengl::SessionCreateInfo::Xlib {
        x_display: std::ptr::null_mut(),
        visualid: 0,
        glx_fb_config: std::ptr::null_mut(),
        glx_drawable: 0,
        glx_context: std::ptr::null_mut(),
    };
    // SAFETY: the runtime checks the call order and the binding before it uses them.
    let r = unsafe { instance.create_session::<xr::OpenGL>(system, &info) };
    assert_eq!(
        r.err(),
        Some(xr::sys::Result::ERROR_GRAPHICS_REQUIREMENTS_CALL_MISSING)
    );
    instance
        .graphics_requirements::<xr::OpenGL>(system)
        .unwrap();
    // SAFETY: as above.
    let r = unsafe { instance.create_session::<xr::OpenGL>(system, &info) };
    assert_eq!(
        r.err(),
        Some(xr::sys::Result::ERROR_GRAPHICS_DEVICE_INVALID)
    );
}

fn misuse() {
    let (_entry, instance) = entry_and_instance();
    let info = xr::sys::SystemGetInfo {
        ty: xr::sys::StructureType::INSTANCE_CREATE_INFO,
        next: std::ptr::null(),
        form_factor: xr::FormFactor::HEAD_MOUNTED_DISPLAY,
    };
    let mut system = xr::SystemId::NULL;
    // SAFETY: the instance's function table with valid pointers; only the struct's type
    // field is wrong, which the layer (and the runtime) check before anything else.
    let r = unsafe { (instance.fp().get_system)(instance.as_raw(), &info, &mut system) };
    assert_eq!(r, xr::sys::Result::ERROR_VALIDATION_FAILURE);
}
