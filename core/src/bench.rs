//! The stage benchmark behind `screwsplit bench` and the criterion benches: every stage of
//! one cut, by the paper's method and by ours, timed as the median of N runs, beside the
//! paper's Table 1 (i7-6700K).
//!
//! Stages (paper's name → what runs here):
//! - section placement (SP) → `place::thinnest_section` for a click on the limb's side;
//! - bounding box generation (BBG) → signed distance + tri-value field + flood + V;
//! - Boolean segmentation (BS) → M ∩ V and M − V; ours: contour + exact cut;
//! - swept volume + rotation collision (SR) → `collision` swept; ours: revolve;
//! - bolt placement (BP) → `connector::build` (sizing, exact wall proof, the connector by
//!   construction), beside the same connector joined by Booleans (M1 ∪ B, M2 − H) in the
//!   same run;
//! - a whole threaded cut (contour, centre, split, connector; collision off);
//! - split to fit ([`bench_fit`]): the planner, and its planes-only (Chopper-style)
//!   baseline, per model and printer.

use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::boolean::{BoolOp, BooleanEngine, ManifoldEngine};
use crate::center;
use crate::collision::{self, CollisionMethod, Motion};
use crate::connector::{self, ConnectorSpec};
use crate::contour::{self, Section};
use crate::cut;
use crate::error::Result;
use crate::mesh::bvh::Bvh;
use crate::mesh::Mesh;
use crate::paper;
use crate::pipeline::region_polygon;
use crate::place;
use crate::sdf::SignedDistance;
use crate::tolerance::Tolerances;

/// The paper's Table 1 range for a stage, seconds (min, max over its six cuts).
pub fn paper_table1_s(stage: Stage) -> Option<(f64, f64)> {
    match stage {
        Stage::SectionPlacement => Some((0.172, 0.213)),
        Stage::BoundingVolume => Some((2.368, 3.023)),
        Stage::BooleanSegmentation => Some((2.532, 3.555)),
        Stage::SweptCollision => Some((8.207, 18.376)),
        Stage::BoltPlacement => Some((1.447, 2.368)),
        Stage::ExactCut
        | Stage::RevolveCheck
        | Stage::LivePreview
        | Stage::LivePreviewDrag
        | Stage::BoltPlacementBoolean
        | Stage::ThreadedCut => None,
    }
}

/// One timed stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Click → section (ours; the paper's SP is a hand placement).
    SectionPlacement,
    /// The paper's bounding volume V (BBG).
    BoundingVolume,
    /// The paper's two Booleans (BS).
    BooleanSegmentation,
    /// Our exact cut (contour + split + caps), the counterpart of BBG + BS.
    ExactCut,
    /// The paper's swept volume + collision (SR).
    SweptCollision,
    /// Our revolve check, the counterpart of SR.
    RevolveCheck,
    /// Bolt and nut (BP), by construction.
    BoltPlacement,
    /// The same bolt and nut joined by Booleans (the reference the construction replaced).
    BoltPlacementBoolean,
    /// A whole threaded cut: contour, centre, exact split, connector (collision off).
    ThreadedCut,
    /// The live preview of a section at rest: contour, centre, exact split, connector
    /// sizing with its wall proof, revolve verdict at the cut's own resolution (SPEC §7:
    /// under 50 ms at 100k triangles).
    LivePreview,
    /// What the editor recomputes per drag step: the same, with the revolve check on a
    /// quarter of the lines ([`crate::pipeline::PreviewDetail::Drag`]).
    LivePreviewDrag,
}

impl Stage {
    /// Every stage, in pipeline order.
    pub const ALL: [Stage; 11] = [
        Stage::SectionPlacement,
        Stage::BoundingVolume,
        Stage::BooleanSegmentation,
        Stage::ExactCut,
        Stage::SweptCollision,
        Stage::RevolveCheck,
        Stage::BoltPlacement,
        Stage::BoltPlacementBoolean,
        Stage::ThreadedCut,
        Stage::LivePreview,
        Stage::LivePreviewDrag,
    ];
    /// A short label.
    pub fn label(self) -> &'static str {
        match self {
            Stage::SectionPlacement => "section placement",
            Stage::BoundingVolume => "bounding volume (paper)",
            Stage::BooleanSegmentation => "Boolean segmentation (paper)",
            Stage::ExactCut => "exact cut (ours)",
            Stage::SweptCollision => "swept volume + collision (paper)",
            Stage::RevolveCheck => "revolve collision check (ours)",
            Stage::BoltPlacement => "bolt placement (construction)",
            Stage::BoltPlacementBoolean => "bolt placement (Booleans)",
            Stage::ThreadedCut => "threaded cut, collision off",
            Stage::LivePreview => "live preview, at rest (ours)",
            Stage::LivePreviewDrag => "live preview, dragging (ours)",
        }
    }
}

