//! Self-intersections resolved in a slab around them: the robust rebuild runs on the few
//! triangles near the intersecting pairs, and every other triangle is kept bit-identical.
//!
//! # Why a slab is exact
//!
//! The rebuild keeps `{w ≥ 1}`, `w` the winding number of the closed mesh `M`. Cut `M` by
//! two parallel planes `x_k = lo` and `x_k = hi` (`k` an axis) into the part below `B`,
//! the slab `S` and the part above `T`, and close the slab's surface with flat caps on
//! both planes. For a point `p` in the slab, the winding number of the capped slab equals
//! `w(p)`: the capped `B` lies below `lo`, so its winding number at `p` is 0 (a ray from
//! `p` upward never meets it), which makes the winding number of `B`'s open surface at `p`
//! that of the cap, and the same holds for `T`. So the rebuild of the capped slab is exactly
//! `{w ≥ 1} ∩ slab`, the whole-mesh rebuild restricted to the slab.
//!
//! Outside the slab the whole-mesh rebuild keeps `B` and `T` as they are provided no
//! surface patch the rebuild removes or keeps crosses a plane. The removed patches are
//! bounded by the intersection curves, which lie inside the slab, so one that leaves the
//! slab crosses a plane, and there `w` takes a value other than 0 and 1 (both sides of a
//! removed patch are inside, or both outside). On a plane, `w` is the 2D winding number of
//! the section's loops. So each cap is triangulated (a constrained Delaunay triangulation
//! of the section's loops) with its faces' winding numbers flooded across the loop edges,
//! and the slab is used only when every face has winding 0 or the same ±1. Otherwise the
//! slab is widened and tried again, and after a few tries the caller rebuilds the whole
//! mesh.
//!
//! # Steps
//!
//! 1. The triangles of the pairs, their extents along each axis, merged into clusters
//!    (intervals closer than two margins join); the axis whose clusters' slabs hold the
//!    fewest triangles is used. No axis under half the mesh: the whole mesh is rebuilt.
//! 2. Per cluster: the planes are moved off every vertex (at least [`SLAB_PLANE_CLEAR_REL`] of
//!    the diagonal away), every triangle is clipped into the three bands, and a crossed
//!    edge gets one new vertex per plane, computed from its lower-numbered end with the
//!    plane's coordinate set exactly, so the pieces conform and every cap vertex lies
//!    exactly on its plane.
//! 3. The caps (see above) close the slab, which manifold-rust rebuilds with each input
//!    triangle's tag carried to the output triangles cut from it (its face IDs).
//! 4. The output's cap triangles (by tag) are dropped and the rest is joined to `B` and `T`
//!    through the plane vertices, matched by exact position. The join must be closed and
//!    oriented, or the slab is tried wider. Nothing else can intersect: every intersecting
//!    pair was in the slab's interior, and the rebuilt slab is free of intersections.

use rustc_hash::FxHashMap;

use glam::DVec3;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

use crate::boolean;
use crate::error::Result;
use crate::mesh::Mesh;
use crate::tolerance::SLAB_PLANE_CLEAR_REL;

/// The local rebuild is used only when the slabs hold at most this fraction of the mesh's
/// triangles (beyond it the whole-mesh rebuild costs about the same).
pub const MAX_SLAB_FRACTION: f64 = 0.5;
/// How many times a slab is widened (a failing plane moves out by one margin, then two,
/// four, …: at most 255 margins) before the caller falls back to the whole-mesh rebuild.
const WIDEN_TRIES: usize = 8;

/// The result of [`resolve_locally`].
#[derive(Clone, Debug)]
pub struct LocalRebuild {
    /// The repaired mesh: closed, oriented, no self-intersections among the rebuilt slabs.
    pub mesh: Mesh,
    /// Triangles of the input the rebuild replaced (the slabs' contents).
    pub rebuilt_triangles: usize,
    /// The slabs rebuilt, in order.
    pub slabs: Vec<SlabPlanes>,
}

