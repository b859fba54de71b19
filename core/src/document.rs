//! The document (SPEC §1): a project with an ordered cut list, the commands that change it,
//! and the undo history. The parts tree derived from it lives in [`crate::tree`].
//!
//! The project is the only state; the parts tree is derived from it deterministically, so
//! the same project always yields byte-identical parts. Every front end (CLI, desktop, VR)
//! changes the project only through [`Session::apply`] (the desktop and VR through
//! [`crate::host`]). A command that would make any cut fail is refused and leaves the
//! project as it was.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
pub use crate::ids::{CutId, PartId, PartRole};
use crate::limits;
use crate::mesh::report::MeshReport;
use crate::mesh::{Mesh, MeshKey};
use crate::pipeline::CutParams;
use crate::progress::Progress;
use crate::repair::{RepairOptions, RepairReport};
use crate::tolerance::Tolerances;
pub use crate::tree::{
    resolve_target, CutFace, Evaluator, FaceFeature, Part, PartKind, PartsTree, DEFAULT_CACHE_BYTES,
};

/// Version of the project file format written by this build.
pub const PROJECT_VERSION: u32 = 1;

/// Where the source model comes from and how it is placed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceModel {
    /// Path of the model file, if it is a file.
    pub path: Option<PathBuf>,
    /// Name of a built-in model (`"demo-bear"`), if it is one.
    #[serde(default)]
    pub builtin: Option<String>,
    /// SHA-256 (hex) of the file's bytes, to notice a changed file.
    pub sha256: String,
    /// Units of the file's coordinates before scaling (informational; scaling makes mm).
    #[serde(default = "default_units")]
    pub units: String,
    /// Uniform scale about the origin applied on load (file units → mm).
    pub scale: f64,
    /// Run the repairs that change the shape on load: fill holes and resolve
    /// self-intersections (the user asked for them: `--repair`).
    #[serde(default)]
    pub repair: bool,
    /// Replace the mesh by its winding-number solid at this many voxels along the longest
    /// side (`--solidify`), after the other repairs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solidify_voxels: Option<usize>,
}

/// Repairs a loaded, scaled source mesh as its project asks ([`crate::repair::repair`]:
/// the lossless fixes always, hole filling and self-intersection resolution with
/// `source.repair`, solidify with `source.solidify_voxels`) and checks it can be cut.
///
/// What no repair that ran could fix is refused, and the message names the option that
/// would: `--repair` for holes and self-intersections, `--solidify` for the rest. Returns
/// the mesh, its report (after repair) and what the repair did.
pub fn prepare_source(
    mesh: Mesh,
    source: &SourceModel,
    tol: &Tolerances,
) -> Result<(Mesh, MeshReport, RepairReport)> {
    prepare_source_reporting(&mesh, source, tol).1
}

/// [`prepare_source`] of `mesh`, also handing back the report of `mesh` as loaded (`None`
/// when a shape-changing repair failed: the caller that wants it then scans `mesh`).
pub fn prepare_source_reporting(
    mesh: &Mesh,
    source: &SourceModel,
    tol: &Tolerances,
) -> (Option<MeshReport>, Result<(Mesh, MeshReport, RepairReport)>) {
    let opts = RepairOptions {
        repair: source.repair,
        solidify_voxels: source.solidify_voxels,
    };
    match crate::repair::repair_reporting(mesh, opts, tol) {
        Err(e) => (None, Err(e)),
        Ok(r) => (Some(r.as_given), usable(r.mesh, r.report, r.fixes, source)),
    }
}

/// The repaired mesh with its report and fixes, or why it cannot be cut (and what to
/// rerun with).
fn usable(
    mesh: Mesh,
    rep: MeshReport,
    fixes: RepairReport,
    source: &SourceModel,
) -> Result<(Mesh, MeshReport, RepairReport)> {
    let done = if fixes.is_empty() {
        String::new()
    } else {
        format!(" (after the repair: {fixes})")
    };
    if let Err(e) = rep.require_solid() {
        let hint = if !source.repair && rep.boundary_edges > 0 && rep.non_manifold_edges == 0 {
            "; rerun with --repair to fill the holes, or --solidify to rebuild it as a solid"
        } else if source.solidify_voxels.is_none() {
            "; rerun with --solidify to rebuild it as a solid"
        } else {
            ""
        };
        return Err(Error::BadMesh(format!(
            "{}{done}{hint}",
            e.to_string().trim_start_matches("the mesh cannot be cut: ")
        )));
    }
    if rep.self_intersecting_pairs > 0 {
        let more = if rep.self_intersecting_pairs >= crate::mesh::report::SELF_X_LIMIT {
            "+"
        } else {
            ""
        };
        let hint = if source.repair {
            "; --solidify rebuilds it as one solid"
        } else {
            "; rerun with --repair to resolve the self-intersections first"
        };
        return Err(Error::BadMesh(format!(
            "it intersects itself ({}{more} triangle pairs), so its parts would too{done}{hint}",
            rep.self_intersecting_pairs
        )));
    }
    Ok((mesh, rep, fixes))
}

