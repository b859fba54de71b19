//! "Split to fit": plans the ordinary cuts that split a model into parts that each fit the
//! build volume in their print orientation, every cut carrying a connector and screwing out
//! freely.
//!
//! # The search
//!
//! A state is a cut list (a [`Project`]'s `cuts`), evaluated by the same [`Evaluator`] the
//! document uses, so what the planner saw is exactly what applying the plan gives. From
//! each state the planner takes its largest part that does not fit and proposes sections
//! through it:
//!
//! - **necks**: the click placement's thinnest section ([`place::thinnest_section`]) under
//!   rays aimed at the part's centre from [`DIRECTIONS`] and their opposites — the limbs
//!   and necks a person would cut first;
//! - **planes**: for each of the [`DIRECTIONS`], the planes that leave an end of the part
//!   as long as each side of the build volume (so that end can fit), every region of the
//!   section a candidate (Chopper's plane set, Luo et al. 2012, cut to the offsets that
//!   matter for fitting).
//!
//! Every candidate is first split by the exact cut alone and scored by
//! [`parts_estimate`] of both pieces; the best [`FULL_EVALUATIONS`] are cut for real —
//! connector sized with its wall proof, screwing checked by the revolve check — and a cut
//! whose connector cannot be placed, whose piece collides while screwed out, or that
//! leaves a sliver (a piece under [`SLIVER_FRACTION`] of the part) is dropped. Where every
//! cut tried through a part is dropped, the best [`OPTIMIZED_TRIES`] screened sections are
//! tilted by the section optimizer ([`crate::optimize`], the paper's rotation, then the
//! nearest collision-free section) and tried again. States are
//! ranked by (estimated parts, dowels, cut area) — fewer parts first, then threads over
//! dowels, then the smaller seams — and the best [`BEAM`] go on (a beam search). Each
//! cut adds one part, so the first depth with a state whose parts all fit gives the fewest
//! parts the beam found; among those states the smallest cut area wins.
//!
//! The search is deterministic: candidates come in a fixed order and every ranking breaks
//! ties by that order.
//!
//! # What is checked
//!
//! Fit is [`fits_print`]: the part in [`export::print_orientation_for`] inside the build volume
//! less a margin (on both sides in x and y, above in z), allowing a quarter turn about z as
//! the export does. The connector's wall check and the revolve check are the cut's own.
//! The tests check a plan independently of the planner.

use std::sync::Arc;

use glam::DVec3;
use rayon::prelude::*;

use crate::center;
use crate::connector::ConnectorKind;
use crate::contour::{self, Contour, Section};
use crate::cut;
use crate::document::{Cut, Evaluator, PrinterSettings, Project};
use crate::error::{Error, Result};
use crate::export;
use crate::ids::{CutId, PartId};
use crate::limits;
use crate::mesh::bvh::Bvh;
use crate::mesh::Mesh;
use crate::pipeline::{self, CutParams};
use crate::place;
use crate::progress::Progress;
use crate::tolerance::Tolerances;
use crate::tree::{Part, PartKind, PartsTree};

/// States kept at each depth of the search.
pub const BEAM: usize = 3;
/// Candidates per state cut for real (connector and collision check) after the exact-cut
/// screening.
pub const FULL_EVALUATIONS: usize = 6;
/// A piece under this fraction of its part's volume is a sliver: such cuts are dropped.
pub const SLIVER_FRACTION: f64 = 0.005;
/// The margin a part keeps from the build volume's walls by default, mm.
pub const DEFAULT_MARGIN_MM: f64 = 1.0;
/// The most parts a plan may have by default.
pub const DEFAULT_MAX_PARTS: usize = 24;

