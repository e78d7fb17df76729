//! Operator commands waiting for the control loop. Land, Abort and RTL are safety commands:
//! they always come out first and are dropped only beyond [`SAFETY_CAPACITY`] waiting (a
//! flood; the newest are kept, the dropped counted and *not* answered: any answer is final
//! for the ground station, which would stop resending a genuine Land — review N8, as the
//! command gate does). Other commands wait in a bounded queue;
//! when it is full the oldest is dropped *and answered* (Rejected, "dropped: queue full"),
//! never silently.

use std::collections::{HashSet, VecDeque};

use aircap_protocol::{AckResult, CommandKind, OperatorCommand};

/// Ordinary commands kept at most (a flood beyond this drops the oldest, answered).
pub const ORDINARY_CAPACITY: usize = 64;
/// Safety commands kept at most (without `[command_auth]` anyone on the network can send
/// them; a flood beyond this drops the oldest, unanswered — the newest Land/Abort/RTL wins).
pub const SAFETY_CAPACITY: usize = 256;

pub fn is_safety_command(kind: &CommandKind) -> bool {
    matches!(
        kind,
        CommandKind::Land | CommandKind::Abort | CommandKind::ReturnToLaunch
    )
}

#[derive(Debug, Default)]
pub struct CommandInbox {
    safety: VecDeque<OperatorCommand>,
    /// Request ids in `safety` (a repeated id adds nothing; O(1) per push).
    safety_ids: HashSet<u64>,
    ordinary: VecDeque<OperatorCommand>,
    /// Dropped ordinary commands whose Rejected ack is still to be sent.
    dropped: Vec<(u64, AckResult)>,
    /// Safety commands dropped (unanswered) so far.
    safety_dropped: u64,
}

impl CommandInbox {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn push(&mut self, cmd: OperatorCommand) {
        if is_safety_command(&cmd.kind) {
            // A repeated request id (the GCS re-sends every 0.7 s) adds nothing.
            if !self.safety_ids.insert(cmd.request_id) {
                return;
            }
            if self.safety.len() >= SAFETY_CAPACITY
                && let Some(old) = self.safety.pop_front()
            {
                self.safety_ids.remove(&old.request_id);
                self.safety_dropped += 1;
            }
            self.safety.push_back(cmd);
            return;
        }
        if self.ordinary.len() >= ORDINARY_CAPACITY
            && let Some(old) = self.ordinary.pop_front()
        {
            self.dropped.push((
                old.request_id,
                AckResult::Rejected {
                    reason: format!("dropped: more than {ORDINARY_CAPACITY} commands waiting"),
                },
            ));
        }
        self.ordinary.push_back(cmd);
    }

    /// Safety commands dropped (unanswered) under a flood so far.
    pub fn safety_dropped(&self) -> u64 {
        self.safety_dropped
    }

    /// The next command: safety commands first.
    pub fn pop(&mut self) -> Option<OperatorCommand> {
        match self.safety.pop_front() {
            Some(c) => {
                self.safety_ids.remove(&c.request_id);
                Some(c)
            }
            None => self.ordinary.pop_front(),
        }
    }

    /// Acks owed for dropped commands.
    pub fn take_dropped(&mut self) -> Vec<(u64, AckResult)> {
        std::mem::take(&mut self.dropped)
    }

    pub fn len(&self) -> usize {
        self.safety.len() + self.ordinary.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