fn default_units() -> String {
    "mm".into()
}

/// The printer the parts must fit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PrinterSettings {
    /// Build volume x, y, z, mm.
    pub build_volume_mm: [f64; 3],
    /// Nozzle diameter, mm.
    pub nozzle_mm: f64,
    /// Clearance new cuts start with, mm.
    pub default_clearance_mm: f64,
}

impl Default for PrinterSettings {
    fn default() -> Self {
        PrinterSettings {
            build_volume_mm: [220.0, 220.0, 250.0],
            nozzle_mm: 0.4,
            default_clearance_mm: 0.3,
        }
    }
}

/// One cut of the cut list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cut {
    /// Stable id (never reused in a project).
    pub id: CutId,
    /// The part it splits (a leaf when it was added).
    pub target: PartId,
    /// Section, centre method, segmentation method, connector.
    pub params: CutParams,
}

/// The whole document: small, cloneable, serializable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Project {
    /// File format version.
    pub version: u32,
    /// The source model.
    pub source: SourceModel,
    /// The printer.
    #[serde(default)]
    pub printer: PrinterSettings,
    /// The ordered cut list.
    #[serde(default)]
    pub cuts: Vec<Cut>,
    /// User names of parts (by part id).
    #[serde(default)]
    pub names: BTreeMap<PartId, String>,
    /// The next cut id to hand out.
    #[serde(default)]
    pub next_cut_id: u32,
}

impl Project {
    /// A new project on a source model.
    pub fn new(source: SourceModel) -> Project {
        Project {
            version: PROJECT_VERSION,
            source,
            printer: PrinterSettings::default(),
            cuts: Vec::new(),
            names: BTreeMap::new(),
            next_cut_id: 1,
        }
    }
    /// The project as pretty JSON (the `.screwsplit` file). Fails only as an `Err`, never
    /// with an empty or partial text.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| {
            Error::Project(format!(
                "the project could not be written as JSON ({e}); nothing was saved"
            ))
        })
    }
    /// Parses a `.screwsplit` file. Refuses files from a newer format version.
    pub fn from_json(text: &str) -> Result<Project> {
        let p: Project = serde_json::from_str(text)
            .map_err(|e| Error::Project(format!("not a valid .screwsplit file ({e})")))?;
        if p.version > PROJECT_VERSION {
            return Err(Error::Project(format!(
                "the file is format version {} but this screwsplit reads up to {PROJECT_VERSION}; update screwsplit",
                p.version
            )));
        }
        p.validated()
    }
    /// The project with every parameter checked by [`crate::limits`] (normals made unit
    /// length): the project loader's validation, the same as the CLI's and the editor's.
    pub fn validated(mut self) -> Result<Project> {
        if self.version == 0 {
            return Err(Error::Project(
                "the file says format version 0, which no screwsplit wrote; the file is damaged"
                    .into(),
            ));
        }
        limits::SCALE.check(self.source.scale)?;
        if let Some(v) = self.source.solidify_voxels {
            limits::voxels(v, limits::SOLIDIFY_VOXELS, "solidify voxels")?;
        }
        self.printer = limits::printer(self.printer)?;
        let mut seen = std::collections::BTreeSet::new();
        for c in &mut self.cuts {
            if c.id.0 == 0 || !seen.insert(c.id) {
                return Err(Error::Project(format!(
                    "cut id {} is used twice or is 0; the file is damaged",
                    c.id
                )));
            }
            c.params = limits::cut_params(c.params)
                .map_err(|e| Error::Project(format!("cut {}: {e}", c.id)))?;
        }
        let top = self.cuts.iter().map(|c| c.id.0).max().unwrap_or(0);
        self.next_cut_id = self.next_cut_id.max(top + 1);
        Ok(self)
    }
    /// Writes the project to `path`: serialized in memory first, then written atomically
    /// ([`write_atomic`]), so a failure of either leaves an existing file byte-identical.
    pub fn save(&self, path: &Path) -> Result<()> {
        save_json(path, self)
    }
    /// Reads a project file.
    pub fn load(path: &Path) -> Result<Project> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Project::from_json(&text)
    }
}