/// Where one rebuilt slab lies: between two planes normal to an axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlabPlanes {
    /// The planes' normal: 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// The lower plane's coordinate, mm; `None`: the slab runs to the mesh's end there.
    pub lo_mm: Option<f64>,
    /// The upper plane's coordinate, mm; `None`: the slab runs to the mesh's end there.
    pub hi_mm: Option<f64>,
}

impl SlabPlanes {
    /// True when the span `[lo, hi]` (mm along `axis`) lies wholly outside the slab.
    pub fn misses(&self, lo: f64, hi: f64) -> bool {
        self.lo_mm.is_some_and(|a| hi < a) || self.hi_mm.is_some_and(|b| lo > b)
    }
}

/// The slabs' axis, and where they go.
struct SlabPlan {
    axis: usize,
    /// Each cluster of pairs' span along `axis`, margins included, mm.
    clusters: Vec<(f64, f64)>,
    /// Triangles the clusters' spans hold.
    held: usize,
}

/// Resolves the self-intersections of `mesh` given by `pairs` (triangle indices into
/// `mesh`, the complete list: every intersecting pair) by rebuilding slabs around them.
///
/// Preconditions: `mesh` is closed and oriented (its report's `require_solid` passes) and
/// `pairs` is not truncated. Returns `Ok(None)` when the local rebuild does not apply (no
/// pairs, the slabs would hold most of the mesh, or no slab passed its checks after
/// widening): the caller then rebuilds the whole mesh. The output is the whole-mesh
/// rebuild's solid `{w ≥ 1}`; triangles outside the slabs are copied bit-identically.
pub fn resolve_locally(mesh: &Mesh, pairs: &[(usize, usize)]) -> Result<Option<LocalRebuild>> {
    let n = mesh.triangles.len();
    let mut involved: Vec<usize> = pairs
        .iter()
        .flat_map(|&(a, b)| [a, b])
        .filter(|&t| t < n)
        .collect();
    involved.sort_unstable();
    involved.dedup();
    if involved.is_empty() {
        return Ok(None);
    }
    let bbox = mesh.bbox();
    let diag = bbox.diagonal().max(1e-9);
    let margin = involved
        .iter()
        .map(|&t| {
            let [a, b, c] = mesh.corners(t);
            (b - a).length().max((c - b).length()).max((a - c).length())
        })
        .fold(1e-4 * diag, f64::max);
    let Some(SlabPlan {
        axis,
        clusters,
        held,
    }) = best_axis(mesh, &involved, margin)
    else {
        return Ok(None);
    };
    if held as f64 > MAX_SLAB_FRACTION * n as f64 {
        return Ok(None);
    }
    let clear = SLAB_PLANE_CLEAR_REL * diag;
    let (lo_end, hi_end) = (bbox.min[axis], bbox.max[axis]);
    let mut current = mesh.clone();
    let mut rebuilt = 0;
    let mut slabs = Vec::new();
    for (mut lo, mut hi) in clusters {
        // A plane that fails moves out by margin, 2 margins, 4 margins, …
        let (mut lo_step, mut hi_step) = (margin, margin);
        let mut done = false;
        for _ in 0..=WIDEN_TRIES {
            let lo_plane = (lo > lo_end).then(|| clear_plane(&current, axis, lo, -clear));
            let hi_plane = (hi < hi_end).then(|| clear_plane(&current, axis, hi, clear));
            if lo_plane.is_none() && hi_plane.is_none() {
                return Ok(None);
            }
            match rebuild_slab(&current, axis, lo_plane, hi_plane)? {
                Slab::Rebuilt(m, count) => {
                    current = m;
                    rebuilt += count;
                    slabs.push(SlabPlanes {
                        axis,
                        lo_mm: lo_plane,
                        hi_mm: hi_plane,
                    });
                    done = true;
                    break;
                }
                Slab::Widen { lo: wl, hi: wh } => {
                    if wl {
                        lo -= lo_step;
                        lo_step *= 2.0;
                    }
                    if wh {
                        hi += hi_step;
                        hi_step *= 2.0;
                    }
                }
            }
        }
        if !done {
            return Ok(None);
        }
    }
    Ok(Some(LocalRebuild {
        mesh: current,
        rebuilt_triangles: rebuilt,
        slabs,
    }))
}

