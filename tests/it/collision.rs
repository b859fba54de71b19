//! Screwing collision: constructed cases with known answers, both checks.

use glam::DVec3;
use screwsplit_core::boolean::{BoolOp, ManifoldEngine};
use screwsplit_core::collision::{self, CollisionMethod, CollisionSettings, Motion};
use screwsplit_core::contour::{self, Section};
use screwsplit_core::cut::exact_cut;
use screwsplit_core::thread::Handedness;
use screwsplit_core::tolerance::Tolerances;
use screwsplit_core::Mesh;

use crate::support::*;

/// A body slab (z 60..80) with a leg of radius 6 hanging to z = 10, an optional foot
/// (x 0..20, y ±5, z 10..18) and an optional wall hanging from the body at x
/// `-wall_x - 4 .. -wall_x`, y ±30, z 0..60.
pub fn leg_model(foot: bool, wall_x: Option<f64>) -> Mesh {
    leg_model_with(foot, wall_x, false)
}

/// With `hook`: instead of a wall, a post out of reach (x −34..−30, z 6..61) carrying a
/// bar (x −34..−12, z 6..8) and a plate (x −16..−12, z 6..14), all y ±30.
fn leg_model_with(foot: bool, wall_x: Option<f64>, hook: bool) -> Mesh {
    let mut m = grid_box(
        DVec3::new(-40.0, -40.0, 60.0),
        DVec3::new(40.0, 40.0, 80.0),
        1,
    );
    let leg = cylinder(6.0, 10.0, 61.0, 64);
    m = boolean(&m, &leg, BoolOp::Union);
    if foot {
        let f = grid_box(DVec3::new(0.0, -5.0, 10.0), DVec3::new(20.0, 5.0, 18.0), 1);
        m = boolean(&m, &f, BoolOp::Union);
    }
    if let Some(x) = wall_x {
        let w = grid_box(
            DVec3::new(-x - 4.0, -30.0, 0.0),
            DVec3::new(-x, 30.0, 61.0),
            1,
        );
        m = boolean(&m, &w, BoolOp::Union);
    }
    if hook {
        for (lo, hi) in [
            (DVec3::new(-34.0, -30.0, 6.0), DVec3::new(-30.0, 30.0, 61.0)),
            (DVec3::new(-34.0, -30.0, 6.0), DVec3::new(-12.0, 30.0, 8.0)),
            (DVec3::new(-16.0, -30.0, 6.0), DVec3::new(-12.0, 30.0, 14.0)),
        ] {
            m = boolean(&m, &grid_box(lo, hi, 1), BoolOp::Union);
        }
    }
    m
}

/// The leg cut at z = 40 (normal −z, toward the leg): M1, M2 and the motion with
/// `travel` mm of a 1.5 mm right-hand thread.
pub fn split_leg(m: &Mesh, travel: f64) -> (Mesh, Mesh, Motion) {
    let s = Section::new(DVec3::new(0.0, 0.0, 40.0), -DVec3::Z, 8.0).unwrap();
    let c = contour::compute(m, &s, &Tolerances::default()).unwrap();
    let r = c.pick_region(&s).unwrap();
    let p = exact_cut(m, &c, r).unwrap();
    let motion = Motion {
        origin_mm: s.center_mm,
        axis: s.normal,
        pitch_mm: 1.5,
        travel_mm: travel,
        rotates: true,
        handedness: Handedness::Right,
    };
    (p.m1, p.m2, motion)
}

/// Volume of the hook inside the swept foot. With 6 mm of travel at 1.5 mm pitch every
/// height z ∈ [6, 14] is swept by the foot for at least 2 mm of travel (more than a
/// turn), so there the swept set is the full disc the foot's far corner draws (radius
/// √(20² + 5²)). I is the plate's band 12 ≤ −x ≤ 16 of that disc over z 6..14, plus the
/// bar's segment −x ≥ 16 over z 6..8.
fn analytic_l_volume() -> f64 {
    let r: f64 = (20.0f64 * 20.0 + 5.0 * 5.0).sqrt();
    let seg = |a: f64| r * r * (a / r).acos() - a * (r * r - a * a).sqrt();
    (seg(12.0) - seg(16.0)) * 8.0 + seg(16.0) * 2.0
}

fn run(m1: &Mesh, m2: &Mesh, motion: &Motion, method: CollisionMethod) -> collision::Collision {
    let s = CollisionSettings {
        swept_resolution: 96,
        ..Default::default()
    };
    collision::check_with(m1, m2, motion, method, &s, &ManifoldEngine::default()).expect("check")
}