/// Serializes `value` as pretty JSON in memory and only then writes it to `path` with
/// [`write_atomic`]: a value that fails to serialize leaves the file untouched.
pub fn save_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| {
        Error::Project(format!(
            "{} was not written: the data could not be turned into JSON ({e})",
            path.display()
        ))
    })?;
    write_atomic(path, text.as_bytes())
}

/// How the source model is scaled on load (uniformly about the origin, no translation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scaling {
    /// Keep the file's coordinates (taken as mm).
    None,
    /// Multiply every coordinate by this factor.
    Factor(f64),
    /// Scale so that the largest bounding-box extent becomes this many mm.
    MaxExtent(f64),
}

/// Loads a model from bytes (`name` for messages and the default part name), scales it and
/// describes it as a [`SourceModel`].
pub fn source_from_bytes(
    bytes: &[u8],
    name: &Path,
    builtin: Option<&str>,
    scaling: Scaling,
) -> Result<(Mesh, SourceModel)> {
    // The file's hash beside the parse (both read every byte; neither needs the other).
    let (sha, mesh) = rayon::join(
        || Sha256::digest(bytes),
        || crate::mesh::io::load_bytes(bytes, crate::mesh::io::Format::from_path(name), name),
    );
    let mut mesh = mesh?;
    let factor = match scaling {
        Scaling::None => 1.0,
        Scaling::Factor(f) => limits::SCALE.check(f)?,
        Scaling::MaxExtent(mm) => {
            limits::SCALE_TO_MM.check(mm)?;
            let e = mesh.bbox().size().max_element();
            if e <= 0.0 {
                return Err(Error::BadMesh(
                    "the model is flat: its extent is zero".into(),
                ));
            }
            mm / e
        }
    };
    if !(factor.is_finite() && factor > 0.0) {
        return Err(Error::Invalid(format!(
            "the scale factor that size needs ({factor:e}) is not a usable number; scale by a factor instead"
        )));
    }
    if factor != 1.0 {
        mesh.scale(factor);
    }
    let source = SourceModel {
        path: builtin.is_none().then(|| name.to_path_buf()),
        builtin: builtin.map(|s| s.to_string()),
        sha256: sha.iter().map(|b| format!("{b:02x}")).collect(),
        units: "mm".into(),
        scale: factor,
        repair: false,
        solidify_voxels: None,
    };
    Ok((mesh, source))
}

/// Loads a model file, see [`source_from_bytes`].
pub fn load_source(path: &Path, scaling: Scaling) -> Result<(Mesh, SourceModel)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    source_from_bytes(&bytes, path, None, scaling)
}

/// Writes `bytes` to `path` atomically: see [`write_atomic_with`].
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// Writes a file atomically: `write` fills a new temporary file beside `path` (a name no
/// other file has: `.<name>.<pid>-<n>.tmp`), which is flushed to disk and then renamed over
/// `path`. If anything fails, the temporary file is removed and `path` is left exactly as
/// it was (or absent, if it was absent).
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut File) -> std::io::Result<()>,
) -> Result<()> {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| Error::io(path, std::io::Error::other("the path names no file")))?;
    let tmp = dir.join(format!(
        ".{name}.{}-{}.tmp",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    // `create_new`: never opens a file that is already there; only a file this call
    // created is ever removed.
    let mut file = File::options()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|e| Error::io(&tmp, e))?;
    if let Err(e) = write(&mut file).and_then(|_| file.sync_all()) {
        drop(file);
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(&tmp, e));
    }
    drop(file);
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// A file-name-safe form of a name: lowercase ASCII letters and digits, runs of anything
/// else as one `-`, no leading or trailing `-` (may be empty).
pub(crate) fn slug(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('-') {
            out.push('-');
        }
    }
    out.trim_matches('-').to_string()
}

/// The default name of the root part: the model file's stem.
pub fn root_name(source: &SourceModel) -> String {
    source
        .builtin
        .clone()
        .or_else(|| {
            source
                .path
                .as_ref()
                .and_then(|p| p.file_stem())
                .and_then(|s| s.to_str())
                .map(|s| s.to_string())
        })
        .map(|s| slug(&s))
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "model".into())
}