/// The axis whose slabs around the involved triangles hold the fewest triangles.
fn best_axis(mesh: &Mesh, involved: &[usize], margin: f64) -> Option<SlabPlan> {
    let mut best: Option<SlabPlan> = None;
    for axis in 0..3 {
        let mut spans: Vec<(f64, f64)> = involved
            .iter()
            .map(|&t| {
                let c = mesh.corners(t);
                let lo = c[0][axis].min(c[1][axis]).min(c[2][axis]);
                let hi = c[0][axis].max(c[1][axis]).max(c[2][axis]);
                (lo - margin, hi + margin)
            })
            .collect();
        spans.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut clusters: Vec<(f64, f64)> = Vec::new();
        for (lo, hi) in spans {
            match clusters.last_mut() {
                Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
                _ => clusters.push((lo, hi)),
            }
        }
        let held = (0..mesh.triangles.len())
            .filter(|&t| {
                let c = mesh.corners(t);
                let lo = c[0][axis].min(c[1][axis]).min(c[2][axis]);
                let hi = c[0][axis].max(c[1][axis]).max(c[2][axis]);
                clusters.iter().any(|&(a, b)| hi > a && lo < b)
            })
            .count();
        if best.as_ref().is_none_or(|b| held < b.held) {
            best = Some(SlabPlan {
                axis,
                clusters,
                held,
            });
        }
    }
    best
}

/// `a` moved by steps of `step` (away from the slab) until no vertex is within |step|.
fn clear_plane(mesh: &Mesh, axis: usize, mut a: f64, step: f64) -> f64 {
    for _ in 0..64 {
        if mesh
            .positions
            .iter()
            .all(|p| (p[axis] - a).abs() > step.abs())
        {
            break;
        }
        a += step;
    }
    a
}

/// The band of a coordinate: 0 below `lo`, 1 between, 2 above `hi`.
fn band(x: f64, lo: Option<f64>, hi: Option<f64>) -> u8 {
    if lo.is_some_and(|a| x < a) {
        0
    } else if hi.is_some_and(|b| x > b) {
        2
    } else {
        1
    }
}

/// What [`rebuild_slab`] did.
enum Slab {
    /// The new mesh, and the count of input triangles the slab held.
    Rebuilt(Mesh, usize),
    /// A check failed; move these planes out and try again.
    Widen { lo: bool, hi: bool },
}