/// The timings of one stage on one model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageResult {
    /// Which stage.
    pub stage: Stage,
    /// Median over the runs, ms.
    pub median_ms: f64,
    /// Every run, ms.
    pub runs_ms: Vec<f64>,
    /// The paper's Table 1 range, s.
    pub paper_s: Option<(f64, f64)>,
}

/// The benchmark of one model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelBench {
    /// The model's name.
    pub model: String,
    /// Its triangles.
    pub triangles: usize,
    /// The section cut.
    pub section: Section,
    /// Every stage.
    pub stages: Vec<StageResult>,
    /// Paper method, BBG + BS + SR + BP, ms (medians).
    pub paper_pipeline_ms: f64,
    /// Ours, exact cut + revolve + BP, ms (medians).
    pub our_pipeline_ms: f64,
    /// The paper's Table 1 BBG + BS + SR + BP at its fastest, s, over ours here.
    pub speedup_vs_table1: f64,
    /// (BBG + BS) / exact cut, both measured here.
    pub exact_vs_paper_segmentation: f64,
    /// Did the two methods' pieces agree: relative volume difference of M1.
    pub m1_volume_rel_diff: f64,
    /// Bolt placement by Booleans over by construction, both measured here.
    pub construction_vs_boolean: f64,
    /// Did the construction and the Booleans agree: largest relative volume difference of
    /// the two parts.
    pub connector_volume_rel_diff: f64,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Runs `f` `runs` times (at least once): the times in ms and the last result.
fn time<T>(runs: usize, mut f: impl FnMut() -> Result<T>) -> Result<(Vec<f64>, T)> {
    let mut once = || -> Result<(f64, T)> {
        let t = Instant::now();
        let v = f()?;
        Ok((t.elapsed().as_secs_f64() * 1e3, v))
    };
    let (ms, mut last) = once()?;
    let mut out = vec![ms];
    for _ in 1..runs {
        let (ms, v) = once()?;
        out.push(ms);
        last = v;
    }
    Ok((out, last))
}