/// A change to the project. The only way to change it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Appends a cut. With `target: None` the cut applies to the leaf part whose
    /// cross-section contains (or is nearest to, within the brush) the section centre.
    AddCut {
        /// The cut's parameters.
        params: CutParams,
        /// The part to split, or `None` to find it.
        target: Option<PartId>,
    },
    /// Changes an existing cut's parameters; everything downstream recomputes.
    EditCut {
        /// Which cut.
        id: CutId,
        /// Its new parameters.
        params: CutParams,
    },
    /// Removes a cut and every later cut that splits one of its parts.
    RemoveCut {
        /// Which cut.
        id: CutId,
    },
    /// Names a part.
    RenamePart {
        /// Which part.
        part: PartId,
        /// Its new name.
        name: String,
    },
    /// Changes the printer.
    SetPrinter(PrinterSettings),
    /// Scales the model (uniformly about the origin, file units → mm) by `factor` instead
    /// of its current scale; the cuts' sections move and grow with it. The source is
    /// loaded again at that scale exactly as reopening the saved project would.
    SetScale {
        /// The new factor from the file's coordinates to mm ([`limits::SCALE`]).
        factor: f64,
    },
}

impl Command {
    /// A short label for the history list.
    pub fn label(&self) -> String {
        match self {
            Command::AddCut { .. } => "Add cut".into(),
            Command::EditCut { id, .. } => format!("Edit cut {id}"),
            Command::RemoveCut { id } => format!("Remove cut {id}"),
            Command::RenamePart { name, .. } => format!("Rename part to {name}"),
            Command::SetPrinter(_) => "Printer settings".into(),
            Command::SetScale { factor } => format!("Size ×{factor:.4}"),
        }
    }
}

/// Marks the commands of one gesture (a drag, a two-handed grab): consecutive commands
/// with the same key become one undo step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MergeKey(pub u64);

impl MergeKey {
    /// A key no other call returns (in this process).
    pub fn fresh() -> MergeKey {
        static NEXT: AtomicU64 = AtomicU64::new(1);
        MergeKey(NEXT.fetch_add(1, Ordering::Relaxed))
    }
}

/// One undoable step: its label, the project before it and the gesture it belongs to.
#[derive(Clone, Debug)]
struct Step {
    label: String,
    before: Project,
    merge: Option<MergeKey>,
}

/// An undo history of project snapshots (projects are small).
#[derive(Clone, Debug, Default)]
pub struct History {
    undo: Vec<Step>,
    redo: Vec<(String, Project)>,
}

impl History {
    /// Labels of the undoable steps, oldest first.
    pub fn undo_labels(&self) -> Vec<&str> {
        self.undo.iter().map(|s| s.label.as_str()).collect()
    }
    /// Labels of the redoable steps, next first.
    pub fn redo_labels(&self) -> Vec<&str> {
        self.redo.iter().rev().map(|(l, _)| l.as_str()).collect()
    }
}

/// Loads a session's source at a scale (file units → mm): read, scaled, repaired and
/// checked as opening a project at that scale does ([`crate::open::loader`]).
pub type SourceLoader = Arc<dyn Fn(f64) -> Result<(Mesh, RepairReport)> + Send + Sync>;

/// Sources a session keeps loaded at other scales (for undo and redo of a resize).
pub const KEPT_SOURCES: usize = 3;

/// The source at one scale.
#[derive(Clone)]
struct ScaledSource {
    scale_bits: u64,
    mesh: Arc<Mesh>,
    key: MeshKey,
    repair: Arc<RepairReport>,
}

/// A project, its source mesh, its history and its evaluated parts tree.
///
/// Invariant (what makes a panicking or failing command harmless): every method computes
/// the new project and tree first and changes the session only after every fallible step
/// has succeeded, so an error — or a panic caught by the caller — leaves it as it was.
pub struct Session {
    project: Project,
    source: Arc<Mesh>,
    source_key: MeshKey,
    /// Loads the source at another scale (`Command::SetScale`), and the sources loaded so
    /// far by scale (for undo), the current one included.
    resize: Option<SourceLoader>,
    sources: Vec<ScaledSource>,
    history: History,
    evaluator: Evaluator,
    tree: PartsTree,
    repair: Arc<RepairReport>,
}

