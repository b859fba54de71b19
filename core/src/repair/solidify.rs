//! Solidify: the iso-surface at 1/2 of the mesh's generalized winding number.
//!
//! For inputs no local repair can close — triangle soups, overlapping shells, open scans —
//! the solid is taken to be `{p : w(p) > 1/2}`, where `w` is the generalized winding
//! number of the triangles (Jacobson, Kavan, Sorkine-Hornung 2013, "Robust Inside-Outside
//! Segmentation using Generalized Winding Numbers"): the signed solid angle the surface
//! subtends at `p`, over 4π. It is 1 inside and 0 outside a closed outward shell, adds up
//! over overlapping shells, and changes smoothly across holes, so the level set 1/2 closes
//! them where a person would.
//!
//! # Algorithm
//!
//! 1. The grid: `voxels` cells of edge `h = L / voxels` along the longest side `L` of the
//!    box of the (non-degenerate) triangles, the box padded by 2 cells on every side, so at
//!    most `(voxels + 5)³` corners.
//! 2. `w` at every corner, by the hierarchical approximation of Barill, Dickson, Schmidt,
//!    Levin, Jacobson 2018 ("Fast Winding Numbers for Soups and Clouds"): a BVH over the
//!    triangles (median split on the longest axis, at most [`LEAF_TRIANGLES`] per leaf);
//!    each node keeps its area-weighted normal sum `N = Σ ½ (b − a) × (c − a)`, its
//!    area-weighted centroid `c` and the first moment `M = Σ ½ ((b − a) × (c − a))
//!    (centroidᵢ − c)ᵀ`. A node whose centroid is farther than [`BETA`] times its radius
//!    (the largest distance from `c` to a corner of its triangles) from the query point
//!    `p` contributes its dipole term `(c − p)·N / (4π |c − p|³)` plus Barill's
//!    first-order correction from `M` (it cuts the median error on the demo bear from
//!    2e-2 to 5e-3 at about the same cost); nearer nodes are opened, and leaves are summed
//!    exactly with the solid angle of Van Oosterom & Strackee (1983).
//!
//!    Away from the surface `w` is only sampled: it is evaluated on the corners of blocks
//!    of 4³ cells first, and a block with no triangle within one cell of it whose eight
//!    corners lie on the same side of 1/2 by more than 1/4 is filled by trilinear
//!    interpolation (no flood fill: `w` is not constant away from the holes of open
//!    input). On the test models this classifies every corner exactly as evaluating all
//!    of them does, 1.7× faster at 128 voxels and 2.5× at 256. Rayon runs z-slices in
//!    parallel; every value is a fixed-order sum, so the output is deterministic.
//! 3. Inside/outside: a corner is inside when `w > 1/2`. Corners on the grid's border
//!    are always outside, so the surface closes even where `w` is still above 1/2 two
//!    cells off the box (open sheets).
//! 4. Placement: `w` is a step (0 ↔ 1) across a closed surface, so interpolating it along
//!    a grid edge would put every vertex at the edge's midpoint. Instead each corner next
//!    to a crossing carries the signed distance `±min(d, h·min(1, 2|w − 1/2|))`
//!    (negative inside), with `d` the unsigned distance to the input: on closed parts the
//!    vertex lands on the input surface (exact for a plane), across holes, where `d` is
//!    large and `w` smooth, it falls back to interpolating `w`. Only the placement uses
//!    `d`: which corners are inside is decided by `w` alone. Values are kept at least
//!    [`SOLIDIFY_OFFSET_REL`]` · h` from 0.
//! 5. [`marching_tetrahedra`] at 0 (outward toward larger values, i.e. toward outside),
//!    welded at [`SAMPLE_REL`]` · h` (dropping faces that become degenerate by index). The
//!    result is a closed, consistently oriented 2-manifold with positive volume.
//!
//! An input with negative signed volume (inside out) has `w ≈ −1` in its interior; its
//! winding number is negated first, so it solidifies the same as when turned.
//!
//! # Cost
//!
//! Memory: about 9 bytes per grid corner (the `f64` field and one inside flag), at most
//! `9 (voxels + 5)³` bytes — 21 MB at 128 voxels, 530 MB at 384 — plus about 300 bytes
//! per input triangle (its copy and the two BVHs) and the output mesh (on the order of
//! `voxels²` triangles).
//!
//! Time: dominated by the corners near the surface (about `voxels²` of them), each
//! `O(log F)` node visits plus the nearby leaves: about 2 s for the 27k-triangle demo bear
//! at 128 voxels on a shared 2-core machine, and hardly more for 110k triangles.
//!
//! # Limits
//!
//! Features thinner than about one voxel are lost or thickened to a voxel; sharp edges
//! are rounded within one voxel; the output has on the order of `voxels²` triangles
//! whatever the input had. Inward-facing shells count as cavities (they subtract from
//! `w`), as in Jacobson et al. The hierarchical `w` is off by up to a few 1e-2 near the
//! surface (median 5e-3 on the bear): harmless for closed parts and soups, where `w` is
//! 0, 1, 2…, and a slight shift of the surface spanning a hole.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::{Fix, RepairReport};
use crate::collision::marching_tetrahedra;
use crate::error::{Error, Result};
use crate::mesh::bvh::Bvh;
use crate::mesh::Mesh;
use crate::sdf::GridFrame;
use crate::tolerance::{Tolerances, SAMPLE_REL, SOLIDIFY_OFFSET_REL};

