//! The editor's state, apart from any window or GL, split by responsibility: the document
//! ([`Doc`]: host handle and snapshot), files ([`Files`]), the view's part state
//! ([`ViewState`]), the selection and the section being edited ([`SectionEdit`]), the
//! preview worker, and the render meshes. Tests drive it through the UI (egui_kittest)
//! without a GPU.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::DVec3;

use screwsplit_core::connector::ConnectorSpec;
use screwsplit_core::contour::Section;
use screwsplit_core::document::{
    Command, CutId, PartId, PartKind, PrinterSettings, Project, Session,
};
use screwsplit_core::geom::RigidMotion;
use screwsplit_core::host::{HostError, OpenSource, Origin, Outcome, Reply, Request, Snapshot};
use screwsplit_core::mesh::KeyedMesh;
use screwsplit_core::open;
use screwsplit_core::optimize::{FoundBy, Optimized};
use screwsplit_core::pipeline::{CutParams, PreviewDetail};
use screwsplit_core::preview::{
    Answer, PickIntent, PickJob, PickPart, Picked, PreviewJob, Previewer,
};
use screwsplit_core::repair::RepairOptions;
use screwsplit_render::RenderMeshes;

use super::doc::{Doc, Purpose};
use super::edit::Asked;
pub use super::edit::{EditTarget, SectionEdit, Selection};
pub use super::files::default_data_dir;
use super::files::Files;
pub use super::view_state::{ScrewPreview, ViewState};

/// A message for the user.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    /// True for errors, false for information.
    pub error: bool,
    /// The text.
    pub text: String,
}

/// Settings for what the user makes next.
#[derive(Clone, Copy, Debug, Default)]
pub struct Settings {
    /// Connector settings for new sections.
    pub new_connector: ConnectorSpec,
    /// Open models with the shape-changing repairs (fill holes, resolve
    /// self-intersections); the lossless fixes always run.
    pub repair_on_open: bool,
    /// In VR, the left hand aims and cuts (the right one by default).
    pub vr_left_handed: bool,
}

/// Modal state of the UI that the editor's logic needs (quitting, renaming).
#[derive(Clone, Debug, Default)]
pub struct Prompts {
    /// A part being renamed and the text typed so far.
    pub renaming: Option<(PartId, String)>,
    /// The model's size field: the size it was filled with, and its text.
    pub sizing: Option<(String, String)>,
    /// "Split to fit": the plan shown for Apply or Discard, and the document revision it
    /// was made on.
    pub split: Option<(Box<screwsplit_core::plan::Plan>, u64)>,
    /// "Split to fit": the most parts (0: the planner's automatic limit), and the size to
    /// scale to first (empty: as it is).
    pub split_ask: (usize, String),
    /// The quit prompt is showing (unsaved changes).
    pub quit_prompt: bool,
    /// Quit was confirmed.
    pub quit_confirmed: bool,
    /// The model being opened (to offer a repair if it fails).
    pub opening_model: Option<(String, RepairOptions)>,
    /// A model that could not be opened as it is: the inspector offers to open it with
    /// the shape-changing repairs or solidified.
    pub failed_open: Option<String>,
}

/// The screwing check as the view draws it.
#[derive(Clone, Default)]
pub struct CollisionDisplay {
    /// S, translucent.
    pub swept: Option<KeyedMesh>,
    /// I as a mesh (swept check), red.
    pub region: Option<KeyedMesh>,
    /// Points of I, mm (model coordinates of the cut part).
    pub points: Vec<DVec3>,
    /// The verdict.
    pub collides: bool,
}

/// The editor's whole state. Every change to the project is a [`Command`] sent to the
/// document host.
pub struct Editor {
    /// The document: host handle and snapshot.
    pub doc: Doc,
    /// Files and recovery bookkeeping.
    pub files: Files,
    /// Hidden and isolated parts, exploded view, screwing animation.
    pub view: ViewState,
    /// The selection.
    pub selection: Selection,
    /// The section being placed or edited.
    pub edit: Option<SectionEdit>,
    /// Messages, newest last.
    pub messages: Vec<Message>,
    /// Settings for new sections and opened models.
    pub settings: Settings,
    /// Prompts the UI shows.
    pub prompts: Prompts,
    /// Render meshes by content (built off the UI thread).
    pub meshes: RenderMeshes,
    previews: Previewer,
    /// The pick waiting for its answer (newer picks replace older ones) and the revision
    /// it was made on.
    pending_pick: Option<(u64, u64)>,
    /// The document (`Snapshot::document`) the editor's state is about.
    document: u64,
    /// The VR session, if one starts or runs.
    pub vr: super::vr_link::VrLink,
    /// A pointer button is down this frame (set by the front end before [`Editor::poll`]):
    /// while it is, a moving section is previewed at [`PreviewDetail::Drag`].
    pub pointer_down: bool,
}

