//! The lossless repairs: merge near-coincident vertices, drop degenerate and duplicate
//! faces, split non-manifold edges and vertices, orient shells, turn inside-out shells,
//! drop tiny shells and shells inside another.
//!
//! The steps, in order (n faces; every step is O(n log n) or better):
//!
//! - **a. merge**: vertices within `repair_merge_rel`·diagonal of an earlier kept vertex
//!   (index order; the close pairs from one sort along a generic direction, a grid hash
//!   where that crowds) become that vertex.
//! - **b. degenerate**: faces with a repeated vertex are dropped. A zero-area face (area
//!   ≤ `degenerate_area_rel`·diag², or height over its longest edge `ab` ≤ the merge
//!   tolerance) is a cap whose third vertex `c` lies on `ab`: it is dropped and the face
//!   across `ab` is split at `c` into two, so no hole or T-junction is left (a worklist,
//!   with a budget of 2n + 64 splits; the faces on an edge from per-vertex face rows).
//! - **c. duplicates**: faces on the same three vertices: same orientation, one is kept;
//!   opposite orientations cancel in pairs (a zero-thickness fin).
//! - **d. non-manifold edges**: the faces around an edge with more than two are sorted by
//!   angle around the edge axis and paired so each pair bounds one solid wedge (a face
//!   using `b→a` pairs with the next one, rotating toward its inside, that uses `a→b`;
//!   angular neighbours when orientations disagree).
//! - **e. non-manifold vertices**: the corners around a vertex, joined through the edge
//!   pairing, form fans; each fan after the first gets its own copy of the vertex.
//! - **f. orientation**: per shell (faces joined through the pairing) a BFS gives every
//!   face the orientation that makes paired edges run opposite ways; the minority is
//!   turned. Non-orientable shells are left as they are.
//! - **g. shells**: closed shells are nested by a box tree and `Bvh::contains` (majority
//!   of a few face centroids). With the generalized winding number w (+1 per enclosing
//!   outward shell, −1 per inward one; a shell whose outermost container is inside out
//!   counts with its sign turned), a shell is kept when it separates w ≤ 0 from w > 0:
//!   outward with w = 0 outside it, or inward (a cavity) with w = 1 outside it. Kept
//!   shells are turned to that orientation (`InvertedShells`); the rest add nothing to
//!   the solid (`RemovedInnerShells`). An open shell inside no closed one is turned
//!   when its volume (about its box centre) is clearly negative.
//! - **h. tiny shells**: closed shells with |volume| ≤ `repair_tiny_shell_rel`·diag³ or
//!   fewer than 4 faces, and open shells with fewer than 3 faces (nothing a hole filler
//!   could make a solid of), are dropped. They are found before g so they take no part
//!   in the nesting.
//!
//! Counts are reported net of what the steps undid: vertices merged in a and split again
//! in e into the same fans count as neither (so `clean` is idempotent: its output has
//! coincident but separate vertices where two solids touch, and cleaning it again
//! reports nothing). A mesh that needs nothing comes back identical (positions and
//! triangles in the same order) less the vertices no triangle uses.
//!
//! A pass runs again on its own output until that reports nothing, unless the pass was
//! settled ([`Pass::settled`]: only merges, caps and duplicates, slivers left only where
//! no duplicate went after, the box kept), which a property test shows a second pass would
//! leave as it is. So a model with a few zero-area
//! faces costs one pass, not two.

use std::collections::VecDeque;

use glam::DVec3;
use rustc_hash::FxHashMap;

use super::{Fix, RepairReport};
use crate::geom::Aabb;
use crate::mesh::bvh::Bvh;
use crate::mesh::{FaceRows, Mesh};
use crate::tolerance::Tolerances;

/// No index (no partner half-edge, no vertex yet).
const NONE: u32 = u32::MAX;

/// Cleans `mesh` without changing its shape: see the module docs for the steps. Returns
/// the cleaned mesh (vertices in the order of the input vertex each came from, faces in
/// input order with split halves appended) and what was done. Never panics; faces with
/// out-of-range indices are dropped.
///
/// The steps run again on their own output until it needs nothing (at most
/// [`MAX_PASSES`] times; one pass suffices but for knotted garbage, where say an edge with
/// three faces pairs differently once the faces are oriented), so cleaning the result
/// reports nothing. The counts are the passes' sums. A pass that is
/// [`Pass::settled`] is not checked by another (that one would find nothing).
pub fn clean(mesh: &Mesh, tol: &Tolerances) -> (Mesh, RepairReport) {
    let c = clean_traced(mesh, tol);
    (c.mesh, c.report)
}

/// What [`clean_traced`] made.
pub struct Cleaned {
    /// The cleaned mesh, as [`clean`] gives it.
    pub mesh: Mesh,
    /// What was done.
    pub report: RepairReport,
    /// Per triangle of `mesh`, the triangle of the input it was made from: the same one
    /// with its corners merged, renumbered, reordered or turned, or the half of it that a
    /// split across a cap left in its place (other corners then); `u32::MAX` for the
    /// halves such splits appended. Each input triangle at most once.
    pub origin: Vec<u32>,
}

/// [`clean`], also saying where each triangle came from ([`Cleaned::origin`]), so
/// [`crate::mesh::report::MeshReport::after_change`] can tell the unchanged ones without
/// hashing both meshes.
pub fn clean_traced(mesh: &Mesh, tol: &Tolerances) -> Cleaned {
    let first = clean_once(mesh, tol);
    let (mut out, mut origin) = (first.mesh, first.origin);
    let (mut total, mut settled) = (first.counts, first.settled);
    let mut passes = 1;
    while !total.is_zero() && !settled && passes < MAX_PASSES {
        let next = clean_once(&out, tol);
        passes += 1;
        if next.counts.is_zero() {
            break;
        }
        total.add(&next.counts);
        origin = chain_origins(&origin, &next.origin);
        (out, settled) = (next.mesh, next.settled);
    }
    Cleaned {
        mesh: out,
        report: total.report(),
        origin,
    }
}

/// The origins ([`Cleaned::origin`]) of two changes one after the other: `first` from
/// mesh A to B, `then` from B to C. Per triangle of C, the triangle of A (or `u32::MAX`).
pub(crate) fn chain_origins(first: &[u32], then: &[u32]) -> Vec<u32> {
    then.iter()
        .map(|&f| first.get(f as usize).copied().unwrap_or(NONE))
        .collect()
}

/// At most this many passes of the steps (see [`clean`]).
pub const MAX_PASSES: usize = 4;

/// The counts of one pass.
#[derive(Clone, Copy, Default)]
struct Counts {
    merged: usize,
    degenerate: usize,
    duplicate: usize,
    split_edges: usize,
    split_vertices: usize,
    flipped: usize,
    inverted: usize,
    inner: (usize, usize),
    tiny: (usize, usize),
}

impl Counts {
    fn add(&mut self, o: &Counts) {
        self.merged += o.merged;
        self.degenerate += o.degenerate;
        self.duplicate += o.duplicate;
        self.split_edges += o.split_edges;
        self.split_vertices += o.split_vertices;
        self.flipped += o.flipped;
        self.inverted += o.inverted;
        self.inner.0 += o.inner.0;
        self.inner.1 += o.inner.1;
        self.tiny.0 += o.tiny.0;
        self.tiny.1 += o.tiny.1;
    }
    fn is_zero(&self) -> bool {
        self.report().is_empty()
    }
    fn report(&self) -> RepairReport {
        let mut r = RepairReport::default();
        r.push(Fix::MergedVertices {
            vertices: self.merged,
        });
        r.push(Fix::DroppedDegenerateFaces {
            faces: self.degenerate,
        });
        r.push(Fix::DroppedDuplicateFaces {
            faces: self.duplicate,
        });
        r.push(Fix::SplitNonManifoldEdges {
            edges: self.split_edges,
        });
        r.push(Fix::SplitNonManifoldVertices {
            vertices: self.split_vertices,
        });
        r.push(Fix::FlippedFaces {
            faces: self.flipped,
        });
        r.push(Fix::InvertedShells {
            shells: self.inverted,
        });
        r.push(Fix::RemovedInnerShells {
            shells: self.inner.0,
            triangles: self.inner.1,
        });
        r.push(Fix::RemovedTinyShells {
            shells: self.tiny.0,
            triangles: self.tiny.1,
        });
        r
    }
}

/// What one pass of the steps made.
struct Pass {
    mesh: Mesh,
    /// Per face of `mesh`, the face of the pass's input it was made from (`NONE` for the
    /// halves step b appended), each input face at most once.
    origin: Vec<u32>,
    counts: Counts,
    /// Another pass over `mesh` would do nothing: this one changed the mesh only by
    /// merging (step a), by dropping and splitting caps until none was left (b, within
    /// its budget) and by dropping duplicates (c), and the diagonal of the used vertices'
    /// box (so every tolerance) is the same. Caps b left as slivers (a quad whose other
    /// diagonal would make a cap again) are allowed only where c then dropped nothing, so
    /// that their last look saw the faces the output has. Every output vertex stands at
    /// its kept vertex's position ([`assemble`]), so the vertices are more than the
    /// tolerance apart (a vertex is kept only when no earlier kept one is that near, and a
    /// settled pass split no fan); no
    /// face is repeated or flat but those slivers, each of which b would look at, on the
    /// same faces, and leave again; and steps d–h, which found nothing to do in these
    /// faces and vertices, would find nothing again: the pass would return `mesh` as it
    /// is. A property test checks this on spoiled spheres.
    settled: bool,
}

