//! Scripted sessions for end-to-end tests and screenshots: `SCREWSPLIT_SCRIPT` lists steps
//! separated by `;`, run one after another between frames, through the same editor calls as
//! the UI; files go to `SCREWSPLIT_SCRIPT_OUT` (default: the working folder).
//!
//! Steps: `preview:CX,CY,CZ,NX,NY,NZ[,R]` (place a section), `cut` (commit it),
//! `optimize` (optimize the edited section), `printer:W,D,H` (the build volume, mm),
//! `split:N` (plan Split to fit with at most N parts; the plan is shown), `apply` (apply it),
//! `select:ID` (open cut ID), `screw:ID` (start cut ID's screwing preview), `method:M` (the
//! edited section's collision check `swept`/`revolve`, or `paper` segmentation),
//! `frameall` (as the F key), `vr:enter` / `vr:leave` (the VR mode), `vrframes:N` (until the headset has shown N
//! frames, or VR has ended), `vrend` (until VR has ended),
//! `click:FX,FY` (a click at that fraction of the viewport's width and height, placing a
//! section as a mouse click does), `rename:PART=NAME`, `undo`, `redo`, `wait` (until the
//! host, the previews and the render
//! meshes are idle), `frames:N`, `shot:NAME` (screenshot to NAME.png), `restore` (accept
//! the recovery prompt), `dump:NAME` (leaf parts to NAME.json), `touch:NAME` (an empty
//! file), `hold` (stay open), `quit`. With `SCREWSPLIT_TRACE_FRAMES` set, the editor prints
//! every frame's UI time and frame interval to stderr (how the responsiveness was measured).

use screwsplit_core::collision::CollisionMethod;
use screwsplit_core::pipeline::SegmentationMethod;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

use anyhow::{bail, Result};
use serde_json::json;

use screwsplit_core::contour::Section;
use screwsplit_core::document::PartId;

use super::edit::Selection;
use super::state::{Editor, ScrewPreview};
use super::viewport::Viewport;

/// A parsed script and where it stands.
pub struct Script {
    steps: Vec<String>,
    next: usize,
    out: PathBuf,
    frames_left: u32,
    /// 0 idle, 1 waiting for a screenshot, 2 written, 3 failed.
    shot: Arc<AtomicU8>,
    /// Longest frame seen while a job ran, ms (reported by `dump`).
    pub max_busy_frame_ms: f64,
    /// Longest interval between frames while a job ran, ms (reported by `dump`).
    pub max_busy_interval_ms: f64,
}

