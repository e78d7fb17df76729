//! Commands the operator sent and each targeted MAV's answer, with timeouts and resends.

use std::collections::BTreeMap;

use aircap_protocol::{AckResult, CommandAck, CommandKind, CommandTarget, MavId, OperatorCommand, Timestamp};

/// Resend period while a targeted MAV has not answered at all (receivers dedupe by request
/// id; a put right after a route appears can be lost). The CLI uses the same.
pub const RESEND_S: f64 = 0.7;
const MAX_KEPT: usize = 50;

/// What the operator sees for one MAV of one command.
#[derive(Debug, Clone, PartialEq)]
pub enum AckView {
    Waiting,
    /// No answer within the timeout.
    Timeout,
    Accepted,
    Rejected(String),
    Failed(String),
    Completed,
}

impl AckView {
    pub fn label(&self) -> String {
        match self {
            AckView::Waiting => "waiting…".into(),
            AckView::Timeout => "no ack (timeout)".into(),
            AckView::Accepted => "Accepted".into(),
            AckView::Rejected(r) => format!("Rejected: {r}"),
            AckView::Failed(r) => format!("Failed: {r}"),
            AckView::Completed => "Completed".into(),
        }
    }
}

/// Whether a command moves the vehicles (those need the operator's confirmation).
pub fn is_flight_command(kind: &CommandKind) -> bool {
    !matches!(kind, CommandKind::RecordStart { .. } | CommandKind::RecordStop)
}

