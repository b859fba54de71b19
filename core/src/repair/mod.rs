//! Mesh repair on load, as slicers do it: the lossless fixes always, the shape-changing
//! ones (hole filling, self-intersection resolution, solidify) when asked, each reported
//! with counts ("dropped 108 zero-area faces; filled 3 holes with 14 triangles").
//!
//! Every step is a plain function of a mesh: `clean` (merge near-coincident vertices, drop
//! degenerate and duplicate faces, split non-manifold edges and vertices, unify each
//! shell's orientation, turn inside-out shells, drop tiny shells and shells inside
//! another), `holes::fill_holes`, the robust Boolean rebuild of self-intersections (of
//! slabs around them, `local::resolve_locally`, falling back to the whole mesh,
//! `boolean::resolve_self_intersections`), and `solidify::solidify` (a generalized winding
//! number iso-surface) for inputs no local repair can close.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::boolean;
use crate::error::Result;
use crate::mesh::report::{MeshReport, SELF_X_LIMIT};
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

pub mod clean;
pub mod holes;
pub mod local;
pub mod solidify;

/// One fix that changed the mesh, with its counts. Zero-count fixes are never reported.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "fix", rename_all = "snake_case")]
pub enum Fix {
    /// Vertices at (nearly) the same position merged into one.
    MergedVertices {
        /// Vertices removed by merging.
        vertices: usize,
    },
    /// Faces with a repeated vertex or zero area dropped (a zero-area face with a vertex
    /// on its opposite edge splits the neighbour there, so no hole is left).
    DroppedDegenerateFaces {
        /// Faces dropped.
        faces: usize,
    },
    /// Faces with the same three vertices as another dropped (both, when the two face
    /// opposite ways: a zero-thickness fin).
    DroppedDuplicateFaces {
        /// Faces dropped.
        faces: usize,
    },
    /// Edges with more than two faces split so each edge joins two faces.
    SplitNonManifoldEdges {
        /// Edges split.
        edges: usize,
    },
    /// Vertices where separate fans of faces met, split into one vertex per fan.
    SplitNonManifoldVertices {
        /// Vertices split.
        vertices: usize,
    },
    /// Faces turned to agree with their shell's orientation.
    FlippedFaces {
        /// Faces turned.
        faces: usize,
    },
    /// Closed shells turned inside out (negative volume, not inside another shell).
    InvertedShells {
        /// Shells turned.
        shells: usize,
    },
    /// Shells too small to print (below the degenerate-volume tolerance) dropped.
    RemovedTinyShells {
        /// Shells dropped.
        shells: usize,
        /// Their triangles.
        triangles: usize,
    },
    /// Outward-facing shells entirely inside another shell dropped (they add nothing to
    /// the solid; inward-facing ones are cavities and stay).
    RemovedInnerShells {
        /// Shells dropped.
        shells: usize,
        /// Their triangles.
        triangles: usize,
    },
    /// Boundary loops closed with new triangles (changes the shape: `--repair`).
    FilledHoles {
        /// Loops closed.
        holes: usize,
        /// Triangles added.
        triangles: usize,
    },
    /// Self-intersections resolved by the robust Boolean rebuild (changes the shape:
    /// `--repair`): of slabs around them ([`local`]) when the scan found every pair and
    /// the slabs hold under half the mesh, else of the whole mesh.
    ResolvedSelfIntersections {
        /// Intersecting triangle pairs found before (capped at the scan's limit).
        pairs: usize,
        /// Triangles of the mesh the rebuild replaced (all of them for a whole rebuild).
        #[serde(default)]
        rebuilt_triangles: usize,
        /// Triangles of the mesh before.
        #[serde(default)]
        of_triangles: usize,
    },
    /// The mesh replaced by the iso-surface of its generalized winding number
    /// (`--solidify`).
    Solidified {
        /// Voxels along the longest side.
        voxels: usize,
        /// Signed volume before, mm³ (of whatever the input enclosed).
        volume_before_mm3: f64,
        /// Volume after, mm³.
        volume_after_mm3: f64,
    },
}

/// `v` with three significant digits (at least the units): 0.0471, 4.71, 471, 47100.
fn significant(v: f64) -> String {
    if !v.is_finite() || v == 0.0 {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i64).clamp(0, 15) as usize;
    format!("{v:.digits$}")
}

impl Fix {
    /// True for fixes that change the shape (and so run only when asked).
    pub fn changes_shape(&self) -> bool {
        matches!(
            self,
            Fix::FilledHoles { .. }
                | Fix::ResolvedSelfIntersections { .. }
                | Fix::Solidified { .. }
        )
    }
}

