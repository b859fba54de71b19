//! Criterion benchmark of one threaded cut, stage by stage, on the demo bear (27.6k
//! triangles) and on the bear subdivided once (110k) and twice (442k triangles), and the
//! paper's stages beside ours (bounding volume, Boolean segmentation vs exact cut, swept
//! volume vs revolve check, live preview). Run: `cargo bench -p screwsplit-core`.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::path::PathBuf;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use glam::DVec3;
use screwsplit_core::boolean::ManifoldEngine;
use screwsplit_core::center;
use screwsplit_core::connector::{self, ConnectorSpec};
use screwsplit_core::contour::{self, Section};
use screwsplit_core::cut;
use screwsplit_core::document::{self, Scaling};
use screwsplit_core::pipeline::{self, CutParams};
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

fn models() -> Vec<(String, Mesh)> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/bear_teddy_cgal_27648t.obj");
    let (m, _) = document::load_source(&p, Scaling::MaxExtent(300.0)).expect("demo model");
    let mid = m.subdivided();
    let big = mid.subdivided();
    vec![
        (format!("bear-{}k", m.triangles.len() / 1000), m),
        (format!("bear-subdiv-{}k", mid.triangles.len() / 1000), mid),
        (format!("bear-subdiv-{}k", big.triangles.len() / 1000), big),
    ]
}

fn stages(c: &mut Criterion) {
    let tol = Tolerances::default();
    let section = Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).expect("section");
    let mut g = c.benchmark_group("cut");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_millis(500));
    for (name, m) in models() {
        let con = contour::compute(&m, &section, &tol).expect("contour");
        let region = con.pick_region(&section).expect("region");
        let poly = pipeline::region_polygon(&con, region);
        g.bench_with_input(BenchmarkId::new("contour", &name), &m, |b, m| {
            b.iter(|| contour::compute(m, &section, &tol).expect("contour"))
        });
        g.bench_with_input(
            BenchmarkId::new("center_inscribed", &name),
            &poly,
            |b, p| {
                b.iter(|| center::inscribed_center(p, tol.inscribed_precision_rel).expect("center"))
            },
        );
        g.bench_with_input(BenchmarkId::new("center_k3m", &name), &poly, |b, p| {
            b.iter(|| center::k3m_center(p, tol.k3m_resolution_px).expect("k3m"))
        });
        g.bench_with_input(BenchmarkId::new("segmentation", &name), &m, |b, m| {
            // contour + split + caps + flood: the whole exact segmentation stage.
            b.iter(|| {
                let con = contour::compute(m, &section, &tol).expect("contour");
                let r = con.pick_region(&section).expect("region");
                cut::exact_cut(m, &con, r).expect("cut")
            })
        });
        let pieces = cut::exact_cut(&m, &con, region).expect("cut");
        let ins = center::inscribed_center(&poly, tol.inscribed_precision_rel).expect("center");
        let o = con.frame.to_3d(ins.point);
        g.bench_with_input(BenchmarkId::new("connector", &name), &pieces, |b, p| {
            b.iter(|| {
                connector::build(
                    &p.m1,
                    &p.m2,
                    o,
                    section.normal,
                    ins.radius_mm,
                    &ConnectorSpec::default(),
                    &ManifoldEngine::default(),
                )
                .expect("connector")
            })
        });
        let params = CutParams::new(section);
        g.bench_with_input(BenchmarkId::new("full_threaded_cut", &name), &m, |b, m| {
            b.iter(|| pipeline::run_cut(m, &params, &tol, &ManifoldEngine::default()).expect("cut"))
        });
    }
    g.finish();
}

/// The paper's stages beside ours (the same stages as `screwsplit bench`), on the bear
/// and the bear subdivided once (110k triangles, the "100k model" of the targets).
fn paper_vs_ours(c: &mut Criterion) {
    use screwsplit_core::boolean::{BoolOp, BooleanEngine};
    use screwsplit_core::collision::{self, CollisionMethod, Motion};
    use screwsplit_core::paper;
    use screwsplit_core::sdf::SignedDistance;
    let tol = Tolerances::default();
    let section = Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).expect("section");
    let engine = ManifoldEngine::default();
    let mut g = c.benchmark_group("paper_vs_ours");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_millis(500));
    for (name, m) in models().into_iter().take(2) {
        let con = contour::compute(&m, &section, &tol).expect("contour");
        let region = con.pick_region(&section).expect("region");
        let poly = pipeline::region_polygon(&con, region);
        let ins = center::inscribed_center(&poly, tol.inscribed_precision_rel).expect("center");
        let o = con.frame.to_3d(ins.point);
        g.bench_with_input(
            BenchmarkId::new("bounding_volume_paper", &name),
            &m,
            |b, m| {
                b.iter(|| {
                    let sdf = SignedDistance::new(m);
                    let f = paper::voxel_field(&sdf, o, section.normal, paper::DEFAULT_RESOLUTION)
                        .expect("field");
                    paper::flood(&f).expect("flood")
                })
            },
        );
        let sdf = SignedDistance::new(&m);
        let f =
            paper::voxel_field(&sdf, o, section.normal, paper::DEFAULT_RESOLUTION).expect("field");
        let v = paper::flood(&f).expect("flood").mesh;
        g.bench_with_input(
            BenchmarkId::new("boolean_segmentation_paper", &name),
            &m,
            |b, m| {
                b.iter(|| {
                    (
                        engine.apply(m, &v, BoolOp::Intersection).expect("∩"),
                        engine.apply(m, &v, BoolOp::Difference).expect("−"),
                    )
                })
            },
        );
        g.bench_with_input(BenchmarkId::new("exact_cut_ours", &name), &m, |b, m| {
            b.iter(|| {
                let con = contour::compute(m, &section, &tol).expect("contour");
                let r = con.pick_region(&section).expect("region");
                cut::exact_cut(m, &con, r).expect("cut")
            })
        });
        let pieces = cut::exact_cut(&m, &con, region).expect("cut");
        let conn = connector::build(
            &pieces.m1,
            &pieces.m2,
            o,
            section.normal,
            ins.radius_mm,
            &ConnectorSpec::default(),
            &engine,
        )
        .expect("connector");
        let motion = Motion::of(&conn.report, section.normal);
        for (label, method) in [
            ("swept_collision_paper", CollisionMethod::Swept),
            ("revolve_check_ours", CollisionMethod::Revolve),
        ] {
            g.bench_with_input(BenchmarkId::new(label, &name), &pieces, |b, p| {
                b.iter(|| collision::check(&p.m1, &p.m2, &motion, method, &engine).expect("check"))
            });
        }
        let params = CutParams::new(section);
        g.bench_with_input(BenchmarkId::new("live_preview_ours", &name), &m, |b, m| {
            b.iter(|| pipeline::preview_cut(m, &params, &tol).expect("preview"))
        });
    }
    g.finish();
}

criterion_group!(benches, stages, paper_vs_ours);
criterion_main!(benches);
