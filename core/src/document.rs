//! The document (SPEC §1): a project with an ordered cut list, the commands that change it,
//! the undo history, and the evaluator that derives the parts tree (with a per-cut cache).
//!
//! The project is the only state; the parts tree is derived from it deterministically, so
//! the same project always yields byte-identical parts. Every front end (CLI, desktop, VR)
//! changes the project only through [`Session::apply`]. A command that would make any cut
//! fail is refused and leaves the project as it was.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::DVec3;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::boolean::{BooleanEngine, ManifoldEngine};
use crate::connector::{BoltSide, ConnectorKind};
use crate::contour;
use crate::error::{Error, Result};
use crate::mesh::report::MeshReport;
use crate::mesh::Mesh;
use crate::pipeline::{self, CutOutput, CutParams};
use crate::progress::Progress;
use crate::tolerance::Tolerances;

/// Version of the project file format written by this build.
pub const PROJECT_VERSION: u32 = 1;

/// A stable part id: `"root"`, `"<cut>a"` (the cut-off piece M1 of cut `<cut>`),
/// `"<cut>b"` (the remainder M2) or `"<cut>s"` (a separate stud).
pub type PartId = String;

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
    /// Resolve self-intersections on load (the user asked for the repair).
    #[serde(default)]
    pub repair: bool,
}

/// Checks a loaded, scaled source mesh and applies the repair the project asks for.
///
/// Open, non-manifold, inconsistently oriented or inside-out meshes are refused. A closed
/// mesh that intersects itself is refused unless `source.repair` is set, in which case the
/// self-intersections are resolved. Returns the mesh and its report (after repair).
pub fn prepare_source(
    mesh: Mesh,
    source: &SourceModel,
    tol: &Tolerances,
) -> Result<(Mesh, MeshReport)> {
    let rep = MeshReport::of(&mesh, true, tol);
    rep.require_solid()?;
    if rep.self_intersecting_pairs == 0 {
        return Ok((mesh, rep));
    }
    if !source.repair {
        return Err(Error::BadMesh(format!(
            "it intersects itself ({}{} triangle pairs), so its parts would too; rerun with --repair to resolve the self-intersections first",
            rep.self_intersecting_pairs,
            if rep.self_intersecting_pairs >= crate::mesh::report::SELF_X_LIMIT { "+" } else { "" }
        )));
    }
    let fixed = crate::boolean::resolve_self_intersections(&mesh)?;
    let rep = MeshReport::of(&fixed, true, tol);
    rep.require_solid()?;
    Ok((fixed, rep))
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
    pub id: u32,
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
    /// The project as pretty JSON (the `.screwsplit` file).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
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
        Ok(p)
    }
    /// Writes the project atomically (temp file, then rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, self.to_json().as_bytes())
    }
    /// Reads a project file.
    pub fn load(path: &Path) -> Result<Project> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Project::from_json(&text)
    }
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
    let mut mesh =
        crate::mesh::io::load_bytes(bytes, crate::mesh::io::Format::from_path(name), name)?;
    let factor = match scaling {
        Scaling::None => 1.0,
        Scaling::Factor(f) => f,
        Scaling::MaxExtent(mm) => {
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
        return Err(Error::Project(format!(
            "scale factor {factor} is not a positive number"
        )));
    }
    if factor != 1.0 {
        mesh.scale(factor);
    }
    let sha = Sha256::digest(bytes);
    let source = SourceModel {
        path: builtin.is_none().then(|| name.to_path_buf()),
        builtin: builtin.map(|s| s.to_string()),
        sha256: sha.iter().map(|b| format!("{b:02x}")).collect(),
        units: "mm".into(),
        scale: factor,
        repair: false,
    };
    Ok((mesh, source))
}