/// One slab between the planes `lo` and `hi` (mm along `axis`; `None`: no plane on that
/// side) rebuilt and joined to the rest of `mesh` (module docs, steps 2–4).
fn rebuild_slab(mesh: &Mesh, axis: usize, lo: Option<f64>, hi: Option<f64>) -> Result<Slab> {
    let split = Split::new(mesh, axis, lo, hi);
    // 3. Caps, tagged 0 (lo) and 1 (hi); the slab's own triangles carry 2 and up, one tag
    // each, so the rebuild's simplification cannot merge two of them (it removes a vertex
    // between two tags only: a plane vertex then keeps the cap and two slab tags).
    let mut slab_tris = split.bands[1].clone();
    let mut tags: Vec<u32> = (2..2 + slab_tris.len() as u32).collect();
    let mut boundary: Vec<(u32, u32)> = Vec::new();
    for (tag, plane) in [(0u32, lo), (1, hi)] {
        let Some(at) = plane else { continue };
        let edges = plane_edges(&split, &split.bands[1], axis, at);
        let Some(cap) = cap_of(&split, &edges, axis) else {
            return Ok(Slab::Widen {
                lo: tag == 0,
                hi: tag == 1,
            });
        };
        boundary.extend_from_slice(&edges);
        tags.extend(std::iter::repeat_n(tag, cap.len()));
        slab_tris.extend(cap);
    }
    let widen_both = Slab::Widen {
        lo: lo.is_some(),
        hi: hi.is_some(),
    };
    // `compact` keeps the triangles' order, so `tags` still pairs with them.
    let slab = crate::cut::compact(&split.positions, slab_tris);
    let Ok((rebuilt, out_tags)) = boolean::rebuild_solid_tagged(&slab, &tags) else {
        return Ok(widen_both);
    };
    // 4. Join: the slab's vertices (its inputs and the plane vertices) by exact position,
    // new ones appended.
    let mut known: FxHashMap<[u64; 3], u32> = FxHashMap::default();
    for &v in split.bands[1].iter().flatten() {
        known.entry(bits(split.positions[v as usize])).or_insert(v);
    }
    let mut positions = split.positions.clone();
    let remap: Vec<u32> = rebuilt
        .positions
        .iter()
        .map(|&p| {
            known.get(&bits(p)).copied().unwrap_or_else(|| {
                positions.push(p);
                (positions.len() - 1) as u32
            })
        })
        .collect();
    let mut kept: Vec<[u32; 3]> = rebuilt
        .triangles
        .iter()
        .zip(&out_tags)
        .filter(|&(_, &tag)| tag >= 2)
        .map(|(t, _)| t.map(|v| remap[v as usize]))
        .collect();
    // The rebuilt slab, caps dropped, must end on exactly the slab's boundary edges on
    // the planes: the rest of the mesh holds their reverses, so the join is then closed.
    if !ends_on(&kept, &boundary) {
        return Ok(widen_both);
    }
    // The clipped triangles whose slab pieces all came through unchanged go back to being
    // one triangle each (no seam of split triangles along the planes).
    let restore = restorable(&split, &kept);
    let mut drop = [
        vec![false; split.bands[0].len()],
        vec![false; split.bands[1].len()],
        vec![false; split.bands[2].len()],
    ];
    let mut slab_pieces: rustc_hash::FxHashSet<[u32; 3]> = Default::default();
    for (c, _) in split.crossed.iter().zip(&restore).filter(|(_, &r)| r) {
        for b in 0..3 {
            for i in c.pieces[b].clone() {
                drop[b][i] = true;
                if b == 1 {
                    slab_pieces.insert(canonical(split.bands[1][i]));
                }
            }
        }
    }
    kept.retain(|t| !slab_pieces.contains(&canonical(*t)));
    let restored = restore.iter().filter(|&&r| r).count();
    let mut tris: Vec<[u32; 3]> =
        Vec::with_capacity(split.bands[0].len() + split.bands[2].len() + kept.len() + restored);
    for b in [0, 2] {
        let band = split.bands[b].iter().zip(&drop[b]);
        tris.extend(band.filter(|(_, &d)| !d).map(|(t, _)| *t));
    }
    tris.extend(
        split
            .crossed
            .iter()
            .zip(&restore)
            .filter(|(_, &r)| r)
            .map(|(c, _)| c.tri),
    );
    tris.extend(kept);
    Ok(Slab::Rebuilt(
        crate::cut::compact(&positions, tris),
        split.slab_inputs - restored,
    ))
}

