//! Whole sessions through the real loader under Xvfb: a GLX context of our own (pbuffer),
//! the `openxr` crate's session, frame loop, swapchains, views, spaces and actions from a
//! trace; the runtime's read-back eye images, frames log and lifecycle; the settings that
//! end or refuse a session; and the same session under Khronos's core validation layer
//! with zero validation errors.

mod common;

use std::ffi::{c_int, c_void, CString};
use std::path::Path;
use std::time::Duration;

use common::{
    assert_success, display_number, json_lines, read_png, run_child, states, validation_errors,
    xvfb, Scratch, LIFECYCLE, SCENARIO_ENV,
};
use glow::HasContext;
use openxr as xr;
use screwsplit_xr_test_runtime::trace::{Frame, Hand, Pose, Trace};
use screwsplit_xr_test_runtime::{Fov, Settings, STAGE_HEIGHT_M};

const CHILD: &str = "child";
const FRAMES: u64 = 60;
const GL_SRGB8_ALPHA8: i64 = 0x8C43;
const GL_RGBA8: i64 = 0x8058;

/// The asymmetric field of view the frames scenarios use (left eye; the right mirrored).
const FOV_LEFT: [f32; 4] = [-0.9, 0.7, 0.8, -0.9];
const FOV_RIGHT: [f32; 4] = [-0.7, 0.9, 0.8, -0.9];

