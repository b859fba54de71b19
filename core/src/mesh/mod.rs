//! The triangle mesh type, its measures (volume, box), welding, transforms and hashing.

pub mod bvh;
pub mod io;
pub mod report;
pub mod threemf;
pub mod tritri;

use rustc_hash::FxHashMap as HashMap;

use glam::{DMat3, DVec3};
use sha2::{Digest, Sha256};

use crate::geom::Aabb;

/// Identity of a mesh by content: the SHA-256 of its positions and triangles. Caches of
/// things derived from a mesh (render data, GPU buffers, BVHs, cut results) are keyed by
/// it, so equal meshes share one entry and an unchanged part is never rebuilt.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MeshKey(pub [u8; 32]);

/// A shared mesh with its content key, computed once when it was made.
#[derive(Clone, Debug)]
pub struct KeyedMesh {
    /// The mesh.
    pub mesh: std::sync::Arc<Mesh>,
    /// Its content key.
    pub key: MeshKey,
}

impl KeyedMesh {
    /// Shares `mesh` and computes its key.
    pub fn new(mesh: Mesh) -> KeyedMesh {
        let key = mesh.key();
        KeyedMesh {
            mesh: std::sync::Arc::new(mesh),
            key,
        }
    }
}

/// An indexed triangle mesh in mm. Triangles are counter-clockwise seen from outside.
///
/// Invariant (checked by [`report::MeshReport`], not by construction): every index is
/// `< positions.len()`. A mesh that passes [`report::MeshReport::require_solid`] is a closed,
/// consistently oriented 2-manifold with positive volume.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, mm.
    pub positions: Vec<DVec3>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// A mesh from positions and triangles (no checks).
    pub fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Mesh {
        Mesh {
            positions,
            triangles,
        }
    }
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }
    /// The three corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }
    /// Signed volume enclosed by the surface, mm³ (positive for outward normals).
    ///
    /// Summed relative to the bounding-box centre, so it stays accurate far from the origin.
    pub fn signed_volume(&self) -> f64 {
        let c = self.bbox().center();
        let mut v = 0.0;
        for t in 0..self.triangles.len() {
            let [a, b, d] = self.corners(t);
            v += (a - c).dot((b - c).cross(d - c));
        }
        v / 6.0
    }
    /// Total surface area, mm².
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }
    /// Bounding box of the vertices that triangles use (of all vertices if cheaper).
    pub fn bbox(&self) -> Aabb {
        Aabb::from_points(self.positions.iter())
    }
    /// Applies `p ↦ m·p + t` to every vertex; flips triangles when `m` mirrors.
    pub fn transform(&mut self, m: DMat3, t: DVec3) {
        for p in &mut self.positions {
            *p = m * *p + t;
        }
        if m.determinant() < 0.0 {
            for tri in &mut self.triangles {
                tri.swap(1, 2);
            }
        }
    }
    /// Scales uniformly about the origin by `factor` (no translation).
    pub fn scale(&mut self, factor: f64) {
        for p in &mut self.positions {
            *p *= factor;
        }
    }
    /// Merges vertices at exactly the same position (bit-equal after `+0.0`), rewrites
    /// triangles, and drops vertices no triangle uses. Keeps first-seen order, so it is
    /// deterministic. Corner indices out of range are left as they are. On every core for
    /// a big mesh ([`Mesh::weld_exact_sharded`], the same result).
    pub fn weld_exact(&mut self) {
        if self.triangles.len() < WELD_SHARDED_FROM {
            self.weld_exact_serial();
        } else {
            self.weld_exact_sharded();
        }
    }

    /// [`Mesh::weld_exact`] in one pass on this thread.
    fn weld_exact_serial(&mut self) {
        // A closed mesh has about half as many vertices as triangles; a triangle soup
        // (STL) has six times that many positions. Sizing the table for the vertices, not
        // the positions, keeps it in cache (it grows if a mesh shares fewer corners).
        let expected = self.positions.len().min(self.triangles.len() / 2 + 1024);
        let mut map: HashMap<[u64; 3], u32> =
            HashMap::with_capacity_and_hasher(expected, Default::default());
        let mut new_pos = Vec::with_capacity(self.positions.len());
        let mut remap = vec![u32::MAX; self.positions.len()];
        let key = position_key;
        for tri in &self.triangles {
            for &i in tri {
                let i = i as usize;
                if i >= remap.len() || remap[i] != u32::MAX {
                    continue;
                }
                let p = self.positions[i];
                let id = *map.entry(key(p)).or_insert_with(|| {
                    new_pos.push(p);
                    (new_pos.len() - 1) as u32
                });
                remap[i] = id;
            }
        }
        for tri in &mut self.triangles {
            for i in tri.iter_mut() {
                if let Some(&r) = remap.get(*i as usize) {
                    *i = r;
                }
            }
        }
        self.positions = new_pos;
    }
    /// [`Mesh::weld_exact`] with the positions split among the cores by a hash of their
    /// key: each core finds, for the corners whose position falls to it, the first corner
    /// at that position; the new vertices are then numbered in the order of those first
    /// corners, which is the order the serial weld numbers them in.
    fn weld_exact_sharded(&mut self) {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
        let n = self.positions.len();
        let corners = self.triangles.len() * 3;
        if corners >= u32::MAX as usize {
            return self.weld_exact_serial();
        }
        let shards = rayon::current_num_threads().clamp(1, 8);
        let shard_of = |k: &[u64; 3]| {
            let h = (k[0] ^ k[1].rotate_left(21) ^ k[2].rotate_left(42))
                .wrapping_mul(0x9E37_79B9_7F4A_7C15);
            ((h >> 32) as usize * shards) >> 32
        };
        // Per corner, the first corner at its position (`NONE`: its index is out of range).
        const NONE: u32 = u32::MAX;
        let first_of: Vec<AtomicU32> = (0..corners).map(|_| AtomicU32::new(NONE)).collect();
        let (positions, triangles) = (&self.positions, &self.triangles);
        let expected = n.min(triangles.len() / 2 + 1024) / shards + 1;
        (0..shards).into_par_iter().for_each(|s| {
            let mut map: HashMap<[u64; 3], u32> =
                HashMap::with_capacity_and_hasher(expected, Default::default());
            for (t, tri) in triangles.iter().enumerate() {
                for (k, &i) in tri.iter().enumerate() {
                    let Some(&p) = positions.get(i as usize) else {
                        continue;
                    };
                    let key = position_key(p);
                    if shard_of(&key) != s {
                        continue;
                    }
                    let c = (3 * t + k) as u32;
                    first_of[c as usize].store(*map.entry(key).or_insert(c), Relaxed);
                }
            }
        });
        // The new index of each first corner, in corner order.
        let mut id_of = vec![NONE; corners];
        let mut new_pos = Vec::with_capacity(n.min(corners));
        for (c, f) in first_of.iter().enumerate() {
            if f.load(Relaxed) == c as u32 {
                id_of[c] = new_pos.len() as u32;
                new_pos.push(positions[triangles[c / 3][c % 3] as usize]);
            }
        }
        self.triangles
            .par_iter_mut()
            .enumerate()
            .with_min_len(1 << 14)
            .for_each(|(t, tri)| {
                for (k, i) in tri.iter_mut().enumerate() {
                    let f = first_of[3 * t + k].load(Relaxed);
                    if f != NONE {
                        *i = id_of[f as usize];
                    }
                }
            });
        self.positions = new_pos;
    }

    /// Merges vertices closer than `tol_mm` (grid-hashed, deterministic), then drops
    /// triangles that became degenerate by index.
    pub fn weld(&mut self, tol_mm: f64) {
        if tol_mm <= 0.0 {
            self.weld_exact();
            return;
        }
        let cell = |p: DVec3| {
            [
                (p.x / tol_mm).floor() as i64,
                (p.y / tol_mm).floor() as i64,
                (p.z / tol_mm).floor() as i64,
            ]
        };
        let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::default();
        let mut new_pos: Vec<DVec3> = Vec::with_capacity(self.positions.len());
        let mut remap = vec![u32::MAX; self.positions.len()];
        for (i, &p) in self.positions.iter().enumerate() {
            let c = cell(p);
            let mut found = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &j in list {
                                if (new_pos[j as usize] - p).length() <= tol_mm {
                                    found = Some(j);
                                    break 'search;
                                }
                            }
                        }
                    }
                }
            }
            let id = match found {
                Some(j) => j,
                None => {
                    new_pos.push(p);
                    let j = (new_pos.len() - 1) as u32;
                    grid.entry(c).or_default().push(j);
                    j
                }
            };
            remap[i] = id;
        }
        for tri in &mut self.triangles {
            for i in tri.iter_mut() {
                if let Some(&r) = remap.get(*i as usize) {
                    *i = r;
                }
            }
        }
        self.positions = new_pos;
        self.triangles
            .retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
        self.weld_exact();
    }
    /// SHA-256 of the positions' bits and the triangles: equal meshes, equal hashes.
    pub fn content_hash(&self) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update((self.positions.len() as u64).to_le_bytes());
        // Hashed through a buffer: one `update` per 64 KiB, not per coordinate.
        let mut buf: Vec<u8> = Vec::with_capacity(1 << 16);
        for p in &self.positions {
            for c in [p.x, p.y, p.z] {
                buf.extend_from_slice(&c.to_bits().to_le_bytes());
            }
            if buf.len() >= (1 << 16) - 24 {
                h.update(&buf);
                buf.clear();
            }
        }
        for t in &self.triangles {
            for i in t {
                buf.extend_from_slice(&i.to_le_bytes());
            }
            if buf.len() >= (1 << 16) - 12 {
                h.update(&buf);
                buf.clear();
            }
        }
        h.update(&buf);
        h.finalize().into()
    }
    /// The mesh's content key ([`MeshKey`]): hashes the whole mesh, so compute it once per
    /// mesh and keep it beside the mesh (the parts tree does).
    pub fn key(&self) -> MeshKey {
        MeshKey(self.content_hash())
    }
    /// Bytes the mesh's buffers hold (for cache budgets).
    pub fn heap_bytes(&self) -> usize {
        self.positions.len() * std::mem::size_of::<DVec3>()
            + self.triangles.len() * std::mem::size_of::<[u32; 3]>()
    }
    /// Splits every triangle into four (midpoint subdivision); the surface is unchanged, so
    /// volume and closedness are kept. Used to make large benchmark meshes.
    pub fn subdivided(&self) -> Mesh {
        let mut positions = self.positions.clone();
        let mut mid: HashMap<(u32, u32), u32> = HashMap::default();
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<DVec3>| -> u32 {
            let k = (a.min(b), a.max(b));
            *mid.entry(k).or_insert_with(|| {
                positions.push((positions[a as usize] + positions[b as usize]) * 0.5);
                (positions.len() - 1) as u32
            })
        };
        let mut triangles = Vec::with_capacity(self.triangles.len() * 4);
        for &[a, b, c] in &self.triangles {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            triangles.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        Mesh {
            positions,
            triangles,
        }
    }
    /// Appends `other` (its indices shifted).
    pub fn append(&mut self, other: &Mesh) {
        let off = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + off, t[1] + off, t[2] + off]),
        );
    }
}

