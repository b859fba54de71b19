//! The desktop editor (SPEC §4): an eframe window with egui panels around the shared
//! renderer's 3D view.
//!
//! [`state::Editor`] holds everything but the window; [`EditorApp`] shows it. The same
//! [`EditorApp::ui`] runs under eframe and under egui_kittest (no GPU: the viewport then
//! skips its GL callback). Every change to the project is a
//! [`screwsplit_core::document::Command`] sent to the document host.

pub mod camera;
pub mod doc;
pub mod edit;
pub mod files;
pub mod panels;
pub mod render;
pub mod scene;
pub mod script;
pub mod state;
pub mod view_state;
pub mod viewport;
pub mod vr_link;

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Instant;

use egui::{Color32, Key, Modifiers, RichText};

use edit::EditTarget;
use state::Editor;
use viewport::Viewport;

/// Which file dialog is open.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DialogKind {
    /// Open a model file.
    OpenModel,
    /// Open a project file.
    OpenProject,
    /// Save the project as.
    SaveAs,
    /// Choose the export folder.
    Export,
    /// Choose the fit-test coupon's folder.
    Coupon,
}

/// UI-only state beside the editor: text being typed, dialogs, timings.
#[derive(Default)]
pub struct Ui {
    ctx: Option<egui::Context>,
    /// The section text field's text (what is typed while it has the focus).
    pub section_text: Option<String>,
    /// Why the section text does not parse.
    pub section_error: Option<String>,
    dialog: Option<(DialogKind, mpsc::Receiver<Option<PathBuf>>)>,
    /// A dialog a panel asked for (opened after the panels are drawn).
    pub want_dialog: Option<DialogKind>,
    /// A typed path, for machines without a file-dialog portal.
    pub path_prompt: Option<(DialogKind, String)>,
    /// Longest frame while a job ran, ms (the "UI stays responsive" figure).
    pub max_busy_frame_ms: f64,
    /// Last frame's time, ms.
    pub last_frame_ms: f64,
    /// Longest time between two frames while a job ran, ms (includes GL drawing).
    pub max_busy_interval_ms: f64,
}

impl Ui {
    /// A callback that wakes the UI (repaints), from any thread.
    pub fn waker(&self) -> impl Fn() + Clone + Send + Sync + 'static {
        let ctx = self.ctx.clone();
        move || {
            if let Some(c) = &ctx {
                c.request_repaint();
            }
        }
    }
}

/// The editor application: state, viewport and UI state.
pub struct EditorApp {
    /// The editor state.
    pub ed: Editor,
    /// The viewport.
    pub view: Viewport,
    /// UI-only state.
    pub ui: Ui,
    /// A scripted session (tests, screenshots), if any.
    pub script: Option<script::Script>,
    /// Enter VR on the first frame (`screwsplit --vr`).
    pub enter_vr_at_start: bool,
}

impl EditorApp {
    /// An app on `ed`.
    pub fn new(ed: Editor) -> EditorApp {
        EditorApp {
            ed,
            view: Viewport::default(),
            ui: Ui::default(),
            script: None,
            enter_vr_at_start: false,
        }
    }

