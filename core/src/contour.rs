//! Stage 1 of a cut: the section plane against the mesh, as closed loops and regions
//! (SPEC §2.3, paper §3).
//!
//! Vertices within `on_plane` of the plane are snapped onto it and count as being on the
//! positive side (a symbolic perturbation), so a plane through vertices or along edges gives
//! the same well-formed loops as one a hair above them. A loop node is either such a vertex
//! or the crossing point of an edge with one endpoint on each side.

use rustc_hash::{FxHashMap, FxHashSet};

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom::{self, PlaneFrame};
use crate::mesh::Mesh;
use crate::tolerance::Tolerances;

/// The cutting section: a disc (SPEC §2.2). The cut-off piece M1 lies on the side `normal`
/// points to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Section {
    /// Centre of the disc, mm.
    pub center_mm: DVec3,
    /// Unit normal, pointing into the piece to cut off.
    pub normal: DVec3,
    /// Brush radius, mm: how far from the centre a region may be and still be picked.
    pub radius_mm: f64,
}

impl Section {
    /// A section; `normal` is normalized. Errors on a zero or non-finite normal or centre.
    pub fn new(center_mm: DVec3, normal: DVec3, radius_mm: f64) -> Result<Section> {
        if !center_mm.is_finite() || !normal.is_finite() || !radius_mm.is_finite() {
            return Err(Error::Section(
                "the section has a non-finite coordinate; give finite numbers".into(),
            ));
        }
        let len = normal.length();
        if len < 1e-12 {
            return Err(Error::Section(
                "the section normal is zero; give a direction such as 0,0,1".into(),
            ));
        }
        Ok(Section {
            center_mm,
            normal: crate::geom::unit_once(normal, len),
            radius_mm: radius_mm.max(0.0),
        })
    }
    /// The plane frame at the section centre.
    pub fn frame(&self) -> PlaneFrame {
        PlaneFrame::new(self.center_mm, self.normal)
    }

    /// Brush radius of a section whose text gives none, mm.
    pub const DEFAULT_RADIUS_MM: f64 = 20.0;

    /// Parses the section text `cx,cy,cz,nx,ny,nz[,r]` (mm; the CLI's `--section`, the
    /// inspector's field, the GUI scripts): the one parser of that syntax. A missing `r` is
    /// [`Section::DEFAULT_RADIUS_MM`]. The normal need not be unit length.
    pub fn parse(text: &str) -> Result<Section> {
        const SYNTAX: &str = "cx,cy,cz,nx,ny,nz[,r] in mm, such as 85,45,5,1,0,0,20";
        let shown: String = text.chars().take(60).collect();
        let shown = if shown.len() < text.len() {
            format!("{shown}…")
        } else {
            shown
        };
        let v: Vec<f64> = text
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| Error::Section(format!("section {shown:?} must be numbers: {SYNTAX}")))?;
        if v.len() != 6 && v.len() != 7 {
            return Err(Error::Section(format!(
                "section {shown:?} has {} numbers; write six or seven: {SYNTAX}",
                v.len()
            )));
        }
        let r = v.get(6).copied().unwrap_or(Section::DEFAULT_RADIUS_MM);
        if !(r.is_finite() && r > 0.0) {
            return Err(Error::Section(format!(
                "section {shown:?}: the brush radius must be a positive number of mm"
            )));
        }
        crate::limits::section(Section::new(
            DVec3::new(v[0], v[1], v[2]),
            DVec3::new(v[3], v[4], v[5]),
            r,
        )?)
        .map_err(|e| Error::Section(format!("section {shown:?}: {e}")))
    }
}

/// The section text [`Section::parse`] reads: seven numbers, three decimals at most.
impl std::fmt::Display for Section {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let num = |x: f64| {
            let t = format!("{x:.3}");
            let t = t.trim_end_matches('0').trim_end_matches('.').to_string();
            if t == "-0" {
                "0".to_string()
            } else {
                t
            }
        };
        let (c, n) = (self.center_mm, self.normal);
        write!(
            f,
            "{},{},{},{},{},{},{}",
            num(c.x),
            num(c.y),
            num(c.z),
            num(n.x),
            num(n.y),
            num(n.z),
            num(self.radius_mm)
        )
    }
}

/// A node of a contour loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Node {
    /// An original vertex lying on the plane.
    Vertex(u32),
    /// The crossing of edge `(pos, neg)`: first endpoint on the positive side, second on
    /// the negative side.
    Edge(u32, u32),
}

/// One closed loop of the cross-section, oriented so that material lies on its left seen
/// from the +normal side: outer boundaries run counter-clockwise (positive area), holes
/// clockwise.
#[derive(Clone, Debug)]
pub struct Loop {
    /// Nodes in order; segment `i` runs from `nodes[i]` to `nodes[i+1]` (cyclically).
    pub nodes: Vec<Node>,
    /// 3D positions of the nodes, mm.
    pub points: Vec<DVec3>,
    /// Plane coordinates of the nodes, mm.
    pub points_2d: Vec<DVec2>,
    /// The triangle each segment crosses.
    pub triangles: Vec<u32>,
    /// Signed area, mm² (positive: outer boundary).
    pub area_mm2: f64,
}

