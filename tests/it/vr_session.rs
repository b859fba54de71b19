//! The VR mode end to end, without a headset: the editor (this test binary re-run as the
//! editor process, under Xvfb + Mesa) enters VR through the real Khronos loader and our
//! test runtime (`xr-test-runtime`), renders both eyes, and a recorded two-handed session
//! cuts, undoes, redoes and leaves; the desktop sees all of it and undoes the cut after.
//! Also: the session under the core validation layer with a quirky runtime (sRGB-only
//! swapchains, an asymmetric field of view, 72 Hz), and the words shown when there is no
//! loader, no runtime, no headset, or a refused session.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use serde_json::Value;

use screwsplit_xr_test_runtime::{self as xrt, Fov, Settings};

use crate::gui::{artifacts, display_number, editor_with, wait_exit, xvfb};
use crate::support::data;

/// Writes the runtime's manifest and settings into `dir`; the environment for the editor.
fn runtime(dir: &Path, settings: &Settings) -> Vec<(&'static str, PathBuf)> {
    let lib = xrt::find_built_library().expect("the test runtime is built with the tests");
    let manifest = dir.join("runtime.json");
    xrt::write_manifest(&lib, &manifest).unwrap();
    let config = dir.join("settings.json");
    xrt::write_settings(settings, &config).unwrap();
    vec![("XR_RUNTIME_JSON", manifest), (xrt::CONFIG_ENV, config)]
}

fn env_refs<'a>(v: &'a [(&'static str, PathBuf)]) -> Vec<(&'static str, &'a OsStr)> {
    v.iter().map(|(k, p)| (*k, p.as_os_str())).collect()
}

fn read(out: &Path, n: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join(n)).unwrap()).unwrap()
}

fn png(p: &Path) -> image::RgbaImage {
    image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_rgba8()
}

/// Share of pixels that differ from the headset's clear colour.
fn covered(img: &image::RgbaImage) -> f64 {
    let bg = [38i32, 40, 46];
    let n = img
        .pixels()
        .filter(|p| (0..3).map(|k| (p.0[k] as i32 - bg[k]).abs()).sum::<i32>() > 40)
        .count();
    n as f64 / (img.width() * img.height()) as f64
}

#[test]
fn the_editor_enters_vr_and_the_headset_edits_the_shared_document() {
    let x = xvfb(display_number(3));
    let out = artifacts("vr-session");
    let data_dir = out.join("data");
    let xr_out = out.join("xr");
    std::fs::create_dir_all(&xr_out).unwrap();
    let settings = Settings {
        eye_size: [320, 240],
        profile: "oculus/touch_controller".into(),
        trace: Some(data("vr").join("session-grab-cut-undo-redo-leave.json")),
        out_dir: Some(xr_out.clone()),
        write_frames: vec![100],
        ..Settings::default()
    };
    let env = runtime(&out, &settings);
    let c = editor_with(
        &x,
        &data_dir,
        &out,
        "frames:5;vr:enter;vrframes:120;frameall;frames:3;shot:01-desktop-during-vr;\
         vrframes:380;dump:vr-cut;vrframes:520;dump:vr-undone;vrframes:630;dump:vr-redone;\
         vrend;frames:3;dump:after-vr;undo;wait;frames:3;dump:after-undo;quit",
        &env_refs(&env),
    );
    wait_exit(c, 300);
    let after = read(&out, "after-vr.json");
    assert_eq!(after["errors"], Value::Array(vec![]), "{after}");
    let vr = &after["vr"];
    assert!(vr["frames"].as_u64().unwrap() >= 600, "{vr}");
    assert_eq!(vr["ended"], "left VR", "{vr}");
    // The trace cuts by frame 200, presses Undo at 403, Redo at 553 and Leave at 653.
    for (name, cuts) in [("vr-cut", 1), ("vr-undone", 0), ("vr-redone", 1)] {
        let d = read(&out, &format!("{name}.json"));
        assert_eq!(d["cuts"], cuts, "{name}: {d}");
        assert!(d["vr"]["ended"].is_null(), "{name}: still in VR: {d}");
    }
    // The headset cut, undid and redid: one cut, kept after leaving VR.
    assert_eq!(after["cuts"], 1, "{after}");
    assert_eq!(after["parts"].as_array().unwrap().len(), 2);
    // The desktop's undo then removes it.
    let undone = read(&out, "after-undo.json");
    assert_eq!(undone["cuts"], 0, "{undone}");
    // Both eyes show the model, from different places.
    let left = png(&xr_out.join("frame-00100-view0.png"));
    let right = png(&xr_out.join("frame-00100-view1.png"));
    assert!(
        covered(&left) > 0.03 && covered(&right) > 0.03,
        "{} {}",
        covered(&left),
        covered(&right)
    );
    assert_ne!(
        left.as_raw(),
        right.as_raw(),
        "the two eyes see the same picture"
    );
    // The desktop showed the headset and the hands meanwhile (yellow frustum, cyan rays).
    let desk = png(&out.join("01-desktop-during-vr.png"));
    let yellow = desk
        .pixels()
        .filter(|p| p.0[0] > 200 && p.0[1] > 180 && p.0[2] < 140)
        .count();
    assert!(
        yellow > 20,
        "no headset drawn on the desktop ({yellow} pixels)"
    );
    // The runtime saw frames at its period.
    let log = std::fs::read_to_string(xr_out.join("frames.jsonl")).unwrap();
    assert!(log.lines().count() >= 600);
}