impl Editor {
    /// An editor on `session` opened from `origin`. `data_dir` holds the recovery file;
    /// when one from an earlier run is there, it waits in `files.pending_restore`.
    pub fn new(session: Session, origin: Origin, data_dir: Option<PathBuf>) -> Editor {
        let (files, note) = Files::open(data_dir);
        // A crashed session's recovery file is kept until the user restores or discards it.
        let recovery = files
            .recovery_path()
            .filter(|_| files.pending_restore.is_none());
        let doc = Doc::new(session, origin, recovery);
        Editor::with_doc(doc, files, note)
    }

    /// An editor on `doc` (its own host or someone else's), with `files`.
    pub fn with_doc(doc: Doc, mut files: Files, note: Option<String>) -> Editor {
        let snap = doc.snap().clone();
        files.saved = (!snap.origin.recovered).then(|| snap.project.clone());
        files.project_path = snap.origin.project_file.clone();
        let mut e = Editor {
            doc,
            files,
            view: ViewState::default(),
            selection: Selection::None,
            edit: None,
            messages: Vec::new(),
            settings: Settings::default(),
            prompts: Prompts::default(),
            meshes: RenderMeshes::new(),
            previews: Previewer::spawn(),
            pending_pick: None,
            document: snap.document,
            vr: super::vr_link::VrLink::default(),
            pointer_down: false,
        };
        e.settings.new_connector.clearance_mm = snap.project.printer.default_clearance_mm;
        if let Some(n) = note {
            e.info(n);
        }
        e.warm();
        e
    }

    /// The editor on the embedded demo model.
    pub fn demo(data_dir: Option<PathBuf>) -> anyhow::Result<Editor> {
        let s = open::open_model(open::DEMO_ARG, None, RepairOptions::default())?;
        let origin = Origin {
            model: open::DEMO_ARG.into(),
            ..Origin::default()
        };
        Ok(Editor::new(s, origin, data_dir))
    }

    /// The editor on `arg`: a `.screwsplit` project, a model file or `@demo`.
    pub fn open_arg(arg: &str, data_dir: Option<PathBuf>) -> anyhow::Result<Editor> {
        if arg.ends_with(".screwsplit") {
            let path = PathBuf::from(arg);
            let s = open::open_project_file(&path)?;
            let origin = Origin {
                model: open::model_arg(&s),
                project_file: Some(path),
                recovered: false,
            };
            Ok(Editor::new(s, origin, data_dir))
        } else {
            let s = match open::open_model(arg, None, RepairOptions::default()) {
                Ok(s) => s,
                // A model that loads but cannot be cut as it is: open the editor on the
                // demo with the offer to repair it, as opening it from the editor does.
                Err(e @ screwsplit_core::error::Error::BadMesh(_)) => {
                    let mut ed = Editor::demo(data_dir)?;
                    ed.error(e.to_string());
                    ed.prompts.failed_open = Some(arg.to_string());
                    return Ok(ed);
                }
                Err(e) => return Err(e.into()),
            };
            let origin = Origin {
                model: arg.to_string(),
                ..Origin::default()
            };
            Ok(Editor::new(s, origin, data_dir))
        }
    }

    /// Wakes `wake` whenever the host, the preview worker or the render meshes have
    /// something new (a UI repaints there).
    pub fn set_waker(&self, wake: impl Fn() + Clone + Send + Sync + 'static) {
        self.doc.set_waker(wake.clone());
        self.previews.set_waker(wake.clone());
        self.meshes.set_waker(wake);
    }

    // ---- The document ----

    /// The snapshot shown.
    pub fn snap(&self) -> &Arc<Snapshot> {
        self.doc.snap()
    }
    /// The project shown.
    pub fn project(&self) -> &Project {
        &self.doc.snap().project
    }
    /// The model argument of the document (`@demo` or a path).
    pub fn model(&self) -> &str {
        &self.doc.snap().origin.model
    }
    /// True while a request of any front end is queued or running.
    pub fn busy(&self) -> bool {
        self.doc.busy()
    }
    /// True while the preview worker computes.
    pub fn previewing(&self) -> bool {
        self.previews.busy()
    }
    /// The running request's label, progress in [0, 1] and seconds so far.
    pub fn job_status(&self) -> Option<(String, f32, f64)> {
        let s = self.doc.snap();
        s.job.as_ref().map(|j| {
            (
                j.label.clone(),
                j.progress.fraction(),
                j.started.elapsed().as_secs_f64(),
            )
        })
    }
    /// Asks the running request to stop; the document stays as it was before it.
    pub fn cancel(&self) {
        self.doc.cancel();
    }
    /// True when the project differs from the one last saved or opened.
    pub fn dirty(&self) -> bool {
        self.files.dirty(self.project())
    }

