//! One cut, end to end, as a plain function of data: contour → centre → exact cut →
//! connector. Each stage is timed for the report.

use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::boolean::BooleanEngine;
use crate::center::{self, CenterMethod, PolygonWithHoles};
use crate::collision::{self, CollisionMethod, CollisionReport};
use crate::connector::Detail;
use crate::connector::{self, ConnectorReport, ConnectorSolids, ConnectorSpec};
use crate::contour::{self, Section};
use crate::cut;
use crate::error::{Error, Result};
use crate::mesh::{KeyedMesh, Mesh};
use crate::paper::{self, PaperReport};
use crate::progress::Progress;
use crate::tolerance::Tolerances;

/// How the mesh is split into M1 and M2.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentationMethod {
    /// Our exact topological cut (the default).
    #[default]
    Exact,
    /// The paper's voxel bounding volume V and M1 = M ∩ V, M2 = M − V (`crate::paper`).
    Paper,
}

/// Everything one cut needs besides the mesh.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutParams {
    /// The section.
    pub section: Section,
    /// Which centre carries the bolt.
    #[serde(default)]
    pub center_method: CenterMethod,
    /// How to split.
    #[serde(default)]
    pub method: SegmentationMethod,
    /// The connector.
    #[serde(default)]
    pub connector: ConnectorSpec,
    /// Voxels along the longest side for the paper's method (`None`: the default,
    /// [`crate::paper::DEFAULT_RESOLUTION`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voxel_resolution: Option<usize>,
    /// The screwing collision check run after the cut.
    #[serde(default)]
    pub collision: CollisionMethod,
}

impl CutParams {
    /// A cut at `section` with every other setting at its default (inscribed centre,
    /// exact method, the default connector, the revolve collision check).
    pub fn new(section: Section) -> CutParams {
        CutParams {
            section,
            center_method: CenterMethod::default(),
            method: SegmentationMethod::default(),
            connector: ConnectorSpec::default(),
            voxel_resolution: None,
            collision: CollisionMethod::default(),
        }
    }
}

/// Milliseconds per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Plane/mesh intersection, loops, regions.
    pub contour: f64,
    /// Both centres (K3M and inscribed).
    pub center: f64,
    /// Split, caps and flood (exact), or field, flood, V and both Booleans (paper).
    pub segmentation: f64,
    /// The screwing collision check.
    #[serde(default)]
    pub collision: f64,
    /// Thread sizing, wall check and the two Booleans.
    pub connector: f64,
    /// All of it.
    pub total: f64,
}

/// What a cut found and made (everything but the meshes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutInfo {
    /// The centre O used, mm.
    pub center_mm: DVec3,
    /// The section's unit normal.
    pub normal: DVec3,
    /// Inscribed-circle centre, mm, and its R.
    pub inscribed_center_mm: DVec3,
    /// R at the inscribed centre, mm.
    pub r_inscribed_mm: f64,
    /// K3M centre, mm.
    pub k3m_center_mm: DVec3,
    /// R at the K3M centre, mm.
    pub r_k3m_mm: f64,
    /// Area of the cut face, mm².
    pub face_area_mm2: f64,
    /// Triangles of each cap.
    pub cap_triangles: usize,
    /// A point on the cut face's outline, mm.
    pub face_probe_mm: DVec3,
    /// Volume of M1 and M2 before the connector, mm³.
    pub volume_split_mm3: [f64; 2],
    /// The connector made.
    pub connector: ConnectorReport,
    /// Which method split the mesh.
    #[serde(default)]
    pub method: SegmentationMethod,
    /// The paper method's report (voxels, flood, merges), when it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper: Option<PaperReport>,
    /// The screwing collision check, unless it was off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision: Option<CollisionReport>,
    /// Stage timings (not part of any exported file).
    pub timings_ms: StageTimings,
}

/// The result of one cut.
///
/// The parts are shared (`Arc`): the parts tree hands out these very meshes, so a cut
/// taken from the evaluator's cache gives parts identical to the last time, allocation and
/// all.
#[derive(Clone, Debug)]
pub struct CutOutput {
    /// M1' (the cut-off piece with its connector).
    pub m1: Arc<Mesh>,
    /// M2' (the remainder with its connector).
    pub m2: Arc<Mesh>,
    /// The separate stud, for the stud connector.
    pub stud: Option<Arc<Mesh>>,
    /// M1 and M2 straight after the exact cut, before the connector.
    pub split: [Mesh; 2],
    /// The connector's solids in world coordinates.
    pub solids: ConnectorSolids,
    /// The paper's bounding volume V, when that method ran.
    pub bounding_volume: Option<Mesh>,
    /// The collision check's swept volume S and collision region I (for display), when
    /// it ran and made them.
    pub collision_meshes: Option<collision::CollisionMeshes>,
    /// The report.
    pub info: CutInfo,
}

