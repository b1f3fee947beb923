// SPDX-License-Identifier: GPL-3.0-or-later
//! Objects that keep mutable state between calls (`Smoother`, `EnhanceBrush`,
//! `SkeletonContraction`), shared safely between Python threads.
//!
//! Their classes are `frozen` (no pyo3 borrow flag, so no `RuntimeError('Already borrowed')`)
//! and keep the state in a [`Shared`]: a call locks it for its whole duration, so calls from
//! several threads on one object run one after the other, each as if alone (the core's state —
//! cached factorisations, a stroke — is never seen half-updated). A thread waiting for the lock
//! releases the GIL (`lock_py_attached`), so it never blocks the thread that holds the lock and
//! needs the GIL for its progress callback. `DeformBinding` needs none of this: its core state
//! never changes after bind, so its solves run concurrently.
//!
//! Re-entering an object from its own progress callback (the one call that can: a
//! `Smoother.smooth` whose callback calls the same `Smoother`) cannot wait for itself: it raises
//! `RuntimeError` saying so. After a caught internal error (a Rust panic) the state may be
//! inconsistent, so the object refuses further calls with `tqlbo.InternalError`.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, TryLockError};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::sync::MutexExt;

use crate::error::InternalError;

static NEXT_THREAD: AtomicU64 = AtomicU64::new(1);
thread_local! {
    static THREAD: u64 = NEXT_THREAD.fetch_add(1, Ordering::Relaxed);
}

/// Mutable native state, one call at a time (see the module docs).
pub struct Shared<T> {
    state: Mutex<T>,
    /// The thread holding the lock (0: none), to recognise re-entrance.
    owner: AtomicU64,
    broken: AtomicBool,
    /// The Python class name, for the messages.
    what: &'static str,
}

impl<T: Send> Shared<T> {
    pub fn new(what: &'static str, state: T) -> Shared<T> {
        Shared { state: Mutex::new(state), owner: AtomicU64::new(0), broken: AtomicBool::new(false), what }
    }

    /// Runs `f` on the state, waiting (GIL released) while another thread uses it.
    pub fn with<R>(&self, py: Python<'_>, f: impl FnOnce(&mut T) -> PyResult<R>) -> PyResult<R> {
        let what = self.what;
        let broken = || InternalError::new_err(format!("this {what} was left inconsistent by an earlier internal error; make a new one"));
        if self.broken.load(Ordering::Acquire) {
            return Err(broken());
        }
        let me = THREAD.with(|t| *t);
        let mut guard = match self.state.try_lock() {
            Ok(g) => g,
            Err(TryLockError::Poisoned(_)) => return Err(broken()),
            Err(TryLockError::WouldBlock) => {
                if self.owner.load(Ordering::Acquire) == me {
                    return Err(PyRuntimeError::new_err(format!(
                        "this {what} is busy in this thread: it was called again from inside its own progress callback; \
                         use another {what} there, or return from the callback first"
                    )));
                }
                self.state.lock_py_attached(py).map_err(|_| broken())?
            }
        };
        self.owner.store(me, Ordering::Release);
        let result = f(&mut guard);
        self.owner.store(0, Ordering::Release);
        if let Err(e) = &result {
            if e.is_instance_of::<InternalError>(py) {
                self.broken.store(true, Ordering::Release);
            }
        }
        result
    }
}
