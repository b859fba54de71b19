//! A part's mesh as the GPU draws it: three f32 corners per triangle with crease-aware
//! normals (smooth across gentle bends, sharp at cut edges), and a cache of them keyed by
//! mesh content and built off the front end's thread, so an unchanged part is never
//! rebuilt and a new one never stalls a frame.

use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex, PoisonError};

use glam::{DVec3, Vec3};

use screwsplit_core::mesh::{FaceRows, MeshKey};
use screwsplit_core::Mesh;

/// Faces meeting at more than this angle get a sharp edge, degrees.
pub const CREASE_DEG: f64 = 40.0;

/// Unindexed triangle corners and their normals, model coordinates (mm).
#[derive(Debug, Default)]
pub struct RenderMesh {
    /// Corner positions, three per triangle.
    pub positions: Vec<Vec3>,
    /// Corner normals, unit length.
    pub normals: Vec<Vec3>,
}

/// Bytes of render meshes a front end keeps beyond those of its current document.
pub const RENDER_CACHE_BYTES: usize = 256 << 20;

impl RenderMesh {
    /// Bytes its buffers hold.
    pub fn heap_bytes(&self) -> usize {
        (self.positions.len() + self.normals.len()) * std::mem::size_of::<Vec3>()
    }

    /// Builds the render data of `mesh` (any triangle soup; degenerate faces get any normal).
    pub fn new(mesh: &Mesh) -> RenderMesh {
        let nv = mesh.positions.len();
        let face_n: Vec<DVec3> = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                (b - a).cross(c - a)
            })
            .collect();
        let faces = FaceRows::new(&mesh.triangles, nv, |_| true);
        let cos_crease = CREASE_DEG.to_radians().cos();
        // Each face's unit normal once, not once per corner of every face around it.
        let unit: Vec<DVec3> = face_n.iter().map(|n| n.normalize_or_zero()).collect();
        let mut positions = Vec::with_capacity(mesh.triangles.len() * 3);
        let mut normals = Vec::with_capacity(mesh.triangles.len() * 3);
        for (f, t) in mesh.triangles.iter().enumerate() {
            let nf = unit[f];
            for &v in t {
                let mut n = DVec3::ZERO;
                for &g in faces.at(v) {
                    if unit[g as usize].dot(nf) >= cos_crease {
                        n += face_n[g as usize];
                    }
                }
                let n = if n.length_squared() > 0.0 {
                    n.normalize()
                } else {
                    nf
                };
                positions.push(mesh.positions[v as usize].as_vec3());
                normals.push(n.as_vec3());
            }
        }
        RenderMesh { positions, normals }
    }
}

type Waker = Box<dyn Fn() + Send + Sync>;