/// Fewest voxels along the longest side that [`solidify`] accepts.
pub const MIN_VOXELS: usize = *crate::limits::SOLIDIFY_VOXELS.start();
/// Most voxels along the longest side that [`solidify`] accepts (bounds memory: about
/// 530 MB of grid at this setting).
pub const MAX_VOXELS: usize = *crate::limits::SOLIDIFY_VOXELS.end();
/// The voxels along the longest side when the user gives none.
pub const DEFAULT_VOXELS: usize = 128;

/// A BVH node is replaced by its dipole when the query point is farther from its centroid
/// than this times its radius (Barill et al. 2018 use 2).
pub const BETA: f64 = 2.0;
/// Most triangles in one leaf of the winding-number BVH.
pub const LEAF_TRIANGLES: usize = 8;

/// Padding of the grid around the box, in cells (so the surface closes).
const PAD_CELLS: usize = 2;
/// Edge of the blocks [`winding_field`] fills by interpolation away from the surface, in
/// cells.
const BLOCK: usize = 4;
/// A block is interpolated only when its corners' winding numbers are all farther than
/// this from 1/2 (on the same side).
const SMOOTH_MARGIN: f64 = 0.25;

/// Replaces `mesh` by the closed solid `{w > 1/2}` of its generalized winding number `w`,
/// sampled with `voxels` cells along its box's longest side (see the module docs).
///
/// Returns the new mesh — closed, consistently oriented outward, positive volume, mm — and
/// a report with one [`Fix::Solidified`]: `volume_before_mm3` is the absolute signed
/// volume of the input's triangles (only indicative when the input is open or has
/// overlapping shells, where "the volume it encloses" is not defined),
/// `volume_after_mm3` the output's volume.
///
/// Errors: `voxels` outside [`MIN_VOXELS`]`..=`[`MAX_VOXELS`] (`Error::Invalid`); a
/// triangle index out of range, a non-finite vertex, no triangle with area, or nothing
/// with `w > 1/2` at this resolution (`Error::BadMesh`). Never panics.
pub fn solidify(mesh: &Mesh, voxels: usize) -> Result<(Mesh, RepairReport)> {
    crate::limits::voxels(voxels, crate::limits::SOLIDIFY_VOXELS, "solidify voxels")?;
    let input = Input::new(mesh)?;
    let tree = WindingTree::build(&input.tris);
    let orient = if input.signed_volume < 0.0 { -1.0 } else { 1.0 };

    let grid = grid_for(&input, voxels);
    let h = grid.h_mm;
    let [nx, ny, nz] = grid.corners;
    let slice = nx * ny;

    // 2. The winding number at every corner.
    let closest = Bvh::build(&input.mesh);
    let mut values = winding_field(&tree, &closest, &input.mesh, &grid, orient, true);
    // 3. Inside flags; the border is outside.
    let inside: Vec<bool> = values
        .par_iter()
        .enumerate()
        .map(|(n, &w)| {
            let (i, j, k) = (n % nx, (n / nx) % ny, n / slice);
            let border = i == 0 || j == 0 || k == 0 || i + 1 == nx || j + 1 == ny || k + 1 == nz;
            !border && w > 0.5
        })
        .collect();

    // 4. Signed distances at the corners next to a crossing; ±h elsewhere.
    let min_offset = SOLIDIFY_OFFSET_REL * h;
    values.par_iter_mut().enumerate().for_each(|(n, v)| {
        let (i, j, k) = (n % nx, (n / nx) % ny, n / slice);
        let here = inside[n];
        let sign = if here { -1.0 } else { 1.0 };
        let mut crossing = false;
        'scan: for dk in [-1i64, 0, 1] {
            for dj in [-1i64, 0, 1] {
                for di in [-1i64, 0, 1] {
                    let (a, b, c) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
                    if a < 0 || b < 0 || c < 0 {
                        continue;
                    }
                    let (a, b, c) = (a as usize, b as usize, c as usize);
                    if a < nx && b < ny && c < nz && inside[grid.index(a, b, c)] != here {
                        crossing = true;
                        break 'scan;
                    }
                }
            }
        }
        let m = if crossing {
            let cap = h * (2.0 * (*v - 0.5).abs()).min(1.0);
            closest
                .closest_point(&input.mesh, grid.world(i, j, k), cap)
                .map_or(cap, |c| c.distance_mm.min(cap))
        } else {
            h
        };
        *v = sign * m.max(min_offset);
    });
    drop(inside);

    // 5. The surface.
    let mut out = marching_tetrahedra(&grid, &values, 0.0);
    drop(values);
    out.weld(SAMPLE_REL * h);
    if out.is_empty() {
        return Err(Error::BadMesh(format!(
            "solidify found nothing inside at {voxels} voxels (the winding number never \
             exceeds 1/2: an open sheet, or features thinner than a voxel of {h:.3} mm); \
             raise the voxels or close the surface"
        )));
    }
    let volume_after = out.signed_volume();
    let mut report = RepairReport::default();
    report.push(Fix::Solidified {
        voxels,
        volume_before_mm3: input.signed_volume.abs(),
        volume_after_mm3: volume_after,
    });
    Ok((out, report))
}

