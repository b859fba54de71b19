//! `screwsplit bench`'s frame after a rename: what a command that changes no geometry
//! costs before its result is on screen, now and on the path before the document host
//! (every part's mesh a new allocation, so every render mesh rebuilt, every input re-hashed
//! and every GPU mesh uploaded again), each part measured in the same run on an off-screen
//! GL context.

use std::sync::Arc;
use std::time::Instant;

use anyhow::{anyhow, Result};
use glam::{DMat4, DVec3};
use serde::Serialize;

use screwsplit_core::document::{Command, Evaluator, PartId, Project, Session, SourceModel};
use screwsplit_core::mesh::MeshKey;
use screwsplit_core::pipeline::CutParams;
use screwsplit_core::Mesh;
use screwsplit_render::headless::{HeadlessGl, Offscreen};
use screwsplit_render::{MeshItem, RenderMesh, Renderer, Scene, View};

/// The frame after a rename, by part, medians in ms.
#[derive(Clone, Debug, Serialize)]
pub struct RenameFrame {
    /// The model's triangles.
    pub triangles: usize,
    /// Leaf parts drawn.
    pub parts: usize,
    /// The rename applied (evaluation with every cut from the cache).
    pub apply_ms: f64,
    /// What each evaluation did before parts kept their `Arc` and their key: hash every
    /// cut's input mesh and copy every part into a new allocation.
    pub old_evaluation_extra_ms: f64,
    /// Building every part's render mesh again.
    pub rebuild_ms: f64,
    /// A frame that uploads every part's GPU mesh again.
    pub upload_frame_ms: f64,
    /// A frame from the GPU cache.
    pub cached_frame_ms: f64,
    /// Before: apply + the old evaluation's extra work + rebuild + upload frame.
    pub before_ms: f64,
    /// Now: apply + cached frame.
    pub after_ms: f64,
    /// The off-screen frame's size, pixels.
    pub frame_px: [u32; 2],
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

fn ms<T>(f: impl FnOnce() -> T) -> (f64, T) {
    let t = Instant::now();
    let v = f();
    (t.elapsed().as_secs_f64() * 1e3, v)
}

/// Measures the frame after a rename on `mesh` (closed, mm) cut at `section`, `runs`
/// times. Errors when there is no off-screen GL here.
pub fn rename_frame(
    mesh: Mesh,
    source: SourceModel,
    section: screwsplit_core::contour::Section,
    runs: usize,
) -> Result<RenameFrame> {
    let gl = HeadlessGl::new().map_err(|e| anyhow!(e))?;
    let mut renderer = Renderer::new(gl.gl.clone()).map_err(|e| anyhow!(e))?;
    let (w, h) = (1280u32, 720u32);
    let off = Offscreen::new(&renderer, w, h);
    let triangles = mesh.triangle_count();
    let mut s = Session::new(Project::new(source), mesh, Evaluator::default())?;
    s.apply(Command::AddCut {
        params: CutParams::new(section),
        target: None,
    })?;
    let leaves: Vec<(MeshKey, Arc<Mesh>)> = s
        .tree()
        .leaves()
        .into_iter()
        .map(|p| (p.key, p.mesh.clone()))
        .collect();
    let render: Vec<Arc<RenderMesh>> = leaves
        .iter()
        .map(|(_, m)| Arc::new(RenderMesh::new(m)))
        .collect();
    let scene_with = |salt: u8| Scene {
        meshes: leaves
            .iter()
            .zip(&render)
            .map(|((k, _), r)| {
                let mut key = *k;
                key.0[0] ^= salt;
                MeshItem {
                    key,
                    mesh: r.clone(),
                    model: DMat4::IDENTITY,
                    color: [86, 156, 214, 255],
                    highlight: false,
                }
            })
            .collect(),
        ..Scene::default()
    };
    let root = s.source().bbox();
    let view = View::look_at(
        root.center() + DVec3::new(0.0, 0.0, 2.5 * root.size().max_element()),
        root.center(),
        DVec3::Y,
        0.6,
        w as f64 / h as f64,
        (1.0, 10.0 * root.size().max_element()),
    );
    let cached = scene_with(0);
    off.draw(&mut renderer, &cached, &view, [38, 40, 46, 255]);
    let runs = runs.max(1);
    let (mut apply, mut rehash, mut rebuild, mut upload, mut frame) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..runs {
        let name = format!("bear-{i}");
        let (t, r) = ms(|| {
            s.apply(Command::RenamePart {
                part: PartId::Root,
                name,
            })
        });
        r?;
        apply.push(t);
        let inputs: Vec<Arc<Mesh>> = s
            .project()
            .cuts
            .iter()
            .filter_map(|c| s.tree().parts.get(&c.target).map(|p| p.mesh.clone()))
            .collect();
        rehash.push(
            ms(|| {
                let hashes: Vec<[u8; 32]> = inputs.iter().map(|m| m.content_hash()).collect();
                let copies: Vec<Arc<Mesh>> = leaves
                    .iter()
                    .map(|(_, m)| Arc::new((**m).clone()))
                    .collect();
                std::hint::black_box((hashes, copies));
            })
            .0,
        );
        rebuild.push(
            ms(|| {
                let built: Vec<RenderMesh> =
                    leaves.iter().map(|(_, m)| RenderMesh::new(m)).collect();
                std::hint::black_box(built);
            })
            .0,
        );
        let fresh = scene_with(1 + (i % 200) as u8);
        upload.push(ms(|| off.draw(&mut renderer, &fresh, &view, [38, 40, 46, 255])).0);
        frame.push(ms(|| off.draw(&mut renderer, &cached, &view, [38, 40, 46, 255])).0);
    }
    let (apply_ms, old_evaluation_extra_ms, rebuild_ms) =
        (median(apply), median(rehash), median(rebuild));
    let (upload_frame_ms, cached_frame_ms) = (median(upload), median(frame));
    Ok(RenameFrame {
        triangles,
        parts: leaves.len(),
        apply_ms,
        old_evaluation_extra_ms,
        rebuild_ms,
        upload_frame_ms,
        cached_frame_ms,
        before_ms: apply_ms + old_evaluation_extra_ms + rebuild_ms + upload_frame_ms,
        after_ms: apply_ms + cached_frame_ms,
        frame_px: [w, h],
    })
}
