//! The connector by construction (SPEC §2.7): a bolt, pin or hole joined to a part's
//! planar cut face by re-triangulating that face around the connector's footprint — no
//! Boolean. Every triangle of the part off the face, and of the face away from the
//! footprint, stays bit-identical.
//!
//! The connector's surface is an open mesh whose one boundary, the ring, lies in the cut
//! plane (`thread::ThreadedSolid::mesh_open_bottom`, `thread::cylinder_open_bottom`).
//! [`attach`] finds the face (the part's triangles in the plane facing out of it,
//! connected to the one under the axis) and its patch near the footprint (the face's
//! triangles whose box meets the ring's square), triangulates the patch minus the ring's
//! inside with the patch's own outline and the ring as constraints (spade's CDT, exact
//! predicates), and joins the surface along the ring: as it is for a bolt or pin, turned
//! inside out for a hole.
//!
//! It refuses (and the caller falls back to the Boolean) whenever it cannot prove the
//! result: the ring not strictly inside the face, the face's outline not simple, the
//! surface meeting the part anywhere but along the ring ([`crate::wall`]), or the output
//! failing its checks — the new triangles close up exactly along the patch's old outline,
//! and the new patch's area is the old one's less the ring's.

use rustc_hash::FxHashMap as HashMap;

use glam::{DVec2, DVec3};
use spade::{ConstrainedDelaunayTriangulation, Point2, PositionInTriangulation, Triangulation};

use crate::geom::{Aabb, PlaneFrame};
use crate::mesh::Mesh;
use crate::wall::{self, Cylinder};

/// How the connector's surface joins the part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Join {
    /// Material added on the face (a bolt or pin): the surface as given (outward).
    Add,
    /// Material taken from behind the face (a hole): the surface, given as the outward
    /// boundary of the hole's solid, is turned inside out.
    Subtract,
}

/// The connector's surface placed in world coordinates.
#[derive(Clone, Debug)]
pub struct Footprint {
    /// Open surface, outward-oriented as the boundary of its solid; its only boundary is
    /// the ring `0..ring_len`, counter-clockwise about `dir`, in the cut plane.
    pub surface: Mesh,
    /// Number of ring vertices (the first ones of `surface`).
    pub ring_len: usize,
    /// The axis starts here, on the cut face, mm.
    pub origin: DVec3,
    /// Unit direction the surface extends in from the face (out of the part for
    /// [`Join::Add`], into it for [`Join::Subtract`]).
    pub dir: DVec3,
}

/// Why a construction was refused (the caller then runs the Boolean).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal(pub String);

/// Joins `fp` to `part` at the part's planar face through `fp.origin`. `plane_tol_mm`: a
/// vertex that far from the plane still lies on it (the cut's on-plane tolerance).
/// Preconditions: `part` closed and oriented.
pub fn attach(part: &Mesh, fp: &Footprint, join: Join, plane_tol_mm: f64) -> Result<Mesh, Refusal> {
    let n = face_normal(fp, join);
    let scanned = scan(
        part,
        fp.origin,
        n,
        plane_tol_mm,
        reach_cylinder(fp).bounds(),
    );
    attach_scanned(part, &scanned, fp, join)
}

/// The cylinder on the connector's axis that holds its surface: up to the surface's
/// highest point above the face, out to its farthest point from the axis.
fn reach_cylinder(fp: &Footprint) -> Cylinder {
    let (top, reach) = surface_extent(&fp.surface, fp.origin, fp.dir);
    Cylinder {
        origin: fp.origin,
        dir: fp.dir,
        radius_mm: reach,
        height_mm: top,
    }
}

/// The face's outward normal: the surface grows out of the part along it for a bolt,
/// into the part against it for a hole.
fn face_normal(fp: &Footprint, join: Join) -> DVec3 {
    match join {
        Join::Add => fp.dir,
        Join::Subtract => -fp.dir,
    }
}

/// What one pass over a part finds for connectors standing on its cut face, so that
/// sizing a connector and attaching it read the part's triangles once.
#[derive(Clone, Debug)]
pub struct PartScan {
    /// The plane: a point of it, mm, and the face's outward unit normal.
    origin: DVec3,
    normal: DVec3,
    /// A vertex this far from the plane lies on it, mm.
    plane_tol_mm: f64,
    /// The triangles with every corner on the plane, facing along the normal (sorted).
    on_face: Vec<usize>,
    /// The box the scan gathered [`PartScan::near`] for, mm.
    reach: Aabb,
    /// The triangles whose boxes meet `reach` (sorted): [`wall::candidates`] for it.
    near: Vec<usize>,
    /// Every vertex of the part is a corner of one of its triangles.
    all_used: bool,
}