/// The 13 directions of the plane candidates: the axes, the face diagonals and the body
/// diagonals of the model's frame (each with its opposite, that is 26 directions on the
/// sphere).
pub const DIRECTIONS: [[f64; 3]; 13] = [
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, 1.0, -1.0],
    [1.0, 1.0, 1.0],
    [1.0, 1.0, -1.0],
    [1.0, -1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

/// What to plan for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitSettings {
    /// The build volume, mm (x, y on the bed; z up).
    pub build_volume_mm: [f64; 3],
    /// The least distance from a part to the build volume's walls, mm.
    pub margin_mm: f64,
    /// The most parts the plan may have (the search stops there).
    pub max_parts: usize,
    /// The cut every planned cut copies, but for its section: centre method, segmentation,
    /// connector (kind, clearance, …) and collision check (revolve unless off).
    pub template: CutParams,
    /// Propose the click placement's necks as well as planes (`false`: planes only, the
    /// Chopper-style baseline `screwsplit bench` compares against).
    pub necks: bool,
}

impl FitSettings {
    /// Settings for `printer`'s build volume with the default margin and part limit, the
    /// planned cuts copying `template`.
    pub fn new(printer: &PrinterSettings, template: CutParams) -> FitSettings {
        FitSettings {
            build_volume_mm: printer.build_volume_mm,
            margin_mm: DEFAULT_MARGIN_MM,
            max_parts: DEFAULT_MAX_PARTS,
            template,
            necks: true,
        }
    }

    /// The build volume less the margins, mm: x and y less a margin each side, z less one
    /// above.
    pub fn usable_mm(&self) -> DVec3 {
        let [w, d, h] = self.build_volume_mm;
        let m = self.margin_mm;
        DVec3::new(w - 2.0 * m, d - 2.0 * m, h - m)
    }
}

/// One planned cut: an ordinary `AddCut` on `target`.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedCut {
    /// The part it splits (a leaf when it is applied in order).
    pub target: PartId,
    /// Its parameters (the template with this cut's section).
    pub params: CutParams,
}

/// A plan and what it gives.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The cuts, in order (apply them as `AddCut { params, target: Some(target) }`).
    pub cuts: Vec<PlannedCut>,
    /// Parts the plan makes (pieces and studs).
    pub parts: usize,
    /// The plan's cuts joined by a thread (bolt or stud).
    pub threads: usize,
    /// The plan's cuts joined by a plain dowel (where no printable thread fits).
    pub dowels: usize,
    /// Total area of the cut faces, mm².
    pub cut_area_mm2: f64,
    /// ⌈model volume / build volume⌉: no plan can have fewer parts.
    pub lower_bound: usize,
    /// True when every part fits.
    pub complete: bool,
    /// For an incomplete plan: which parts do not fit, and why no cut was found.
    pub unmet: Vec<String>,
    /// Candidate sections screened (exact cut) and cut for real.
    pub screened: usize,
    /// Candidate cuts evaluated in full.
    pub evaluated: usize,
}

/// True when `part`, in its print orientation, fits the usable build volume of `s`
/// (allowing a quarter turn about z, as the export does).
pub fn fits_print(part: &Part, s: &FitSettings) -> bool {
    let (m, _) = export::print_orientation_for(part, s.build_volume_mm);
    fits_size(m.bbox().size(), s.usable_mm())
}

fn fits_size(size: DVec3, usable: DVec3) -> bool {
    size.z <= usable.z
        && ((size.x <= usable.x && size.y <= usable.y)
            || (size.y <= usable.x && size.x <= usable.y))
}

/// A lower-bound-like estimate of the parts a mesh needs: 1 when its box fits the usable
/// volume in some axis order, else the product over its sorted extents of ⌈extent / side⌉
/// against the sorted sides (at least 2).
pub fn parts_estimate(mesh: &Mesh, usable: DVec3) -> usize {
    let mut e = mesh.bbox().size().to_array();
    let mut b = usable.to_array();
    e.sort_by(|x, y| y.total_cmp(x));
    b.sort_by(|x, y| y.total_cmp(x));
    let n: f64 = (0..3)
        .map(|i| (e[i] / b[i].max(1e-9)).ceil().max(1.0))
        .product();
    n as usize
}