/// A position as the key of exact welding: its coordinates' bits after `+0.0` (so `-0.0`
/// and `0.0` are one position).
pub fn position_key(p: DVec3) -> [u64; 3] {
    [
        (p.x + 0.0).to_bits(),
        (p.y + 0.0).to_bits(),
        (p.z + 0.0).to_bits(),
    ]
}

/// The faces at each vertex, ascending: rows built by counting (two passes over the
/// faces, no sort), row `v` being `faces[first[v]..first[v + 1]]`.
#[derive(Clone, Debug, Default)]
pub struct FaceRows {
    first: Vec<usize>,
    faces: Vec<u32>,
}

impl FaceRows {
    /// The rows of the faces `f` of `triangles` with `keep(f)`, over vertices `0..nv`.
    /// Precondition: every corner of a kept face is below `nv`.
    pub fn new(triangles: &[[u32; 3]], nv: usize, keep: impl Fn(usize) -> bool) -> FaceRows {
        let mut first = vec![0usize; nv + 1];
        for (f, t) in triangles.iter().enumerate() {
            if keep(f) {
                for &v in t {
                    first[v as usize + 1] += 1;
                }
            }
        }
        for v in 0..nv {
            first[v + 1] += first[v];
        }
        let mut fill = first.clone();
        let mut faces = vec![0u32; first[nv]];
        for (f, t) in triangles.iter().enumerate() {
            if keep(f) {
                for &v in t {
                    faces[fill[v as usize]] = f as u32;
                    fill[v as usize] += 1;
                }
            }
        }
        FaceRows { first, faces }
    }