/// Benchmarks every stage on `mesh` (closed, oriented) cut at `section`, `runs` times
/// each. `voxels`: the paper method's resolution.
pub fn bench_model(
    name: &str,
    mesh: &Mesh,
    section: Section,
    runs: usize,
    voxels: usize,
) -> Result<ModelBench> {
    let tol = Tolerances::default();
    let engine = ManifoldEngine::default();
    let mut stages = Vec::new();
    let mut push = |stage: Stage, runs_ms: Vec<f64>| {
        let median_ms = median(&mut runs_ms.clone());
        stages.push(StageResult {
            stage,
            median_ms,
            runs_ms,
            paper_s: paper_table1_s(stage),
        });
        median_ms
    };
    // A click on the limb's side, through the section's centre.
    let bvh = Bvh::build(mesh);
    let f = section.frame();
    let far = mesh.bbox().diagonal();
    let origin = section.center_mm + f.u * far;
    let hit = bvh
        .ray_cast(mesh, origin, -f.u, 0.0)
        .map(|h| h.point)
        .unwrap_or(section.center_mm);
    let (t, _) = time(runs, || {
        place::thinnest_section(mesh, &bvh, hit, -f.u, &tol)
    })?;
    push(Stage::SectionPlacement, t);

    let con = contour::compute(mesh, &section, &tol)?;
    let region = con.pick_region(&section)?;
    let poly = region_polygon(&con, region);
    let ins = center::inscribed_center(&poly, tol.inscribed_precision_rel)?;
    let o = con.frame.to_3d(ins.point);

    let (t, bv) = time(runs, || {
        let sdf = SignedDistance::new(mesh);
        let field = paper::voxel_field(&sdf, o, section.normal, voxels)?;
        paper::flood(&field)
    })?;
    let bbg = push(Stage::BoundingVolume, t);
    let (t, (pm1, _pm2)) = time(runs, || {
        Ok((
            engine.apply(mesh, &bv.mesh, BoolOp::Intersection)?,
            engine.apply(mesh, &bv.mesh, BoolOp::Difference)?,
        ))
    })?;
    let bs = push(Stage::BooleanSegmentation, t);
    let (t, pieces) = time(runs, || {
        let c = contour::compute(mesh, &section, &tol)?;
        let r = c.pick_region(&section)?;
        cut::exact_cut(mesh, &c, r)
    })?;
    let ex = push(Stage::ExactCut, t);

    let spec = ConnectorSpec::default();
    let (t, conn) = time(runs, || {
        connector::build(
            &pieces.m1,
            &pieces.m2,
            o,
            section.normal,
            ins.radius_mm,
            &spec,
            &engine,
        )
    })?;
    let (t_bool, conn_bool) = time(runs, || {
        connector::build_by(
            &pieces.m1,
            &pieces.m2,
            o,
            section.normal,
            ins.radius_mm,
            &spec,
            &engine,
            connector::BuiltBy::Boolean,
            crate::connector::Detail::Print,
        )
    })?;
    let connector_volume_rel_diff = [(&conn.m1, &conn_bool.m1), (&conn.m2, &conn_bool.m2)]
        .iter()
        .map(|(a, b)| {
            let (a, b) = (a.signed_volume(), b.signed_volume());
            (a - b).abs() / b.abs().max(1e-300)
        })
        .fold(0.0, f64::max);
    let motion = Motion::of(&conn.report, section.normal);
    let (t_sw, _) = time(runs, || {
        collision::check(
            &pieces.m1,
            &pieces.m2,
            &motion,
            CollisionMethod::Swept,
            &engine,
        )
    })?;
    let sr = push(Stage::SweptCollision, t_sw);
    let (t_rv, _) = time(runs, || {
        collision::check(
            &pieces.m1,
            &pieces.m2,
            &motion,
            CollisionMethod::Revolve,
            &engine,
        )
    })?;
    let rv = push(Stage::RevolveCheck, t_rv);
    let bp = push(Stage::BoltPlacement, t);
    let bp_bool = push(Stage::BoltPlacementBoolean, t_bool);
    let mut threaded = crate::pipeline::CutParams::new(section);
    threaded.collision = CollisionMethod::Off;
    let (t, _) = time(runs, || {
        crate::pipeline::run_cut(mesh, &threaded, &tol, &engine)
    })?;
    push(Stage::ThreadedCut, t);
    let params = crate::pipeline::CutParams::new(section);
    let (t, _) = time(runs, || crate::pipeline::preview_cut(mesh, &params, &tol))?;
    push(Stage::LivePreview, t);
    let (t, _) = time(runs, || {
        crate::pipeline::preview_cut_at(mesh, &params, &tol, crate::pipeline::PreviewDetail::Drag)
    })?;
    push(Stage::LivePreviewDrag, t);

    let paper_ms = bbg + bs + sr + bp;
    let ours_ms = ex + rv + bp;
    let table1_fastest_s = [
        Stage::BoundingVolume,
        Stage::BooleanSegmentation,
        Stage::SweptCollision,
        Stage::BoltPlacement,
    ]
    .iter()
    .filter_map(|s| paper_table1_s(*s))
    .map(|r| r.0)
    .sum::<f64>();
    let v_exact = pieces.m1.signed_volume();
    Ok(ModelBench {
        model: name.to_string(),
        triangles: mesh.triangle_count(),
        section,
        stages,
        paper_pipeline_ms: paper_ms,
        our_pipeline_ms: ours_ms,
        speedup_vs_table1: table1_fastest_s * 1e3 / paper_ms.max(1e-9),
        exact_vs_paper_segmentation: (bbg + bs) / ex.max(1e-9),
        m1_volume_rel_diff: (pm1.signed_volume() - v_exact).abs() / v_exact.abs().max(1e-300),
        construction_vs_boolean: bp_bool / bp.max(1e-9),
        connector_volume_rel_diff,
    })
}

/// Click placement on one model: what a click (or a VR aim ray) costs before the section
/// and its preview are on screen, beside the pre-#9 placement measured in the same run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClickBench {
    /// The model's name.
    pub model: String,
    /// Its triangles.
    pub triangles: usize,
    /// Median ms of the placement (`place::thinnest_section`, BVH built).
    pub placement_ms: f64,
    /// Median ms of a click to its preview (pick + placement + live preview: what the
    /// preview worker answers a click with).
    pub click_to_preview_ms: f64,
    /// Median ms of the full-contour placement (`place::thinnest_section_full`, the
    /// baseline).
    pub baseline_placement_ms: f64,
    /// Median ms to build the BVH (done once per mesh, ahead of the first click).
    pub bvh_ms: f64,
    /// Both placements gave the same section (within 1e-9 mm and 1e-9 in the normal).
    pub same_section: bool,
}