/// The ranking of a state: fewer (estimated) parts, then fewer dowels, then less cut area.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Score {
    parts: usize,
    dowels: usize,
    area_mm2: f64,
}

impl Score {
    /// Better first.
    fn cmp(&self, o: &Score) -> std::cmp::Ordering {
        self.parts
            .cmp(&o.parts)
            .then(self.dowels.cmp(&o.dowels))
            .then(self.area_mm2.total_cmp(&o.area_mm2))
    }
}

/// A cut list and its parts tree.
struct State {
    project: Project,
    tree: PartsTree,
    score: Score,
    complete: bool,
}

/// Plans cuts for `project` (its source `source`, already prepared; cuts already in the
/// project stay, and the plan continues from its parts).
///
/// Errors when `settings` are out of range (`Error::Invalid`), when cancelled through
/// `progress`, or when the project itself does not evaluate. A model no plan can make fit
/// is not an error: the best plan found comes back with `complete: false` and `unmet`
/// saying which part and why.
pub fn plan(
    project: &Project,
    source: &Arc<Mesh>,
    settings: &FitSettings,
    progress: &Progress,
) -> Result<Plan> {
    check_settings(settings)?;
    let tol = Tolerances::default();
    let mut evaluator = Evaluator::default();
    let key = source.key();
    let existing = project.cuts.len();
    let mut start = project.clone();
    start.printer.build_volume_mm = settings.build_volume_mm;
    let tree = evaluator.evaluate(&start, source, key)?;
    let usable = settings.usable_mm();
    let model_volume = source.signed_volume().abs();
    let build_volume = settings.build_volume_mm.iter().product::<f64>();
    let lower_bound = ((model_volume / build_volume).ceil() as usize).max(1);
    let first = state_of(start, tree, settings);
    let mut beam = vec![first];
    let mut screened = 0;
    let mut evaluated = 0;
    let mut unmet: Vec<String> = Vec::new();
    let max_cuts = settings.max_parts.saturating_sub(1);
    progress.begin(max_cuts as u32);
    for _depth in 0..max_cuts {
        if best_complete(&beam).is_some() {
            break;
        }
        let mut children: Vec<State> = Vec::new();
        unmet.clear();
        for st in &beam {
            progress.check()?;
            let Some(part) = worst_leaf(&st.tree, settings) else {
                continue;
            };
            let cands = candidates(part, &tol, usable, settings.necks)?;
            screened += cands.len();
            let mut made = 0;
            let mut why: Option<String> = None;
            // The best screened candidates, until FULL_EVALUATIONS of them work.
            for c in cands.iter().take(3 * FULL_EVALUATIONS) {
                if made == FULL_EVALUATIONS {
                    break;
                }
                progress.check()?;
                evaluated += 1;
                match try_cut(st, part, &c.section, settings, &mut evaluator, source, key) {
                    Ok(child) => {
                        children.push(child);
                        made += 1;
                    }
                    Err(e) => why = Some(e),
                }
            }
            if made == 0 {
                // Every section tried collides when screwed out (or failed): tilt the best
                // screened ones to the nearest collision-free section (the optimizer of a
                // hand-placed cut) and try those.
                for c in cands.iter().take(OPTIMIZED_TRIES) {
                    progress.check()?;
                    let mut params = settings.template;
                    params.section = c.section;
                    let Ok(o) = crate::optimize::optimize(
                        &part.mesh,
                        &params,
                        &tol,
                        &crate::optimize::OptimizeSettings::default(),
                        // Its own progress: the plan's bar counts cuts (cancel is checked
                        // before each try).
                        &Progress::new(),
                    ) else {
                        continue;
                    };
                    if !o.collision_free || o.section == c.section {
                        continue;
                    }
                    evaluated += 1;
                    match try_cut(st, part, &o.section, settings, &mut evaluator, source, key) {
                        Ok(child) => {
                            children.push(child);
                            made += 1;
                            break;
                        }
                        Err(e) => why = Some(e),
                    }
                }
            }
            if made == 0 {
                let s = part.mesh.bbox().size();
                // Each beam state may reach the same part: say it once.
                push_once(&mut unmet, format!(
                    "part {} ({:.0} × {:.0} × {:.0} mm) does not fit and no section through it works{}",
                    part.id,
                    s.x,
                    s.y,
                    s.z,
                    why.map(|w| format!(" (the last one tried: {w})")).unwrap_or_default()
                ));
            }
        }
        progress.advance(1);
        if children.is_empty() {
            break;
        }
        // The best BEAM children; ties by the order they were made in (a stable sort).
        children.sort_by(rank);
        children.truncate(BEAM);
        beam = children;
    }
    if let Some(done) = best_complete(&beam) {
        return Ok(finish(
            done,
            existing,
            lower_bound,
            Vec::new(),
            screened,
            evaluated,
        ));
    }
    // The beam is ranked: its first state is the best partial plan.
    let best = beam
        .first()
        .ok_or_else(|| Error::Invalid("internal: the search lost every state".into()))?;
    if unmet.is_empty() {
        unmet = not_fitting(&best.tree, settings)
            .into_iter()
            .map(|p| {
                let s = p.mesh.bbox().size();
                format!(
                    "part {} ({:.0} × {:.0} × {:.0} mm) does not fit within {} parts; allow more parts",
                    p.id, s.x, s.y, s.z, settings.max_parts
                )
            })
            .collect();
    }
    Ok(finish(
        best,
        existing,
        lower_bound,
        unmet,
        screened,
        evaluated,
    ))
}