    /// One frame of the whole UI into `ui`. `gpu`: whether a GL context draws the 3D view.
    pub fn ui(&mut self, ui: &mut egui::Ui, gpu: bool) {
        let t0 = Instant::now();
        let ctx = ui.ctx().clone();
        if self.ui.ctx.is_none() {
            self.ui.ctx = Some(ctx.clone());
            self.ed.set_waker(self.ui.waker());
        }
        self.ed.pointer_down = ui.input(|i| i.pointer.any_down());
        self.ed.poll();
        if std::mem::take(&mut self.enter_vr_at_start) {
            self.toggle_vr();
        }
        if self.ed.busy() || self.ed.vr.active() {
            ctx.request_repaint_after(std::time::Duration::from_millis(50));
        }
        if self.ed.view.step_screw(ui.input(|i| i.stable_dt as f64)) {
            ctx.request_repaint();
        }
        self.poll_dialog();
        self.shortcuts(ui);
        if let Some(s) = &mut self.script {
            s.step(&mut self.ed, &mut self.view, &ctx);
        }

        egui::Panel::top("menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        egui::Panel::left("tree")
            .resizable(true)
            .default_size(250.0)
            .show(ui, |ui| panels::parts_tree(ui, &mut self.ed));
        egui::Panel::right("inspector")
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .show(ui, |ui| panels::inspector(ui, &mut self.ed, &mut self.ui))
            });
        if let Some(k) = self.ui.want_dialog.take() {
            self.open_dialog(k);
        }
        egui::CentralPanel::default()
            .frame(egui::Frame::NONE)
            .show(ui, |ui| self.view.show(ui, &mut self.ed, gpu));
        let dragging = ui.input(|i| i.pointer.any_down());
        self.ed.flush_cut_edit(dragging);
        self.modals(ui);
        self.handle_close(ui);
        self.handle_drops(ui);
        self.frame_timing(ui, t0);
    }

    /// Records (and with `SCREWSPLIT_TRACE_FRAMES` prints) the frame's UI time and interval.
    fn frame_timing(&mut self, ui: &egui::Ui, t0: Instant) {
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        self.ui.last_frame_ms = ms;
        let dt = ui.input(|i| i.unstable_dt as f64) * 1e3;
        let trace = std::env::var_os("SCREWSPLIT_TRACE_FRAMES").is_some();
        if self.ed.busy() {
            self.ui.max_busy_frame_ms = self.ui.max_busy_frame_ms.max(ms);
            self.ui.max_busy_interval_ms = self.ui.max_busy_interval_ms.max(dt);
        }
        if trace {
            let what = if self.ed.busy() { "busy" } else { "idle" };
            eprintln!("{what} frame: ui {ms:.2} ms, interval {dt:.1} ms");
        }
        if let Some(s) = &mut self.script {
            s.max_busy_frame_ms = self.ui.max_busy_frame_ms;
            s.max_busy_interval_ms = self.ui.max_busy_interval_ms;
        }
    }

    fn shortcuts(&mut self, ui: &mut egui::Ui) {
        let typing = ui.ctx().egui_wants_keyboard_input();
        let cmd = Modifiers::COMMAND;
        let (undo, redo, redo_y, save, export, enter, esc, f) = ui.input_mut(|i| {
            (
                i.consume_key(cmd, Key::Z),
                i.consume_key(cmd | Modifiers::SHIFT, Key::Z),
                i.consume_key(cmd, Key::Y),
                i.consume_key(cmd, Key::S),
                i.consume_key(cmd, Key::E),
                !typing && i.key_pressed(Key::Enter),
                i.key_pressed(Key::Escape),
                !typing && i.key_pressed(Key::F),
            )
        });
        if redo || redo_y {
            self.redo();
        } else if undo {
            self.undo();
        }
        if save {
            self.save(false);
        }
        if export {
            self.open_dialog(DialogKind::Export);
        }
        if enter && matches!(&self.ed.edit, Some(e) if e.target == EditTarget::New) {
            self.ed.commit_section();
        }
        if esc && !typing {
            self.ed.discard_edit();
        }
        if f {
            self.view.frame_all(&self.ed);
        }
    }

    /// Undo one step (in the host).
    pub fn undo(&mut self) {
        self.ed.undo();
    }
    /// Redo one step (in the host).
    pub fn redo(&mut self) {
        self.ed.redo();
    }

    fn save(&mut self, as_new: bool) {
        if as_new || self.ed.files.project_path.is_none() {
            self.open_dialog(DialogKind::SaveAs);
        } else {
            self.ed.save(None);
        }
    }

    /// Opens a native file dialog off the UI thread (xdg portal); where none is available
    /// the user types a path instead.
    pub fn open_dialog(&mut self, kind: DialogKind) {
        if self.ui.dialog.is_some() {
            return;
        }
        let (tx, rx) = mpsc::channel();
        let w = self.ui.waker();
        std::thread::spawn(move || {
            let d = rfd::FileDialog::new();
            let r = match kind {
                DialogKind::OpenModel => d
                    .add_filter("Meshes", &["obj", "stl", "ply", "3mf"])
                    .pick_file(),
                DialogKind::OpenProject => d
                    .add_filter("screwsplit project", &["screwsplit", "json"])
                    .pick_file(),
                DialogKind::SaveAs => d
                    .add_filter("screwsplit project", &["screwsplit"])
                    .set_file_name("project.screwsplit")
                    .save_file(),
                DialogKind::Export | DialogKind::Coupon => d.pick_folder(),
            };
            let _ = tx.send(r);
            w();
        });
        self.ui.dialog = Some((kind, rx));
    }

    fn poll_dialog(&mut self) {
        let Some((kind, rx)) = &self.ui.dialog else {
            return;
        };
        let kind = *kind;
        match rx.try_recv() {
            Ok(Some(p)) => {
                self.ui.dialog = None;
                self.file_chosen(kind, p);
            }
            Ok(None) => self.ui.dialog = None,
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => self.ui.dialog = None,
        }
    }

    /// Acts on a chosen path.
    pub fn file_chosen(&mut self, kind: DialogKind, p: PathBuf) {
        match kind {
            DialogKind::OpenModel => self.ed.open_model(p.display().to_string()),
            DialogKind::OpenProject => self.ed.open_project(p),
            DialogKind::SaveAs => {
                let p = if p.extension().is_none() {
                    p.with_extension("screwsplit")
                } else {
                    p
                };
                self.ed.save(Some(p));
            }
            DialogKind::Export => self.ed.export(p),
            DialogKind::Coupon => self
                .ed
                .write_coupon(p, screwsplit_core::coupon::CouponSpec::default()),
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| self.file_menu(ui));
            ui.menu_button("Edit", |ui| {
                if ui.button("Undo  (Ctrl+Z)").clicked() {
                    self.undo();
                }
                if ui.button("Redo  (Ctrl+Shift+Z, Ctrl+Y)").clicked() {
                    self.redo();
                }
            });
            ui.menu_button("View", |ui| self.view_menu(ui));
            self.toolbar(ui);
        });
    }

    fn file_menu(&mut self, ui: &mut egui::Ui) {
        if ui.button("Open model…").clicked() {
            self.open_dialog(DialogKind::OpenModel);
        }
        if ui.button("Open project…").clicked() {
            self.open_dialog(DialogKind::OpenProject);
        }
        if ui.button("Open the demo bear").clicked() {
            self.ed.open_model(screwsplit_core::open::DEMO_ARG.into());
        }
        ui.menu_button("Open recent", |ui| {
            if self.ed.files.recent.is_empty() {
                ui.label("nothing yet");
            }
            for p in self.ed.files.recent.clone() {
                if ui.button(p.display().to_string()).clicked() {
                    let is_project = p
                        .extension()
                        .is_some_and(|e| e == "screwsplit" || e == "json");
                    let kind = if is_project {
                        DialogKind::OpenProject
                    } else {
                        DialogKind::OpenModel
                    };
                    self.file_chosen(kind, p);
                }
            }
        });
        ui.menu_button("Type a path…", |ui| {
            for (k, l) in [
                (DialogKind::OpenModel, "Open model"),
                (DialogKind::OpenProject, "Open project"),
                (DialogKind::SaveAs, "Save project as"),
                (DialogKind::Export, "Export parts to folder"),
                (DialogKind::Coupon, "Write a fit-test coupon to folder"),
            ] {
                if ui.button(l).clicked() {
                    self.ui.path_prompt = Some((k, String::new()));
                }
            }
        });
        ui.checkbox(
            &mut self.ed.settings.repair_on_open,
            "Repair on open: fill holes, resolve self-intersections",
        );
        ui.separator();
        if ui.button("Save  (Ctrl+S)").clicked() {
            self.save(false);
        }
        if ui.button("Save as…").clicked() {
            self.save(true);
        }
        if ui.button("Export parts folder…  (Ctrl+E)").clicked() {
            self.open_dialog(DialogKind::Export);
        }
        ui.separator();
        if ui.button("Quit").clicked() {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    /// Enters VR (or leaves it) with the model's up axis as the view has it.
    pub fn toggle_vr(&mut self) {
        if self.ed.vr.active() {
            self.ed.vr.leave();
        } else {
            let up = self.view.camera.up_vec();
            self.ed.enter_vr(up);
        }
    }

    fn view_menu(&mut self, ui: &mut egui::Ui) {
        let label = if self.ed.vr.active() {
            "Leave VR"
        } else {
            "Enter VR"
        };
        if ui.button(label).clicked() {
            self.toggle_vr();
        }
        ui.checkbox(
            &mut self.ed.settings.vr_left_handed,
            "VR: the left hand aims and cuts",
        );
        ui.separator();
        if ui.button("Frame all  (F)").clicked() {
            self.view.frame_all(&self.ed);
        }
        use camera::StdView::*;
        for (v, l) in [
            (Front, "Front"),
            (Back, "Back"),
            (Left, "Left"),
            (Right, "Right"),
            (Top, "Top"),
            (Bottom, "Bottom"),
            (Iso, "Isometric"),
        ] {
            if ui.button(l).clicked() {
                self.view.camera.set_view(v);
            }
        }
        ui.separator();
        ui.radio_value(&mut self.view.camera.up, camera::UpAxis::Y, "Y up");
        ui.radio_value(&mut self.view.camera.up, camera::UpAxis::Z, "Z up");
    }

    /// Undo, Redo and the explode slider, beside the menus.
    fn toolbar(&mut self, ui: &mut egui::Ui) {
        ui.separator();
        let busy = self.ed.busy();
        let snap = self.ed.snap().clone();
        if ui
            .add_enabled(!busy && !snap.undo.is_empty(), egui::Button::new("Undo"))
            .clicked()
        {
            self.undo();
        }
        if ui
            .add_enabled(!busy && !snap.redo.is_empty(), egui::Button::new("Redo"))
            .clicked()
        {
            self.redo();
        }
        ui.separator();
        let vr = if self.ed.vr.starting() {
            "Starting VR…"
        } else if self.ed.vr.active() {
            "Leave VR"
        } else {
            "Enter VR"
        };
        if ui
            .add_enabled(!self.ed.vr.starting(), egui::Button::new(vr))
            .on_hover_text("put the headset on: the same parts, edited with both hands")
            .clicked()
        {
            self.toggle_vr();
        }
        ui.separator();
        let l = ui.label("Explode");
        ui.add(egui::Slider::new(&mut self.ed.view.explode, 0.0..=1.0).show_value(false))
            .labelled_by(l.id);
    }

    fn status_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if let Some((label, frac, secs)) = self.ed.job_status() {
                ui.spinner();
                ui.label(format!("{label} ({secs:.1} s)"));
                ui.add(
                    egui::ProgressBar::new(frac)
                        .desired_width(160.0)
                        .show_percentage(),
                );
                if ui.button("Cancel").clicked() {
                    self.ed.cancel();
                }
            }
            // The facts on the right first; the message gets the room left, cut to fit
            // (all of it on hover).
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                let snap = self.ed.snap().clone();
                let leaves = snap.tree.leaves().len();
                let too_big = snap.facts.values().filter(|i| !i.fits).count();
                ui.label(format!(
                    "{leaves} parts{} · {}{}",
                    if too_big > 0 {
                        format!(", {too_big} too big")
                    } else {
                        String::new()
                    },
                    self.ed
                        .files
                        .project_path
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_else(|| "unsaved project".into()),
                    if self.ed.dirty() { " *" } else { "" }
                ));
                ui.with_layout(egui::Layout::left_to_right(egui::Align::Center), |ui| {
                    let red = Color32::from_rgb(255, 120, 120);
                    if let Some(m) = self.ed.messages.last() {
                        let col = if m.error {
                            red
                        } else {
                            ui.visuals().text_color()
                        };
                        ui.add(egui::Label::new(RichText::new(&m.text).color(col)).truncate())
                            .on_hover_text(&m.text);
                    }
                    if let Some(e) = &self.ed.snap().recovery_error {
                        ui.add(egui::Label::new(RichText::new(e).color(red)).truncate())
                            .on_hover_text(e);
                    }
                });
            });
        });
    }

    fn modals(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.restore_modal(&ctx);
        self.quit_modal(&ctx);
        self.path_modal(&ctx);
    }

    /// After a crash: restore the recovered session, or discard it.
    fn restore_modal(&mut self, ctx: &egui::Context) {
        if let Some(p) = self.ed.files.pending_restore.clone() {
            egui::Window::new("Restore the last session?")
                .collapsible(false)
                .resizable(false)
                .anchor(egui::Align2::CENTER_CENTER, egui::vec2(0.0, 0.0))
                .show(ctx, |ui| {
                    ui.label(format!(
                        "screwsplit did not close cleanly. The last session had {} cut(s) on {}.",
                        p.cuts.len(),
                        p.source
                            .builtin
                            .clone()
                            .or_else(|| p.source.path.as_ref().map(|x| x.display().to_string()))
                            .unwrap_or_default()
                    ));
                    ui.horizontal(|ui| {
                        if ui.button("Restore").clicked() {
                            self.ed.restore();
                        }
                        if ui.button("Discard").clicked() {
                            self.ed.discard_restore();
                        }
                    });
                });
        }
    }

    /// Unsaved changes at quit: save, quit anyway, or stay.
    fn quit_modal(&mut self, ctx: &egui::Context) {
        if self.ed.prompts.quit_prompt {
            egui::Window::new("Unsaved changes")
                .collapsible(false)
                .resizable(false)
                .anchor(egui::Align2::CENTER_CENTER, egui::vec2(0.0, 0.0))
                .show(ctx, |ui| {
                    ui.label("The project has changes that are not saved.");
                    ui.horizontal(|ui| {
                        if ui.button("Save").clicked() {
                            self.ed.prompts.quit_prompt = false;
                            if self.ed.save(None) {
                                self.ed.prompts.quit_confirmed = true;
                                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                            } else {
                                self.open_dialog(DialogKind::SaveAs);
                            }
                        }
                        if ui.button("Quit without saving").clicked() {
                            self.ed.prompts.quit_prompt = false;
                            self.ed.prompts.quit_confirmed = true;
                            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                        }
                        if ui.button("Cancel").clicked() {
                            self.ed.prompts.quit_prompt = false;
                        }
                    });
                });
        }
    }

    /// A typed path, where no file-dialog portal runs.
    fn path_modal(&mut self, ctx: &egui::Context) {
        if let Some((kind, mut text)) = self.ui.path_prompt.take() {
            let mut keep = true;
            egui::Window::new("Path")
                .collapsible(false)
                .show(ctx, |ui| {
                    ui.label(format!("{kind:?}: type a path"));
                    let r = ui.text_edit_singleline(&mut text);
                    ui.horizontal(|ui| {
                        let enter = r.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
                        if ui.button("OK").clicked() || enter {
                            keep = false;
                            let p = PathBuf::from(text.trim());
                            self.file_chosen(kind, p);
                        }
                        if ui.button("Cancel").clicked() {
                            keep = false;
                        }
                    });
                });
            if keep {
                self.ui.path_prompt = Some((kind, text));
            }
        }
    }

    fn handle_close(&mut self, ui: &mut egui::Ui) {
        let close = ui.input(|i| i.viewport().close_requested());
        if !close {
            return;
        }
        if self.ed.dirty() && !self.ed.prompts.quit_confirmed && self.script.is_none() {
            ui.ctx()
                .send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.ed.prompts.quit_prompt = true;
        } else {
            self.ed.quit(std::time::Duration::from_secs(10));
        }
    }

    fn handle_drops(&mut self, ui: &mut egui::Ui) {
        let dropped: Vec<PathBuf> = ui.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        });
        if let Some(p) = dropped.into_iter().next() {
            let is_project = p.extension().is_some_and(|e| e == "screwsplit");
            let kind = if is_project {
                DialogKind::OpenProject
            } else {
                DialogKind::OpenModel
            };
            self.file_chosen(kind, p);
        }
        let hovering = ui.input(|i| !i.raw.hovered_files.is_empty());
        if hovering {
            let r = ui.ctx().content_rect();
            ui.ctx()
                .layer_painter(egui::LayerId::new(
                    egui::Order::Foreground,
                    egui::Id::unique("screwsplit-drop"),
                ))
                .text(
                    r.center(),
                    egui::Align2::CENTER_CENTER,
                    "Drop a model (OBJ, STL, PLY, 3MF) or a .screwsplit project",
                    egui::FontId::proportional(22.0),
                    Color32::WHITE,
                );
        }
    }
}

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let gpu = frame.gl().is_some();
        EditorApp::ui(self, ui, gpu);
    }
}

