//! Acknowledgement bookkeeping for one command (pure).

use std::collections::BTreeMap;

use aircap_protocol::{AckResult, CommandAck, MavId};

/// When a MAV's answer counts as final.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitFor {
    /// The first ack (Accepted, Rejected, Failed or Completed).
    Accepted,
    /// A terminal ack (Completed, Rejected or Failed).
    Completed,
}

#[derive(Debug, Clone)]
pub struct AckCollector {
    request_id: u64,
    wait: WaitFor,
    /// Latest ack per targeted MAV.
    acks: BTreeMap<MavId, Option<AckResult>>,
}

fn is_terminal(r: &AckResult) -> bool {
    !matches!(r, AckResult::Accepted)
}

fn is_success(r: &AckResult) -> bool {
    matches!(r, AckResult::Accepted | AckResult::Completed)
}

impl AckCollector {
    pub fn new(request_id: u64, targets: impl IntoIterator<Item = MavId>, wait: WaitFor) -> Self {
        AckCollector {
            request_id,
            wait,
            acks: targets.into_iter().map(|m| (m, None)).collect(),
        }
    }

    /// Record an ack; returns whether it was for this command and a targeted MAV.
    pub fn offer(&mut self, ack: &CommandAck) -> bool {
        if ack.request_id != self.request_id {
            return false;
        }
        match self.acks.get_mut(&ack.mav) {
            Some(slot) => {
                // A terminal answer is never replaced by a later "Accepted" (reordering).
                if !slot.as_ref().is_some_and(is_terminal) {
                    *slot = Some(ack.result.clone());
                }
                true
            }
            None => false,
        }
    }

    fn settled(&self, r: &Option<AckResult>) -> bool {
        match (self.wait, r) {
            (_, None) => false,
            (WaitFor::Accepted, Some(_)) => true,
            (WaitFor::Completed, Some(r)) => is_terminal(r),
        }
    }

    /// Every targeted MAV has answered as the policy requires.
    pub fn done(&self) -> bool {
        self.acks.values().all(|r| self.settled(r))
    }

    /// MAVs that have not answered at all.
    pub fn silent(&self) -> Vec<MavId> {
        self.acks.iter().filter(|(_, r)| r.is_none()).map(|(m, _)| *m).collect()
    }

    /// Whether everyone answered, as required, and positively.
    pub fn all_succeeded(&self) -> bool {
        self.done() && self.acks.values().all(|r| r.as_ref().is_some_and(is_success))
    }

    /// One line per targeted MAV.
    pub fn report(&self) -> Vec<String> {
        self.acks
            .iter()
            .map(|(m, r)| match r {
                None => format!("{m}: no ack (timeout)"),
                Some(AckResult::Accepted) if self.wait == WaitFor::Completed => {
                    format!("{m}: Accepted (not completed before timeout)")
                }
                Some(AckResult::Rejected { reason }) => format!("{m}: Rejected: {reason}"),
                Some(AckResult::Failed { reason }) => format!("{m}: Failed: {reason}"),
                Some(r) => format!("{m}: {r:?}"),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::Timestamp;

    fn ack(id: u64, mav: u16, result: AckResult) -> CommandAck {
        CommandAck {
            request_id: id,
            mav: MavId(mav),
            stamp: Timestamp::ZERO,
            result,
        }
    }

    #[test]
    fn settles_per_policy_and_ignores_foreign_acks() {
        let mut c = AckCollector::new(7, [MavId(1), MavId(2)], WaitFor::Completed);
        assert!(!c.offer(&ack(8, 1, AckResult::Completed)), "other request");
        assert!(!c.offer(&ack(7, 3, AckResult::Completed)), "untargeted MAV");
        assert!(c.offer(&ack(7, 1, AckResult::Accepted)));
        assert!(!c.done());
        assert_eq!(c.silent(), vec![MavId(2)]);
        c.offer(&ack(7, 1, AckResult::Completed));
        c.offer(&ack(7, 1, AckResult::Accepted)); // late duplicate must not undo Completed
        c.offer(&ack(7, 2, AckResult::Rejected { reason: "busy".into() }));
        assert!(c.done());
        assert!(!c.all_succeeded());
        let r = c.report();
        assert_eq!(r[0], "mav1: Completed");
        assert_eq!(r[1], "mav2: Rejected: busy");
    }

    #[test]
    fn accepted_policy_is_satisfied_by_the_first_ack() {
        let mut c = AckCollector::new(1, [MavId(1)], WaitFor::Accepted);
        assert!(!c.done());
        c.offer(&ack(1, 1, AckResult::Accepted));
        assert!(c.done() && c.all_succeeded());
    }
}