fn head_q(i: usize) -> [f32; 4] {
    if i >= 30 {
        let h = std::f32::consts::FRAC_PI_4;
        [0.0, h.sin(), 0.0, h.cos()]
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

/// The scripted trace: the head walks along x and turns 90° at frame 30; the right
/// trigger is pulled from frame 20 to 39; the left hand is lost from frame 45.
fn test_trace() -> Trace {
    let frames = (0..FRAMES as usize + 5)
        .map(|i| {
            let mut right = Hand::resting(1.0);
            right.grip.p = [0.2, -0.1, -0.3 - 0.001 * i as f32];
            right.aim.p = [0.25, -0.1, -0.35];
            right.trigger = if (20..40).contains(&i) { 1.0 } else { 0.0 };
            right.thumbstick = [0.5, -0.25];
            let mut left = Hand::resting(-1.0);
            left.active = i < 45;
            left.menu = i == 10;
            Frame {
                t_s: i as f64 / 90.0,
                head: Pose {
                    p: [0.01 * i as f32, 0.0, 0.0],
                    q: head_q(i),
                },
                left,
                right,
            }
        })
        .collect();
    Trace { frames }
}

fn frames_settings(name: &str) -> Settings {
    Settings {
        eye_size: [320, 240],
        fov: Fov {
            left: FOV_LEFT,
            right: FOV_RIGHT,
        },
        end_after_frames: Some(FRAMES),
        out_dir: Some(Scratch::out_dir(name)),
        write_frames: vec![30],
        write_last: true,
        trace: Some(Scratch::path(name).join("trace.json")),
        ..Settings::default()
    }
}

/// Runs a frames scenario; returns the scratch folder.
fn run_frames(name: &str, scenario: &str, validation: bool) -> Scratch {
    let settings = frames_settings(name);
    let scratch = Scratch::new(name, &settings);
    std::fs::write(
        scratch.dir.join("trace.json"),
        serde_json::to_string(&test_trace()).unwrap(),
    )
    .unwrap();

    let x = xvfb(display_number(if validation { 1 } else { 0 }));
    let mut env = scratch.env();
    env.push(("DISPLAY".into(), x.display.clone()));
    if validation {
        env.extend(scratch.validation_env());
    }
    let out = run_child(CHILD, scenario, &env, Duration::from_secs(60));
    assert_success(scenario, &out);
    if validation {
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("Core Validation output type"),
            "the validation layer was not loaded (apt-get install openxr-layer-corevalidation):\n{stderr}"
        );
    }
    scratch
}

fn check_frames_output(out_dir: &Path, swapchain_format: i64) {
    assert_eq!(states(out_dir), LIFECYCLE, "the session's lifecycle");
    let frames = json_lines(&out_dir.join("frames.jsonl"));
    assert_eq!(frames.len() as u64, FRAMES, "end_after_frames = {FRAMES}");
    // xrWaitFrame paces the loop: it returns at a display-period boundary and predicts
    // display one period later, so consecutive predictions are whole periods apart (a slow
    // frame skips periods, never goes back) and no frame is submitted before its boundary.
    let period = Settings::default().period_ns();
    let time = |f: &serde_json::Value, k: &str| f[k].as_i64().unwrap();
    let t: Vec<i64> = frames
        .iter()
        .map(|f| time(f, "predicted_display_time_ns"))
        .collect();
    let steps: Vec<i64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(steps.iter().all(|s| *s > 0 && s % period == 0), "{steps:?}");
    for f in &frames {
        assert!(
            time(f, "submit_time_ns") >= time(f, "predicted_display_time_ns") - period,
            "frame {} was submitted before xrWaitFrame's boundary",
            f["frame"]
        );
    }
    let one = steps.iter().filter(|s| **s == period).count();
    eprintln!(
        "{one} of {} frame steps were exactly one period",
        steps.len()
    );
    for f in &frames {
        assert_eq!(f["predicted_display_time_ns"], f["display_time_ns"]);
    }
    // Frame 0 is not rendered (shouldRender is false before VISIBLE); the rest are.
    assert_eq!(frames[0]["layers"].as_array().unwrap().len(), 0);
    for f in &frames[1..] {
        assert_eq!(f["layers"], serde_json::json!(["projection"]));
        assert_eq!(f["views"][0]["format"].as_i64(), Some(swapchain_format));
    }
    assert_eq!(frames[30]["views"][1]["png"], "frame-00030-view1.png");

    // The eye images: left (linear 0.5, 0, 0), right (0, 0, 0.5), both shown as sRGB 188;
    // a white band over the top quarter (GL's high rows) shows the image is upright.
    for (name, want) in [
        ("frame-00030-view0.png", [188, 0, 0]),
        ("frame-00030-view1.png", [0, 0, 188]),
        ("last-view0.png", [188, 0, 0]),
        ("last-view1.png", [0, 0, 188]),
    ] {
        let (w, h, px) = read_png(&out_dir.join(name));
        assert_eq!((w, h), (320, 240), "{name}");
        let at = |x: u32, y: u32| {
            let i = ((y * w + x) * 4) as usize;
            [px[i], px[i + 1], px[i + 2]]
        };
        let mid = at(w / 2, h / 2);
        for c in 0..3 {
            assert!(
                (mid[c] as i32 - want[c]).abs() <= 1,
                "{name}: centre {mid:?}, want {want:?}"
            );
        }
        assert_eq!(
            at(w / 2, 2),
            [255, 255, 255],
            "{name}: the top band is white"
        );
        assert_eq!(
            at(w / 2, h - 3),
            mid,
            "{name}: the bottom is the clear colour"
        );
    }
}

#[test]
fn session_frames_views_actions_and_images() {
    let name = "frames";
    let scratch = run_frames(name, "frames", false);
    check_frames_output(&Scratch::out_dir(name), GL_RGBA8);
    drop(scratch);
}

#[test]
fn session_under_the_core_validation_layer_has_no_errors() {
    let name = "frames-validation";
    let scratch = run_frames(name, "frames_clean", true);
    check_frames_output(&Scratch::out_dir(name), GL_RGBA8);
    let (errors, warnings, text) = validation_errors(&scratch.validation_log());
    assert_eq!(errors, 0, "validation errors:\n{text}");
    eprintln!("core validation: {errors} errors, {warnings} warnings");
}

#[test]
fn srgb_only_runtime_and_the_end_file() {
    let name = "srgb";
    let out_dir = Scratch::out_dir(name);
    let end_file = out_dir.join("end-now");
    let settings = Settings {
        eye_size: [320, 240],
        srgb_only: true,
        period_ms: 20.0,
        end_file: Some(end_file),
        out_dir: Some(out_dir.clone()),
        write_last: true,
        ..Settings::default()
    };
    let scratch = Scratch::new(name, &settings);
    let x = xvfb(display_number(2));
    let mut env = scratch.env();
    env.push(("DISPLAY".into(), x.display.clone()));
    let out = run_child(CHILD, "srgb_end_file", &env, Duration::from_secs(60));
    assert_success("srgb_end_file", &out);
    assert_eq!(states(&out_dir), LIFECYCLE);
    let frames = json_lines(&out_dir.join("frames.jsonl"));
    // The child makes the end file after 20 frames; the runtime stops within a frame or two.
    assert!((20..=23).contains(&frames.len()), "{} frames", frames.len());
    let period = 20_000_000;
    let t0 = frames[1]["predicted_display_time_ns"].as_i64().unwrap();
    let t1 = frames[2]["predicted_display_time_ns"].as_i64().unwrap();
    assert_eq!((t1 - t0) % period, 0, "period_ms = 20");
    // One side-by-side swapchain: each eye is its half (the subImage rect).
    for (name, want) in [
        ("last-view0.png", [188, 0, 0]),
        ("last-view1.png", [0, 0, 188]),
    ] {
        let (w, h, px) = read_png(&out_dir.join(name));
        assert_eq!((w, h), (320, 240), "{name}: the rect, not the whole image");
        for (x, y) in [(1, h - 2), (w / 2, h / 2), (w - 2, h - 2)] {
            let i = ((y * w + x) * 4) as usize;
            let got = [px[i], px[i + 1], px[i + 2]];
            for c in 0..3 {
                assert!(
                    (got[c] as i32 - want[c]).abs() <= 1,
                    "{name} at {x},{y}: {got:?}, want {want:?}"
                );
            }
        }
    }
}

#[test]
fn a_runtime_that_refuses_the_session() {
    let settings = Settings {
        refuse_session: true,
        ..Settings::default()
    };
    let scratch = Scratch::new("refuse", &settings);
    let x = xvfb(display_number(3));
    let mut env = scratch.env();
    env.push(("DISPLAY".into(), x.display.clone()));
    let out = run_child(CHILD, "refuse", &env, Duration::from_secs(60));
    assert_success("refuse", &out);
}

/// Entering VR again: a second session in the same instance, then a new instance (the
/// loader unloads and reloads the runtime) in the same process; the middle session is
/// ended by the app (`xrRequestExitSession`), the others by the runtime.
#[test]
fn sessions_one_after_another_in_one_process() {
    let name = "again";
    let out_dir = Scratch::out_dir(name);
    let settings = Settings {
        end_after_frames: Some(5),
        out_dir: Some(out_dir.clone()),
        write_last: true,
        ..Settings::default()
    };
    let scratch = Scratch::new(name, &settings);
    let x = xvfb(display_number(4));
    let mut env = scratch.env();
    env.push(("DISPLAY".into(), x.display.clone()));
    let out = run_child(CHILD, "again", &env, Duration::from_secs(60));
    assert_success("again", &out);
    let frames = json_lines(&out_dir.join("frames.jsonl"));
    let mut sessions: Vec<u64> = frames
        .iter()
        .map(|f| f["session"].as_u64().unwrap())
        .collect();
    sessions.dedup();
    assert_eq!(sessions.len(), 3, "three sessions");
    assert_eq!(
        frames.len(),
        5 + 3 + 5,
        "5 frames, 3 (then the app exits), 5"
    );
    let st = states(&out_dir);
    assert_eq!(st.len(), 3 * LIFECYCLE.len());
    for chunk in st.chunks(LIFECYCLE.len()) {
        assert_eq!(chunk, LIFECYCLE);
    }
    // The eyes were layers 0 and 1 of one array swapchain.
    for v in 0..2 {
        let (w, h, _) = read_png(&out_dir.join(format!("last-view{v}.png")));
        assert_eq!((w, h), (64, 64));
    }
}

/// The scenarios, run by the tests above in a child process each.
#[test]
#[ignore = "run by the other tests in a child process"]
fn child() {
    let scenario = std::env::var(SCENARIO_ENV).expect("run by the tests of this file");
    match scenario.as_str() {
        "frames" => frames(true),
        "frames_clean" => frames(false),
        "srgb_end_file" => srgb_end_file(),
        "refuse" => refuse(),
        "again" => again(),
        other => panic!("unknown scenario {other}"),
    }
}

/// A GLX 3.3 core context on a small pbuffer, current on this thread.
struct GlxContext {
    glx: x11_dl::glx::Glx,
    display: *mut x11_dl::xlib::Display,
    fb_config: x11_dl::glx::GLXFBConfig,
    visualid: u32,
    pbuffer: u64,
    context: x11_dl::glx::GLXContext,
    gl: glow::Context,
}

impl GlxContext {
    fn new() -> GlxContext {
        use x11_dl::glx::*;
        let xlib = x11_dl::xlib::Xlib::open().expect("libX11");
        let glx = Glx::open().expect("libGL (GLX)");
        // SAFETY: plain Xlib/GLX calls on a display we open; every returned pointer is
        // checked before use.
        unsafe {
            let display = (xlib.XOpenDisplay)(std::ptr::null());
            assert!(!display.is_null(), "cannot open the X display");
            let screen = (xlib.XDefaultScreen)(display);
            let attrs: [c_int; 17] = [
                GLX_DRAWABLE_TYPE,
                GLX_PBUFFER_BIT,
                GLX_RENDER_TYPE,
                GLX_RGBA_BIT,
                GLX_RED_SIZE,
                8,
                GLX_GREEN_SIZE,
                8,
                GLX_BLUE_SIZE,
                8,
                GLX_ALPHA_SIZE,
                8,
                GLX_DEPTH_SIZE,
                24,
                GLX_DOUBLEBUFFER,
                0,
                0,
            ];
            let mut n = 0;
            let configs = (glx.glXChooseFBConfig)(display, screen, attrs.as_ptr(), &mut n);
            assert!(!configs.is_null() && n > 0, "no GLX pbuffer config");
            let fb_config = *configs;
            (xlib.XFree)(configs.cast());
            let vi = (glx.glXGetVisualFromFBConfig)(display, fb_config);
            assert!(!vi.is_null(), "no visual for the GLX config");
            let visualid = (*vi).visualid as u32;
            (xlib.XFree)(vi.cast());
            type CreateContextAttribs = unsafe extern "C" fn(
                *mut x11_dl::xlib::Display,
                GLXFBConfig,
                GLXContext,
                c_int,
                *const c_int,
            ) -> GLXContext;
            let f = (glx.glXGetProcAddressARB)(c"glXCreateContextAttribsARB".as_ptr().cast())
                .expect("GLX_ARB_create_context");
            let create: CreateContextAttribs = std::mem::transmute(f);
            let ctx_attrs = [
                arb::GLX_CONTEXT_MAJOR_VERSION_ARB,
                3,
                arb::GLX_CONTEXT_MINOR_VERSION_ARB,
                3,
                arb::GLX_CONTEXT_PROFILE_MASK_ARB,
                arb::GLX_CONTEXT_CORE_PROFILE_BIT_ARB,
                0,
            ];
            let context = create(
                display,
                fb_config,
                std::ptr::null_mut(),
                1,
                ctx_attrs.as_ptr(),
            );
            assert!(!context.is_null(), "cannot create a GL 3.3 core context");
            let pb_attrs = [GLX_PBUFFER_WIDTH, 16, GLX_PBUFFER_HEIGHT, 16, 0];
            let pbuffer = (glx.glXCreatePbuffer)(display, fb_config, pb_attrs.as_ptr());
            assert!(pbuffer != 0, "cannot create a pbuffer");
            assert!(
                (glx.glXMakeContextCurrent)(display, pbuffer, pbuffer, context) != 0,
                "cannot make the context current"
            );
            let gl = glow::Context::from_loader_function(|name| {
                let name = CString::new(name).expect("a GL function name");
                (glx.glXGetProcAddressARB)(name.as_ptr().cast())
                    .map_or(std::ptr::null(), |f| f as *const c_void)
            });
            GlxContext {
                glx,
                display,
                fb_config,
                visualid,
                pbuffer,
                context,
                gl,
            }
        }
    }

    fn session_info(&self) -> xr::opengl::SessionCreateInfo {
        xr::opengl::SessionCreateInfo::Xlib {
            x_display: self.display.cast(),
            visualid: self.visualid,
            glx_fb_config: self.fb_config.cast(),
            glx_drawable: self.pbuffer,
            glx_context: self.context.cast(),
        }
    }
}

impl Drop for GlxContext {
    fn drop(&mut self) {
        // SAFETY: our own display, context and pbuffer, released and destroyed once.
        unsafe {
            (self.glx.glXMakeContextCurrent)(self.display, 0, 0, std::ptr::null_mut());
            (self.glx.glXDestroyPbuffer)(self.display, self.pbuffer);
            (self.glx.glXDestroyContext)(self.display, self.context);
        }
    }
}

fn entry_and_instance() -> (xr::Entry, xr::Instance, xr::SystemId) {
    // SAFETY: loads the system's OpenXR loader.
    let entry = unsafe { xr::Entry::load(&()) }.expect("the OpenXR loader");
    let mut exts = xr::ExtensionSet::default();
    exts.khr_opengl_enable = true;
    let instance = entry
        .create_instance(
            &xr::ApplicationInfo {
                application_name: "xr-test-runtime session tests",
                application_version: 1,
                engine_name: "none",
                engine_version: 0,
                api_version: xr::Version::new(1, 0, 0),
            },
            &exts,
            &[],
            &(),
        )
        .expect("create an instance");
    let system = instance
        .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
        .expect("the system");
    (entry, instance, system)
}

/// Clears `rect` of `texture` to `color` (linear), the top quarter white.
fn clear_eye(
    gl: &glow::Context,
    fbo: glow::Framebuffer,
    texture: u32,
    rect: [i32; 4],
    color: [f32; 3],
    srgb: bool,
) {
    let tex = glow::NativeTexture(std::num::NonZeroU32::new(texture).expect("a texture name"));
    let [x, y, w, h] = rect;
    // SAFETY: plain GL calls on the current context with our own framebuffer and the
    // runtime's texture.
    unsafe {
        gl.bind_framebuffer(glow::FRAMEBUFFER, Some(fbo));
        gl.framebuffer_texture_2d(
            glow::FRAMEBUFFER,
            glow::COLOR_ATTACHMENT0,
            glow::TEXTURE_2D,
            Some(tex),
            0,
        );
        assert_eq!(
            gl.check_framebuffer_status(glow::FRAMEBUFFER),
            glow::FRAMEBUFFER_COMPLETE
        );
        if srgb {
            gl.enable(glow::FRAMEBUFFER_SRGB);
        } else {
            gl.disable(glow::FRAMEBUFFER_SRGB);
        }
        gl.viewport(x, y, w, h);
        gl.enable(glow::SCISSOR_TEST);
        gl.scissor(x, y, w, h);
        gl.clear_color(color[0], color[1], color[2], 1.0);
        gl.clear(glow::COLOR_BUFFER_BIT);
        gl.scissor(x, y + h * 3 / 4, w, h - h * 3 / 4);
        gl.clear_color(1.0, 1.0, 1.0, 1.0);
        gl.clear(glow::COLOR_BUFFER_BIT);
        gl.disable(glow::SCISSOR_TEST);
        gl.bind_framebuffer(glow::FRAMEBUFFER, None);
    }
}

const EYE_COLORS: [[f32; 3]; 2] = [[0.5, 0.0, 0.0], [0.0, 0.0, 0.5]];

fn near(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-4
}

/// The frames scenario: a full session on the trace, checking what the app sees each
/// frame. With `misuse`, first calls in the wrong order and checks the errors (not under
/// the validation layer, which would rightly report them).
fn frames(misuse: bool) {
    let ctx = GlxContext::new();
    let gl = &ctx.gl;
    let (_entry, instance, system) = entry_and_instance();
    let trace = test_trace();
    let reqs = instance
        .graphics_requirements::<xr::OpenGL>(system)
        .unwrap();
    assert!(reqs.min_api_version_supported <= xr::Version::new(3, 3, 0));
    // SAFETY: the binding names our live GLX display, config, pbuffer and context.
    let (session, mut waiter, mut stream) =
        unsafe { instance.create_session::<xr::OpenGL>(system, &ctx.session_info()) }.unwrap();

    let p = |s: &str| instance.string_to_path(s).unwrap();
    let (left, right) = (p("/user/hand/left"), p("/user/hand/right"));
    let set = instance.create_action_set("test", "Test", 0).unwrap();
    let select = set
        .create_action::<bool>("select", "Select", &[left, right])
        .unwrap();
    let menu = set.create_action::<bool>("menu", "Menu", &[]).unwrap();
    let grip = set
        .create_action::<xr::Posef>("grip", "Grip", &[left, right])
        .unwrap();
    let aim = set
        .create_action::<xr::Posef>("aim", "Aim", &[left, right])
        .unwrap();
    let buzz = set
        .create_action::<xr::Haptic>("buzz", "Buzz", &[left, right])
        .unwrap();
    let simple = p("/interaction_profiles/khr/simple_controller");
    instance
        .suggest_interaction_profile_bindings(
            simple,
            &[
                xr::Binding::new(&select, p("/user/hand/left/input/select/click")),
                xr::Binding::new(&select, p("/user/hand/right/input/select/click")),
                xr::Binding::new(&menu, p("/user/hand/left/input/menu/click")),
                xr::Binding::new(&menu, p("/user/hand/right/input/menu/click")),
                xr::Binding::new(&grip, p("/user/hand/left/input/grip/pose")),
                xr::Binding::new(&grip, p("/user/hand/right/input/grip/pose")),
                xr::Binding::new(&aim, p("/user/hand/right/input/aim/pose")),
                xr::Binding::new(&buzz, p("/user/hand/left/output/haptic")),
                xr::Binding::new(&buzz, p("/user/hand/right/output/haptic")),
            ],
        )
        .unwrap();
    // Bindings for another profile too: the runtime reports the one "in use".
    instance
        .suggest_interaction_profile_bindings(
            p("/interaction_profiles/oculus/touch_controller"),
            &[xr::Binding::new(
                &select,
                p("/user/hand/right/input/trigger/value"),
            )],
        )
        .unwrap();
    // Action spaces may be made before the sets are attached (hello_xr does).
    let grip_right = grip
        .create_space(&session, right, xr::Posef::IDENTITY)
        .unwrap();
    let grip_left = grip
        .create_space(&session, left, xr::Posef::IDENTITY)
        .unwrap();
    let aim_right = aim
        .create_space(&session, right, xr::Posef::IDENTITY)
        .unwrap();
    session.attach_action_sets(&[&set]).unwrap();
    assert_eq!(
        session.attach_action_sets(&[&set]).unwrap_err(),
        xr::sys::Result::ERROR_ACTIONSETS_ALREADY_ATTACHED
    );
    assert_eq!(session.current_interaction_profile(left).unwrap(), simple);
    assert_eq!(
        session
            .current_interaction_profile(p("/user/head"))
            .unwrap(),
        xr::Path::NULL
    );

    let spaces = session.enumerate_reference_spaces().unwrap();
    for s in [
        xr::ReferenceSpaceType::VIEW,
        xr::ReferenceSpaceType::LOCAL,
        xr::ReferenceSpaceType::STAGE,
    ] {
        assert!(spaces.contains(&s), "{s:?}");
    }
    let local = session
        .create_reference_space(xr::ReferenceSpaceType::LOCAL, xr::Posef::IDENTITY)
        .unwrap();
    let stage = session
        .create_reference_space(xr::ReferenceSpaceType::STAGE, xr::Posef::IDENTITY)
        .unwrap();
    let view = session
        .create_reference_space(xr::ReferenceSpaceType::VIEW, xr::Posef::IDENTITY)
        .unwrap();
    let bounds = session
        .reference_space_bounds_rect(xr::ReferenceSpaceType::STAGE)
        .unwrap();
    assert!(bounds.is_some_and(|b| b.width > 0.0 && b.height > 0.0));

    let formats = session.enumerate_swapchain_formats().unwrap();
    assert!(formats.contains(&(GL_SRGB8_ALPHA8 as u32)), "{formats:?}");
    assert!(formats.contains(&(GL_RGBA8 as u32)), "{formats:?}");
    let views = instance
        .enumerate_view_configuration_views(system, xr::ViewConfigurationType::PRIMARY_STEREO)
        .unwrap();
    let (w, h) = (
        views[0].recommended_image_rect_width,
        views[0].recommended_image_rect_height,
    );
    assert_eq!((w, h), (320, 240));
    let sc_info = |format: u32| xr::SwapchainCreateInfo::<xr::OpenGL> {
        create_flags: xr::SwapchainCreateFlags::EMPTY,
        usage_flags: xr::SwapchainUsageFlags::COLOR_ATTACHMENT | xr::SwapchainUsageFlags::SAMPLED,
        format,
        sample_count: 1,
        width: w,
        height: h,
        face_count: 1,
        array_size: 1,
        mip_count: 1,
    };
    // What hello_xr's GL plugin picks: the runtime's first linear format.
    let mut swapchains = [
        session.create_swapchain(&sc_info(GL_RGBA8 as u32)).unwrap(),
        session.create_swapchain(&sc_info(GL_RGBA8 as u32)).unwrap(),
    ];
    let images = [
        swapchains[0].enumerate_images().unwrap(),
        swapchains[1].enumerate_images().unwrap(),
    ];
    assert!(images[0].len() >= 2 && images[0].iter().all(|t| *t != 0));
    // SAFETY: a plain GL call on the current context.
    let fbo = unsafe { gl.create_framebuffer() }.unwrap();

    if misuse {
        assert_eq!(
            session.create_swapchain(&sc_info(0x1234)).err(),
            Some(xr::sys::Result::ERROR_SWAPCHAIN_FORMAT_UNSUPPORTED)
        );
        // Raw calls: the openxr crate's wrappers refuse these orders themselves.
        let wait = xr::sys::SwapchainImageWaitInfo {
            ty: xr::sys::SwapchainImageWaitInfo::TYPE,
            next: std::ptr::null(),
            timeout: xr::Duration::INFINITE,
        };
        // SAFETY: the instance's function table, a live swapchain and a valid info.
        let r = unsafe { (instance.fp().wait_swapchain_image)(swapchains[0].as_raw(), &wait) };
        assert_eq!(
            r,
            xr::sys::Result::ERROR_CALL_ORDER_INVALID,
            "wait before acquire"
        );
        // SAFETY: as above (the release info is optional).
        let r = unsafe {
            (instance.fp().release_swapchain_image)(swapchains[0].as_raw(), std::ptr::null())
        };
        assert_eq!(
            r,
            xr::sys::Result::ERROR_CALL_ORDER_INVALID,
            "release before wait"
        );
        assert_eq!(
            session.end().unwrap_err(),
            xr::sys::Result::ERROR_SESSION_NOT_RUNNING
        );
        assert_eq!(
            session.request_exit().unwrap_err(),
            xr::sys::Result::ERROR_SESSION_NOT_RUNNING
        );
        assert_eq!(
            waiter.wait().unwrap_err(),
            xr::sys::Result::ERROR_SESSION_NOT_RUNNING
        );
    }

    let mut buf = xr::EventDataBuffer::new();
    let mut seen = Vec::new();
    let mut profile_event = false;
    let mut running = false;
    let mut ended: usize = 0;
    'main: loop {
        while let Some(ev) = instance.poll_event(&mut buf).unwrap() {
            match ev {
                xr::Event::SessionStateChanged(e) => {
                    assert_eq!(e.session(), session.as_raw());
                    seen.push(e.state());
                    match e.state() {
                        xr::SessionState::READY => {
                            if misuse {
                                assert_eq!(
                                    session.end().unwrap_err(),
                                    xr::sys::Result::ERROR_SESSION_NOT_RUNNING
                                );
                            }
                            session
                                .begin(xr::ViewConfigurationType::PRIMARY_STEREO)
                                .unwrap();
                            running = true;
                            if misuse {
                                assert_eq!(
                                    session
                                        .begin(xr::ViewConfigurationType::PRIMARY_STEREO)
                                        .unwrap_err(),
                                    xr::sys::Result::ERROR_SESSION_RUNNING
                                );
                                assert_eq!(
                                    session.end().unwrap_err(),
                                    xr::sys::Result::ERROR_SESSION_NOT_STOPPING
                                );
                                assert_eq!(
                                    stream.begin().unwrap_err(),
                                    xr::sys::Result::ERROR_CALL_ORDER_INVALID,
                                    "xrBeginFrame without xrWaitFrame"
                                );
                                assert_eq!(
                                    stream
                                        .end(
                                            xr::Time::from_nanos(1),
                                            xr::EnvironmentBlendMode::OPAQUE,
                                            &[]
                                        )
                                        .unwrap_err(),
                                    xr::sys::Result::ERROR_CALL_ORDER_INVALID,
                                    "xrEndFrame without xrBeginFrame"
                                );
                            }
                        }
                        xr::SessionState::STOPPING => {
                            session.end().unwrap();
                            running = false;
                        }
                        xr::SessionState::EXITING => break 'main,
                        _ => {}
                    }
                }
                xr::Event::InteractionProfileChanged(_) => profile_event = true,
                _ => {}
            }
        }
        if !running {
            std::thread::sleep(Duration::from_millis(5));
            continue;
        }
        let fs = waiter.wait().unwrap();
        stream.begin().unwrap();
        session.sync_actions(&[(&set).into()]).unwrap();
        let k = ended.min(trace.frames.len() - 1);
        let tf = &trace.frames[k];
        let focused = seen.last() == Some(&xr::SessionState::FOCUSED);

        // Actions follow the trace while focused.
        let sel_r = select.state(&session, right).unwrap();
        let sel_l = select.state(&session, left).unwrap();
        let sel_any = select.state(&session, xr::Path::NULL).unwrap();
        assert_eq!(sel_r.is_active, focused, "frame {k}");
        assert_eq!(sel_l.is_active, focused && tf.left.active, "frame {k}");
        if focused {
            let pulled = tf.right.trigger > 0.5;
            assert_eq!(sel_r.current_state, pulled, "frame {k}");
            assert_eq!(sel_any.current_state, pulled, "frame {k}: OR over hands");
            assert_eq!(
                sel_r.changed_since_last_sync,
                k == 20 || k == 40,
                "frame {k}"
            );
            let m = menu.state(&session, xr::Path::NULL).unwrap();
            assert_eq!(m.current_state, tf.left.menu && tf.left.active, "frame {k}");
            assert!(grip.is_active(&session, right).unwrap());
            buzz.apply_feedback(
                &session,
                right,
                &xr::HapticVibration::new()
                    .amplitude(0.5)
                    .duration(xr::Duration::MIN_HAPTIC)
                    .frequency(0.0),
            )
            .unwrap();

            let g = grip_right
                .locate(&local, fs.predicted_display_time)
                .unwrap();
            assert!(g
                .location_flags
                .contains(xr::SpaceLocationFlags::POSITION_VALID));
            assert!(near(g.pose.position.z, tf.right.grip.p[2]), "frame {k}");
            let a = aim_right.locate(&local, fs.predicted_display_time).unwrap();
            assert!(near(a.pose.position.x, 0.25));
            let gl_loc = grip_left.locate(&local, fs.predicted_display_time).unwrap();
            assert_eq!(
                gl_loc
                    .location_flags
                    .contains(xr::SpaceLocationFlags::POSITION_VALID),
                tf.left.active,
                "frame {k}: the left hand is lost from frame 45"
            );
        }
        // STAGE is LOCAL raised: LOCAL's origin is 1.6 m above the floor.
        let ls = local.locate(&stage, fs.predicted_display_time).unwrap();
        assert!(near(ls.pose.position.y, STAGE_HEIGHT_M));
        let head = view.locate(&local, fs.predicted_display_time).unwrap();
        assert!(near(head.pose.position.x, tf.head.p[0]), "frame {k}");

        if !fs.should_render {
            assert_eq!(k, 0, "only the first frame is not rendered");
            stream
                .end(
                    fs.predicted_display_time,
                    xr::EnvironmentBlendMode::OPAQUE,
                    &[],
                )
                .unwrap();
            ended += 1;
            continue;
        }
        let (vflags, eyes) = session
            .locate_views(
                xr::ViewConfigurationType::PRIMARY_STEREO,
                fs.predicted_display_time,
                &local,
            )
            .unwrap();
        assert!(vflags.contains(xr::ViewStateFlags::POSITION_VALID));
        assert_eq!(eyes.len(), 2);
        let ipd = 0.063;
        let q = head_q(k);
        let hq = glam::Quat::from_xyzw(q[0], q[1], q[2], q[3]);
        let hp = glam::Vec3::from_array(tf.head.p);
        for (i, e) in eyes.iter().enumerate() {
            let want =
                hp + hq * glam::Vec3::new(if i == 0 { -ipd / 2.0 } else { ipd / 2.0 }, 0.0, 0.0);
            let got = glam::Vec3::new(e.pose.position.x, e.pose.position.y, e.pose.position.z);
            assert!(
                (want - got).length() < 1e-4,
                "frame {k} eye {i}: {got} vs {want}"
            );
            let f = [FOV_LEFT, FOV_RIGHT][i];
            assert_eq!(
                [
                    e.fov.angle_left,
                    e.fov.angle_right,
                    e.fov.angle_up,
                    e.fov.angle_down
                ],
                f
            );
        }
        for i in 0..2 {
            let idx = swapchains[i].acquire_image().unwrap();
            swapchains[i].wait_image(xr::Duration::INFINITE).unwrap();
            clear_eye(
                gl,
                fbo,
                images[i][idx as usize],
                [0, 0, w as i32, h as i32],
                EYE_COLORS[i],
                false,
            );
            swapchains[i].release_image().unwrap();
        }
        let rect = xr::Rect2Di {
            offset: xr::Offset2Di { x: 0, y: 0 },
            extent: xr::Extent2Di {
                width: w as i32,
                height: h as i32,
            },
        };
        let pviews = [0, 1].map(|i| {
            xr::CompositionLayerProjectionView::new()
                .pose(eyes[i].pose)
                .fov(eyes[i].fov)
                .sub_image(
                    xr::SwapchainSubImage::new()
                        .swapchain(&swapchains[i])
                        .image_array_index(0)
                        .image_rect(rect),
                )
        });
        stream
            .end(
                fs.predicted_display_time,
                xr::EnvironmentBlendMode::OPAQUE,
                &[&xr::CompositionLayerProjection::new()
                    .space(&local)
                    .views(&pviews)],
            )
            .unwrap();
        ended += 1;
    }
    assert!(
        profile_event,
        "XrEventDataInteractionProfileChanged after attaching"
    );
    assert_eq!(ended as u64, FRAMES);
    use xr::SessionState as S;
    assert_eq!(
        seen,
        [
            S::IDLE,
            S::READY,
            S::SYNCHRONIZED,
            S::VISIBLE,
            S::FOCUSED,
            S::VISIBLE,
            S::SYNCHRONIZED,
            S::STOPPING,
            S::IDLE,
            S::EXITING
        ]
    );
    // Tear down in the app's order: swapchains and session while the context lives.
    drop(swapchains);
    drop((grip_right, grip_left, aim_right, local, stage, view));
    drop((waiter, stream, session));
    // SAFETY: a plain GL call on the current context.
    unsafe { gl.delete_framebuffer(fbo) };
}