#[test]
fn straight_leg_next_to_a_wall_never_collides() {
    let m = leg_model(false, Some(12.0));
    let (m1, m2, motion) = split_leg(&m, 12.0);
    for method in [CollisionMethod::Revolve, CollisionMethod::Swept] {
        let c = run(&m1, &m2, &motion, method);
        assert!(!c.report.collides, "{method:?}: {:?}", c.report.volume_mm3);
        assert_eq!(c.report.volume_mm3, 0.0);
        assert!(c.report.points_mm.is_empty());
        assert!((c.report.turns - 8.0).abs() < 1e-12);
    }
}

#[test]
fn l_leg_next_to_a_wall_collides_with_the_analytic_volume() {
    let m = leg_model_with(true, None, true);
    let (m1, m2, motion) = split_leg(&m, 6.0);
    let want = analytic_l_volume();
    for method in [CollisionMethod::Revolve, CollisionMethod::Swept] {
        let c = run(&m1, &m2, &motion, method);
        let got = c.report.volume_mm3;
        eprintln!("{method:?}: {got} vs {want} ({} ms)", c.report.ms);
        assert!(c.report.collides, "{method:?}");
        assert!(
            rel(got, want) < 0.05,
            "{method:?}: {got} vs analytic {want}"
        );
        assert!(!c.report.points_mm.is_empty());
        // Every point of I lies in the hook, within the foot's reach.
        for p in &c.report.points_mm {
            assert!(p.x <= -12.0 + 0.3, "{method:?}: {p}");
            assert!(p.z <= 14.5 && p.z >= 5.5, "{method:?}: {p}");
            assert!(
                DVec3::new(p.x, p.y, 0.0).length() <= 20.62 + 0.5,
                "{method:?}: {p}"
            );
        }
    }
}

#[test]
fn foot_clearing_a_wall_by_one_mm_does_not_collide() {
    let reach = (20.0f64 * 20.0 + 5.0 * 5.0).sqrt();
    let m = leg_model(true, Some(reach + 1.0));
    let (m1, m2, motion) = split_leg(&m, 6.0);
    for method in [CollisionMethod::Revolve, CollisionMethod::Swept] {
        let c = run(&m1, &m2, &motion, method);
        assert!(
            !c.report.collides,
            "{method:?}: {} mm³",
            c.report.volume_mm3
        );
    }
    // And 1 mm inside the reach it does.
    let m = leg_model(true, Some(reach - 1.0));
    let (m1, m2, motion) = split_leg(&m, 6.0);
    let c = run(&m1, &m2, &motion, CollisionMethod::Revolve);
    assert!(c.report.collides);
}

#[test]
fn optimizer_frees_the_l_leg_within_the_step_limit_by_the_papers_formula() {
    use screwsplit_core::optimize::{self, OptimizeSettings};
    use screwsplit_core::pipeline::CutParams;
    use screwsplit_core::progress::Progress;
    let m = leg_model_with(true, None, true);
    let tol = Tolerances::default();
    let mut p = CutParams::new(Section::new(DVec3::new(0.0, 0.0, 40.0), -DVec3::Z, 8.0).unwrap());
    p.connector.pitch_mm = Some(1.5);
    p.connector.length_mm = Some(6.0);
    let settings = OptimizeSettings::default();
    let first = optimize::evaluate(&m, &p, p.section, &tol).unwrap();
    assert!(first.collision.collides);
    let o = optimize::optimize(&m, &p, &tol, &settings, &Progress::new()).unwrap();
    eprintln!(
        "found by {:?} after {} steps, {} searched: {:?}",
        o.found_by,
        o.steps.len(),
        o.searched,
        o.section
    );
    assert!(o.collision_free, "{o:?}");
    assert!(o.steps.len() <= settings.max_steps);
    assert!(
        !o.steps.is_empty(),
        "a colliding section takes at least one step"
    );
    // The section handed back really is collision-free.
    let again = optimize::evaluate(&m, &p, o.section, &tol).unwrap();
    assert!(!again.collision.collides);
    // Each step follows the paper: γ = ∠(O→p_c, O→p_f), v = O→p_c − O→p_f, and p_c, p_f
    // are the nearest and farthest points of I from the line through O along n.
    for s in &o.steps {
        let ev = optimize::evaluate(&m, &p, s.section, &tol).unwrap();
        let dist = |q: DVec3| {
            let d = q - s.center_mm;
            (d - s.normal * d.dot(s.normal)).length()
        };
        for q in &ev.collision.points_mm {
            assert!(dist(*q) >= dist(s.p_c_mm) - 1e-9 && dist(*q) <= dist(s.p_f_mm) + 1e-9);
        }
        let a = s.p_c_mm - s.center_mm;
        let b = s.p_f_mm - s.center_mm;
        let gamma = (a.dot(b) / (a.length() * b.length()))
            .clamp(-1.0, 1.0)
            .acos();
        assert!(
            (s.gamma_rad - gamma).abs() < 1e-9,
            "{} vs {gamma}",
            s.gamma_rad
        );
        assert!((s.v - (a - b)).length() < 1e-9);
        let axis = s.normal.cross(a - b).normalize();
        assert!((s.axis - axis).length() < 1e-9);
        assert!((s.section.center_mm - ev.section.center_mm).length() < 1e-9);
    }
    // Consecutive steps: the next section is the previous one turned by γ about the axis.
    for w in o.steps.windows(2) {
        let turned = glam::DQuat::from_axis_angle(w[0].axis, w[0].gamma_rad) * w[0].normal;
        assert!((turned - w[1].normal).length() < 1e-9);
    }
}