/// One pass of the steps a–h.
fn clean_once(mesh: &Mesh, tol: &Tolerances) -> Pass {
    let input = &mesh.positions;
    let n_in = input.len();
    // The faces in range, and the input face of each.
    let (tris, tri_origin): (Vec<[u32; 3]>, Vec<u32>) = mesh
        .triangles
        .iter()
        .enumerate()
        .filter(|(_, t)| t.iter().all(|&i| (i as usize) < n_in))
        .map(|(f, t)| (*t, f as u32))
        .unzip();
    let raw_diag = used_bbox(input, &tris).diagonal();
    let diag = if raw_diag.is_finite() { raw_diag } else { 0.0 };
    let len_tol = tol.repair_merge_rel * diag;
    let area_tol = tol.degenerate_area_rel * diag * diag;
    let tiny_vol = tol.repair_tiny_shell_rel * diag * diag * diag;

    // a. Merge.
    let (pos, rep) = merge(input, &tris, len_tol);
    let mut w = Work {
        pos,
        faces: tris
            .iter()
            .map(|t| [rep[t[0] as usize], rep[t[1] as usize], rep[t[2] as usize]])
            .collect(),
        orig: tris.clone(),
        alive: vec![true; tris.len()],
    };

    // b. Degenerate faces.
    let (degenerate, caps_left, caps_kept) = drop_degenerate(&mut w, area_tol, len_tol);
    // c. Duplicate faces.
    let duplicate = drop_duplicates(&mut w);
    // d. Non-manifold edges: pair the half-edges.
    let (partner, non_manifold, crowded_edges) = pair_half_edges(&w);
    // e. Non-manifold vertices: one vertex per fan.
    let vertices_before_fans = w.pos.len();
    split_fans(&mut w, &partner);
    let fans_split = w.pos.len() > vertices_before_fans;
    // An edge counts as split when the faces of a crowded input edge now lie on more than
    // one edge (an odd face out whose corners stay in the others' fans stays on it).
    let spread = |g: &Vec<u32>| {
        let mut keys: Vec<u64> = g
            .iter()
            .map(|&h| {
                let (f, k) = ((h / 3) as usize, (h % 3) as usize);
                edge_key(w.faces[f][k], w.faces[f][(k + 1) % 3])
            })
            .collect();
        keys.sort_unstable();
        keys.dedup();
        keys.len() > 1
    };
    let split_edges = non_manifold
        .iter()
        .filter(|crowded| crowded.iter().any(spread))
        .count();
    // f. Orientation.
    let (shell_of, shells, flipped) = orient(&mut w, &partner);
    // g, h. Nesting, inside-out and tiny shells.
    let verdict = judge_shells(&mut w, &shells, tiny_vol);

    // The output, and the net vertex counts.
    let (out, kept, merged, split_vertices) = assemble(input, &w, &shell_of, &verdict.drop);
    // Faces past the input's are halves appended by step b.
    let origin = kept
        .iter()
        .map(|&f| tri_origin.get(f).copied().unwrap_or(NONE))
        .collect();

    let counts = Counts {
        merged,
        degenerate,
        duplicate,
        split_edges,
        split_vertices,
        flipped,
        inverted: verdict.inverted,
        inner: verdict.inner,
        tiny: verdict.tiny,
    };
    // A cap step b left as it is stays so in another pass unless step c took a face
    // (maybe its neighbour) from the mesh step b ended with.
    let settled = !caps_left
        && (caps_kept == 0 || duplicate == 0)
        && !crowded_edges
        && !fans_split
        && flipped == 0
        && verdict.inverted == 0
        && verdict.inner == (0, 0)
        && verdict.tiny == (0, 0)
        && used_bbox(&out.positions, &out.triangles)
            .diagonal()
            .to_bits()
            == raw_diag.to_bits();
    Pass {
        mesh: out,
        origin,
        counts,
        settled,
    }
}

/// The mesh being cleaned: working vertices and faces, and for every face corner the
/// input vertex it came from (for the net counts and the output positions).
struct Work {
    /// Working vertex positions, mm (merged; copies appended by the fan split).
    pos: Vec<DVec3>,
    /// Faces as working vertex indices.
    faces: Vec<[u32; 3]>,
    /// Per face corner, the input vertex it came from.
    orig: Vec<[u32; 3]>,
    /// False for dropped faces.
    alive: Vec<bool>,
}

impl Work {
    fn corners(&self, f: usize) -> [DVec3; 3] {
        let t = self.faces[f];
        [
            self.pos[t[0] as usize],
            self.pos[t[1] as usize],
            self.pos[t[2] as usize],
        ]
    }
    fn flip(&mut self, f: usize) {
        self.faces[f].swap(1, 2);
        self.orig[f].swap(1, 2);
    }
}

/// Box of the vertices that `tris` use.
fn used_bbox(pos: &[DVec3], tris: &[[u32; 3]]) -> Aabb {
    let mut b = Aabb::EMPTY;
    for t in tris {
        for &i in t {
            b.grow(pos[i as usize]);
        }
    }
    b
}

/// Union–find root with path halving.
fn find(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        let g = p[p[x as usize] as usize];
        p[x as usize] = g;
        x = g;
    }
    x
}

/// Joins the sets of `a` and `b` (the smaller root becomes the root: deterministic).
fn union(p: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(p, a), find(p, b));
    if ra != rb {
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        p[hi as usize] = lo;
    }
}

/// Step a: merges every used vertex into the first earlier kept vertex within `tol_mm`
/// (exact bit equality when `tol_mm` is not positive). Returns the kept positions and,
/// per input vertex, its merged index (`NONE` for unused vertices).
///
/// Close pairs come from one sort along a generic direction ([`merge_by_sweep`]); where
/// that finds too many candidates (vertices crowded in one slab across that direction),
/// from a grid ([`merge_by_grid`]). Both give the same answer (a property test).
fn merge(input: &[DVec3], tris: &[[u32; 3]], tol_mm: f64) -> (Vec<DVec3>, Vec<u32>) {
    let mut used = vec![false; input.len()];
    for t in tris {
        for &i in t {
            used[i as usize] = true;
        }
    }
    if !(tol_mm > 0.0 && tol_mm.is_finite()) {
        let mut rep = vec![NONE; input.len()];
        let mut pos: Vec<DVec3> = Vec::new();
        let mut map: FxHashMap<[u64; 3], u32> = FxHashMap::default();
        for (i, &p) in input.iter().enumerate() {
            if !used[i] {
                continue;
            }
            let k = crate::mesh::position_key(p);
            rep[i] = *map.entry(k).or_insert_with(|| {
                pos.push(p);
                (pos.len() - 1) as u32
            });
        }
        return (pos, rep);
    }
    merge_by_sweep(input, &used, tol_mm).unwrap_or_else(|| merge_by_grid(input, &used, tol_mm))
}

/// A direction no axis, diagonal or simple lattice direction lies along (powers of the
/// plastic number), so that distinct vertices rarely project close to each other.
const SWEEP_DIRECTION: [f64; 3] = [1.0, 0.754_877_666_246_692_7, 0.569_840_290_998_053_2];

/// [`merge`] (for a positive, finite `tol_mm`) with the candidate pairs from one parallel
/// sort of the used vertices by their projection on [`SWEEP_DIRECTION`]: two vertices
/// within `tol_mm` project within `tol_mm` (plus the rounding of the projections), so
/// the pairs inside such a window, tested exactly, are all the close pairs. A vertex in
/// no close pair is kept and takes no other; the greedy rule then runs over the close
/// pairs alone, in vertex order. `None` when the windows hold more than a few candidates
/// per vertex, or a coordinate is not finite: [`merge_by_grid`] decides then.
fn merge_by_sweep(input: &[DVec3], used: &[bool], tol_mm: f64) -> Option<(Vec<DVec3>, Vec<u32>)> {
    use rayon::prelude::*;
    let d = DVec3::from_array(SWEEP_DIRECTION).normalize();
    let n = input.len();
    let mut by_s: Vec<(f64, u32)> = (0..n)
        .into_par_iter()
        .with_min_len(1 << 14)
        .filter(|&i| used[i])
        .map(|i| (input[i].dot(d), i as u32))
        .collect();
    // Not finite (NaN or infinite) when any coordinate is not.
    let reach = by_s
        .par_iter()
        .map(|&(_, i)| match input[i as usize] {
            p if p.is_finite() => p.abs().element_sum(),
            _ => f64::INFINITY,
        })
        .reduce(|| 0.0, f64::max);
    if !reach.is_finite() {
        return None;
    }
    by_s.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    // |Δs| ≤ |Δp| ≤ tol; each projection is off by at most a few ulps of `reach`.
    let window = tol_mm * (1.0 + 1e-9) + 1e-13 * reach;
    const CHUNK: usize = 1 << 14;
    // Per chunk of the sorted order: its close pairs (higher vertex, lower), or `None`
    // past its share of the budget of candidates.
    let found: Vec<Option<Vec<(u32, u32)>>> = by_s
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut budget = 8 * chunk.len() + 64;
            let mut close = Vec::new();
            for (k, &(s, i)) in chunk.iter().enumerate() {
                for &(t, j) in &by_s[c * CHUNK + k + 1..] {
                    if t - s > window {
                        break;
                    }
                    budget = budget.checked_sub(1)?;
                    if (input[i as usize] - input[j as usize]).length() <= tol_mm {
                        close.push((i.max(j), i.min(j)));
                    }
                }
            }
            Some(close)
        })
        .collect();
    let mut close: Vec<(u32, u32)> = Vec::new();
    for f in found {
        close.extend(f?);
    }
    // In vertex order, each merged into its least earlier kept close vertex: `into[i]`.
    close.sort_unstable();
    let mut into = vec![NONE; n];
    for group in close.chunk_by(|a, b| a.0 == b.0) {
        let i = group[0].0 as usize;
        into[i] = group
            .iter()
            .map(|&(_, j)| j)
            .find(|&j| into[j as usize] == NONE)
            .unwrap_or(NONE);
    }
    let mut rep = vec![NONE; n];
    let mut pos: Vec<DVec3> = Vec::with_capacity(by_s.len());
    for i in 0..n {
        if !used[i] {
            continue;
        }
        rep[i] = match into[i] {
            NONE => {
                pos.push(input[i]);
                (pos.len() - 1) as u32
            }
            j => rep[j as usize],
        };
    }
    Some((pos, rep))
}

/// [`merge`] (for a positive, finite `tol_mm`) with the candidates from a grid hash:
/// each used vertex, in order, against the kept vertices in the cells its ball meets.
fn merge_by_grid(input: &[DVec3], used: &[bool], tol_mm: f64) -> (Vec<DVec3>, Vec<u32>) {
    let mut rep = vec![NONE; input.len()];
    let mut pos: Vec<DVec3> = Vec::new();
    // Cells of 16·tol: a ball of radius tol meets at most two cells per axis, and mostly
    // one (a cell of 4·tol made it meet two per axis half the time, ~3.4 lookups a vertex
    // instead of ~1.4), while a cell stays small enough that a cluster of vertices spaced
    // just above tol does not fill one chain. Cells only index: the distances decide.
    let cell = 16.0 * tol_mm;
    let key = |x: f64| (x / cell).floor() as i64;
    let mut head: FxHashMap<[i64; 3], u32> =
        FxHashMap::with_capacity_and_hasher(input.len(), Default::default());
    let mut next: Vec<u32> = Vec::with_capacity(input.len());
    for (i, &p) in input.iter().enumerate() {
        if !used[i] {
            continue;
        }
        // The cells of every point whose rounded distance is within tol: a little past
        // tol, as `p.x − tol` rounds (near 0 by up to an ulp of tol) and so does the
        // distance (by a few ulps of itself); `key` is monotone, so this covers them.
        let r = tol_mm * (1.0 + 1e-9) + 1e-15 * p.abs().max_element();
        let lo = [key(p.x - r), key(p.y - r), key(p.z - r)];
        let hi = [key(p.x + r), key(p.y + r), key(p.z + r)];
        let mut best = NONE;
        for x in lo[0]..=hi[0].min(lo[0].saturating_add(1)) {
            for y in lo[1]..=hi[1].min(lo[1].saturating_add(1)) {
                for z in lo[2]..=hi[2].min(lo[2].saturating_add(1)) {
                    let mut j = head.get(&[x, y, z]).copied().unwrap_or(NONE);
                    while j != NONE {
                        if j < best && (pos[j as usize] - p).length() <= tol_mm {
                            best = j;
                        }
                        j = next[j as usize];
                    }
                }
            }
        }
        if best == NONE {
            best = pos.len() as u32;
            pos.push(p);
            let c = [key(p.x), key(p.y), key(p.z)];
            let h = head.entry(c).or_insert(NONE);
            next.push(*h);
            *h = best;
        }
        rep[i] = best;
    }
    (pos, rep)
}

