//! "Split to fit": plans the ordinary cuts that split a model into parts that each fit the
//! build volume in their print orientation, every cut carrying a connector and screwing out
//! freely.
//!
//! # The search
//!
//! A state is a cut list (a [`Project`]'s `cuts`), evaluated by the same [`Evaluator`] the
//! document uses (with draft connectors, see below). From
//! each state the planner takes its largest part that does not fit and proposes sections
//! through it:
//!
//! - **necks**: the click placement's thinnest section ([`place::thinnest_section`]) under
//!   rays aimed at the part's centre from [`DIRECTIONS`] and their opposites — the limbs
//!   and necks a person would cut first;
//! - **planes**: for each of the [`DIRECTIONS`], the planes that leave an end of the part
//!   as long as each side of the build volume (so that end can fit), and the plane
//!   through the middle where the part is longer than a side; every region of the
//!   section a candidate (Chopper's plane set, Luo et al. 2012, cut to the offsets that
//!   matter for fitting).
//!
//! The search runs on connectors of [`Detail::Draft`]: each bolt, pin or stud a 12-gon
//! cylinder around it and each hole one inside it, so a part carrying many connectors stays
//! near its model's triangle count (a printed M30 thread adds some 40 000 triangles) and a
//! draft part is never smaller where it is solid — its fit and screwing checks are never
//! more lenient than the printed part's. The plan it finds is then evaluated at print
//! detail, exactly as applying it will be, and its counts come from that evaluation. What
//! the draft leaves out is the helix: a cut across an earlier thread can catch on it at
//! print detail. Such a cut is banned and the draft search runs again (up to
//! [`DRAFT_RETRIES`] times), and only then does the search run on printed connectors. To
//! keep that rare, sections through an earlier bolt or hole (a [`Keepout`]) rank after the
//! equally good ones clear of them; a person would not saw through a bolt either.
//! Candidates are remembered by their part's content, which beam states and depths share.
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
//! # A portfolio of two searches
//!
//! [`plan`] runs the search twice, side by side on the cores: with necks and planes, and
//! with planes alone (the Chopper-style search), and keeps the better plan (complete, then
//! fewer parts, fewer dowels, less cut area; a tie goes to the necks). The necks steer the
//! greedy beam to the cuts a person makes first, which usually gives the better plan, but
//! not always: the 300 mm bear into 180³ took 5 parts with necks and 4 with planes alone.
//! [`Plan::found_by`] says which search won.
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

use std::collections::HashMap;
use std::sync::Arc;

use glam::DVec3;
use rayon::prelude::*;

use crate::center;
use crate::connector::ConnectorKind;
use crate::connector::Detail;
use crate::contour::{self, Contour, Section};
use crate::cut;
use crate::document::{Cut, Evaluator, PrinterSettings, Project};
use crate::error::{Error, Result};
use crate::export;
use crate::ids::{CutId, PartId};
use crate::limits;
use crate::mesh::bvh::Bvh;
use crate::mesh::{Mesh, MeshKey};
use crate::pipeline::{self, CutParams};
use crate::place;
use crate::progress::Progress;
use crate::tolerance::Tolerances;
use crate::tree::{FaceFeature, Part, PartKind, PartsTree};

/// States kept at each depth of the search.
pub const BEAM: usize = 3;
/// Candidates per state cut for real (connector and collision check) after the exact-cut
/// screening.
pub const FULL_EVALUATIONS: usize = 6;
/// A piece under this fraction of its part's volume is a sliver: such cuts are dropped.
pub const SLIVER_FRACTION: f64 = 0.005;
/// The margin a part keeps from the build volume's walls by default, mm.
pub const DEFAULT_MARGIN_MM: f64 = 1.0;
/// The least part limit of a plan given none ([`automatic_max_parts`]).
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
    /// The most parts the plan may have (the search stops there); `None`: the model's
    /// [`automatic_max_parts`].
    pub max_parts: Option<usize>,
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
            max_parts: None,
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
    /// Why the plan found on draft connectors did not hold at print detail, when it did
    /// not and the search ran again on printed ones (see the module docs).
    pub searched_at_print_detail: Option<String>,
    /// Which search of the portfolio found it.
    pub found_by: Search,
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