/// A triangle's corners rotated so the smallest comes first (same orientation).
fn canonical(t: [u32; 3]) -> [u32; 3] {
    let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
    [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
}

/// Which clipped triangles can be made whole again: every slab piece is in `kept`, and so
/// is every piece of every other clipped triangle sharing one of its plane vertices (a
/// plane vertex must then be used by no piece, or the join would have a T-junction).
fn restorable(split: &Split, kept: &[[u32; 3]]) -> Vec<bool> {
    let present: rustc_hash::FxHashSet<[u32; 3]> = kept.iter().map(|&t| canonical(t)).collect();
    let mut ok: Vec<bool> = split
        .crossed
        .iter()
        .map(|c| {
            c.pieces[1]
                .clone()
                .all(|i| present.contains(&canonical(split.bands[1][i])))
        })
        .collect();
    let mut users: FxHashMap<u32, Vec<usize>> = FxHashMap::default();
    for (i, c) in split.crossed.iter().enumerate() {
        for &v in &c.plane_vertices {
            users.entry(v).or_default().push(i);
        }
    }
    let mut queue: Vec<usize> = (0..ok.len()).filter(|&i| !ok[i]).collect();
    while let Some(i) = queue.pop() {
        for v in &split.crossed[i].plane_vertices {
            for &j in &users[v] {
                if ok[j] {
                    ok[j] = false;
                    queue.push(j);
                }
            }
        }
    }
    ok
}

/// True when the boundary half-edges of `tris` (those whose reverse is not in `tris`) are
/// exactly `boundary`, each once, and no half-edge of `tris` repeats.
fn ends_on(tris: &[[u32; 3]], boundary: &[(u32, u32)]) -> bool {
    let mut count: FxHashMap<(u32, u32), u32> = FxHashMap::default();
    for t in tris {
        for k in 0..3 {
            let e = count.entry((t[k], t[(k + 1) % 3])).or_default();
            *e += 1;
            if *e > 1 {
                return false;
            }
        }
    }
    let mut open: Vec<(u32, u32)> = count
        .keys()
        .filter(|&&(a, b)| !count.contains_key(&(b, a)))
        .copied()
        .collect();
    let mut want = boundary.to_vec();
    open.sort_unstable();
    want.sort_unstable();
    open == want
}

/// The half-edges of `slab` with both ends on the plane `x_axis = at`: its boundary there.
fn plane_edges(split: &Split, slab: &[[u32; 3]], axis: usize, at: f64) -> Vec<(u32, u32)> {
    let on = |v: u32| split.positions[v as usize][axis] == at;
    let mut edges = Vec::new();
    for t in slab {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if on(a) && on(b) {
                edges.push((a, b));
            }
        }
    }
    edges
}

/// The bit pattern of a position (exact matching).
fn bits(p: DVec3) -> [u64; 3] {
    [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]
}

/// A mesh clipped into the bands below, between and above two planes.
struct Split {
    /// The input's positions, then the new plane vertices.
    positions: Vec<DVec3>,
    /// Triangles below `lo`, in the slab, above `hi`.
    bands: [Vec<[u32; 3]>; 3],
    /// The new vertex of each crossed edge and plane: (lower end, upper end, plane 0/1).
    plane_vertices: FxHashMap<(u32, u32, u8), u32>,
    /// Input triangles with some part in the slab.
    slab_inputs: usize,
    /// The input triangles the planes cross, with where their pieces are in `bands`.
    crossed: Vec<Crossed>,
}

/// An input triangle the planes clip, and its pieces: `bands[b][pieces[b].clone()]`.
struct Crossed {
    tri: [u32; 3],
    pieces: [std::ops::Range<usize>; 3],
    /// The plane vertices on its edges.
    plane_vertices: Vec<u32>,
}