/// An sRGB-only runtime: one side-by-side sRGB swapchain for both eyes, drawn with
/// GL_FRAMEBUFFER_SRGB; the child makes the end file after 20 frames and expects the
/// runtime to stop the session.
fn srgb_end_file() {
    let ctx = GlxContext::new();
    let gl = &ctx.gl;
    let (_entry, instance, system) = entry_and_instance();
    instance
        .graphics_requirements::<xr::OpenGL>(system)
        .unwrap();
    // SAFETY: the binding names our live GLX objects.
    let (session, mut waiter, mut stream) =
        unsafe { instance.create_session::<xr::OpenGL>(system, &ctx.session_info()) }.unwrap();
    let formats = session.enumerate_swapchain_formats().unwrap();
    let linear = [0x8058u32, 0x8059, 0x881A];
    assert!(
        formats.iter().all(|f| !linear.contains(f)),
        "srgb_only: no linear colour formats in {formats:?}"
    );
    assert_eq!(formats[0], GL_SRGB8_ALPHA8 as u32);
    let (w, h) = (320i32, 240i32);
    let mut sc = session
        .create_swapchain(&xr::SwapchainCreateInfo::<xr::OpenGL> {
            create_flags: xr::SwapchainCreateFlags::EMPTY,
            usage_flags: xr::SwapchainUsageFlags::COLOR_ATTACHMENT,
            format: GL_SRGB8_ALPHA8 as u32,
            sample_count: 1,
            width: 2 * w as u32,
            height: h as u32,
            face_count: 1,
            array_size: 1,
            mip_count: 1,
        })
        .unwrap();
    let images = sc.enumerate_images().unwrap();
    let local = session
        .create_reference_space(xr::ReferenceSpaceType::LOCAL, xr::Posef::IDENTITY)
        .unwrap();
    // SAFETY: a plain GL call on the current context.
    let fbo = unsafe { gl.create_framebuffer() }.unwrap();
    let end_file = Settings::load(Path::new(
        &std::env::var(screwsplit_xr_test_runtime::CONFIG_ENV).unwrap(),
    ))
    .unwrap()
    .end_file
    .unwrap();
    let mut buf = xr::EventDataBuffer::new();
    let mut running = false;
    let mut ended = 0;
    'main: loop {
        while let Some(ev) = instance.poll_event(&mut buf).unwrap() {
            if let xr::Event::SessionStateChanged(e) = ev {
                match e.state() {
                    xr::SessionState::READY => {
                        session
                            .begin(xr::ViewConfigurationType::PRIMARY_STEREO)
                            .unwrap();
                        running = true;
                    }
                    xr::SessionState::STOPPING => {
                        session.end().unwrap();
                        running = false;
                    }
                    xr::SessionState::EXITING => break 'main,
                    _ => {}
                }
            }
        }
        if !running {
            std::thread::sleep(Duration::from_millis(5));
            continue;
        }
        assert!(
            ended < 40,
            "the runtime did not stop after the end file appeared"
        );
        let fs = waiter.wait().unwrap();
        stream.begin().unwrap();
        if !fs.should_render {
            stream
                .end(
                    fs.predicted_display_time,
                    xr::EnvironmentBlendMode::OPAQUE,
                    &[],
                )
                .unwrap();
            ended += 1;
            continue;
        }
        let (_, eyes) = session
            .locate_views(
                xr::ViewConfigurationType::PRIMARY_STEREO,
                fs.predicted_display_time,
                &local,
            )
            .unwrap();
        let idx = sc.acquire_image().unwrap();
        sc.wait_image(xr::Duration::INFINITE).unwrap();
        for (i, color) in EYE_COLORS.iter().enumerate() {
            clear_eye(
                gl,
                fbo,
                images[idx as usize],
                [i as i32 * w, 0, w, h],
                *color,
                true,
            );
        }
        sc.release_image().unwrap();
        let pviews =
            [0, 1].map(|i| {
                xr::CompositionLayerProjectionView::new()
                    .pose(eyes[i].pose)
                    .fov(eyes[i].fov)
                    .sub_image(xr::SwapchainSubImage::new().swapchain(&sc).image_rect(
                        xr::Rect2Di {
                            offset: xr::Offset2Di {
                                x: i as i32 * w,
                                y: 0,
                            },
                            extent: xr::Extent2Di {
                                width: w,
                                height: h,
                            },
                        },
                    ))
            });
        stream
            .end(
                fs.predicted_display_time,
                xr::EnvironmentBlendMode::OPAQUE,
                &[&xr::CompositionLayerProjection::new()
                    .space(&local)
                    .views(&pviews)],
            )
            .unwrap();
        ended += 1;
        if ended == 20 {
            std::fs::write(&end_file, "end").unwrap();
        }
    }
    drop(sc);
    // SAFETY: a plain GL call on the current context.
    unsafe { gl.delete_framebuffer(fbo) };
}