/// If the triangle `p` has zero area (area ≤ `area_tol`, or height over its longest edge
/// ≤ `len_tol`), the index `k` of its longest edge (corners `k`, `k + 1`).
fn flat_edge(p: &[DVec3; 3], area_tol: f64, len_tol: f64) -> Option<usize> {
    let l = [
        (p[1] - p[0]).length_squared(),
        (p[2] - p[1]).length_squared(),
        (p[0] - p[2]).length_squared(),
    ];
    let mut k = 0;
    for i in 1..3 {
        if l[i] > l[k] {
            k = i;
        }
    }
    let twice_area = (p[1] - p[0]).cross(p[2] - p[0]).length();
    let flat = 0.5 * twice_area <= area_tol || twice_area <= len_tol * l[k].sqrt();
    flat.then_some(k)
}

fn edge_key(a: u32, b: u32) -> u64 {
    ((a.min(b) as u64) << 32) | a.max(b) as u64
}

/// Faces per undirected edge, for the few edges the cap worklist of step b asks about:
/// the faces around each vertex (rows by counting, no sort), searched from the end of
/// the edge with fewer, and the edges changed since in a map (looked up only, never
/// iterated).
///
/// Invariant: an edge not in `changed` has the faces it had when the rows were built
/// (every face that gains or loses an edge touches the edge's entry first), so a search
/// of the current faces in a row built then finds them. Where both ends have more than
/// [`LONG_ROW`] faces (a hub such as a fan's apex), a sorted table of every edge is
/// built once instead, so a lookup never costs more than O(`LONG_ROW` + log n).
struct EdgeFaces {
    /// The faces alive at each vertex when the rows were built.
    rows: FaceRows,
    /// Every edge of the faces alive when first needed, sorted (only past `LONG_ROW`).
    table: Option<Vec<(u64, u32)>>,
    changed: FxHashMap<u64, Vec<u32>>,
}

/// Past this many faces at both ends of an edge, [`EdgeFaces`] looks it up in a table.
const LONG_ROW: usize = 64;

impl EdgeFaces {
    fn new(w: &Work) -> EdgeFaces {
        let rows = FaceRows::new(&w.faces, w.pos.len(), |f| w.alive[f]);
        EdgeFaces {
            rows,
            table: None,
            changed: FxHashMap::default(),
        }
    }
    /// The faces of `w` now on edge `key`, which is not in `changed`.
    fn unchanged(&mut self, w: &Work, key: u64) -> Vec<u32> {
        let (a, b) = ((key >> 32) as u32, key as u32);
        let (ra, rb) = (self.rows.at(a), self.rows.at(b));
        let short = if ra.len() <= rb.len() { ra } else { rb };
        if short.len() <= LONG_ROW {
            return short
                .iter()
                .copied()
                .filter(|&f| {
                    let t = w.faces[f as usize];
                    w.alive[f as usize] && (0..3).any(|k| edge_key(t[k], t[(k + 1) % 3]) == key)
                })
                .collect();
        }
        let table = self.table.get_or_insert_with(|| {
            let mut table = Vec::with_capacity(w.faces.len() * 3);
            for (f, t) in w.faces.iter().enumerate() {
                if w.alive[f] {
                    for k in 0..3 {
                        table.push((edge_key(t[k], t[(k + 1) % 3]), f as u32));
                    }
                }
            }
            table.sort_unstable();
            table
        });
        let lo = table.partition_point(|e| e.0 < key);
        table[lo..]
            .iter()
            .take_while(|e| e.0 == key)
            .map(|e| e.1)
            .collect()
    }
    /// The faces on edge `key`, sorted.
    fn get(&mut self, w: &Work, key: u64) -> Vec<u32> {
        let mut v = match self.changed.get(&key) {
            Some(v) => v.clone(),
            None => self.unchanged(w, key),
        };
        v.sort_unstable();
        v
    }
    fn entry(&mut self, w: &Work, key: u64) -> &mut Vec<u32> {
        if !self.changed.contains_key(&key) {
            let v = self.unchanged(w, key);
            self.changed.insert(key, v);
        }
        self.changed.entry(key).or_default()
    }
    /// Face `f` (of three distinct vertices, so on each of its edges once) is now `t`.
    fn add_face(&mut self, w: &Work, t: [u32; 3], f: u32) {
        for k in 0..3 {
            // A search of the current faces may have found `f` already.
            let faces = self.entry(w, edge_key(t[k], t[(k + 1) % 3]));
            if !faces.contains(&f) {
                faces.push(f);
            }
        }
    }
    /// Face `f`, still `t` in `w`, is about to change or go.
    fn remove_face(&mut self, w: &Work, t: [u32; 3], f: u32) {
        for k in 0..3 {
            self.entry(w, edge_key(t[k], t[(k + 1) % 3]))
                .retain(|&g| g != f);
        }
    }
}

/// Step b: drops faces with a repeated vertex, and zero-area caps (splitting the face
/// across the cap's long edge at its third vertex). Returns the faces dropped, whether
/// flat faces may be left (the budget ran out), and the caps left as they are (a quad
/// whose other diagonal would make a cap again).
fn drop_degenerate(w: &mut Work, area_tol: f64, len_tol: f64) -> (usize, bool, usize) {
    let mut dropped = 0;
    for f in 0..w.faces.len() {
        let t = w.faces[f];
        if w.alive[f] && (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
            w.alive[f] = false;
            dropped += 1;
        }
    }
    let mut work: VecDeque<u32> = (0..w.faces.len() as u32)
        .filter(|&f| {
            w.alive[f as usize] && flat_edge(&w.corners(f as usize), area_tol, len_tol).is_some()
        })
        .collect();
    if work.is_empty() {
        return (dropped, false, 0);
    }
    let mut edges = EdgeFaces::new(w);
    let mut budget = 2 * w.faces.len() + 64;
    // Caps left where they are (see below), and whether anything changed since they were
    // last looked at: each is looked at again once the rest is done, until nothing
    // changes, so the caps left are the ones the final mesh leaves (and a later pass
    // would too).
    let (mut skipped, mut changed) = (Vec::new(), false);
    loop {
        let Some(d) = work.pop_front() else {
            if !changed || skipped.is_empty() {
                break;
            }
            changed = false;
            work.extend(skipped.drain(..));
            continue;
        };
        let d = d as usize;
        if !w.alive[d] {
            continue;
        }
        let Some(k) = flat_edge(&w.corners(d), area_tol, len_tol) else {
            continue;
        };
        if budget == 0 {
            return (dropped, true, skipped.len());
        }
        budget -= 1;
        let t = w.faces[d];
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            // A split of a cap's same-way twin (the only neighbour found) made it.
            edges.remove_face(w, t, d as u32);
            w.alive[d] = false;
            dropped += 1;
            changed = true;
            continue;
        }
        let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
        let oc = w.orig[d][(k + 2) % 3];
        let nbrs: Vec<u32> = edges
            .get(w, edge_key(a, b))
            .into_iter()
            .filter(|&g| g as usize != d && w.alive[g as usize])
            .collect();
        // Prefer the neighbour that runs b→a (the consistent one).
        let runs = |g: u32, from: u32, to: u32| {
            let s = w.faces[g as usize];
            (0..3).find(|&j| s[j] == from && s[(j + 1) % 3] == to)
        };
        // The reverse twin of the cap: the two cancel.
        if let Some(&twin) = nbrs
            .iter()
            .find(|&&g| runs(g, b, a).is_some() && w.faces[g as usize].contains(&c))
        {
            let g = twin as usize;
            edges.remove_face(w, t, d as u32);
            w.alive[d] = false;
            edges.remove_face(w, w.faces[g], twin);
            w.alive[g] = false;
            dropped += 2;
            changed = true;
            continue;
        }
        let pick = nbrs
            .iter()
            .find_map(|&g| runs(g, b, a).map(|j| (g, j)))
            .or_else(|| nbrs.iter().find_map(|&g| runs(g, a, b).map(|j| (g, j))));
        let Some((g, j)) = pick else {
            edges.remove_face(w, t, d as u32);
            w.alive[d] = false;
            dropped += 1;
            changed = true;
            continue;
        };
        let gi = g as usize;
        let s = w.faces[gi];
        let so = w.orig[gi];
        let (p, q, x) = (s[j], s[(j + 1) % 3], s[(j + 2) % 3]);
        let (op, oq, ox) = (so[j], so[(j + 1) % 3], so[(j + 2) % 3]);
        // Dropping the cap and splitting its neighbour turns the quad (a, c, b, x) from
        // the diagonal ab to cx. Where c sits so close to a or b (more than the merge
        // tolerance off, or it would have merged) that a new face is a cap on cx, that
        // cap's turn puts ab back, and so on: the quad is left as it is, a sliver (every
        // turn of it would leave one, and a turn can make faces cross).
        let caps_back = |f: [u32; 3]| {
            let q3 = [
                w.pos[f[0] as usize],
                w.pos[f[1] as usize],
                w.pos[f[2] as usize],
            ];
            flat_edge(&q3, area_tol, len_tol)
                .is_some_and(|e| edge_key(f[e], f[(e + 1) % 3]) == edge_key(c, x))
        };
        if caps_back([p, c, x]) || caps_back([c, q, x]) {
            skipped.push(d as u32);
            continue;
        }
        edges.remove_face(w, t, d as u32);
        w.alive[d] = false;
        dropped += 1;
        changed = true;
        edges.remove_face(w, s, g);
        // p→q becomes p→c→q.
        w.faces[gi] = [p, c, x];
        w.orig[gi] = [op, oc, ox];
        let h = w.faces.len() as u32;
        w.faces.push([c, q, x]);
        w.orig.push([oc, oq, ox]);
        w.alive.push(true);
        edges.add_face(w, w.faces[gi], g);
        edges.add_face(w, [c, q, x], h);
        for f in [g, h] {
            if flat_edge(&w.corners(f as usize), area_tol, len_tol).is_some() {
                work.push_back(f);
            }
        }
    }
    (dropped, false, skipped.len())
}

/// Step c: drops faces on the same vertices as another (opposite ones cancel in pairs, of
/// the same orientation one is kept). Returns the faces dropped.
fn drop_duplicates(w: &mut Work) -> usize {
    // (sorted vertices, forward?, face)
    let mut keys: Vec<([u32; 3], bool, u32)> = Vec::with_capacity(w.faces.len());
    for (f, t) in w.faces.iter().enumerate() {
        if !w.alive[f] {
            continue;
        }
        let m = (0..3).min_by_key(|&i| t[i]).unwrap_or(0);
        let (p, q) = (t[(m + 1) % 3], t[(m + 2) % 3]);
        keys.push(([t[m], p.min(q), p.max(q)], p < q, f as u32));
    }
    crate::mesh::sort_by_vertex(&mut keys, w.pos.len(), |k| k.0[0]);
    let mut dropped = 0;
    let mut i = 0;
    while i < keys.len() {
        let mut j = i;
        while j < keys.len() && keys[j].0 == keys[i].0 {
            j += 1;
        }
        if j - i > 1 {
            let group = &keys[i..j];
            let fwd: Vec<u32> = group.iter().filter(|k| k.1).map(|k| k.2).collect();
            let bwd: Vec<u32> = group.iter().filter(|k| !k.1).map(|k| k.2).collect();
            let keep = match fwd.len().cmp(&bwd.len()) {
                std::cmp::Ordering::Greater => fwd.first().copied(),
                std::cmp::Ordering::Less => bwd.first().copied(),
                std::cmp::Ordering::Equal => None,
            };
            for k in group {
                if Some(k.2) != keep {
                    w.alive[k.2 as usize] = false;
                    dropped += 1;
                }
            }
        }
        i = j;
    }
    dropped
}

