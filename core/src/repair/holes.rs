//! Hole filling: boundary loops closed with a fair triangulation.
//!
//! A boundary half-edge is one with no opposite half-edge (per undirected edge, the
//! majority direction's surplus). They are chained into loops by the *position* of their
//! ends (deterministically: sorted; from the same vertex if possible, else a coincident
//! copy; not straight back if possible); a walk that comes back to a point of its own
//! path cuts that cycle off as a loop, and one that gets stuck is left open. Where a loop
//! steps between coincident copies — two holes touching at a vertex, which `clean` split
//! into one copy per fan, give one boundary through both copies — the copies are welded
//! again, so each hole gets its own patch (and the point is pinched, as in the input)
//! instead of one patch across both holes.
//!
//! Each loop of up to [`DP_MAX`] vertices is triangulated by Liepa's dynamic programme
//! (*Filling holes in meshes*, 2003), O(n³): minimise first the largest dihedral angle
//! (between a new triangle and its neighbours, new or old, as 1 − cos), then the total
//! area. A chord that is already an edge of the mesh is never used. A bigger loop is first
//! cut in two by the chord that is shortest relative to the loop length it spans (among
//! chords splitting the loop at least 1 : 2), recursively; a loop that cannot be
//! triangulated without reusing an edge gets a vertex at its centroid and a fan. New
//! triangles run opposite to the boundary half-edges, so a consistently oriented mesh
//! stays consistent. No refinement or fairing: the patch spans the loop's vertices only.

use glam::DVec3;
use rustc_hash::{FxHashMap, FxHashSet};

use super::{Fix, RepairReport};
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

/// Loops with more vertices than this are cut in two by a chord before the O(n³)
/// dynamic programme (100: about 0.2 M candidate triangles per loop).
pub const DP_MAX: usize = 100;

/// No index.
const NONE: u32 = u32::MAX;

/// Fills every boundary loop of `mesh` (see the module docs). Returns the mesh with the
/// new triangles (and centroid vertices, if any) appended after the existing ones, and
/// `FilledHoles` with the loops closed and triangles added. Existing triangles keep their
/// order and vertices, except that coincident copies a loop steps between are welded
/// into the lowest-numbered one (the other stays in `positions`, unused). Faces with
/// out-of-range or repeated indices are kept but ignored. Never panics. On a mesh that
/// `clean` left consistently oriented, the result is too; on one with no boundary, it is
/// `mesh` unchanged.
pub fn fill_holes(mesh: &Mesh, tol: &Tolerances) -> (Mesh, RepairReport) {
    let mut out = mesh.clone();
    let nv = mesh.positions.len();
    let valid = |t: &[u32; 3]| {
        t.iter().all(|&i| (i as usize) < nv) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
    };
    let diag = mesh.bbox().diagonal();
    let area_tol = if diag.is_finite() {
        tol.degenerate_area_rel * diag * diag
    } else {
        0.0
    };
    let (loops, weld) = boundary_loops(mesh, &valid);
    let welds_nothing = weld.iter().enumerate().all(|(i, &w)| w as usize == i);
    if loops.is_empty() && welds_nothing {
        // A closed mesh: nothing to fill (and no edge table to build).
        return (out, RepairReport::default());
    }
    for t in &mut out.triangles {
        for v in t.iter_mut() {
            if let Some(&w) = weld.get(*v as usize) {
                *v = w;
            }
        }
    }
    let mut edges: FxHashSet<u64> = FxHashSet::default();
    for t in out.triangles.iter().filter(|t| valid(t)) {
        for k in 0..3 {
            edges.insert(edge_key(t[k], t[(k + 1) % 3]));
        }
    }
    let mut report = RepairReport::default();
    let (mut holes, mut added) = (0, 0);
    for lp in loops {
        let n_before = out.triangles.len();
        let nb: Vec<Option<DVec3>> = lp
            .faces
            .iter()
            .map(|&f| Some(face_normal(&out, mesh.triangles[f as usize])))
            .collect();
        fill_loop(&mut out, &lp.verts, &nb, &mut edges, area_tol);
        if out.triangles.len() > n_before {
            holes += 1;
            added += out.triangles.len() - n_before;
        }
    }
    report.push(Fix::FilledHoles {
        holes,
        triangles: added,
    });
    (out, report)
}

