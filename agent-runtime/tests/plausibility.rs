//! Plausibility of incoming commands: a `command_seq` that jumps far ahead
//! is dropped and counted, so a forged number cannot make every later
//! genuine command look stale.
#![allow(clippy::unwrap_used)]

use agent_runtime::agent::MAX_SEQ_STEP;
use agent_runtime::testkit::two_room_brief;
use agent_runtime::{Agent, AgentConfig, Verdict};
use shared_types::{Action, ActionCommand, Header, RobotId};

fn cmd(seq: u32) -> ActionCommand {
    ActionCommand::new(
        Header::new(u32::MAX, seq as u64, 0),
        0,
        seq,
        1,
        &Action::Wait,
    )
}

#[test]
fn a_command_seq_far_ahead_is_dropped_and_counted() {
    let brief = two_room_brief();
    let mut agent = Agent::new(RobotId(0), &brief, AgentConfig::default()).unwrap();
    assert_eq!(agent.offer_command(&cmd(1)), Verdict::Accepted);
    assert_eq!(agent.offer_command(&cmd(0xFFFF_FF00)), Verdict::Invalid);
    assert_eq!(
        agent.offer_command(&cmd(2 + MAX_SEQ_STEP)),
        Verdict::Invalid
    );
    assert_eq!(agent.counters().commands_implausible, 2);
    // The genuine sequence goes on.
    assert_eq!(agent.offer_command(&cmd(2)), Verdict::Accepted);
    assert_eq!(
        agent.offer_command(&cmd(2 + MAX_SEQ_STEP)),
        Verdict::Accepted
    );
    assert_eq!(agent.executor().command_seq(), 2 + MAX_SEQ_STEP);
}
