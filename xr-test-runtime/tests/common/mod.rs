//! Shared helpers of the runtime's tests: a scratch folder with the manifest and settings,
//! a child process per OpenXR scenario (the loader allows one instance per process and
//! reads `XR_RUNTIME_JSON` from the environment), and X servers (Xvfb, Xorg + dummy).

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use screwsplit_xr_test_runtime::{self as rt, Settings};

/// The environment variable naming the scenario a child process runs.
pub const SCENARIO_ENV: &str = "SCREWSPLIT_XR_TEST_SCENARIO";

/// A fresh scratch folder under cargo's target tmp dir, with the runtime manifest.
pub struct Scratch {
    pub dir: PathBuf,
    pub manifest: PathBuf,
    pub settings: PathBuf,
}

impl Scratch {
    /// The folder `new(name, ..)` makes.
    pub fn path(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("xr-runtime-{name}-{}", std::process::id()))
    }

    pub fn new(name: &str, settings: &Settings) -> Scratch {
        let dir = Scratch::path(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create the scratch folder");
        let lib = rt::find_built_library().expect(
            "the runtime library is built with this crate (target/<profile>/deps/\
             libscrewsplit_xr_test_runtime.so); set SCREWSPLIT_XR_RUNTIME_LIB to override",
        );
        let manifest = dir.join("runtime.json");
        rt::write_manifest(&lib, &manifest).expect("write the manifest");
        let settings_path = dir.join("settings.json");
        rt::write_settings(settings, &settings_path).expect("write the settings");
        Scratch {
            dir,
            manifest,
            settings: settings_path,
        }
    }

    /// The output folder the settings should name.
    pub fn out_dir(name: &str) -> PathBuf {
        Scratch::path(name).join("out")
    }

    /// The environment that points the loader at this runtime and settings.
    pub fn env(&self) -> Vec<(String, String)> {
        vec![
            (
                "XR_RUNTIME_JSON".into(),
                self.manifest.to_string_lossy().into_owned(),
            ),
            (
                rt::CONFIG_ENV.into(),
                self.settings.to_string_lossy().into_owned(),
            ),
        ]
    }

    /// The environment that enables Khronos's core validation layer, logging to a file.
    pub fn validation_env(&self) -> Vec<(String, String)> {
        vec![
            (
                "XR_ENABLE_API_LAYERS".into(),
                "XR_APILAYER_LUNARG_core_validation".into(),
            ),
            ("XR_CORE_VALIDATION_EXPORT_TYPE".into(), "text".into()),
            (
                "XR_CORE_VALIDATION_FILE_NAME".into(),
                self.validation_log().to_string_lossy().into_owned(),
            ),
        ]
    }

    pub fn validation_log(&self) -> PathBuf {
        self.dir.join("validation.txt")
    }
}

/// Runs `child_test` (an ignored test of the current binary) in a child process with
/// `scenario` and `env`; returns its output after at most `timeout`.
pub fn run_child(
    child_test: &str,
    scenario: &str,
    env: &[(String, String)],
    timeout: Duration,
) -> Output {
    let mut cmd = Command::new(std::env::current_exe().expect("the test binary"));
    cmd.args([
        "--exact",
        child_test,
        "--ignored",
        "--nocapture",
        "--test-threads=1",
    ])
    .env(SCENARIO_ENV, scenario)
    .env_remove("XR_ENABLE_API_LAYERS")
    .env_remove("WAYLAND_DISPLAY")
    .env("LIBGL_ALWAYS_SOFTWARE", "1");
    for (k, v) in env {
        cmd.env(k, v);
    }
    wait_output(cmd, timeout)
}

/// Runs a command with piped output, killing it after `timeout`.
pub fn wait_output(mut cmd: Command, timeout: Duration) -> Output {
    // stdin stays open until the child exits: hello_xr quits when it reads a key (or EOF).
    cmd.stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("start the child process");
    let stdin = child.stdin.take();
    // Drain the pipes on threads so a chatty child never blocks.
    let out = child.stdout.take().map(drain);
    let err = child.stderr.take().map(drain);
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait for the child") {
            break s;
        }
        if t.elapsed() > timeout {
            let _ = child.kill();
            let s = child.wait().expect("wait for the killed child");
            eprintln!("child process killed after {timeout:?}");
            break s;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    drop(stdin);
    let stdout = out
        .map(|h| h.join().unwrap_or_default())
        .unwrap_or_default();
    let stderr = err
        .map(|h| h.join().unwrap_or_default())
        .unwrap_or_default();
    Output {
        status,
        stdout,
        stderr,
    }
}

fn drain(mut r: impl std::io::Read + Send + 'static) -> std::thread::JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = r.read_to_end(&mut v);
        v
    })
}