impl PartScan {
    /// The triangles whose boxes meet `reach` (sorted): [`wall::candidates`] for it.
    pub fn near(&self) -> &[usize] {
        &self.near
    }
    /// The plane's tolerance the scan was made with, mm.
    pub fn plane_tol_mm(&self) -> f64 {
        self.plane_tol_mm
    }
    /// [`wall::candidates`] for a cylinder: filtered from the scan when its box lies in
    /// the scan's, else gathered afresh (the same set either way).
    pub fn candidates(&self, part: &Mesh, cyl: &Cylinder) -> Vec<usize> {
        let b = cyl.bounds();
        if !(self.reach.min.cmple(b.min).all() && b.max.cmple(self.reach.max).all()) {
            return wall::candidates(part, cyl);
        }
        self.near
            .iter()
            .copied()
            .filter(|&t| wall::triangle_meets_box(part, t, &b))
            .collect()
    }
}

/// One pass (on both cores) over `part` for a cut face through `origin` facing along the
/// unit `normal`: the triangles on it, those near `reach` ([`wall::candidates`]), and
/// whether every vertex is used. `plane_tol_mm`: as for [`attach`].
pub fn scan(part: &Mesh, origin: DVec3, normal: DVec3, plane_tol_mm: f64, reach: Aabb) -> PartScan {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    let frame = PlaneFrame::new(origin, normal);
    // A byte per vertex (where it lies outside `reach`, and whether on the plane), then
    // three bytes per triangle.
    const ON_PLANE: u8 = 1 << 7;
    let codes = wall::outcodes(&part.positions, &reach, |p| {
        if frame.height(p).abs() <= plane_tol_mm {
            ON_PLANE
        } else {
            0
        }
    });
    let used: Vec<AtomicBool> = (0..part.positions.len())
        .map(|_| AtomicBool::new(false))
        .collect();
    const CHUNK: usize = 1 << 14;
    let chunks: Vec<(Vec<usize>, Vec<usize>)> = part
        .triangles
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(k, tris)| {
            let (mut on_face, mut near) = (Vec::new(), Vec::new());
            for (i, &tri) in tris.iter().enumerate() {
                let t = k * CHUNK + i;
                let mut all = ON_PLANE;
                for v in tri {
                    if let Some(u) = used.get(v as usize) {
                        u.store(true, Ordering::Relaxed);
                    }
                    all &= codes.get(v as usize).copied().unwrap_or(0);
                }
                if all == ON_PLANE {
                    let c = part.corners(t);
                    if (c[1] - c[0]).cross(c[2] - c[0]).dot(frame.n) >= 0.0 {
                        on_face.push(t);
                    }
                }
                if wall::codes_meet_box(&codes, tri) {
                    near.push(t);
                }
            }
            (on_face, near)
        })
        .collect();
    let (mut on_face, mut near) = (Vec::new(), Vec::new());
    for (f, n) in chunks {
        on_face.extend(f);
        near.extend(n);
    }
    let all_used = used.par_iter().all(|u| u.load(Ordering::Relaxed));
    PartScan {
        origin,
        normal: frame.n,
        plane_tol_mm,
        on_face,
        reach,
        near,
        all_used,
    }
}

