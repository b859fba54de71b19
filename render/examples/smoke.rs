//! Temporary smoke test of the headless renderer.
use glam::DVec3;
use screwsplit_render::*;
fn main() {
    let gl = headless::HeadlessGl::new().unwrap();
    println!("device {}", gl.device);
    let mut r = Renderer::new(gl.gl.clone()).unwrap();
    let (m, _) = screwsplit_core::open::load_model("@demo", None, false).unwrap();
    let key = m.key();
    let rm = std::sync::Arc::new(RenderMesh::new(&m));
    let scene = Scene {
        meshes: vec![MeshItem {
            key,
            mesh: rm,
            model: glam::DMat4::IDENTITY,
            color: [86, 156, 214, 255],
            highlight: false,
        }],
        ..Default::default()
    };
    let view = View::frustum(
        glam::dcamera::rh::view::look_at_mat4(DVec3::new(0.0, 0.0, 600.0), DVec3::ZERO, DVec3::Y),
        -0.5,
        0.3,
        -0.4,
        0.45,
        (10.0, 5000.0),
    );
    let off = headless::Offscreen::new(&r, 320, 240);
    let px = off.draw(&mut r, &scene, &view, [38, 40, 46, 255]);
    let n = px.iter().filter(|p| p[2] > 120).count();
    println!("{} px, {} blue-ish, uploads {}", px.len(), n, r.uploads());
}
