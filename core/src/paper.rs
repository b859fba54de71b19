//! The paper's segmentation (§4.3, §5): a tri-value voxel field in the section's frame,
//! the flooding-based bounding volume V, and M1 = M ∩ V, M2 = M − V by Booleans.
//!
//! Kept beside the exact cut (`crate::cut`) as the reference method and for the benchmark
//! against the paper. Decisions where the paper is silent:
//! - The grid's cell is the longest side of M's box in the section frame over
//!   `resolution` (default [`DEFAULT_RESOLUTION`]). The grid is placed so that the section
//!   plane is a layer of corners (V's bottom lies exactly on it) and O is a voxel centre.
//! - "Remaining layers above" means layers above the first; the flood never goes below
//!   the section plane, so a piece that curls back across the plane is not found (the
//!   exact cut handles that).
//! - V is the boundary of the flooded set Y (inner and feature voxels, which is what the
//!   paper's "outer faces of F" bound), grown by one voxel into outer space (a bump
//!   thinner than a voxel can slip between the sampled corners; on the demo head that
//!   lost 0.4 mm³, 8e-7 of the volume), and made a 2-manifold by filling the few voxels
//!   where two members touch only along an edge or at a corner.
//! - A neighbouring limb closer than about one voxel is flooded too. That is reported
//!   (`merged`), never hidden: the cut face then holds more than the chosen region, or M1
//!   holds more than one piece. The other way round, a part of the piece that V misses
//!   stays in M2 as a separate piece; that is reported too (`incomplete`; seen on the
//!   dino test model, 0.5 mm³ of 38 cm³ at 3 mm voxels).

use std::collections::VecDeque;

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::boolean::{BoolOp, BooleanEngine};
use crate::contour::Contour;
use crate::error::{Error, Result};
use crate::mesh::report;
use crate::mesh::Mesh;
use crate::progress::Progress;
use crate::sdf::{sample_grid, GridFrame, SignedDistance};

/// Voxels along the longest side of the model's box, unless the caller says otherwise.
pub const DEFAULT_RESOLUTION: usize = 96;

/// The tri-value class of a voxel (paper §4.3): −1 inner, 0 feature, +1 outer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VoxelClass {
    /// All eight corners inside M.
    Inner = -1,
    /// Some corners inside, some outside (the surface passes through).
    Feature = 0,
    /// All eight corners outside M.
    Outer = 1,
}

/// The tri-value voxel field of a mesh in a section frame.
#[derive(Clone, Debug)]
pub struct VoxelField {
    /// The corner grid.
    pub grid: GridFrame,
    /// Voxel counts along x, y, z (corners − 1).
    pub voxels: [usize; 3],
    /// Class per voxel (x fastest).
    pub class: Vec<VoxelClass>,
    /// Index of the voxel layer just above the section plane (its bottom corners lie on
    /// the plane).
    pub layer0: usize,
    /// The voxel holding O in `layer0`: (i, k).
    pub seed: (usize, usize),
}

impl VoxelField {
    /// Linear index of voxel `(i, j, k)`.
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.voxels[0] * (j + self.voxels[1] * k)
    }
    /// Voxel `(i, k)` of layer `layer0` holding the plane point at local `(x, z)`, if any.
    fn column_of(&self, local: DVec3) -> Option<(usize, usize)> {
        let q = (local - self.grid.min_local_mm) / self.grid.h_mm;
        let (i, k) = (q.x.floor(), q.z.floor());
        (i >= 0.0 && k >= 0.0 && (i as usize) < self.voxels[0] && (k as usize) < self.voxels[2])
            .then_some((i as usize, k as usize))
    }
}

/// The section frame of the paper: origin O, y = n, x and z completing a right-handed
/// frame.
pub fn section_axes(normal: DVec3) -> DMat3 {
    let f = crate::geom::PlaneFrame::new(DVec3::ZERO, normal);
    DMat3::from_cols(f.u, f.n, f.u.cross(f.n))
}