/// [`attach`] on a part already scanned for this face ([`scan`] with the footprint's
/// origin, the face's outward normal and the plane's tolerance; else it scans afresh).
pub fn attach_scanned(
    part: &Mesh,
    scanned: &PartScan,
    fp: &Footprint,
    join: Join,
) -> Result<Mesh, Refusal> {
    let refuse = |why: &str| Err(Refusal(why.to_string()));
    let n = face_normal(fp, join);
    let plane_tol_mm = scanned.plane_tol_mm;
    let frame = PlaneFrame::new(fp.origin, n);
    if scanned.origin != fp.origin || scanned.normal != frame.n {
        return attach(part, fp, join, plane_tol_mm);
    }
    let ring: Vec<DVec2> = fp.surface.positions[..fp.ring_len]
        .iter()
        .map(|&p| frame.to_2d(p))
        .collect();
    if fp.ring_len < 3 || ring.iter().any(|q| !q.is_finite()) {
        return refuse("the connector's footprint is degenerate");
    }
    let ring_r = ring.iter().map(|q| q.length()).fold(0.0, f64::max);
    let face = face_under_axis(part, &scanned.on_face, &frame)?;

    // Nothing of the part may touch the surface except the face along the ring: a bolt
    // outside the carrier, a hole (and what it reaches) inside the receiver.
    let cyl = reach_cylinder(fp);
    if !wall::is_clear(part, &scanned.candidates(part, &cyl), &cyl, plane_tol_mm) {
        return refuse("the part comes within the connector's reach off the cut face");
    }

    // Only the face's triangles near the footprint are triangulated anew (every other
    // triangle of the part is kept as it is): those whose box meets the footprint's
    // square. They cover the footprint (each of its points lies in a face triangle, whose
    // box holds it), and a corner of theirs inside the footprint is inside the patch too
    // (every triangle around it meets the footprint), unless it is on the face's outline.
    let patch = footprint_patch(part, &face, &frame, ring_r + plane_tol_mm);
    // The patch's outline: directed edges of its triangles without their reverse.
    let mut edges: HashMap<(u32, u32), u32> =
        HashMap::with_capacity_and_hasher(patch.len() * 3, Default::default());
    for &t in &patch {
        let [a, b, c] = part.triangles[t];
        for e in [(a, b), (b, c), (c, a)] {
            *edges.entry(e).or_insert(0) += 1;
        }
    }
    if edges.values().any(|&k| k > 1) {
        return refuse("the cut face is not a manifold patch");
    }
    let outline: Vec<(u32, u32)> = {
        let mut o: Vec<_> = edges
            .keys()
            .copied()
            .filter(|&(a, b)| !edges.contains_key(&(b, a)))
            .collect();
        o.sort_unstable();
        o
    };
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    let mut vertex_of: HashMap<usize, u32> = HashMap::default();
    let mut handle_of: HashMap<u32, spade::handles::FixedVertexHandle> = HashMap::default();
    let insert = |cdt: &mut ConstrainedDelaunayTriangulation<Point2<f64>>, q: DVec2| {
        cdt.insert(Point2::new(q.x, q.y))
            .map_err(|e| Refusal(format!("cannot triangulate the cut face: {e:?}")))
    };
    for &(a, b) in &outline {
        for v in [a, b] {
            if handle_of.contains_key(&v) {
                continue;
            }
            let q = frame.to_2d(part.positions[v as usize]);
            if q.length() <= ring_r {
                return refuse("the cut face's outline reaches inside the connector's footprint");
            }
            let h = insert(&mut cdt, q)?;
            if vertex_of.insert(h.index(), v).is_some_and(|old| old != v) {
                return refuse("two corners of the cut face's outline coincide");
            }
            handle_of.insert(v, h);
        }
    }
    for &(a, b) in &outline {
        let (ha, hb) = (handle_of[&a], handle_of[&b]);
        if ha == hb || cdt.try_add_constraint(ha, hb).is_empty() && !cdt.exists_constraint(ha, hb) {
            return refuse("the cut face's outline touches itself");
        }
    }
    // Every ring point strictly inside the face before the ring goes in.
    let inside = crate::cut::inside_faces(&cdt);
    for q in &ring {
        match cdt.locate(Point2::new(q.x, q.y)) {
            PositionInTriangulation::OnFace(f) if inside[f.index()] == Some(true) => {}
            _ => return refuse("the connector's footprint is not inside the cut face"),
        }
    }
    let base = part.positions.len() as u32;
    let mut ring_handles = Vec::with_capacity(ring.len());
    for (i, q) in ring.iter().enumerate() {
        let h = insert(&mut cdt, *q)?;
        if vertex_of.insert(h.index(), base + i as u32).is_some() {
            return refuse("two points of the connector's footprint coincide");
        }
        ring_handles.push(h);
    }
    for i in 0..ring_handles.len() {
        let (a, b) = (ring_handles[i], ring_handles[(i + 1) % ring_handles.len()]);
        if cdt.try_add_constraint(a, b).is_empty() && !cdt.exists_constraint(a, b) {
            return refuse("the connector's footprint crosses the cut face's outline");
        }
    }
    let inside = crate::cut::inside_faces(&cdt);
    let mut cap: Vec<[u32; 3]> = Vec::new();
    for f in cdt.inner_faces() {
        if inside[f.fix().index()] != Some(true) {
            continue;
        }
        let mut ids = [0u32; 3];
        for (k, v) in f.vertices().iter().enumerate() {
            match vertex_of.get(&v.fix().index()) {
                Some(&id) => ids[k] = id,
                None => return refuse("the face triangulation added a point"),
            }
        }
        cap.push(ids);
    }

    // Assemble: the part less its patch (the runs between the patch's sorted triangles,
    // copied whole), the new face, the surface.
    let mut positions = Vec::with_capacity(part.positions.len() + fp.surface.positions.len());
    positions.extend_from_slice(&part.positions);
    positions.extend_from_slice(&fp.surface.positions);
    let mut out = Mesh {
        positions,
        triangles: Vec::with_capacity(
            part.triangles.len() - patch.len() + cap.len() + fp.surface.triangles.len(),
        ),
    };
    let mut from = 0;
    for &t in &patch {
        out.triangles.extend_from_slice(&part.triangles[from..t]);
        from = t + 1;
    }
    out.triangles.extend_from_slice(&part.triangles[from..]);
    let new_from = out.triangles.len();
    out.triangles.extend_from_slice(&cap);
    out.triangles.extend(fp.surface.triangles.iter().map(|t| {
        let t = t.map(|v| v + base);
        match join {
            Join::Add => t,
            Join::Subtract => [t[0], t[2], t[1]],
        }
    }));
    // The surface is closed but for its ring (by construction of the thread and cylinder
    // meshes, tested there): the new face must close up against the part's old outline
    // and against the surface's ring, nothing else.
    let n_ring = fp.ring_len as u32;
    let surface_start = new_from + cap.len();
    let mut seam: Vec<(u32, u32)> = outline.clone();
    for &[a, b, c] in &out.triangles[surface_start..] {
        for (x, y) in [(a, b), (b, c), (c, a)] {
            if x >= base && x < base + n_ring && y >= base && y < base + n_ring {
                seam.push((y, x));
            }
        }
    }
    seam.sort_unstable();
    check_seam(&out.triangles[new_from..surface_start], &seam)?;
    check_area(part, &patch, &out, &cap, &ring, &frame)?;
    // Without the old face's inner vertices, if it had any, or any vertex the part left
    // unused (every kept triangle as it was). A face whose corners all lie on its outline
    // (the exact cut's caps) on a part with every vertex used leaves the mesh as
    // assembled: a copy fewer.
    let on_outline: rustc_hash::FxHashSet<u32> =
        outline.iter().flat_map(|&(a, b)| [a, b]).collect();
    let inner = patch
        .iter()
        .flat_map(|&t| part.triangles[t])
        .any(|v| !on_outline.contains(&v));
    // The new face uses every outline corner (each outline edge borders one of its
    // triangles) and the surface every one of its vertices, so without inner vertices
    // the assembled mesh uses every vertex exactly when the part did.
    let all_used = !inner && scanned.all_used;
    Ok(match all_used {
        true => out,
        false => crate::cut::compact(&out.positions, out.triangles),
    })
}

