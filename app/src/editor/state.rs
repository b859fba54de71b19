//! The editor's state, apart from any window or GL: the session, the selection, the section
//! being placed or edited with its live preview, background jobs and the recovery file.
//! Tests drive this through the UI (egui_kittest) without a GPU.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc};
use std::time::Instant;

use glam::{DMat3, DVec3};

use screwsplit_core::connector::ConnectorSpec;
use screwsplit_core::contour::Section;
use screwsplit_core::document::{
    self, Command, PartKind, PartsTree, PrinterSettings, Project, Session,
};
use screwsplit_core::export::{self, ExportSummary};
use screwsplit_core::geom::Aabb;
use screwsplit_core::mesh::bvh::Bvh;
use screwsplit_core::optimize::{self, OptimizeSettings, Optimized};
use screwsplit_core::pipeline::{self, CutParams, CutPreview};
use screwsplit_core::progress::Progress;
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::{Error, Mesh};

use super::render_mesh::RenderMesh;
use crate::open;

/// A part's id in the tree (`root`, `1a`, `1b`, `1s`, …).
pub type PartId = String;

/// What is selected.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Selection {
    /// Nothing.
    None,
    /// A part of the tree.
    Part(PartId),
    /// A cut: the inspector edits its parameters.
    Cut(u32),
}

/// Which section the inspector and the viewport handles edit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EditTarget {
    /// A new section, committed by Cut (a new [`Command::AddCut`]).
    New,
    /// An existing cut: changes become one [`Command::EditCut`] each, once a drag ends.
    Cut(u32),
}

/// The section being placed or edited and its live preview.
#[derive(Clone, Debug)]
pub struct SectionEdit {
    /// What it edits.
    pub target: EditTarget,
    /// The parameters as edited now.
    pub params: CutParams,
    /// The preview of `params`, or why the section is invalid (in words).
    pub preview: Result<CutPreview, String>,
    /// The part the section applies to (when found).
    pub part: Option<PartId>,
    /// The preview's swept-set envelope, ready to draw (key, mesh).
    pub swept_render: Option<(usize, Arc<RenderMesh>)>,
    previewed: Option<(CutParams, u64)>,
}

impl SectionEdit {
    /// An edit of `target` at `params`, not previewed yet.
    fn new(target: EditTarget, params: CutParams) -> SectionEdit {
        SectionEdit {
            target,
            params,
            preview: Err("not previewed yet".into()),
            part: None,
            swept_render: None,
            previewed: None,
        }
    }
}

/// Per-part facts shown in the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct PartInfo {
    /// Triangle count.
    pub triangles: usize,
    /// Volume, mm³.
    pub volume_mm3: f64,
    /// Bounding box as modelled, mm.
    pub bbox: Aabb,
    /// Size in print orientation, mm.
    pub print_size_mm: DVec3,
    /// Fits the printer's build volume in print orientation.
    pub fits: bool,
}

/// A message for the user.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    /// True for errors, false for information.
    pub error: bool,
    /// The text.
    pub text: String,
}

/// Work that runs off the UI thread.
#[derive(Clone, Debug)]
pub enum Work {
    /// Apply a command (with a drag's merge key).
    Apply(Command, Option<u64>),
    /// Undo one step.
    Undo,
    /// Redo one step.
    Redo,
    /// Open a model file (or `@demo`), optionally repairing self-intersections.
    OpenModel(String, bool),
    /// Open a project file.
    OpenProject(PathBuf),
    /// Reopen a project recovered after a crash.
    Restore(Project),
    /// Export the parts folder.
    Export(PathBuf),
    /// Optimize the edited section on part `part` (the paper's rotation steps, then the
    /// nearest collision-free section).
    Optimize {
        /// The edited section's parameters.
        params: CutParams,
        /// The part it cuts.
        part: PartId,
        /// What the edit is (the answer updates that edit's section).
        target: EditTarget,
    },
}

impl Work {
    fn label(&self) -> String {
        match self {
            Work::Apply(c, _) => c.label(),
            Work::Undo => "Undo".into(),
            Work::Redo => "Redo".into(),
            Work::OpenModel(m, _) => format!("Open {m}"),
            Work::OpenProject(p) => format!("Open {}", p.display()),
            Work::Restore(_) => "Restore the recovered session".into(),
            Work::Export(p) => format!("Export to {}", p.display()),
            Work::Optimize { .. } => "Optimize section".into(),
        }
    }
}