/// A short name for the command list.
pub fn command_label(kind: &CommandKind) -> String {
    match kind {
        CommandKind::RecordStart { session } => format!("Record start ({session})"),
        CommandKind::RecordStop => "Record stop".into(),
        CommandKind::Takeoff { altitude_m } => format!("Take off to {altitude_m:.1} m"),
        CommandKind::Follow => "Follow".into(),
        CommandKind::Hold => "Hold".into(),
        CommandKind::Land => "Land".into(),
        CommandKind::ReturnToLaunch => "Return to launch".into(),
        CommandKind::Abort => "Abort".into(),
        CommandKind::SetFormation(f) => format!(
            "Formation r {:.1} m, alt {:.1} m, sep {:.1} m",
            f.radius_m, f.altitude_above_person_m, f.min_separation_m
        ),
        CommandKind::GoTo { position_enu_m: p, .. } => format!("Go to [{:.1}, {:.1}, {:.1}]", p[0], p[1], p[2]),
        CommandKind::ForgetTeammate { mav } => format!("Forget {mav}"),
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrackedCommand {
    pub command: OperatorCommand,
    pub label: String,
    pub sent: Timestamp,
    last_sent: Timestamp,
    pub timeout_s: f64,
    /// Latest answer per targeted MAV and when it came.
    answers: BTreeMap<MavId, Option<(AckResult, Timestamp)>>,
}

fn is_terminal(r: &AckResult) -> bool {
    !matches!(r, AckResult::Accepted)
}

impl TrackedCommand {
    pub fn targets(&self) -> impl Iterator<Item = MavId> + '_ {
        self.answers.keys().copied()
    }

    fn silent(&self) -> bool {
        self.answers.values().any(|a| a.is_none())
    }

    pub fn timed_out(&self, now: Timestamp) -> bool {
        now.seconds_since(self.sent) > self.timeout_s
    }

    /// Per targeted MAV, what to show at `now`.
    pub fn views(&self, now: Timestamp) -> Vec<(MavId, AckView)> {
        self.answers
            .iter()
            .map(|(m, a)| {
                let v = match a {
                    None if self.timed_out(now) => AckView::Timeout,
                    None => AckView::Waiting,
                    Some((AckResult::Accepted, _)) => AckView::Accepted,
                    Some((AckResult::Completed, _)) => AckView::Completed,
                    Some((AckResult::Rejected { reason }, _)) => AckView::Rejected(reason.clone()),
                    Some((AckResult::Failed { reason }, _)) => AckView::Failed(reason.clone()),
                };
                (*m, v)
            })
            .collect()
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CommandError {
    #[error("no companion heard yet: nobody to send {0:?} to")]
    NobodyToCommand(String),
}

#[derive(Debug, Clone, Default)]
pub struct CommandTracker {
    /// Oldest first.
    commands: Vec<TrackedCommand>,
}

impl CommandTracker {
    /// Record a new command and return what to publish. `AllMavs` expects answers from the
    /// companions heard so far (`known`).
    pub fn issue(
        &mut self,
        request_id: u64,
        kind: CommandKind,
        target: CommandTarget,
        known: &[MavId],
        now: Timestamp,
        timeout_s: f64,
    ) -> Result<OperatorCommand, CommandError> {
        let targets: Vec<MavId> = match target {
            CommandTarget::Mav(m) => vec![m],
            CommandTarget::AllMavs => known.to_vec(),
        };
        if targets.is_empty() {
            return Err(CommandError::NobodyToCommand(command_label(&kind)));
        }
        let command = OperatorCommand {
            request_id,
            target,
            issued: now,
            kind,
        };
        self.commands.push(TrackedCommand {
            label: command_label(&command.kind),
            command: command.clone(),
            sent: now,
            last_sent: now,
            timeout_s,
            answers: targets.into_iter().map(|m| (m, None)).collect(),
        });
        if self.commands.len() > MAX_KEPT {
            self.commands.remove(0);
        }
        Ok(command)
    }

    /// Take an ack; returns whether it belonged to a tracked command and targeted MAV.
    pub fn offer(&mut self, ack: &CommandAck, now: Timestamp) -> bool {
        let Some(c) = self
            .commands
            .iter_mut()
            .find(|c| c.command.request_id == ack.request_id)
        else {
            return false;
        };
        match c.answers.get_mut(&ack.mav) {
            Some(slot) => {
                // A terminal answer is never replaced by a late "Accepted" (reordering).
                if !slot.as_ref().is_some_and(|(r, _)| is_terminal(r)) {
                    *slot = Some((ack.result.clone(), now));
                }
                true
            }
            None => false,
        }
    }

    /// Commands to publish again now: someone has not answered, the timeout has not passed,
    /// and the last send is [`RESEND_S`] old.
    pub fn due_resends(&mut self, now: Timestamp) -> Vec<OperatorCommand> {
        let mut out = Vec::new();
        for c in &mut self.commands {
            if c.silent() && !c.timed_out(now) && now.seconds_since(c.last_sent) >= RESEND_S {
                c.last_sent = now;
                out.push(c.command.clone());
            }
        }
        out
    }

    /// Newest first.
    pub fn newest_first(&self) -> impl Iterator<Item = &TrackedCommand> {
        self.commands.iter().rev()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: f64) -> Timestamp {
        Timestamp::from_secs_f64(s)
    }

    fn ack(id: u64, mav: u16, result: AckResult) -> CommandAck {
        CommandAck {
            request_id: id,
            mav: MavId(mav),
            stamp: Timestamp::ZERO,
            result,
        }
    }

    #[test]
    fn acks_per_mav_timeouts_and_resends() {
        let mut tr = CommandTracker::default();
        let known = [MavId(1), MavId(2), MavId(3)];
        let cmd = tr
            .issue(7, CommandKind::Land, CommandTarget::AllMavs, &known, t(0.0), 3.0)
            .unwrap();
        assert_eq!(cmd.target, CommandTarget::AllMavs);
        assert!(!tr.offer(&ack(8, 1, AckResult::Completed), t(0.1)), "other request");
        assert!(!tr.offer(&ack(7, 9, AckResult::Completed), t(0.1)), "untargeted MAV");
        assert!(tr.offer(&ack(7, 1, AckResult::Accepted), t(0.2)));
        assert!(tr.offer(
            &ack(
                7,
                2,
                AckResult::Rejected {
                    reason: "not flying".into()
                }
            ),
            t(0.2)
        ));
        assert!(tr.due_resends(t(0.5)).is_empty(), "too early");
        assert_eq!(tr.due_resends(t(0.8)).len(), 1, "mav3 silent");
        assert!(tr.due_resends(t(1.0)).is_empty(), "just resent");
        tr.offer(&ack(7, 1, AckResult::Completed), t(1.0));
        tr.offer(&ack(7, 1, AckResult::Accepted), t(1.1)); // late duplicate must not undo Completed
        let c = tr.newest_first().next().unwrap();
        assert_eq!(
            c.views(t(2.0)),
            vec![
                (MavId(1), AckView::Completed),
                (MavId(2), AckView::Rejected("not flying".into())),
                (MavId(3), AckView::Waiting)
            ]
        );
        assert_eq!(c.views(t(3.5))[2], (MavId(3), AckView::Timeout));
        assert!(tr.due_resends(t(4.0)).is_empty(), "timed out: no more resends");
    }

    #[test]
    fn all_mavs_with_nobody_heard_is_an_error_and_flight_commands_are_marked() {
        let mut tr = CommandTracker::default();
        let e = tr
            .issue(1, CommandKind::Hold, CommandTarget::AllMavs, &[], t(0.0), 3.0)
            .unwrap_err();
        assert!(e.to_string().contains("Hold"), "{e}");
        assert!(is_flight_command(&CommandKind::Takeoff { altitude_m: 5.0 }));
        assert!(is_flight_command(&CommandKind::Abort));
        assert!(!is_flight_command(&CommandKind::RecordStop));
        assert!(!is_flight_command(&CommandKind::RecordStart { session: "s".into() }));
    }
}