    /// Adds an error message.
    pub fn error(&mut self, text: impl Into<String>) {
        self.messages.push(Message {
            error: true,
            text: text.into(),
        });
    }
    /// Adds an information message.
    pub fn info(&mut self, text: impl Into<String>) {
        self.messages.push(Message {
            error: false,
            text: text.into(),
        });
    }

    /// Takes what the host, the preview worker and the render-mesh worker finished; call
    /// once per frame, before drawing. Never blocks.
    pub fn poll(&mut self) {
        let (fresh, replies) = self.doc.poll();
        for (purpose, reply) in replies {
            self.on_reply(purpose, reply);
        }
        if fresh {
            self.after_change();
        }
        for a in self.previews.poll() {
            self.on_answer(a);
        }
        self.meshes.poll();
        self.meshes
            .trim(screwsplit_render::mesh::RENDER_CACHE_BYTES);
        self.update_preview();
        match self.vr.poll() {
            Some(super::vr_link::VrEvent::Started) => {
                self.info("VR: the headset shows the model; edits there appear here too")
            }
            Some(super::vr_link::VrEvent::Failed(why)) => self.error(format!("VR: {why}")),
            Some(super::vr_link::VrEvent::Ended(why)) => {
                self.info(format!("VR ended ({why}); everything is kept"))
            }
            None => {}
        }
    }

    /// Starts VR on this document (off the UI thread); `model_up` is the model's up axis
    /// (the desktop view's). The answer comes as a message in a later poll.
    pub fn enter_vr(&mut self, model_up: DVec3) {
        let handle = self.doc.handle();
        let dominant = if self.settings.vr_left_handed {
            screwsplit_vr::interaction::Handedness::Left
        } else {
            screwsplit_vr::interaction::Handedness::Right
        };
        self.vr.enter(handle, model_up, dominant);
    }

    /// Blocks until the host, the preview worker and the render meshes are idle (at most
    /// `timeout`), taking their results; true when all are. For tests and scripts.
    pub fn settle(&mut self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            let idle = self.doc.wait_idle(left) && self.previews.wait_idle(left);
            self.poll();
            let _ = self.meshes.wait_ready(Duration::from_millis(1));
            if idle && !self.doc.waiting() && !self.previews.busy() {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
        }
    }

    fn on_reply(&mut self, purpose: Purpose, reply: Reply) {
        match reply.result {
            Ok(outcome) => match (purpose, outcome) {
                (Purpose::Export, Outcome::Exported(s)) => self.info(format!(
                    "exported {} parts to {}{}",
                    s.parts.len(),
                    s.folder.display(),
                    s.pictures_skipped
                        .as_ref()
                        .map_or_else(String::new, |why| format!(" (no pictures: {why})"))
                )),
                (Purpose::Optimize(target, sent), Outcome::Optimized(o)) => {
                    self.optimized(&o, target, sent)
                }
                (Purpose::Plan, Outcome::Planned(plan)) => self.planned(plan),
                (Purpose::Export, Outcome::CouponWritten(s)) => self.info(format!(
                    "wrote the fit-test coupon ({} parts) to {}: print it, then set the clearance that screws smoothly as Default clearance",
                    s.parts.len(),
                    s.folder.display()
                )),
                _ => {}
            },
            Err(HostError::Cancelled { label }) => {
                self.info(format!("\"{label}\" cancelled; nothing changed"))
            }
            Err(e) => {
                if purpose == Purpose::Open {
                    // Offer the repairs that were not tried yet.
                    self.prompts.failed_open = self
                        .prompts
                        .opening_model
                        .take()
                        .filter(|(_, r)| r.solidify_voxels.is_none())
                        .map(|(m, _)| m);
                }
                self.error(e.to_string())
            }
        }
        if purpose == Purpose::Open {
            self.prompts.opening_model = None;
        }
    }

    /// A new document is open (whichever front end opened it): start afresh on it.
    fn opened(&mut self) {
        let snap = self.doc.snap().clone();
        self.document = snap.document;
        self.files.saved = (!snap.origin.recovered).then(|| snap.project.clone());
        self.files.project_path = snap.origin.project_file.clone();
        self.selection = Selection::None;
        self.edit = None;
        self.view = ViewState::default();
        let recent = snap.origin.project_file.clone().or_else(|| {
            (!snap.origin.model.starts_with(open::DEMO_ARG))
                .then(|| PathBuf::from(&snap.origin.model))
        });
        if let Some(p) = recent {
            self.files.add_recent(p);
        }
    }