#[test]
fn a_quirky_runtime_under_the_validation_layer_reports_no_errors() {
    let x = xvfb(display_number(4));
    let out = artifacts("vr-quirks");
    let xr_out = out.join("xr");
    std::fs::create_dir_all(&xr_out).unwrap();
    let settings = Settings {
        eye_size: [256, 256],
        period_ms: 1000.0 / 72.0,
        srgb_only: true,
        fov: Fov {
            left: [-0.9, 0.7, 0.8, -0.9],
            right: [-0.7, 0.9, 0.8, -0.9],
        },
        out_dir: Some(xr_out.clone()),
        write_frames: vec![50],
        end_file: Some(out.join("end-now")),
        ..Settings::default()
    };
    let mut env = runtime(&out, &settings);
    let log = out.join("validation.txt");
    env.push((
        "XR_ENABLE_API_LAYERS",
        "XR_APILAYER_LUNARG_core_validation".into(),
    ));
    env.push(("XR_CORE_VALIDATION_EXPORT_TYPE", "text".into()));
    env.push(("XR_CORE_VALIDATION_FILE_NAME", log.clone()));
    let c = editor_with(
        &x,
        &out.join("data"),
        &out,
        "frames:5;vr:enter;vrframes:70;vr:leave;vrend;frames:3;dump:tree;\
         vr:enter;vrframes:20;touch:end-now;vrend;frames:3;dump:ended;quit",
        &env_refs(&env),
    );
    wait_exit(c, 300);
    let dump = read(&out, "tree.json");
    assert_eq!(dump["errors"], Value::Array(vec![]), "{dump}");
    assert!(dump["vr"]["frames"].as_u64().unwrap() >= 60, "{dump}");
    assert_eq!(dump["vr"]["format"], "sRGB");
    let period = dump["vr"]["period_ms"].as_f64().unwrap();
    assert!((period - 1000.0 / 72.0).abs() < 0.1, "period {period} ms");
    let errors = std::fs::read_to_string(&log)
        .map(|t| t.matches("VALID_ERROR").count())
        .unwrap_or(0);
    assert_eq!(
        errors,
        0,
        "{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let left = png(&xr_out.join("frame-00050-view0.png"));
    assert!(covered(&left) > 0.03);
    // A second session in the same editor, which the runtime ends: the editor says so.
    let ended = read(&out, "ended.json");
    assert_eq!(ended["errors"], Value::Array(vec![]), "{ended}");
    assert_eq!(
        ended["vr"]["ended"], "the runtime ended the session",
        "{ended}"
    );
    let said: Vec<&str> = ended["messages"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|m| m.as_str())
        .filter(|m| m.starts_with("VR ended"))
        .collect();
    assert_eq!(
        said,
        [
            "VR ended (left VR); everything is kept",
            "VR ended (the runtime ended the session); everything is kept"
        ],
        "{ended}"
    );
}

#[test]
fn without_a_loader_runtime_or_headset_the_editor_says_which_and_goes_on() {
    let x = xvfb(display_number(5));
    /// (case, runtime settings, environment changes, words the message has)
    type Case = (
        &'static str,
        Settings,
        Vec<(&'static str, PathBuf)>,
        &'static str,
    );
    let cases: [Case; 4] = [
        (
            "no-loader",
            Settings::default(),
            vec![(
                "SCREWSPLIT_OPENXR_LOADER",
                "/nonexistent/libopenxr_loader.so.1".into(),
            )],
            "loader is not installed",
        ),
        (
            "no-runtime",
            Settings::default(),
            vec![("XR_RUNTIME_JSON", "/nonexistent/runtime.json".into())],
            "install and start SteamVR or Monado",
        ),
        (
            "no-headset",
            Settings {
                form_factor_unavailable: true,
                ..Settings::default()
            },
            vec![],
            "finds no headset",
        ),
        (
            "refused",
            Settings {
                refuse_session: true,
                ..Settings::default()
            },
            vec![],
            "refused the session",
        ),
    ];
    for (name, settings, extra, words) in cases {
        let out = artifacts(&format!("vr-{name}"));
        let mut env = runtime(&out, &settings);
        for (k, v) in extra {
            env.retain(|(e, _)| *e != k);
            env.push((k, v));
        }
        let c = editor_with(
            &x,
            &out.join("data"),
            &out,
            "frames:3;vr:enter;vrend;frames:2;preview:85,45,5,1,0,0;cut;wait;dump:tree;quit",
            &env_refs(&env),
        );
        wait_exit(c, 120);
        let dump = read(&out, "tree.json");
        let errors: Vec<String> = dump["errors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e.as_str().unwrap_or_default().to_string())
            .collect();
        assert!(
            errors
                .iter()
                .any(|e| e.starts_with("VR: ") && e.contains(words)),
            "{name}: {errors:?}"
        );
        // The desktop goes on: the cut after it works.
        assert_eq!(dump["cuts"], 1, "{name}: {dump}");
    }
}