/// Panics with the child's output unless it succeeded.
pub fn assert_success(what: &str, out: &Output) {
    if !out.status.success() {
        panic!(
            "{what} failed ({}):\n--- stdout\n{}\n--- stderr\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// A display number per test and process, away from the GUI tests' range (200–1000),
/// skipping any display another server holds.
pub fn display_number(salt: u32) -> u32 {
    let mut n = 1100 + (std::process::id() % 400) * 8 + salt;
    while Path::new(&format!("/tmp/.X{n}-lock")).exists()
        || Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
    {
        n += 3200;
    }
    n
}

/// An X server this test started, killed when dropped.
pub struct XServer {
    child: Child,
    pub display: String,
    pub log: Option<PathBuf>,
}

impl Drop for XServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn wait_for_socket(n: u32, child: &mut Child, log: Option<&Path>) {
    let sock = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
    let t = Instant::now();
    while !sock.exists() {
        if let Ok(Some(status)) = child.try_wait() {
            let tail = log
                .and_then(|l| std::fs::read_to_string(l).ok())
                .unwrap_or_default();
            panic!("the X server :{n} exited ({status}) before it started:\n{tail}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the X server :{n} did not start in 20 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Xvfb on display `n` (scripts/test.sh installs it).
pub fn xvfb(n: u32) -> XServer {
    let display = format!(":{n}");
    let mut child = Command::new("Xvfb")
        .args([&display, "-screen", "0", "1280x800x24", "-nolisten", "tcp"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb is missing: scripts/test.sh installs it (apt-get install xvfb)");
    wait_for_socket(n, &mut child, None);
    XServer {
        child,
        display,
        log: None,
    }
}

/// The smallest Xorg configuration with the dummy video driver and a 1280×800 mode.
pub const XORG_CONF: &str = r#"Section "ServerFlags"
    Option "AutoAddDevices" "false"
    Option "AutoEnableDevices" "false"
    Option "DontVTSwitch" "true"
EndSection
Section "Device"
    Identifier "dummy"
    Driver "dummy"
    VideoRam 65536
EndSection
Section "Monitor"
    Identifier "monitor"
    HorizSync 5.0-1000.0
    VertRefresh 5.0-200.0
    Modeline "1280x800" 83.46 1280 1344 1480 1680 800 801 804 828
EndSection
Section "Screen"
    Identifier "screen"
    Device "dummy"
    Monitor "monitor"
    DefaultDepth 24
    SubSection "Display"
        Depth 24
        Modes "1280x800"
    EndSubSection
EndSection
"#;

/// Xorg with the dummy driver on display `n`, its config and log in `dir` (hello_xr's GL
/// window needs the XF86VidMode extension, which Xvfb lacks).
pub fn xorg_dummy(n: u32, dir: &Path) -> XServer {
    let conf = dir.join("xorg.conf");
    std::fs::write(&conf, XORG_CONF).expect("write xorg.conf");
    let confdir = dir.join("xorg.conf.d");
    std::fs::create_dir_all(&confdir).expect("create an empty xorg.conf.d");
    let log = dir.join("xorg.log");
    let display = format!(":{n}");
    let mut child = Command::new("Xorg")
        .arg(&display)
        .arg("-config")
        .arg(&conf)
        .arg("-configdir")
        .arg(&confdir)
        .arg("-logfile")
        .arg(&log)
        .args(["-noreset", "-nolisten", "tcp"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect(
            "Xorg is missing: scripts/test.sh installs it \
             (apt-get install xserver-xorg-core xserver-xorg-video-dummy)",
        );
    wait_for_socket(n, &mut child, Some(&log));
    XServer {
        child,
        display,
        log: Some(log),
    }
}

/// The lines of a JSON-lines file.
pub fn json_lines(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect()
}

/// The session states logged in `events.jsonl`, in order.
pub fn states(out_dir: &Path) -> Vec<String> {
    json_lines(&out_dir.join("events.jsonl"))
        .iter()
        .map(|v| v["state"].as_str().unwrap_or("?").to_owned())
        .collect()
}

/// The full lifecycle of a session the runtime ended.
pub const LIFECYCLE: &[&str] = &[
    "IDLE",
    "READY",
    "SYNCHRONIZED",
    "VISIBLE",
    "FOCUSED",
    "VISIBLE",
    "SYNCHRONIZED",
    "STOPPING",
    "IDLE",
    "EXITING",
];

/// Reads a PNG as RGBA8.
pub fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::EXPAND);
    let mut reader = dec.read_info().expect("a PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("a sane PNG size")];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!(info.color_type, png::ColorType::Rgba, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// Counts the validation layer's error messages in its log (a missing log: none written).
pub fn validation_errors(log: &Path) -> (usize, usize, String) {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    (
        text.matches("VALID_ERROR").count(),
        text.matches("VALID_WARNING").count(),
        text,
    )
}