/// One boundary loop: `verts[i] → verts[i + 1]` is a boundary half-edge of face
/// `faces[i]`.
struct Loop {
    verts: Vec<u32>,
    faces: Vec<u32>,
}

fn edge_key(a: u32, b: u32) -> u64 {
    ((a.min(b) as u64) << 32) | a.max(b) as u64
}

/// Unit normal of triangle `t` of `m` (zero when degenerate).
fn face_normal(m: &Mesh, t: [u32; 3]) -> DVec3 {
    let [a, b, c] = t.map(|i| m.positions[i as usize]);
    (b - a).cross(c - a).normalize_or_zero()
}

/// The boundary half-edges of `mesh` chained into loops (see the module docs), and per
/// vertex the vertex it is welded to (itself unless a loop steps from it to a coincident
/// copy; loop vertices are given welded).
fn boundary_loops(mesh: &Mesh, valid: &dyn Fn(&[u32; 3]) -> bool) -> (Vec<Loop>, Vec<u32>) {
    // (undirected key, forward?, face) per half-edge.
    let mut he: Vec<(u64, bool, u32)> = Vec::with_capacity(mesh.triangles.len() * 3);
    for (f, t) in mesh.triangles.iter().enumerate() {
        if !valid(t) {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            he.push((edge_key(a, b), a < b, f as u32));
        }
    }
    crate::mesh::sort_by_vertex(&mut he, mesh.positions.len(), |e| (e.0 >> 32) as u32);
    // Boundary half-edges (from, to, face).
    let mut bd: Vec<(u32, u32, u32)> = Vec::new();
    let mut i = 0;
    while i < he.len() {
        let mut j = i;
        while j < he.len() && he[j].0 == he[i].0 {
            j += 1;
        }
        let key = he[i].0;
        let (lo, hi) = ((key >> 32) as u32, key as u32);
        let nf = he[i..j].iter().filter(|h| h.1).count();
        let nb = (j - i) - nf;
        let surplus = nf.abs_diff(nb);
        let fwd = nf > nb;
        for h in he[i..j].iter().filter(|h| h.1 == fwd).take(surplus) {
            let (a, b) = if fwd { (lo, hi) } else { (hi, lo) };
            bd.push((a, b, h.2));
        }
        i = j;
    }
    // Chained by position class, so a boundary that passes through a point twice on
    // coincident copies (two holes touching at a vertex `clean` split) is cut there.
    let nv = mesh.positions.len();
    let mut class = vec![NONE; nv];
    let mut by_pos: FxHashMap<[u64; 3], u32> = FxHashMap::default();
    for &(a, b, _) in &bd {
        for v in [a, b] {
            if class[v as usize] == NONE {
                let p = mesh.positions[v as usize];
                let k = crate::mesh::position_key(p);
                let n = by_pos.len() as u32;
                class[v as usize] = *by_pos.entry(k).or_insert(n);
            }
        }
    }
    // (class of from, from, to, face)
    let mut bd: Vec<(u32, u32, u32, u32)> = bd
        .into_iter()
        .map(|(a, b, f)| (class[a as usize], a, b, f))
        .collect();
    bd.sort_unstable();
    let mut used = vec![false; bd.len()];
    // Position of each class in the current path (as the start of a half-edge).
    let mut at = vec![NONE; by_pos.len()];
    let mut weld: Vec<u32> = (0..nv as u32).collect();
    let mut loops = Vec::new();
    let cls = |v: u32| class[v as usize];
    for s in 0..bd.len() {
        if used[s] {
            continue;
        }
        used[s] = true;
        let mut path: Vec<usize> = vec![s];
        at[bd[s].0 as usize] = 0;
        while let Some(&last) = path.last() {
            let (prev, cur) = (bd[last].1, bd[last].2);
            let p = at[cls(cur) as usize];
            if p != NONE {
                // A cycle: cut it off, welding the copies it steps between.
                let cyc: Vec<usize> = path.split_off(p as usize);
                for (i, &e) in cyc.iter().enumerate() {
                    at[bd[e].0 as usize] = NONE;
                    let next = cyc[(i + 1) % cyc.len()];
                    if bd[e].2 != bd[next].1 {
                        join(&mut weld, bd[e].2, bd[next].1);
                    }
                }
                loops.push(Loop {
                    verts: cyc.iter().map(|&e| bd[e].1).collect(),
                    faces: cyc.iter().map(|&e| bd[e].3).collect(),
                });
                if path.is_empty() {
                    break;
                }
                continue;
            }
            // Continue from the same vertex if possible, and not straight back.
            let c = cls(cur);
            let start = bd.partition_point(|e| e.0 < c);
            let next = (start..bd.len())
                .take_while(|&e| bd[e].0 == c)
                .filter(|&e| !used[e])
                .min_by_key(|&e| (bd[e].1 != cur, cls(bd[e].2) == cls(prev), e));
            match next {
                Some(e) => {
                    used[e] = true;
                    at[c as usize] = path.len() as u32;
                    path.push(e);
                }
                None => {
                    // Stuck: leave this chain open.
                    for &e in &path {
                        at[bd[e].0 as usize] = NONE;
                    }
                    break;
                }
            }
        }
    }
    for v in 0..nv as u32 {
        weld[v as usize] = root(&mut weld, v);
    }
    for l in &mut loops {
        for v in &mut l.verts {
            *v = weld[*v as usize];
        }
    }
    (loops, weld)
}