impl Split {
    fn new(mesh: &Mesh, axis: usize, lo: Option<f64>, hi: Option<f64>) -> Split {
        let class: Vec<u8> = mesh
            .positions
            .iter()
            .map(|p| band(p[axis], lo, hi))
            .collect();
        let mut s = Split {
            positions: mesh.positions.clone(),
            bands: [Vec::new(), Vec::new(), Vec::new()],
            plane_vertices: FxHashMap::default(),
            slab_inputs: 0,
            crossed: Vec::new(),
        };
        let mut ring: Vec<(u32, u8)> = Vec::with_capacity(7);
        for tri in &mesh.triangles {
            let c = tri.map(|v| class[v as usize]);
            if c[0] == c[1] && c[1] == c[2] {
                s.bands[c[0] as usize].push(*tri);
                if c[0] == 1 {
                    s.slab_inputs += 1;
                }
                continue;
            }
            if c.contains(&1) || c.contains(&0) && c.contains(&2) {
                s.slab_inputs += 1;
            }
            // The boundary walked with the plane crossings inserted: (vertex, where), with
            // `where` the band for a corner and 3 + plane for a crossing.
            ring.clear();
            for k in 0..3 {
                let (p, q) = (tri[k], tri[(k + 1) % 3]);
                ring.push((p, c[k]));
                let (cp, cq) = (c[k], c[(k + 1) % 3]);
                let crossings: &[u8] = match (cp, cq) {
                    (0, 1) | (1, 0) => &[0],
                    (1, 2) | (2, 1) => &[1],
                    (0, 2) => &[0, 1],
                    (2, 0) => &[1, 0],
                    _ => &[],
                };
                for &plane in crossings {
                    let at = if plane == 0 { lo } else { hi };
                    let v = s.crossing(mesh, axis, p, q, plane, at.unwrap_or(0.0));
                    ring.push((v, 3 + plane));
                }
            }
            let starts = s.bands.each_ref().map(|b| b.len());
            for b in 0..3u8 {
                // The band's polygon: corners in it and crossings on its bounding planes.
                let poly: Vec<u32> = ring
                    .iter()
                    .filter(|&&(_, w)| w == b || (b != 2 && w == 3 + b) || (b != 0 && w == 2 + b))
                    .map(|&(v, _)| v)
                    .collect();
                for i in 1..poly.len().saturating_sub(1) {
                    let t = [poly[0], poly[i], poly[i + 1]];
                    if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                        s.bands[b as usize].push(t);
                    }
                }
            }
            let ends = s.bands.each_ref().map(|b| b.len());
            s.crossed.push(Crossed {
                tri: *tri,
                pieces: [0, 1, 2].map(|b| starts[b]..ends[b]),
                plane_vertices: ring.iter().filter(|r| r.1 >= 3).map(|r| r.0).collect(),
            });
        }
        s
    }

    /// The vertex where edge `p`–`q` crosses plane `plane` at coordinate `at`: one per
    /// edge and plane, computed from the lower-numbered end, with the axis coordinate
    /// exactly `at`.
    fn crossing(&mut self, mesh: &Mesh, axis: usize, p: u32, q: u32, plane: u8, at: f64) -> u32 {
        let key = (p.min(q), p.max(q), plane);
        if let Some(&v) = self.plane_vertices.get(&key) {
            return v;
        }
        let (a, b) = (
            mesh.positions[key.0 as usize],
            mesh.positions[key.1 as usize],
        );
        let t = (at - a[axis]) / (b[axis] - a[axis]);
        let mut x = a + (b - a) * t;
        x[axis] = at;
        self.positions.push(x);
        let v = (self.positions.len() - 1) as u32;
        self.plane_vertices.insert(key, v);
        v
    }
}

