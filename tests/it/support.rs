//! Shared test helpers: model paths, loading at print size, solid checks, limb finding.

use std::path::{Path, PathBuf};

use glam::DVec3;
use screwsplit_core::contour::{self, Section};
use screwsplit_core::document::{self, Scaling};
use screwsplit_core::mesh::report::MeshReport;
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

/// A path under the system's temporary folder for one test (`ss-<name>-<pid>`), removed
/// (file or folder, whichever it is) when the guard drops: at the test's end, and while
/// a failing test unwinds. Anything already there from an earlier run is removed first.
pub struct Scratch(PathBuf);

impl Scratch {
    /// The path, not yet created.
    pub fn new(name: &str) -> Scratch {
        let name = name.replace(|c: char| !(c.is_ascii_alphanumeric() || c == '.'), "-");
        let p = std::env::temp_dir().join(format!("ss-{name}-{}", std::process::id()));
        remove(&p);
        Scratch(p)
    }

    /// The path, created as an empty folder.
    pub fn dir(name: &str) -> Scratch {
        let s = Scratch::new(name);
        std::fs::create_dir_all(&s.0).unwrap();
        s
    }
}

fn remove(p: &Path) {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => drop(std::fs::remove_dir_all(p)),
        Ok(_) => drop(std::fs::remove_file(p)),
        Err(_) => {}
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        remove(&self.0);
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn data(name: &str) -> PathBuf {
    root().join("tests/data").join(name)
}

pub fn demo_path() -> PathBuf {
    root().join("assets/bear_teddy_cgal_27648t.obj")
}

/// The closed test models (file, needs --repair).
pub const CLOSED_MODELS: &[(&str, bool)] = &[
    ("bear", false),
    ("triceratops_cgal_5660t.stl", false),
    ("dino_cgal_7828t.stl", false),
    ("bull_cgal_12396t.stl", true),
    ("camel_cgal_19536t.stl", true),
    ("panda_lowpoly_panda3d_1798t.stl", true),
];

pub fn model_path(name: &str) -> PathBuf {
    if name == "bear" {
        demo_path()
    } else {
        data(name)
    }
}

/// Loads a model scaled so its largest extent is 300 mm, repaired when asked.
pub fn load_300(name: &str, repair: bool) -> (Mesh, document::SourceModel) {
    load_300_with(name, repair)
}

/// Like [`load_300`], for any model in `tests/data` (open ones too, with `repair`).
pub fn load_300_with(name: &str, repair: bool) -> (Mesh, document::SourceModel) {
    let (m, mut s) =
        document::load_source(&model_path(name), Scaling::MaxExtent(300.0)).expect("load");
    s.repair = repair;
    let (m, _, _) = document::prepare_source(m, &s, &Tolerances::default()).expect("prepare");
    (m, s)
}

pub fn demo_300() -> Mesh {
    load_300("bear", false).0
}

/// Asserts `m` is a closed, oriented 2-manifold with positive volume and no
/// self-intersections (by our BVH scan and by manifold-rust's exact scan).
pub fn assert_solid(m: &Mesh, what: &str) {
    let rep = MeshReport::of(m, true, &Tolerances::default());
    assert!(
        rep.is_closed_manifold(),
        "{what}: not closed/oriented: {rep:?}"
    );
    assert!(
        rep.signed_volume_mm3 > 0.0,
        "{what}: volume {}",
        rep.signed_volume_mm3
    );
    assert_eq!(rep.self_intersecting_pairs, 0, "{what}: self-intersects");
    assert!(
        !screwsplit_core::boolean::has_self_intersections(m).expect("manifold import"),
        "{what}: manifold-rust finds self-intersections"
    );
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// A section through a limb of `m`: see [`limb_sections`]; the smallest.
pub fn find_limb_section(m: &Mesh) -> Section {
    limb_sections(m)[0]
}

/// Sections through limbs of `m`, smallest cross-section first: slices across the longest
/// axis that cross the model more than once, each region of at least 400 mm² whose piece
/// on the normal's side is under 30% of the volume.
pub fn limb_sections(m: &Mesh) -> Vec<Section> {
    let tol = Tolerances::default();
    let b = m.bbox();
    let size = b.size();
    let axes = [DVec3::X, DVec3::Y, DVec3::Z];
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| size[j].total_cmp(&size[i]));
    let mut found: Vec<(f64, Section)> = Vec::new();
    for &ax in &order {
        for k in 2..=18 {
            let t = k as f64 / 20.0;
            let c = b.min + size * t;
            for sign in [1.0, -1.0] {
                let n = axes[ax] * sign;
                let s = Section::new(c, n, 1.0).unwrap();
                let Ok(con) = contour::compute(m, &s, &tol) else {
                    continue;
                };
                if con.regions.len() < 2 {
                    continue;
                }
                for r in 0..con.regions.len() {
                    let area = con.regions[r].area_mm2;
                    if area < 400.0 {
                        continue;
                    }
                    let poly = screwsplit_core::pipeline::region_polygon(&con, r);
                    let Ok(ins) = screwsplit_core::center::inscribed_center(&poly, 1e-3) else {
                        continue;
                    };
                    let p = con.frame.to_3d(ins.point);
                    let sec = Section::new(p, n, 1.0).unwrap();
                    let Ok(pieces) = screwsplit_core::cut::exact_cut(m, &con, r) else {
                        continue;
                    };
                    let v1 = pieces.m1.signed_volume();
                    let v2 = pieces.m2.signed_volume();
                    if v1 <= 0.0 || v1 > 0.3 * (v1 + v2) {
                        continue;
                    }
                    found.push((area, sec));
                }
            }
        }
        if !found.is_empty() {
            break;
        }
    }
    assert!(!found.is_empty(), "no limb found");
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    found.into_iter().map(|(_, s)| s).collect()
}

/// An axis-aligned box from `lo` to `hi`, each face a grid of `n`×`n` quads, welded and
/// closed (outward normals).
pub fn grid_box(lo: DVec3, hi: DVec3, n: usize) -> Mesh {
    let mut m = Mesh::default();
    // (axis normal, sign)
    for axis in 0..3 {
        for side in [0.0f64, 1.0] {
            let u = (axis + 1) % 3;
            let v = (axis + 2) % 3;
            let base = m.positions.len() as u32;
            for j in 0..=n {
                for i in 0..=n {
                    let mut p = DVec3::ZERO;
                    p[axis] = if side > 0.5 { hi[axis] } else { lo[axis] };
                    p[u] = lo[u] + (hi[u] - lo[u]) * i as f64 / n as f64;
                    p[v] = lo[v] + (hi[v] - lo[v]) * j as f64 / n as f64;
                    m.positions.push(p);
                }
            }
            let id = |i: usize, j: usize| base + (j * (n + 1) + i) as u32;
            for j in 0..n {
                for i in 0..n {
                    let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                    // u × v = +axis: CCW seen from +axis; flip for the low side.
                    if side > 0.5 {
                        m.triangles.push([a, b, c]);
                        m.triangles.push([a, c, d]);
                    } else {
                        m.triangles.push([a, c, b]);
                        m.triangles.push([a, d, c]);
                    }
                }
            }
        }
    }
    m.weld_exact();
    m
}

/// A closed cylinder along z.
pub fn cylinder(r: f64, z0: f64, z1: f64, segments: usize) -> Mesh {
    screwsplit_core::thread::cylinder(r, z0, z1, 0.0, segments)
}

pub fn boolean(a: &Mesh, b: &Mesh, op: screwsplit_core::boolean::BoolOp) -> Mesh {
    use screwsplit_core::boolean::BooleanEngine;
    screwsplit_core::boolean::ManifoldEngine::default()
        .apply(a, b, op)
        .expect("boolean")
}