/// Union–find root with path halving.
fn root(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        let g = p[p[x as usize] as usize];
        p[x as usize] = g;
        x = g;
    }
    x
}

/// Joins the sets of `a` and `b` (the lower index becomes the root).
fn join(p: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (root(p, a), root(p, b));
    if ra != rb {
        p[ra.max(rb) as usize] = ra.min(rb);
    }
}

/// Triangulates the loop `lp` (boundary half-edges `lp[i] → lp[i + 1]`, with `nb[i]` the
/// unit normal of the face beyond edge `i`, `None` for a chord) into `m`, recording new
/// edges in `edges`.
fn fill_loop(
    m: &mut Mesh,
    lp: &[u32],
    nb: &[Option<DVec3>],
    edges: &mut FxHashSet<u64>,
    area_tol: f64,
) {
    let n = lp.len();
    if n < 3 {
        return;
    }
    if n > DP_MAX {
        if let Some((i, j)) = best_chord(m, lp, edges) {
            edges.insert(edge_key(lp[i], lp[j]));
            // lp[i..=j] closed by the chord j→i; lp[j..] + lp[..=i] closed by i→j.
            let a: Vec<u32> = lp[i..=j].to_vec();
            let mut na: Vec<Option<DVec3>> = nb[i..j].to_vec();
            na.push(None);
            let mut b: Vec<u32> = lp[j..].to_vec();
            b.extend_from_slice(&lp[..=i]);
            let mut nbb: Vec<Option<DVec3>> = nb[j..].to_vec();
            nbb.extend_from_slice(&nb[..i]);
            nbb.push(None);
            fill_loop(m, &a, &na, edges, area_tol);
            fill_loop(m, &b, &nbb, edges, area_tol);
            return;
        }
    } else if let Some(tris) = liepa(m, lp, nb, edges, area_tol) {
        for t in tris {
            for k in 0..3 {
                edges.insert(edge_key(t[k], t[(k + 1) % 3]));
            }
            m.triangles.push(t);
        }
        return;
    }
    // Fallback: a fan around the centroid (only new edges).
    let c = lp.iter().map(|&v| m.positions[v as usize]).sum::<DVec3>() / n as f64;
    let ci = m.positions.len() as u32;
    m.positions.push(c);
    for i in 0..n {
        let (a, b) = (lp[i], lp[(i + 1) % n]);
        m.triangles.push([b, a, ci]);
        edges.insert(edge_key(a, ci));
    }
}