    /// The kept faces at vertex `v`, ascending (none for a vertex past `nv`).
    pub fn at(&self, v: u32) -> &[u32] {
        match (self.first.get(v as usize), self.first.get(v as usize + 1)) {
            (Some(&a), Some(&b)) => &self.faces[a..b],
            _ => &[],
        }
    }
}

/// Sorts `items` exactly as `items.sort_unstable()` would, where the order of `T` is first
/// by a vertex index, `vertex(item)` (a half-edge by its smaller corner, a face by its
/// smallest): a counting sort by that vertex, then each vertex's few items sorted. Linear
/// for a mesh's half-edges and faces (a few per vertex), where a comparison sort of
/// millions is O(n log n) and out of cache. `nv` bounds the vertices of most items; the
/// rest (an index out of range) sort after them as usual.
pub fn sort_by_vertex<T: Ord + Copy + Default>(
    items: &mut Vec<T>,
    nv: usize,
    vertex: impl Fn(&T) -> u32,
) {
    let bucket = |it: &T| (vertex(it) as usize).min(nv);
    let mut start = vec![0u32; nv + 2];
    for it in items.iter() {
        start[bucket(it) + 1] += 1;
    }
    for v in 0..=nv {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut out = vec![T::default(); items.len()];
    for it in items.iter() {
        let b = bucket(it);
        out[fill[b] as usize] = *it;
        fill[b] += 1;
    }
    for v in 0..=nv {
        let run = &mut out[start[v] as usize..start[v + 1] as usize];
        if run.len() > 1 {
            run.sort_unstable();
        }
    }
    *items = out;
}

/// Triangles from which [`Mesh::weld_exact`] runs on every core (below it the one pass
/// on this thread is as fast).
const WELD_SHARDED_FROM: usize = 1 << 15;

#[cfg(test)]
mod sort_tests {
    use proptest::prelude::*;

    proptest! {
        /// The weld on every core gives the serial weld's mesh: the same vertices in the
        /// same order, the same triangles, out-of-range corners (index ≥ 40) kept.
        #[test]
        fn the_sharded_weld_is_the_serial_weld(
            tris in proptest::collection::vec([0u32..44, 0u32..44, 0u32..44], 0..300),
            coords in proptest::collection::vec((0u8..4, 0u8..4, prop_oneof![Just(0.0), Just(-0.0), Just(1.0)]), 40),
        ) {
            let positions = coords
                .iter()
                .map(|&(x, y, z)| glam::DVec3::new(x as f64, y as f64, z))
                .collect();
            let mesh = super::Mesh { positions, triangles: tris };
            let (mut a, mut b) = (mesh.clone(), mesh);
            a.weld_exact_serial();
            b.weld_exact_sharded();
            prop_assert_eq!(&a.triangles, &b.triangles);
            let bits = |m: &super::Mesh| {
                m.positions.iter().map(|p| p.to_array().map(f64::to_bits)).collect::<Vec<_>>()
            };
            prop_assert_eq!(bits(&a), bits(&b));
            prop_assert!(a.positions.len() <= 40);
        }

        /// Each vertex's row holds exactly the kept faces at it, ascending; a vertex past
        /// the rows has none.
        #[test]
        fn face_rows_are_the_faces_at_each_vertex(
            tris in proptest::collection::vec([0u32..30, 0u32..30, 0u32..30], 0..200),
            drop_every in 2usize..5,
        ) {
            let keep = |f: usize| f % drop_every != 0;
            let rows = super::FaceRows::new(&tris, 30, keep);
            for v in 0..32u32 {
                let want: Vec<u32> = (0..tris.len() as u32)
                    .filter(|&f| keep(f as usize))
                    .flat_map(|f| tris[f as usize].iter().filter(move |&&c| c == v).map(move |_| f))
                    .collect();
                prop_assert_eq!(rows.at(v), &want[..], "vertex {}", v);
            }
        }

        /// The counting sort by vertex gives `sort_unstable`'s order, indices out of range
        /// (past `nv`) included.
        #[test]
        fn sort_by_vertex_is_sort_unstable(
            items in proptest::collection::vec((0u32..60, 0u32..60, any::<bool>()), 0..400),
            nv in 0usize..50,
        ) {
            let mut a = items.clone();
            super::sort_by_vertex(&mut a, nv, |e| e.0);
            let mut b = items;
            b.sort_unstable();
            prop_assert_eq!(a, b);
        }
    }
}
