//! The shell side of a mission [`AutopilotRequest`]: take the intent epoch *now*, in the
//! mission's order (the daemon calls [`dispatch`] synchronously, before any task runs), and
//! return the future that carries the request out under that epoch.

use std::future::Future;

use super::command::{Command, CommandError};
use super::link::AutopilotLink;
use crate::mission::{AutopilotRequest, RequestFailure, RequestResult};

/// Start `req`: the epoch is taken before this returns; the future does the I/O.
pub fn dispatch(link: &AutopilotLink, req: AutopilotRequest) -> impl Future<Output = RequestResult> + Send + 'static {
    // Land/RTL/Disarm cancel every Arm/SetGuided/Takeoff dispatched before them (M4).
    let epoch = match req {
        AutopilotRequest::Land | AutopilotRequest::ReturnToLaunch | AutopilotRequest::Disarm => link.bump_epoch(),
        _ => link.command_epoch(),
    };
    let link = link.clone();
    async move { execute(&link, req, epoch).await.map_err(|e| request_failure(&e)) }
}

async fn execute(link: &AutopilotLink, req: AutopilotRequest, epoch: u64) -> Result<(), CommandError> {
    match req {
        AutopilotRequest::SetGuided => link.set_guided_in(epoch).await,
        AutopilotRequest::Arm => link.arm_in(epoch).await,
        AutopilotRequest::Disarm => link.disarm_in().await,
        AutopilotRequest::Takeoff { altitude_m } => link.takeoff_in(epoch, altitude_m).await,
        AutopilotRequest::Land => link.command(Command::Land).await,
        AutopilotRequest::ReturnToLaunch => link.command(Command::ReturnToLaunch).await,
    }
}

/// A link error as the mission judges it.
pub fn request_failure(e: &CommandError) -> RequestFailure {
    RequestFailure {
        reason: e.to_string(),
        maybe_executed: e.maybe_executed(),
        transient: e.is_transient_refusal(),
        cancelled: false,
    }
}