impl CutOutput {
    /// Bytes held by the output's meshes (the evaluator's cache budget counts these).
    pub fn heap_bytes(&self) -> usize {
        let opt = |m: &Option<Mesh>| m.as_ref().map_or(0, Mesh::heap_bytes);
        let s = &self.solids;
        self.m1.heap_bytes()
            + self.m2.heap_bytes()
            + self.stud.as_deref().map_or(0, Mesh::heap_bytes)
            + self.split.iter().map(Mesh::heap_bytes).sum::<usize>()
            + opt(&s.bolt)
            + opt(&s.hole)
            + opt(&s.stud)
            + opt(&s.hole_m1)
            + opt(&self.bounding_volume)
            + self.collision_meshes.as_ref().map_or(0, |c| {
                c.swept.mesh.heap_bytes() + c.region.as_ref().map_or(0, |r| r.mesh.heap_bytes())
            })
    }
}

/// Plane coordinates of a region as a polygon with holes.
pub fn region_polygon(c: &contour::Contour, region: usize) -> PolygonWithHoles {
    PolygonWithHoles {
        rings: c
            .region_loops(region)
            .map(|l| l.points_2d.clone())
            .collect(),
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Cuts `mesh` (closed, oriented, positive volume) with `params`.
pub fn run_cut(
    mesh: &Mesh,
    params: &CutParams,
    tol: &Tolerances,
    engine: &dyn BooleanEngine,
) -> Result<CutOutput> {
    run_cut_with(mesh, params, tol, engine, Detail::Print, &Progress::new())
}

/// [`run_cut`] with connector surfaces at `detail` (`Detail::Print` but for the planner's
/// search), reporting [`crate::progress::STAGES_PER_CUT`] steps to `progress` and
/// returning [`crate::Error::Cancelled`] between stages once it is cancelled.
pub fn run_cut_with(
    mesh: &Mesh,
    params: &CutParams,
    tol: &Tolerances,
    engine: &dyn BooleanEngine,
    detail: Detail,
    progress: &Progress,
) -> Result<CutOutput> {
    progress.check()?;
    let t_all = Instant::now();
    let mut timings = StageTimings::default();
    let t = Instant::now();
    let section = params.section;
    let contour = contour::compute(mesh, &section, tol)?;
    let region = contour.pick_region(&section)?;
    timings.contour = ms(t);
    progress.advance(1);
    progress.check()?;

    let t = Instant::now();
    let poly = region_polygon(&contour, region);
    // Both centres are reported; they are independent, so on both cores.
    let (ins, k3m) = rayon::join(
        || center::inscribed_center(&poly, tol.inscribed_precision_rel),
        || center::k3m_center(&poly, tol.k3m_resolution_px),
    );
    let (ins, k3m) = (ins?, k3m?);
    timings.center = ms(t);
    let (o2, r) = match params.center_method {
        CenterMethod::Inscribed => (ins.point, ins.radius_mm),
        CenterMethod::K3m => (k3m.point, k3m.radius_mm),
    };
    if r <= 0.0 {
        return Err(Error::Section(
            "the K3M centre fell outside the cut face (a very thin or curved face); use --center inscribed".into(),
        ));
    }
    let origin = contour.frame.to_3d(o2);
    progress.advance(1);
    progress.check()?;

    let t = Instant::now();
    let (pieces, paper_out) = match params.method {
        SegmentationMethod::Exact => (cut::exact_cut(mesh, &contour, region)?, None),
        SegmentationMethod::Paper => {
            let sdf = crate::sdf::SignedDistance::new(mesh);
            let p = paper::segment(
                mesh,
                &sdf,
                &contour,
                region,
                origin,
                params.voxel_resolution.unwrap_or(paper::DEFAULT_RESOLUTION),
                engine,
                progress,
            )?;
            let poly = region_polygon(&contour, region);
            let area: f64 = poly
                .rings
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let a = crate::geom::signed_area(r).abs();
                    if i == 0 {
                        a
                    } else {
                        -a
                    }
                })
                .sum();
            let outer = &contour.loops[contour.regions[region].outer];
            let pieces = cut::CutPieces {
                m1: p.m1,
                m2: p.m2,
                cap_triangles: p.report.cap_triangles,
                cap_area_mm2: area,
                face_probe_mm: outer.points.first().copied().unwrap_or(origin),
            };
            (pieces, Some((p.report, p.v)))
        }
    };
    timings.segmentation = ms(t);
    let (v1, v2) = rayon::join(|| pieces.m1.signed_volume(), || pieces.m2.signed_volume());
    // The exact cut conserves the volume (checked in debug builds below): the whole is the
    // sum of its pieces, without a third pass over the model.
    let v_all = match params.method {
        SegmentationMethod::Exact => v1 + v2,
        SegmentationMethod::Paper => mesh.signed_volume(),
    };
    let min_v = tol.min_part_volume_rel * v_all.abs();
    if v1 <= min_v || v2 <= min_v {
        return Err(Error::Section(
            "the section only grazes the model: one side has no volume; move it into the model"
                .into(),
        ));
    }
    #[cfg(debug_assertions)]
    {
        use crate::mesh::report::MeshReport;
        for m in [&pieces.m1, &pieces.m2] {
            let rep = MeshReport::of(m, false, tol);
            debug_assert!(
                rep.is_closed_manifold(),
                "exact cut produced an open part: {rep:?}"
            );
        }
        if params.method == SegmentationMethod::Exact {
            let whole = mesh.signed_volume();
            debug_assert!(((v1 + v2) - whole).abs() <= 1e-9 * whole.abs().max(1.0));
        }
    }

    progress.advance(1);
    progress.check()?;
    let t = Instant::now();
    let conn = connector::build_by(
        &pieces.m1,
        &pieces.m2,
        origin,
        section.normal,
        r,
        &params.connector,
        engine,
        connector::BuiltBy::Construction,
        detail,
    )?;
    timings.connector = ms(t);
    let t = Instant::now();
    let coll = match params.collision {
        CollisionMethod::Off => None,
        m => Some(collision::check(
            &pieces.m1,
            &pieces.m2,
            &collision::Motion::of(&conn.report, section.normal),
            m,
            engine,
        )?),
    };
    timings.collision = ms(t);
    progress.advance(1);
    timings.total = ms(t_all);
    let (paper_report, v_mesh) = match paper_out {
        Some((r, v)) => (Some(r), Some(v)),
        None => (None, None),
    };
    let (coll_report, coll_meshes) = match coll {
        Some(c) => (Some(c.report), c.meshes),
        None => (None, None),
    };
    Ok(CutOutput {
        m1: Arc::new(conn.m1),
        m2: Arc::new(conn.m2),
        stud: conn.stud.map(Arc::new),
        split: [pieces.m1, pieces.m2],
        solids: conn.solids,
        bounding_volume: v_mesh,
        collision_meshes: coll_meshes,
        info: CutInfo {
            center_mm: origin,
            normal: section.normal,
            inscribed_center_mm: contour.frame.to_3d(ins.point),
            r_inscribed_mm: ins.radius_mm,
            k3m_center_mm: contour.frame.to_3d(k3m.point),
            r_k3m_mm: k3m.radius_mm,
            face_area_mm2: pieces.cap_area_mm2,
            cap_triangles: pieces.cap_triangles,
            face_probe_mm: pieces.face_probe_mm,
            volume_split_mm3: [v1, v2],
            connector: conn.report,
            method: params.method,
            paper: paper_report,
            collision: coll_report,
            timings_ms: timings,
        },
    })
}