fn refuse() {
    let ctx = GlxContext::new();
    let (_entry, instance, system) = entry_and_instance();
    instance
        .graphics_requirements::<xr::OpenGL>(system)
        .unwrap();
    // SAFETY: the binding names our live GLX objects.
    let r = unsafe { instance.create_session::<xr::OpenGL>(system, &ctx.session_info()) };
    assert_eq!(
        r.err(),
        Some(xr::sys::Result::ERROR_GRAPHICS_DEVICE_INVALID)
    );
}

/// Runs one session to its end: `exit_after` frames then `xrRequestExitSession`, or until
/// the runtime stops it. Returns the frames submitted.
fn run_simple_session(
    ctx: &GlxContext,
    instance: &xr::Instance,
    system: xr::SystemId,
    exit_after: Option<usize>,
) -> usize {
    instance
        .graphics_requirements::<xr::OpenGL>(system)
        .unwrap();
    // SAFETY: the binding names our live GLX objects.
    let (session, mut waiter, mut stream) =
        unsafe { instance.create_session::<xr::OpenGL>(system, &ctx.session_info()) }.unwrap();
    let local = session
        .create_reference_space(xr::ReferenceSpaceType::LOCAL, xr::Posef::IDENTITY)
        .unwrap();
    let mut sc = session
        .create_swapchain(&xr::SwapchainCreateInfo::<xr::OpenGL> {
            create_flags: xr::SwapchainCreateFlags::EMPTY,
            usage_flags: xr::SwapchainUsageFlags::COLOR_ATTACHMENT,
            format: GL_SRGB8_ALPHA8 as u32,
            sample_count: 1,
            width: 64,
            height: 64,
            face_count: 1,
            array_size: 2,
            mip_count: 1,
        })
        .unwrap();
    let mut buf = xr::EventDataBuffer::new();
    let mut running = false;
    let mut ended = 0;
    'main: loop {
        while let Some(ev) = instance.poll_event(&mut buf).unwrap() {
            if let xr::Event::SessionStateChanged(e) = ev {
                match e.state() {
                    xr::SessionState::READY => {
                        session
                            .begin(xr::ViewConfigurationType::PRIMARY_STEREO)
                            .unwrap();
                        running = true;
                    }
                    xr::SessionState::STOPPING => {
                        session.end().unwrap();
                        running = false;
                    }
                    xr::SessionState::EXITING => break 'main,
                    _ => {}
                }
            }
        }
        if !running {
            std::thread::sleep(Duration::from_millis(5));
            continue;
        }
        let fs = waiter.wait().unwrap();
        stream.begin().unwrap();
        let mut layers_ok = false;
        if fs.should_render {
            let (_, eyes) = session
                .locate_views(
                    xr::ViewConfigurationType::PRIMARY_STEREO,
                    fs.predicted_display_time,
                    &local,
                )
                .unwrap();
            sc.acquire_image().unwrap();
            sc.wait_image(xr::Duration::INFINITE).unwrap();
            sc.release_image().unwrap();
            let pviews = [0, 1].map(|i| {
                xr::CompositionLayerProjectionView::new()
                    .pose(eyes[i].pose)
                    .fov(eyes[i].fov)
                    .sub_image(
                        xr::SwapchainSubImage::new()
                            .swapchain(&sc)
                            .image_array_index(i as u32)
                            .image_rect(xr::Rect2Di {
                                offset: xr::Offset2Di { x: 0, y: 0 },
                                extent: xr::Extent2Di {
                                    width: 64,
                                    height: 64,
                                },
                            }),
                    )
            });
            stream
                .end(
                    fs.predicted_display_time,
                    xr::EnvironmentBlendMode::OPAQUE,
                    &[&xr::CompositionLayerProjection::new()
                        .space(&local)
                        .views(&pviews)],
                )
                .unwrap();
            layers_ok = true;
        }
        if !layers_ok {
            stream
                .end(
                    fs.predicted_display_time,
                    xr::EnvironmentBlendMode::OPAQUE,
                    &[],
                )
                .unwrap();
        }
        ended += 1;
        if Some(ended) == exit_after {
            session.request_exit().unwrap();
        }
    }
    ended
}

fn again() {
    let ctx = GlxContext::new();
    {
        let (_entry, instance, system) = entry_and_instance();
        assert_eq!(run_simple_session(&ctx, &instance, system, None), 5);
        assert_eq!(run_simple_session(&ctx, &instance, system, Some(3)), 3);
    }
    let (_entry, instance, system) = entry_and_instance();
    assert_eq!(run_simple_session(&ctx, &instance, system, None), 5);
}
