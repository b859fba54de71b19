//! The runtime's settings: one JSON file named by `SCREWSPLIT_XR_RUNTIME_CONFIG`.
//!
//! Every field is optional; a missing variable means all defaults. Unknown fields are an
//! error (a typo in a test's settings should fail loudly, not silently use a default).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The environment variable that names the settings file.
pub const CONFIG_ENV: &str = "SCREWSPLIT_XR_RUNTIME_CONFIG";

/// The interaction profiles the runtime can present as "the controllers in use".
pub const OFFERED_PROFILES: &[&str] = &[
    "khr/simple_controller",
    "oculus/touch_controller",
    "valve/index_controller",
    "htc/vive_controller",
    "microsoft/motion_controller",
];

/// One eye's field of view in radians: `[angle_left, angle_right, angle_up, angle_down]`
/// (OpenXR's `XrFovf` order and signs: left and down are negative for a centred eye).
pub type FovAngles = [f32; 4];

/// Per-eye fields of view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fov {
    /// The left eye (view 0).
    pub left: FovAngles,
    /// The right eye (view 1).
    pub right: FovAngles,
}

impl Default for Fov {
    fn default() -> Self {
        let a = std::f32::consts::FRAC_PI_4;
        Fov {
            left: [-a, a, a, -a],
            right: [-a, a, a, -a],
        }
    }
}

/// All settings of the simulated runtime. See the crate documentation for each one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// The display period in milliseconds (default 1000/90: 90 Hz).
    pub period_ms: f64,
    /// Recommended swapchain size per eye, `[width, height]` (default 640×480).
    pub eye_size: [u32; 2],
    /// Interpupillary distance in metres (default 0.063).
    pub ipd_m: f32,
    /// Per-eye fields of view (default symmetric ±45°).
    pub fov: Fov,
    /// Offer only sRGB colour swapchain formats (SteamVR on Linux does).
    pub srgb_only: bool,
    /// The controllers "in use": one of [`OFFERED_PROFILES`], with or without the
    /// `/interaction_profiles/` prefix (default `khr/simple_controller`).
    pub profile: String,
    /// `xrGetSystem` fails with `XR_ERROR_FORM_FACTOR_UNAVAILABLE` (no headset plugged in).
    pub form_factor_unavailable: bool,
    /// `xrCreateSession` fails with `XR_ERROR_GRAPHICS_DEVICE_INVALID`.
    pub refuse_session: bool,
    /// After this many `xrEndFrame` calls the runtime ends the session (STOPPING, then
    /// EXITING after `xrEndSession`).
    pub end_after_frames: Option<u64>,
    /// When this file appears the runtime ends the session the same way.
    pub end_file: Option<PathBuf>,
    /// Where the frames log (`frames.jsonl`), the session-state log (`events.jsonl`) and
    /// the eye images (PNG) go. None: nothing is written.
    pub out_dir: Option<PathBuf>,
    /// Write the eye images of every Nth frame (frame index % N == 0); 0: none.
    pub write_every: u64,
    /// Write the eye images of these frame indices.
    pub write_frames: Vec<u64>,
    /// Write the eye images of the last frame with a projection layer (as `last-view<i>.png`)
    /// when the session ends.
    pub write_last: bool,
    /// The pose and controller trace (JSON, see [`crate::trace`]); None: the default pose.
    pub trace: Option<PathBuf>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            period_ms: 1000.0 / 90.0,
            eye_size: [640, 480],
            ipd_m: 0.063,
            fov: Fov::default(),
            srgb_only: false,
            profile: "khr/simple_controller".into(),
            form_factor_unavailable: false,
            refuse_session: false,
            end_after_frames: None,
            end_file: None,
            out_dir: None,
            write_every: 0,
            write_frames: Vec::new(),
            write_last: false,
            trace: None,
        }
    }
}

impl Settings {
    /// Reads the settings named by [`CONFIG_ENV`]; defaults when the variable is unset.
    pub fn from_env() -> Result<Settings, String> {
        match std::env::var_os(CONFIG_ENV) {
            None => Ok(Settings::default()),
            Some(p) if p.is_empty() => Ok(Settings::default()),
            Some(p) => Settings::load(Path::new(&p)),
        }
    }