enum Outcome {
    Edited,
    Opened {
        project_file: Option<PathBuf>,
        model: Option<String>,
        /// A recovered session: its changes are not saved anywhere.
        restored: bool,
    },
    Exported(ExportSummary),
    Optimized(Box<Optimized>, EditTarget),
    Nothing,
}

struct Done {
    session: Option<Session>,
    outcome: Result<Outcome, String>,
    infos: BTreeMap<PartId, PartInfo>,
    meshes: HashMap<usize, Arc<RenderMesh>>,
}

struct Job {
    label: String,
    progress: Arc<Progress>,
    rx: mpsc::Receiver<Done>,
    started: Instant,
    cancel_requested: bool,
}

/// The screwing check as the view draws it.
#[derive(Clone, Default)]
pub struct CollisionDisplay {
    /// S (key, mesh), translucent.
    pub swept: Option<(usize, Arc<RenderMesh>)>,
    /// I as a mesh (swept check), red.
    pub region: Option<(usize, Arc<RenderMesh>)>,
    /// Points of I, mm (model coordinates of the cut part).
    pub points: Vec<DVec3>,
    /// The verdict.
    pub collides: bool,
}

/// The screwing preview: M1 of a cut turns out of its thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScrewPreview {
    /// Which cut.
    pub cut: u32,
    /// Progress of the motion in [0, 1].
    pub t: f64,
}

/// The editor's whole state. One [`Session`]: every change to the project is a
/// [`Command`] applied by `core`.
pub struct Editor {
    session: Option<Session>,
    /// The current parts tree (a snapshot kept while a job holds the session).
    pub tree: PartsTree,
    /// The current project.
    pub project: Project,
    /// Undo labels (oldest first) and redo labels (next first).
    pub history: (Vec<String>, Vec<String>),
    /// Bumped whenever `tree` changes.
    pub generation: u64,
    job: Option<Job>,
    /// The section being placed or edited.
    pub edit: Option<SectionEdit>,
    /// The selection.
    pub selection: Selection,
    /// Parts hidden in the view.
    pub hidden: BTreeSet<PartId>,
    /// When set, only this part is drawn.
    pub isolated: Option<PartId>,
    /// Messages, newest last.
    pub messages: Vec<Message>,
    /// The project file, once saved or opened.
    pub project_path: Option<PathBuf>,
    /// The model argument the session was opened on (`@demo` or a path).
    pub model: String,
    saved_json: String,
    /// Where the recovery file and recent files live (`None`: no recovery).
    pub data_dir: Option<PathBuf>,
    /// Recently opened files, newest first.
    pub recent: Vec<PathBuf>,
    /// A project recovered from a crash, waiting for the user's answer.
    pub pending_restore: Option<Project>,
    /// Exploded view, 0 (assembled) to 1.
    pub explode: f32,
    /// The source model's largest extent, mm (the exploded view's scale), kept with the
    /// tree so a frame does not walk the mesh.
    model_size_mm: f64,
    /// Bumped when something other than the inspector changes the edited section (the
    /// optimizer), so the inspector rewrites its text field.
    pub section_revision: u64,
    /// The screwing preview, when running.
    pub screw: Option<ScrewPreview>,
    /// Facts per leaf part.
    pub infos: BTreeMap<PartId, PartInfo>,
    /// Render meshes by mesh identity (see [`mesh_key`]).
    pub meshes: HashMap<usize, Arc<RenderMesh>>,
    /// Connector settings for new sections.
    pub new_connector: ConnectorSpec,
    /// Repair self-intersecting models when opening them.
    pub repair_on_open: bool,
    /// A part being renamed and the text typed so far.
    pub renaming: Option<(PartId, String)>,
    /// The quit prompt is showing (unsaved changes).
    pub quit_prompt: bool,
    /// Quit was confirmed.
    pub quit_confirmed: bool,
    bvhs: HashMap<usize, Arc<Bvh>>,
    tol: Tolerances,
}

/// Identity of a mesh for caches: the address of its shared allocation (stable while the
/// tree holds it).
pub fn mesh_key(m: &Arc<Mesh>) -> usize {
    Arc::as_ptr(m) as usize
}

const RECOVERY_FILE: &str = "recovery.screwsplit";
const RECENT_FILE: &str = "recent.json";
const MAX_RECENT: usize = 8;