/// The part limit of a plan given none: twice [`parts_estimate`] of the model against the
/// usable volume, at least [`DEFAULT_MAX_PARTS`], at most the most [`limits::FIT_MAX_PARTS`]
/// allows. A 600 mm figure into a 180 mm cube has a box estimate of 30–40 parts; a fixed
/// limit of 24 stopped such plans short.
pub fn automatic_max_parts(model: &Mesh, usable: DVec3) -> usize {
    (2 * parts_estimate(model, usable)).clamp(DEFAULT_MAX_PARTS, *limits::FIT_MAX_PARTS.end())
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
    if !settings.necks {
        return plan_one(project, source, settings, progress, Report::Progress);
    }
    // A portfolio of two searches, run side by side: necks and planes, and planes alone.
    // The necks steer the greedy beam to the cuts a person makes first, which is usually
    // the better plan; where it is not (the 300 mm bear into 180³: 5 parts with necks, 4
    // with planes alone), the planes-only plan wins. Only the first reports progress;
    // both stop on cancel.
    let planes = FitSettings {
        necks: false,
        ..*settings
    };
    let (with_necks, planes_only) = rayon::join(
        || plan_one(project, source, settings, progress, Report::Progress),
        || plan_one(project, source, &planes, progress, Report::CancelOnly),
    );
    // A cancel stops both; an error in one search leaves the other's plan.
    let cancelled = |r: &Result<Plan>| matches!(r, Err(Error::Cancelled));
    if cancelled(&with_necks) || cancelled(&planes_only) {
        return Err(Error::Cancelled);
    }
    let (mut a, b) = match (with_necks, planes_only) {
        (Ok(a), Ok(b)) => (a, b),
        (Ok(p), Err(_)) => return Ok(p),
        (Err(_), Ok(p)) => return Ok(p),
        (Err(e), Err(_)) => return Err(e),
    };
    let (screened, evaluated) = (a.screened + b.screened, a.evaluated + b.evaluated);
    if better(&b, &a) {
        a = b;
    }
    a.screened = screened;
    a.evaluated = evaluated;
    Ok(a)
}

/// Which search of [`plan`]'s portfolio found a plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Search {
    /// Necks and planes (the default).
    NecksAndPlanes,
    /// Plane candidates only (the Chopper-style search).
    PlanesOnly,
}

impl Search {
    /// What a report adds after a plan's summary: nothing for the default search.
    pub fn summary_suffix(self) -> &'static str {
        match self {
            Search::NecksAndPlanes => "",
            Search::PlanesOnly => " (found by the planes-only search)",
        }
    }
}

/// Whether a search reports its progress or only checks for cancel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Report {
    Progress,
    CancelOnly,
}

/// True when plan `a` is strictly better than `b`: complete before incomplete; of two
/// incomplete plans, the one with fewer parts left that do not fit (one that stopped early
/// has fewer parts, but more of them too big); then fewer parts, fewer dowels, less cut
/// area.
fn better(a: &Plan, b: &Plan) -> bool {
    let unfit = |p: &Plan| if p.complete { 0 } else { p.unmet.len() };
    let key = |p: &Plan| (!p.complete, unfit(p), p.parts, p.dowels);
    match key(a).cmp(&key(b)) {
        std::cmp::Ordering::Less => true,
        std::cmp::Ordering::Greater => false,
        std::cmp::Ordering::Equal => a.cut_area_mm2 < b.cut_area_mm2,
    }
}