    /// Reads and checks one settings file.
    pub fn load(path: &Path) -> Result<Settings, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read the runtime settings {}: {e}", path.display()))?;
        let s: Settings = serde_json::from_str(&text)
            .map_err(|e| format!("bad runtime settings {}: {e}", path.display()))?;
        s.check()
            .map_err(|e| format!("bad runtime settings {}: {e}", path.display()))?;
        Ok(s)
    }

    /// Checks values a JSON schema cannot.
    pub fn check(&self) -> Result<(), String> {
        if !(self.period_ms.is_finite() && self.period_ms > 0.1 && self.period_ms < 10_000.0) {
            return Err(format!(
                "period_ms must be in (0.1, 10000), not {}",
                self.period_ms
            ));
        }
        let [w, h] = self.eye_size;
        if w == 0 || h == 0 || w > MAX_IMAGE_SIZE || h > MAX_IMAGE_SIZE {
            return Err(format!(
                "eye_size must be 1..={MAX_IMAGE_SIZE} in each direction, not {w}x{h}"
            ));
        }
        if !(self.ipd_m.is_finite() && (0.0..0.5).contains(&self.ipd_m)) {
            return Err(format!("ipd_m must be in [0, 0.5) m, not {}", self.ipd_m));
        }
        for (eye, f) in [("left", self.fov.left), ("right", self.fov.right)] {
            let ok =
                f.iter().all(|a| a.is_finite() && a.abs() < 1.55) && f[0] < f[1] && f[3] < f[2];
            if !ok {
                return Err(format!(
                    "fov.{eye} must be [left, right, up, down] in radians with left < right, \
                     down < up, each |angle| < 1.55, not {f:?}"
                ));
            }
        }
        if self.profile_name().is_none() {
            return Err(format!(
                "profile must be one of {OFFERED_PROFILES:?}, not {:?}",
                self.profile
            ));
        }
        Ok(())
    }

    /// The profile setting without the `/interaction_profiles/` prefix, when it is offered.
    pub fn profile_name(&self) -> Option<&'static str> {
        let p = self.profile.trim_start_matches("/interaction_profiles/");
        OFFERED_PROFILES.iter().copied().find(|o| *o == p)
    }

    /// The display period in nanoseconds.
    pub fn period_ns(&self) -> i64 {
        (self.period_ms * 1e6).round() as i64
    }

    /// Whether frame `index`'s eye images are written (not counting `write_last`).
    pub fn writes_frame(&self, index: u64) -> bool {
        self.out_dir.is_some()
            && ((self.write_every > 0 && index % self.write_every == 0)
                || self.write_frames.contains(&index))
    }
}

/// The largest swapchain image side the runtime allows.
pub const MAX_IMAGE_SIZE: u32 = 4096;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_parse_from_an_empty_object() {
        let s: Settings = serde_json::from_str("{}").unwrap();
        assert_eq!(s, Settings::default());
        s.check().unwrap();
        assert_eq!(s.period_ns(), 11_111_111);
        assert_eq!(s.profile_name(), Some("khr/simple_controller"));
    }

    #[test]
    fn the_documented_schema_parses() {
        let s: Settings = serde_json::from_str(
            r#"{ "period_ms": 11.111, "eye_size": [640, 480], "ipd_m": 0.063,
                 "fov": {"left": [-0.9, 0.7, 0.8, -0.9], "right": [-0.7, 0.9, 0.8, -0.9]},
                 "srgb_only": false, "profile": "/interaction_profiles/oculus/touch_controller",
                 "form_factor_unavailable": false, "refuse_session": false,
                 "end_after_frames": null, "end_file": null, "out_dir": null,
                 "write_every": 0, "trace": null }"#,
        )
        .unwrap();
        s.check().unwrap();
        assert_eq!(s.profile_name(), Some("oculus/touch_controller"));
        assert_eq!(s.fov.left, [-0.9, 0.7, 0.8, -0.9]);
    }

    #[test]
    fn bad_settings_say_what_is_wrong() {
        assert!(serde_json::from_str::<Settings>(r#"{"perid_ms": 5}"#).is_err());
        let s = Settings {
            profile: "acme/wand".into(),
            ..Settings::default()
        };
        assert!(s.check().unwrap_err().contains("profile"));
        let s = Settings {
            fov: Fov {
                left: [0.5, -0.5, 0.5, -0.5],
                ..Fov::default()
            },
            ..Settings::default()
        };
        assert!(s.check().unwrap_err().contains("fov.left"));
    }

    #[test]
    fn frames_to_write() {
        let mut s = Settings {
            write_every: 10,
            write_frames: vec![3],
            ..Settings::default()
        };
        assert!(!s.writes_frame(10), "nothing is written without out_dir");
        s.out_dir = Some("/tmp".into());
        assert!(s.writes_frame(0) && s.writes_frame(20) && s.writes_frame(3));
        assert!(!s.writes_frame(4));
    }
}