/// Builds the tri-value field of `sdf`'s mesh in the frame (origin `o_mm`, y = `normal`)
/// with `resolution` voxels along the longest side of the mesh's box in that frame
/// (`resolution` ≥ 4).
pub fn voxel_field(
    sdf: &SignedDistance,
    o_mm: DVec3,
    normal: DVec3,
    resolution: usize,
) -> Result<VoxelField> {
    let mesh = sdf.mesh();
    if mesh.is_empty() {
        return Err(Error::BadMesh("the mesh is empty".into()));
    }
    let resolution = resolution.max(4);
    let axes = section_axes(normal);
    let inv = axes.transpose();
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for p in &mesh.positions {
        let l = inv * (*p - o_mm);
        lo = lo.min(l);
        hi = hi.max(l);
    }
    let h = (hi - lo).max_element() / resolution as f64;
    if !(h > 0.0 && h.is_finite()) {
        return Err(Error::BadMesh("the mesh has no extent".into()));
    }
    const PAD: f64 = 2.0;
    // x, z: O at a voxel centre; y: the plane is a corner layer.
    let ax = ((-lo.x) / h - 0.5).ceil().max(0.0) + PAD;
    let az = ((-lo.z) / h - 0.5).ceil().max(0.0) + PAD;
    let by = ((-lo.y) / h).ceil().max(0.0) + PAD;
    let min_local = DVec3::new(-(ax + 0.5) * h, -by * h, -(az + 0.5) * h);
    let count = |lo: f64, hi: f64| ((hi - lo) / h).ceil() as usize + 1 + PAD as usize;
    let voxels = [
        count(min_local.x, hi.x),
        count(min_local.y, hi.y.max(0.0)),
        count(min_local.z, hi.z),
    ];
    let grid = GridFrame {
        origin_mm: o_mm,
        axes,
        min_local_mm: min_local,
        h_mm: h,
        corners: [voxels[0] + 1, voxels[1] + 1, voxels[2] + 1],
    };
    let values = sample_grid(sdf, &grid, 2.0 * h);
    let mut class = Vec::with_capacity(voxels.iter().product());
    for k in 0..voxels[2] {
        for j in 0..voxels[1] {
            for i in 0..voxels[0] {
                let mut inside = 0;
                let mut outside = 0;
                for (di, dj, dk) in CORNERS {
                    let v = values[grid.index(i + di, j + dj, k + dk)];
                    if v < 0.0 {
                        inside += 1;
                    } else if v > 0.0 {
                        outside += 1;
                    }
                }
                class.push(match (inside, outside) {
                    (8, _) => VoxelClass::Inner,
                    (_, 8) => VoxelClass::Outer,
                    _ => VoxelClass::Feature,
                });
            }
        }
    }
    Ok(VoxelField {
        grid,
        voxels,
        class,
        layer0: by as usize,
        seed: (ax as usize, az as usize),
    })
}

const CORNERS: [(usize, usize, usize); 8] = [
    (0, 0, 0),
    (1, 0, 0),
    (0, 1, 0),
    (1, 1, 0),
    (0, 0, 1),
    (1, 0, 1),
    (0, 1, 1),
    (1, 1, 1),
];

/// The flooded voxels and the closed surface V around them.
#[derive(Clone, Debug)]
pub struct BoundingVolume {
    /// V: a closed, oriented 2-manifold whose bottom lies on the section plane.
    pub mesh: Mesh,
    /// Flooded voxels: the first layer (Y1) and the layers above (Y2).
    pub flooded: [usize; 2],
    /// Outer voxels added around the flood (one voxel thick).
    pub dilated: usize,
    /// Voxels added to make V a 2-manifold.
    pub filled: usize,
    /// In-flood voxel membership (x fastest), for display and tests.
    pub member: Vec<bool>,
}