/// The demo bear cut at `s`: M1, M2 and the motion of the default bolt there.
fn demo_split(m: &Mesh, s: Section) -> (Mesh, Mesh, Motion) {
    use screwsplit_core::boolean::ManifoldEngine;
    use screwsplit_core::pipeline::{run_cut, CutParams};
    let mut p = CutParams::new(s);
    p.collision = CollisionMethod::Off;
    let out = run_cut(m, &p, &Tolerances::default(), &ManifoldEngine::default()).unwrap();
    let motion = Motion::of(&out.info.connector, out.info.normal);
    let [m1, m2] = out.split;
    (m1, m2, motion)
}

#[test]
fn demo_arm_and_head_screw_out_freely_and_the_belly_front_collides() {
    let m = demo_300();
    for s in [
        Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap(),
        Section::new(DVec3::new(0.0, 75.0, 0.0), DVec3::Y, 60.0).unwrap(),
    ] {
        let (m1, m2, motion) = demo_split(&m, s);
        for method in [CollisionMethod::Revolve, CollisionMethod::Swept] {
            let c = run(&m1, &m2, &motion, method);
            assert!(
                !c.report.collides,
                "{method:?} at {s:?}: {} mm³",
                c.report.volume_mm3
            );
        }
    }
    // The belly front with both legs, turned about the belly's normal, sweeps the arms.
    let s = Section::new(DVec3::new(45.0, -100.0, 25.0), DVec3::Z, 30.0).unwrap();
    let (m1, m2, motion) = demo_split(&m, s);
    let revolve = run(&m1, &m2, &motion, CollisionMethod::Revolve);
    let swept = run(&m1, &m2, &motion, CollisionMethod::Swept);
    assert!(revolve.report.collides && swept.report.collides);
    // Two independent computations of the same helical sweep (lines vs. a sampled field
    // on 96 voxels; measured 11 969 and 10 343 mm³) agree.
    let (a, b) = (revolve.report.volume_mm3, swept.report.volume_mm3);
    assert!(rel(a, b) < 0.25, "revolve {a} mm³, swept {b} mm³");
    let fc = revolve.report.first_contact_mm.expect("first contact");
    assert!(fc > 0.0 && fc < motion.travel_mm, "{fc}");
    // Ground truth by brute force: each reported point of I is inside M1 moved by some
    // travel s ∈ [0, L] (sampled every 0.01 mm).
    let sdf = screwsplit_core::sdf::SignedDistance::new(&m1);
    let pts: Vec<DVec3> = revolve
        .report
        .points_mm
        .iter()
        .step_by(6)
        .copied()
        .collect();
    let inside = pts
        .iter()
        .filter(|q| {
            let n = (motion.travel_mm / 0.01) as usize;
            (0..=n).any(|i| {
                let (rot, tr) = motion.at(motion.travel_mm * i as f64 / n as f64);
                sdf.distance(rot.transpose() * (**q - tr)) < 0.5
            })
        })
        .count();
    assert!(
        inside * 10 >= pts.len() * 9,
        "{inside} of {} points in the sweep",
        pts.len()
    );
    // Its points lie in M2, off the cut plane on M1's side.
    let m2_bvh = screwsplit_core::mesh::bvh::Bvh::build(&m2);
    for p in &revolve.report.points_mm {
        assert!((*p - motion.origin_mm).dot(motion.axis) > 0.0);
        assert!(m2_bvh.contains(&m2, *p), "{p}");
    }
}