impl fmt::Display for Fix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = |n: usize| if n == 1 { "" } else { "s" };
        match *self {
            Fix::MergedVertices { vertices } => {
                write!(
                    f,
                    "merged {vertices} coincident vert{}",
                    if vertices == 1 { "ex" } else { "ices" }
                )
            }
            Fix::DroppedDegenerateFaces { faces } => {
                write!(f, "dropped {faces} zero-area face{}", s(faces))
            }
            Fix::DroppedDuplicateFaces { faces } => {
                write!(f, "dropped {faces} duplicate face{}", s(faces))
            }
            Fix::SplitNonManifoldEdges { edges } => {
                write!(f, "split {edges} non-manifold edge{}", s(edges))
            }
            Fix::SplitNonManifoldVertices { vertices } => write!(
                f,
                "split {vertices} non-manifold vert{}",
                if vertices == 1 { "ex" } else { "ices" }
            ),
            Fix::FlippedFaces { faces } => write!(f, "turned {faces} flipped face{}", s(faces)),
            Fix::InvertedShells { shells } => {
                write!(f, "turned {shells} inside-out shell{}", s(shells))
            }
            Fix::RemovedTinyShells { shells, triangles } => write!(
                f,
                "removed {shells} tiny shell{} ({triangles} triangle{})",
                s(shells),
                s(triangles)
            ),
            Fix::RemovedInnerShells { shells, triangles } => write!(
                f,
                "removed {shells} shell{} inside another ({triangles} triangle{})",
                s(shells),
                s(triangles)
            ),
            Fix::FilledHoles { holes, triangles } => write!(
                f,
                "filled {holes} hole{} with {triangles} triangle{}",
                s(holes),
                s(triangles)
            ),
            Fix::ResolvedSelfIntersections {
                pairs,
                rebuilt_triangles,
                of_triangles,
            } => {
                write!(
                    f,
                    "resolved {pairs} self-intersecting triangle pair{}",
                    s(pairs)
                )?;
                if rebuilt_triangles < of_triangles {
                    write!(
                        f,
                        " (rebuilt {rebuilt_triangles} of {of_triangles} triangles around them)"
                    )
                } else {
                    write!(f, " (rebuilt the whole mesh)")
                }
            }
            Fix::Solidified {
                voxels,
                volume_before_mm3,
                volume_after_mm3,
            } => {
                write!(
                    f,
                    "solidified at {voxels} voxels (volume {} → {} mm³",
                    significant(volume_before_mm3),
                    significant(volume_after_mm3)
                )?;
                if volume_before_mm3 > 0.0 {
                    let change = 100.0 * (volume_after_mm3 / volume_before_mm3 - 1.0);
                    write!(f, ", {change:+.1}%")?;
                }
                write!(f, ")")
            }
        }
    }
}

/// What a repair did, in order. Empty: the mesh needed nothing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RepairReport {
    /// The fixes, in the order they ran.
    pub fixes: Vec<Fix>,
}

impl RepairReport {
    /// Appends `fix` unless its counts are all zero.
    pub fn push(&mut self, fix: Fix) {
        let zero = match fix {
            Fix::MergedVertices { vertices: n }
            | Fix::DroppedDegenerateFaces { faces: n }
            | Fix::DroppedDuplicateFaces { faces: n }
            | Fix::SplitNonManifoldEdges { edges: n }
            | Fix::SplitNonManifoldVertices { vertices: n }
            | Fix::FlippedFaces { faces: n }
            | Fix::InvertedShells { shells: n }
            | Fix::RemovedTinyShells { shells: n, .. }
            | Fix::RemovedInnerShells { shells: n, .. }
            | Fix::FilledHoles { holes: n, .. }
            | Fix::ResolvedSelfIntersections { pairs: n, .. } => n == 0,
            Fix::Solidified { .. } => false,
        };
        if !zero {
            self.fixes.push(fix);
        }
    }
    /// Appends every fix of `other`.
    pub fn extend(&mut self, other: RepairReport) {
        for f in other.fixes {
            self.push(f);
        }
    }
    /// True when nothing was changed.
    pub fn is_empty(&self) -> bool {
        self.fixes.is_empty()
    }
}

impl fmt::Display for RepairReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.fixes.is_empty() {
            return write!(f, "nothing to repair");
        }
        for (i, x) in self.fixes.iter().enumerate() {
            if i > 0 {
                write!(f, "; ")?;
            }
            write!(f, "{x}")?;
        }
        Ok(())
    }
}