/// Step d: the partner of every half-edge `3·f + k` (corner `k` to `k + 1` of face `f`),
/// `NONE` on the boundary; edges with more than two faces are paired by angle. Returns
/// the partners, per such edge that was non-manifold in the input too, the half-edges of
/// each input edge with more than two, and whether any edge had more than two.
fn pair_half_edges(w: &Work) -> (Vec<u32>, Vec<Vec<Vec<u32>>>, bool) {
    let mut he: Vec<(u64, u32)> = Vec::with_capacity(w.faces.len() * 3);
    for (f, t) in w.faces.iter().enumerate() {
        if w.alive[f] {
            for k in 0..3 {
                he.push((edge_key(t[k], t[(k + 1) % 3]), (3 * f + k) as u32));
            }
        }
    }
    crate::mesh::sort_by_vertex(&mut he, w.pos.len(), |e| (e.0 >> 32) as u32);
    let mut partner = vec![NONE; w.faces.len() * 3];
    let mut split = Vec::new();
    let mut crowded_edges = false;
    let mut i = 0;
    while i < he.len() {
        let mut j = i;
        while j < he.len() && he[j].0 == he[i].0 {
            j += 1;
        }
        match j - i {
            1 => {}
            2 => {
                partner[he[i].1 as usize] = he[i + 1].1;
                partner[he[i + 1].1 as usize] = he[i].1;
            }
            _ => {
                crowded_edges = true;
                let group: Vec<u32> = he[i..j].iter().map(|e| e.1).collect();
                let (rest, crowded) = pair_by_input_edge(w, &group, &mut partner);
                if !crowded.is_empty() {
                    split.push(crowded);
                }
                if rest.len() >= 2 {
                    pair_radially(w, he[i].0, &rest, &mut partner);
                }
            }
        }
        i = j;
    }
    (partner, split, crowded_edges)
}

/// Pairs the half-edges of `group` that are alone with one other on their input edge
/// (by input vertices): merging made the edge non-manifold, the input had it paired, and
/// that pairing stays (so cleaning a clean mesh's touching solids changes nothing).
/// Returns the rest, and the half-edges of each input edge that had more than two of
/// them (the non-manifold edge was there before merging).
fn pair_by_input_edge(w: &Work, group: &[u32], partner: &mut [u32]) -> (Vec<u32>, Vec<Vec<u32>>) {
    let mut keys: Vec<(u64, u32)> = group
        .iter()
        .map(|&h| {
            let (f, k) = ((h / 3) as usize, (h % 3) as usize);
            (edge_key(w.orig[f][k], w.orig[f][(k + 1) % 3]), h)
        })
        .collect();
    keys.sort_unstable();
    let mut rest = Vec::new();
    let mut crowded = Vec::new();
    let mut i = 0;
    while i < keys.len() {
        let mut j = i;
        while j < keys.len() && keys[j].0 == keys[i].0 {
            j += 1;
        }
        if j - i == 2 {
            partner[keys[i].1 as usize] = keys[i + 1].1;
            partner[keys[i + 1].1 as usize] = keys[i].1;
        } else {
            if j - i > 2 {
                crowded.push(keys[i..j].iter().map(|k| k.1).collect());
            }
            rest.extend(keys[i..j].iter().map(|k| k.1));
        }
        i = j;
    }
    rest.sort_unstable();
    (rest, crowded)
}

/// Pairs the half-edges `group` of edge `key` (more than two) by their faces' angle
/// around the edge axis. A face running `b→a` (with `a < b`) has its inside toward
/// increasing angle, so the pairs (backward, next forward) bound solid wedges; of the
/// ways to pair angular neighbours, the one with the most such pairs wins (the first on
/// a tie). An odd face out stays unpaired.
fn pair_radially(w: &Work, key: u64, group: &[u32], partner: &mut [u32]) {
    let (a, b) = ((key >> 32) as u32, key as u32);
    let (pa, pb) = (w.pos[a as usize], w.pos[b as usize]);
    let d = (pb - pa).normalize_or_zero();
    let u = if d == DVec3::ZERO {
        DVec3::X
    } else {
        d.any_orthonormal_vector()
    };
    let v = d.cross(u);
    // (angle, forward?, half-edge)
    let mut ring: Vec<(f64, bool, u32)> = group
        .iter()
        .map(|&h| {
            let (f, k) = ((h / 3) as usize, (h % 3) as usize);
            let t = w.faces[f];
            let r = w.pos[t[(k + 2) % 3] as usize] - pa;
            let ang = r.dot(v).atan2(r.dot(u));
            (if ang.is_nan() { 0.0 } else { ang }, t[k] == a, h)
        })
        .collect();
    ring.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.2.cmp(&y.2)));
    let n = ring.len();
    let offsets = if n <= 16 { n } else { 2 };
    let mut best = (0, 0usize);
    for s in 0..offsets {
        let good = (0..n / 2)
            .filter(|&p| {
                let (x, y) = (ring[(s + 2 * p) % n], ring[(s + 2 * p + 1) % n]);
                !x.1 && y.1
            })
            .count();
        if good > best.0 {
            best = (good, s);
        }
    }
    let s = best.1;
    for p in 0..n / 2 {
        let (x, y) = (ring[(s + 2 * p) % n].2, ring[(s + 2 * p + 1) % n].2);
        partner[x as usize] = y;
        partner[y as usize] = x;
    }
}

/// Step e: gives every fan of faces around a vertex (corners joined through the pairing)
/// its own vertex: the first fan (by first corner) keeps the index, others get copies.
fn split_fans(w: &mut Work, partner: &[u32]) {
    let nc = w.faces.len() * 3;
    let mut uf: Vec<u32> = (0..nc as u32).collect();
    for h in 0..nc {
        let g = partner[h];
        if g == NONE || (g as usize) < h {
            continue;
        }
        let (f, k) = (h / 3, h % 3);
        let (gf, gk) = (g as usize / 3, g as usize % 3);
        let (t, s) = (w.faces[f], w.faces[gf]);
        for c in [k, (k + 1) % 3] {
            for e in [gk, (gk + 1) % 3] {
                if t[c] == s[e] {
                    union(&mut uf, (3 * f + c) as u32, (3 * gf + e) as u32);
                }
            }
        }
    }
    let mut new_id = vec![NONE; nc];
    let mut taken = vec![false; w.pos.len()];
    for f in 0..w.faces.len() {
        if !w.alive[f] {
            continue;
        }
        for k in 0..3 {
            let r = find(&mut uf, (3 * f + k) as u32) as usize;
            if new_id[r] == NONE {
                let v = w.faces[f][k];
                new_id[r] = if taken[v as usize] {
                    w.pos.push(w.pos[v as usize]);
                    (w.pos.len() - 1) as u32
                } else {
                    taken[v as usize] = true;
                    v
                };
            }
            w.faces[f][k] = new_id[r];
        }
    }
}

/// One shell: faces joined through the edge pairing.
struct Shell {
    /// Its faces, in index order.
    faces: Vec<u32>,
    /// Every half-edge paired.
    closed: bool,
    /// The BFS found a consistent orientation.
    orientable: bool,
}

/// Step f: orients every orientable shell consistently, turning the minority (on a tie,
/// the side without the shell's first face). Returns each face's shell (`NONE` for dead
/// faces), the shells, and the faces turned.
fn orient(w: &mut Work, partner: &[u32]) -> (Vec<u32>, Vec<Shell>, usize) {
    let nf = w.faces.len();
    let mut shell_of = vec![NONE; nf];
    let mut turn = vec![false; nf];
    let mut shells = Vec::new();
    // Per shell, its faces and those the search turned.
    let mut sizes: Vec<(usize, usize)> = Vec::new();
    let mut queue = VecDeque::new();
    for start in 0..nf {
        if !w.alive[start] || shell_of[start] != NONE {
            continue;
        }
        let id = shells.len() as u32;
        let (mut size, mut turned) = (1, 0);
        let (mut closed, mut orientable) = (true, true);
        shell_of[start] = id;
        queue.push_back(start);
        while let Some(f) = queue.pop_front() {
            for k in 0..3 {
                let g = partner[3 * f + k];
                if g == NONE {
                    closed = false;
                    continue;
                }
                let (gf, gk) = (g as usize / 3, g as usize % 3);
                let same = w.faces[gf][gk] == w.faces[f][k];
                let want = turn[f] ^ same;
                if shell_of[gf] == NONE {
                    shell_of[gf] = id;
                    turn[gf] = want;
                    size += 1;
                    turned += usize::from(want);
                    queue.push_back(gf);
                } else if turn[gf] != want {
                    orientable = false;
                }
            }
        }
        sizes.push((size, turned));
        shells.push(Shell {
            faces: Vec::with_capacity(size),
            closed,
            orientable,
        });
    }
    // Each shell's faces in index order (one pass, no sort); a shell's faces are
    // partnered only with each other, so turning one shell leaves the others' search as
    // it was.
    let mut flipped = 0;
    for f in 0..nf {
        let id = shell_of[f];
        if id == NONE {
            continue;
        }
        let shell = &mut shells[id as usize];
        shell.faces.push(f as u32);
        let (size, turned) = sizes[id as usize];
        let invert = 2 * turned > size;
        if shell.orientable && turn[f] != invert {
            w.flip(f);
            flipped += 1;
        }
    }
    (shell_of, shells, flipped)
}

/// What steps g and h decided.
struct Verdict {
    /// Per shell, dropped.
    drop: Vec<bool>,
    /// Shells turned.
    inverted: usize,
    /// Inner shells dropped and their triangles.
    inner: (usize, usize),
    /// Tiny shells dropped and their triangles.
    tiny: (usize, usize),
}

/// Signed volume of faces `faces` about `c`, mm³.
fn volume(w: &Work, faces: &[u32], c: DVec3) -> f64 {
    faces
        .iter()
        .map(|&f| {
            let [a, b, d] = w.corners(f as usize);
            (a - c).dot((b - c).cross(d - c))
        })
        .sum::<f64>()
        / 6.0
}

