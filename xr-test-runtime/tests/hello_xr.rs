//! Khronos's own sample, `hello_xr -g OpenGL` (Debian `libopenxr-utils`), on the runtime:
//! it runs until the runtime ends the session and exits cleanly, with and without the
//! core validation layer (zero validation errors). hello_xr 1.0.20's GL window needs the
//! XF86VidMode extension, so it runs under Xorg with the dummy driver, not Xvfb.

mod common;

use std::process::Command;
use std::time::Duration;

use common::{
    display_number, json_lines, read_png, states, validation_errors, wait_output, xorg_dummy,
    Scratch, LIFECYCLE,
};
use screwsplit_xr_test_runtime::Settings;

const FRAMES: u64 = 90;

fn run_hello_xr(name: &str, salt: u32, validation: bool) -> Scratch {
    let out_dir = Scratch::out_dir(name);
    let settings = Settings {
        end_after_frames: Some(FRAMES),
        out_dir: Some(out_dir.clone()),
        write_frames: vec![60],
        ..Settings::default()
    };
    let scratch = Scratch::new(name, &settings);
    let x = xorg_dummy(display_number(salt), &scratch.dir);
    let mut cmd = Command::new("hello_xr");
    cmd.args(["-g", "OpenGL", "-vc", "Stereo"])
        .current_dir(&scratch.dir)
        .env("DISPLAY", &x.display)
        .env("LIBGL_ALWAYS_SOFTWARE", "1")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("XR_ENABLE_API_LAYERS");
    for (k, v) in scratch.env() {
        cmd.env(k, v);
    }
    if validation {
        for (k, v) in scratch.validation_env() {
            cmd.env(k, v);
        }
    }
    if Command::new("hello_xr").arg("--help").output().is_err() {
        panic!(
            "hello_xr is missing: scripts/test.sh installs it (apt-get install libopenxr-utils)"
        );
    }
    let out = wait_output(cmd, Duration::from_secs(60));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "hello_xr failed ({}):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        out.status
    );
    assert!(
        stdout.contains("XR_SESSION_STATE_IDLE->XR_SESSION_STATE_EXITING"),
        "hello_xr did not see the session exit:\n{stdout}"
    );
    if validation {
        assert!(
            stderr.contains("Core Validation output type"),
            "the validation layer was not loaded (apt-get install openxr-layer-corevalidation):\n{stderr}"
        );
    }
    drop(x);

    assert_eq!(states(&out_dir), LIFECYCLE);
    let frames = json_lines(&out_dir.join("frames.jsonl"));
    assert!(frames.len() as u64 >= 60, "{} frames", frames.len());
    assert_eq!(frames.len() as u64, FRAMES, "end_after_frames = {FRAMES}");
    let rendered = frames
        .iter()
        .filter(|f| f["layers"] == serde_json::json!(["projection"]))
        .count();
    assert!(
        rendered as u64 >= FRAMES - 2,
        "{rendered} frames had a projection layer"
    );
    // hello_xr picks the first linear format the runtime offers.
    assert_eq!(frames[60]["views"][0]["format_name"], "GL_RGBA8");
    // Its picture: cubes on a dark slate grey background, different in each eye.
    let (w, h, left) = read_png(&out_dir.join("frame-00060-view0.png"));
    let (_, _, right) = read_png(&out_dir.join("frame-00060-view1.png"));
    assert_eq!((w, h), (640, 480));
    let bg = [left[0], left[1], left[2]];
    let not_bg = left.chunks(4).filter(|p| p[..3] != bg).count();
    assert!(
        not_bg > (w * h / 50) as usize,
        "hello_xr's cubes should cover part of the image ({not_bg} pixels)"
    );
    assert_ne!(left, right, "the two eyes see different images");
    eprintln!(
        "hello_xr: {} frames, {rendered} with a projection layer",
        frames.len()
    );
    scratch
}

#[test]
fn hello_xr_runs_until_the_runtime_ends_the_session() {
    run_hello_xr("hello-xr", 2, false);
}

#[test]
fn hello_xr_under_the_core_validation_layer_has_no_errors() {
    let scratch = run_hello_xr("hello-xr-validation", 3, true);
    let (errors, warnings, text) = validation_errors(&scratch.validation_log());
    assert_eq!(errors, 0, "validation errors:\n{text}");
    eprintln!("hello_xr under core validation: {errors} errors, {warnings} warnings");
}