    /// The snapshot changed: keep the selection and the edit valid, drop what is gone.
    fn after_change(&mut self) {
        let snap = self.doc.snap().clone();
        if snap.document != self.document {
            self.opened();
        }
        match self.selection {
            Selection::Part(p) if !snap.tree.parts.contains_key(&p) => {
                self.selection = Selection::None
            }
            Selection::Cut(c) if !snap.project.cuts.iter().any(|x| x.id == c) => {
                self.selection = Selection::None
            }
            _ => {}
        }
        if let Some(EditTarget::Cut(c)) = self.edit.as_ref().map(|e| e.target) {
            match snap.project.cuts.iter().find(|x| x.id == c) {
                Some(cut) => {
                    let params = cut.params;
                    self.edit_cut(c, params);
                }
                None => self.edit = None,
            }
        }
        self.view.hidden.retain(|p| snap.tree.parts.contains_key(p));
        if self
            .view
            .isolated
            .is_some_and(|p| !snap.tree.parts.contains_key(&p))
        {
            self.view.isolated = None;
        }
        if self
            .view
            .screw
            .is_some_and(|s| snap.tree.cut(s.cut).is_none())
        {
            self.view.screw = None;
        }
        // Render meshes: keep those of every part of the tree (undo shows ancestors again)
        // and, within a budget, the most recent others (redo shows them again).
        let live: std::collections::HashSet<_> = snap
            .tree
            .parts
            .values()
            .map(|p| p.key)
            .chain(snap.tree.cuts.iter().flat_map(|(_, o)| {
                o.collision_meshes.iter().flat_map(|c| {
                    std::iter::once(c.swept.key).chain(c.region.as_ref().map(|r| r.key))
                })
            }))
            .collect();
        self.meshes.set_live(live);
        self.warm();
    }

    /// Builds the leaves' BVHs and render meshes ahead of the first click and frame.
    fn warm(&mut self) {
        let snap = self.doc.snap().clone();
        let leaves: Vec<(screwsplit_core::mesh::MeshKey, Arc<screwsplit_core::Mesh>)> = snap
            .tree
            .leaves()
            .into_iter()
            .map(|p| (p.key, p.mesh.clone()))
            .collect();
        for (k, m) in &leaves {
            let _ = self.meshes.want(*k, m);
        }
        self.previews.warm(leaves);
    }

    // ---- Commands ----

    fn send(&mut self, request: Request, purpose: Purpose) {
        self.doc.send(request, purpose);
    }