/// The chord `(i, j)`, `i < j`, that cuts loop `lp` in two with both sides at least a
/// third of it, is not an edge already, and is shortest relative to the loop length on
/// its shorter side.
fn best_chord(m: &Mesh, lp: &[u32], edges: &FxHashSet<u64>) -> Option<(usize, usize)> {
    let n = lp.len();
    let p = |i: usize| m.positions[lp[i] as usize];
    // arc[i]: loop length from vertex 0 to vertex i.
    let mut arc = vec![0.0; n + 1];
    for i in 0..n {
        arc[i + 1] = arc[i] + (p((i + 1) % n) - p(i)).length();
    }
    let total = arc[n];
    let min_gap = n.div_ceil(3);
    let stride = (n / 1000).max(1);
    let mut best: Option<(f64, usize, usize)> = None;
    for i in (0..n).step_by(stride) {
        for j in (i + min_gap..=(i + n - min_gap).min(n - 1)).step_by(stride) {
            if edges.contains(&edge_key(lp[i], lp[j])) {
                continue;
            }
            let along = arc[j] - arc[i];
            let span = along.min(total - along);
            let score = (p(j) - p(i)).length() / span.max(f64::MIN_POSITIVE);
            if score.is_finite() && best.is_none_or(|b| score < b.0) {
                best = Some((score, i, j));
            }
        }
    }
    best.map(|b| (b.1, b.2))
}

/// Weight of a partial triangulation: largest 1 − cos of a dihedral angle, then area.
#[derive(Clone, Copy, PartialEq)]
struct Weight {
    angle: f64,
    area: f64,
}

impl Weight {
    const INF: Weight = Weight {
        angle: f64::INFINITY,
        area: f64::INFINITY,
    };
    fn less(&self, o: &Weight) -> bool {
        self.angle < o.angle || (self.angle == o.angle && self.area < o.area)
    }
}