/// The default folder for the recovery and recent files: `$SCREWSPLIT_DATA_DIR`, else
/// `$XDG_DATA_HOME/screwsplit`, else `~/.local/share/screwsplit`.
pub fn default_data_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("SCREWSPLIT_DATA_DIR") {
        return Some(PathBuf::from(d));
    }
    if let Some(d) = std::env::var_os("XDG_DATA_HOME") {
        return Some(PathBuf::from(d).join("screwsplit"));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share/screwsplit"))
}

fn part_infos(tree: &PartsTree, printer: &PrinterSettings) -> BTreeMap<PartId, PartInfo> {
    tree.leaves()
        .into_iter()
        .map(|p| {
            let (m, _) = export::print_orientation(p);
            let size = m.bbox().size();
            (
                p.id.clone(),
                PartInfo {
                    triangles: p.mesh.triangles.len(),
                    volume_mm3: p.mesh.signed_volume(),
                    bbox: p.mesh.bbox(),
                    print_size_mm: size,
                    fits: export::fits(size, printer),
                },
            )
        })
        .collect()
}

fn render_meshes(
    tree: &PartsTree,
    old: &HashMap<usize, Arc<RenderMesh>>,
) -> HashMap<usize, Arc<RenderMesh>> {
    let collision = tree
        .cuts
        .iter()
        .filter_map(|(_, o)| o.collision_meshes.as_ref())
        .flat_map(|c| std::iter::once(&c.swept).chain(c.region.iter()));
    tree.leaves()
        .into_iter()
        .map(|p| &p.mesh)
        .chain(collision)
        .map(|m| {
            let k = mesh_key(m);
            let r = old
                .get(&k)
                .cloned()
                .unwrap_or_else(|| Arc::new(RenderMesh::new(m)));
            (k, r)
        })
        .collect()
}

/// The largest extent of the source model (the tree's root), mm.
fn model_size(tree: &PartsTree) -> f64 {
    tree.parts
        .get("root")
        .map(|p| p.mesh.bbox().size().max_element())
        .unwrap_or(100.0)
}