/// Render meshes by content key, built on a worker thread of their own: a front end asks
/// with [`RenderMeshes::want`] every frame and draws what is ready, so building the render
/// data of a large new part never stalls a frame.
pub struct RenderMeshes {
    ready: HashMap<MeshKey, Arc<RenderMesh>>,
    /// When each ready mesh was last asked for (a counter of `want` calls).
    last_wanted: HashMap<MeshKey, u64>,
    /// Keys of the front end's current document: never trimmed.
    live: HashSet<MeshKey>,
    clock: u64,
    asked: HashSet<MeshKey>,
    tx: Option<Sender<(MeshKey, Arc<Mesh>)>>,
    rx: Receiver<(MeshKey, Arc<RenderMesh>)>,
    built: Arc<AtomicU64>,
    waker: Arc<Mutex<Option<Waker>>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl Default for RenderMeshes {
    fn default() -> Self {
        RenderMeshes::new()
    }
}

impl RenderMeshes {
    /// An empty cache and its worker.
    pub fn new() -> RenderMeshes {
        let (tx, jobs) = mpsc::channel::<(MeshKey, Arc<Mesh>)>();
        let (done, rx) = mpsc::channel();
        let built = Arc::new(AtomicU64::new(0));
        let waker: Arc<Mutex<Option<Waker>>> = Arc::new(Mutex::new(None));
        let (b, w) = (built.clone(), waker.clone());
        let worker = std::thread::Builder::new()
            .name("screwsplit-render-meshes".into())
            .spawn(move || {
                for (key, mesh) in jobs {
                    // A panic here is a bug; the key still becomes ready (empty, drawing
                    // nothing) so nothing waits for it forever.
                    let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        RenderMesh::new(&mesh)
                    }));
                    let r = Arc::new(built.unwrap_or_default());
                    b.fetch_add(1, Ordering::Relaxed);
                    if done.send((key, r)).is_err() {
                        break;
                    }
                    if let Some(w) = w.lock().unwrap_or_else(PoisonError::into_inner).as_ref() {
                        w();
                    }
                }
            })
            .ok();
        RenderMeshes {
            ready: HashMap::new(),
            last_wanted: HashMap::new(),
            live: HashSet::new(),
            clock: 0,
            asked: HashSet::new(),
            tx: Some(tx),
            rx,
            built,
            waker,
            worker,
        }
    }

    /// Calls `wake` (on the worker) when a render mesh is ready: a UI repaints there.
    pub fn set_waker(&self, wake: impl Fn() + Send + Sync + 'static) {
        *self.waker.lock().unwrap_or_else(PoisonError::into_inner) = Some(Box::new(wake));
    }

    /// Takes the render meshes finished since the last call.
    pub fn poll(&mut self) {
        for (k, r) in self.rx.try_iter() {
            self.ready.insert(k, r);
        }
    }

    /// The render mesh of `mesh` (content key `key`) if it is ready; otherwise asks the
    /// worker to build it (once) and returns `None`.
    pub fn want(&mut self, key: MeshKey, mesh: &Arc<Mesh>) -> Option<Arc<RenderMesh>> {
        self.clock += 1;
        self.last_wanted.insert(key, self.clock);
        if let Some(r) = self.ready.get(&key) {
            return Some(r.clone());
        }
        if self.asked.insert(key) {
            if let Some(tx) = &self.tx {
                let _ = tx.send((key, mesh.clone()));
            }
        }
        None
    }

    /// The render mesh of `key`, if it is ready.
    pub fn cached(&self, key: MeshKey) -> Option<Arc<RenderMesh>> {
        self.ready.get(&key).cloned()
    }

    /// True when every key asked for is ready.
    pub fn all_ready(&self) -> bool {
        self.asked.iter().all(|k| self.ready.contains_key(k))
    }

    /// Blocks until every key asked for is ready (at most `timeout`); for tests and
    /// scripts.
    pub fn wait_ready(&mut self, timeout: std::time::Duration) -> bool {
        let end = std::time::Instant::now() + timeout;
        while !self.all_ready() {
            let left = end.saturating_duration_since(std::time::Instant::now());
            match self.rx.recv_timeout(left) {
                Ok((k, r)) => {
                    self.ready.insert(k, r);
                }
                Err(_) => return false,
            }
        }
        true
    }

    /// Marks the keys of the current document: [`RenderMeshes::trim`] keeps them.
    pub fn set_live(&mut self, keys: HashSet<MeshKey>) {
        self.live = keys;
    }

    /// Keeps every live render mesh, and of the others the most recently wanted ones up
    /// to `budget_bytes` (an undo or redo brings them back without a rebuild); drops the
    /// rest. Cheap when nothing is over budget: call it every frame.
    pub fn trim(&mut self, budget_bytes: usize) {
        let live = &self.live;
        let mut old: Vec<(u64, MeshKey, usize)> = self
            .ready
            .iter()
            .filter(|(k, _)| !live.contains(k))
            .map(|(k, r)| {
                let last = self.last_wanted.get(k).copied().unwrap_or(0);
                (last, *k, r.heap_bytes())
            })
            .collect();
        old.sort();
        let mut total: usize = old.iter().map(|o| o.2).sum();
        for (_, k, b) in old {
            if total <= budget_bytes {
                break;
            }
            self.ready.remove(&k);
            self.last_wanted.remove(&k);
            self.asked.remove(&k);
            total -= b;
        }
    }

    /// How many render meshes were built so far (for tests of the cache).
    pub fn built(&self) -> u64 {
        self.built.load(Ordering::Relaxed)
    }

    /// How many are ready now.
    pub fn len(&self) -> usize {
        self.ready.len()
    }

    /// True when none is ready.
    pub fn is_empty(&self) -> bool {
        self.ready.is_empty()
    }
}

impl Drop for RenderMeshes {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}