    /// Applies `cmd` (one undo step).
    pub fn apply(&mut self, cmd: Command) {
        self.send(
            Request::Apply {
                command: cmd,
                merge: None,
            },
            Purpose::Edit,
        );
    }
    /// Undoes the last step, whichever front end made it.
    pub fn undo(&mut self) {
        self.send(Request::Undo, Purpose::Edit);
    }
    /// Redoes the last undone step.
    pub fn redo(&mut self) {
        self.send(Request::Redo, Purpose::Edit);
    }
    /// Opens a model file (or `@demo`), repaired as the settings say (the lossless fixes
    /// always).
    pub fn open_model(&mut self, model: String) {
        let repair = RepairOptions {
            repair: self.settings.repair_on_open,
            solidify_voxels: None,
        };
        self.open_model_with(model, repair);
    }
    /// Opens a model file (or `@demo`) with these repairs.
    pub fn open_model_with(&mut self, model: String, repair: RepairOptions) {
        self.prompts.failed_open = None;
        self.prompts.opening_model = Some((model.clone(), repair));
        self.send(
            Request::Open(OpenSource::Model { model, repair }),
            Purpose::Open,
        );
    }
    /// Opens a project file.
    pub fn open_project(&mut self, path: PathBuf) {
        self.send(Request::Open(OpenSource::ProjectFile(path)), Purpose::Open);
    }
    /// Reopens the session recovered after a crash (and keeps the recovery file again).
    pub fn restore(&mut self) -> bool {
        let Some(p) = self.files.pending_restore.take() else {
            return false;
        };
        self.keep_recovery();
        self.send(Request::Open(OpenSource::Recovered(p)), Purpose::Open);
        true
    }
    /// Forgets the recovered session: the recovery file now follows this session.
    pub fn discard_restore(&mut self) {
        self.files.pending_restore = None;
        self.keep_recovery();
    }
    fn keep_recovery(&mut self) {
        if let Some(p) = self.files.recovery_path() {
            self.send(Request::SetRecoveryFile(Some(p)), Purpose::ClearRecovery);
        }
    }
    /// Writes the parts folder.
    pub fn export(&mut self, folder: PathBuf) {
        self.send(Request::Export { folder }, Purpose::Export);
    }
    /// Resizes the model as the size field `text` asks ([`limits::parse_size`]: a length,
    /// a factor or the file's units): one undoable command, recorded in the project. A
    /// text that is no size is refused with why, and nothing changes.
    pub fn set_size(&mut self, text: &str) -> bool {
        let snap = self.doc.snap().clone();
        let scale = snap.project.source.scale;
        let extent_file = snap.model_size_mm / scale;
        match screwsplit_core::limits::parse_size(text).and_then(|a| a.factor(extent_file)) {
            Ok(factor) if factor.to_bits() == scale.to_bits() => true,
            Ok(factor) => {
                self.apply(Command::SetScale { factor });
                true
            }
            Err(e) => {
                self.error(format!("{e}"));
                false
            }
        }
    }
    /// Plans "Split to fit" for the printer of the project, the planned cuts copying the
    /// connector of new sections; with `scale_to` (the size field's syntax) the model is
    /// resized first, as its own undo step. The plan is shown for Apply or Discard.
    pub fn plan_split(&mut self, max_parts: Option<usize>, scale_to: &str) {
        if !scale_to.trim().is_empty() && !self.set_size(scale_to) {
            return;
        }
        let Ok(section) = Section::new(DVec3::ZERO, DVec3::Z, 1.0) else {
            return;
        };
        let template = CutParams {
            section,
            connector: self.settings.new_connector,
            ..CutParams::new(section)
        };
        let mut settings =
            screwsplit_core::plan::FitSettings::new(&self.project().printer, template);
        settings.max_parts = max_parts;
        self.prompts.split = None;
        self.send(Request::Plan { settings }, Purpose::Plan);
    }
    /// Applies the plan shown as ordinary cuts, one undo step ("Split to fit").
    pub fn apply_split(&mut self) {
        let Some((plan, revision)) = self.prompts.split.take() else {
            return;
        };
        if revision != self.doc.snap().revision {
            self.info("the document changed since the plan was made; press Split to fit again");
            return;
        }
        let key = screwsplit_core::document::MergeKey::fresh();
        for c in &plan.cuts {
            self.send(
                Request::Apply {
                    command: Command::AddCut {
                        params: c.params,
                        target: Some(c.target),
                    },
                    merge: Some(key),
                },
                Purpose::Edit,
            );
        }
        self.info(format!(
            "split to fit: {} cuts, {} parts",
            plan.cuts.len(),
            plan.parts
        ));
    }
    /// Drops the plan shown.
    pub fn discard_split(&mut self) {
        self.prompts.split = None;
    }
    fn planned(&mut self, plan: Box<screwsplit_core::plan::Plan>) {
        let msg = format!(
            "planned {} cuts: {} parts (at least {} by volume), {} threaded, {} dowels{}{}",
            plan.cuts.len(),
            plan.parts,
            plan.lower_bound,
            plan.threads,
            plan.dowels,
            plan.found_by.summary_suffix(),
            if plan.complete {
                String::new()
            } else {
                format!("; not every part fits: {}", plan.unmet.join("; "))
            }
        );
        if plan.complete {
            self.info(msg);
        } else {
            self.error(msg);
        }
        self.prompts.split = Some((plan, self.doc.snap().revision));
    }
    /// Writes a fit-test coupon of `spec` for the project's printer into `folder`.
    pub fn write_coupon(&mut self, folder: PathBuf, spec: screwsplit_core::coupon::CouponSpec) {
        let printer = self.project().printer;
        self.send(
            Request::Coupon {
                spec,
                printer,
                folder,
            },
            Purpose::Export,
        );
    }
    /// Changes the printer (and the clearance new sections start with).
    pub fn set_printer(&mut self, p: PrinterSettings) {
        self.settings.new_connector.clearance_mm = p.default_clearance_mm;
        self.apply(Command::SetPrinter(p));
    }
    /// Removes cut `id` (and the cuts of its parts).
    pub fn remove_cut(&mut self, id: CutId) {
        self.apply(Command::RemoveCut { id });
        self.edit = None;
    }
    /// Names part `part`.
    pub fn rename(&mut self, part: PartId, name: String) {
        self.apply(Command::RenamePart { part, name });
    }

    /// Saves the project to `path` (or the current project file). On failure the file
    /// is as it was and the message says why.
    pub fn save(&mut self, path: Option<PathBuf>) -> bool {
        let Some(path) = path.or_else(|| self.files.project_path.clone()) else {
            self.info("choose where to save the project (Save as)");
            return false;
        };
        let project = self.doc.snap().project.clone();
        match self.files.save(&project, &path) {
            Ok(()) => {
                self.info(format!("saved {}", path.display()));
                true
            }
            Err(e) => {
                self.error(format!("saving failed: {e}; the file was not changed"));
                false
            }
        }
    }

