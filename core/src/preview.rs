//! Placement and live previews off the front end's thread: a worker that answers the latest
//! question and drops the ones overtaken by it.
//!
//! A front end asks two kinds of question, each in its own lane: *where does this ray put
//! a section* ([`PickJob`]: pick the part under a click or a VR aim ray, place the thinnest
//! section there and preview it) and *what would this section give* ([`PreviewJob`]: the
//! live preview while a section is dragged). Asking again in a lane replaces the question
//! waiting there, so a hand that moves every frame never queues work; the front end shows
//! the last answer that came back and never waits for one. BVHs are built here too, keyed
//! by content, once per mesh (and ahead of the first click by [`Previewer::warm`]).
//!
//! Architecture invariant: no front end builds a BVH or runs a contour on its own thread.

use std::collections::HashMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use glam::DVec3;

use crate::document::resolve_target;
use crate::error::{Error, Result};
use crate::geom::RigidMotion;
use crate::ids::PartId;
use crate::mesh::bvh::Bvh;
use crate::mesh::{Mesh, MeshKey};
use crate::pipeline::{self, CutParams, CutPreview, PreviewDetail};
use crate::place::{self, Placement};
use crate::tolerance::Tolerances;
use crate::tree::PartsTree;

/// A part a ray may hit, as it is drawn.
#[derive(Clone, Debug)]
pub struct PickPart {
    /// Its id.
    pub id: PartId,
    /// Its mesh (model coordinates, mm).
    pub mesh: Arc<Mesh>,
    /// The mesh's content key.
    pub key: MeshKey,
    /// Where it is drawn: world = motion(model).
    pub motion: RigidMotion,
}

/// What a ray is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PickIntent {
    /// Place a new section at the hit (and preview it).
    Place,
    /// Only say which part was hit (selection).
    Select,
}

/// Pick the nearest part along a ray and, for [`PickIntent::Place`], place and preview a
/// section there.
#[derive(Clone, Debug)]
pub struct PickJob {
    /// Ray origin, world mm.
    pub origin: DVec3,
    /// Ray direction, world (need not be unit).
    pub dir: DVec3,
    /// The parts the ray may hit.
    pub parts: Vec<PickPart>,
    /// What the hit is for.
    pub intent: PickIntent,
    /// The cut settings for a placed section (its section is replaced by the placement).
    pub template: CutParams,
    /// How closely the placed section's screwing is checked ([`PreviewDetail::Drag`] for
    /// a hover that follows a hand).
    pub detail: PreviewDetail,
}

/// The live preview of a section.
#[derive(Clone, Debug)]
pub struct PreviewJob {
    /// The tree the section applies to.
    pub tree: Arc<PartsTree>,
    /// The part it cuts, or `None` to find it ([`resolve_target`]).
    pub part: Option<PartId>,
    /// The section and connector.
    pub params: CutParams,
    /// How closely the screwing is checked: [`PreviewDetail::Drag`] while the section
    /// moves under a pointer, [`PreviewDetail::Full`] once it is let go.
    pub detail: PreviewDetail,
}

/// A previewed section.
#[derive(Clone, Debug)]
pub struct Previewed {
    /// The parameters previewed.
    pub params: CutParams,
    /// The part it cuts, or why none.
    pub part: std::result::Result<PartId, String>,
    /// The preview, or why the section is invalid (in words).
    pub preview: std::result::Result<CutPreview, String>,
}

/// Where a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// The part hit.
    pub part: PartId,
    /// The hit point in the part's model coordinates, mm.
    pub point_mm: DVec3,
    /// The ray direction in the part's model coordinates (unit).
    pub dir: DVec3,
    /// Distance along the (unit) world ray, mm.
    pub t_mm: f64,
}

/// The answer to a [`PickJob`].
#[derive(Clone, Debug)]
pub struct Picked {
    /// The job's sequence number.
    pub seq: u64,
    /// What the job was for.
    pub intent: PickIntent,
    /// The nearest hit, if the ray hit a part.
    pub hit: Option<RayHit>,
    /// For [`PickIntent::Place`] with a hit: the placement, or why none.
    pub placement: Option<std::result::Result<Placement, String>>,
    /// The placed section's preview.
    pub preview: Option<Previewed>,
    /// Milliseconds from the job's start to its answer (pick, placement and preview).
    pub ms: f64,
}

/// An answer of the worker.
#[derive(Clone, Debug)]
pub enum Answer {
    /// A pick (with its placement).
    Picked(Picked),
    /// A preview, with the sequence number of its job.
    Previewed(u64, Previewed),
    /// The job with this sequence number panicked (a bug); the words say so.
    Failed(u64, String),
}

#[derive(Default)]
struct Lanes {
    pick: Option<(u64, PickJob)>,
    preview: Option<(u64, PreviewJob)>,
    warm: Vec<(MeshKey, Arc<Mesh>)>,
    answers: Vec<Answer>,
    running: bool,
    next_seq: u64,
    stop: bool,
}