/// Liepa's minimum (max dihedral angle, area) triangulation of loop `lp`; `None` when
/// every triangulation would reuse an existing edge.
fn liepa(
    m: &Mesh,
    lp: &[u32],
    nb: &[Option<DVec3>],
    edges: &FxHashSet<u64>,
    area_tol: f64,
) -> Option<Vec<[u32; 3]>> {
    let n = lp.len();
    let p = |i: usize| m.positions[lp[i] as usize];
    let idx = |i: usize, j: usize| i * n + j;
    let mut wt = vec![Weight::INF; n * n];
    let mut lam = vec![NONE; n * n];
    // Unit normal of the triangle on top of (i, j) (emitted as [i, j, lam]).
    let mut top = vec![DVec3::ZERO; n * n];
    for i in 0..n - 1 {
        wt[idx(i, i + 1)] = Weight {
            angle: 0.0,
            area: 0.0,
        };
    }
    let bend = |a: DVec3, b: Option<DVec3>| match b {
        Some(b) if a != DVec3::ZERO && b != DVec3::ZERO => 1.0 - a.dot(b).clamp(-1.0, 1.0),
        Some(_) => 2.0,
        None => 0.0,
    };
    for len in 2..n {
        for i in 0..n - len {
            let j = i + len;
            let outer = i == 0 && j == n - 1;
            if !outer && edges.contains(&edge_key(lp[i], lp[j])) {
                continue;
            }
            let mut best = Weight::INF;
            let mut best_k = NONE;
            let mut best_n = DVec3::ZERO;
            for k in i + 1..j {
                let (wl, wr) = (wt[idx(i, k)], wt[idx(k, j)]);
                if wl.angle == f64::INFINITY || wr.angle == f64::INFINITY {
                    continue;
                }
                let (pi, pj, pk) = (p(i), p(j), p(k));
                let cr = (pj - pi).cross(pk - pi);
                let area = 0.5 * cr.length();
                let nt = if area > area_tol {
                    cr.normalize_or_zero()
                } else {
                    DVec3::ZERO
                };
                let left = if k == i + 1 {
                    nb[i]
                } else {
                    Some(top[idx(i, k)])
                };
                let right = if j == k + 1 {
                    nb[k]
                } else {
                    Some(top[idx(k, j)])
                };
                let mut angle = wl.angle.max(wr.angle);
                angle = angle.max(bend(nt, left)).max(bend(nt, right));
                if outer {
                    angle = angle.max(bend(nt, nb[n - 1]));
                }
                if nt == DVec3::ZERO {
                    angle = angle.max(2.0);
                }
                let cand = Weight {
                    angle,
                    area: wl.area + wr.area + area,
                };
                if cand.less(&best) {
                    best = cand;
                    best_k = k as u32;
                    best_n = nt;
                }
            }
            wt[idx(i, j)] = best;
            lam[idx(i, j)] = best_k;
            top[idx(i, j)] = best_n;
        }
    }
    if lam[idx(0, n - 1)] == NONE {
        return None;
    }
    let mut tris = Vec::with_capacity(n - 2);
    let mut stack = vec![(0usize, n - 1)];
    while let Some((i, j)) = stack.pop() {
        if j < i + 2 {
            continue;
        }
        let k = lam[idx(i, j)];
        if k == NONE {
            return None;
        }
        let k = k as usize;
        tris.push([lp[i], lp[j], lp[k]]);
        stack.push((i, k));
        stack.push((k, j));
    }
    Some(tris)
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::time::Instant;

    use proptest::prelude::*;

    use super::*;
    use crate::mesh::report::MeshReport;
    use crate::repair::clean::clean;
    use crate::repair::clean::tests::{cube, is_closed, sphere};

    fn tol() -> Tolerances {
        Tolerances::default()
    }

    /// Drops the faces whose centroid is within `deg` degrees of direction `d`.
    fn punch(m: &mut Mesh, d: DVec3, deg: f64) {
        let d = d.normalize();
        let c = deg.to_radians().cos();
        let keep: Vec<[u32; 3]> = (0..m.triangles.len())
            .filter(|&t| {
                let [a, b, e] = m.corners(t);
                ((a + b + e) / 3.0).normalize().dot(d) < c
            })
            .map(|t| m.triangles[t])
            .collect();
        m.triangles = keep;
    }

    fn boundary(m: &Mesh) -> usize {
        MeshReport::of(m, false, &tol()).boundary_edges
    }

    #[test]
    fn cube_without_a_face_gets_two_triangles() {
        let mut m = cube(DVec3::ZERO, 1.0);
        m.triangles.drain(2..4);
        let (out, r) = fill_holes(&m, &tol());
        assert_eq!(
            r.fixes,
            vec![Fix::FilledHoles {
                holes: 1,
                triangles: 2
            }]
        );
        assert!(is_closed(&out));
        assert!((out.signed_volume() - 1.0).abs() < 1e-12);
        assert_eq!(out.positions.len(), 8);
        // Closed: nothing more to do.
        let (again, r) = fill_holes(&out, &tol());
        assert!(r.is_empty());
        assert_eq!(again, out);
    }

    #[test]
    fn punched_sphere_closes_with_little_volume_lost() {
        let full = sphere(7);
        let v0 = full.signed_volume();
        let mut m = full.clone();
        // The big hole: four overlapping 15° caps 20° apart along a meridian.
        for k in 0..4 {
            let a = (20.0 * k as f64 + 20.0f64).to_radians();
            punch(&mut m, DVec3::new(a.sin(), 0.1, a.cos()), 15.0);
        }
        let big = boundary(&m);
        assert!(big > 300, "the big hole has {big} boundary edges");
        punch(&mut m, DVec3::new(-1.0, -0.1, 0.05), 10.0);
        punch(&mut m, DVec3::new(-0.2, 1.0, -0.3), 4.0);
        punch(&mut m, DVec3::new(-0.5, -0.6, -0.7), 1.0);
        // And one face far from the others.
        let lone = (0..m.triangles.len())
            .max_by(|&a, &b| {
                let c = |t: usize| {
                    m.corners(t)
                        .iter()
                        .sum::<DVec3>()
                        .dot(DVec3::new(0.1, -1.0, 0.3))
                };
                c(a).total_cmp(&c(b))
            })
            .unwrap_or(0);
        m.triangles.remove(lone);
        let (m, r0) = clean(&m, &tol());
        assert!(r0.is_empty(), "{r0}");
        let t = Instant::now();
        let (out, r) = fill_holes(&m, &tol());
        let dt = t.elapsed();
        let Some(&Fix::FilledHoles { holes, triangles }) = r.fixes.first() else {
            panic!("no holes filled: {r}");
        };
        println!(
            "sphere: {} boundary edges ({big} in the big hole), {holes} holes, {triangles} triangles, {dt:?}",
            boundary(&m)
        );
        assert_eq!(holes, 5);
        assert!(is_closed(&out));
        let v = out.signed_volume();
        println!("volume {v:.5} of {v0:.5} ({:+.2} %)", 100.0 * (v - v0) / v0);
        assert!((v - v0).abs() < 0.03 * v0, "volume {v} vs {v0}");
        let rep = MeshReport::of(&out, true, &tol());
        assert!(rep.require_solid().is_ok());
        assert_eq!(rep.self_intersecting_pairs, 0);
    }

    #[test]
    fn the_elephant_closes() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/data/elephant_with_holes_cgal_4463t.stl");
        let m = crate::mesh::io::load(&path).expect("the elephant loads");
        let before = MeshReport::of(&m, false, &tol());
        let t = Instant::now();
        let (c, rc) = clean(&m, &tol());
        let t_clean = t.elapsed();
        let (out, rf) = fill_holes(&c, &tol());
        let t_all = t.elapsed();
        let after = MeshReport::of(&out, true, &tol());
        println!(
            "elephant: {} boundary edges; clean: {rc} ({t_clean:?}); fill: {rf}; total {t_all:?}; {} triangles, volume {:.4e} mm³ (box {:?}), {} self-intersecting pairs (input {})",
            before.boundary_edges, after.triangles, after.signed_volume_mm3, after.bbox_mm.size(), after.self_intersecting_pairs,
            MeshReport::of(&m, true, &tol()).self_intersecting_pairs
        );
        assert_eq!(before.boundary_edges, 1353);
        assert!(after.is_closed_manifold(), "{after:?}");
        assert!(is_closed(&out));
        assert!(after.signed_volume_mm3 > 0.0);
        assert_eq!(after.self_intersecting_pairs, 0);
        assert!(matches!(rf.fixes.as_slice(), [Fix::FilledHoles { .. }]));
    }

    #[test]
    fn figure_eight_boundary_splits_into_two_loops() {
        // Two faces removed from a cube that touch at one corner only: the boundary visits
        // that corner twice.
        let mut m = sphere(1);
        let (a, b) = {
            let t = &m.triangles;
            let mut pair = None;
            'o: for i in 0..t.len() {
                for j in i + 1..t.len() {
                    let shared = t[i].iter().filter(|v| t[j].contains(v)).count();
                    if shared == 1 {
                        pair = Some((i, j));
                        break 'o;
                    }
                }
            }
            pair.expect("two faces sharing one vertex")
        };
        m.triangles.remove(b);
        m.triangles.remove(a);
        let (out, r) = fill_holes(&m, &tol());
        assert_eq!(
            r.fixes,
            vec![Fix::FilledHoles {
                holes: 2,
                triangles: 2
            }]
        );
        assert!(is_closed(&out));
    }

    /// What was done to a closed mesh, for the property below.
    #[derive(Debug)]
    struct Damage {
        holes: usize,
        flips: usize,
        splits: usize,
        dups: usize,
    }

    /// Breaks `sphere(3)`: punches holes (a face and, with `ring`, its vertex neighbours),
    /// flips faces and duplicates others away from the holes, and splits vertices away from
    /// the holes (a proper subset of each one's faces moves to a coincident copy).
    fn damage(
        holes: &[(usize, bool)],
        flips: &[usize],
        dups: &[usize],
        splits: &[(usize, u32)],
    ) -> (Mesh, Damage) {
        let mut m = sphere(3);
        let nf = m.triangles.len();
        let nv = m.positions.len();
        let mut faces_of: Vec<Vec<usize>> = vec![Vec::new(); nv];
        for (f, t) in m.triangles.iter().enumerate() {
            for &v in t {
                faces_of[v as usize].push(f);
            }
        }
        let mut gone = vec![false; nf];
        let mut near_hole = vec![false; nv];
        let mut n_holes = 0;
        for &(f, ring) in holes {
            let f = f % nf;
            if gone[f] {
                continue;
            }
            n_holes += 1;
            let mut region = vec![f];
            if ring {
                for &v in &m.triangles[f] {
                    region.extend(&faces_of[v as usize]);
                }
            }
            for g in region {
                gone[g] = true;
                for &v in &m.triangles[g] {
                    near_hole[v as usize] = true;
                }
            }
        }
        let touches_hole =
            |m: &Mesh, f: usize| m.triangles[f].iter().any(|&v| near_hole[v as usize]);
        let mut used = gone.clone();
        let mut n_flips = 0;
        for &f in flips {
            let f = f % nf;
            if used[f] || touches_hole(&m, f) {
                continue;
            }
            used[f] = true;
            m.triangles[f].swap(1, 2);
            n_flips += 1;
        }
        let mut extra = Vec::new();
        for &f in dups {
            let f = f % nf;
            if used[f] {
                continue;
            }
            used[f] = true;
            extra.push(m.triangles[f]);
        }
        let n_dups = extra.len();
        let mut n_splits = 0;
        let mut split_done = vec![false; nv];
        for &(v, mask) in splits {
            let v = v % nv;
            let fs = &faces_of[v];
            let k = fs.len() as u32;
            let mask = mask % ((1 << k) - 2) + 1; // a nonempty proper subset
            if near_hole[v] || split_done[v] {
                continue;
            }
            split_done[v] = true;
            let copy = m.positions.len() as u32;
            m.positions.push(m.positions[v]);
            for (i, &f) in fs.iter().enumerate() {
                if mask & (1 << i) != 0 {
                    for x in m.triangles[f].iter_mut() {
                        if *x == v as u32 {
                            *x = copy;
                        }
                    }
                }
            }
            n_splits += 1;
        }
        let mut triangles: Vec<[u32; 3]> = (0..nf)
            .filter(|&f| !gone[f])
            .map(|f| m.triangles[f])
            .collect();
        triangles.extend(extra);
        m.triangles = triangles;
        (
            m,
            Damage {
                holes: n_holes,
                flips: n_flips,
                splits: n_splits,
                dups: n_dups,
            },
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Clean and fill repair any such damage: closed, oriented, about the original
        /// volume, and the report names every kind of damage done (and no other of these).
        #[test]
        fn damaged_sphere_is_repaired(
            holes in prop::collection::vec((0usize..512, any::<bool>()), 0..4),
            flips in prop::collection::vec(0usize..512, 0..8),
            dups in prop::collection::vec(0usize..512, 0..5),
            splits in prop::collection::vec((0usize..258, any::<u32>()), 0..4),
        ) {
            let (m, d) = damage(&holes, &flips, &dups, &splits);
            let v0 = sphere(3).signed_volume();
            let (c, mut r) = clean(&m, &tol());
            let (out, rf) = fill_holes(&c, &tol());
            r.extend(rf);
            prop_assert!(is_closed(&out), "not closed after {}", r);
            prop_assert!(MeshReport::of(&out, false, &tol()).require_solid().is_ok());
            let v = out.signed_volume();
            prop_assert!((v - v0).abs() < 0.05 * v0, "volume {} vs {}", v, v0);
            let has = |p: fn(&Fix) -> bool| r.fixes.iter().any(p);
            prop_assert_eq!(has(|f| matches!(f, Fix::FilledHoles { .. })), d.holes > 0, "{:?}: {}", d, r);
            prop_assert_eq!(has(|f| matches!(f, Fix::MergedVertices { .. })), d.splits > 0, "{:?}: {}", d, r);
            prop_assert_eq!(has(|f| matches!(f, Fix::DroppedDuplicateFaces { .. })), d.dups > 0, "{:?}: {}", d, r);
            prop_assert_eq!(has(|f| matches!(f, Fix::FlippedFaces { .. })), d.flips > 0, "{:?}: {}", d, r);
            for f in &r.fixes {
                match *f {
                    Fix::FlippedFaces { faces } => prop_assert_eq!(faces, d.flips),
                    Fix::DroppedDuplicateFaces { faces } => prop_assert_eq!(faces, d.dups),
                    Fix::MergedVertices { vertices } => prop_assert_eq!(vertices, d.splits),
                    _ => {}
                }
            }
        }
    }
}