    /// A clean quit: stops the running request and removes the recovery file (after the
    /// requests already sent). Waits at most `timeout`.
    pub fn quit(&mut self, timeout: Duration) {
        self.doc.cancel();
        self.send(Request::ClearRecovery, Purpose::ClearRecovery);
        let _ = self.doc.wait_idle(timeout);
        self.poll();
    }

    /// Commits the new section as an `AddCut` — at once, or as soon as the preview of the
    /// section as it is now comes back (and only if the section is still the same and the
    /// preview says it is valid).
    pub fn commit_section(&mut self) -> bool {
        let Some(e) = &mut self.edit else {
            self.info("place a section first: click on the model, or press New section");
            return false;
        };
        if e.target != EditTarget::New {
            return false;
        }
        if !e.current() {
            e.commit_when_ready = Some(e.params);
            return true;
        }
        e.commit_when_ready = None;
        if let Err(why) = &e.preview {
            let why = why.clone();
            self.error(format!("cannot cut here: {why}"));
            return false;
        }
        let cmd = Command::AddCut {
            params: e.params,
            target: e.part,
        };
        self.apply(cmd);
        self.edit = None;
        true
    }

    /// Drops the section being placed or edited (Esc, Discard), and a click still being
    /// answered.
    pub fn discard_edit(&mut self) {
        self.edit = None;
        self.pending_pick = None;
    }

    /// When an existing cut's edited parameters differ from the project's, their preview
    /// is valid and no drag is in progress, applies them as one `EditCut`.
    pub fn flush_cut_edit(&mut self, dragging: bool) {
        if dragging || self.doc.waiting_for(Purpose::Edit) {
            return;
        }
        let Some(e) = &self.edit else { return };
        let EditTarget::Cut(id) = e.target else {
            return;
        };
        let params = e.params;
        let Some(cut) = self.project().cuts.iter().find(|c| c.id == id) else {
            return;
        };
        // Leave the cut as it is until the section is valid again, and never send the
        // same parameters twice (a failed or cancelled edit waits for a new change).
        if cut.params == params || e.sent == Some(params) || !e.current() || e.preview.is_err() {
            return;
        }
        if let Some(e) = &mut self.edit {
            e.sent = Some(params);
        }
        self.apply(Command::EditCut { id, params });
    }

    /// Runs the section optimizer on the edited section; the answer replaces the edit's
    /// section, which for a cut becomes one `EditCut`.
    pub fn optimize_section(&mut self) -> bool {
        let Some(e) = &self.edit else {
            self.info("place or select a section to optimize");
            return false;
        };
        let Some(part) = e.part else {
            self.error("the section is not on a part; move it onto the model first");
            return false;
        };
        let (params, target) = (e.params, e.target);
        self.send(
            Request::Optimize { part, params },
            Purpose::Optimize(target, params),
        );
        true
    }

    fn optimized(&mut self, o: &Optimized, target: EditTarget, sent: CutParams) {
        let Some(e) = self.edit.as_mut().filter(|e| e.target == target) else {
            return;
        };
        if e.params != sent {
            self.info("the section changed while it was being optimized; press Optimize again");
            return;
        }
        let msg = match o.found_by {
            _ if !o.collision_free => format!(
                "no collision-free section found near this one ({} rotation steps, {} candidates); the collision region is highlighted",
                o.steps.len(),
                o.searched
            ),
            FoundBy::None => "this section already screws out without collision".to_string(),
            how => {
                let tilt = e
                    .params
                    .section
                    .normal
                    .angle_between(o.section.normal)
                    .to_degrees();
                e.params.section = o.section;
                let by = if how == FoundBy::Rotation {
                    format!("the paper's rotation, {} steps", o.steps.len())
                } else {
                    format!("nearest collision-free of {} candidates", o.searched)
                };
                format!("optimized: tilted {tilt:.1}° ({by})")
            }
        };
        self.info(msg);
    }

    // ---- Sections ----

    fn template(&self) -> CutParams {
        CutParams {
            connector: self.settings.new_connector,
            ..CutParams::new(Section {
                center_mm: DVec3::ZERO,
                normal: DVec3::Z,
                radius_mm: Section::DEFAULT_RADIUS_MM,
            })
        }
    }

    /// Starts a new section with `section` and the default connector.
    pub fn new_section(&mut self, section: Section) {
        let params = CutParams {
            section,
            ..self.template()
        };
        self.pending_pick = None;
        self.edit = Some(SectionEdit::new(EditTarget::New, params));
        self.update_preview();
    }