/// One search of the portfolio: on draft connectors, then checked at print detail.
fn plan_one(
    project: &Project,
    source: &Arc<Mesh>,
    settings: &FitSettings,
    progress: &Progress,
    report: Report,
) -> Result<Plan> {
    // Search on draft connectors, then evaluate the plan as it will be applied. Where a
    // cut does not hold at print detail (it crosses an earlier thread, whose helix the
    // draft leaves out), the cuts before it are kept, it is banned, and the draft search
    // goes on from there.
    let mut kept: Vec<PlannedCut> = Vec::new();
    let mut banned: Vec<Section> = Vec::new();
    let (mut screened, mut evaluated) = (0, 0);
    let mut why = String::new();
    let found_by = if settings.necks {
        Search::NecksAndPlanes
    } else {
        Search::PlanesOnly
    };
    for _ in 0..=DRAFT_RETRIES {
        let mut start = project.clone();
        for c in &kept {
            push_cut(&mut start, c);
        }
        let mut draft = search(
            &start,
            source,
            settings,
            progress,
            report,
            Detail::Draft,
            &banned,
        )?;
        screened += draft.screened;
        evaluated += draft.evaluated;
        draft.screened = screened;
        draft.evaluated = evaluated;
        draft.cuts = kept.iter().cloned().chain(draft.cuts).collect();
        match at_print_detail(project, source, settings, &draft)? {
            Ok(mut plan) => {
                plan.found_by = found_by;
                return Ok(plan);
            }
            Err((w, failed)) => {
                why = w;
                let Some(k) = failed else { break };
                banned.push(draft.cuts[k].params.section);
                draft.cuts.truncate(k);
                kept = draft.cuts;
            }
        }
    }
    // Still no draft plan holds: search on the printed connectors.
    let mut plan = search(
        project,
        source,
        settings,
        progress,
        report,
        Detail::Print,
        &[],
    )?;
    plan.searched_at_print_detail = Some(why);
    plan.found_by = found_by;
    Ok(plan)
}

/// Appends `c` to `project` as a cut with the next id.
fn push_cut(project: &mut Project, c: &PlannedCut) -> CutId {
    let id = CutId(project.next_cut_id.max(1));
    project.next_cut_id = id.0 + 1;
    project.cuts.push(Cut {
        id,
        target: c.target,
        params: c.params,
    });
    id
}

/// Draft searches run again, each from the cuts that held and with one more cut banned,
/// before the planner searches on printed connectors.
pub const DRAFT_RETRIES: usize = 12;

/// True when `a` and `b` are the same section for the planner (1 mm, 0.999 in cosine).
fn same_section(a: &Section, b: &Section) -> bool {
    (a.center_mm - b.center_mm).length() < 1.0 && a.normal.dot(b.normal) > 0.999
}

/// The draft plan `draft` evaluated at print detail, as applying it makes it; `Err` says
/// why it does not hold, with the index in `draft.cuts` of the cut to blame where there is
/// one: one of its cuts then fails, collides or leaves a sliver, or a complete draft plan
/// no longer fits.
fn at_print_detail(
    project: &Project,
    source: &Arc<Mesh>,
    settings: &FitSettings,
    draft: &Plan,
) -> Result<std::result::Result<Plan, (String, Option<usize>)>> {
    let mut p = project.clone();
    p.printer.build_volume_mm = settings.build_volume_mm;
    let existing = p.cuts.len();
    for c in &draft.cuts {
        push_cut(&mut p, c);
    }
    let mut evaluator = Evaluator::default();
    // Cut by cut (each evaluation reuses the cached cuts before it), so a cut that fails
    // at print detail is known.
    let mut prefix = p.clone();
    let mut tree = None;
    for k in existing..p.cuts.len() {
        prefix.cuts = p.cuts[..=k].to_vec();
        match evaluator.evaluate(&prefix, source, source.key()) {
            Ok(t) => tree = Some(t),
            Err(Error::Cancelled) => return Err(Error::Cancelled),
            Err(e) => return Ok(Err((e.to_string(), Some(k - existing)))),
        }
    }
    let tree = match tree {
        Some(t) => t,
        None => evaluator.evaluate(&p, source, source.key())?,
    };
    for (id, out) in &tree.cuts {
        if !p.cuts[existing..].iter().any(|c| c.id == *id) {
            continue;
        }
        let [v1, v2] = out.info.volume_split_mm3;
        let at = p.cuts[existing..].iter().position(|c| c.id == *id);
        if let Some(c) = out.info.collision.as_ref().filter(|c| c.collides) {
            return Ok(Err((
                format!("cut {id} collides when screwed out ({c})"),
                at,
            )));
        }
        if v1.min(v2) < SLIVER_FRACTION * (v1 + v2) {
            return Ok(Err((format!("cut {id} leaves a sliver"), at)));
        }
    }
    let st = state_of(p, tree, settings);
    if draft.complete && !st.complete {
        let unfit = not_fitting(&st.tree, settings);
        let names: Vec<String> = unfit.iter().map(|p| p.id.to_string()).collect();
        // The cut that made the first of them is to blame.
        let at = unfit
            .first()
            .and_then(|u| u.id.cut())
            .and_then(|id| st.project.cuts[existing..].iter().position(|c| c.id == id));
        return Ok(Err((
            format!("part {} no longer fits", names.join(", ")),
            at,
        )));
    }
    Ok(Ok(finish(
        &st,
        existing,
        draft.lower_bound,
        draft.unmet.clone(),
        draft.screened,
        draft.evaluated,
    )))
}