fn push_once(list: &mut Vec<String>, s: String) {
    if !list.contains(&s) {
        list.push(s);
    }
}

/// Screened sections the planner tilts with the optimizer when every section it tried
/// through a part collides when screwed out.
pub const OPTIMIZED_TRIES: usize = 3;

/// The settings' one check (the CLI, the editor and the planner use it).
pub fn check_settings(s: &FitSettings) -> Result<()> {
    for side in s.build_volume_mm {
        limits::BUILD_VOLUME_MM.check(side)?;
    }
    limits::FIT_MARGIN_MM.check(s.margin_mm)?;
    limits::fit_max_parts(s.max_parts)?;
    if s.usable_mm().min_element() <= 0.0 {
        return Err(Error::Invalid(
            "the build volume less its margins is empty; give a larger printer or a smaller margin"
                .into(),
        ));
    }
    limits::cut_params(s.template).map(|_| ())
}

/// The ranking of states: better score first, else equal (a stable sort keeps the order
/// they were made in).
fn rank(a: &State, b: &State) -> std::cmp::Ordering {
    a.score.cmp(&b.score)
}

/// The plan of state `st`: its cuts after the project's first `existing`.
fn finish(
    st: &State,
    existing: usize,
    lower_bound: usize,
    unmet: Vec<String>,
    screened: usize,
    evaluated: usize,
) -> Plan {
    let new = &st.project.cuts[existing.min(st.project.cuts.len())..];
    let cuts: Vec<PlannedCut> = new
        .iter()
        .map(|c| PlannedCut {
            target: c.target,
            params: c.params,
        })
        .collect();
    let (mut threads, mut dowels) = (0, 0);
    for (id, o) in &st.tree.cuts {
        if !new.iter().any(|c| c.id == *id) {
            continue;
        }
        match o.info.connector.kind {
            ConnectorKind::Dowel => dowels += 1,
            _ => threads += 1,
        }
    }
    Plan {
        cuts,
        parts: st.tree.leaves().len(),
        threads,
        dowels,
        cut_area_mm2: st.score.area_mm2,
        lower_bound,
        complete: st.complete,
        unmet,
        screened,
        evaluated,
    }
}

fn best_complete(beam: &[State]) -> Option<&State> {
    beam.iter()
        .filter(|s| s.complete)
        .min_by(|a, b| a.score.area_mm2.total_cmp(&b.score.area_mm2))
}