/// The triangles of `face` (sorted; it stays so) whose box in `frame`'s plane meets the
/// square of half-side `reach_mm` about the frame's origin.
fn footprint_patch(part: &Mesh, face: &[usize], frame: &PlaneFrame, reach_mm: f64) -> Vec<usize> {
    face.iter()
        .copied()
        .filter(|&t| {
            let q = part.corners(t).map(|p| frame.to_2d(p));
            let lo = q[0].min(q[1]).min(q[2]);
            let hi = q[0].max(q[1]).max(q[2]);
            lo.cmple(DVec2::splat(reach_mm)).all() && hi.cmpge(DVec2::splat(-reach_mm)).all()
        })
        .collect()
}

/// The part's triangles in the plane of `frame` facing along its normal, connected
/// (through shared edges) to the one under the frame's origin.
fn face_under_axis(
    part: &Mesh,
    on_face: &[usize],
    frame: &PlaneFrame,
) -> Result<Vec<usize>, Refusal> {
    let under = on_face.iter().copied().find(|&t| {
        let [a, b, c] = part.corners(t).map(|p| frame.to_2d(p));
        let s = |p: DVec2, q: DVec2| (q - p).perp_dot(-p);
        // Closed: the axis may pass through an edge or corner of the face's triangulation.
        s(a, b) >= 0.0 && s(b, c) >= 0.0 && s(c, a) >= 0.0
    });
    let Some(start) = under else {
        return Err(Refusal("no cut face under the connector's axis".into()));
    };
    // Flood through shared edges.
    let mut by_edge: HashMap<(u32, u32), usize> =
        HashMap::with_capacity_and_hasher(on_face.len() * 3, Default::default());
    for &t in on_face {
        let [a, b, c] = part.triangles[t];
        for e in [(a, b), (b, c), (c, a)] {
            by_edge.insert(e, t);
        }
    }
    let mut seen: std::collections::HashSet<usize> = std::collections::HashSet::new();
    let mut stack = vec![start];
    seen.insert(start);
    while let Some(t) = stack.pop() {
        let [a, b, c] = part.triangles[t];
        for (x, y) in [(a, b), (b, c), (c, a)] {
            if let Some(&u) = by_edge.get(&(y, x)) {
                if seen.insert(u) {
                    stack.push(u);
                }
            }
        }
    }
    let mut face: Vec<usize> = seen.into_iter().collect();
    face.sort_unstable();
    Ok(face)
}