/// Floods `field` from O's voxel (paper §4.3: first the layer just above C in x and z,
/// then the layers above in x, y and z) and builds V's surface.
pub fn flood(field: &VoxelField) -> Result<BoundingVolume> {
    let [nx, ny, nz] = field.voxels;
    let j0 = field.layer0;
    if j0 >= ny {
        return Err(Error::Section(
            "the section plane lies above the whole model; move the section into it".into(),
        ));
    }
    let (si, sk) = field.seed;
    let seed = field.index(si, j0, sk);
    if field.class[seed] == VoxelClass::Outer {
        return Err(Error::Section(format!(
            "the voxel at the section centre is outside the model at {:.2} mm voxels; raise the voxel resolution or use the exact method",
            field.grid.h_mm
        )));
    }
    let solid = |v: usize| field.class[v] != VoxelClass::Outer;
    let mut member = vec![false; field.class.len()];
    let mut queue = VecDeque::new();
    member[seed] = true;
    queue.push_back((si, j0, sk));
    let mut y1 = 0;
    // Y1: the first layer, in x and z.
    while let Some((i, j, k)) = queue.pop_front() {
        y1 += 1;
        for (di, dk) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (a, c) = (i as i64 + di, k as i64 + dk);
            if a < 0 || c < 0 || a >= nx as i64 || c >= nz as i64 {
                continue;
            }
            let v = field.index(a as usize, j, c as usize);
            if !member[v] && solid(v) {
                member[v] = true;
                queue.push_back((a as usize, j, c as usize));
            }
        }
    }
    // Y2: seeds right above Y1, then x, y and z through the layers above.
    if j0 + 1 < ny {
        for k in 0..nz {
            for i in 0..nx {
                let below = field.index(i, j0, k);
                let v = field.index(i, j0 + 1, k);
                if member[below] && solid(v) {
                    member[v] = true;
                    queue.push_back((i, j0 + 1, k));
                }
            }
        }
    }
    let mut y2 = 0;
    while let Some((i, j, k)) = queue.pop_front() {
        y2 += 1;
        for (di, dj, dk) in NEIGHBOURS {
            let (a, b, c) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
            if a < 0
                || c < 0
                || b <= j0 as i64
                || a >= nx as i64
                || b >= ny as i64
                || c >= nz as i64
            {
                continue;
            }
            let v = field.index(a as usize, b as usize, c as usize);
            if !member[v] && solid(v) {
                member[v] = true;
                queue.push_back((a as usize, b as usize, c as usize));
            }
        }
    }
    let dilated = dilate_into_outer(field, &mut member);
    let filled = make_manifold(field, &mut member);
    let mesh = boundary_mesh(field, &member);
    let rep = report::MeshReport::of(&mesh, false, &Default::default());
    if !rep.is_closed_manifold() {
        return Err(Error::Section(format!(
            "the bounding volume is not a closed 2-manifold ({} boundary and {} non-manifold edges); change the voxel resolution or use the exact method",
            rep.boundary_edges, rep.non_manifold_edges
        )));
    }
    Ok(BoundingVolume {
        mesh,
        flooded: [y1, y2],
        dilated,
        filled,
        member,
    })
}

/// Adds the outer voxels next to the flood (never below the plane): the corners only
/// sample the surface, and a bump thinner than a voxel can slip out between them through
/// a feature voxel's outer face. One voxel of outer space around F keeps it inside V.
fn dilate_into_outer(field: &VoxelField, member: &mut [bool]) -> usize {
    let [nx, ny, nz] = field.voxels;
    let j0 = field.layer0 as i64;
    let mut add = Vec::new();
    for k in 0..nz {
        for j in field.layer0..ny {
            for i in 0..nx {
                if !member[field.index(i, j, k)] {
                    continue;
                }
                for (di, dj, dk) in NEIGHBOURS {
                    let (a, b, c) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
                    if a < 0
                        || c < 0
                        || b < j0
                        || a >= nx as i64
                        || b >= ny as i64
                        || c >= nz as i64
                    {
                        continue;
                    }
                    let v = field.index(a as usize, b as usize, c as usize);
                    if !member[v] && field.class[v] == VoxelClass::Outer {
                        add.push(v);
                    }
                }
            }
        }
    }
    add.sort_unstable();
    add.dedup();
    for &v in &add {
        member[v] = true;
    }
    add.len()
}