/// The beam search of [`plan`], its cuts' connectors made at `detail`.
fn search(
    project: &Project,
    source: &Arc<Mesh>,
    settings: &FitSettings,
    progress: &Progress,
    report: Report,
    detail: Detail,
    banned: &[Section],
) -> Result<Plan> {
    let tol = Tolerances::default();
    let mut evaluator = Evaluator::default().with_detail(detail);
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
    // Candidates by the part's content: beam states and depths share most parts.
    let mut proposed: HashMap<MeshKey, Arc<Vec<Candidate>>> = HashMap::new();
    let max_parts = settings
        .max_parts
        .unwrap_or_else(|| automatic_max_parts(source, usable));
    let max_cuts = max_parts.saturating_sub(1);
    if report == Report::Progress {
        progress.begin(max_cuts as u32);
    }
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
            let cands = match proposed.get(&part.key) {
                Some(c) => c.clone(),
                None => {
                    let keep = keepouts(&st.tree, part);
                    let c = Arc::new(candidates(part, &keep, &tol, usable, settings.necks)?);
                    screened += c.len();
                    proposed.insert(part.key, c.clone());
                    c
                }
            };
            let mut made = 0;
            let mut why: Option<String> = None;
            // The best screened candidates, until FULL_EVALUATIONS of them work.
            let allowed = cands
                .iter()
                .filter(|c| !banned.iter().any(|b| same_section(b, &c.section)));
            for c in allowed.take(3 * FULL_EVALUATIONS) {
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
                    if !o.collision_free
                        || o.section == c.section
                        || banned.iter().any(|b| same_section(b, &o.section))
                    {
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
                if cands.is_empty() {
                    why = Some(
                        "every section proposed misses it, does not separate it or leaves a sliver"
                            .into(),
                    );
                }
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
        if report == Report::Progress {
            progress.advance(1);
        }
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
                    p.id, s.x, s.y, s.z, max_parts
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
    if let Some(n) = s.max_parts {
        limits::fit_max_parts(n)?;
    }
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
        searched_at_print_detail: None,
        found_by: Search::NecksAndPlanes,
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

/// The space an earlier cut's bolt or hole takes in the part that carries it: a cylinder
/// from `from_mm` to `to_mm`. Among sections screened as equally good (the same parts
/// estimate), those clear of every keepout come first: a person would not saw through a
/// bolt or a threaded hole, and the draft connector leaves out the helix such a cut meets,
/// so the cut may not hold at print detail. A hard rule (never through one, or only where
/// nothing else works) made the 600 mm bear need 42–60 parts into 180³ where this needs 37.
struct Keepout {
    from_mm: DVec3,
    to_mm: DVec3,
    radius_mm: f64,
}

/// Room kept round an earlier bolt, mm.
const KEEPOUT_ROOM_MM: f64 = 1.0;

/// Points along a keepout's axis tested against a cut face.
const KEEPOUT_SAMPLES: usize = 32;

impl Keepout {
    /// True when the cut face of region `region` of `contour` passes through the cylinder:
    /// a point of its axis within the cylinder's reach of the plane lies over the face, or
    /// within the radius of its outline.
    fn crosses(&self, contour: &Contour, region: usize) -> bool {
        let f = &contour.frame;
        let (a, b) = (f.height(self.from_mm), f.height(self.to_mm));
        let axis = self.to_mm - self.from_mm;
        let len = axis.length();
        let tilt = axis.normalize_or_zero().dot(f.n).abs();
        let across = self.radius_mm * (1.0 - tilt * tilt).max(0.0).sqrt();
        if !(a.min(b) - across < 0.0 && 0.0 < a.max(b) + across) {
            return false;
        }
        // Samples close enough that one lies in the band |h| ≤ across wherever the axis
        // crosses it.
        let band = across + 0.5 * len * tilt / KEEPOUT_SAMPLES as f64;
        let poly = pipeline::region_polygon(contour, region);
        (0..=KEEPOUT_SAMPLES).any(|i| {
            let p = self.from_mm + axis * (i as f64 / KEEPOUT_SAMPLES as f64);
            f.height(p).abs() <= band && poly.signed_distance(f.to_2d(p)) > -self.radius_mm
        })
    }
}

/// The bolts, pins and holes that `part` carries on its cut faces.
fn keepouts(tree: &PartsTree, part: &Part) -> Vec<Keepout> {
    part.faces
        .iter()
        .filter_map(|f| Some((f.feature, tree.cut(f.cut_id)?)))
        .map(|(feature, out)| {
            let c = &out.info.connector;
            let (reach, radius) = match feature {
                FaceFeature::Bolt | FaceFeature::Pin => (c.length_mm, c.nominal_diameter_mm / 2.0),
                // The hole's end reaches the tip gap (1 mm) and its radius past the bolt;
                // its countersink is 0.5 mm wider.
                FaceFeature::ThreadedHole | FaceFeature::PinHole => {
                    let r = c.nominal_diameter_mm / 2.0 + c.clearance_mm + 0.5;
                    (c.length_mm + 1.0 + r, r)
                }
            };
            // A stud's holes go both ways from its faces.
            let back = if c.kind == ConnectorKind::Stud {
                reach
            } else {
                0.0
            };
            Keepout {
                from_mm: c.origin_mm - c.direction * (back + KEEPOUT_ROOM_MM),
                to_mm: c.origin_mm + c.direction * (reach + KEEPOUT_ROOM_MM),
                radius_mm: radius + KEEPOUT_ROOM_MM,
            }
        })
        .collect()
}

/// A section to try, with its screening score.
struct Candidate {
    section: Section,
    estimate: usize,
    area_mm2: f64,
    /// It passes through an earlier bolt or hole ([`Keepout`]): ranked after the sections
    /// with the same estimate that do not.
    through_connector: bool,
}

/// The sections proposed through `part`, best screened first (see the module docs).
fn candidates(
    part: &Part,
    keepouts: &[Keepout],
    tol: &Tolerances,
    usable: DVec3,
    necks: bool,
) -> Result<Vec<Candidate>> {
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
            // The middle too, where the part is longer than a side: two halves, no sliver
            // (a part a few mm too long has only slivers at the ends).
            let middle = (hi - lo > lengths[2]).then_some((0.5 * (lo + hi), d));
            lengths
                .iter()
                // A hair inside the length, so the end piece fits after rounding.
                .map(|&len| len * 0.995)
                .filter(move |&len| len < hi - lo)
                .flat_map(move |len| [(hi - len, d), (lo + len, -d)])
                .chain(middle)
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
            let through_connector = keepouts.iter().any(|k| k.crosses(&contour, region));
            let pieces = cut::exact_cut(mesh, &contour, region).ok()?;
            let (v1, v2) = (pieces.m1.signed_volume(), pieces.m2.signed_volume());
            if v1.min(v2) < SLIVER_FRACTION * volume {
                return None;
            }
            Some(Candidate {
                section: *section,
                estimate: parts_estimate(&pieces.m1, usable) + parts_estimate(&pieces.m2, usable),
                area_mm2: pieces.cap_area_mm2,
                through_connector,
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
            .then(x.through_connector.cmp(&y.through_connector))
            .then(x.area_mm2.total_cmp(&y.area_mm2))
            .then(a.cmp(&b))
    });
    // Drop near-duplicates (the same region from several rays).
    let mut kept: Vec<Candidate> = Vec::new();
    let mut slots: Vec<Option<Candidate>> = out.into_iter().map(Some).collect();
    for i in idx {
        let Some(c) = slots[i].take() else { continue };
        let dup = kept.iter().any(|k| same_section(&k.section, &c.section));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::repair::clean::tests::cube;

    #[test]
    fn the_automatic_part_limit_grows_with_the_model() {
        let usable = DVec3::splat(178.0);
        // 100 mm: fits whole, the least limit.
        assert_eq!(automatic_max_parts(&cube(DVec3::ZERO, 100.0), usable), 24);
        // 600 mm: 4 × 4 × 4 blocks, twice that.
        assert_eq!(parts_estimate(&cube(DVec3::ZERO, 600.0), usable), 64);
        assert_eq!(automatic_max_parts(&cube(DVec3::ZERO, 600.0), usable), 128);
        // 2 m: capped at the most any plan may have.
        assert_eq!(
            automatic_max_parts(&cube(DVec3::ZERO, 2000.0), usable),
            *limits::FIT_MAX_PARTS.end()
        );
    }

    #[test]
    fn a_keepout_is_crossed_only_where_the_cut_face_meets_it() {
        // Two 100 mm cubes side by side 50 mm apart: one plane, two regions.
        let mut m = cube(DVec3::ZERO, 100.0);
        let other = cube(DVec3::new(150.0, 0.0, 0.0), 100.0);
        let base = m.positions.len() as u32;
        m.positions.extend(other.positions);
        m.triangles
            .extend(other.triangles.iter().map(|t| t.map(|v| v + base)));
        let tol = Tolerances::default();
        let section = Section::new(DVec3::new(50.0, 50.0, 50.0), DVec3::Z, 10.0).unwrap();
        let contour = contour::compute(&m, &section, &tol).unwrap();
        let region = contour.pick_region(&section).unwrap();
        // A bolt along +x in the first cube, at z = 50: the plane z = 50 runs along it.
        let bolt = |at: DVec3, dir: DVec3| Keepout {
            from_mm: at,
            to_mm: at + dir * 20.0,
            radius_mm: 6.0,
        };
        assert!(bolt(DVec3::new(20.0, 50.0, 50.0), DVec3::X).crosses(&contour, region));
        // Across the plane, in the first cube.
        assert!(bolt(DVec3::new(50.0, 50.0, 40.0), DVec3::Z).crosses(&contour, region));
        // Wholly above or below the plane: clear.
        assert!(!bolt(DVec3::new(50.0, 50.0, 60.0), DVec3::Z).crosses(&contour, region));
        assert!(!bolt(DVec3::new(20.0, 50.0, 30.0), DVec3::X).crosses(&contour, region));
        // Across the plane in the other cube: another region, clear of this cut face.
        assert!(!bolt(DVec3::new(200.0, 50.0, 40.0), DVec3::Z).crosses(&contour, region));
        // Just outside the face but within its radius of the outline: crossed.
        assert!(bolt(DVec3::new(104.0, 50.0, 40.0), DVec3::Z).crosses(&contour, region));
    }
}
