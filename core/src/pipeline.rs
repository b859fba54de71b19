//! One cut, end to end, as a plain function of data: contour → centre → exact cut →
//! connector. Each stage is timed for the report.

use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::boolean::BooleanEngine;
use crate::center::{self, CenterMethod, PolygonWithHoles};
use crate::connector::{self, ConnectorReport, ConnectorSolids, ConnectorSpec};
use crate::contour::{self, Section};
use crate::cut;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

/// How the mesh is split into M1 and M2.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentationMethod {
    /// Our exact topological cut (the default).
    #[default]
    Exact,
    /// The paper's voxel bounding volume + Booleans. Reserved: not built yet.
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
}

/// Milliseconds per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Plane/mesh intersection, loops, regions.
    pub contour: f64,
    /// Both centres (K3M and inscribed).
    pub center: f64,
    /// Split, caps and flood.
    pub segmentation: f64,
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
    /// Stage timings (not part of any exported file).
    pub timings_ms: StageTimings,
}

/// The result of one cut.
#[derive(Clone, Debug)]
pub struct CutOutput {
    /// M1' (the cut-off piece with its connector).
    pub m1: Mesh,
    /// M2' (the remainder with its connector).
    pub m2: Mesh,
    /// The separate stud, for the stud connector.
    pub stud: Option<Mesh>,
    /// M1 and M2 straight after the exact cut, before the connector.
    pub split: [Mesh; 2],
    /// The connector's solids in world coordinates.
    pub solids: ConnectorSolids,
    /// The report.
    pub info: CutInfo,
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
    if params.method == SegmentationMethod::Paper {
        return Err(Error::Section(
            "the paper's voxel/Boolean segmentation is not built yet; use the exact method".into(),
        ));
    }
    let t_all = Instant::now();
    let mut timings = StageTimings::default();
    let t = Instant::now();
    let section = params.section;
    let contour = contour::compute(mesh, &section, tol)?;
    let region = contour.pick_region(&section)?;
    timings.contour = ms(t);

    let t = Instant::now();
    let poly = region_polygon(&contour, region);
    let ins = center::inscribed_center(&poly, tol.inscribed_precision_rel)?;
    let k3m = center::k3m_center(&poly, tol.k3m_resolution_px)?;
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

    let t = Instant::now();
    let pieces = cut::exact_cut(mesh, &contour, region)?;
    timings.segmentation = ms(t);
    let v_all = mesh.signed_volume();
    let v1 = pieces.m1.signed_volume();
    let v2 = pieces.m2.signed_volume();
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
        debug_assert!(((v1 + v2) - v_all).abs() <= 1e-9 * v_all.abs().max(1.0));
    }

    let t = Instant::now();
    let conn = connector::build(
        &pieces.m1,
        &pieces.m2,
        origin,
        section.normal,
        r,
        &params.connector,
        engine,
    )?;
    timings.connector = ms(t);
    timings.total = ms(t_all);
    Ok(CutOutput {
        m1: conn.m1,
        m2: conn.m2,
        stud: conn.stud,
        split: [pieces.m1, pieces.m2],
        solids: conn.solids,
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
            timings_ms: timings,
        },
    })
}