const NEIGHBOURS: [(i64, i64, i64); 6] = [
    (-1, 0, 0),
    (1, 0, 0),
    (0, -1, 0),
    (0, 1, 0),
    (0, 0, -1),
    (0, 0, 1),
];

/// Adds voxels (never below the section plane) until the set's boundary is a 2-manifold:
/// no grid edge with exactly two diagonal members around it, and around every corner both
/// the members and the non-members of its eight voxels are face-connected. Returns how
/// many voxels it added.
fn make_manifold(field: &VoxelField, member: &mut [bool]) -> usize {
    let [nx, ny, nz] = field.voxels;
    let j0 = field.layer0 as i64;
    let get = |m: &[bool], i: i64, j: i64, k: i64| -> bool {
        i >= 0
            && j >= j0
            && k >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && (k as usize) < nz
            && m[i as usize + nx * (j as usize + ny * k as usize)]
    };
    let fillable = |i: i64, j: i64, k: i64| {
        i >= 0 && j >= j0 && k >= 0 && (i as usize) < nx && (j as usize) < ny && (k as usize) < nz
    };
    let mut added = 0;
    loop {
        let mut to_add: Vec<(i64, i64, i64)> = Vec::new();
        // Every grid corner touching a member: corner (ci, cj, ck) is shared by voxels
        // (ci-1..ci, cj-1..cj, ck-1..ck).
        let mut corners: Vec<(i64, i64, i64)> = Vec::new();
        for k in 0..nz {
            for j in field.layer0..ny {
                for i in 0..nx {
                    if member[i + nx * (j + ny * k)] {
                        for (di, dj, dk) in CORNERS {
                            corners.push(((i + di) as i64, (j + dj) as i64, (k + dk) as i64));
                        }
                    }
                }
            }
        }
        corners.sort_unstable();
        corners.dedup();
        for &(ci, cj, ck) in &corners {
            let mut block = [false; 8];
            for (n, (di, dj, dk)) in CORNERS.iter().enumerate() {
                block[n] = get(
                    member,
                    ci - 1 + *di as i64,
                    cj - 1 + *dj as i64,
                    ck - 1 + *dk as i64,
                );
            }
            if !block_is_manifold(&block) {
                for (n, (di, dj, dk)) in CORNERS.iter().enumerate() {
                    let (a, b, c) = (
                        ci - 1 + *di as i64,
                        cj - 1 + *dj as i64,
                        ck - 1 + *dk as i64,
                    );
                    if !block[n] && fillable(a, b, c) {
                        to_add.push((a, b, c));
                    }
                }
            }
        }
        to_add.sort_unstable();
        to_add.dedup();
        let mut changed = false;
        for (a, b, c) in to_add {
            let v = a as usize + nx * (b as usize + ny * c as usize);
            if !member[v] {
                member[v] = true;
                added += 1;
                changed = true;
            }
        }
        if !changed {
            return added;
        }
    }
}

/// True when the boundary of the 2×2×2 block's members is a disc around the block's
/// centre corner: members and non-members each face-connected (within the block), and no
/// axis-parallel 2×2 slab with a diagonal pair (a non-manifold edge).
fn block_is_manifold(block: &[bool; 8]) -> bool {
    // Voxel n = dx + 2 dy + 4 dz; face neighbours differ in one bit.
    let connected = |want: bool| -> bool {
        let nodes: Vec<usize> = (0..8).filter(|&n| block[n] == want).collect();
        if nodes.len() <= 1 {
            return true;
        }
        let mut seen = [false; 8];
        let mut stack = vec![nodes[0]];
        seen[nodes[0]] = true;
        let mut count = 0;
        while let Some(n) = stack.pop() {
            count += 1;
            for bit in [1, 2, 4] {
                let m = n ^ bit;
                if block[m] == want && !seen[m] {
                    seen[m] = true;
                    stack.push(m);
                }
            }
        }
        count == nodes.len()
    };
    // Each of the 6 half-edges from the centre is surrounded by the 4 voxels of a slab
    // that share it: fix one axis bit, vary the other two.
    for fixed in [1usize, 2, 4] {
        let others: Vec<usize> = [1usize, 2, 4].into_iter().filter(|&b| b != fixed).collect();
        for side in [0, fixed] {
            let q = [
                block[side],
                block[side | others[0]],
                block[side | others[0] | others[1]],
                block[side | others[1]],
            ];
            if q[0] == q[2] && q[1] == q[3] && q[0] != q[1] {
                return false;
            }
        }
    }
    connected(true) && connected(false)
}