struct Shared {
    lanes: Mutex<Lanes>,
    wake_worker: Condvar,
    done: Condvar,
    waker: Mutex<Option<Box<dyn Fn() + Send + Sync>>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The worker and its lanes. Dropping it stops the worker.
pub struct Previewer {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Most BVHs the worker keeps (beyond those of the latest job's parts).
const BVH_CACHE: usize = 16;

impl Previewer {
    /// Starts a worker.
    pub fn spawn() -> Previewer {
        let shared = Arc::new(Shared {
            lanes: Mutex::new(Lanes::default()),
            wake_worker: Condvar::new(),
            done: Condvar::new(),
            waker: Mutex::new(None),
        });
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("screwsplit-preview".into())
            .spawn(move || run(s))
            .ok();
        Previewer { shared, thread }
    }

    /// Calls `wake` (on the worker) whenever an answer is ready.
    pub fn set_waker(&self, wake: impl Fn() + Send + Sync + 'static) {
        *lock(&self.shared.waker) = Some(Box::new(wake));
    }

    fn put(&self, f: impl FnOnce(&mut Lanes, u64)) -> u64 {
        let mut l = lock(&self.shared.lanes);
        l.next_seq += 1;
        let seq = l.next_seq;
        f(&mut l, seq);
        drop(l);
        self.shared.wake_worker.notify_all();
        seq
    }

    /// Asks where `job`'s ray goes, replacing a pick still waiting. Returns its sequence
    /// number (answers carry it).
    pub fn pick(&self, job: PickJob) -> u64 {
        self.put(|l, seq| l.pick = Some((seq, job)))
    }

    /// Asks for the preview of `job`, replacing a preview still waiting.
    pub fn preview(&self, job: PreviewJob) -> u64 {
        self.put(|l, seq| l.preview = Some((seq, job)))
    }

    /// Builds the BVHs of `parts` when there is nothing else to do.
    pub fn warm(&self, parts: Vec<(MeshKey, Arc<Mesh>)>) {
        self.put(|l, _| l.warm = parts);
    }

    /// The answers that came back since the last call, oldest first.
    pub fn poll(&self) -> Vec<Answer> {
        std::mem::take(&mut lock(&self.shared.lanes).answers)
    }

    /// True while a pick or preview is waiting or running.
    pub fn busy(&self) -> bool {
        let l = lock(&self.shared.lanes);
        l.running || l.pick.is_some() || l.preview.is_some()
    }

    /// Blocks until no pick or preview waits or runs (at most `timeout`); true when idle.
    /// For tests and scripts.
    pub fn wait_idle(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        let mut l = lock(&self.shared.lanes);
        while l.running || l.pick.is_some() || l.preview.is_some() {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            l = self
                .shared
                .done
                .wait_timeout(l, left)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        true
    }
}

impl Drop for Previewer {
    fn drop(&mut self) {
        lock(&self.shared.lanes).stop = true;
        self.shared.wake_worker.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

enum Work {
    Pick(u64, PickJob),
    Preview(u64, PreviewJob),
    Warm(Vec<(MeshKey, Arc<Mesh>)>),
}

fn run(shared: Arc<Shared>) {
    let mut bvhs: HashMap<MeshKey, (Arc<Bvh>, u64)> = HashMap::new();
    let mut clock = 0u64;
    let tol = Tolerances::default();
    loop {
        let work = {
            let mut l = lock(&shared.lanes);
            loop {
                if l.stop {
                    return;
                }
                // `running` is set in the same critical section that takes the work, so
                // `busy` never sees a moment with neither.
                if let Some((seq, job)) = l.pick.take() {
                    l.running = true;
                    break Work::Pick(seq, job);
                }
                if let Some((seq, job)) = l.preview.take() {
                    l.running = true;
                    break Work::Preview(seq, job);
                }
                if !l.warm.is_empty() {
                    l.running = true;
                    break Work::Warm(std::mem::take(&mut l.warm));
                }
                l = shared
                    .wake_worker
                    .wait(l)
                    .unwrap_or_else(PoisonError::into_inner);
            }
        };
        clock += 1;
        let mut bvh_of = |key: MeshKey, mesh: &Mesh| -> Arc<Bvh> {
            let e = bvhs
                .entry(key)
                .or_insert_with(|| (Arc::new(Bvh::build(mesh)), clock));
            e.1 = clock;
            e.0.clone()
        };
        let seq = match &work {
            Work::Pick(seq, _) | Work::Preview(seq, _) => *seq,
            Work::Warm(_) => 0,
        };
        // A panic in the geometry is a bug; it must not kill the worker (the front end
        // would wait forever), so it becomes an answer that says so.
        let answer = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match work {
            Work::Pick(seq, job) => Some(Answer::Picked(pick(seq, &job, &mut bvh_of, &tol))),
            Work::Preview(seq, job) => Some(Answer::Previewed(seq, preview(&job, &tol))),
            Work::Warm(parts) => {
                for (k, m) in parts {
                    bvh_of(k, &m);
                }
                None
            }
        }))
        .unwrap_or_else(|p| {
            let why = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Some(Answer::Failed(
                seq,
                format!("internal error while previewing ({why}); move the section a little"),
            ))
        });
        // Keep the BVHs used most recently, and all of this job's.
        if bvhs.len() > BVH_CACHE {
            let mut ages: Vec<(u64, MeshKey)> = bvhs
                .iter()
                .filter(|(_, v)| v.1 < clock)
                .map(|(k, v)| (v.1, *k))
                .collect();
            ages.sort();
            let excess = bvhs.len() - BVH_CACHE;
            for (_, k) in ages.iter().take(excess) {
                bvhs.remove(k);
            }
        }
        let mut l = lock(&shared.lanes);
        l.running = false;
        if let Some(a) = answer {
            l.answers.push(a);
        }
        drop(l);
        shared.done.notify_all();
        if let Some(w) = lock(&shared.waker).as_ref() {
            w();
        }
    }
}

/// The nearest hit of a world ray over `parts`.
pub fn nearest_hit(
    origin: DVec3,
    dir: DVec3,
    parts: &[PickPart],
    mut bvh_of: impl FnMut(MeshKey, &Mesh) -> Arc<Bvh>,
) -> Option<RayHit> {
    let d = dir.normalize_or_zero();
    if d == DVec3::ZERO {
        return None;
    }
    let mut best: Option<RayHit> = None;
    for p in parts {
        let lo = p.motion.invert(origin);
        let ld = p.motion.invert_dir(d);
        let bvh = bvh_of(p.key, &p.mesh);
        if let Some(h) = bvh.ray_cast(&p.mesh, lo, ld, 0.0) {
            if best.is_none_or(|b| h.t_mm < b.t_mm) {
                best = Some(RayHit {
                    part: p.id,
                    point_mm: h.point,
                    dir: ld,
                    t_mm: h.t_mm,
                });
            }
        }
    }
    best
}

fn pick(
    seq: u64,
    job: &PickJob,
    bvh_of: &mut impl FnMut(MeshKey, &Mesh) -> Arc<Bvh>,
    tol: &Tolerances,
) -> Picked {
    let t0 = Instant::now();
    let hit = nearest_hit(job.origin, job.dir, &job.parts, &mut *bvh_of);
    let (placement, preview) = match (job.intent, hit) {
        (PickIntent::Place, Some(h)) => {
            let Some(p) = job.parts.iter().find(|p| p.id == h.part) else {
                return Picked {
                    seq,
                    intent: job.intent,
                    hit,
                    placement: None,
                    preview: None,
                    ms: 0.0,
                };
            };
            let bvh = bvh_of(p.key, &p.mesh);
            match place::thinnest_section(&p.mesh, &bvh, h.point_mm, h.dir, tol) {
                Ok(pl) => {
                    let params = CutParams {
                        section: pl.section,
                        ..job.template
                    };
                    let pv = preview_on(&p.mesh, h.part, &params, tol, job.detail);
                    (Some(Ok(pl)), Some(pv))
                }
                Err(e) => (Some(Err(e.to_string())), None),
            }
        }
        _ => (None, None),
    };
    Picked {
        seq,
        intent: job.intent,
        hit,
        placement,
        preview,
        ms: t0.elapsed().as_secs_f64() * 1e3,
    }
}

fn preview_on(
    mesh: &Mesh,
    part: PartId,
    params: &CutParams,
    tol: &Tolerances,
    detail: PreviewDetail,
) -> Previewed {
    let preview = pipeline::preview_cut_at(mesh, params, tol, detail).map_err(|e| e.to_string());
    Previewed {
        params: *params,
        part: Ok(part),
        preview,
    }
}

/// The preview of `job` (what the worker runs; also callable directly, on any thread).
pub fn preview(job: &PreviewJob, tol: &Tolerances) -> Previewed {
    let part: Result<PartId> = match job.part {
        Some(p) => Ok(p),
        None => resolve_target(&job.tree, &job.params.section, tol),
    };
    let part = match part {
        Ok(p) => p,
        Err(e) => {
            return Previewed {
                params: job.params,
                part: Err(e.to_string()),
                preview: Err(e.to_string()),
            }
        }
    };
    match job.tree.parts.get(&part) {
        Some(p) => preview_on(&p.mesh, part, &job.params, tol, job.detail),
        None => {
            let why = Error::Project(format!("part {part} is gone")).to_string();
            Previewed {
                params: job.params,
                part: Err(why.clone()),
                preview: Err(why),
            }
        }
    }
}
