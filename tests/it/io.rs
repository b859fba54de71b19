//! Mesh reading and writing: round trips, welding, and one clear error per kind of bad file.

use std::path::Path;

use screwsplit_core::mesh::io::{self, Format};
use screwsplit_core::mesh::report::MeshReport;
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::*;

fn err_of(bytes: &[u8], name: &str) -> String {
    io::load_bytes(bytes, Format::from_path(Path::new(name)), Path::new(name))
        .expect_err("must fail")
        .to_string()
}

#[test]
fn demo_loads_welded_and_closed() {
    let m = io::load(&demo_path()).unwrap();
    assert_eq!(m.triangles.len(), 27648);
    assert_eq!(m.positions.len(), 13826);
    let r = MeshReport::of(&m, true, &Tolerances::default());
    assert!(r.is_closed_manifold());
    assert_eq!(r.genus, Some(0));
    assert_eq!(r.components, 1);
    assert_eq!(r.self_intersecting_pairs, 0);
}

#[test]
fn stl_binary_ascii_obj_ply_round_trip() {
    let m = demo_300();
    let dir = crate::support::Scratch::dir("io");
    // Binary STL is f32: compare volumes, and topology exactly (welding restores it).
    let stl = dir.join("a.stl");
    io::save(&m, &stl).unwrap();
    let back = io::load(&stl).unwrap();
    assert_eq!(back.triangles.len(), m.triangles.len());
    assert_eq!(back.positions.len(), m.positions.len());
    assert!(rel(back.signed_volume(), m.signed_volume()) < 1e-5);
    // OBJ keeps f64 exactly.
    let obj = dir.join("a.obj");
    io::save(&m, &obj).unwrap();
    let back = io::load(&obj).unwrap();
    assert_eq!(back, m);
    // ASCII STL and PLY (ASCII and binary) written by hand.
    let mut ascii = String::from("solid t\n");
    let mut ply_a = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        m.positions.len(),
        m.triangles.len()
    );
    let mut ply_b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        m.positions.len(),
        m.triangles.len()
    )
    .into_bytes();
    for p in &m.positions {
        ply_a.push_str(&format!("{} {} {}\n", p.x, p.y, p.z));
        for c in [p.x, p.y, p.z] {
            ply_b.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    for t in 0..m.triangles.len() {
        let [a, b, c] = m.corners(t);
        ascii.push_str(&format!(
            "facet normal 0 0 0\n outer loop\n  vertex {} {} {}\n  vertex {} {} {}\n  vertex {} {} {}\n endloop\nendfacet\n",
            a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z
        ));
        let [i, j, k] = m.triangles[t];
        ply_a.push_str(&format!("3 {i} {j} {k}\n"));
        ply_b.push(3);
        for v in [i, j, k] {
            ply_b.extend_from_slice(&v.to_le_bytes());
        }
    }
    ascii.push_str("endsolid t\n");
    let back = io::load_bytes(ascii.as_bytes(), Some(Format::Stl), Path::new("a.stl")).unwrap();
    assert_eq!(
        back, m,
        "ASCII STL keeps full precision and welds back to the same mesh"
    );
    let back = io::load_bytes(ply_a.as_bytes(), Some(Format::Ply), Path::new("a.ply")).unwrap();
    assert_eq!(back, m);
    let back = io::load_bytes(&ply_b, None, Path::new("a.ply")).unwrap();
    assert_eq!(back.triangles.len(), m.triangles.len());
    assert!(rel(back.signed_volume(), m.signed_volume()) < 1e-5);
    // 3MF: a zip with one object per part.
    let threemf = dir.join("a.3mf");
    io::save(&m, &threemf).unwrap();
    let z = zip::ZipArchive::new(std::fs::File::open(&threemf).unwrap()).unwrap();
    assert!(z.file_names().any(|n| n == "3D/3dmodel.model"));
    let back = io::load(&threemf).unwrap();
    assert_eq!(back.triangles.len(), m.triangles.len());
    assert!(rel(back.signed_volume(), m.signed_volume()) < 1e-6);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn threemf_build_items_components_transforms_and_units() {
    use std::io::Write as _;
    // A unit tetrahedron in centimetres, used twice: once by a component moved 5 cm in x,
    // once as a build item moved 10 cm in y.
    let xml = r#"<?xml version="1.0" encoding="UTF-8"?>
<model unit="centimeter" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">
 <resources>
  <object id="1" type="model"><mesh>
   <vertices><vertex x="0" y="0" z="0"/><vertex x="1" y="0" z="0"/><vertex x="0" y="1" z="0"/><vertex x="0" y="0" z="1"/></vertices>
   <triangles><triangle v1="0" v2="2" v3="1"/><triangle v1="0" v2="1" v3="3"/><triangle v1="0" v2="3" v3="2"/><triangle v1="1" v2="2" v3="3"/></triangles>
  </mesh></object>
  <object id="2" type="model"><components><component objectid="1" transform="1 0 0 0 1 0 0 0 1 5 0 0"/></components></object>
 </resources>
 <build><item objectid="2"/><item objectid="1" transform="1 0 0 0 1 0 0 0 1 0 10 0"/></build>
</model>"#;
    let mut buf = Vec::new();
    {
        let mut z = zip::ZipWriter::new(std::io::Cursor::new(&mut buf));
        z.start_file("3D/3dmodel.model", zip::write::SimpleFileOptions::default())
            .unwrap();
        z.write_all(xml.as_bytes()).unwrap();
        z.finish().unwrap();
    }
    let m = io::load_bytes(&buf, None, Path::new("t.3mf")).unwrap();
    assert_eq!(m.triangles.len(), 8);
    // Each tetrahedron is 1/6 cm³ = 1000/6 mm³.
    assert!(rel(m.signed_volume(), 2.0 * 1000.0 / 6.0) < 1e-12);
    let b = m.bbox();
    assert_eq!((b.min.x, b.max.x), (0.0, 60.0));
    assert_eq!((b.min.y, b.max.y), (0.0, 110.0));
    // A zip that is not a 3MF says so.
    let e = io::load_bytes(b"PK\x03\x04 not really", None, Path::new("x.3mf"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a 3MF package"), "{e}");
}

#[test]
fn bad_files_get_one_line_errors() {
    let cases: Vec<(Vec<u8>, &str, &str)> = vec![
        (vec![], "a.stl", "empty"),
        (b"abc".to_vec(), "a.stl", "truncated"),
        ({
            let mut v = vec![0u8; 84];
            v[80] = 10;
            v.extend_from_slice(&[0u8; 50 * 3]);
            v
        }, "a.stl", "truncated"),
        (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n".to_vec(), "a.stl", "truncated"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n".to_vec(), "a.obj", "OBJ"),
        (b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(), "a.obj", "NaN"),
        (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n".to_vec(), "a.ply", "only 3 vertices"),
        (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0\n".to_vec(), "a.ply", "truncated"),
        (b"hello world, not a mesh".to_vec(), "a.txt", "unknown mesh format"),
    ];
    for (bytes, name, needle) in cases {
        let e = err_of(&bytes, name);
        assert!(
            e.contains(needle),
            "{name}: {e:?} should mention {needle:?}"
        );
        assert!(!e.contains('\n'), "one line: {e:?}");
    }
    // A NaN in a binary STL.
    let m = Mesh::new(
        vec![
            glam::DVec3::new(f64::NAN, 0.0, 0.0),
            glam::DVec3::X,
            glam::DVec3::Y,
        ],
        vec![[0, 1, 2]],
    );
    let mut buf = Vec::new();
    io::write_stl(&m, &mut buf).unwrap();
    assert!(err_of(&buf, "n.stl").contains("NaN"));
    // The reader welds as it parses, and names a bad corner as the soup's vertex
    // 3·face + corner, as the check after the other readers does: face 2, corner 1.
    for bad in [f64::NAN, f64::INFINITY] {
        let mut p: Vec<glam::DVec3> = (0..9).map(|i| glam::DVec3::splat(i as f64)).collect();
        p[7].y = bad;
        let soup = Mesh::new(p, vec![[0, 1, 2], [3, 4, 5], [6, 7, 8]]);
        let mut buf = Vec::new();
        io::write_stl(&soup, &mut buf).unwrap();
        let e = err_of(&buf, "n.stl");
        assert!(
            e.contains("vertex 7 has a NaN or infinite coordinate"),
            "{e}"
        );
    }
}

/// The binary STL reader welds as it parses: the same mesh as welding its triangle soup
/// (positions in first-seen order), in the file's order and in a shuffled one (where the
/// weld's memo of recent positions turns itself off); `-0.0` and `0.0` are one vertex.
#[test]
fn a_binary_stl_welds_as_it_parses_as_its_soup_welds() {
    let bear = io::load(&demo_path()).unwrap();
    let n = bear.triangles.len();
    let mut shuffled = bear.triangles.clone();
    let mut x = 0x2545_f491_4f6c_dd1du64;
    for i in (1..n).rev() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        shuffled.swap(i, (x % (i as u64 + 1)) as usize);
    }
    for triangles in [bear.triangles.clone(), shuffled] {
        let indexed = Mesh::new(bear.positions.clone(), triangles);
        let mut buf = Vec::new();
        io::write_stl(&indexed, &mut buf).unwrap();
        let loaded = io::load_bytes(&buf, Some(Format::Stl), Path::new("b.stl")).unwrap();
        // The soup as the file holds it (f32 corners), welded by one plain map.
        let mut ids: std::collections::HashMap<[u64; 3], u32> = Default::default();
        let mut want = Mesh::default();
        for t in 0..n {
            let tri = indexed.corners(t).map(|p| {
                let p = p.as_vec3().as_dvec3();
                *ids.entry(p.to_array().map(|c| (c + 0.0).to_bits()))
                    .or_insert_with(|| {
                        want.positions.push(p);
                        want.positions.len() as u32 - 1
                    })
            });
            want.triangles.push(tri);
        }
        assert_eq!(loaded.positions.len(), 13826);
        assert_eq!(loaded, want);
    }
    // A tetrahedron whose first corner is written as (0, 0, 0) and as (-0, 0, 0).
    let p = [
        glam::DVec3::ZERO,
        glam::DVec3::X,
        glam::DVec3::Y,
        glam::DVec3::Z,
        glam::DVec3::new(-0.0, 0.0, -0.0),
    ];
    let tet = Mesh::new(p.to_vec(), vec![[0, 2, 1], [4, 1, 3], [4, 3, 2], [1, 2, 3]]);
    let mut buf = Vec::new();
    io::write_stl(&tet, &mut buf).unwrap();
    let loaded = io::load_bytes(&buf, Some(Format::Stl), Path::new("t.stl")).unwrap();
    assert_eq!(loaded.positions.len(), 4);
    assert!(MeshReport::of(&loaded, true, &Tolerances::default()).is_closed_manifold());
}

#[test]
fn report_names_the_defects_of_the_broken_models() {
    let tol = Tolerances::default();
    let open = io::load(&data("elephant_with_holes_cgal_4463t.stl")).unwrap();
    let r = MeshReport::of(&open, true, &tol);
    assert_eq!(r.boundary_edges, 1353);
    assert_eq!(r.genus, None);
    let e = r.require_solid().unwrap_err().to_string();
    assert!(
        e.contains("open") && e.contains("1353 boundary edges"),
        "{e}"
    );
    for (f, at_least) in [
        ("bull_cgal_12396t.stl", 1),
        ("camel_cgal_19536t.stl", 5),
        ("panda_lowpoly_panda3d_1798t.stl", 10),
    ] {
        let m = io::load(&data(f)).unwrap();
        let r = MeshReport::of(&m, true, &tol);
        assert!(r.is_closed_manifold(), "{f}");
        assert!(
            r.self_intersecting_pairs >= at_least,
            "{f}: {}",
            r.self_intersecting_pairs
        );
    }
    // A flipped mesh is refused with the fix named.
    let mut m = demo_300();
    for t in &mut m.triangles {
        t.swap(1, 2);
    }
    let e = MeshReport::of(&m, false, &tol)
        .require_solid()
        .unwrap_err()
        .to_string();
    assert!(e.contains("inside out"), "{e}");
}

#[test]
fn obj_faces_read_by_position_whatever_their_texture_and_normal_indices() {
    // Normals and texture coordinates are ignored, even when their indices are out of
    // range or missing (tobj panics on some of those), and a form feed separates words as
    // any other whitespace.
    let text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nvt 0 0\n\
        f\x0c1/1/1 3/9/-7 2//1\nf 1 2 4\nf 1/1 4/-9 3\n\xc2\xa0f 2 3 4\n";
    let m = io::load_bytes(text, Some(Format::Obj), Path::new("t.obj")).unwrap();
    assert_eq!(m.positions.len(), 4);
    // The four faces, each once (orientation aside: the file's faces point inwards).
    let mut tris: Vec<[u32; 3]> = m
        .triangles
        .iter()
        .map(|t| {
            let mut t = *t;
            t.sort();
            t
        })
        .collect();
    tris.sort();
    assert_eq!(tris, vec![[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]);
    assert!(m.signed_volume() > 0.0);
    let r = MeshReport::of(&m, true, &Tolerances::default());
    assert!(r.is_closed_manifold(), "{r:?}");
}