fn not_fitting<'a>(tree: &'a PartsTree, s: &FitSettings) -> Vec<&'a Part> {
    tree.leaves()
        .into_iter()
        .filter(|p| p.kind == PartKind::Piece && !fits_print(p, s))
        .collect()
}

/// The largest (by box volume) leaf piece that does not fit.
fn worst_leaf<'a>(tree: &'a PartsTree, s: &FitSettings) -> Option<&'a Part> {
    not_fitting(tree, s).into_iter().max_by(|a, b| {
        let (va, vb) = (
            a.mesh.bbox().size().element_product(),
            b.mesh.bbox().size().element_product(),
        );
        va.total_cmp(&vb)
    })
}

fn state_of(project: Project, tree: PartsTree, s: &FitSettings) -> State {
    let usable = s.usable_mm();
    let mut parts = 0;
    let mut complete = true;
    for p in tree.leaves() {
        if p.kind != PartKind::Piece {
            parts += 1;
            continue;
        }
        if fits_print(p, s) {
            parts += 1;
        } else {
            complete = false;
            parts += parts_estimate(&p.mesh, usable).max(2);
        }
    }
    let dowels = tree
        .cuts
        .iter()
        .filter(|(_, o)| o.info.connector.kind == ConnectorKind::Dowel)
        .count();
    let area_mm2 = tree.cuts.iter().map(|(_, o)| o.info.face_area_mm2).sum();
    State {
        project,
        tree,
        score: Score {
            parts,
            dowels,
            area_mm2,
        },
        complete,
    }
}

/// A section to try, with its screening score.
struct Candidate {
    section: Section,
    estimate: usize,
    area_mm2: f64,
}

/// The sections proposed through `part`, best screened first (see the module docs).
fn candidates(part: &Part, tol: &Tolerances, usable: DVec3, necks: bool) -> Result<Vec<Candidate>> {
    let mesh = &*part.mesh;
    let volume = mesh.signed_volume().abs();
    // Every proposal and its screening runs on all cores; each list is collected in the
    // order proposed, so the search stays deterministic.
    let mut sections: Vec<Section> = Vec::new();
    // Necks: the click placement under rays at the centre.
    let bvh = Bvh::build(mesh);
    let bbox = mesh.bbox();
    let c = bbox.center();
    let reach = bbox.diagonal().max(1.0);
    let rays = if necks { &DIRECTIONS[..] } else { &[] };
    let dirs: Vec<DVec3> = rays
        .iter()
        .flat_map(|d| {
            let d = DVec3::from_array(*d).normalize();
            [d, -d]
        })
        .collect();
    let found: Vec<Option<Section>> = dirs
        .par_iter()
        .map(|&d| {
            let hit = bvh.ray_cast(mesh, c - d * reach, d, 0.0)?;
            place::thinnest_section(mesh, &bvh, hit.point, d, tol)
                .ok()
                .map(|p| p.section)
        })
        .collect();
    sections.extend(found.into_iter().flatten());
    // Planes: an end of the part as long as a side of the usable volume.
    let mut lengths = usable.to_array();
    lengths.sort_by(|a, b| b.total_cmp(a));
    let planes: Vec<(DVec3, DVec3)> = DIRECTIONS
        .iter()
        .flat_map(|d| {
            let d = DVec3::from_array(*d).normalize();
            let (lo, hi) = mesh
                .positions
                .iter()
                .map(|p| p.dot(d))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), h| {
                    (a.min(h), b.max(h))
                });
            lengths
                .iter()
                // A hair inside the length, so the end piece fits after rounding.
                .map(|&len| len * 0.995)
                .filter(move |&len| len < hi - lo)
                .flat_map(move |len| [(hi - len, d), (lo + len, -d)])
                .map(move |(at, n)| (c + d * (at - c.dot(d)), n))
                .collect::<Vec<_>>()
        })
        .collect();
    let per_plane: Vec<Vec<Section>> = planes
        .par_iter()
        .map(|&(o, n)| {
            let Ok(s) = Section::new(o, n, 0.0) else {
                return Vec::new();
            };
            let Ok(contour) = contour::compute(mesh, &s, tol) else {
                return Vec::new();
            };
            (0..contour.regions.len())
                .filter_map(|r| region_section(&contour, r, n, tol))
                .collect()
        })
        .collect();
    sections.extend(per_plane.into_iter().flatten());
    // Screening: the exact cut alone, both pieces' estimates.
    let screened: Vec<Option<Candidate>> = sections
        .par_iter()
        .map(|section| {
            let contour = contour::compute(mesh, section, tol).ok()?;
            let region = contour.pick_region(section).ok()?;
            let pieces = cut::exact_cut(mesh, &contour, region).ok()?;
            let (v1, v2) = (pieces.m1.signed_volume(), pieces.m2.signed_volume());
            if v1.min(v2) < SLIVER_FRACTION * volume {
                return None;
            }
            Some(Candidate {
                section: *section,
                estimate: parts_estimate(&pieces.m1, usable) + parts_estimate(&pieces.m2, usable),
                area_mm2: pieces.cap_area_mm2,
            })
        })
        .collect();
    let out: Vec<Candidate> = screened.into_iter().flatten().collect();
    // Best first; ties by the order proposed (necks before planes).
    let mut idx: Vec<usize> = (0..out.len()).collect();
    idx.sort_by(|&a, &b| {
        let (x, y) = (&out[a], &out[b]);
        x.estimate
            .cmp(&y.estimate)
            .then(x.area_mm2.total_cmp(&y.area_mm2))
            .then(a.cmp(&b))
    });
    // Drop near-duplicates (the same region from several rays).
    let mut kept: Vec<Candidate> = Vec::new();
    let mut slots: Vec<Option<Candidate>> = out.into_iter().map(Some).collect();
    for i in idx {
        let Some(c) = slots[i].take() else { continue };
        let dup = kept.iter().any(|k| {
            (k.section.center_mm - c.section.center_mm).length() < 1.0
                && k.section.normal.dot(c.section.normal) > 0.999
        });
        if !dup {
            kept.push(c);
        }
    }
    Ok(kept)
}