/// Steps g and h: drops tiny shells, nests the closed ones, turns inside-out shells and
/// drops shells that add nothing to the solid (see the module docs).
fn judge_shells(w: &mut Work, shells: &[Shell], tiny_vol: f64) -> Verdict {
    let ns = shells.len();
    let mut v = Verdict {
        drop: vec![false; ns],
        inverted: 0,
        inner: (0, 0),
        tiny: (0, 0),
    };
    let boxes: Vec<Aabb> = shells
        .iter()
        .map(|s| {
            let mut b = Aabb::EMPTY;
            for &f in &s.faces {
                for p in w.corners(f as usize) {
                    b.grow(p);
                }
            }
            b
        })
        .collect();
    let vols: Vec<f64> = (0..ns)
        .map(|i| volume(w, &shells[i].faces, boxes[i].center()))
        .collect();
    let closed = |i: usize| shells[i].closed && shells[i].orientable;
    for i in 0..ns {
        let n = shells[i].faces.len();
        let tiny = if closed(i) {
            vols[i].abs().is_nan() || vols[i].abs() <= tiny_vol || n < 4
        } else {
            n < 3
        };
        if tiny {
            v.drop[i] = true;
            v.tiny.0 += 1;
            v.tiny.1 += n;
        }
    }
    // Nesting: containers are closed, kept shells; items are orientable kept shells.
    let containers: Vec<u32> = (0..ns as u32)
        .filter(|&i| closed(i as usize) && !v.drop[i as usize])
        .collect();
    let tree = BoxTree::build(&boxes, containers);
    let mut bvhs: FxHashMap<u32, (Mesh, Bvh)> = FxHashMap::default();
    // rank(a) < rank(b): b may hold a.
    let ranks_below = |a: usize, b: usize| {
        let (va, vb) = (vols[a].abs(), vols[b].abs());
        va < vb || (va == vb && b < a)
    };
    let mut inside: Vec<Vec<u32>> = vec![Vec::new(); ns];
    for a in 0..ns {
        if v.drop[a] || !shells[a].orientable {
            continue;
        }
        let ba = boxes[a];
        let mut cands = tree.stab(&boxes, ba.center());
        cands.retain(|&b| {
            let (b, bb) = (b as usize, &boxes[b as usize]);
            b != a
                && bb.min.cmple(ba.min).all()
                && bb.max.cmpge(ba.max).all()
                && (!closed(a) || ranks_below(a, b))
        });
        cands.sort_unstable();
        let samples = sample_points(w, &shells[a].faces);
        for b in cands {
            let (m, bvh) = bvhs.entry(b).or_insert_with(|| {
                let m = sub_mesh(w, &shells[b as usize].faces);
                let bvh = Bvh::build(&m);
                (m, bvh)
            });
            let votes = samples.iter().filter(|&&p| bvh.contains(m, p)).count();
            if 2 * votes > samples.len() {
                inside[a].push(b);
            }
        }
    }
    let sign = |i: usize| if vols[i] > 0.0 { 1i64 } else { -1 };
    // Effective sign: turned when the outermost container is inside out.
    let outermost = |i: usize| {
        inside[i]
            .iter()
            .map(|&b| b as usize)
            .fold(i, |o, b| if ranks_below(o, b) { b } else { o })
    };
    let eff: Vec<i64> = (0..ns).map(|i| sign(i) * sign(outermost(i))).collect();
    let mut turn = vec![false; ns];
    for i in 0..ns {
        if v.drop[i] || !shells[i].orientable {
            continue;
        }
        if closed(i) {
            let w_out: i64 = inside[i].iter().map(|&b| eff[b as usize]).sum();
            let keep = (eff[i] == 1 && w_out == 0) || (eff[i] == -1 && w_out == 1);
            if !keep {
                v.drop[i] = true;
                v.inner.0 += 1;
                v.inner.1 += shells[i].faces.len();
            } else if eff[i] != sign(i) {
                turn[i] = true;
            }
        } else if inside[i].is_empty() && vols[i] < -tiny_vol {
            turn[i] = true;
        }
    }
    for i in 0..ns {
        if turn[i] {
            v.inverted += 1;
            for &f in &shells[i].faces {
                w.flip(f as usize);
            }
        }
    }
    v
}

/// Up to five face centroids of `faces`, spread over the list.
fn sample_points(w: &Work, faces: &[u32]) -> Vec<DVec3> {
    let n = faces.len();
    let k = n.min(5);
    (0..k)
        .map(|i| {
            let [a, b, c] = w.corners(faces[i * n / k] as usize);
            (a + b + c) / 3.0
        })
        .collect()
}

/// A compact mesh of `faces`.
fn sub_mesh(w: &Work, faces: &[u32]) -> Mesh {
    let mut map: FxHashMap<u32, u32> = FxHashMap::default();
    let mut m = Mesh::default();
    for &f in faces {
        let t = w.faces[f as usize];
        let mut nt = [0u32; 3];
        for k in 0..3 {
            nt[k] = *map.entry(t[k]).or_insert_with(|| {
                m.positions.push(w.pos[t[k] as usize]);
                (m.positions.len() - 1) as u32
            });
        }
        m.triangles.push(nt);
    }
    m
}

/// A static box tree over some shells' boxes, for "which boxes hold this point".
struct BoxTree {
    nodes: Vec<BoxNode>,
    items: Vec<u32>,
}

struct BoxNode {
    bbox: Aabb,
    /// Leaf: `items[start..start + count]`; inner (count 0): children `left`, `right`.
    start: u32,
    count: u32,
    left: u32,
    right: u32,
}

impl BoxTree {
    fn build(boxes: &[Aabb], mut items: Vec<u32>) -> BoxTree {
        let mut t = BoxTree {
            nodes: Vec::new(),
            items: Vec::new(),
        };
        if !items.is_empty() {
            let n = items.len();
            t.node(boxes, &mut items, 0, n);
        }
        t.items = items;
        t
    }
    fn node(&mut self, boxes: &[Aabb], items: &mut [u32], start: usize, end: usize) -> u32 {
        let mut bbox = Aabb::EMPTY;
        for &i in &items[start..end] {
            bbox = bbox.union(&boxes[i as usize]);
        }
        let id = self.nodes.len() as u32;
        self.nodes.push(BoxNode {
            bbox,
            start: start as u32,
            count: (end - start) as u32,
            left: 0,
            right: 0,
        });
        if end - start > 4 {
            let s = bbox.size();
            let axis = if s.x >= s.y && s.x >= s.z {
                0
            } else if s.y >= s.z {
                1
            } else {
                2
            };
            let c = |i: &u32| boxes[*i as usize].center()[axis];
            items[start..end].sort_by(|x, y| c(x).total_cmp(&c(y)).then(x.cmp(y)));
            let mid = (start + end) / 2;
            let left = self.node(boxes, items, start, mid);
            let right = self.node(boxes, items, mid, end);
            let nd = &mut self.nodes[id as usize];
            nd.count = 0;
            nd.left = left;
            nd.right = right;
        }
        id
    }
    /// The items whose box holds `p` (in tree order).
    fn stab(&self, boxes: &[Aabb], p: DVec3) -> Vec<u32> {
        let mut out = Vec::new();
        if self.nodes.is_empty() {
            return out;
        }
        let holds = |b: &Aabb| b.min.cmple(p).all() && b.max.cmpge(p).all();
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let nd = &self.nodes[n as usize];
            if !holds(&nd.bbox) {
                continue;
            }
            if nd.count > 0 {
                let r = nd.start as usize..(nd.start + nd.count) as usize;
                out.extend(
                    self.items[r]
                        .iter()
                        .copied()
                        .filter(|&i| holds(&boxes[i as usize])),
                );
            } else {
                stack.push(nd.left);
                stack.push(nd.right);
            }
        }
        out
    }
}

/// Builds the output mesh from the surviving faces and counts, net, the vertices merged
/// and the vertices split: input vertices and output vertices joined by face corners
/// form groups; a group of m input and k output vertices merged m − 1 and split one
/// vertex when k > 1. Each output vertex takes its working vertex's position (the kept
/// vertex of its merge, so distinct kept vertices stay more than the merge tolerance apart,
/// even where all the kept vertex's own faces went; a fan split's copies coincide with
/// their original), and output vertices are ordered by the lowest input vertex at their
/// corners.
fn assemble(
    input: &[DVec3],
    w: &Work,
    shell_of: &[u32],
    drop: &[bool],
) -> (Mesh, Vec<usize>, usize, usize) {
    let keep: Vec<usize> = (0..w.faces.len())
        .filter(|&f| w.alive[f] && shell_of[f] != NONE && !drop[shell_of[f] as usize])
        .collect();
    let n_in = input.len();
    let nw = w.pos.len();
    let mut uf: Vec<u32> = (0..(n_in + nw) as u32).collect();
    let mut used = vec![false; n_in + nw];
    let mut low = vec![NONE; nw];
    for &f in &keep {
        for k in 0..3 {
            let (o, u) = (w.faces[f][k] as usize, w.orig[f][k]);
            union(&mut uf, u, (n_in + o) as u32);
            used[u as usize] = true;
            used[n_in + o] = true;
            low[o] = low[o].min(u);
        }
    }
    let mut m_count = vec![0u32; n_in + nw];
    let mut k_count = vec![0u32; n_in + nw];
    for i in 0..n_in + nw {
        if used[i] {
            let r = find(&mut uf, i as u32) as usize;
            if i < n_in {
                m_count[r] += 1;
            } else {
                k_count[r] += 1;
            }
        }
    }
    let merged = m_count.iter().map(|&m| m.saturating_sub(1) as usize).sum();
    let split = k_count.iter().filter(|&&k| k > 1).count();
    let mut order: Vec<u32> = (0..nw as u32)
        .filter(|&o| used[n_in + o as usize])
        .collect();
    order.sort_unstable_by_key(|&o| (low[o as usize], o));
    let mut remap = vec![NONE; nw];
    let mut positions = Vec::with_capacity(order.len());
    for (i, &o) in order.iter().enumerate() {
        remap[o as usize] = i as u32;
        positions.push(w.pos[o as usize]);
    }
    let triangles = keep
        .iter()
        .map(|&f| {
            let t = w.faces[f];
            [
                remap[t[0] as usize],
                remap[t[1] as usize],
                remap[t[2] as usize],
            ]
        })
        .collect();
    (Mesh::new(positions, triangles), keep, merged, split)
}

#[cfg(test)]
pub(crate) mod tests {
    use std::path::Path;

    use proptest::prelude::*;

    use super::*;
    use crate::mesh::io::{load_bytes, Format};
    use crate::mesh::report::MeshReport;

