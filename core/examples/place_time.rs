//! Temporary: placement timing, old (full contour) vs new.
use glam::DVec3;
use screwsplit_core::contour::{self, Section};
use screwsplit_core::mesh::bvh::Bvh;
use screwsplit_core::tolerance::Tolerances;
use std::time::Instant;
fn main() {
    let (m, src) = screwsplit_core::open::load_model("@demo", None, false).unwrap();
    let tol = Tolerances::default();
    let (mut m, _) = screwsplit_core::document::prepare_source(m, &src, &tol).unwrap();
    for level in 0..3 {
        if level > 0 {
            m = m.subdivided();
        }
        let t = Instant::now();
        let bvh = Bvh::build(&m);
        let tb = t.elapsed().as_secs_f64() * 1e3;
        let s = Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap();
        let f = s.frame();
        let origin = s.center_mm + f.u * 1000.0;
        let hit = bvh.ray_cast(&m, origin, -f.u, 0.0).unwrap().point;
        let t = Instant::now();
        let p = screwsplit_core::place::thinnest_section(&m, &bvh, hit, -f.u, &tol).unwrap();
        let tn = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let p2 = screwsplit_core::place::thinnest_section(&m, &bvh, hit, -f.u, &tol).unwrap();
        let tn2 = t.elapsed().as_secs_f64() * 1e3;
        // old: one full contour per direction (just time 184 contours)
        let t = Instant::now();
        for i in 0..184 {
            let n = DVec3::new((i as f64).cos(), (i as f64).sin(), 0.3).normalize();
            let _ = contour::compute(
                &m,
                &Section::new(p.section.center_mm, n, 0.0).unwrap(),
                &tol,
            );
        }
        let to = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let pv = screwsplit_core::pipeline::preview_cut(
            &m,
            &screwsplit_core::pipeline::CutParams::new(p.section),
            &tol,
        );
        let tp = t.elapsed().as_secs_f64() * 1e3;
        println!("{}k tris: bvh {tb:.1} ms, new place {tn:.1}/{tn2:.1} ms, 184 full contours {to:.1} ms, preview {tp:.1} ms ok={} same={}", m.triangles.len()/1000, pv.is_ok(), p == p2);
    }
}