/// A region of the cross-section: an outer loop and the holes directly inside it.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// Index of the outer loop.
    pub outer: usize,
    /// Indices of its holes.
    pub holes: Vec<usize>,
    /// Area (outer minus holes), mm².
    pub area_mm2: f64,
}

/// The whole cross-section of a mesh by a plane.
#[derive(Clone, Debug)]
pub struct Contour {
    /// The plane.
    pub frame: PlaneFrame,
    /// Signed heights of every vertex above the plane (snapped to 0 within tolerance), mm.
    pub heights: Vec<f64>,
    /// All loops.
    pub loops: Vec<Loop>,
    /// All regions.
    pub regions: Vec<Region>,
}

impl Contour {
    /// Position of a node, mm.
    pub fn node_point(mesh: &Mesh, heights: &[f64], node: Node) -> DVec3 {
        match node {
            Node::Vertex(v) => mesh.positions[v as usize],
            Node::Edge(p, q) => {
                let (hp, hq) = (heights[p as usize], heights[q as usize]);
                let a = mesh.positions[p as usize];
                let b = mesh.positions[q as usize];
                a + (b - a) * (hp / (hp - hq))
            }
        }
    }
    /// The loops of region `r` (outer first).
    pub fn region_loops(&self, r: usize) -> impl Iterator<Item = &Loop> {
        let reg = &self.regions[r];
        std::iter::once(&self.loops[reg.outer]).chain(reg.holes.iter().map(|&h| &self.loops[h]))
    }
    /// Distance from plane point `p` to region `r`: 0 inside, else to its boundary, mm.
    pub fn region_distance(&self, r: usize, p: DVec2) -> f64 {
        if self.region_contains(r, p) {
            return 0.0;
        }
        self.region_loops(r)
            .map(|l| geom::distance_to_polygon(&l.points_2d, p))
            .fold(f64::INFINITY, f64::min)
    }
    /// True when plane point `p` lies inside region `r` (inside the outer, outside holes).
    pub fn region_contains(&self, r: usize, p: DVec2) -> bool {
        let reg = &self.regions[r];
        geom::winding_number(&self.loops[reg.outer].points_2d, p) != 0
            && reg
                .holes
                .iter()
                .all(|&h| geom::winding_number(&self.loops[h].points_2d, p) == 0)
    }
    /// The region the section picks: the one containing the centre's projection, else the
    /// nearest within the brush radius.
    pub fn pick_region(&self, section: &Section) -> Result<usize> {
        if self.regions.is_empty() {
            return Err(Error::Section(
                "the section's plane does not cross the model; move the section onto the model"
                    .into(),
            ));
        }
        let c = self.frame.to_2d(section.center_mm);
        let mut best = (f64::INFINITY, 0usize);
        for r in 0..self.regions.len() {
            let d = self.region_distance(r, c);
            if d < best.0 {
                best = (d, r);
            }
        }
        if best.0 > section.radius_mm {
            return Err(Error::Section(format!(
                "the section misses the model: the nearest cross-section is {:.1} mm from its centre, beyond the {:.1} mm brush; move the section onto the model or enlarge the brush",
                best.0, section.radius_mm
            )));
        }
        Ok(best.1)
    }
}

/// The snapping distance of vertices onto the plane for `mesh`, mm.
pub(crate) fn snap_mm(mesh: &Mesh, tol: &Tolerances) -> f64 {
    tol.on_plane_rel * mesh.bbox().diagonal().max(1.0)
}

/// Intersects `mesh` (closed, oriented) with the section's plane.
pub fn compute(mesh: &Mesh, section: &Section, tol: &Tolerances) -> Result<Contour> {
    let frame = section.frame();
    let snap = snap_mm(mesh, tol);
    let heights: Vec<f64> = mesh
        .positions
        .iter()
        .map(|&p| {
            let h = frame.height(p);
            if h.abs() <= snap {
                0.0
            } else {
                h
            }
        })
        .collect();
    let loops = loops_of(
        mesh,
        &frame,
        |v| heights[v as usize],
        0..mesh.triangles.len() as u32,
        false,
    )?;
    let regions = build_regions(&loops);
    Ok(Contour {
        frame,
        heights,
        loops,
        regions,
    })
}