/// Times a click on `mesh` through the side of `section` (as [`bench_model`] clicks).
pub fn bench_click(name: &str, mesh: &Mesh, section: Section, runs: usize) -> Result<ClickBench> {
    let tol = Tolerances::default();
    let (t_bvh, bvh) = time(runs.min(3), || Ok(Bvh::build(mesh)))?;
    let f = section.frame();
    let origin = section.center_mm + f.u * mesh.bbox().diagonal();
    let key = mesh.key();
    let arc = std::sync::Arc::new(mesh.clone());
    let parts = vec![crate::preview::PickPart {
        id: crate::ids::PartId::Root,
        mesh: arc,
        key,
        motion: crate::geom::RigidMotion::IDENTITY,
    }];
    let hit = crate::preview::nearest_hit(origin, -f.u, &parts, |_, _| {
        std::sync::Arc::new(bvh.clone())
    })
    .ok_or_else(|| crate::Error::Section("the benchmark click misses the model".into()))?;
    let (t_new, p_new) = time(runs, || {
        place::thinnest_section(mesh, &bvh, hit.point_mm, hit.dir, &tol)
    })?;
    let (t_old, p_old) = time(runs, || {
        place::thinnest_section_full(mesh, &bvh, hit.point_mm, hit.dir, &tol)
    })?;
    let shared_bvh = std::sync::Arc::new(bvh.clone());
    let (t_click, _) = time(runs, || {
        let h = crate::preview::nearest_hit(origin, -f.u, &parts, |_, _| shared_bvh.clone())
            .ok_or_else(|| crate::Error::Section("missed".into()))?;
        let pl = place::thinnest_section(mesh, &shared_bvh, h.point_mm, h.dir, &tol)?;
        crate::pipeline::preview_cut(mesh, &crate::pipeline::CutParams::new(pl.section), &tol)
    })?;
    let same = (p_new.section.center_mm - p_old.section.center_mm).length() < 1e-9
        && (p_new.section.normal - p_old.section.normal).length() < 1e-9;
    Ok(ClickBench {
        model: name.to_string(),
        triangles: mesh.triangle_count(),
        placement_ms: median(&mut t_new.clone()),
        click_to_preview_ms: median(&mut t_click.clone()),
        baseline_placement_ms: median(&mut t_old.clone()),
        bvh_ms: median(&mut t_bvh.clone()),
        same_section: same,
    })
}

/// The default section of the demo bear (its right arm), mm, for the bear at 300 mm.
pub fn demo_section() -> Section {
    Section {
        center_mm: DVec3::new(85.0, 45.0, 5.0),
        normal: DVec3::X,
        radius_mm: 20.0,
    }
}

/// `screwsplit bench` plans the models up to this many triangles (the planner's target is
/// 30 s for 200k on a 2-core machine).
pub const FIT_BENCH_MAX_TRIANGLES: usize = 200_000;
/// The printers `screwsplit bench` plans for, mm.
pub const FIT_BENCH_PRINTERS: [[f64; 3]; 2] = [[220.0, 220.0, 250.0], [180.0, 180.0, 180.0]];

/// One planner run of [`bench_fit`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitRun {
    /// Planning time, ms (one run: a plan takes seconds).
    pub ms: f64,
    /// Parts of the plan.
    pub parts: usize,
    /// Did every part fit.
    pub complete: bool,
    /// Threaded cuts and dowel cuts.
    pub threads: usize,
    /// Cuts joined by a dowel.
    pub dowels: usize,
    /// Total cut area, mm².
    pub cut_area_mm2: f64,
}

/// Split to fit on one model and printer: ours (necks and planes) and the Chopper-style
/// planes-only beam search, in the same run, beside ⌈model volume / build volume⌉.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitBench {
    /// The model's name.
    pub model: String,
    /// Its triangles.
    pub triangles: usize,
    /// The build volume, mm.
    pub printer_mm: [f64; 3],
    /// ⌈model volume / build volume⌉.
    pub lower_bound: usize,
    /// The planner as `screwsplit fit` runs it.
    pub ours: FitRun,
    /// The same search with plane candidates only.
    pub planes_only: FitRun,
}

/// Plans `project` (on `source`, prepared) for `printer_mm` both ways ([`FitBench`]).
pub fn bench_fit(
    name: &str,
    project: &crate::document::Project,
    source: &std::sync::Arc<Mesh>,
    printer_mm: [f64; 3],
) -> Result<FitBench> {
    use crate::plan::{self, FitSettings};
    let template = crate::pipeline::CutParams::new(Section::new(DVec3::ZERO, DVec3::Z, 1.0)?);
    let mut s = FitSettings::new(&project.printer, template);
    s.build_volume_mm = printer_mm;
    let run = |s: &FitSettings| -> Result<(FitRun, usize)> {
        let t = Instant::now();
        let p = plan::plan(project, source, s, &crate::progress::Progress::new())?;
        Ok((
            FitRun {
                ms: t.elapsed().as_secs_f64() * 1e3,
                parts: p.parts,
                complete: p.complete,
                threads: p.threads,
                dowels: p.dowels,
                cut_area_mm2: p.cut_area_mm2,
            },
            p.lower_bound,
        ))
    };
    let (ours, lower_bound) = run(&s)?;
    s.necks = false;
    let (planes_only, _) = run(&s)?;
    Ok(FitBench {
        model: name.to_string(),
        triangles: source.triangle_count(),
        printer_mm,
        lower_bound,
        ours,
        planes_only,
    })
}