/// Loads a model file, see [`source_from_bytes`].
pub fn load_source(path: &Path, scaling: Scaling) -> Result<(Mesh, SourceModel)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    source_from_bytes(&bytes, path, None, scaling)
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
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
        id: u32,
        /// Its new parameters.
        params: CutParams,
    },
    /// Removes a cut and every later cut that splits one of its parts.
    RemoveCut {
        /// Which cut.
        id: u32,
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
        }
    }
}

/// What a part's cut face carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceFeature {
    /// A fused threaded bolt.
    Bolt,
    /// A fused plain pin.
    Pin,
    /// A threaded hole.
    ThreadedHole,
    /// A plain hole.
    PinHole,
}

/// A cut face on a part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutFace {
    /// The cut that made it.
    pub cut_id: u32,
    /// The face's outward normal (out of this part).
    pub outward: DVec3,
    /// The connector axis origin on the face, mm.
    pub center_mm: DVec3,
    /// A point of the face's outline, mm (to follow the face through later cuts).
    pub probe_mm: DVec3,
    /// Face area, mm².
    pub area_mm2: f64,
    /// What it carries.
    pub feature: FaceFeature,
}

/// What a part is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PartKind {
    /// A piece of the model.
    Piece,
    /// A separate threaded stud.
    Stud,
}

/// A node of the parts tree.
#[derive(Clone, Debug)]
pub struct Part {
    /// Stable id.
    pub id: PartId,
    /// Display name (the user's, else a default).
    pub name: String,
    /// The mesh, mm, in model coordinates.
    pub mesh: Arc<Mesh>,
    /// Parent part, if any.
    pub parent: Option<PartId>,
    /// Children (empty for a leaf).
    pub children: Vec<PartId>,
    /// Piece or stud.
    pub kind: PartKind,
    /// Cut faces on this part (for print orientation and assembly).
    pub faces: Vec<CutFace>,
    /// For a stud: its axis origin and direction.
    pub axis: Option<(DVec3, DVec3)>,
}

/// The derived parts tree.
#[derive(Clone, Debug, Default)]
pub struct PartsTree {
    /// Every part by id.
    pub parts: BTreeMap<PartId, Part>,
    /// Results of each cut, in cut-list order.
    pub cuts: Vec<(u32, Arc<CutOutput>)>,
}

impl PartsTree {
    /// Leaves in tree order (depth first, children in order): the printable parts.
    pub fn leaves(&self) -> Vec<&Part> {
        let mut out = Vec::new();
        let mut stack = vec!["root".to_string()];
        while let Some(id) = stack.pop() {
            let Some(p) = self.parts.get(&id) else {
                continue;
            };
            if p.children.is_empty() {
                out.push(p);
            } else {
                for c in p.children.iter().rev() {
                    stack.push(c.clone());
                }
            }
        }
        out
    }
    /// The leaf that holds the face of `cut_id` whose outward normal points along the cut
    /// normal (`true`: M2's face) or against it (`false`: M1's face).
    pub fn face_owner(&self, cut_id: u32, side_outward_positive: bool) -> Option<&Part> {
        self.leaves().into_iter().find(|p| {
            p.faces.iter().any(|f| {
                f.cut_id == cut_id
                    && (f.outward.dot(self.cut_normal(cut_id)) > 0.0) == side_outward_positive
            })
        })
    }
    fn cut_normal(&self, cut_id: u32) -> DVec3 {
        self.cuts
            .iter()
            .find(|(id, _)| *id == cut_id)
            .map_or(DVec3::Z, |(_, o)| o.info.normal)
    }
}

/// Derives parts trees from projects, caching each cut's result by a hash of its inputs.
pub struct Evaluator {
    cache: HashMap<[u8; 32], Arc<CutOutput>>,
    tol: Tolerances,
    engine: Box<dyn BooleanEngine>,
    progress: Arc<Progress>,
}