/// MSAA samples: `$SCREWSPLIT_MSAA` if set; else 4 where a GPU render node exists, and 0
/// where Mesa must rasterize in software (no `/dev/dri/renderD*`): there 4× MSAA alone
/// takes a 110k-triangle frame from ~40 ms to ~105 ms on 2 cores.
fn multisampling() -> u16 {
    if let Some(n) = std::env::var("SCREWSPLIT_MSAA")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        return n;
    }
    let gpu = std::fs::read_dir("/dev/dri").is_ok_and(|d| {
        d.flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with("renderD"))
    });
    if gpu {
        4
    } else {
        0
    }
}

/// Opens the editor window on the demo model (or `model`), blocking until it closes.
pub fn run(model: Option<String>) -> anyhow::Result<()> {
    run_with(model, false)
}

/// [`run`]; `any_thread` lets the window's event loop run off the main thread (the GUI
/// tests start the editor from a test thread).
pub fn run_with(model: Option<String>, any_thread: bool) -> anyhow::Result<()> {
    run_with_vr(model, any_thread, false)
}

/// [`run_with`], entering VR at once when `vr` is set (`screwsplit --vr`).
pub fn run_with_vr(model: Option<String>, any_thread: bool, vr: bool) -> anyhow::Result<()> {
    let data_dir = files::default_data_dir();
    let ed = match &model {
        Some(m) => Editor::open_arg(m, data_dir)?,
        None => Editor::demo(data_dir)?,
    };
    let mut app = EditorApp::new(ed);
    app.script = script::Script::from_env()?;
    app.enter_vr_at_start = vr;
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("screwsplit")
            .with_inner_size([1280.0, 800.0])
            .with_drag_and_drop(true),
        depth_buffer: 24,
        multisampling: multisampling(),
        renderer: eframe::Renderer::Glow,
        event_loop_builder: any_thread.then(|| {
            Box::new(|b: &mut eframe::EventLoopBuilder<eframe::UserEvent>| {
                use winit::platform::x11::EventLoopBuilderExtX11 as _;
                b.with_any_thread(true);
            }) as eframe::EventLoopBuilderHook
        }),
        ..Default::default()
    };
    eframe::run_native(
        "screwsplit",
        options,
        Box::new(move |_cc| Ok(Box::new(app))),
    )
    .map_err(|e| anyhow::anyhow!("the editor window could not start: {e}"))
}