/// A voxel face: the neighbour's offset and the quad's corner offsets.
type Face = ((i64, i64, i64), [(usize, usize, usize); 4]);

/// The closed surface of the member voxels: one quad (two triangles) per face between a
/// member and a non-member, outward, vertices welded by grid corner.
fn boundary_mesh(field: &VoxelField, member: &[bool]) -> Mesh {
    let [nx, ny, nz] = field.voxels;
    let grid = &field.grid;
    let mut index = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut vid = |i: usize, j: usize, k: usize, positions: &mut Vec<DVec3>| -> u32 {
        *index.entry((i, j, k)).or_insert_with(|| {
            positions.push(grid.world(i, j, k));
            (positions.len() - 1) as u32
        })
    };
    let is = |i: i64, j: i64, k: i64| -> bool {
        i >= 0
            && j >= 0
            && k >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && (k as usize) < nz
            && member[field.index(i as usize, j as usize, k as usize)]
    };
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if !member[field.index(i, j, k)] {
                    continue;
                }
                let (a, b, c) = (i as i64, j as i64, k as i64);
                // Quads as corner offsets, counter-clockwise seen from outside.
                let faces: [Face; 6] = [
                    ((1, 0, 0), [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)]),
                    ((-1, 0, 0), [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)]),
                    ((0, 1, 0), [(0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0)]),
                    ((0, -1, 0), [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)]),
                    ((0, 0, 1), [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]),
                    ((0, 0, -1), [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)]),
                ];
                for ((di, dj, dk), quad) in faces {
                    if is(a + di, b + dj, c + dk) {
                        continue;
                    }
                    let q = quad.map(|(x, y, z)| vid(i + x, j + y, k + z, &mut positions));
                    triangles.push([q[0], q[1], q[2]]);
                    triangles.push([q[0], q[2], q[3]]);
                }
            }
        }
    }
    Mesh::new(positions, triangles)
}

/// What the paper's segmentation did, for the cut report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PaperReport {
    /// Voxels along the longest side.
    pub resolution: usize,
    /// Voxel edge, mm.
    pub voxel_mm: f64,
    /// Voxel counts x, y, z.
    pub voxels: [usize; 3],
    /// Flooded voxels in the first layer (Y1) and above (Y2).
    pub flooded: [usize; 2],
    /// Outer voxels added around the flood.
    pub dilated: usize,
    /// Voxels added to make V a manifold.
    pub filled: usize,
    /// Triangles of V.
    pub v_triangles: usize,
    /// Triangles of M1 on the section plane (its cap).
    pub cap_triangles: usize,
    /// True when V took in more than the chosen part: another region of the cut face, or
    /// a second piece above the plane.
    pub merged: bool,
    /// True when V missed part of the cut-off piece (it stayed in M2 as its own piece).
    #[serde(default)]
    pub incomplete: bool,
    /// Why `merged` or `incomplete` is set, in words.
    pub warnings: Vec<String>,
    /// Milliseconds: voxel field + flood + V (the paper's "bounding box generation").
    pub bounding_volume_ms: f64,
    /// Milliseconds: M ∩ V and M − V (the paper's "Boolean segmentation").
    pub booleans_ms: f64,
}

/// M1, M2 and the report of the paper's segmentation.
#[derive(Clone, Debug)]
pub struct PaperPieces {
    /// M ∩ V.
    pub m1: Mesh,
    /// M − V.
    pub m2: Mesh,
    /// V.
    pub v: Mesh,
    /// The report.
    pub report: PaperReport,
}