/// What a section would give, without building the connector: the live preview the editor
/// shows while a section is dragged (SPEC §4). Costs one contour, one centre and one exact
/// split (milliseconds on 100k triangles).
#[derive(Clone, Debug)]
pub struct CutPreview {
    /// The contour loops in 3D, mm (every loop of the plane, not only the chosen region's).
    pub loops: Vec<Vec<DVec3>>,
    /// Indices into `loops` of the chosen region's outer loop and holes.
    pub region_loops: Vec<usize>,
    /// The connector's centre O on the section plane, mm.
    pub center_mm: DVec3,
    /// Unit normal (toward M1).
    pub normal: DVec3,
    /// Radius of the centre's circle in the face (inscribed or K3M), mm.
    pub radius_mm: f64,
    /// Area of the cut face, mm².
    pub face_area_mm2: f64,
    /// Volumes of M1 (cut off) and M2, mm³.
    pub volumes_mm3: [f64; 2],
    /// The connector the cut will make (the sizing with the wall proof).
    pub connector: connector::NominalConnector,
    /// The revolve collision verdict for that connector's motion (unless the params turn
    /// the check off; the swept check is too slow to follow a drag, so the preview always
    /// uses the revolve check).
    pub collision: Option<CollisionReport>,
    /// The swept set's envelope for display, with the verdict.
    pub swept: Option<KeyedMesh>,
    /// How closely the screwing was checked.
    pub detail: PreviewDetail,
}

