//! The derived parts tree (SPEC §1) and the evaluator that derives it from a project, with
//! a cut cache keyed by content and bounded by bytes (least recently used first).
//!
//! Identity is stable: a part's mesh is the very `Arc` of its cut's cached output, and its
//! [`MeshKey`] is computed once when the cut runs. So an evaluation whose cuts all hit the
//! cache (a rename, an undo back to a cached state) gives parts whose meshes are the same
//! allocations as before, and every cache keyed by [`MeshKey`] downstream (render meshes,
//! GPU buffers, BVHs) is hit too.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use glam::DVec3;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::boolean::{BooleanEngine, ManifoldEngine};
use crate::connector::Detail;
use crate::connector::{BoltSide, ConnectorKind};
use crate::contour;
use crate::document::{root_name, Project};
use crate::error::{Error, Result};
use crate::ids::{CutId, PartId, PartRole};
use crate::mesh::{Mesh, MeshKey};
use crate::pipeline::{self, CutOutput, CutParams};
use crate::progress::Progress;
use crate::tolerance::Tolerances;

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
    pub cut_id: CutId,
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
    /// `mesh`'s content key, computed once when the mesh was made.
    pub key: MeshKey,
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
    pub cuts: Vec<(CutId, Arc<CutOutput>)>,
}

impl PartsTree {
    /// The root part (the source model), when the tree has been evaluated.
    pub fn root(&self) -> Option<&Part> {
        self.parts.get(&PartId::Root)
    }
    /// The result of cut `id`.
    pub fn cut(&self, id: CutId) -> Option<&Arc<CutOutput>> {
        self.cuts.iter().find(|(c, _)| *c == id).map(|(_, o)| o)
    }
    /// Leaves in tree order (depth first, children in order): the printable parts.
    pub fn leaves(&self) -> Vec<&Part> {
        let mut out = Vec::new();
        let mut stack = vec![PartId::Root];
        while let Some(id) = stack.pop() {
            let Some(p) = self.parts.get(&id) else {
                continue;
            };
            if p.children.is_empty() {
                out.push(p);
            } else {
                stack.extend(p.children.iter().rev().copied());
            }
        }
        out
    }
    /// True when part `leaf` is `ancestor` or lies under it.
    pub fn is_under(&self, leaf: PartId, ancestor: PartId) -> bool {
        let mut cur = Some(leaf);
        while let Some(c) = cur {
            if c == ancestor {
                return true;
            }
            cur = self.parts.get(&c).and_then(|p| p.parent);
        }
        false
    }
    /// The leaf that holds the face of `cut_id` whose outward normal points along the cut
    /// normal (`true`: M2's face) or against it (`false`: M1's face).
    pub fn face_owner(&self, cut_id: CutId, side_outward_positive: bool) -> Option<&Part> {
        let n = self.cut(cut_id).map_or(DVec3::Z, |o| o.info.normal);
        self.leaves().into_iter().find(|p| {
            p.faces
                .iter()
                .any(|f| f.cut_id == cut_id && (f.outward.dot(n) > 0.0) == side_outward_positive)
        })
    }
}

/// Bytes of cut results the evaluator keeps by default (least recently used go first).
pub const DEFAULT_CACHE_BYTES: usize = 512 << 20;

/// Content keys of one cut's parts.
#[derive(Clone, Copy, Debug)]
struct ChildKeys {
    m1: MeshKey,
    m2: MeshKey,
    stud: Option<MeshKey>,
}

struct CacheEntry {
    out: Arc<CutOutput>,
    keys: ChildKeys,
    bytes: usize,
    /// The evaluation that used it last.
    used: u64,
}