/// Height of the surface's highest point above the face and its farthest distance from
/// the axis, mm.
fn surface_extent(surface: &Mesh, origin: DVec3, dir: DVec3) -> (f64, f64) {
    let mut top: f64 = 0.0;
    let mut reach: f64 = 0.0;
    for &p in &surface.positions {
        let d = p - origin;
        let z = d.dot(dir);
        top = top.max(z);
        reach = reach.max((d - dir * z).length());
    }
    (top, reach)
}

/// The new triangles close up among themselves except along `seam` (directed edges their
/// neighbours hold the reverse of), which they must cover exactly.
fn check_seam(new: &[[u32; 3]], outline: &[(u32, u32)]) -> Result<(), Refusal> {
    let mut count: HashMap<(u32, u32), i32> =
        HashMap::with_capacity_and_hasher(new.len() * 3, Default::default());
    for &[a, b, c] in new {
        for (x, y) in [(a, b), (b, c), (c, a)] {
            *count.entry((x, y)).or_insert(0) += 1;
        }
    }
    let mut open: Vec<(u32, u32)> = Vec::new();
    for (&(x, y), &k) in &count {
        if k != 1 {
            return Err(Refusal(
                "check failed: an edge of the new triangles is used twice".into(),
            ));
        }
        if !count.contains_key(&(y, x)) {
            open.push((x, y));
        }
    }
    open.sort_unstable();
    if open != outline {
        return Err(Refusal(
            "check failed: the new triangles do not close up along the cut face".into(),
        ));
    }
    Ok(())
}

/// The new face covers the old one less the ring's inside, with every triangle facing
/// out (positive area in the face's frame).
fn check_area(
    part: &Mesh,
    face: &[usize],
    out: &Mesh,
    cap: &[[u32; 3]],
    ring: &[DVec2],
    frame: &PlaneFrame,
) -> Result<(), Refusal> {
    let area = |m: &Mesh, t: [u32; 3]| {
        let [a, b, c] = t.map(|v| frame.to_2d(m.positions[v as usize]));
        0.5 * (b - a).perp_dot(c - a)
    };
    let old: f64 = face.iter().map(|&t| area(part, part.triangles[t])).sum();
    let mut new = 0.0;
    for &t in cap {
        let a = area(out, t);
        if a <= 0.0 {
            return Err(Refusal(
                "check failed: a triangle of the new face is folded".into(),
            ));
        }
        new += a;
    }
    let n = ring.len();
    // The ring runs counter-clockwise about the connector's direction: negative in the
    // frame of a hole's face, which faces the other way.
    let disk: f64 = (0..n)
        .map(|i| 0.5 * ring[i].perp_dot(ring[(i + 1) % n]))
        .sum::<f64>()
        .abs();
    let tol = 1e-9 * old.abs().max(disk.abs()) + 1e-12;
    if (new + disk - old).abs() > tol {
        return Err(Refusal(format!(
            "check failed: the new face's area {new:.6} mm² is not the old {old:.6} less the footprint's {disk:.6}"
        )));
    }
    Ok(())
}