/// The paper's segmentation of `mesh` (closed, oriented) at the section of `contour`
/// (region `region` chosen), flooding from `o_mm` (a point of that region, on the plane).
#[allow(clippy::too_many_arguments)]
pub fn segment(
    mesh: &Mesh,
    sdf: &SignedDistance,
    contour: &Contour,
    region: usize,
    o_mm: DVec3,
    resolution: usize,
    engine: &dyn BooleanEngine,
    progress: &Progress,
) -> Result<PaperPieces> {
    let n = contour.frame.n;
    let t = std::time::Instant::now();
    let field = voxel_field(sdf, o_mm, n, resolution)?;
    progress.check()?;
    let bv = flood(&field)?;
    let bounding_volume_ms = t.elapsed().as_secs_f64() * 1e3;
    progress.check()?;
    let t = std::time::Instant::now();
    let m1 = engine.apply(mesh, &bv.mesh, BoolOp::Intersection)?;
    progress.check()?;
    let m2 = engine.apply(mesh, &bv.mesh, BoolOp::Difference)?;
    let booleans_ms = t.elapsed().as_secs_f64() * 1e3;

    let mut warnings = Vec::new();
    // Another region of the cut face inside V's footprint?
    let others: Vec<usize> = (0..contour.regions.len())
        .filter(|&r| r != region)
        .filter(|&r| {
            let lp = &contour.loops[contour.regions[r].outer];
            lp.points.iter().any(|p| {
                field
                    .column_of(field.grid.to_local(*p))
                    .is_some_and(|(i, k)| bv.member[field.index(i, field.layer0, k)])
            })
        })
        .collect();
    if !others.is_empty() {
        warnings.push(format!(
            "the {:.2} mm voxels merge {} other region(s) of the cut face into the cut-off piece; raise the voxel resolution or use the exact method",
            field.grid.h_mm,
            others.len()
        ));
    }
    let pieces = report::components(&m1);
    if pieces > 1 {
        warnings.push(format!(
            "the bounding volume took in {} separate pieces (a neighbouring limb within a voxel); raise the voxel resolution or use the exact method",
            pieces
        ));
    }
    let merged = !warnings.is_empty();
    // A piece of M1 outside V stays in M2 as a separate piece.
    let rest = report::components(&m2);
    let whole = report::components(mesh);
    let incomplete = rest > whole;
    if incomplete {
        warnings.push(format!(
            "part of the cut-off piece stayed outside the bounding volume (a feature thinner than the {:.2} mm voxels, or a part that curls back below the section plane, where the flood does not go): the remainder has {} separate pieces; raise the voxel resolution or use the exact method",
            field.grid.h_mm, rest
        ));
    }
    let cap_triangles = cap_triangle_count(&m1, contour);
    let report = PaperReport {
        resolution,
        voxel_mm: field.grid.h_mm,
        voxels: field.voxels,
        flooded: bv.flooded,
        dilated: bv.dilated,
        filled: bv.filled,
        v_triangles: bv.mesh.triangle_count(),
        cap_triangles,
        merged,
        incomplete,
        warnings,
        bounding_volume_ms,
        booleans_ms,
    };
    Ok(PaperPieces {
        m1,
        m2,
        v: bv.mesh,
        report,
    })
}

/// Triangles of `m` lying in the section plane with their normal along −n (a cap of M1).
pub fn cap_triangle_count(m: &Mesh, contour: &Contour) -> usize {
    let f = &contour.frame;
    let eps = crate::tolerance::SAMPLE_REL * m.bbox().diagonal().max(1.0);
    (0..m.triangle_count())
        .filter(|&t| {
            let [a, b, c] = m.corners(t);
            let on = [a, b, c].iter().all(|p| f.height(*p).abs() <= eps);
            on && (b - a).cross(c - a).dot(f.n) < 0.0
        })
        .count()
}