/// Derives parts trees from projects, caching each cut's result by a hash of its inputs
/// (the input part's [`MeshKey`] and the cut's parameters).
///
/// Invariant: the cache holds at most `budget_bytes` of meshes, except that the entries of
/// the latest evaluation are never evicted (they are in the tree anyway).
pub struct Evaluator {
    cache: HashMap<[u8; 32], CacheEntry>,
    clock: u64,
    budget_bytes: usize,
    tol: Tolerances,
    engine: Box<dyn BooleanEngine>,
    detail: Detail,
    progress: Arc<Progress>,
}

impl Default for Evaluator {
    fn default() -> Self {
        Evaluator::new(Tolerances::default(), Box::new(ManifoldEngine::default()))
    }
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
            clock: 0,
            budget_bytes: DEFAULT_CACHE_BYTES,
            tol,
            engine,
            detail: Detail::Print,
            progress: Arc::new(Progress::new()),
        }
    }
    /// Makes connector surfaces at `detail` (the planner's search uses `Detail::Draft`; its
    /// parts are never exported).
    pub fn with_detail(mut self, detail: Detail) -> Evaluator {
        self.detail = detail;
        self
    }
    /// Keeps at most `bytes` of cut results (beyond the latest evaluation's).
    pub fn with_cache_budget(mut self, bytes: usize) -> Evaluator {
        self.budget_bytes = bytes;
        self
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
    /// Bytes of meshes the cache holds.
    pub fn cached_bytes(&self) -> usize {
        self.cache.values().map(|e| e.bytes).sum()
    }

    /// Drops least recently used entries until the cache fits its budget; entries of the
    /// current evaluation (`used == clock`) stay.
    fn evict(&mut self) {
        let mut total = self.cached_bytes();
        while total > self.budget_bytes {
            let victim = self
                .cache
                .iter()
                .filter(|(_, e)| e.used < self.clock)
                .min_by_key(|(k, e)| (e.used, **k))
                .map(|(k, _)| *k);
            let Some(k) = victim else { break };
            if let Some(e) = self.cache.remove(&k) {
                total -= e.bytes;
            }
        }
    }

    /// The cached or freshly computed result of cutting `input` (content key `key`).
    fn cut_result(
        &mut self,
        cut: CutId,
        input: &Arc<Mesh>,
        key: MeshKey,
        params: &CutParams,
    ) -> Result<(Arc<CutOutput>, ChildKeys)> {
        let ck = cut_key(key, params);
        if let Some(e) = self.cache.get_mut(&ck) {
            e.used = self.clock;
            self.progress.advance(crate::progress::STAGES_PER_CUT);
            return Ok((e.out.clone(), e.keys));
        }
        let out = pipeline::run_cut_with(
            input,
            params,
            &self.tol,
            self.engine.as_ref(),
            self.detail,
            &self.progress,
        )
        .map_err(|e| match e {
            Error::Cancelled => Error::Cancelled,
            e => Error::Section(format!("cut {cut}: {e}")),
        })?;
        let keys = ChildKeys {
            m1: out.m1.key(),
            m2: out.m2.key(),
            stud: out.stud.as_ref().map(|s| s.key()),
        };
        let out = Arc::new(out);
        self.cache.insert(
            ck,
            CacheEntry {
                bytes: out.heap_bytes(),
                out: out.clone(),
                keys,
                used: self.clock,
            },
        );
        Ok((out, keys))
    }

    /// Computes the parts tree of `project` on `source` (already scaled, checked solid;
    /// `source_key` is its [`MeshKey`]).
    pub fn evaluate(
        &mut self,
        project: &Project,
        source: &Arc<Mesh>,
        source_key: MeshKey,
    ) -> Result<PartsTree> {
        self.clock += 1;
        let r = self.evaluate_inner(project, source, source_key);
        self.evict();
        r
    }

    fn evaluate_inner(
        &mut self,
        project: &Project,
        source: &Arc<Mesh>,
        source_key: MeshKey,
    ) -> Result<PartsTree> {
        let mut tree = PartsTree::default();
        let progress = self.progress.clone();
        // Cached cuts count as done at once, so the bar jumps over them.
        progress.begin(project.cuts.len() as u32 * crate::progress::STAGES_PER_CUT);
        progress.check()?;
        let name_of =
            |id: PartId, default: String| project.names.get(&id).cloned().unwrap_or(default);
        tree.parts.insert(
            PartId::Root,
            Part {
                id: PartId::Root,
                name: name_of(PartId::Root, root_name(&project.source)),
                mesh: source.clone(),
                key: source_key,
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
            let (input, input_key) = (target.mesh.clone(), target.key);
            let parent_name = target.name.clone();
            let parent_faces = target.faces.clone();
            let (out, keys) = self.cut_result(cut.id, &input, input_key, &cut.params)?;
            let id = |role| PartId::child(cut.id, role);
            // Faces of the parent go to the child that holds their outline.
            let (mut fa, mut fb): (Vec<CutFace>, Vec<CutFace>) =
                parent_faces.into_iter().partition(|f| {
                    nearest_vertex_distance(&out.m1, f.probe_mm)
                        <= nearest_vertex_distance(&out.m2, f.probe_mm)
                });
            let rep = &out.info.connector;
            let (feat1, feat2) = face_features(rep.kind, rep.bolt_side);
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
            let child = |role, name: String, mesh: &Arc<Mesh>, key, kind, faces, axis| Part {
                id: id(role),
                name: name_of(id(role), name),
                mesh: mesh.clone(),
                key,
                parent: Some(cut.target),
                children: Vec::new(),
                kind,
                faces,
                axis,
            };
            let mut children = vec![id(PartRole::CutOff), id(PartRole::Remainder)];
            let a = child(
                PartRole::CutOff,
                format!("piece-{}", cut.id),
                &out.m1,
                keys.m1,
                PartKind::Piece,
                fa,
                None,
            );
            let b = child(
                PartRole::Remainder,
                parent_name,
                &out.m2,
                keys.m2,
                PartKind::Piece,
                fb,
                None,
            );
            tree.parts.insert(a.id, a);
            tree.parts.insert(b.id, b);
            if let (Some(stud), Some(k)) = (&out.stud, keys.stud) {
                let s = child(
                    PartRole::Stud,
                    format!("stud-{}", cut.id),
                    stud,
                    k,
                    PartKind::Stud,
                    Vec::new(),
                    Some((rep.origin_mm, rep.direction)),
                );
                children.push(s.id);
                tree.parts.insert(s.id, s);
            }
            if let Some(t) = tree.parts.get_mut(&cut.target) {
                t.children = children;
            }
            tree.cuts.push((cut.id, out));
        }
        Ok(tree)
    }
}

/// What the cut faces of M1 and M2 carry for a connector.
fn face_features(kind: ConnectorKind, side: BoltSide) -> (FaceFeature, FaceFeature) {
    match (kind, side) {
        (ConnectorKind::Bolt, BoltSide::M1) => (FaceFeature::Bolt, FaceFeature::ThreadedHole),
        (ConnectorKind::Bolt, BoltSide::M2) => (FaceFeature::ThreadedHole, FaceFeature::Bolt),
        (ConnectorKind::Dowel, BoltSide::M1) => (FaceFeature::Pin, FaceFeature::PinHole),
        (ConnectorKind::Dowel, BoltSide::M2) => (FaceFeature::PinHole, FaceFeature::Pin),
        (ConnectorKind::Stud, _) => (FaceFeature::ThreadedHole, FaceFeature::ThreadedHole),
    }
}

fn cut_key(input: MeshKey, params: &CutParams) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(input.0);
    // `CutParams` is plain numbers and enums: its JSON cannot fail; were it ever to, the
    // Debug form still tells different parameters apart.
    match serde_json::to_vec(params) {
        Ok(j) => h.update(j),
        Err(_) => h.update(format!("{params:?}")),
    }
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
                        best = Some((d, p.id));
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