/// The sampling grid: `voxels` cells along the longest side of the input's box, the box
/// padded by [`PAD_CELLS`] on every side (world axes; at most `voxels + 5` corners along
/// each axis).
fn grid_for(input: &Input, voxels: usize) -> GridFrame {
    let size = input.max - input.min;
    let h = size.max_element() / voxels as f64;
    let cells = |s: f64| ((s / h).ceil() as usize).clamp(1, voxels) + 2 * PAD_CELLS;
    GridFrame {
        origin_mm: input.min - DVec3::splat(PAD_CELLS as f64 * h),
        axes: DMat3::IDENTITY,
        min_local_mm: DVec3::ZERO,
        h_mm: h,
        corners: [cells(size.x) + 1, cells(size.y) + 1, cells(size.z) + 1],
    }
}

/// `orient · w` at every corner of `grid` (x fastest), z-slices in parallel.
///
/// With `skip_smooth`, `w` is first evaluated on the corners of blocks of [`BLOCK`]³ cells;
/// a block with no triangle within one block edge of it (checked with `closest`, a BVH
/// over `mesh`) and all eight block corners on the same side of 1/2 by more than
/// [`SMOOTH_MARGIN`] is filled by trilinear interpolation, and only the other blocks are
/// evaluated corner by corner. Away from the surface `w` is harmonic, and its level sets
/// there curve on the scale of the distance to the surface, so a level set that no block
/// corner sees would have to pass within one block edge of the input.
fn winding_field(
    tree: &WindingTree,
    closest: &Bvh,
    mesh: &Mesh,
    grid: &GridFrame,
    orient: f64,
    skip_smooth: bool,
) -> Vec<f64> {
    let [nx, ny, nz] = grid.corners;
    let slice = nx * ny;
    let eval = |i: usize, j: usize, k: usize, stack: &mut Vec<u32>| {
        orient * tree.winding(grid.world(i, j, k), stack)
    };
    // Block corners along each axis: 0, B, 2B, … and the last corner.
    let lattice = |n: usize| -> Vec<usize> {
        let mut v: Vec<usize> = (0..n).step_by(BLOCK).collect();
        if v.last() != Some(&(n - 1)) {
            v.push(n - 1);
        }
        v
    };
    let (lx, ly, lz) = (lattice(nx), lattice(ny), lattice(nz));
    let (cx, cy) = (lx.len(), ly.len());
    let coarse: Vec<f64> = if skip_smooth {
        (0..lz.len())
            .into_par_iter()
            .flat_map_iter(|c| {
                let mut stack = Vec::with_capacity(64);
                let mut out = Vec::with_capacity(cx * cy);
                for &j in &ly {
                    for &i in &lx {
                        out.push(eval(i, j, lz[c], &mut stack));
                    }
                }
                out
            })
            .collect()
    } else {
        Vec::new()
    };
    let coarse_at = |a: usize, b: usize, c: usize| coarse[a + cx * (b + cy * c)];
    // Per block: smooth (interpolate) or not.
    let (bx, by, bz) = (cx - 1, cy - 1, lz.len() - 1);
    let smooth: Vec<bool> = if skip_smooth {
        (0..bx * by * bz)
            .into_par_iter()
            .map(|n| {
                let (a, b, c) = (n % bx, (n / bx) % by, n / (bx * by));
                let w: [f64; 8] = std::array::from_fn(|q| {
                    coarse_at(a + (q & 1), b + ((q >> 1) & 1), c + (q >> 2))
                });
                let side = w[0] > 0.5;
                if !w
                    .iter()
                    .all(|&v| (v - 0.5).abs() > SMOOTH_MARGIN && (v > 0.5) == side)
                {
                    return false;
                }
                let lo = grid.world(lx[a], ly[b], lz[c]);
                let hi = grid.world(lx[a + 1], ly[b + 1], lz[c + 1]);
                let reach = 0.5 * (hi - lo).length() + grid.h_mm;
                closest
                    .closest_point(mesh, (lo + hi) * 0.5, reach)
                    .is_none()
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut values = vec![0.0f64; grid.len()];
    values
        .par_chunks_mut(slice)
        .enumerate()
        .for_each(|(k, out)| {
            let mut stack = Vec::with_capacity(64);
            let c = (k / BLOCK).min(bz.saturating_sub(1));
            for j in 0..ny {
                let b = (j / BLOCK).min(by.saturating_sub(1));
                for i in 0..nx {
                    let a = (i / BLOCK).min(bx.saturating_sub(1));
                    out[i + nx * j] = if skip_smooth && smooth[a + bx * (b + by * c)] {
                        let t = DVec3::new(
                            (i - lx[a]) as f64 / (lx[a + 1] - lx[a]) as f64,
                            (j - ly[b]) as f64 / (ly[b + 1] - ly[b]) as f64,
                            (k - lz[c]) as f64 / (lz[c + 1] - lz[c]) as f64,
                        );
                        let at =
                            |da: usize, db: usize, dc: usize| coarse_at(a + da, b + db, c + dc);
                        let lerp = |u: f64, v: f64, s: f64| u + (v - u) * s;
                        let x00 = lerp(at(0, 0, 0), at(1, 0, 0), t.x);
                        let x10 = lerp(at(0, 1, 0), at(1, 1, 0), t.x);
                        let x01 = lerp(at(0, 0, 1), at(1, 0, 1), t.x);
                        let x11 = lerp(at(0, 1, 1), at(1, 1, 1), t.x);
                        lerp(lerp(x00, x10, t.y), lerp(x01, x11, t.y), t.z)
                    } else {
                        eval(i, j, k, &mut stack)
                    };
                }
            }
        });
    values
}

/// The input's triangles with area, checked.
struct Input {
    /// Corners of every kept triangle, mm.
    tris: Vec<[DVec3; 3]>,
    /// The same triangles as a mesh (for closest-point queries).
    mesh: Mesh,
    /// Box of the kept triangles, mm.
    min: DVec3,
    max: DVec3,
    /// Signed volume of the kept triangles, mm³.
    signed_volume: f64,
}

impl Input {
    fn new(mesh: &Mesh) -> Result<Input> {
        let n = mesh.positions.len();
        let mut min = DVec3::splat(f64::INFINITY);
        let mut max = DVec3::splat(f64::NEG_INFINITY);
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for &v in tri {
                let p = mesh.positions.get(v as usize).ok_or_else(|| {
                    Error::BadMesh(format!(
                        "triangle {t} uses vertex {v}, but there are only {n} vertices"
                    ))
                })?;
                if !p.is_finite() {
                    return Err(Error::BadMesh(format!(
                        "vertex {v} is not a finite point ({p}); fix the file"
                    )));
                }
                min = min.min(*p);
                max = max.max(*p);
            }
        }
        let diagonal = (max - min).length();
        if mesh.triangles.is_empty() || !diagonal.is_finite() || diagonal <= 0.0 {
            return Err(Error::BadMesh(
                "solidify needs triangles with area; the mesh has none".into(),
            ));
        }
        let min_area2 = {
            let a = Tolerances::default().degenerate_area_rel * diagonal * diagonal;
            4.0 * a * a
        };
        let mut tris = Vec::with_capacity(mesh.triangles.len());
        let mut kept = Vec::with_capacity(mesh.triangles.len());
        for tri in &mesh.triangles {
            let c = tri.map(|v| mesh.positions[v as usize]);
            if (c[1] - c[0]).cross(c[2] - c[0]).length_squared() > min_area2 {
                tris.push(c);
                kept.push(*tri);
            }
        }
        if tris.is_empty() {
            return Err(Error::BadMesh(
                "solidify needs triangles with area; every triangle is degenerate".into(),
            ));
        }
        let (mut min, mut max) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for c in tris.iter().flatten() {
            min = min.min(*c);
            max = max.max(*c);
        }
        let center = (min + max) * 0.5;
        let signed_volume = tris
            .iter()
            .map(|[a, b, c]| (*a - center).dot((*b - center).cross(*c - center)))
            .sum::<f64>()
            / 6.0;
        Ok(Input {
            tris,
            mesh: Mesh::new(mesh.positions.clone(), kept),
            min,
            max,
            signed_volume,
        })
    }
}

/// One node of the winding-number BVH.
#[derive(Clone, Copy, Debug)]
struct Node {
    /// Area-weighted centroid of the node's triangles, mm.
    center: DVec3,
    /// Σ ½ (b − a) × (c − a) over the node's triangles (area times unit normal), mm².
    normal: DVec3,
    /// Σ (½ (b − a) × (c − a)) (centroid − center)ᵀ over the node's triangles, mm³: the
    /// first-order term of the expansion about `center`.
    moment: DMat3,
    /// (β · radius)², mm²: the dipole is used beyond this squared distance from `center`.
    far2: f64,
    /// Leaf: `start..start + count` into the tree's triangles. Inner (`count == 0`): the
    /// children are `left` and `right`.
    left: u32,
    right: u32,
    start: u32,
    count: u32,
}

impl Node {
    /// The node's solid angle, steradians, seen from `p = center − d` (`r2 = |d|²` > 0):
    /// `Ω ≈ N·g(d) + Σ_jk M_jk ∂_k g_j(d)` with `g(r) = r / |r|³`.
    fn far_field(&self, d: DVec3, r2: f64) -> f64 {
        let r3 = r2 * r2.sqrt();
        let m = &self.moment;
        let trace = m.x_axis.x + m.y_axis.y + m.z_axis.z;
        (self.normal.dot(d) + trace) / r3 - 3.0 * d.dot(*m * d) / (r3 * r2)
    }
}

/// The hierarchy of Barill et al. 2018 over a triangle soup: winding numbers in about
/// `O(log F)` per query away from the surface.
struct WindingTree {
    nodes: Vec<Node>,
    /// The triangles, in leaf order.
    tris: Vec<[DVec3; 3]>,
}

impl WindingTree {
    /// Builds the tree over `tris` (each with nonzero area). Deterministic.
    fn build(tris: &[[DVec3; 3]]) -> WindingTree {
        let centroids: Vec<DVec3> = tris.iter().map(|[a, b, c]| (*a + *b + *c) / 3.0).collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_TRIANGLES + 2);
        if !tris.is_empty() {
            build_node(&mut nodes, tris, &centroids, &mut order, 0);
        }
        WindingTree {
            nodes,
            tris: order.iter().map(|&t| tris[t as usize]).collect(),
        }
    }

    /// Generalized winding number at `p` (1 inside a closed outward shell, 0 outside).
    /// `stack` is scratch space.
    fn winding(&self, p: DVec3, stack: &mut Vec<u32>) -> f64 {
        let mut omega = 0.0;
        stack.clear();
        if !self.nodes.is_empty() {
            stack.push(0);
        }
        while let Some(ni) = stack.pop() {
            let Some(node) = self.nodes.get(ni as usize) else {
                continue;
            };
            let d = node.center - p;
            let r2 = d.length_squared();
            if r2 > node.far2 {
                omega += node.far_field(d, r2);
            } else if node.count > 0 {
                let (s, e) = (node.start as usize, (node.start + node.count) as usize);
                for t in self.tris.get(s..e).unwrap_or(&[]) {
                    omega += solid_angle(t, p);
                }
            } else {
                stack.push(node.right);
                stack.push(node.left);
            }
        }
        omega / (4.0 * std::f64::consts::PI)
    }

    /// The exact winding number at `p` (O(F): for tests).
    #[cfg(test)]
    fn winding_naive(&self, p: DVec3) -> f64 {
        self.tris.iter().map(|t| solid_angle(t, p)).sum::<f64>() / (4.0 * std::f64::consts::PI)
    }
}

/// Builds the node over `order[..]` (indices into `tris`, whose leaf order starts at
/// `start`) and returns its index.
fn build_node(
    nodes: &mut Vec<Node>,
    tris: &[[DVec3; 3]],
    centroids: &[DVec3],
    order: &mut [u32],
    start: usize,
) -> u32 {
    let mut area_sum = 0.0;
    let mut weighted = DVec3::ZERO;
    let mut normal = DVec3::ZERO;
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &t in order.iter() {
        let [a, b, c] = tris[t as usize];
        let n = 0.5 * (b - a).cross(c - a);
        let area = n.length();
        area_sum += area;
        weighted += centroids[t as usize] * area;
        normal += n;
        lo = lo.min(centroids[t as usize]);
        hi = hi.max(centroids[t as usize]);
    }
    let center = if area_sum > 0.0 {
        weighted / area_sum
    } else {
        (lo + hi) * 0.5
    };
    let radius2 = order
        .iter()
        .flat_map(|&t| tris[t as usize])
        .map(|q| (q - center).length_squared())
        .fold(0.0, f64::max);
    let mut moment = DMat3::ZERO;
    for &t in order.iter() {
        let [a, b, c] = tris[t as usize];
        let n = 0.5 * (b - a).cross(c - a);
        let dl = centroids[t as usize] - center;
        // M += n dlᵀ: column k is n * dl[k].
        moment += DMat3::from_cols(n * dl.x, n * dl.y, n * dl.z);
    }
    let id = nodes.len();
    nodes.push(Node {
        center,
        normal,
        moment,
        far2: BETA * BETA * radius2,
        left: 0,
        right: 0,
        start: start as u32,
        count: order.len() as u32,
    });
    if order.len() > LEAF_TRIANGLES {
        let ext = hi - lo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| {
            centroids[a as usize][axis]
                .total_cmp(&centroids[b as usize][axis])
                .then(a.cmp(&b))
        });
        let (l, r) = order.split_at_mut(mid);
        let left = build_node(nodes, tris, centroids, l, start);
        let right = build_node(nodes, tris, centroids, r, start + mid);
        let node = &mut nodes[id];
        node.left = left;
        node.right = right;
        node.count = 0;
    }
    id as u32
}