/// The loops the plane of `frame` cuts from triangles `tris` of `mesh`, with vertex heights
/// given by `height` (snapped: exactly 0 within the snapping distance). `tris` must hold
/// every triangle with vertices on both sides (any others are skipped); the loops do not
/// depend on the order of `tris`.
///
/// With `open_ok` (`tris` is a part of the mesh, such as the triangles in a ball), chains
/// that do not close are dropped instead of being an error; the closed loops returned are
/// then exactly the loops of the whole mesh that lie among `tris`.
pub(crate) fn loops_of(
    mesh: &Mesh,
    frame: &PlaneFrame,
    height: impl Fn(u32) -> f64,
    tris: impl IntoIterator<Item = u32>,
    open_ok: bool,
) -> Result<Vec<Loop>> {
    let pos = |v: u32| height(v) >= 0.0;
    let node_of = |p: u32, q: u32| {
        // p positive, q negative.
        if height(p) == 0.0 {
            Node::Vertex(p)
        } else {
            Node::Edge(p, q)
        }
    };
    // One directed segment per crossed triangle; opposite pairs (folds along the plane)
    // cancel. Hashed for speed; the loops start in sorted order, so nothing depends on
    // the hash order or on the order of `tris`.
    let mut segs: FxHashMap<(Node, Node), u32> = FxHashMap::default();
    for t in tris {
        let tri = mesh.triangles[t as usize];
        let s = [pos(tri[0]), pos(tri[1]), pos(tri[2])];
        if s[0] == s[1] && s[1] == s[2] {
            continue;
        }
        let mut start = None;
        let mut end = None;
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let (sa, sb) = (s[k], s[(k + 1) % 3]);
            if sa && !sb {
                start = Some(node_of(a, b));
            } else if !sa && sb {
                end = Some(node_of(b, a));
            }
        }
        let (Some(a), Some(b)) = (start, end) else {
            continue;
        };
        if a == b {
            continue;
        }
        if segs.remove(&(b, a)).is_none() {
            segs.insert((a, b), t);
        }
    }
    // Chain segments into loops.
    let mut keys: Vec<(Node, Node)> = segs.keys().copied().collect();
    keys.sort_unstable();
    let mut next: FxHashMap<Node, (Node, u32)> = FxHashMap::default();
    next.reserve(segs.len());
    for (a, b) in &keys {
        let t = segs[&(*a, *b)];
        if next.insert(*a, (*b, t)).is_some() {
            return Err(Error::Section(
                "the section passes exactly through a point where the surface pinches; move it by a fraction of a millimetre".into(),
            ));
        }
    }
    let point = |n: Node| match n {
        Node::Vertex(v) => mesh.positions[v as usize],
        Node::Edge(p, q) => {
            let (hp, hq) = (height(p), height(q));
            let a = mesh.positions[p as usize];
            let b = mesh.positions[q as usize];
            a + (b - a) * (hp / (hp - hq))
        }
    };
    let mut loops = Vec::new();
    let mut visited: FxHashSet<Node> = FxHashSet::default();
    visited.reserve(segs.len());
    for &(first, _) in &keys {
        if visited.contains(&first) {
            continue;
        }
        let mut nodes = Vec::new();
        let mut tris = Vec::new();
        let mut cur = first;
        let closed = loop {
            visited.insert(cur);
            nodes.push(cur);
            let Some(&(nx, t)) = next.get(&cur) else {
                if open_ok {
                    break false;
                }
                return Err(Error::BadMesh(
                    "a cross-section loop does not close, so the mesh has a hole there; repair the mesh".into(),
                ));
            };
            tris.push(t);
            if nx == first {
                break true;
            }
            if visited.contains(&nx) {
                if open_ok {
                    break false;
                }
                return Err(Error::Section(
                    "the cross-section touches itself at a vertex; move the section by a fraction of a millimetre".into(),
                ));
            }
            cur = nx;
        };
        if !closed {
            continue;
        }
        let points: Vec<DVec3> = nodes.iter().map(|&n| point(n)).collect();
        let points_2d: Vec<DVec2> = points.iter().map(|&p| frame.to_2d(p)).collect();
        let area_mm2 = geom::signed_area(&points_2d);
        loops.push(Loop {
            nodes,
            points,
            points_2d,
            triangles: tris,
            area_mm2,
        });
    }
    Ok(loops)
}

/// Groups loops into regions: every hole goes to the smallest outer loop containing it.
pub(crate) fn build_regions(loops: &[Loop]) -> Vec<Region> {
    let outers: Vec<usize> = (0..loops.len())
        .filter(|&i| loops[i].area_mm2 > 0.0)
        .collect();
    let mut regions: Vec<Region> = outers
        .iter()
        .map(|&o| Region {
            outer: o,
            holes: Vec::new(),
            area_mm2: loops[o].area_mm2,
        })
        .collect();
    for h in (0..loops.len()).filter(|&i| loops[i].area_mm2 <= 0.0) {
        let probe = loops[h].points_2d[0];
        let mut best: Option<(f64, usize)> = None;
        for (ri, &o) in outers.iter().enumerate() {
            if loops[o].area_mm2 + loops[h].area_mm2 > 0.0
                && geom::winding_number(&loops[o].points_2d, probe) != 0
                && best.is_none_or(|(a, _)| loops[o].area_mm2 < a)
            {
                best = Some((loops[o].area_mm2, ri));
            }
        }
        if let Some((_, ri)) = best {
            regions[ri].holes.push(h);
            regions[ri].area_mm2 += loops[h].area_mm2;
        }
    }
    regions
}