    /// Axis-aligned cube of side `s` at `min`, outward.
    pub(crate) fn cube(min: DVec3, s: f64) -> Mesh {
        let positions = (0..8)
            .map(|i| min + s * DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64))
            .collect();
        let triangles = vec![
            [0, 2, 3],
            [0, 3, 1],
            [4, 5, 7],
            [4, 7, 6],
            [0, 1, 5],
            [0, 5, 4],
            [2, 6, 7],
            [2, 7, 3],
            [0, 4, 6],
            [0, 6, 2],
            [1, 3, 7],
            [1, 7, 5],
        ];
        Mesh::new(positions, triangles)
    }

    /// The octahedron subdivided `level` times, on the unit sphere (8·4^level faces).
    pub(crate) fn sphere(level: usize) -> Mesh {
        let positions = vec![
            DVec3::X,
            DVec3::Y,
            DVec3::Z,
            -DVec3::X,
            -DVec3::Y,
            -DVec3::Z,
        ];
        let triangles = vec![
            [0, 1, 2],
            [1, 3, 2],
            [3, 4, 2],
            [4, 0, 2],
            [1, 0, 5],
            [3, 1, 5],
            [4, 3, 5],
            [0, 4, 5],
        ];
        let mut m = Mesh::new(positions, triangles);
        for _ in 0..level {
            m = m.subdivided();
        }
        for p in &mut m.positions {
            *p = p.normalize();
        }
        m
    }

    /// Every undirected edge used by exactly two faces, in opposite directions.
    pub(crate) fn is_closed(m: &Mesh) -> bool {
        let mut he: Vec<(u32, u32)> = Vec::new();
        for t in &m.triangles {
            for k in 0..3 {
                he.push((t[k], t[(k + 1) % 3]));
            }
        }
        he.sort_unstable();
        let unique = he.windows(2).all(|w| w[0] != w[1]);
        unique
            && he
                .iter()
                .all(|&(a, b)| a != b && he.binary_search(&(b, a)).is_ok())
    }

    pub(crate) fn bear() -> Mesh {
        load_bytes(
            crate::demo::BEAR_OBJ,
            Some(Format::Obj),
            Path::new("bear.obj"),
        )
        .expect("the demo bear loads")
    }

    fn tol() -> Tolerances {
        Tolerances::default()
    }

    fn fixes(r: &RepairReport) -> Vec<Fix> {
        r.fixes.clone()
    }

    /// Cleans, checks idempotence (a second clean reports nothing and changes nothing).
    fn clean_twice(m: &Mesh) -> (Mesh, RepairReport) {
        let (a, r) = clean(m, &tol());
        let (b, r2) = clean(&a, &tol());
        assert!(r2.is_empty(), "second clean reported {r2} (first: {r})");
        assert_eq!(a, b, "second clean changed the mesh");
        (a, r)
    }

    fn flipped(mut m: Mesh) -> Mesh {
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
        m
    }

    fn joined(parts: &[Mesh]) -> Mesh {
        let mut m = Mesh::default();
        for p in parts {
            m.append(p);
        }
        m
    }

    #[test]
    fn bear_comes_back_bit_identical() {
        let m = bear();
        let (c, r) = clean(&m, &tol());
        assert!(r.is_empty(), "{r}");
        assert_eq!(c.positions.len(), m.positions.len());
        assert!(c
            .positions
            .iter()
            .zip(&m.positions)
            .all(|(a, b)| a.to_array().map(f64::to_bits) == b.to_array().map(f64::to_bits)));
        assert_eq!(c.triangles, m.triangles);
        assert_eq!(c.key(), m.key());
    }

    #[test]
    fn unused_vertices_are_dropped_silently() {
        let mut m = cube(DVec3::ZERO, 1.0);
        m.positions.push(DVec3::splat(5.0));
        let (c, r) = clean(&m, &tol());
        assert!(r.is_empty());
        assert_eq!(c.positions.len(), 8);
        assert_eq!(c.triangles, m.triangles);
    }

    /// 54 edge collapses on the bear, each leaving two faces `[a, a, b]`.
    #[test]
    fn collapsed_edges_leave_108_index_degenerate_faces_and_a_closed_mesh() {
        let mut m = bear();
        let nv = m.positions.len();
        let mut nbrs: Vec<Vec<u32>> = vec![Vec::new(); nv];
        for t in &m.triangles {
            for k in 0..3 {
                nbrs[t[k] as usize].push(t[(k + 1) % 3]);
                nbrs[t[k] as usize].push(t[(k + 2) % 3]);
            }
        }
        for n in &mut nbrs {
            n.sort_unstable();
            n.dedup();
        }
        let mut locked = vec![false; nv];
        let mut map: Vec<u32> = (0..nv as u32).collect();
        let mut collapsed = 0;
        'outer: for t in m.triangles.clone() {
            let (p, q) = (t[0], t[1]);
            if [p, q].iter().any(|&v| locked[v as usize]) {
                continue;
            }
            for &v in nbrs[p as usize].iter().chain(&nbrs[q as usize]) {
                if locked[v as usize] {
                    continue 'outer;
                }
            }
            let common = nbrs[p as usize]
                .iter()
                .filter(|v| nbrs[q as usize].binary_search(v).is_ok())
                .count();
            if common != 2 {
                continue;
            }
            for &v in nbrs[p as usize].iter().chain(&nbrs[q as usize]) {
                locked[v as usize] = true;
            }
            map[q as usize] = p;
            collapsed += 1;
            if collapsed == 54 {
                break;
            }
        }
        assert_eq!(collapsed, 54);
        for t in &mut m.triangles {
            for i in t.iter_mut() {
                *i = map[*i as usize];
            }
        }
        let bad = MeshReport::of(&m, false, &tol()).degenerate_faces;
        assert_eq!(bad, 108);
        let (c, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::DroppedDegenerateFaces { faces: 108 }]);
        assert!(is_closed(&c));
        assert_eq!(c.triangles.len(), m.triangles.len() - 108);
        assert!(MeshReport::of(&c, false, &tol()).require_solid().is_ok());
    }

    /// A zero-area cap [a, b, c] with c the midpoint of a→b: the face across ab is split at
    /// c, so no T-junction is left.
    #[test]
    fn zero_area_cap_splits_its_neighbour() {
        let mut m = cube(DVec3::ZERO, 1.0);
        let [a, b, x] = m.triangles[0];
        let c = m.positions.len() as u32;
        m.positions
            .push((m.positions[a as usize] + m.positions[b as usize]) * 0.5);
        m.triangles[0] = [a, c, x];
        m.triangles.push([c, b, x]);
        m.triangles.push([a, b, c]);
        assert!(!is_closed(&m) || MeshReport::of(&m, false, &tol()).degenerate_faces == 1);
        let (out, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::DroppedDegenerateFaces { faces: 1 }]);
        assert!(is_closed(&out));
        assert_eq!(out.triangles.len(), 14);
        assert_eq!(MeshReport::of(&out, false, &tol()).degenerate_faces, 0);
        assert!((out.signed_volume() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn near_coincident_vertices_merge() {
        let c = cube(DVec3::ZERO, 1.0);
        let mut m = Mesh::default();
        for (i, t) in c.triangles.iter().enumerate() {
            let base = m.positions.len() as u32;
            for (k, &v) in t.iter().enumerate() {
                let jitter = 1e-9 * ((i * 3 + k) % 7) as f64;
                m.positions
                    .push(c.positions[v as usize] + DVec3::splat(jitter));
            }
            m.triangles.push([base, base + 1, base + 2]);
        }
        let (out, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::MergedVertices { vertices: 28 }]);
        assert!(is_closed(&out));
        assert_eq!(out.positions.len(), 8);
        assert!((out.signed_volume() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn duplicates_and_fins_are_dropped() {
        let mut m = cube(DVec3::ZERO, 1.0);
        m.triangles.push(m.triangles[3]);
        let (out, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::DroppedDuplicateFaces { faces: 1 }]);
        assert!(is_closed(&out));

        let mut m = cube(DVec3::ZERO, 1.0);
        let tip = m.positions.len() as u32;
        m.positions.push(DVec3::new(0.5, -1.0, 0.5));
        m.triangles.push([0, 1, tip]);
        m.triangles.push([1, 0, tip]);
        let (out, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::DroppedDuplicateFaces { faces: 2 }]);
        assert!(is_closed(&out));
        assert_eq!(out.positions.len(), 8);
    }

    #[test]
    fn two_cubes_sharing_an_edge_become_two_closed_cubes() {
        let mut m = joined(&[cube(DVec3::ZERO, 1.0), cube(DVec3::new(1.0, 1.0, 0.0), 1.0)]);
        m.weld_exact();
        assert_eq!(m.positions.len(), 14);
        assert_eq!(MeshReport::of(&m, false, &tol()).non_manifold_edges, 1);
        let (out, r) = clean_twice(&m);
        assert_eq!(
            fixes(&r),
            vec![
                Fix::SplitNonManifoldEdges { edges: 1 },
                Fix::SplitNonManifoldVertices { vertices: 2 }
            ]
        );
        assert!(is_closed(&out));
        assert_eq!(out.positions.len(), 16);
        assert_eq!(crate::mesh::report::components(&out), 2);
        assert!((out.signed_volume() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn two_cubes_touching_at_a_corner_get_a_vertex_each() {
        let mut m = joined(&[cube(DVec3::ZERO, 1.0), cube(DVec3::ONE, 1.0)]);
        m.weld_exact();
        assert_eq!(m.positions.len(), 15);
        let (out, r) = clean_twice(&m);
        assert_eq!(
            fixes(&r),
            vec![Fix::SplitNonManifoldVertices { vertices: 1 }]
        );
        assert!(is_closed(&out));
        assert_eq!(out.positions.len(), 16);
    }

    /// Four cubes around one edge (every other quadrant filled twice over): the radial
    /// pairing keeps each cube's wedge.
    #[test]
    fn four_faces_pairs_around_an_edge_by_angle() {
        let mut m = joined(&[
            cube(DVec3::ZERO, 1.0),
            cube(DVec3::new(-1.0, -1.0, 0.0), 1.0),
        ]);
        m.weld_exact();
        let (out, _) = clean_twice(&m);
        assert!(is_closed(&out));
        assert_eq!(crate::mesh::report::components(&out), 2);
        assert!((out.signed_volume() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn flipped_faces_turn_back() {
        let mut m = sphere(2);
        for f in [0, 5, 17, 40, 41] {
            m.triangles[f].swap(1, 2);
        }
        let (out, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::FlippedFaces { faces: 5 }]);
        assert!(is_closed(&out));
        assert_eq!(out.triangles, sphere(2).triangles);
    }

    #[test]
    fn inside_out_shell_is_turned() {
        let m = flipped(cube(DVec3::ZERO, 2.0));
        let (out, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::InvertedShells { shells: 1 }]);
        assert!((out.signed_volume() - 8.0).abs() < 1e-12);
    }

    #[test]
    fn cavities_stay_and_inner_solids_go() {
        let big = cube(DVec3::ZERO, 3.0);
        let small = cube(DVec3::ONE, 1.0);
        // A cavity: nothing to do.
        let m = joined(&[big.clone(), flipped(small.clone())]);
        let (out, r) = clean_twice(&m);
        assert!(r.is_empty(), "{r}");
        assert_eq!(out, m);
        assert!((out.signed_volume() - 26.0).abs() < 1e-9);
        // An outward shell inside: dropped.
        let m = joined(&[big.clone(), small.clone()]);
        let (out, r) = clean_twice(&m);
        assert_eq!(
            fixes(&r),
            vec![Fix::RemovedInnerShells {
                shells: 1,
                triangles: 12
            }]
        );
        assert!((out.signed_volume() - 27.0).abs() < 1e-9);
        // The whole model inside out (its cavity facing out): both turned.
        let m = joined(&[flipped(big.clone()), small.clone()]);
        let (out, r) = clean_twice(&m);
        assert_eq!(fixes(&r), vec![Fix::InvertedShells { shells: 2 }]);
        assert!((out.signed_volume() - 26.0).abs() < 1e-9);
        // An island in the cavity stays.
        let island = cube(DVec3::splat(1.25), 0.5);
        let m = joined(&[big, flipped(small), island]);
        let (_, r) = clean_twice(&m);
        assert!(r.is_empty(), "{r}");
    }

    #[test]
    fn tiny_shells_are_dropped() {
        let tet = Mesh::new(
            vec![
                DVec3::new(5.0, 5.0, 5.0),
                DVec3::new(5.00001, 5.0, 5.0),
                DVec3::new(5.0, 5.00001, 5.0),
                DVec3::new(5.0, 5.0, 5.00001),
            ],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        );
        let lone = Mesh::new(
            vec![
                DVec3::new(-3.0, 0.0, 0.0),
                DVec3::new(-3.0, 1.0, 0.0),
                DVec3::new(-3.0, 0.0, 1.0),
            ],
            vec![[0, 1, 2]],
        );
        let m = joined(&[cube(DVec3::ZERO, 1.0), tet, lone]);
        let (out, r) = clean_twice(&m);
        assert_eq!(
            fixes(&r),
            vec![Fix::RemovedTinyShells {
                shells: 2,
                triangles: 5
            }]
        );
        assert_eq!(out, cube(DVec3::ZERO, 1.0));
    }

    #[test]
    fn empty_and_garbage_inputs_do_not_panic() {
        let (out, r) = clean(&Mesh::default(), &tol());
        assert!(out.is_empty() && r.is_empty());
        let m = Mesh::new(vec![DVec3::ZERO; 3], vec![[0, 1, 2], [0, 0, 0], [0, 1, 7]]);
        let (out, _) = clean(&m, &tol());
        assert!(out.is_empty());
    }

    /// Grid points for the garbage tests.
    fn grid12() -> Vec<DVec3> {
        (0..12)
            .map(|i| DVec3::new((i % 3) as f64, ((i / 3) % 2) as f64, (i / 6) as f64 * 0.7))
            .collect()
    }

    /// Soups found by the property below where one pass was not a fixed point (an edge
    /// with three faces pairs differently once they are oriented; merged copies split
    /// again): `clean` runs more passes.
    #[test]
    fn knotted_garbage_is_a_fixed_point() {
        let cases: [&[[u32; 3]]; 3] = [
            &[[8, 7, 11], [0, 7, 8], [8, 7, 9], [8, 11, 9], [0, 0, 0]],
            &[
                [4, 2, 8],
                [8, 2, 3],
                [3, 0, 6],
                [4, 5, 8],
                [3, 10, 4],
                [11, 4, 0],
                [10, 4, 2],
                [0, 0, 0],
                [10, 0, 2],
                [6, 2, 0],
                [3, 3, 0],
                [3, 4, 8],
                [0, 3, 3],
            ],
            &[
                [0, 0, 0],
                [9, 1, 2],
                [1, 0, 2],
                [2, 4, 8],
                [2, 5, 7],
                [1, 2, 7],
                [2, 1, 4],
                [0, 5, 0],
                [2, 1, 5],
                [2, 0, 8],
                [0, 2, 6],
                [4, 1, 0],
            ],
        ];
        for tris in cases {
            let m = Mesh::new(grid12(), tris.to_vec());
            let (_, r) = clean_twice(&m);
            assert!(!r.is_empty());
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(std::env::var("GARBAGE_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64)))]
        /// Any soup of triangles on a few grid points: no panic, indices in range, and a
        /// second clean changes nothing.
        #[test]
        fn garbage_cleans_to_a_fixed_point(
            tris in prop::collection::vec((0u32..12, 0u32..12, 0u32..12), 0..40),
        ) {
            let m = Mesh::new(grid12(), tris.iter().map(|&(a, b, c)| [a, b, c]).collect());
            let (a, _) = clean(&m, &tol());
            prop_assert!(a.triangles.iter().flatten().all(|&i| (i as usize) < a.positions.len()));
            let (b, r2) = clean(&a, &tol());
            prop_assert!(r2.is_empty(), "second clean: {}", r2);
            prop_assert_eq!(a, b);
        }
    }

    /// Puts a zero-area cap into `m` at corner `k` of face `f`: a vertex `c` at `at` (0..1)
    /// along the edge ab from that corner splits `f` and the cap [a, b, c] closes the
    /// T-junction against the face across ab. Nothing where that face is not found.
    fn insert_cap(m: &mut Mesh, f: usize, k: usize, at: f64) {
        let t = m.triangles[f];
        let (a, b, x) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
        let across = |s: &[u32; 3]| (0..3).any(|j| s[j] == b && s[(j + 1) % 3] == a);
        if a == b || b == x || a == x || !m.triangles.iter().any(across) {
            return;
        }
        let c = m.positions.len() as u32;
        let (pa, pb) = (m.positions[a as usize], m.positions[b as usize]);
        m.positions.push(pa + at * (pb - pa));
        m.triangles[f] = [a, c, x];
        m.triangles.push([c, b, x]);
        m.triangles.push([a, b, c]);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(std::env::var("GARBAGE_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64)))]
        /// A closed sphere spoiled as a scan or an export spoils meshes: zero-area caps in
        /// T-junctions, vertices twinned a nanometre off, faces repeated either way round,
        /// a stray face. Where a pass says it is settled, another pass finds nothing and
        /// hands back its mesh as it is (and most of these are settled: caps, twins and
        /// repeats alone).
        #[test]
        fn a_settled_pass_is_a_fixed_point(
            spoils in prop::collection::vec((0u8..8, 0usize..1000, 1u8..10), 0..8),
        ) {
            let mut m = sphere(1);
            let merge_mm = tol().repair_merge_rel * m.bbox().diagonal();
            for &(kind, i, at) in &spoils {
                let f = i % m.triangles.len();
                match kind {
                    0 | 1 => insert_cap(&mut m, f, i % 3, at as f64 / 10.0),
                    // A cap a tolerance and a half from a corner: turning its quad may
                    // make a cap again.
                    6 => {
                        let [a, b] = [m.triangles[f][i % 3], m.triangles[f][(i + 1) % 3]];
                        let len = (m.positions[a as usize] - m.positions[b as usize]).length();
                        insert_cap(&mut m, f, i % 3, (1.0 + at as f64 / 10.0) * merge_mm / len);
                    }
                    // Every face of a vertex moved to its twin 0.8 tolerances off, and one
                    // of them repeated on the vertex itself: the repeat goes, the twin
                    // merges into the vertex, which keeps its own position.
                    7 => {
                        let v = m.triangles[f][i % 3];
                        let twin = m.positions.len() as u32;
                        m.positions.push(m.positions[v as usize] + DVec3::X * 0.8 * merge_mm);
                        let mut first = None;
                        for t in m.triangles.iter_mut() {
                            if let Some(k) = t.iter().position(|&c| c == v) {
                                first.get_or_insert(*t);
                                t[k] = twin;
                            }
                        }
                        if let Some(t) = first {
                            m.triangles.push(t);
                        }
                    }
                    2 => {
                        let v = m.triangles[f][i % 3];
                        m.positions.push(m.positions[v as usize] + DVec3::new(1e-9, -2e-9, 0.0));
                        m.triangles[f][i % 3] = (m.positions.len() - 1) as u32;
                    }
                    3 => m.triangles.push(m.triangles[f]),
                    4 => {
                        let [a, b, c] = m.triangles[f];
                        m.triangles.push([a, c, b]);
                    }
                    _ => {
                        let n = m.positions.len() as u32;
                        m.triangles.push([i as u32 % n, (i as u32 / 7) % n, at as u32 % n]);
                    }
                }
            }
            let once = clean_once(&m, &tol());
            if once.settled {
                let again = clean_once(&once.mesh, &tol());
                prop_assert!(again.counts.is_zero(), "second pass: {}", again.counts.report());
                prop_assert_eq!(again.mesh, once.mesh);
            }
            // And `clean` is idempotent all the same.
            let (a, _) = clean(&m, &tol());
            let (b, r2) = clean(&a, &tol());
            prop_assert!(r2.is_empty(), "second clean: {}", r2);
            prop_assert_eq!(a, b);
        }
    }

    /// A vertex all of whose faces moved to a twin 0.8 merge tolerances off, one of them
    /// also left on the vertex itself: the repeat goes and the twin merges into the vertex
    /// (the lower index). The output vertex stands at the kept vertex, not at the twin
    /// whose faces it took, so it cannot come within the tolerance of a third vertex, and
    /// the pass is settled.
    #[test]
    fn a_merged_vertex_stands_at_the_kept_one() {
        let mut m = sphere(1);
        let merge_mm = tol().repair_merge_rel * m.bbox().diagonal();
        let v = 5u32;
        let at = m.positions[v as usize];
        let twin = m.positions.len() as u32;
        let twin_at = at + DVec3::X * 0.8 * merge_mm;
        m.positions.push(twin_at);
        let mut first = None;
        for t in m.triangles.iter_mut() {
            if let Some(k) = t.iter().position(|&c| c == v) {
                first.get_or_insert(*t);
                t[k] = twin;
            }
        }
        let Some(first) = first else {
            panic!("vertex {v} is on no face");
        };
        m.triangles.push(first);
        let once = clean_once(&m, &tol());
        // Net counts: the twin's corners went to the vertex, whose own corners all went.
        assert_eq!((once.counts.merged, once.counts.duplicate), (0, 1));
        assert!(once.settled, "{}", once.counts.report());
        assert!(once.mesh.positions.contains(&at));
        assert!(!once.mesh.positions.contains(&twin_at));
        assert!(is_closed(&once.mesh));
        let again = clean_once(&once.mesh, &tol());
        assert!(again.counts.is_zero(), "{}", again.counts.report());
        assert_eq!(again.mesh, once.mesh);
    }

    /// A pyramid on a quad whose short edge v1v2 is half again the merge tolerance: each
    /// diagonal of the quad makes one face a cap (its third corner within the tolerance of
    /// the long edge), and dropping it puts the other diagonal in. Cleaning used to turn
    /// the quad back and forth until its budget ran out, every pass (millions of "dropped"
    /// faces on the repaired 793k bull). Now the quad is left as it is, either way.
    #[test]
    fn a_quad_whose_diagonals_both_make_caps_is_left_as_it_is() {
        let [u, v1, v2, x, apex] = [0u32, 1, 2, 3, 4];
        let diag = DVec3::new(2.0, 0.5, 1.0).length();
        let d = 1.5 * tol().repair_merge_rel * diag;
        let positions = vec![
            DVec3::new(-1.0, 0.5, 0.0),
            DVec3::ZERO,
            DVec3::new(d, 0.0, 0.0),
            DVec3::new(1.0, 0.5, 0.0),
            DVec3::new(0.0, 0.25, 1.0),
        ];
        let sides = [[u, v1, apex], [v1, v2, apex], [x, u, apex], [v2, x, apex]];
        let on_uv2 = [[v1, u, v2], [v2, u, x]];
        let on_v1x = [[v1, u, x], [v1, x, v2]];
        let pyramid = |bottom: [[u32; 3]; 2]| {
            Mesh::new(
                positions.clone(),
                sides.iter().chain(&bottom).copied().collect(),
            )
        };
        let (a, b) = (pyramid(on_uv2), pyramid(on_v1x));
        for m in [&a, &b] {
            assert!(is_closed(m) && m.signed_volume() > 0.0);
        }
        let flat = |p: &[DVec3; 3]| flat_edge(p, 0.0, tol().repair_merge_rel * diag);
        for t in on_uv2.iter().chain(&on_v1x) {
            let corners = t.map(|v| positions[v as usize]);
            let want_flat = *t == on_uv2[0] || *t == on_v1x[1];
            assert_eq!(flat(&corners).is_some(), want_flat, "{t:?}");
        }
        for m in [&a, &b] {
            let (c, r) = clean_twice(m);
            assert!(r.is_empty(), "{r}");
            assert_eq!(&c, m);
        }
        // With a twin of the apex a nanometre off (inside the box) on one side: the pass
        // merges it and leaves the sliver, and is settled (another pass would leave it
        // too). With a side repeated as well, step c drops the repeat after the sliver's
        // last look: not settled, and the second pass changes nothing.
        for m in [a, b] {
            let mut twinned = m.clone();
            twinned
                .positions
                .push(positions[apex as usize] - DVec3::splat(1e-9));
            twinned.triangles[0][2] = 5;
            let once = clean_once(&twinned, &tol());
            assert_eq!(once.counts.merged, 1);
            assert!(once.settled, "{}", once.counts.report());
            assert_eq!(once.mesh, m);
            let again = clean_once(&once.mesh, &tol());
            assert!(again.counts.is_zero(), "{}", again.counts.report());
            twinned.triangles.push(twinned.triangles[1]);
            let once = clean_once(&twinned, &tol());
            assert_eq!((once.counts.merged, once.counts.duplicate), (1, 1));
            assert!(!once.settled);
            assert!(clean_once(&once.mesh, &tol()).counts.is_zero());
        }
        // The sliver's own neighbour across its long edge uv2 repeated the other way
        // round: step b leaves the sliver on that neighbour, then step c cancels the
        // pair, so the sliver has none left and another pass drops it. Not settled.
        let mut with_reverse = pyramid(on_uv2);
        let [p, q, r] = on_uv2[1];
        with_reverse.triangles.push([p, r, q]);
        let once = clean_once(&with_reverse, &tol());
        assert!(once.counts.duplicate >= 2, "{}", once.counts.report());
        assert!(!once.settled);
        let again = clean_once(&once.mesh, &tol());
        assert!(again.counts.degenerate > 0, "{}", again.counts.report());
        let (a, _) = clean(&with_reverse, &tol());
        let (b, r2) = clean(&a, &tol());
        assert!(r2.is_empty(), "second clean: {r2}");
        assert_eq!(a, b);
    }

    /// A closed sphere with a zero-area cap in a T-junction and a vertex twinned a
    /// nanometre off: one pass merges the twin, drops the cap, splits the face across it,
    /// and is settled (the second pass `clean` no longer runs would find nothing).
    #[test]
    fn merging_and_dropping_a_cap_settles_in_one_pass() {
        let mut m = sphere(3);
        let [a, b, _] = m.triangles[0];
        insert_cap(&mut m, 0, 0, 0.5);
        assert_eq!(m.triangles.len(), 514);
        // The face across the cap, and its third corner y.
        let across = |t: &&[u32; 3]| (0..3).any(|k| t[k] == b && t[(k + 1) % 3] == a);
        let Some(y) = m
            .triangles
            .iter()
            .find(across)
            .and_then(|t| t.iter().copied().find(|&v| v != a && v != b))
        else {
            panic!("the sphere is closed");
        };
        // The twin: one face of vertex y uses a copy 1e-9 mm off.
        let twin = m.positions.len() as u32;
        m.positions
            .push(m.positions[y as usize] + DVec3::new(1e-9, 0.0, 0.0));
        let Some(h) = m.triangles.iter_mut().find(|t| t.contains(&y)) else {
            panic!("y is used");
        };
        for v in h.iter_mut() {
            if *v == y {
                *v = twin;
            }
        }
        let once = clean_once(&m, &tol());
        assert_eq!((once.counts.merged, once.counts.degenerate), (1, 1));
        assert!(once.settled, "{}", once.counts.report());
        assert!(is_closed(&once.mesh));
        // f and g, each now split at c.
        assert_eq!(once.mesh.triangles.len(), sphere(3).triangles.len() + 2);
        let again = clean_once(&once.mesh, &tol());
        assert!(again.counts.is_zero(), "{}", again.counts.report());
        assert_eq!(again.mesh, once.mesh);
        // `clean` stops after the settled pass: its answer is that pass's mesh.
        assert_eq!(clean(&m, &tol()).0, once.mesh);
    }

    proptest! {
        /// The sweep's merge is the grid's: vertices in clusters a few tolerances wide
        /// (chains of merges, ties, exact duplicates, unused vertices), on lattice planes
        /// and off them.
        #[test]
        fn the_sweep_merges_as_the_grid_does(
            centres in prop::collection::vec((0i32..6, 0i32..6, 0i32..6), 1..12),
            offsets in prop::collection::vec((0usize..12, -3i32..=3, -3i32..=3, -3i32..=3, any::<bool>()), 1..60),
            skew in any::<bool>(),
        ) {
            let tol_mm = 1e-3;
            // Offsets in steps of 0.45·tol: neighbours merge, two steps apart do not.
            let step = 0.45 * tol_mm;
            let input: Vec<DVec3> = offsets
                .iter()
                .map(|&(c, x, y, z, _)| {
                    let (a, b, e) = centres[c % centres.len()];
                    let base = DVec3::new(a as f64, b as f64, e as f64);
                    let base = if skew { base * 0.731 + DVec3::new(0.2, -0.1, 0.05) } else { base };
                    base + step * DVec3::new(x as f64, y as f64, z as f64)
                })
                .collect();
            let used: Vec<bool> = offsets.iter().map(|o| o.4 || o.1 == 0).collect();
            let by_grid = merge_by_grid(&input, &used, tol_mm);
            // `None` (a crowded window: 8 candidates per vertex and 64 more) only where
            // many vertices coincide.
            // A chunk of k used vertices declines past 8·k + 64 candidates, which needs
            // k(k − 1)/2 of them: k ≥ 23.
            match merge_by_sweep(&input, &used, tol_mm) {
                Some(by_sweep) => prop_assert_eq!(&by_sweep, &by_grid),
                None => prop_assert!(used.iter().filter(|&&u| u).count() >= 23),
            }
            let tris: Vec<[u32; 3]> = (0..input.len() as u32)
                .filter(|&i| used[i as usize])
                .map(|i| [i, i, i])
                .collect();
            prop_assert_eq!(merge(&input, &tris, tol_mm), by_grid);
        }
    }

    #[test]
    fn the_sweep_merges_chains_and_leaves_far_vertices() {
        let tol_mm = 1e-3;
        // 0–1 and 1–2 are within tol, 0–2 not: 1 joins 0 and 2 stays (the first kept
        // vertex within tol, not a chain); 4 is 3's twin; 5 is alone; 6 is unused.
        let input = [
            DVec3::ZERO,
            DVec3::new(0.8e-3, 0.0, 0.0),
            DVec3::new(1.6e-3, 0.0, 0.0),
            DVec3::new(5.0, 5.0, 5.0),
            DVec3::new(5.0, 5.0, 5.0),
            DVec3::new(9.0, 0.0, 0.0),
            DVec3::new(0.1e-3, 0.0, 0.0),
        ];
        let used = [true, true, true, true, true, true, false];
        let want = (
            vec![input[0], input[2], input[3], input[5]],
            vec![0, 0, 1, 2, 2, 3, NONE],
        );
        assert_eq!(merge_by_sweep(&input, &used, tol_mm).as_ref(), Some(&want));
        assert_eq!(merge_by_grid(&input, &used, tol_mm), want);
    }

    #[test]
    fn pairs_at_exactly_the_tolerance_merge_in_both() {
        // Rounded distances of exactly tol: across 0 (where `x − tol` rounds into the
        // wrong cell unless the grid looks a little further), and far from the origin
        // (2²⁰ and 2²⁰ + 2⁻¹⁰ mm: the difference is exact).
        let far = 1_048_576.0;
        let step = 1.0 / 1024.0;
        for (a, b, tol_mm) in [
            (
                DVec3::new(-1e-20, 0.0, 0.0),
                DVec3::new(1e-3, 0.0, 0.0),
                1e-3,
            ),
            (
                DVec3::new(0.0, -1e-20, 0.0),
                DVec3::new(0.0, 1e-3, 0.0),
                1e-3,
            ),
            (
                DVec3::new(far, 2.0, 3.0),
                DVec3::new(far + step, 2.0, 3.0),
                step,
            ),
        ] {
            assert!((a - b).length() <= tol_mm);
            let input = [a, b];
            let used = [true, true];
            let by_grid = merge_by_grid(&input, &used, tol_mm);
            assert_eq!(by_grid, (vec![a], vec![0, 0]), "{a} {b}");
            assert_eq!(merge_by_sweep(&input, &used, tol_mm), Some(by_grid));
        }
    }

    #[test]
    fn the_sweep_reads_across_its_chunks() {
        // 40 000 vertices on a skew line 0.3·tol apart at every 7th, far apart otherwise:
        // more than two chunks of the sorted order, with close pairs at their seams.
        let tol_mm = 1e-3;
        // (Not across the sweep direction, where the windows would crowd.)
        let dir = DVec3::new(0.6, 0.5, 0.62).normalize();
        let mut x = 0.0;
        let input: Vec<DVec3> = (0..40_000)
            .map(|i| {
                x += if i % 7 == 0 {
                    0.3 * tol_mm
                } else {
                    3.0 * tol_mm
                };
                DVec3::new(1.0, 2.0, -3.0) + dir * x
            })
            .collect();
        let used: Vec<bool> = (0..input.len()).map(|i| i % 13 != 5).collect();
        let by_grid = merge_by_grid(&input, &used, tol_mm);
        assert!(by_grid.0.len() < used.iter().filter(|&&u| u).count() - 4000);
        assert_eq!(merge_by_sweep(&input, &used, tol_mm), Some(by_grid));
    }

    #[test]
    fn a_slab_across_the_sweep_falls_back_to_the_grid() {
        // 4096 vertices 1 mm apart on a plane across the sweep direction all project to
        // (nearly) one value: too many candidates, so the grid decides, with the same
        // answer as when it is asked directly.
        let tol_mm = 1e-3;
        let d = DVec3::from_array(SWEEP_DIRECTION).normalize();
        let (u, v) = d.any_orthonormal_pair();
        let mut input: Vec<DVec3> = (0..64)
            .flat_map(|a| (0..64).map(move |b| u * a as f64 + v * b as f64))
            .collect();
        input.push(input[100] + DVec3::splat(1e-4));
        let used = vec![true; input.len()];
        assert_eq!(merge_by_sweep(&input, &used, tol_mm), None);
        let n = input.len() as u32;
        let tris: Vec<[u32; 3]> = (0..n).map(|i| [i, (i + 1) % n, (i + 2) % n]).collect();
        let (pos, rep) = merge(&input, &tris, tol_mm);
        assert_eq!(pos.len(), 4096);
        assert_eq!(rep[4096], rep[100]);
        assert_eq!((pos, rep), merge_by_grid(&input, &used, tol_mm));
    }

    /// Release timing: `cargo test --release -p screwsplit-core --lib clean_time --
    /// --ignored --nocapture`.
    #[test]
    #[ignore]
    fn clean_time_on_the_bear_subdivided() {
        let m = bear().subdivided().subdivided();
        let t = std::time::Instant::now();
        let (out, r) = clean(&m, &tol());
        println!(
            "clean of {} triangles: {:?} ({r})",
            m.triangles.len(),
            t.elapsed()
        );
        assert!(r.is_empty());
        assert_eq!(out, m);
        // Broken: every 97th face flipped, every 101st duplicated, every 89th vertex split.
        let mut broken = m.clone();
        for t in broken.triangles.iter_mut().step_by(97) {
            t.swap(1, 2);
        }
        let dups: Vec<[u32; 3]> = broken.triangles.iter().step_by(101).copied().collect();
        broken.triangles.extend(dups);
        let n = broken.positions.len() as u32;
        for t in broken.triangles.iter_mut().step_by(89) {
            if t[0] < n {
                broken.positions.push(broken.positions[t[0] as usize]);
                t[0] = (broken.positions.len() - 1) as u32;
            }
        }
        let t = std::time::Instant::now();
        let (out, r) = clean(&broken, &tol());
        println!(
            "clean of the broken {} triangles: {:?} ({r})",
            broken.triangles.len(),
            t.elapsed()
        );
        assert!(is_closed(&out));
        let big = m.subdivided();
        let t = std::time::Instant::now();
        let (_, r) = clean(&big, &tol());
        println!(
            "clean of {} triangles: {:?} ({r})",
            big.triangles.len(),
            t.elapsed()
        );
    }
}
