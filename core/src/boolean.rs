//! Mesh Booleans behind one small trait, so a second engine can be plugged in for
//! differential tests. The engine is manifold-rust (f64).
//!
//! The pipeline's operands are known clean: the source is refused (or repaired) when it
//! self-intersects, the exact cut adds only caps inside the solid, and threaded solids are
//! star-shaped height fields. So the default [`ManifoldEngine`] uses manifold-rust's exact
//! engine directly; `BooleanEngine::Auto` would first run an exact self-intersection scan
//! of every operand (about 6 s at 425k triangles, measured here). [`ManifoldEngine::auto`]
//! is there for input of unknown quality.

use manifold_rust::manifold::Manifold;
use manifold_rust::types::{BooleanEngine as MfEngine, Error as MfError, MeshGLP};

use crate::error::{Error, Result};
use crate::mesh::Mesh;

/// A Boolean operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoolOp {
    /// A ∪ B.
    Union,
    /// A − B.
    Difference,
    /// A ∩ B.
    Intersection,
}

impl BoolOp {
    fn name(self) -> &'static str {
        match self {
            BoolOp::Union => "union",
            BoolOp::Difference => "difference",
            BoolOp::Intersection => "intersection",
        }
    }
}

/// A Boolean engine on closed, oriented meshes.
///
/// Contract: inputs are closed and oriented (they may self-intersect); the output is a
/// closed, oriented 2-manifold or an error. An empty result is `Ok` with an empty mesh.
pub trait BooleanEngine: Send + Sync {
    /// A short name for reports.
    fn name(&self) -> &'static str;
    /// Computes `a op b`.
    fn apply(&self, a: &Mesh, b: &Mesh, op: BoolOp) -> Result<Mesh>;
}

/// manifold-rust. `Default` is its exact engine (operands must not self-intersect);
/// [`ManifoldEngine::auto`] routes self-intersecting operands to its robust engine.
#[derive(Clone, Copy, Debug, Default)]
pub struct ManifoldEngine {
    /// Use `BooleanEngine::Auto` (scan operands, robust engine when needed).
    pub auto: bool,
}

impl ManifoldEngine {
    /// The engine for operands that may intersect themselves.
    pub fn auto() -> ManifoldEngine {
        ManifoldEngine { auto: true }
    }
}

fn mesh_gl(m: &Mesh) -> MeshGLP<f64, u32> {
    let mut gl: MeshGLP<f64, u32> = MeshGLP {
        num_prop: 3,
        ..Default::default()
    };
    gl.vert_properties = m.positions.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    gl.tri_verts = m.triangles.iter().flatten().copied().collect();
    gl
}

fn to_manifold(m: &Mesh, op: BoolOp) -> Result<Manifold> {
    import(mesh_gl(m), op)
}

fn import(mut gl: MeshGLP<f64, u32>, op: BoolOp) -> Result<Manifold> {
    gl.merge();
    let mf = Manifold::from_mesh_glp_robust(&gl);
    match mf.status() {
        MfError::NoError => Ok(mf),
        e => Err(Error::Boolean {
            op: op.name(),
            reason: format!("an operand was refused ({e:?}); it must be a closed, oriented mesh"),
        }),
    }
}

fn from_manifold(mf: &Manifold) -> Mesh {
    mesh_of(&mf.get_mesh_glp(-1))
}

fn mesh_of(gl: &MeshGLP<f64, u32>) -> Mesh {
    let np = (gl.num_prop as usize).max(3);
    let positions = gl
        .vert_properties
        .chunks_exact(np)
        .map(|c| glam::DVec3::new(c[0], c[1], c[2]))
        .collect();
    let triangles = gl
        .tri_verts
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    Mesh {
        positions,
        triangles,
    }
}

impl BooleanEngine for ManifoldEngine {
    fn name(&self) -> &'static str {
        "manifold-rust"
    }
    fn apply(&self, a: &Mesh, b: &Mesh, op: BoolOp) -> Result<Mesh> {
        let ma = to_manifold(a, op)?;
        let mb = to_manifold(b, op)?;
        let e = if self.auto {
            MfEngine::Auto
        } else {
            MfEngine::Exact
        };
        let r = match op {
            BoolOp::Union => ma.union_with_engine(&mb, e),
            BoolOp::Difference => ma.difference_with_engine(&mb, e),
            BoolOp::Intersection => ma.intersection_with_engine(&mb, e),
        };
        match r.status() {
            MfError::NoError => Ok(from_manifold(&r)),
            e => Err(Error::Boolean {
                op: op.name(),
                reason: format!("{e:?}"),
            }),
        }
    }
}

/// True when manifold-rust's exact scan finds two triangles of `m` that intersect.
/// Errors when `m` is not a closed manifold.
pub fn has_self_intersections(m: &Mesh) -> Result<bool> {
    Ok(to_manifold(m, BoolOp::Union)?.has_self_intersections())
}

/// [`resolve_self_intersections`] with provenance: `tags[i]` (one per triangle of `m`) is
/// carried to every output triangle that lies on input triangle `i` (manifold-rust's face
/// IDs), so a caller can tell which output triangles came from which input ones. Triangles
/// of distinct tags are never merged by the rebuild's simplification.
///
/// Errors as [`resolve_self_intersections`], and when `tags` does not have one entry per
/// triangle.
pub fn rebuild_solid_tagged(m: &Mesh, tags: &[u32]) -> Result<(Mesh, Vec<u32>)> {
    if tags.len() != m.triangles.len() {
        return Err(Error::Boolean {
            op: "repair",
            reason: format!(
                "internal: {} tags for {} triangles",
                tags.len(),
                m.triangles.len()
            ),
        });
    }
    let mut gl = mesh_gl(m);
    gl.face_id = tags.to_vec();
    let mf = import(gl, BoolOp::Union)?;
    let r = mf.rebuild_solid(manifold_rust::types::WindingRule::Positive);
    match r.status() {
        MfError::NoError if !r.is_empty() => {
            let out: MeshGLP<f64, u32> = r.get_mesh_glp(-1);
            let mesh = mesh_of(&out);
            if out.face_id.len() != mesh.triangles.len() {
                return Err(Error::Boolean {
                    op: "repair",
                    reason: "internal: the rebuild lost the triangles' face IDs".into(),
                });
            }
            Ok((mesh, out.face_id))
        }
        e => Err(Error::Boolean {
            op: "repair",
            reason: format!("{e:?}"),
        }),
    }
}

/// Rebuilds a closed mesh that intersects itself into a clean solid (the region of winding
/// number ≥ 1), with manifold-rust's robust engine. The repair step `--repair` asks for.
pub fn resolve_self_intersections(m: &Mesh) -> Result<Mesh> {
    let mf = to_manifold(m, BoolOp::Union)?;
    let r = mf.rebuild_solid(manifold_rust::types::WindingRule::Positive);
    match r.status() {
        MfError::NoError if !r.is_empty() => Ok(from_manifold(&r)),
        e => Err(Error::Boolean {
            op: "repair",
            reason: format!("{e:?}"),
        }),
    }
}