/// Which shape-changing repairs to run (the lossless ones always run).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RepairOptions {
    /// Fill holes and resolve self-intersections (`--repair`).
    pub repair: bool,
    /// Replace the mesh by its winding-number iso-surface at this many voxels along the
    /// longest side (`--solidify [VOXELS]`).
    pub solidify_voxels: Option<usize>,
}

/// Repairs `mesh`: the lossless [`clean::clean`] always; with `opts.repair`,
/// [`holes::fill_holes`] and then, for a closed mesh that intersects itself, the robust
/// Boolean rebuild; with `opts.solidify_voxels`, [`solidify::solidify`] last (then
/// cleaned, which is reported as part of solidifying). Each step's fixes are reported in
/// order. A mesh that needs nothing comes back bit-identical with an
/// empty report.
///
/// Errors only when a shape-changing step fails (the Boolean rebuild, an out-of-range
/// voxel count); what is still wrong after the repair is for the caller's
/// [`MeshReport::require_solid`] to say.
pub fn repair(mesh: &Mesh, opts: RepairOptions, tol: &Tolerances) -> Result<(Mesh, RepairReport)> {
    repair_reporting(mesh, opts, tol).map(|r| (r.mesh, r.fixes))
}

/// What [`repair_reporting`] made: the repaired mesh, what was done, and the reports
/// (with the self-intersection scan) of the mesh as given and of the result.
#[derive(Clone, Debug)]
pub struct Repaired {
    /// The repaired mesh.
    pub mesh: Mesh,
    /// What the repair did, in order.
    pub fixes: RepairReport,
    /// The report of the mesh as given.
    pub as_given: MeshReport,
    /// The report of [`Repaired::mesh`].
    pub report: MeshReport,
}

/// [`repair`], also handing back the reports of the mesh as given and of the result, so
/// no caller scans either again.
///
/// The scan of the mesh as given runs beside the lossless clean-up; every later scan (of
/// the cleaned mesh, and of the mesh after resolving its self-intersections) is of only
/// what changed ([`MeshReport::after_change`]), unless solidifying rebuilt it all.
pub fn repair_reporting(mesh: &Mesh, opts: RepairOptions, tol: &Tolerances) -> Result<Repaired> {
    let ((as_given, given_pairs), (mut m, mut report, origin)) = rayon::join(
        || MeshReport::with_pairs(mesh, tol),
        || {
            let c = clean::clean_traced(mesh, tol);
            let (mut m, mut report, mut origin) = (c.mesh, c.report, c.origin);
            if opts.repair {
                let (filled, r) = holes::fill_holes(&m, tol);
                if !r.is_empty() {
                    report.extend(r);
                    // The filler keeps its input's triangles in order (corners welded,
                    // positions kept) and appends the new ones.
                    let c = clean::clean_traced(&filled, tol);
                    origin = clean::chain_origins(&origin, &c.origin);
                    m = c.mesh;
                    report.extend(c.report);
                }
            }
            (m, report, origin)
        },
    );
    let (mut rep, pairs) =
        MeshReport::after_change(mesh, &as_given, &given_pairs, &m, Some(&origin), tol);
    if opts.repair && rep.self_intersecting_pairs > 0 && rep.require_solid().is_ok() {
        // Only a complete list of pairs bounds what the rebuild changes.
        let complete = pairs.len() < SELF_X_LIMIT;
        let slabs = match complete {
            true => local::resolve_locally(&m, &pairs)?,
            false => None,
        };
        let (fixed, rebuilt_triangles) = match slabs {
            Some(l) => (l.mesh, l.rebuilt_triangles),
            None => (boolean::resolve_self_intersections(&m)?, m.triangles.len()),
        };
        report.push(Fix::ResolvedSelfIntersections {
            pairs: rep.self_intersecting_pairs,
            rebuilt_triangles,
            of_triangles: m.triangles.len(),
        });
        let (c, r) = clean::clean(&fixed, tol);
        rep = MeshReport::after_change(&m, &rep, &pairs, &c, None, tol).0;
        m = c;
        report.extend(r);
    }
    if let Some(v) = opts.solidify_voxels {
        let (s, r) = solidify::solidify(&m, v)?;
        report.extend(r);
        // The clean-up of the iso-surface (marching tetrahedra leaves slivers that merge
        // away) is part of solidifying, not a defect of the model: not reported.
        let (c, _) = clean::clean(&s, tol);
        m = c;
        rep = MeshReport::of(&m, true, tol);
    }
    Ok(Repaired {
        mesh: m,
        fixes: report,
        as_given,
        report: rep,
    })
}