impl Script {
    /// The script from `SCREWSPLIT_SCRIPT`, if set.
    pub fn from_env() -> Result<Option<Script>> {
        let Ok(text) = std::env::var("SCREWSPLIT_SCRIPT") else {
            return Ok(None);
        };
        let out = std::env::var_os("SCREWSPLIT_SCRIPT_OUT")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("."));
        Script::new(&text, out).map(Some)
    }

    /// A script of `text` writing into `out`.
    pub fn new(text: &str, out: PathBuf) -> Result<Script> {
        let steps: Vec<String> = text
            .split(';')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect();
        for s in &steps {
            let head = s.split(':').next().unwrap_or("");
            if !matches!(
                head,
                "preview"
                    | "frameall"
                    | "vr"
                    | "vrframes"
                    | "vrend"
                    | "click"
                    | "rename"
                    | "undo"
                    | "redo"
                    | "cut"
                    | "optimize"
                    | "printer"
                    | "split"
                    | "apply"
                    | "select"
                    | "screw"
                    | "method"
                    | "wait"
                    | "frames"
                    | "shot"
                    | "restore"
                    | "dump"
                    | "touch"
                    | "hold"
                    | "quit"
            ) {
                bail!("SCREWSPLIT_SCRIPT: unknown step {s:?}");
            }
        }
        std::fs::create_dir_all(&out)?;
        Ok(Script {
            steps,
            next: 0,
            out,
            frames_left: 0,
            shot: Arc::new(AtomicU8::new(0)),
            max_busy_frame_ms: 0.0,
            max_busy_interval_ms: 0.0,
        })
    }

    /// Runs at most one step; call once per frame before the UI is drawn.
    pub fn step(&mut self, ed: &mut Editor, view: &mut Viewport, ctx: &egui::Context) {
        ctx.request_repaint();
        if self.frames_left > 0 {
            self.frames_left -= 1;
            return;
        }
        match self.shot.load(Ordering::SeqCst) {
            1 => return,
            3 => {
                ed.error("script: the screenshot failed");
                self.shot.store(0, Ordering::SeqCst);
            }
            _ => self.shot.store(0, Ordering::SeqCst),
        }
        let Some(step) = self.steps.get(self.next).cloned() else {
            return;
        };
        let (head, arg) = step.split_once(':').unwrap_or((step.as_str(), ""));
        match head {
            "preview" => match Section::parse(arg) {
                Ok(s) => ed.new_section(s),
                Err(e) => ed.error(format!("script: {e}")),
            },
            "cut" if !ed.commit_section() => ed.error("script: the cut was refused"),
            "optimize" => {
                if ed.edit.as_ref().is_some_and(|e| !e.current()) {
                    return;
                }
                if !ed.optimize_section() {
                    ed.error("script: optimize was refused");
                }
            }
            "split" => ed.plan_split(arg.parse().ok(), ""),
            "apply" => ed.apply_split(),
            "printer" => {
                let v: Vec<f64> = arg
                    .split(',')
                    .filter_map(|x| x.trim().parse().ok())
                    .collect();
                if let [w, d, h] = v[..] {
                    let mut p = ed.project().printer;
                    p.build_volume_mm = [w, d, h];
                    ed.set_printer(p);
                } else {
                    ed.error(format!("script: printer:{arg} is not W,D,H in mm"));
                }
            }
            "click" => {
                let v: Vec<f64> = arg
                    .split(',')
                    .filter_map(|x| x.trim().parse().ok())
                    .collect();
                if let [fx, fy] = v[..] {
                    let size = view.size_px;
                    let px = glam::DVec2::new(fx * size.x, fy * size.y);
                    let (o, d) = view.camera.ray(px, size);
                    ed.click(o, d, screwsplit_core::preview::PickIntent::Place);
                } else {
                    ed.error(format!(
                        "script: click:{arg} is not FX,FY (fractions of the view)"
                    ));
                }
            }
            "vr" => match arg {
                "enter" => {
                    let up = view.camera.up_vec();
                    ed.enter_vr(up)
                }
                "leave" => ed.vr.leave(),
                _ => ed.error(format!("script: vr:{arg} is not enter or leave")),
            },
            "vrframes" => {
                let n: u64 = arg.parse().unwrap_or(1);
                let shown = ed.vr.status.as_ref().map_or(0, |s| s.frames);
                if ed.vr.active() && shown < n {
                    return;
                }
            }
            "vrend" if ed.vr.active() => return,
            "frameall" => view.frame_all(ed),
            "rename" => match arg.split_once('=').map(|(p, n)| (p.parse::<PartId>(), n)) {
                Some((Ok(part), name)) => ed.rename(part, name.to_string()),
                _ => ed.error(format!("script: rename:{arg} is not PART=NAME")),
            },
            "undo" => ed.undo(),
            "redo" => ed.redo(),
            "screw" => match arg.parse::<u32>() {
                Ok(id) => {
                    ed.view.screw = Some(ScrewPreview {
                        cut: screwsplit_core::document::CutId(id),
                        t: 0.0,
                    })
                }
                Err(_) => ed.error(format!("script: screw:{arg} is not a cut id")),
            },
            "select" => match arg.parse::<u32>() {
                Ok(id) => ed.select(Selection::Cut(screwsplit_core::document::CutId(id))),
                Err(_) => ed.error(format!("script: select:{arg} is not a cut id")),
            },
            "method" => {
                if let Some(e) = &mut ed.edit {
                    match arg {
                        "swept" => e.params.collision = CollisionMethod::Swept,
                        "revolve" => e.params.collision = CollisionMethod::Revolve,
                        "paper" => e.params.method = SegmentationMethod::Paper,
                        _ => ed.error(format!(
                            "script: method:{arg} is not swept, revolve or paper"
                        )),
                    }
                }
            }
            "wait" if ed.busy() || ed.previewing() || !ed.meshes.all_ready() => return,
            "wait" => {}
            "frames" => self.frames_left = arg.parse().unwrap_or(1),
            "shot" => {
                let path = self.out.join(format!("{arg}.png"));
                let flag = self.shot.clone();
                flag.store(1, Ordering::SeqCst);
                let c = ctx.clone();
                ctx.send_viewport_cmd(egui::ViewportCommand::Screenshot(
                    egui::ScreenshotCallback::new(move |img| {
                        let ok = save_png(&img, &path).is_ok();
                        flag.store(if ok { 2 } else { 3 }, Ordering::SeqCst);
                        c.request_repaint();
                    }),
                ));
            }
            "restore" if !ed.restore() => ed.error("script: there was no session to restore"),
            "dump" => {
                let parts: Vec<_> = ed
                    .leaf_summary()
                    .into_iter()
                    .map(|(id, name, kind, tris, vol)| {
                        json!({"id": id, "name": name, "kind": kind, "triangles": tris, "volume_mm3": vol})
                    })
                    .collect();
                let errors: Vec<_> = ed
                    .messages
                    .iter()
                    .filter(|m| m.error)
                    .map(|m| m.text.clone())
                    .collect();
                let v = json!({
                    "parts": parts,
                    "cuts": ed.project().cuts.len(),
                    "errors": errors,
                    "max_busy_frame_ms": self.max_busy_frame_ms,
                    "render_meshes_built": ed.meshes.built(),
                    "vr": ed.vr.status.as_ref().map(|v| json!({
                        "frames": v.frames,
                        "ended": v.ended,
                        "period_ms": v.period_ms,
                        "eye": v.eye.0,
                        "format": v.eye.1,
                        "frame_intervals_ms": v.frame_intervals_ms,
                        "busy_frame_intervals_ms": v.busy_frame_intervals_ms,
                    })),
                    "messages": ed.messages.iter().map(|m| m.text.clone()).collect::<Vec<_>>(),
                    "gpu_uploads": view.renderer.uploads(),
                    "max_busy_interval_ms": self.max_busy_interval_ms,
                });
                let _ = std::fs::write(self.out.join(format!("{arg}.json")), v.to_string());
            }
            "touch" => {
                let _ = std::fs::write(self.out.join(arg), b"");
            }
            "hold" => return,
            "quit" => ctx.send_viewport_cmd(egui::ViewportCommand::Close),
            _ => {}
        }
        self.next += 1;
    }
}

fn save_png(img: &egui::ColorImage, path: &std::path::Path) -> Result<()> {
    let [w, h] = img.size;
    let mut buf = Vec::with_capacity(w * h * 4);
    for p in &img.pixels {
        buf.extend_from_slice(&p.to_array());
    }
    let Some(im) = image::RgbaImage::from_raw(w as u32, h as u32, buf) else {
        bail!("screenshot of {w}×{h} has the wrong number of pixels");
    };
    im.save(path)?;
    Ok(())
}