    /// A new section across the middle of the model (horizontal), for the New button.
    pub fn new_section_default(&mut self) {
        let Some(b) = self.doc.snap().tree.root().map(|p| p.mesh.bbox()) else {
            return;
        };
        let r = b.size().max_element() * 0.6;
        if let Ok(s) = Section::new(b.center(), DVec3::Y, r) {
            self.new_section(s);
        }
    }

    /// Opens cut `id`'s parameters (now `params`) for editing.
    pub fn edit_cut(&mut self, id: CutId, params: CutParams) {
        match &mut self.edit {
            Some(e) if e.target == EditTarget::Cut(id) => {
                if e.base == Some(params) {
                    // The project's values stand: an edit in progress stays.
                } else if e.sent == Some(params) || e.params == params {
                    // Our own edit arrived: newer edits made meanwhile stay.
                    e.base = Some(params);
                } else {
                    // Changed elsewhere (undo, another front end): that wins.
                    e.params = params;
                    e.base = Some(params);
                }
            }
            _ => {
                self.pending_pick = None;
                self.edit = Some(SectionEdit::new(EditTarget::Cut(id), params));
            }
        }
        self.update_preview();
    }

    /// Selects `sel`; selecting a cut opens it in the inspector.
    pub fn select(&mut self, sel: Selection) {
        self.pending_pick = None;
        if let Selection::Cut(id) = sel {
            if let Some(c) = self.project().cuts.iter().find(|c| c.id == id) {
                let p = c.params;
                self.edit_cut(id, p);
            }
        } else if matches!(
            self.edit.as_ref().map(|e| e.target),
            Some(EditTarget::Cut(_))
        ) {
            self.edit = None;
        }
        self.selection = sel;
    }

    /// Asks for the preview of the edited section when it or the document changed since
    /// the last ask. Never waits: the answer arrives in a later [`Editor::poll`].
    pub fn update_preview(&mut self) {
        let snap = self.doc.snap().clone();
        let Some(e) = &mut self.edit else { return };
        // Dragging (a pointer is down and the parameters moved since the last question, or
        // it is still down after a coarse one): a coarse screwing check that keeps up with
        // the hand, asked once per change. Released, or a typed edit: the full check, the
        // cut's own. (This runs twice a frame, before and after the input; holding the
        // coarse detail while the pointer is down keeps the first call from asking a full
        // preview of the last step mid-drag.)
        let moved = e.asked.is_some_and(|a| a.params != e.params);
        let was_coarse = e.asked.is_some_and(|a| a.detail == PreviewDetail::Drag);
        let detail = if self.pointer_down && (moved || was_coarse) {
            PreviewDetail::Drag
        } else {
            PreviewDetail::Full
        };
        if e.asked.is_some_and(|a| {
            a.params == e.params && a.revision == snap.revision && a.detail == detail
        }) {
            return;
        }
        let part = match e.target {
            EditTarget::New => None,
            EditTarget::Cut(id) => match snap.project.cuts.iter().find(|c| c.id == id) {
                Some(c) => Some(c.target),
                None => return,
            },
        };
        let seq = self.previews.preview(PreviewJob {
            tree: snap.tree.clone(),
            part,
            params: e.params,
            detail,
        });
        if e.asked.is_none() {
            e.first_seq = seq;
        }
        e.asked = Some(Asked {
            params: e.params,
            revision: snap.revision,
            seq,
            detail,
        });
    }

    fn on_answer(&mut self, a: Answer) {
        match a {
            Answer::Previewed(seq, pv) => {
                let Some(e) = &mut self.edit else { return };
                // Only this edit's answers, newest first: a preview never goes back.
                if seq < e.first_seq || e.shown.is_some_and(|s| seq <= s.seq) {
                    return;
                }
                let asked = e.asked.filter(|a| a.seq == seq);
                e.shown = Some(asked.unwrap_or(Asked {
                    params: pv.params,
                    revision: 0,
                    seq,
                    detail: pv.preview.as_ref().map(|p| p.detail).unwrap_or_default(),
                }));
                e.part = pv.part.ok();
                e.preview = pv.preview;
            }
            Answer::Picked(p) => self.on_picked(p),
            Answer::Failed(seq, why) => {
                if let Some(e) = self
                    .edit
                    .as_mut()
                    .filter(|e| e.asked.is_some_and(|a| a.seq == seq))
                {
                    e.shown = e.asked;
                    e.preview = Err(why.clone());
                }
                self.error(why);
            }
        }
        self.commit_if_ready();
    }