/// The screw motion followed turn by turn: a block beside the axis screws up into a slab
/// that covers every angle, so it first touches when its top reaches the slab, whatever
/// angle it has turned to (to one angle step of the travel, pitch / angles), and then
/// sweeps the whole annulus of its radii through the slab's thickness.
#[test]
fn a_block_screwing_up_into_a_slab_touches_when_its_top_reaches_it() {
    use std::f64::consts::PI;
    let block = grid_box(DVec3::new(20.0, -5.0, 0.0), DVec3::new(30.0, 5.0, 10.0), 4);
    let slab = grid_box(
        DVec3::new(-50.0, -50.0, 15.0),
        DVec3::new(50.0, 50.0, 20.0),
        4,
    );
    let pitch = 2.0;
    let motion = Motion::new(
        screwsplit_core::connector::ConnectorKind::Bolt,
        pitch,
        12.0,
        Handedness::Right,
        DVec3::ZERO,
        DVec3::Z,
    );
    let s = CollisionSettings::default();
    let c = run(&block, &slab, &motion, CollisionMethod::Revolve).report;
    assert!(c.collides);
    let first = c.first_contact_mm.expect("a contact");
    let step = pitch / s.angles as f64;
    assert!(
        first > 5.0 && first <= 5.0 + step + 1e-9,
        "first contact at {first} mm of travel, not within one step ({step} mm) above 5 mm"
    );
    let r_out = (30.0f64 * 30.0 + 5.0 * 5.0).sqrt();
    let analytic = PI * (r_out * r_out - 20.0 * 20.0) * 5.0;
    assert!(
        rel(c.volume_mm3, analytic) < 0.03,
        "{} vs {analytic} mm³",
        c.volume_mm3
    );
}

/// The revolve scene made before the motion is known (as the live preview makes it, beside
/// the connector's sizing) gives exactly the verdict of the one-call check, and refuses a
/// motion about another axis.
#[test]
fn a_revolve_scene_made_before_the_motion_gives_the_checks_own_verdict() {
    let m = demo_300();
    // The belly front collides; the arm does not.
    for s in [
        Section::new(DVec3::new(45.0, -100.0, 25.0), DVec3::Z, 30.0).unwrap(),
        Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap(),
    ] {
        let (m1, m2, motion) = demo_split(&m, s);
        let direct = collision::check(
            &m1,
            &m2,
            &motion,
            CollisionMethod::Revolve,
            &ManifoldEngine::default(),
        )
        .unwrap();
        let scene = collision::RevolveScene::new(
            &m1,
            &m2,
            motion.origin_mm,
            motion.axis,
            &CollisionSettings::default(),
        );
        let c = scene.check(&motion).unwrap();
        assert_eq!(c.report.collides, direct.report.collides, "{s:?}");
        assert_eq!(c.report.volume_mm3, direct.report.volume_mm3, "{s:?}");
        assert_eq!(c.report.points_mm, direct.report.points_mm, "{s:?}");
        assert_eq!(c.report.first_contact_mm, direct.report.first_contact_mm);
        let mut other = motion;
        other.axis = (motion.axis + DVec3::new(0.0, 0.1, 0.0)).normalize();
        let e = scene.check(&other).unwrap_err().to_string();
        assert!(e.contains("another axis"), "{e}");
    }
}

/// The live preview while a section is dragged checks the screwing on a quarter of the
/// lines. On the demo's arm, head and belly front it gives the full check's verdict; the
/// collision volume it sees is the full one's within a third.
#[test]
fn the_drag_preview_gives_the_verdicts_of_the_full_one() {
    use screwsplit_core::pipeline::{preview_cut_at, CutParams, PreviewDetail};
    let m = demo_300();
    let tol = Tolerances::default();
    for (s, collides) in [
        (
            Section::new(DVec3::new(85.0, 45.0, 5.0), DVec3::X, 20.0).unwrap(),
            false,
        ),
        (
            Section::new(DVec3::new(0.0, 75.0, 0.0), DVec3::Y, 60.0).unwrap(),
            false,
        ),
        (
            Section::new(DVec3::new(45.0, -100.0, 25.0), DVec3::Z, 30.0).unwrap(),
            true,
        ),
    ] {
        let p = CutParams::new(s);
        let full = preview_cut_at(&m, &p, &tol, PreviewDetail::Full).unwrap();
        let drag = preview_cut_at(&m, &p, &tol, PreviewDetail::Drag).unwrap();
        assert_eq!(
            (full.detail, drag.detail),
            (PreviewDetail::Full, PreviewDetail::Drag)
        );
        let (a, b) = (full.collision.unwrap(), drag.collision.unwrap());
        assert_eq!((a.collides, b.collides), (collides, collides), "{s:?}");
        if collides {
            assert!(
                rel(b.volume_mm3, a.volume_mm3) < 0.34,
                "{} vs {}",
                b.volume_mm3,
                a.volume_mm3
            );
        }
    }
}