/// How closely a live preview checks the screwing.
///
/// A front end asks for [`PreviewDetail::Drag`] while a pointer drags the section and for
/// [`PreviewDetail::Full`] once it lets go, and for a typed edit (the cut itself always
/// checks at full resolution), so a drag follows the pointer and the verdict that stays on
/// screen is the cut's own.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PreviewDetail {
    /// The revolve check at the resolution the cut will use
    /// ([`collision::CollisionSettings::default`]).
    #[default]
    Full,
    /// The revolve check on a quarter of the lines ([`DRAG_COLLISION`]): about 3× faster at
    /// 110k triangles. A contact narrower than its line spacing (about 1.3 % of M1's reach
    /// across, 6° around) can go unseen, and one it sees can look larger.
    Drag,
}

/// The revolve check's resolution for [`PreviewDetail::Drag`]: half the radii and half the
/// angles of the default (a quarter of the lines).
pub const DRAG_COLLISION: collision::CollisionSettings = collision::CollisionSettings {
    radii: 80,
    angles: 60,
    swept_resolution: 64,
};

/// Previews cutting `mesh` (closed, oriented) with `params`; errors say why the section is
/// invalid (misses the model, does not separate, grazes). The screwing check runs at full
/// resolution ([`preview_cut_at`] with [`PreviewDetail::Full`]).
pub fn preview_cut(mesh: &Mesh, params: &CutParams, tol: &Tolerances) -> Result<CutPreview> {
    preview_cut_at(mesh, params, tol, PreviewDetail::Full)
}

/// [`preview_cut`] with the screwing checked at `detail`.
pub fn preview_cut_at(
    mesh: &Mesh,
    params: &CutParams,
    tol: &Tolerances,
    detail: PreviewDetail,
) -> Result<CutPreview> {
    let section = params.section;
    let contour = contour::compute(mesh, &section, tol)?;
    let region = contour.pick_region(&section)?;
    let poly = region_polygon(&contour, region);
    // The centre and the split need only the contour: side by side (both are serial).
    let (c, pieces) = rayon::join(
        || match params.center_method {
            CenterMethod::Inscribed => center::inscribed_center(&poly, tol.inscribed_precision_rel),
            CenterMethod::K3m => center::k3m_center(&poly, tol.k3m_resolution_px),
        },
        || cut::exact_cut(mesh, &contour, region),
    );
    let (c, pieces) = (c?, pieces?);
    let o = contour.frame.to_3d(c.point);
    let settings = match detail {
        PreviewDetail::Full => collision::CollisionSettings::default(),
        PreviewDetail::Drag => DRAG_COLLISION,
    };
    // The sizing (serial) beside the volumes and the revolve check's scene, which needs
    // the axis but not the connector the sizing picks.
    let ((v1, v2), (nominal, scene)) = rayon::join(
        || rayon::join(|| pieces.m1.signed_volume(), || pieces.m2.signed_volume()),
        || {
            rayon::join(
                // What the cut will make: the sizing with the exact wall proof on these
                // pieces.
                || {
                    connector::sized(
                        &pieces.m1,
                        &pieces.m2,
                        o,
                        section.normal,
                        c.radius_mm,
                        &params.connector,
                    )
                },
                || {
                    (params.collision != CollisionMethod::Off).then(|| {
                        collision::RevolveScene::new(
                            &pieces.m1,
                            &pieces.m2,
                            o,
                            section.normal,
                            &settings,
                        )
                    })
                },
            )
        },
    );
    // The exact cut conserves volume: vol(M) = v1 + v2 (to rounding), no third pass.
    let min_v = tol.min_part_volume_rel * (v1 + v2).abs();
    if v1 <= min_v || v2 <= min_v {
        return Err(Error::Section(
            "the section only grazes the model: one side has no volume; move it into the model"
                .into(),
        ));
    }
    let nominal = nominal?;
    let reg = &contour.regions[region];
    let mut region_loops = vec![reg.outer];
    region_loops.extend(reg.holes.iter().copied());
    // The swept check is too slow to follow a drag: the preview uses the revolve check.
    let (collision, swept) = match scene {
        None => (None, None),
        Some(scene) => {
            let motion = collision::Motion::nominal(
                &nominal,
                params.connector.handedness,
                o,
                section.normal,
            );
            let col = scene.check(&motion)?;
            (Some(col.report), col.meshes.map(|m| m.swept))
        }
    };
    Ok(CutPreview {
        loops: contour.loops.iter().map(|l| l.points.clone()).collect(),
        region_loops,
        center_mm: o,
        normal: section.normal,
        radius_mm: c.radius_mm,
        face_area_mm2: pieces.cap_area_mm2,
        volumes_mm3: [v1, v2],
        connector: nominal,
        collision,
        swept,
        detail,
    })
}
