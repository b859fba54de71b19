//! dbg
use screwsplit_core::*;
use glam::DVec3;
fn main() {
    let tol = tolerance::Tolerances::default();
    let (m, _) = document::load_source(std::path::Path::new("assets/bear_teddy_cgal_27648t.obj"), document::Scaling::MaxExtent(300.0)).unwrap();
    let mut seed = 12345u64;
    let mut rnd = || { seed ^= seed << 13; seed ^= seed >> 7; seed ^= seed << 17; (seed % 1_000_000) as f64 / 1e6 };
    let mut fails = 0;
    for it in 0..3000 {
        let c = DVec3::new(-130.0 + 260.0*rnd(), -140.0 + 320.0*rnd(), -70.0+140.0*rnd());
        let n = DVec3::new(rnd()-0.5, rnd()-0.5, rnd()-0.5);
        let Ok(s) = contour::Section::new(c, n, 80.0) else { continue };
        let Ok(con) = contour::compute(&m, &s, &tol) else { continue };
        let Ok(r) = con.pick_region(&s) else { continue };
        let Ok(p) = cut::exact_cut(&m, &con, r) else { continue };
        for (nm, part) in [("m1", &p.m1), ("m2", &p.m2)] {
            let rep = mesh::report::MeshReport::of(part, false, &tol);
            if !rep.is_closed_manifold() {
                fails += 1;
                if fails <= 2 {
                println!("it {it} {nm} sec {:?} bad {:?} deg {}", s, rep.first_bad_edges, rep.degenerate_faces);
                for e in &rep.first_bad_edges { for v in e { let q = part.positions[*v as usize]; println!("  v{} {:?} h={:e}", v, q, con.frame.height(q)); } }
                let reg = &con.regions[r];
                println!("  region loops: outer {} holes {:?} nloops {}", reg.outer, reg.holes, con.loops.len());
                for (li, l) in con.loops.iter().enumerate() { println!("   loop {li} n={} area {:.2}", l.nodes.len(), l.area_mm2); }
                }
            }
        }
    }
    println!("fails {fails}");
}
