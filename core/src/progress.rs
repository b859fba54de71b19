//! Progress and cancellation of long computations (an evaluation of many cuts), shared
//! between the thread that computes and the UI thread that shows a bar and a Cancel button.

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

use crate::{Error, Result};

/// Stages of one cut, in order; [`Progress::fraction`] counts them.
pub const STAGES_PER_CUT: u32 = 4;

/// Shared progress of an evaluation. All methods take `&self`: one thread reports, any
/// thread reads or cancels.
///
/// Invariant: `done <= total` once `begin` has been called.
#[derive(Debug, Default)]
pub struct Progress {
    cancelled: AtomicBool,
    done: AtomicU32,
    total: AtomicU32,
}

impl Progress {
    /// A fresh, not cancelled progress.
    pub fn new() -> Progress {
        Progress::default()
    }
    /// Asks the computation to stop at its next check; it then returns [`Error::Cancelled`].
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }
    /// True once [`Progress::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Relaxed)
    }
    /// Starts counting `total` steps.
    pub fn begin(&self, total: u32) {
        self.done.store(0, Ordering::Relaxed);
        self.total.store(total, Ordering::Relaxed);
    }
    /// Adds `n` finished steps.
    pub fn advance(&self, n: u32) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }
    /// Finished fraction in [0, 1] (0 before `begin`).
    pub fn fraction(&self) -> f32 {
        let t = self.total.load(Ordering::Relaxed);
        if t == 0 {
            return 0.0;
        }
        (self.done.load(Ordering::Relaxed) as f32 / t as f32).clamp(0.0, 1.0)
    }
    /// `Err(Cancelled)` when cancelled: call between stages.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Cancelled)
        } else {
            Ok(())
        }
    }
}
