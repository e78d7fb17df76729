//! Blocking capture loops on their own OS thread (not tokio's blocking pool: they run for
//! the whole flight), with their result delivered to the source's task.

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::CameraError;

/// Sets the flag when dropped: the daemon dropping a camera task stops its thread.
pub(crate) struct StopOnDrop(pub Arc<AtomicBool>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// Run `work` on a named thread; the returned future resolves to its result.
pub(crate) fn run_on_thread<F>(name: String, work: F) -> impl Future<Output = Result<(), CameraError>> + Send
where
    F: FnOnce() -> Result<(), CameraError> + Send + 'static,
{
    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    let thread_name: String = format!("cam {name}").chars().take(15).collect();
    let spawned = std::thread::Builder::new().name(thread_name).spawn(move || {
        let _ = done_tx.send(work());
    });
    async move {
        if let Err(e) = spawned {
            return Err(CameraError::Source {
                source_name: name,
                reason: format!("cannot start the capture thread: {e}"),
            });
        }
        match done_rx.await {
            Ok(r) => r,
            Err(_) => Err(CameraError::Source {
                source_name: name,
                reason: "capture thread panicked".into(),
            }),
        }
    }
}