impl Session {
    /// Opens `project` on `source` (scaled to mm). The source must be a closed, oriented
    /// solid; the project's cuts are evaluated at once.
    pub fn new(project: Project, source: Mesh, evaluator: Evaluator) -> Result<Session> {
        MeshReport::of(&source, false, evaluator.tolerances()).require_solid()?;
        let source_key = source.key();
        let source = Arc::new(source);
        let mut evaluator = evaluator;
        let tree = evaluator.evaluate(&project, &source, source_key)?;
        Ok(Session {
            project,
            source,
            source_key,
            resize: None,
            sources: Vec::new(),
            history: History::default(),
            evaluator,
            tree,
            repair: Arc::default(),
        })
    }
    /// The session with `report` recorded as what the repair on load did (shown in the
    /// model's facts; the project's `source` records which repairs to run again).
    pub fn with_repair_report(mut self, report: RepairReport) -> Session {
        self.repair = Arc::new(report);
        self
    }
    /// The session able to take `Command::SetScale`: `load` gives the source at a scale
    /// (file units → mm), loaded, repaired and checked exactly as opening a project at that
    /// scale does (so a resized document saved and reopened is bit-identical).
    pub fn with_resize(mut self, load: SourceLoader) -> Session {
        self.resize = Some(load);
        self.sources = vec![ScaledSource {
            scale_bits: self.project.source.scale.to_bits(),
            mesh: self.source.clone(),
            key: self.source_key,
            repair: self.repair.clone(),
        }];
        self
    }
    /// The source at `scale`: the current one, one loaded before, or loaded now. Keeps
    /// at most [`KEPT_SOURCES`].
    fn source_at(&mut self, scale: f64) -> Result<ScaledSource> {
        let bits = scale.to_bits();
        if bits == self.project.source.scale.to_bits() || self.resize.is_none() {
            return Ok(ScaledSource {
                scale_bits: bits,
                mesh: self.source.clone(),
                key: self.source_key,
                repair: self.repair.clone(),
            });
        }
        if let Some(s) = self.sources.iter().find(|s| s.scale_bits == bits) {
            return Ok(s.clone());
        }
        let load = self.resize.as_ref().ok_or_else(|| {
            Error::Project("this document cannot be resized; open the model from its file".into())
        })?;
        let (mesh, repair) = load(scale)?;
        MeshReport::of(&mesh, false, self.evaluator.tolerances()).require_solid()?;
        let s = ScaledSource {
            scale_bits: bits,
            key: mesh.key(),
            mesh: Arc::new(mesh),
            repair: Arc::new(repair),
        };
        if self.sources.len() >= KEPT_SOURCES {
            let current = self.project.source.scale.to_bits();
            if let Some(i) = self.sources.iter().position(|x| x.scale_bits != current) {
                self.sources.remove(i);
            }
        }
        self.sources.push(s.clone());
        Ok(s)
    }
    /// Makes `project` current with `tree`, and its scale's source.
    fn commit(&mut self, project: Project, tree: PartsTree, source: ScaledSource) -> Project {
        self.source = source.mesh;
        self.source_key = source.key;
        self.repair = source.repair;
        self.tree = tree;
        std::mem::replace(&mut self.project, project)
    }
    /// What the repair on load did.
    pub fn repair_report(&self) -> &Arc<RepairReport> {
        &self.repair
    }
    /// The project.
    pub fn project(&self) -> &Project {
        &self.project
    }
    /// The source mesh (mm).
    pub fn source(&self) -> &Arc<Mesh> {
        &self.source
    }
    /// The current parts tree.
    pub fn tree(&self) -> &PartsTree {
        &self.tree
    }
    /// The history.
    pub fn history(&self) -> &History {
        &self.history
    }
    /// The evaluator (for its cache statistics).
    pub fn evaluator(&self) -> &Evaluator {
        &self.evaluator
    }
    /// Reports later evaluations to `progress`; a cancelled evaluation leaves the session
    /// exactly as it was and returns [`Error::Cancelled`].
    pub fn set_progress(&mut self, progress: Arc<Progress>) {
        self.evaluator.set_progress(progress);
    }

    fn evaluate(&mut self, project: &Project) -> Result<(PartsTree, ScaledSource)> {
        let source = self.source_at(project.source.scale)?;
        let tree = self.evaluator.evaluate(project, &source.mesh, source.key)?;
        Ok((tree, source))
    }

