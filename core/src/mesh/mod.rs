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
    /// deterministic. Corner indices out of range are left as they are.
    ///
    /// One pass on this thread ([`Welder`]): each vertex a triangle uses is looked up
    /// once, first in a small table of positions seen lately ([`RecentPositions`]), which
    /// stays in cache. In a triangle soup (an STL file: three vertices per triangle) a
    /// position comes again a few triangles on (about six times each for a closed mesh,
    /// nine in ten repeats within 100 corners), so most lookups never reach the big map.
    /// The table only remembers what the map says, so the result is the same with or
    /// without it; it turns itself off where it rarely hits (triangles in a random order).
    pub fn weld_exact(&mut self) {
        // A closed mesh has about half as many vertices as triangles; a triangle soup
        // (STL) has six times that many positions.
        let mut welder = Welder::new(self.positions.len().min(self.triangles.len() / 2 + 1024));
        let mut remap = vec![u32::MAX; self.positions.len()];
        for tri in &self.triangles {
            for &i in tri {
                let i = i as usize;
                if i >= remap.len() || remap[i] != u32::MAX {
                    continue;
                }
                remap[i] = welder.vertex(self.positions[i]);
            }
        }
        for tri in &mut self.triangles {
            for i in tri.iter_mut() {
                if let Some(&r) = remap.get(*i as usize) {
                    *i = r;
                }
            }
        }
        self.positions = welder.into_positions();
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

/// Numbers positions in first-seen order, one number per exact position (bit-equal after
/// `+0.0`): the core of [`Mesh::weld_exact`], also used by readers that weld as they parse
/// (the binary STL reader, which so never holds the triangle soup).
pub(crate) struct Welder {
    map: HashMap<[u64; 3], u32>,
    recent: RecentPositions,
    positions: Vec<DVec3>,
}

impl Welder {
    /// `expected`: about how many distinct positions will come (the map is sized for
    /// them, and grows past).
    pub(crate) fn new(expected: usize) -> Welder {
        Welder {
            map: HashMap::with_capacity_and_hasher(expected, Default::default()),
            recent: RecentPositions::new(),
            positions: Vec::with_capacity(expected),
        }
    }

    /// The vertex at `p`: the one numbered for its position before, else a new one.
    pub(crate) fn vertex(&mut self, p: DVec3) -> u32 {
        let key = position_key(p);
        let (map, positions) = (&mut self.map, &mut self.positions);
        self.recent.get_or_insert(key, || {
            *map.entry(key).or_insert_with(|| {
                positions.push(p);
                (positions.len() - 1) as u32
            })
        })
    }

    /// The positions numbered, in first-seen order.
    pub(crate) fn into_positions(self) -> Vec<DVec3> {
        self.positions
    }
}

/// A direct-mapped memo of position keys → vertex ids for [`Mesh::weld_exact`]: 2¹⁰
/// slots (32 KiB, in the first-level cache), each holding the last key that hashed to it.
/// It answers only with what `get_or_insert`'s fallback gave for that key, so it never
/// changes a result. After [`RecentPositions::TRIAL`] lookups it turns itself off when
/// fewer than one in eight hit (then a lookup costs only the map's).
struct RecentPositions {
    slots: Vec<([u64; 3], u32)>,
    lookups: usize,
    hits: usize,
    on: bool,
}

impl RecentPositions {
    const BITS: u32 = 10;
    /// Lookups after which the hit rate is judged.
    const TRIAL: usize = 1 << 16;

    fn new() -> RecentPositions {
        RecentPositions {
            // Empty: the id `u32::MAX` is never handed out (ids index fewer vertices).
            slots: vec![([u64::MAX; 3], u32::MAX); 1 << Self::BITS],
            lookups: 0,
            hits: 0,
            on: true,
        }
    }

    /// The id of `key`: the remembered one, else `fallback()`'s (then remembered).
    fn get_or_insert(&mut self, key: [u64; 3], fallback: impl FnOnce() -> u32) -> u32 {
        if !self.on {
            return fallback();
        }
        let h = (key[0].wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ key[1])
            .wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ key[2];
        let slot = (h.wrapping_mul(0x1656_67B1_9E37_79F9) >> (64 - Self::BITS)) as usize;
        self.lookups += 1;
        if self.lookups == Self::TRIAL && self.hits < Self::TRIAL / 8 {
            // This lookup and every later one go to the map alone.
            self.on = false;
            return fallback();
        }
        let entry = &mut self.slots[slot];
        if entry.1 != u32::MAX && entry.0 == key {
            self.hits += 1;
            return entry.1;
        }
        let id = fallback();
        *entry = (key, id);
        id
    }
}

#[cfg(test)]
mod sort_tests {
    use proptest::prelude::*;

    /// A triangle soup of more than [`super::RecentPositions::TRIAL`] corners welds as one
    /// plain map welds it, in the order a file lists a mesh's triangles (the memo stays
    /// on) and shuffled (it turns itself off).
    #[test]
    fn a_soup_welds_with_the_memo_on_or_off() {
        use glam::DVec3;
        // A 160 × 160 grid of quads: 51 200 triangles, 153 600 corners.
        let n = 160u32;
        let at = |i: u32, j: u32| DVec3::new(i as f64, j as f64, ((i * j) % 7) as f64 * 0.25);
        let mut tris: Vec<[DVec3; 3]> = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let [a, b, c, d] = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                tris.push([a, b, c]);
                tris.push([a, c, d]);
            }
        }
        let mut shuffled = tris.clone();
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for i in (1..shuffled.len()).rev() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            shuffled.swap(i, (x % (i as u64 + 1)) as usize);
        }
        for (soup, memo_stays_on) in [(tris, true), (shuffled, false)] {
            let positions: Vec<DVec3> = soup.iter().flatten().copied().collect();
            let mut ids: std::collections::HashMap<[u64; 3], u32> = Default::default();
            let mut want = super::Mesh::default();
            for tri in &soup {
                want.triangles.push(tri.map(|p| {
                    *ids.entry(super::position_key(p)).or_insert_with(|| {
                        want.positions.push(p);
                        want.positions.len() as u32 - 1
                    })
                }));
            }
            let mut got = super::Mesh {
                positions: positions.clone(),
                triangles: (0..soup.len() as u32)
                    .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
                    .collect(),
            };
            got.weld_exact();
            assert_eq!(got, want);
            assert_eq!(got.positions.len(), ((n + 1) * (n + 1)) as usize);
            // The memo on its own, over the same corners.
            let mut w = super::Welder::new(1024);
            for &p in &positions {
                w.vertex(p);
            }
            assert_eq!(w.recent.on, memo_stays_on);
            assert_eq!(w.into_positions(), want.positions);
        }
    }

    proptest! {
        /// The weld gives the plain map weld's mesh: the same vertices in first-seen
        /// order, the same triangles, out-of-range corners (index ≥ 40) kept, `-0.0` and
        /// `0.0` one vertex, unused vertices dropped. (Soups long enough for the memo's
        /// trial: [`a_soup_welds_with_the_memo_on_or_off`].)
        #[test]
        fn the_weld_is_the_plain_map_weld(
            tris in proptest::collection::vec([0u32..44, 0u32..44, 0u32..44], 0..300),
            coords in proptest::collection::vec((0u8..4, 0u8..4, prop_oneof![Just(0.0), Just(-0.0), Just(1.0)]), 40),
            repeat in 1usize..300,
        ) {
            let positions: Vec<glam::DVec3> = coords
                .iter()
                .map(|&(x, y, z)| glam::DVec3::new(x as f64, y as f64, z))
                .collect();
            let tris: Vec<[u32; 3]> = tris.iter().cycle().take(tris.len() * repeat).copied().collect();
            let mesh = super::Mesh { positions, triangles: tris };
            let mut a = mesh.clone();
            a.weld_exact();
            // The plain weld: first-seen order, one map.
            let mut ids: std::collections::HashMap<[u64; 3], u32> = Default::default();
            let mut want_pos = Vec::new();
            let want_tris: Vec<[u32; 3]> = mesh.triangles.iter().map(|t| t.map(|i| {
                match mesh.positions.get(i as usize) {
                    Some(&p) => *ids.entry(super::position_key(p)).or_insert_with(|| {
                        want_pos.push(p);
                        (want_pos.len() - 1) as u32
                    }),
                    None => i,
                }
            })).collect();
            prop_assert_eq!(&a.triangles, &want_tris);
            let bits = |p: &[glam::DVec3]| {
                p.iter().map(|p| p.to_array().map(f64::to_bits)).collect::<Vec<_>>()
            };
            prop_assert_eq!(bits(&a.positions), bits(&want_pos));
            prop_assert!(a.positions.len() <= 40);
        }

        /// The memo of recent positions answers what its fallback said for a key, on or
        /// off: a long run of keys that collide in its slots and keys in random order.
        #[test]
        fn the_memo_of_recent_positions_only_remembers(
            keys in proptest::collection::vec(0u64..5000, 1..2000),
            rounds in 1usize..40,
        ) {
            let mut memo = super::RecentPositions::new();
            let mut n = 0u32;
            let mut truth = std::collections::HashMap::new();
            for r in 0..rounds {
                for &k in &keys {
                    let key = [k.wrapping_mul(r as u64 + 1), k, 7];
                    let id = memo.get_or_insert(key, || *truth.entry(key).or_insert_with(|| { n += 1; n }));
                    prop_assert_eq!(Some(&id), truth.get(&key));
                }
            }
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