/// Keys for preview meshes: unique per preview (a freed preview's address may be reused
/// by the next one, so addresses would not do), and apart from the address keys.
fn preview_key() -> usize {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(1);
    (1usize << (usize::BITS - 1)) | NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl Editor {
    /// An editor on `session`. `data_dir` holds the recovery file; when a recovery file from
    /// an earlier run is there, it waits in [`Editor::pending_restore`].
    pub fn new(session: Session, model: &str, data_dir: Option<PathBuf>) -> Editor {
        let tree = session.tree().clone();
        let project = session.project().clone();
        let infos = part_infos(&tree, &project.printer);
        let meshes = render_meshes(&tree, &HashMap::new());
        let model_size_mm = model_size(&tree);
        let mut e = Editor {
            model_size_mm,
            saved_json: project.to_json(),
            history: (Vec::new(), Vec::new()),
            session: Some(session),
            tree,
            project,
            generation: 1,
            job: None,
            edit: None,
            selection: Selection::None,
            hidden: BTreeSet::new(),
            isolated: None,
            messages: Vec::new(),
            project_path: None,
            model: model.to_string(),
            data_dir,
            recent: Vec::new(),
            pending_restore: None,
            explode: 0.0,
            screw: None,
            section_revision: 0,
            infos,
            meshes,
            new_connector: ConnectorSpec::default(),
            repair_on_open: false,
            renaming: None,
            quit_prompt: false,
            quit_confirmed: false,
            bvhs: HashMap::new(),
            tol: Tolerances::default(),
        };
        e.new_connector.clearance_mm = e.project.printer.default_clearance_mm;
        if let Some(dir) = e.data_dir.clone() {
            if let Ok(text) = std::fs::read_to_string(dir.join(RECOVERY_FILE)) {
                match Project::from_json(&text) {
                    Ok(p) => e.pending_restore = Some(p),
                    Err(err) => e.info(format!("ignored an unreadable recovery file: {err}")),
                }
            }
            if let Ok(text) = std::fs::read_to_string(dir.join(RECENT_FILE)) {
                e.recent = serde_json::from_str(&text).unwrap_or_default();
            }
        }
        e
    }

    /// The editor on the embedded demo model.
    pub fn demo(data_dir: Option<PathBuf>) -> anyhow::Result<Editor> {
        let s = open::open_model(open::DEMO_ARG, None, false)?;
        Ok(Editor::new(s, open::DEMO_ARG, data_dir))
    }

    /// The tolerances in use.
    pub fn tolerances(&self) -> &Tolerances {
        &self.tol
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

    /// True while a background job runs.
    pub fn busy(&self) -> bool {
        self.job.is_some()
    }
    /// The running job's label, progress in [0, 1] and seconds so far.
    pub fn job_status(&self) -> Option<(String, f32, f64)> {
        self.job.as_ref().map(|j| {
            (
                j.label.clone(),
                j.progress.fraction(),
                j.started.elapsed().as_secs_f64(),
            )
        })
    }
    /// Asks the running job to stop; the session stays as it was before the job.
    pub fn cancel(&mut self) {
        if let Some(j) = &mut self.job {
            j.progress.cancel();
            j.cancel_requested = true;
        }
    }

    /// True when the project differs from the one last saved or opened.
    pub fn dirty(&self) -> bool {
        self.project.to_json() != self.saved_json
    }

    /// Starts `work` off the UI thread; `wake` is called when it finishes (to repaint).
    /// Refused (with a message) while another job runs.
    pub fn submit(&mut self, work: Work, wake: impl Fn() + Send + 'static) -> bool {
        if let Some(j) = &self.job {
            let l = j.label.clone();
            self.info(format!("busy with \"{l}\"; wait for it or press Cancel"));
            return false;
        }
        let Some(mut session) = self.session.take() else {
            self.error("no model is open");
            return false;
        };
        let progress = Arc::new(Progress::new());
        session.set_progress(progress.clone());
        let job_progress = progress.clone();
        let (tx, rx) = mpsc::channel();
        let label = work.label();
        let old_meshes = self.meshes.clone();
        std::thread::spawn(move || {
            let (session, outcome) = run_work(session, work, &job_progress);
            let (infos, meshes) = match &session {
                Some(s) => (
                    part_infos(s.tree(), &s.project().printer),
                    render_meshes(s.tree(), &old_meshes),
                ),
                None => (BTreeMap::new(), HashMap::new()),
            };
            let _ = tx.send(Done {
                session,
                outcome,
                infos,
                meshes,
            });
            wake();
        });
        self.job = Some(Job {
            label,
            progress,
            rx,
            started: Instant::now(),
            cancel_requested: false,
        });
        true
    }

    /// Takes a finished job's result, if any; call once per frame.
    pub fn poll(&mut self) {
        let Some(job) = &self.job else { return };
        let Ok(done) = job.rx.try_recv() else { return };
        self.finish(done);
    }

    /// Blocks until the running job (if any) finishes and takes its result (tests, scripts).
    pub fn wait(&mut self) {
        let Some(job) = &self.job else { return };
        if let Ok(done) = job.rx.recv() {
            self.finish(done);
        } else {
            self.job = None;
            self.error("the background job stopped without a result");
        }
    }

    fn finish(&mut self, done: Done) {
        let Some(job) = self.job.take() else { return };
        match done.session {
            Some(s) => self.session = Some(s),
            None => {
                self.error("internal error: the session was lost; reopen the model");
                return;
            }
        }
        match done.outcome {
            Ok(o) => {
                self.refresh(done.infos, done.meshes);
                match o {
                    Outcome::Edited => self.write_recovery(),
                    Outcome::Opened {
                        project_file,
                        model,
                        restored,
                    } => {
                        self.saved_json = if restored {
                            String::new()
                        } else {
                            self.project.to_json()
                        };
                        self.project_path = project_file.clone();
                        if let Some(m) = model {
                            self.model = m;
                        }
                        self.selection = Selection::None;
                        self.edit = None;
                        self.hidden.clear();
                        self.isolated = None;
                        if let Some(p) = project_file.or_else(|| {
                            (self.model != open::DEMO_ARG).then(|| PathBuf::from(&self.model))
                        }) {
                            self.add_recent(p);
                        }
                        self.write_recovery();
                    }
                    Outcome::Exported(s) => self.info(format!(
                        "exported {} parts to {}",
                        s.parts.len(),
                        s.folder.display()
                    )),
                    Outcome::Optimized(o, target) => self.optimized(&o, target),
                    Outcome::Nothing => {}
                }
            }
            Err(e) if job.cancel_requested && e == Error::Cancelled.to_string() => {
                self.info(format!("\"{}\" cancelled; nothing changed", job.label))
            }
            Err(e) => self.error(format!("{}: {e}", job.label)),
        }
        // Keep the selection valid.
        match &self.selection {
            Selection::Part(p) if !self.tree.parts.contains_key(p) => {
                self.selection = Selection::None
            }
            Selection::Cut(c) if !self.project.cuts.iter().any(|x| x.id == *c) => {
                self.selection = Selection::None;
            }
            _ => {}
        }
        if let Some(SectionEdit {
            target: EditTarget::Cut(c),
            ..
        }) = &self.edit
        {
            let c = *c;
            match self.project.cuts.iter().find(|x| x.id == c) {
                Some(cut) => {
                    let params = cut.params;
                    self.edit_cut(c, params);
                }
                None => self.edit = None,
            }
        }
    }

    fn refresh(
        &mut self,
        infos: BTreeMap<PartId, PartInfo>,
        meshes: HashMap<usize, Arc<RenderMesh>>,
    ) {
        let Some(s) = &self.session else { return };
        self.tree = s.tree().clone();
        self.project = s.project().clone();
        let h = s.history();
        self.history = (
            h.undo_labels().into_iter().map(String::from).collect(),
            h.redo_labels().into_iter().map(String::from).collect(),
        );
        self.infos = infos;
        self.meshes = meshes;
        self.model_size_mm = model_size(&self.tree);
        self.generation += 1;
        let live: BTreeSet<usize> = self
            .tree
            .parts
            .values()
            .map(|p| mesh_key(&p.mesh))
            .collect();
        self.bvhs.retain(|k, _| live.contains(k));
    }

    /// The source mesh (mm), when no job holds the session.
    pub fn source(&self) -> Option<&Arc<Mesh>> {
        self.session.as_ref().map(|s| s.source())
    }

    // ---- Sections ----

    /// Starts a new section with `section` and the default connector.
    pub fn new_section(&mut self, section: Section) {
        let params = CutParams {
            connector: self.new_connector,
            ..CutParams::new(section)
        };
        self.edit = Some(SectionEdit::new(EditTarget::New, params));
        self.update_preview();
    }

    /// A new section across the middle of the model (horizontal), for the New button.
    pub fn new_section_default(&mut self) {
        let b = self.tree.parts.get("root").map(|p| p.mesh.bbox());
        let Some(b) = b else { return };
        let r = b.size().max_element() * 0.6;
        if let Ok(s) = Section::new(b.center(), DVec3::Y, r) {
            self.new_section(s);
        }
    }

    /// Opens cut `id`'s parameters (now `params`) for editing.
    pub fn edit_cut(&mut self, id: u32, params: CutParams) {
        let keep = matches!(&self.edit, Some(e) if e.target == EditTarget::Cut(id));
        if keep {
            if let Some(e) = &mut self.edit {
                if e.previewed.map(|(p, _)| p) != Some(params) {
                    e.params = params;
                }
            }
        } else {
            self.edit = Some(SectionEdit::new(EditTarget::Cut(id), params));
        }
        self.update_preview();
    }

    /// Selects `sel`; selecting a cut opens it in the inspector.
    pub fn select(&mut self, sel: Selection) {
        if let Selection::Cut(id) = &sel {
            if let Some(c) = self.project.cuts.iter().find(|c| c.id == *id) {
                let p = c.params;
                self.edit_cut(*id, p);
            }
        } else if matches!(
            self.edit,
            Some(SectionEdit {
                target: EditTarget::Cut(_),
                ..
            })
        ) {
            self.edit = None;
        }
        self.selection = sel;
    }

    /// Recomputes the preview when the edited parameters or the tree changed.
    pub fn update_preview(&mut self) {
        let generation = self.generation;
        let Some(e) = &mut self.edit else { return };
        if e.previewed == Some((e.params, generation)) {
            return;
        }
        e.previewed = Some((e.params, generation));
        let part = match e.target {
            EditTarget::New => document::resolve_target(&self.tree, &e.params.section, &self.tol)
                .map_err(|err| err.to_string()),
            EditTarget::Cut(id) => self
                .project
                .cuts
                .iter()
                .find(|c| c.id == id)
                .map(|c| c.target.clone())
                .ok_or_else(|| format!("there is no cut {id}")),
        };
        e.part = part.as_ref().ok().cloned();
        e.preview = part.and_then(|p| {
            let mesh = self
                .tree
                .parts
                .get(&p)
                .map(|x| x.mesh.clone())
                .ok_or_else(|| format!("part {p} is gone"))?;
            pipeline::preview_cut(&mesh, &e.params, &self.tol).map_err(|err| err.to_string())
        });
        e.swept_render = e
            .preview
            .as_ref()
            .ok()
            .and_then(|p| p.swept.as_ref())
            .map(|m| (preview_key(), Arc::new(RenderMesh::new(m))));
    }

    /// What the view shows of the screwing check: S and I of the edited section (its live
    /// preview) or, while a cut's section is unchanged, of the built cut.
    pub fn collision_display(&self) -> CollisionDisplay {
        let mut d = CollisionDisplay::default();
        let Some(e) = &self.edit else { return d };
        if let EditTarget::Cut(id) = e.target {
            let unchanged = self
                .project
                .cuts
                .iter()
                .any(|c| c.id == id && c.params == e.params);
            if let Some((_, out)) = self.tree.cuts.iter().find(|(c, _)| *c == id) {
                if unchanged {
                    if let Some(k) = &out.info.collision {
                        d.points = k.points_mm.clone();
                        d.collides = k.collides;
                    }
                    if let Some(m) = &out.collision_meshes {
                        let meshes = &self.meshes;
                        let get = move |a: &Arc<Mesh>| {
                            let k = mesh_key(a);
                            meshes.get(&k).map(|r| (k, r.clone()))
                        };
                        d.region = m.region.as_ref().and_then(get);
                        d.swept = get(&m.swept);
                    }
                    return d;
                }
            }
        }
        if let Ok(pv) = &e.preview {
            if let Some(k) = &pv.collision {
                d.points = k.points_mm.clone();
                d.collides = k.collides;
            }
            d.swept = e.swept_render.clone();
        }
        d
    }

    /// Runs the section optimizer on the edited section (off the UI thread); the answer
    /// replaces the edit's section, which for a cut becomes one `EditCut`.
    pub fn optimize_section(&mut self, wake: impl Fn() + Send + 'static) -> bool {
        let Some(e) = &self.edit else {
            self.info("place or select a section to optimize");
            return false;
        };
        let Some(part) = e.part.clone() else {
            self.error("the section is not on a part; move it onto the model first");
            return false;
        };
        let work = Work::Optimize {
            params: e.params,
            part,
            target: e.target,
        };
        self.submit(work, wake)
    }

    fn optimized(&mut self, o: &Optimized, target: EditTarget) {
        let Some(e) = self.edit.as_mut().filter(|e| e.target == target) else {
            return;
        };
        let msg = if !o.collision_free {
            format!(
                "no collision-free section found near this one ({} rotation steps, {} candidates); the collision region is highlighted",
                o.steps.len(),
                o.searched
            )
        } else if o.found_by == "none" {
            "this section already screws out without collision".to_string()
        } else {
            let tilt = e
                .params
                .section
                .normal
                .angle_between(o.section.normal)
                .to_degrees();
            e.params.section = o.section;
            format!(
                "optimized: tilted {tilt:.1}° ({})",
                if o.found_by == "rotation" {
                    format!("the paper's rotation, {} steps", o.steps.len())
                } else {
                    format!("nearest collision-free of {} candidates", o.searched)
                }
            )
        };
        self.info(msg);
    }

    /// Commits the new section as an [`Command::AddCut`] (off the UI thread).
    pub fn commit_section(&mut self, wake: impl Fn() + Send + 'static) -> bool {
        let Some(e) = &self.edit else {
            self.info("place a section first: click on the model, or press New section");
            return false;
        };
        if e.target != EditTarget::New {
            return false;
        }
        if let Err(why) = &e.preview {
            let why = why.clone();
            self.error(format!("cannot cut here: {why}"));
            return false;
        }
        let cmd = Command::AddCut {
            params: e.params,
            target: e.part.clone(),
        };
        if self.submit(Work::Apply(cmd, None), wake) {
            self.edit = None;
            true
        } else {
            false
        }
    }

    /// When an existing cut's edited parameters differ from the project's and no drag is
    /// in progress, applies them as one [`Command::EditCut`].
    pub fn flush_cut_edit(&mut self, dragging: bool, wake: impl Fn() + Send + 'static) {
        if dragging || self.busy() {
            return;
        }
        let Some(SectionEdit {
            target: EditTarget::Cut(id),
            params,
            preview,
            ..
        }) = &self.edit
        else {
            return;
        };
        let (id, params) = (*id, *params);
        let Some(cut) = self.project.cuts.iter().find(|c| c.id == id) else {
            return;
        };
        if cut.params == params {
            return;
        }
        // Leave the cut as it is until the section is valid again.
        if preview.is_err() {
            return;
        }
        self.submit(Work::Apply(Command::EditCut { id, params }, None), wake);
    }

    /// Places a new section from a click that hit part `part` at `hit_mm`, the ray coming
    /// along `dir` (model coordinates of that part).
    pub fn place_at(&mut self, part: &str, hit_mm: DVec3, dir: DVec3) {
        let Some(p) = self.tree.parts.get(part) else {
            return;
        };
        let mesh = p.mesh.clone();
        let bvh = self.bvh(&mesh);
        match screwsplit_core::place::thinnest_section(&mesh, &bvh, hit_mm, dir, &self.tol) {
            Ok(pl) => self.new_section(pl.section),
            Err(e) => self.error(e.to_string()),
        }
    }

    /// The BVH of `mesh`, built once per mesh.
    pub fn bvh(&mut self, mesh: &Arc<Mesh>) -> Arc<Bvh> {
        self.bvhs
            .entry(mesh_key(mesh))
            .or_insert_with(|| Arc::new(Bvh::build(mesh)))
            .clone()
    }

    // ---- View ----

    /// True when part `id` is drawn.
    pub fn visible(&self, id: &str) -> bool {
        match &self.isolated {
            Some(i) => i == id,
            None => !self.hidden.contains(id),
        }
    }

    /// [`Editor::part_motion`] of the part the edited section is on (identity without one):
    /// the section's model coordinates map to the view through it.
    pub fn edit_motion(&self) -> (DMat3, DVec3, DVec3) {
        self.edit
            .as_ref()
            .and_then(|e| e.part.as_deref())
            .map(|p| self.part_motion(p))
            .unwrap_or((DMat3::IDENTITY, DVec3::ZERO, DVec3::ZERO))
    }

    /// Where part `id` is drawn: the exploded-view offset and the screwing motion, as a
    /// rotation about a point and a translation (mm): x' = R (x − c) + c + t.
    pub fn part_motion(&self, id: &str) -> (DMat3, DVec3, DVec3) {
        let model_size_mm = self.model_size_mm;
        let mut offset = DVec3::ZERO;
        let mut rot = DMat3::IDENTITY;
        let mut pivot = DVec3::ZERO;
        // Walk up the tree: each cut moves its M1 side (`a`) along the normal.
        let mut cur = id.to_string();
        while let Some(p) = self.tree.parts.get(&cur) {
            let Some(parent) = &p.parent else { break };
            let cut_id: u32 = cur.trim_end_matches(['a', 'b', 's']).parse().unwrap_or(0);
            if let Some((_, out)) = self.tree.cuts.iter().find(|(c, _)| *c == cut_id) {
                let n = out.info.normal;
                let side = match cur.chars().last() {
                    Some('a') => 1.0,
                    Some('s') => 0.5,
                    _ => 0.0,
                };
                offset += n * side * self.explode as f64 * 0.35 * model_size_mm;
                if side == 1.0 {
                    if let Some(sp) = self.screw.filter(|s| s.cut == cut_id) {
                        let c = &out.info.connector;
                        let travel = c.length_mm + 2.0;
                        // The animation stops where M1 first touches M2.
                        let stop = out
                            .info
                            .collision
                            .as_ref()
                            .filter(|k| k.collides)
                            .and_then(|k| k.first_contact_mm)
                            .map_or(travel, |f| f.min(travel));
                        let s = (sp.t * travel).min(stop);
                        let turns = if c.pitch_mm > 0.0 {
                            s / c.pitch_mm
                        } else {
                            0.0
                        };
                        let sign = match c.handedness {
                            screwsplit_core::thread::Handedness::Right => 1.0,
                            screwsplit_core::thread::Handedness::Left => -1.0,
                        };
                        let angle = sign * turns * std::f64::consts::TAU;
                        rot = DMat3::from_axis_angle(n, angle) * rot;
                        pivot = c.origin_mm;
                        offset += n * s;
                    }
                }
            }
            cur = parent.clone();
        }
        (rot, pivot, offset)
    }

    // ---- Files ----

    /// Saves the project to `path` (or the current project path).
    pub fn save(&mut self, path: Option<PathBuf>) -> bool {
        let Some(path) = path.or_else(|| self.project_path.clone()) else {
            self.info("choose where to save the project (Save as)");
            return false;
        };
        let mut project = self.project.clone();
        // A model path relative to the working folder would break when the project moves.
        if let Some(p) = &project.source.path {
            if p.is_relative() {
                if let Ok(abs) = std::fs::canonicalize(p) {
                    project.source.path = Some(abs);
                }
            }
        }
        match project.save(&path) {
            Ok(()) => {
                self.saved_json = self.project.to_json();
                self.project_path = Some(path.clone());
                self.add_recent(path.clone());
                self.info(format!("saved {}", path.display()));
                true
            }
            Err(e) => {
                self.error(format!("saving failed: {e}"));
                false
            }
        }
    }

    fn add_recent(&mut self, p: PathBuf) {
        let p = std::fs::canonicalize(&p).unwrap_or(p);
        self.recent.retain(|x| *x != p);
        self.recent.insert(0, p);
        self.recent.truncate(MAX_RECENT);
        if let Some(dir) = &self.data_dir {
            let _ = std::fs::create_dir_all(dir);
            if let Ok(text) = serde_json::to_string(&self.recent) {
                let _ = document::write_atomic(&dir.join(RECENT_FILE), text.as_bytes());
            }
        }
    }

    /// Writes the project to the recovery file (atomically).
    pub fn write_recovery(&mut self) {
        let Some(dir) = &self.data_dir else { return };
        let r = std::fs::create_dir_all(dir)
            .map_err(|e| e.to_string())
            .and_then(|_| {
                document::write_atomic(&dir.join(RECOVERY_FILE), self.project.to_json().as_bytes())
                    .map_err(|e| e.to_string())
            });
        if let Err(e) = r {
            self.error(format!("could not write the recovery file: {e}"));
        }
    }

    /// Removes the recovery file (on a clean exit).
    pub fn clear_recovery(&self) {
        if let Some(dir) = &self.data_dir {
            let _ = std::fs::remove_file(dir.join(RECOVERY_FILE));
        }
    }

    /// Path of the recovery file.
    pub fn recovery_path(&self) -> Option<PathBuf> {
        self.data_dir.as_ref().map(|d| d.join(RECOVERY_FILE))
    }

    /// Parts of the current tree as (id, name, kind, triangles, volume mm³), leaves only: for
    /// tests and the script's dump.
    pub fn leaf_summary(&self) -> Vec<(String, String, PartKind, usize, f64)> {
        self.tree
            .leaves()
            .into_iter()
            .map(|p| {
                (
                    p.id.clone(),
                    p.name.clone(),
                    p.kind,
                    p.mesh.triangles.len(),
                    p.mesh.signed_volume(),
                )
            })
            .collect()
    }
}

/// The model argument a session was opened on: its file, or `@demo`.
fn model_arg(s: &Session) -> String {
    s.project()
        .source
        .path
        .as_ref()
        .map(|x| x.display().to_string())
        .unwrap_or_else(|| open::DEMO_ARG.into())
}

fn run_work(
    mut s: Session,
    work: Work,
    progress: &Progress,
) -> (Option<Session>, Result<Outcome, String>) {
    let r: anyhow::Result<Outcome> = (|| match work {
        Work::Apply(cmd, key) => {
            s.apply_merging(cmd, key)?;
            Ok(Outcome::Edited)
        }
        Work::Undo => Ok(if s.undo()? {
            Outcome::Edited
        } else {
            Outcome::Nothing
        }),
        Work::Redo => Ok(if s.redo()? {
            Outcome::Edited
        } else {
            Outcome::Nothing
        }),
        Work::OpenModel(m, repair) => {
            s = open::open_model(&m, None, repair)?;
            Ok(Outcome::Opened {
                project_file: None,
                model: Some(m),
                restored: false,
            })
        }
        Work::OpenProject(p) => {
            s = open::open_project_file(&p)?;
            let model = model_arg(&s);
            Ok(Outcome::Opened {
                project_file: Some(p),
                model: Some(model),
                restored: false,
            })
        }
        Work::Restore(project) => {
            s = open::open_project(project, Path::new("."))?;
            let model = model_arg(&s);
            Ok(Outcome::Opened {
                project_file: None,
                model: Some(model),
                restored: true,
            })
        }
        Work::Optimize {
            params,
            part,
            target,
        } => {
            let mesh = s
                .tree()
                .parts
                .get(&part)
                .map(|p| p.mesh.clone())
                .ok_or_else(|| anyhow::anyhow!("part {part} is gone"))?;
            let o = optimize::optimize(
                &mesh,
                &params,
                s.evaluator().tolerances(),
                &OptimizeSettings::default(),
                progress,
            )?;
            Ok(Outcome::Optimized(Box::new(o), target))
        }
        Work::Export(dir) => {
            let protect = s.project().source.path.clone();
            let summary = export::export_folder(s.project(), s.tree(), &dir, protect.as_deref())?;
            Ok(Outcome::Exported(summary))
        }
    })();
    (Some(s), r.map_err(|e| format!("{e:#}")))
}