/// A section picking region `r` of `contour` (normal `n`): centred on the region's pole of
/// inaccessibility, the brush inside the region.
fn region_section(contour: &Contour, r: usize, n: DVec3, tol: &Tolerances) -> Option<Section> {
    let poly = pipeline::region_polygon(contour, r);
    let c = center::inscribed_center(&poly, tol.inscribed_precision_rel).ok()?;
    let o = contour.frame.to_3d(c.point);
    Section::new(o, n, 0.5 * c.radius_mm).ok()
}

/// The state `st` with `section` cut through `part`, cut for real; `Err` says why the cut
/// was dropped.
fn try_cut(
    st: &State,
    part: &Part,
    section: &Section,
    s: &FitSettings,
    evaluator: &mut Evaluator,
    source: &Arc<Mesh>,
    key: crate::mesh::MeshKey,
) -> std::result::Result<State, String> {
    let mut params = s.template;
    params.section = *section;
    let params = limits::cut_params(params).map_err(|e| e.to_string())?;
    let mut project = st.project.clone();
    let id = CutId(project.next_cut_id.max(1));
    project.next_cut_id = id.0 + 1;
    project.cuts.push(Cut {
        id,
        target: part.id,
        params,
    });
    let tree = evaluator
        .evaluate(&project, source, key)
        .map_err(|e| e.to_string())?;
    let out = tree
        .cut(id)
        .ok_or_else(|| "internal: the cut made no output".to_string())?;
    if let Some(c) = out.info.collision.as_ref().filter(|c| c.collides) {
        return Err(format!("the piece collides while screwed out ({c})"));
    }
    let [v1, v2] = out.info.volume_split_mm3;
    if v1.min(v2) < SLIVER_FRACTION * (v1 + v2) {
        return Err("it leaves a sliver".into());
    }
    Ok(state_of(project, tree, s))
}