    /// Cuts a section whose Cut was pressed before its preview came back, once the preview
    /// of those very parameters is here; forgets the press if the section changed since.
    fn commit_if_ready(&mut self) {
        let Some(e) = &mut self.edit else { return };
        let Some(pressed) = e.commit_when_ready else {
            return;
        };
        if pressed != e.params {
            e.commit_when_ready = None;
        } else if e.current() {
            self.commit_section();
        }
    }

    fn on_picked(&mut self, p: Picked) {
        let Some((seq, revision)) = self.pending_pick else {
            return;
        };
        if seq != p.seq {
            return;
        }
        self.pending_pick = None;
        match (p.intent, p.hit) {
            (PickIntent::Select, Some(h)) => self.select(Selection::Part(h.part)),
            (_, None) => self.select(Selection::None),
            (PickIntent::Place, Some(_)) => match p.placement {
                Some(Ok(pl)) => {
                    let params = CutParams {
                        section: pl.section,
                        ..self.template()
                    };
                    let mut e = SectionEdit::new(EditTarget::New, params);
                    if let Some(pv) = p.preview {
                        // The click's own preview, computed on the tree it was made on: if
                        // the document changed since, `update_preview` asks again.
                        let asked = Asked {
                            params,
                            revision,
                            seq: p.seq,
                            detail: PreviewDetail::Full,
                        };
                        e.part = pv.part.ok();
                        e.preview = pv.preview;
                        e.shown = Some(asked);
                        e.asked = Some(asked);
                        e.first_seq = p.seq;
                    }
                    self.edit = Some(e);
                    self.update_preview();
                }
                Some(Err(why)) => self.error(why),
                None => {}
            },
        }
    }

    /// A click (or any ray) from `origin` along `dir`, world mm: places the thinnest
    /// section where it hits a visible part, or (`Select`) selects that part. The answer
    /// arrives in a later [`Editor::poll`].
    pub fn click(&mut self, origin: DVec3, dir: DVec3, intent: PickIntent) {
        let snap = self.doc.snap().clone();
        let parts = snap
            .tree
            .leaves()
            .into_iter()
            .filter(|p| self.view.visible(p.id))
            .map(|p| PickPart {
                id: p.id,
                mesh: p.mesh.clone(),
                key: p.key,
                motion: self.part_motion(p.id),
            })
            .collect();
        let job = PickJob {
            origin,
            dir,
            parts,
            intent,
            template: self.template(),
            detail: PreviewDetail::Full,
        };
        let revision = self.doc.snap().revision;
        self.pending_pick = Some((self.previews.pick(job), revision));
    }

    // ---- View ----

    /// Where part `id` is drawn (exploded view, screwing animation).
    pub fn part_motion(&self, id: PartId) -> RigidMotion {
        let s = self.doc.snap();
        self.view.part_motion(&s.tree, id, s.model_size_mm)
    }

    /// Where the part the edited section is on is drawn (identity without one): the
    /// section's model coordinates map to the view through it.
    pub fn edit_motion(&self) -> RigidMotion {
        self.edit
            .as_ref()
            .and_then(|e| e.part)
            .map_or(RigidMotion::IDENTITY, |p| self.part_motion(p))
    }

    /// What the view shows of the screwing check: S and I of the edited section (its live
    /// preview) or, while a cut's section is unchanged, of the built cut.
    pub fn collision_display(&self) -> CollisionDisplay {
        let mut d = CollisionDisplay::default();
        let Some(e) = &self.edit else { return d };
        let snap = self.doc.snap();
        if let EditTarget::Cut(id) = e.target {
            let unchanged = snap
                .project
                .cuts
                .iter()
                .any(|c| c.id == id && c.params == e.params);
            if let (true, Some(out)) = (unchanged, snap.tree.cut(id)) {
                if let Some(k) = &out.info.collision {
                    d.points = k.points_mm.clone();
                    d.collides = k.collides;
                }
                if let Some(m) = &out.collision_meshes {
                    d.region = m.region.clone();
                    d.swept = Some(m.swept.clone());
                }
                return d;
            }
        }
        if let Ok(pv) = &e.preview {
            if let Some(k) = &pv.collision {
                d.points = k.points_mm.clone();
                d.collides = k.collides;
            }
            d.swept = pv.swept.clone();
        }
        d
    }

    /// Parts of the current tree as (id, name, kind, triangles, volume mm³), leaves only: for
    /// tests and the script's dump.
    pub fn leaf_summary(&self) -> Vec<(String, String, PartKind, usize, f64)> {
        self.doc
            .snap()
            .tree
            .leaves()
            .into_iter()
            .map(|p| {
                (
                    p.id.to_string(),
                    p.name.clone(),
                    p.kind,
                    p.mesh.triangles.len(),
                    p.mesh.signed_volume(),
                )
            })
            .collect()
    }
}