impl Default for Evaluator {
    fn default() -> Self {
        Evaluator {
            cache: HashMap::new(),
            tol: Tolerances::default(),
            engine: Box::new(ManifoldEngine::default()),
            progress: Arc::new(Progress::new()),
        }
    }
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

fn nearest_vertex_distance(m: &Mesh, p: DVec3) -> f64 {
    m.positions
        .iter()
        .map(|q| (*q - p).length_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

impl Evaluator {
    /// An evaluator with the given tolerances and Boolean engine.
    pub fn new(tol: Tolerances, engine: Box<dyn BooleanEngine>) -> Evaluator {
        Evaluator {
            cache: HashMap::new(),
            tol,
            engine,
            progress: Arc::new(Progress::new()),
        }
    }
    /// Reports the next evaluations to `progress` (and stops them when it is cancelled).
    pub fn set_progress(&mut self, progress: Arc<Progress>) {
        self.progress = progress;
    }
    /// The tolerances in use.
    pub fn tolerances(&self) -> &Tolerances {
        &self.tol
    }
    /// Number of cached cut results.
    pub fn cached(&self) -> usize {
        self.cache.len()
    }

    /// Computes the parts tree of `project` on `source` (already scaled, checked solid).
    pub fn evaluate(&mut self, project: &Project, source: &Arc<Mesh>) -> Result<PartsTree> {
        let mut tree = PartsTree::default();
        let progress = self.progress.clone();
        // Cached cuts count as done at once, so the bar jumps over them.
        progress.begin(project.cuts.len() as u32 * crate::progress::STAGES_PER_CUT);
        progress.check()?;
        tree.parts.insert(
            "root".into(),
            Part {
                id: "root".into(),
                name: project
                    .names
                    .get("root")
                    .cloned()
                    .unwrap_or_else(|| root_name(&project.source)),
                mesh: source.clone(),
                parent: None,
                children: Vec::new(),
                kind: PartKind::Piece,
                faces: Vec::new(),
                axis: None,
            },
        );
        for cut in &project.cuts {
            let Some(target) = tree.parts.get(&cut.target) else {
                return Err(Error::Project(format!(
                    "cut {} splits part {} which does not exist; remove the cut",
                    cut.id, cut.target
                )));
            };
            if !target.children.is_empty() || target.kind != PartKind::Piece {
                return Err(Error::Project(format!(
                    "cut {} splits part {} which is already split or is a stud",
                    cut.id, cut.target
                )));
            }
            let input = target.mesh.clone();
            let key = cut_key(&input, &cut.params);
            let out = match self.cache.get(&key) {
                Some(o) => {
                    progress.advance(crate::progress::STAGES_PER_CUT);
                    o.clone()
                }
                None => {
                    let o = Arc::new(
                        pipeline::run_cut_with(
                            &input,
                            &cut.params,
                            &self.tol,
                            self.engine.as_ref(),
                            &progress,
                        )
                        .map_err(|e| match e {
                            Error::Cancelled => Error::Cancelled,
                            e => Error::Section(format!("cut {}: {e}", cut.id)),
                        })?,
                    );
                    self.cache.insert(key, o.clone());
                    o
                }
            };
            let parent_name = target.name.clone();
            let parent_faces = target.faces.clone();
            let a_id = format!("{}a", cut.id);
            let b_id = format!("{}b", cut.id);
            let s_id = format!("{}s", cut.id);
            // Faces of the parent go to the child that holds their outline.
            let mut fa = Vec::new();
            let mut fb = Vec::new();
            for f in parent_faces {
                if nearest_vertex_distance(&out.m1, f.probe_mm)
                    <= nearest_vertex_distance(&out.m2, f.probe_mm)
                {
                    fa.push(f);
                } else {
                    fb.push(f);
                }
            }
            let rep = &out.info.connector;
            let (feat1, feat2) = match (rep.kind, rep.bolt_side) {
                (ConnectorKind::Bolt, BoltSide::M1) => {
                    (FaceFeature::Bolt, FaceFeature::ThreadedHole)
                }
                (ConnectorKind::Bolt, BoltSide::M2) => {
                    (FaceFeature::ThreadedHole, FaceFeature::Bolt)
                }
                (ConnectorKind::Dowel, BoltSide::M1) => (FaceFeature::Pin, FaceFeature::PinHole),
                (ConnectorKind::Dowel, BoltSide::M2) => (FaceFeature::PinHole, FaceFeature::Pin),
                (ConnectorKind::Stud, _) => (FaceFeature::ThreadedHole, FaceFeature::ThreadedHole),
            };
            let n = out.info.normal;
            let face = |outward: DVec3, feature| CutFace {
                cut_id: cut.id,
                outward,
                center_mm: out.info.center_mm,
                probe_mm: out.info.face_probe_mm,
                area_mm2: out.info.face_area_mm2,
                feature,
            };
            fa.push(face(-n, feat1));
            fb.push(face(n, feat2));
            let name_of =
                |id: &str, default: String| project.names.get(id).cloned().unwrap_or(default);
            let mut children = vec![a_id.clone(), b_id.clone()];
            tree.parts.insert(
                a_id.clone(),
                Part {
                    id: a_id.clone(),
                    name: name_of(&a_id, format!("piece-{}", cut.id)),
                    mesh: Arc::new(out.m1.clone()),
                    parent: Some(cut.target.clone()),
                    children: Vec::new(),
                    kind: PartKind::Piece,
                    faces: fa,
                    axis: None,
                },
            );
            tree.parts.insert(
                b_id.clone(),
                Part {
                    id: b_id.clone(),
                    name: name_of(&b_id, parent_name),
                    mesh: Arc::new(out.m2.clone()),
                    parent: Some(cut.target.clone()),
                    children: Vec::new(),
                    kind: PartKind::Piece,
                    faces: fb,
                    axis: None,
                },
            );
            if let Some(stud) = &out.stud {
                children.push(s_id.clone());
                tree.parts.insert(
                    s_id.clone(),
                    Part {
                        id: s_id.clone(),
                        name: name_of(&s_id, format!("stud-{}", cut.id)),
                        mesh: Arc::new(stud.clone()),
                        parent: Some(cut.target.clone()),
                        children: Vec::new(),
                        kind: PartKind::Stud,
                        faces: Vec::new(),
                        axis: Some((rep.origin_mm, rep.direction)),
                    },
                );
            }
            if let Some(t) = tree.parts.get_mut(&cut.target) {
                t.children = children;
            }
            tree.cuts.push((cut.id, out));
        }
        Ok(tree)
    }
}

fn cut_key(input: &Mesh, params: &CutParams) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(input.content_hash());
    h.update(serde_json::to_vec(params).unwrap_or_default());
    h.finalize().into()
}

/// The leaf piece a new section applies to: the one whose cross-section region contains the
/// centre's projection, else the nearest within the brush radius.
pub fn resolve_target(
    tree: &PartsTree,
    section: &contour::Section,
    tol: &Tolerances,
) -> Result<PartId> {
    let mut best: Option<(f64, PartId)> = None;
    let mut last_err = None;
    for p in tree.leaves() {
        if p.kind != PartKind::Piece {
            continue;
        }
        match contour::compute(&p.mesh, section, tol) {
            Ok(c) => {
                let q = c.frame.to_2d(section.center_mm);
                for r in 0..c.regions.len() {
                    let d = c.region_distance(r, q);
                    if d <= section.radius_mm && best.as_ref().is_none_or(|(bd, _)| d < *bd) {
                        best = Some((d, p.id.clone()));
                    }
                }
            }
            Err(e) => last_err = Some(e),
        }
    }
    match (best, last_err) {
        (Some((_, id)), _) => Ok(id),
        (None, Some(e)) => Err(e),
        (None, None) => Err(Error::Section(format!(
            "the section misses the model: no part has a cross-section within {:.1} mm of its centre; move the section onto the model or enlarge the brush",
            section.radius_mm
        ))),
    }
}

/// An undo history of project snapshots (projects are small).
#[derive(Clone, Debug, Default)]
pub struct History {
    undo: Vec<(String, Project, Option<u64>)>,
    redo: Vec<(String, Project)>,
}

impl History {
    /// Labels of the undoable steps, oldest first.
    pub fn undo_labels(&self) -> Vec<&str> {
        self.undo.iter().map(|(l, _, _)| l.as_str()).collect()
    }
    /// Labels of the redoable steps, next first.
    pub fn redo_labels(&self) -> Vec<&str> {
        self.redo.iter().rev().map(|(l, _)| l.as_str()).collect()
    }
}

/// A project, its source mesh, its history and its evaluated parts tree.
pub struct Session {
    project: Project,
    source: Arc<Mesh>,
    history: History,
    evaluator: Evaluator,
    tree: PartsTree,
}

impl Session {
    /// Opens `project` on `source` (scaled to mm). The source must be a closed, oriented
    /// solid; the project's cuts are evaluated at once.
    pub fn new(project: Project, source: Mesh, evaluator: Evaluator) -> Result<Session> {
        MeshReport::of(&source, false, evaluator.tolerances()).require_solid()?;
        let source = Arc::new(source);
        let mut evaluator = evaluator;
        let tree = evaluator.evaluate(&project, &source)?;
        Ok(Session {
            project,
            source,
            history: History::default(),
            evaluator,
            tree,
        })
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

    /// Applies `cmd` as a new undo step.
    pub fn apply(&mut self, cmd: Command) -> Result<()> {
        self.apply_merging(cmd, None)
    }

    /// Applies `cmd`; when `merge_key` equals the key of the last undo step, the two become
    /// one step (a drag: every intermediate command shares the drag's key).
    pub fn apply_merging(&mut self, cmd: Command, merge_key: Option<u64>) -> Result<()> {
        let mut next = self.project.clone();
        match &cmd {
            Command::AddCut { params, target } => {
                let target = match target {
                    Some(t) => t.clone(),
                    None => {
                        resolve_target(&self.tree, &params.section, self.evaluator.tolerances())?
                    }
                };
                let id = next.next_cut_id.max(1);
                next.next_cut_id = id + 1;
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
                c.params = *params;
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
                    let prefix = d.to_string();
                    for c in &next.cuts {
                        let t = c.target.trim_end_matches(['a', 'b', 's']);
                        if t == prefix && !dead.contains(&c.id) {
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
                next.names.insert(part.clone(), name.to_string());
            }
            Command::SetPrinter(p) => next.printer = *p,
        }
        let tree = self.evaluator.evaluate(&next, &self.source)?;
        let prev = std::mem::replace(&mut self.project, next);
        self.tree = tree;
        let merge = merge_key.is_some()
            && self
                .history
                .undo
                .last()
                .is_some_and(|(_, _, k)| *k == merge_key);
        if !merge {
            self.history.undo.push((cmd.label(), prev, merge_key));
        }
        self.history.redo.clear();
        Ok(())
    }

    /// Undoes the last step; false when there is none.
    pub fn undo(&mut self) -> Result<bool> {
        let Some((label, prev, _)) = self.history.undo.pop() else {
            return Ok(false);
        };
        let tree = self.evaluator.evaluate(&prev, &self.source)?;
        let cur = std::mem::replace(&mut self.project, prev);
        self.tree = tree;
        self.history.redo.push((label, cur));
        Ok(true)
    }

    /// Redoes the last undone step; false when there is none.
    pub fn redo(&mut self) -> Result<bool> {
        let Some((label, next)) = self.history.redo.pop() else {
            return Ok(false);
        };
        let tree = self.evaluator.evaluate(&next, &self.source)?;
        let cur = std::mem::replace(&mut self.project, next);
        self.tree = tree;
        self.history.undo.push((label, cur, None));
        Ok(true)
    }
}