/// Signed solid angle of triangle `t` seen from `p`, steradians (Van Oosterom & Strackee
/// 1983): positive when `p` is on the back side of the counter-clockwise triangle (inside
/// an outward shell), in (−2π, 2π].
fn solid_angle(t: &[DVec3; 3], p: DVec3) -> f64 {
    let (a, b, c) = (t[0] - p, t[1] - p, t[2] - p);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let det = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * det.atan2(den)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// An axis-aligned cube from `lo` with edge `s`, outward.
    fn cube(lo: DVec3, s: f64) -> Mesh {
        let p: Vec<DVec3> = (0..8)
            .map(|c| lo + s * DVec3::new((c & 1) as f64, ((c >> 1) & 1) as f64, (c >> 2) as f64))
            .collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh::new(p, t)
    }

    /// An icosphere of radius `r` around `c`, subdivided `n` times, outward.
    fn sphere(c: DVec3, r: f64, n: usize) -> Mesh {
        let g = (1.0 + 5f64.sqrt()) / 2.0;
        let p = [
            (-1.0, g, 0.0),
            (1.0, g, 0.0),
            (-1.0, -g, 0.0),
            (1.0, -g, 0.0),
            (0.0, -1.0, g),
            (0.0, 1.0, g),
            (0.0, -1.0, -g),
            (0.0, 1.0, -g),
            (g, 0.0, -1.0),
            (g, 0.0, 1.0),
            (-g, 0.0, -1.0),
            (-g, 0.0, 1.0),
        ];
        let t = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        let mut m = Mesh::new(p.iter().map(|&(x, y, z)| DVec3::new(x, y, z)).collect(), t);
        for _ in 0..n {
            m = m.subdivided();
        }
        for q in &mut m.positions {
            *q = c + q.normalize() * r;
        }
        m
    }

    /// Every undirected edge in exactly two faces, once in each direction.
    fn is_closed(m: &Mesh) -> bool {
        let mut e: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &m.triangles {
            for i in 0..3 {
                *e.entry((t[i], t[(i + 1) % 3])).or_default() += 1;
            }
        }
        !m.is_empty()
            && e.iter()
                .all(|(&(a, b), &n)| n == 1 && e.get(&(b, a)) == Some(&1))
    }

    /// A small deterministic generator (xorshift64*), uniform in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Exact volume of a union of axis-aligned boxes (coordinate compression).
    fn union_volume(boxes: &[(DVec3, DVec3)]) -> f64 {
        let axis = |f: fn(DVec3) -> f64| {
            let mut v: Vec<f64> = boxes.iter().flat_map(|b| [f(b.0), f(b.1)]).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        };
        let (xs, ys, zs) = (axis(|p| p.x), axis(|p| p.y), axis(|p| p.z));
        let mut vol = 0.0;
        for x in xs.windows(2) {
            for y in ys.windows(2) {
                for z in zs.windows(2) {
                    let c = DVec3::new(x[0] + x[1], y[0] + y[1], z[0] + z[1]) * 0.5;
                    if boxes
                        .iter()
                        .any(|b| c.cmpgt(b.0).all() && c.cmplt(b.1).all())
                    {
                        vol += (x[1] - x[0]) * (y[1] - y[0]) * (z[1] - z[0]);
                    }
                }
            }
        }
        vol
    }

    fn bear() -> Mesh {
        crate::mesh::io::load_bytes(
            crate::demo::BEAR_OBJ,
            Some(crate::mesh::io::Format::Obj),
            std::path::Path::new("bear.obj"),
        )
        .expect("the demo bear loads")
    }

    fn fix_of(r: &RepairReport) -> (usize, f64, f64) {
        match r.fixes.as_slice() {
            [Fix::Solidified {
                voxels,
                volume_before_mm3,
                volume_after_mm3,
            }] => (*voxels, *volume_before_mm3, *volume_after_mm3),
            other => panic!("expected one Solidified fix, got {other:?}"),
        }
    }

    #[test]
    fn winding_number_of_a_cube_is_one_inside_zero_outside() {
        let m = cube(DVec3::ZERO, 10.0)
            .subdivided()
            .subdivided()
            .subdivided();
        let input = Input::new(&m).expect("a valid cube");
        let tree = WindingTree::build(&input.tris);
        assert!(tree.nodes.len() > 1, "the cube's tree has inner nodes");
        let mut stack = Vec::new();
        let mut rng = Rng(7);
        for _ in 0..300 {
            let q = DVec3::new(rng.next(), rng.next(), rng.next());
            // Exact (naive) sum: 1 inside, 0 outside, near the faces too.
            let inside = DVec3::splat(0.05) + q * 9.9;
            let outside = DVec3::new(10.05 + rng.next(), q.y * 10.0, q.z * 10.0);
            assert!((tree.winding_naive(inside) - 1.0).abs() < 1e-9);
            assert!(tree.winding_naive(outside).abs() < 1e-9);
            // Hierarchical near the surface: many nodes just beyond β radii, each good
            // to about 1 % at first order, leave a few 1e-2.
            let w = tree.winding(inside, &mut stack);
            assert!((w - 1.0).abs() < 5e-2, "inside {inside}: {w}");
            let w = tree.winding(outside, &mut stack);
            assert!(w.abs() < 5e-2, "outside {outside}: {w}");
            // Far points: hierarchical against the naive sum.
            let dir = (q - DVec3::splat(0.5)).normalize_or(DVec3::X);
            let far = DVec3::splat(5.0) + dir * (12.0 + 40.0 * rng.next());
            let (w, exact) = (tree.winding(far, &mut stack), tree.winding_naive(far));
            assert!((w - exact).abs() < 1e-2, "far {far}: {w} vs naive {exact}");
            // Very near a face, the leaves there are summed exactly.
            let skin = DVec3::new(q.x * 10.0, q.y * 10.0, 10.0 - 1e-3);
            let w = tree.winding(skin, &mut stack);
            assert!((w - 1.0).abs() < 5e-2, "just inside the top {skin}: {w}");
        }
        // Far away the whole cube is one dipole (no recursion), and ≈ 0.
        let p = DVec3::new(300.0, -200.0, 150.0);
        assert!(tree.nodes[0].far2 < (tree.nodes[0].center - p).length_squared());
        assert!(tree.winding(p, &mut stack).abs() < 1e-6);
    }

    #[test]
    fn first_order_term_beats_the_dipole_and_decays_faster() {
        // A spherical cap: an open, curved patch, so N, c and M all matter.
        let m = sphere(DVec3::ZERO, 1.0, 2);
        let mut cap = m.clone();
        cap.triangles.retain(|t| m.positions[t[0] as usize].z > 0.3);
        let input = Input::new(&cap).expect("a cap");
        let tree = WindingTree::build(&input.tris);
        let root = tree.nodes[0];
        let radius = root.far2.sqrt() / BETA;
        let errors: Vec<(f64, f64)> = [2.0, 4.0, 8.0]
            .iter()
            .map(|&k| {
                let p = root.center + DVec3::new(0.3, -0.5, 0.8).normalize() * k * radius;
                let d = root.center - p;
                let r2 = d.length_squared();
                let dipole = root.normal.dot(d) / (r2 * r2.sqrt());
                let exact: f64 = tree.tris.iter().map(|t| solid_angle(t, p)).sum();
                (
                    (dipole - exact).abs(),
                    (root.far_field(d, r2) - exact).abs(),
                )
            })
            .collect();
        for (i, &(e0, e1)) in errors.iter().enumerate() {
            assert!(
                e1 < e0 / 10.0,
                "at {} radii: dipole {e0}, first order {e1}",
                2 << i
            );
        }
        // The dipole's error falls as d⁻³, the first-order one at least as d⁻⁴.
        for w in errors.windows(2) {
            assert!(
                w[1].0 < w[0].0 / 6.0 && w[1].1 < w[0].1 / 14.0,
                "{errors:?}"
            );
        }
    }

    #[test]
    fn hierarchical_winding_number_of_the_bear_is_close_to_the_naive_sum() {
        let bear = bear();
        let input = Input::new(&bear).expect("the bear");
        let tree = WindingTree::build(&input.tris);
        let mut stack = Vec::new();
        let mut rng = Rng(3);
        let mut errors: Vec<f64> = (0..400)
            .map(|_| {
                let q = DVec3::new(rng.next(), rng.next(), rng.next());
                let p = input.min + (input.max - input.min) * q;
                (tree.winding(p, &mut stack) - tree.winding_naive(p)).abs()
            })
            .collect();
        errors.sort_by(f64::total_cmp);
        let (median, max) = (errors[200], errors[399]);
        println!("bear: hierarchical error median {median:.1e}, max {max:.1e}");
        assert!(median < 1e-2 && max < 0.1, "median {median}, max {max}");
    }

    #[test]
    fn skipping_smooth_blocks_classifies_like_evaluating_every_corner() {
        let mut soup = Mesh::default();
        let mut rng = Rng(11);
        for _ in 0..6 {
            let c = DVec3::new(rng.next(), rng.next(), rng.next()) * 20.0;
            soup.append(&sphere(c, 6.0 + 4.0 * rng.next(), 2));
        }
        let mut open = sphere(DVec3::ZERO, 20.0, 3);
        let p = open.positions.clone();
        open.triangles.retain(|t| p[t[0] as usize].z < 14.0);
        for (m, voxels) in [(&soup, 48usize), (&open, 64)] {
            let input = Input::new(m).expect("valid");
            let tree = WindingTree::build(&input.tris);
            let bvh = Bvh::build(&input.mesh);
            let grid = grid_for(&input, voxels);
            let fast = winding_field(&tree, &bvh, &input.mesh, &grid, 1.0, true);
            let full = winding_field(&tree, &bvh, &input.mesh, &grid, 1.0, false);
            let differ = fast
                .iter()
                .zip(&full)
                .filter(|(a, b)| (**a > 0.5) != (**b > 0.5));
            assert_eq!(differ.count(), 0);
            let interpolated = fast.iter().zip(&full).filter(|(a, b)| a != b).count();
            assert!(
                interpolated > grid.len() / 4,
                "{interpolated} of {}",
                grid.len()
            );
        }
    }

    #[test]
    fn soup_of_overlapping_cubes_becomes_their_union() {
        let mut rng = Rng(0x5eed);
        let mut soup = Mesh::default();
        let mut boxes = Vec::new();
        for _ in 0..32 {
            let lo = DVec3::new(rng.next(), rng.next(), rng.next()) * 30.0;
            let s = 8.0 + 10.0 * rng.next();
            soup.append(&cube(lo, s));
            boxes.push((lo, lo + DVec3::splat(s)));
        }
        let truth = union_volume(&boxes);
        let (out, report) = solidify(&soup, 96).expect("solidify the soup");
        assert!(is_closed(&out), "the union is closed");
        let v = out.signed_volume();
        assert!(v > 0.0);
        println!(
            "soup: volume {v:.1} vs union {truth:.1} mm³ ({:+.2} %)",
            100.0 * (v / truth - 1.0)
        );
        assert!(
            (v - truth).abs() < 0.05 * truth,
            "volume {v} vs union {truth}"
        );
        let (voxels, before, after) = fix_of(&report);
        assert_eq!(voxels, 96);
        assert!(
            before > truth,
            "the soup counts overlaps twice: {before} vs {truth}"
        );
        assert_eq!(after, v);
    }

    #[test]
    fn open_sphere_is_closed_again() {
        let closed = sphere(DVec3::new(3.0, -2.0, 1.0), 20.0, 3);
        let truth = closed.signed_volume();
        let mut open = closed.clone();
        let mut removed = 0;
        let mut n = 0;
        open.triangles.retain(|t| {
            n += 1;
            let c = (closed.positions[t[0] as usize] - DVec3::new(3.0, -2.0, 1.0)) / 20.0;
            let keep = c.z < 0.9 && n % 37 != 0;
            removed += usize::from(!keep);
            keep
        });
        assert!(removed > 20);
        assert!(!is_closed(&open));
        let (out, _) = solidify(&open, 64).expect("solidify the open sphere");
        assert!(is_closed(&out));
        let v = out.signed_volume();
        println!(
            "open sphere: volume {v:.1} vs closed {truth:.1} mm³ ({:+.2} %)",
            100.0 * (v / truth - 1.0)
        );
        assert!(
            (v - truth).abs() < 0.05 * truth,
            "volume {v} vs closed {truth}"
        );
    }

    #[test]
    fn inside_out_input_solidifies_the_same() {
        let mut m = sphere(DVec3::ZERO, 10.0, 2);
        let (a, _) = solidify(&m, 32).expect("outward");
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
        let (b, _) = solidify(&m, 32).expect("inside out");
        assert!(is_closed(&a) && is_closed(&b));
        let (va, vb) = (a.signed_volume(), b.signed_volume());
        assert!(va > 0.0 && (va - vb).abs() < 1e-6 * va, "{va} vs {vb}");
    }

    #[test]
    fn demo_bear_at_128_voxels_keeps_its_volume() {
        let bear = bear();
        let truth = bear.signed_volume();
        let t0 = std::time::Instant::now();
        let (out, report) = solidify(&bear, 128).expect("solidify the bear");
        println!(
            "bear ({} triangles) at 128 voxels: {:.2} s, {} triangles out; {report}",
            bear.triangle_count(),
            t0.elapsed().as_secs_f64(),
            out.triangle_count()
        );
        assert!(is_closed(&out));
        let v = out.signed_volume();
        println!(
            "bear: volume {v:.4} vs {truth:.4} mm³ ({:+.2} %), box {:?}",
            100.0 * (v / truth - 1.0),
            bear.bbox().size()
        );
        assert!((v - truth).abs() < 0.03 * truth, "volume {v} vs {truth}");
        let (_, before, _) = fix_of(&report);
        assert!((before - truth).abs() < 1e-6 * truth);
        // Deterministic.
        let (again, _) = solidify(&bear, 128).expect("again");
        assert!(again == out, "the same input gives the same mesh");
    }

    #[test]
    fn voxels_out_of_range_and_bad_input_are_refused() {
        let m = cube(DVec3::ZERO, 1.0);
        for v in [0, 15, 385, usize::MAX] {
            let e = solidify(&m, v).expect_err("out of range").to_string();
            assert!(e.contains("16 to 384") && e.contains(&v.to_string()), "{e}");
        }
        assert!(solidify(&m, 16).is_ok() && solidify(&m, 384 / 8).is_ok());
        assert!(solidify(&Mesh::default(), 64).is_err());
        let bad_index = Mesh::new(m.positions.clone(), vec![[0, 1, 99]]);
        assert!(solidify(&bad_index, 64).is_err());
        let mut nan = m.clone();
        nan.positions[3].x = f64::NAN;
        assert!(solidify(&nan, 64).is_err());
        // A single open triangle encloses nothing.
        let sheet = Mesh::new(m.positions.clone(), vec![[0, 1, 2]]);
        assert!(solidify(&sheet, 32).is_err());
    }

    /// Timings (run with `--release --ignored --nocapture`).
    #[test]
    #[ignore]
    fn solidify_timings() {
        let bear = bear();
        let big = bear.subdivided();
        for (name, m, v) in [
            ("bear", &bear, 96),
            ("bear", &bear, 128),
            ("bear/4", &big, 128),
        ] {
            let t0 = std::time::Instant::now();
            let (out, _) = solidify(m, v).expect("solidify");
            println!(
                "{name} ({} triangles) at {v} voxels: {:.2} s ({} triangles out)",
                m.triangle_count(),
                t0.elapsed().as_secs_f64(),
                out.triangle_count()
            );
        }
    }
}