    /// Applies `cmd` as a new undo step.
    pub fn apply(&mut self, cmd: Command) -> Result<()> {
        self.apply_merging(cmd, None)
    }

    /// The project `cmd` makes of the current one (not evaluated yet).
    fn next_project(&self, cmd: &Command) -> Result<Project> {
        let mut next = self.project.clone();
        match cmd {
            Command::AddCut { params, target } => {
                let params = &limits::cut_params(*params)?;
                let target = match target {
                    Some(t) => *t,
                    None => {
                        resolve_target(&self.tree, &params.section, self.evaluator.tolerances())?
                    }
                };
                let id = CutId(next.next_cut_id.max(1));
                next.next_cut_id = id.0 + 1;
                next.cuts.push(Cut {
                    id,
                    target,
                    params: *params,
                });
            }
            Command::EditCut { id, params } => {
                let c = next
                    .cuts
                    .iter_mut()
                    .find(|c| c.id == *id)
                    .ok_or_else(|| Error::Project(format!("there is no cut {id}")))?;
                c.params = limits::cut_params(*params)?;
            }
            Command::RemoveCut { id } => {
                if !next.cuts.iter().any(|c| c.id == *id) {
                    return Err(Error::Project(format!("there is no cut {id}")));
                }
                // Drop the cut and, transitively, every cut splitting a part it made.
                let mut dead = vec![*id];
                let mut i = 0;
                while i < dead.len() {
                    let d = dead[i];
                    for c in &next.cuts {
                        if c.target.cut() == Some(d) && !dead.contains(&c.id) {
                            dead.push(c.id);
                        }
                    }
                    i += 1;
                }
                next.cuts.retain(|c| !dead.contains(&c.id));
            }
            Command::RenamePart { part, name } => {
                let name = name.trim();
                if name.is_empty() {
                    return Err(Error::Project("a part name cannot be empty".into()));
                }
                if !self.tree.parts.contains_key(part) {
                    return Err(Error::Project(format!("there is no part {part}")));
                }
                next.names.insert(*part, name.to_string());
            }
            Command::SetPrinter(p) => next.printer = limits::printer(*p)?,
            Command::SetScale { factor } => {
                let factor = limits::SCALE.check(*factor)?;
                if self.resize.is_none() {
                    return Err(Error::Project(
                        "this document cannot be resized (it was made from a mesh in memory); open the model from its file".into(),
                    ));
                }
                let ratio = factor / next.source.scale;
                next.source.scale = factor;
                for c in &mut next.cuts {
                    let s = &mut c.params.section;
                    s.center_mm *= ratio;
                    s.radius_mm *= ratio;
                }
            }
        }
        Ok(next)
    }

    /// Applies `cmd`; when `merge_key` equals the key of the last undo step, the two become
    /// one step (a drag: every intermediate command shares the drag's key).
    pub fn apply_merging(&mut self, cmd: Command, merge_key: Option<MergeKey>) -> Result<()> {
        let next = self.next_project(&cmd)?;
        let (tree, source) = self.evaluate(&next)?;
        let before = self.commit(next, tree, source);
        let merge = merge_key.is_some()
            && self
                .history
                .undo
                .last()
                .is_some_and(|s| s.merge == merge_key);
        if !merge {
            self.history.undo.push(Step {
                label: cmd.label(),
                before,
                merge: merge_key,
            });
        }
        self.history.redo.clear();
        Ok(())
    }

    /// Undoes the last step; false when there is none. On an error the history is kept.
    pub fn undo(&mut self) -> Result<bool> {
        let Some(step) = self.history.undo.last() else {
            return Ok(false);
        };
        let before = step.before.clone();
        let (tree, source) = self.evaluate(&before)?;
        let Some(step) = self.history.undo.pop() else {
            return Ok(false);
        };
        let cur = self.commit(step.before, tree, source);
        self.history.redo.push((step.label, cur));
        Ok(true)
    }

    /// Redoes the last undone step; false when there is none. On an error the history is
    /// kept.
    pub fn redo(&mut self) -> Result<bool> {
        let Some((_, next)) = self.history.redo.last() else {
            return Ok(false);
        };
        let next = next.clone();
        let (tree, source) = self.evaluate(&next)?;
        let Some((label, next)) = self.history.redo.pop() else {
            return Ok(false);
        };
        let cur = self.commit(next, tree, source);
        self.history.undo.push(Step {
            label,
            before: cur,
            merge: None,
        });
        Ok(true)
    }
}
