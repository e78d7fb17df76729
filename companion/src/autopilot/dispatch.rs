//! The shell side of a mission [`AutopilotRequest`]: take the intent epoch *now*, in the
//! mission's order (the daemon calls [`dispatch`] synchronously, before any task runs), and
//! return the future that carries the request out under that epoch.

use std::future::Future;

use super::command::{Command, CommandError};
use super::link::AutopilotLink;
use crate::mission::{AutopilotRequest, RequestFailure, RequestResult};

/// Start `req`: the epoch is taken before this returns; the future does the I/O.
pub fn dispatch(link: &AutopilotLink, req: AutopilotRequest) -> impl Future<Output = RequestResult> + Send + 'static {
    // One intent epoch (S6): every request cancels every one dispatched before it, in both
    // directions (a Hold's SetGuided stops a retrying LAND, a takeoff's Arm stops a disarm's
    // confirmation). The mission sends one request at a time per intent, so nothing it still
    // wants is cancelled.
    let epoch = link.bump_epoch();
    let link = link.clone();
    async move { execute(&link, req, epoch).await.map_err(|e| request_failure(&e)) }
}

async fn execute(link: &AutopilotLink, req: AutopilotRequest, epoch: u64) -> Result<(), CommandError> {
    match req {
        AutopilotRequest::SetGuided => link.set_guided_in(epoch).await,
        AutopilotRequest::Arm => link.arm_in(epoch).await,
        AutopilotRequest::Disarm => link.disarm_in(epoch).await,
        AutopilotRequest::Takeoff { altitude_m } => link.takeoff_in(epoch, altitude_m).await,
        AutopilotRequest::Land => link.land_in(epoch, Command::Land).await,
        AutopilotRequest::ReturnToLaunch => link.land_in(epoch, Command::ReturnToLaunch).await,
    }
}

/// A link error as the mission judges it.
pub fn request_failure(e: &CommandError) -> RequestFailure {
    RequestFailure {
        reason: e.to_string(),
        maybe_executed: e.maybe_executed(),
        transient: e.is_transient_refusal(),
        cancelled: matches!(e, CommandError::Cancelled(_)),
    }
}
