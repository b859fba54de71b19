//! The editor in a real window: Xvfb + Mesa's software GL. Starts the editor (this test
//! binary re-run as the editor process), scripts it, reads back screenshots, kills it and
//! restores its recovery file. The screenshots are kept under the target folder's
//! `tmp/gui-*` as test artifacts.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The editor process the GUI tests start (not a test of its own: it runs only with
/// `SCREWSPLIT_GUI_CHILD` set, from the tests below).
#[test]
#[ignore = "started by the GUI tests as the editor process"]
fn gui_child() {
    assert!(
        std::env::var_os("SCREWSPLIT_GUI_CHILD").is_some(),
        "the GUI tests run this; it is not meant to be run by hand"
    );
    screwsplit_app::editor::run_with(None, true).expect("the editor runs");
}

pub(crate) struct Xvfb {
    child: Child,
    display: String,
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub(crate) fn xvfb(n: u32) -> Xvfb {
    let display = format!(":{n}");
    let child = Command::new("Xvfb")
        .args([
            display.as_str(),
            "-screen",
            "0",
            "1280x800x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb is missing: scripts/test.sh installs it (apt-get install xvfb)");
    let sock = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
    let t = Instant::now();
    while !sock.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "Xvfb {display} did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    Xvfb { child, display }
}

pub(crate) fn display_number(salt: u32) -> u32 {
    // Distinct per test and per process so parallel runs do not collide.
    200 + (std::process::id() % 400) * 2 + salt
}

fn editor(x: &Xvfb, data: &Path, out: &Path, script: &str) -> Child {
    editor_with(x, data, out, script, &[])
}

/// [`editor`] with more environment variables (the VR tests' runtime settings).
pub(crate) fn editor_with(
    x: &Xvfb,
    data: &Path,
    out: &Path,
    script: &str,
    env: &[(&str, &std::ffi::OsStr)],
) -> Child {
    let mut c = Command::new(std::env::current_exe().unwrap());
    for (k, v) in env {
        c.env(k, v);
    }
    c.args([
        "--exact",
        "gui::gui_child",
        "--ignored",
        "--nocapture",
        "--test-threads=1",
    ])
    .env("DISPLAY", &x.display)
    .env_remove("WAYLAND_DISPLAY")
    .env("LIBGL_ALWAYS_SOFTWARE", "1")
    .env("SCREWSPLIT_GUI_CHILD", "1")
    .env("SCREWSPLIT_DATA_DIR", data)
    .env("SCREWSPLIT_SCRIPT", script)
    .env("SCREWSPLIT_SCRIPT_OUT", out)
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap()
}

/// Waits for the editor child to exit successfully within `secs`. Its stderr is drained
/// on a thread from the start: a child that logs more than a pipe holds (64 KiB) would
/// otherwise block on its next write and look hung. On failure or timeout the message
/// carries the end of that log.
pub(crate) fn wait_exit(mut c: Child, secs: u64) {
    let drain = c.stderr.take().map(|mut e| {
        std::thread::spawn(move || {
            use std::io::Read;
            let mut buf = Vec::new();
            let _ = e.read_to_end(&mut buf);
            String::from_utf8_lossy(&buf).into_owned()
        })
    });
    let log = |drain: Option<std::thread::JoinHandle<String>>| {
        let all = drain.and_then(|d| d.join().ok()).unwrap_or_default();
        let start = all.len().saturating_sub(8000);
        let start = (start..all.len())
            .find(|&i| all.is_char_boundary(i))
            .unwrap_or(0);
        all[start..].to_string()
    };
    let t = Instant::now();
    loop {
        if let Some(st) = c.try_wait().unwrap() {
            let err = log(drain);
            assert!(st.success(), "the editor failed: {st}\n{err}");
            return;
        }
        if t.elapsed() > Duration::from_secs(secs) {
            let _ = c.kill();
            let _ = c.wait();
            panic!(
                "the editor did not finish its script in {secs} s; its stderr ends:\n{}",
                log(drain)
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

pub(crate) fn artifacts(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub(crate) fn hue(p: &[u8]) -> Option<f64> {
    let (r, g, b) = (p[0] as f64, p[1] as f64, p[2] as f64);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    if max < 40.0 || max - min < 40.0 {
        return None; // dark or grey: background, wires, text
    }
    let d = max - min;
    let h = if max == r {
        60.0 * (((g - b) / d).rem_euclid(6.0))
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    Some(h)
}

/// Pixels of the viewport (between the side panels) whose hue lies within 15° of `h`.
fn count_hue(img: &image::RgbaImage, h: f64) -> usize {
    let (w, ht) = img.dimensions();
    let mut n = 0;
    for y in 40..ht.saturating_sub(40) {
        for x in (w / 4)..(w * 3 / 4) {
            if let Some(q) = hue(&img.get_pixel(x, y).0) {
                let d = (q - h).abs();
                if d.min(360.0 - d) < 15.0 {
                    n += 1;
                }
            }
        }
    }
    n
}

pub(crate) fn differs_from_background(img: &image::RgbaImage) -> f64 {
    let bg = [38i32, 40, 46];
    let (w, h) = img.dimensions();
    let (mut n, mut all) = (0usize, 0usize);
    for y in 40..h.saturating_sub(40) {
        for x in (w / 4)..(w * 3 / 4) {
            let p = img.get_pixel(x, y).0;
            let d: i32 = (0..3).map(|k| (p[k] as i32 - bg[k]).abs()).sum();
            all += 1;
            if d > 60 {
                n += 1;
            }
        }
    }
    n as f64 / all as f64
}

fn hue_of(rgb: [u8; 3]) -> f64 {
    hue(&rgb).unwrap()
}

#[test]
fn the_editor_draws_the_demo_and_the_parts_of_two_cuts() {
    let x = xvfb(display_number(0));
    let out = artifacts("gui-shots");
    let data = out.join("data");
    let c = editor(
        &x,
        &data,
        &out,
        "frames:10;shot:01-demo;preview:85,45,5,1,0,0;frames:5;shot:02-preview;cut;wait;\
         preview:0,75,0,0,1,0,60;cut;wait;frames:5;shot:03-two-cuts;dump:tree;quit",
    );
    wait_exit(c, 240);
    eprintln!("screenshots in {}", out.display());
    let dump: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tree.json")).unwrap()).unwrap();
    assert_eq!(dump["errors"], Value::Array(vec![]));
    assert_eq!(dump["cuts"], 2);
    assert_eq!(dump["parts"].as_array().unwrap().len(), 3);

    let demo = image::open(out.join("01-demo.png")).unwrap().to_rgba8();
    let cut = image::open(out.join("03-two-cuts.png")).unwrap().to_rgba8();
    // The model covers a good part of the viewport and differs from the background.
    let cover = differs_from_background(&demo);
    assert!(
        cover > 0.10,
        "the model covers only {:.1}% of the view",
        cover * 100.0
    );
    // Before cutting: one part (tinted as too big for the printer), so no part colours.
    let palette = screwsplit_app::editor::viewport::PALETTE;
    let blue = hue_of(palette[0]);
    let orange = hue_of(palette[1]);
    let px = (cut.width() * cut.height()) as usize;
    assert!(count_hue(&demo, blue) < px / 1000, "blue before any cut");
    // After two cuts: the arm (first part colour) and the head (second) are on screen.
    let nb = count_hue(&cut, blue);
    let no = count_hue(&cut, orange);
    assert!(nb > px / 500, "only {nb} pixels of the first part colour");
    assert!(no > px / 100, "only {no} pixels of the second part colour");
}

#[test]
fn a_killed_editor_restores_the_same_parts() {
    let x = xvfb(display_number(1));
    let out = artifacts("gui-restore");
    let data = out.join("data");
    let mut c = editor(
        &x,
        &data,
        &out,
        "preview:85,45,5,1,0,0;cut;wait;dump:before;touch:ready;hold",
    );
    let t = Instant::now();
    while !out.join("ready").exists() {
        if let Some(st) = c.try_wait().unwrap() {
            panic!("the editor exited early: {st}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(240),
            "the editor never got ready"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // Kill it mid-session: no chance to clean up.
    c.kill().unwrap();
    c.wait().unwrap();
    let recovery = data.join("recovery.screwsplit");
    assert!(recovery.exists(), "no recovery file after a command");

    let c = editor(
        &x,
        &data,
        &out,
        "frames:3;restore;wait;frames:3;dump:after;quit",
    );
    wait_exit(c, 240);
    let read = |n: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(n)).unwrap()).unwrap()
    };
    let (before, after) = (read("before.json"), read("after.json"));
    assert_eq!(after["errors"], Value::Array(vec![]));
    assert_eq!(before["parts"].as_array().unwrap().len(), 2);
    assert_eq!(before["parts"], after["parts"], "restored parts differ");
    // A clean quit removes the recovery file.
    assert!(
        !recovery.exists(),
        "the recovery file outlived a clean quit"
    );
}

/// Viewport pixels of a saturated red (the collision region I: its mesh and its points).
fn count_red(img: &image::RgbaImage) -> usize {
    let (w, ht) = img.dimensions();
    let mut n = 0;
    for y in 40..ht.saturating_sub(40) {
        for x in (w / 4)..(w * 3 / 4) {
            let [r, g, b, _] = img.get_pixel(x, y).0;
            if r >= 170 && g <= 90 && b <= 90 && r as i32 - (g.max(b) as i32) >= 110 {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn the_editor_highlights_the_collision_region_in_red() {
    let x = xvfb(display_number(2));
    let out = artifacts("gui-collision");
    let data = out.join("data");
    // A printer large enough that no part is tinted as too big (the tint is red too).
    let c = editor(
        &x,
        &data,
        &out,
        "frames:5;printer:1000,1000,1000;wait;preview:85,45,5,1,0,0,30;frames:5;shot:01-arm;\
         preview:45,-100,25,0,0,1,30;method:swept;frames:5;shot:02-belly-preview;cut;wait;\
         select:1;frames:5;shot:03-belly-built;dump:tree;quit",
    );
    wait_exit(c, 240);
    eprintln!("screenshots in {}", out.display());
    let dump: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tree.json")).unwrap()).unwrap();
    assert_eq!(dump["errors"], Value::Array(vec![]));
    let shot = |n: &str| image::open(out.join(n)).unwrap().to_rgba8();
    let arm = count_red(&shot("01-arm.png"));
    let preview = count_red(&shot("02-belly-preview.png"));
    let built = count_red(&shot("03-belly-built.png"));
    let px = 1400 * 900 / 2;
    // The arm screws out freely: nothing red. The belly: I's points in the preview, and
    // I's mesh after the swept check of the built cut.
    assert!(arm < px / 10000, "{arm} red pixels for a free arm");
    assert!(
        preview > 100,
        "only {preview} red pixels in the colliding preview"
    );
    assert!(
        built > 100,
        "only {built} red pixels for the built colliding cut"
    );
}