/// The cap closing the slab on a plane along `axis`, given the slab's boundary half-edges
/// `edges` there: a constrained Delaunay triangulation of them, oriented against them.
/// `None` when the section's loops are not a clean solid section (a face of winding
/// number other than 0 and one common ±1: the plane cuts a patch the rebuild changes) or
/// cannot be triangulated (loops touching or crossing).
fn cap_of(split: &Split, edges: &[(u32, u32)], axis: usize) -> Option<Vec<[u32; 3]>> {
    if edges.is_empty() {
        return None;
    }
    // Right-handed plane coordinates: CCW in 2D is +axis in 3D.
    let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    let mut handle_of: FxHashMap<u32, spade::handles::FixedVertexHandle> = FxHashMap::default();
    let mut vertex_of: FxHashMap<usize, u32> = FxHashMap::default();
    let mut verts: Vec<u32> = edges.iter().flat_map(|&(a, b)| [a, b]).collect();
    verts.sort_unstable();
    verts.dedup();
    for v in verts {
        let p = split.positions[v as usize];
        let h = cdt.insert(Point2::new(p[u], p[w])).ok()?;
        if vertex_of.insert(h.index(), v).is_some() {
            return None; // two loop vertices at one point: the loops touch
        }
        handle_of.insert(v, h);
    }
    // Net direction per segment: +1 for (min → max), −1 for (max → min).
    let mut net: FxHashMap<(u32, u32), i32> = FxHashMap::default();
    for &(a, b) in edges {
        let (ha, hb) = (handle_of[&a], handle_of[&b]);
        if !cdt.exists_constraint(ha, hb) && cdt.try_add_constraint(ha, hb).len() != 1 {
            return None; // the segment crosses another or passes through a vertex
        }
        *net.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
    }
    // Winding numbers, flooded from the outside across the segments: crossing a directed
    // segment from its right to its left adds one.
    let n_faces = cdt.num_all_faces();
    let mut wind: Vec<Option<i32>> = vec![None; n_faces];
    let mut queue = std::collections::VecDeque::new();
    let crossing = |from: u32, to: u32| -> i32 {
        // Entering the face on the left of from → to.
        let n = net.get(&(from.min(to), from.max(to))).copied().unwrap_or(0);
        if from < to {
            n
        } else {
            -n
        }
    };
    let vid = |h: spade::handles::FixedVertexHandle| vertex_of.get(&h.index()).copied();
    for f in cdt.inner_faces() {
        for e in f.adjacent_edges() {
            if e.rev().face().is_outer() {
                let (Some(a), Some(b)) = (vid(e.from().fix()), vid(e.to().fix())) else {
                    return None;
                };
                let slot = &mut wind[f.fix().index()];
                let w = crossing(a, b);
                match *slot {
                    None => {
                        *slot = Some(w);
                        queue.push_back(f.fix());
                    }
                    Some(old) if old != w => return None,
                    Some(_) => {}
                }
            }
        }
    }
    while let Some(fh) = queue.pop_front() {
        let f = cdt.face(fh);
        let here = wind[fh.index()]?;
        for e in f.adjacent_edges() {
            let Some(g) = e.rev().face().as_inner() else {
                continue;
            };
            let (Some(a), Some(b)) = (vid(e.from().fix()), vid(e.to().fix())) else {
                return None;
            };
            // g lies on the right of a → b (the edge as f holds it).
            let w = here - crossing(a, b);
            let slot = &mut wind[g.fix().index()];
            match *slot {
                None => {
                    *slot = Some(w);
                    queue.push_back(g.fix());
                }
                Some(old) if old != w => return None,
                Some(_) => {}
            }
        }
    }
    let mut sign = 0;
    let mut cap = Vec::new();
    for f in cdt.inner_faces() {
        let w = wind[f.fix().index()]?;
        if w == 0 {
            continue;
        }
        if w.abs() != 1 || (sign != 0 && w != sign) {
            return None;
        }
        sign = w;
        let [a, b, c] = f.vertices().map(|v| vid(v.fix()));
        let (Some(a), Some(b), Some(c)) = (a, b, c) else {
            return None;
        };
        // Left of the slab's boundary edges (+1): the cap runs against them, so reversed.
        cap.push(if w > 0 { [a, c, b] } else { [a, b, c] });
    }
    (!cap.is_empty()).then_some(cap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::repair::clean::tests::{is_closed, sphere};

    /// Two unit spheres overlapping by half: their union is the whole rebuild's solid.
    fn two_spheres(level: usize, shift: DVec3) -> Mesh {
        let mut m = sphere(level);
        let mut b = sphere(level);
        for p in &mut b.positions {
            *p += shift;
        }
        m.append(&b);
        m
    }

    #[test]
    fn a_clean_section_caps_and_a_nested_one_does_not() {
        // One sphere cut at its equator: one loop, a clean cap.
        let m = sphere(3);
        let split = Split::new(&m, 2, Some(0.013), None);
        let edges = plane_edges(&split, &split.bands[1], 2, 0.013);
        let cap = cap_of(&split, &edges, 2).expect("a clean section");
        let slab = crate::cut::compact(&split.positions, {
            let mut t = split.bands[1].clone();
            t.extend(cap);
            t
        });
        assert!(is_closed(&slab));
        assert!(slab.signed_volume() > 0.0);
        // A sphere inside another, both cut by the plane: the inner loop has winding 2.
        let mut nested = sphere(3);
        let mut inner = sphere(3);
        for p in &mut inner.positions {
            *p *= 0.5;
        }
        nested.append(&inner);
        let split = Split::new(&nested, 2, Some(0.013), None);
        let edges = plane_edges(&split, &split.bands[1], 2, 0.013);
        assert!(cap_of(&split, &edges, 2).is_none());
        let _ = two_spheres;
    }
}
