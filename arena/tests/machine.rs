//! The arena's side of the round protocol, driven directly with scripted
//! inputs: no process, no network, no clock (time is a value), so each
//! case runs in milliseconds and says exactly what the arena does.

use std::time::Duration;

use arena::machine::{Action, ArenaMachine, ArenaOptions, Input, SETTLE};
use arena::session::{ArenaConfig, ArenaSession, EnvironmentSpec, Pacing};
use protocol::{
    Assignment, ChangeKind, Control, Message, Ready, RingChange, RobotId, RoundEnd, RoundStart, SensorReading,
    WheelCommand, WheelSpeeds,
};

const MS: Duration = Duration::from_millis(1);

fn machine(robots: usize, options: ArenaOptions) -> ArenaMachine {
    let mut config = ArenaConfig::new(EnvironmentSpec::Preset("square-1m".into()));
    // Four control steps per round.
    config.evaluation_seconds = 4.0 * config.step_seconds;
    let session = ArenaSession::new(&config, robots, 5, None).expect("session");
    ArenaMachine::new(session, robots, options)
}

fn ready(robot: RobotId, round: u64) -> Input {
    Input::Message(Message::Ready(Ready {
        robot,
        round,
        done: false,
        frontier: 0,
        joining: false,
        proposals: vec![],
        retired: vec![],
    }))
}

fn command(reading: &SensorReading) -> Input {
    Input::Message(Message::Command(WheelCommand {
        robot: reading.robot,
        round: reading.round,
        step: reading.step,
        speeds: WheelSpeeds::new(0.3, 0.3),
    }))
}

/// Everything the machine asked for since the last call.
fn sent(m: &mut ArenaMachine) -> Vec<Message> {
    let mut out = Vec::new();
    while let Some(action) = m.poll() {
        match action {
            Action::Send(message) => out.push(message),
            Action::SendReadings => out.extend(m.readings().iter().cloned().map(Message::Reading)),
            Action::Finished(result) => out.push(Message::RunEnd(protocol::RunEnd {
                rounds: result.expect("the run ends well"),
                completed: true,
            })),
        }
    }
    out
}

fn readings(messages: &[Message]) -> Vec<SensorReading> {
    messages.iter().filter_map(|m| if let Message::Reading(r) = m { Some(r.clone()) } else { None }).collect()
}

fn round_start(messages: &[Message]) -> Option<RoundStart> {
    messages.iter().find_map(|m| if let Message::RoundStart(s) = m { Some(s.clone()) } else { None })
}

fn round_end(messages: &[Message]) -> Option<RoundEnd> {
    messages.iter().find_map(|m| if let Message::RoundEnd(e) = m { Some(e.clone()) } else { None })
}

/// Starts a machine whose agents `robots` are up and ready for round 0;
/// returns the first step's messages.
fn started(m: &mut ArenaMachine, robots: &[RobotId]) -> Vec<Message> {
    m.start(Duration::ZERO);
    for &r in robots {
        m.handle(Duration::ZERO, Input::AgentUp(r));
    }
    for &r in robots {
        m.handle(Duration::ZERO, ready(r, 0));
    }
    sent(m)
}

/// Answers every reading of `step` and returns what follows.
fn answer(m: &mut ArenaMachine, now: Duration, step: &[SensorReading]) -> Vec<Message> {
    for r in step {
        m.handle(now, command(r));
    }
    sent(m)
}

#[test]
fn a_round_starts_only_when_every_live_agent_said_ready_and_plays_every_step() {
    let mut m = machine(2, ArenaOptions::default());
    m.start(Duration::ZERO);
    m.handle(Duration::ZERO, Input::AgentUp(0));
    m.handle(Duration::ZERO, Input::AgentUp(1));
    m.handle(MS, ready(0, 0));
    assert!(sent(&mut m).is_empty(), "one Ready of two: the barrier is not complete");
    m.handle(2 * MS, ready(1, 0));
    let mut out = sent(&mut m);
    let start = round_start(&out).expect("the round starts");
    assert_eq!((start.round, start.robots.clone(), start.steps), (0, vec![0, 1], 4));
    assert!(start.changes.is_empty());
    let mut steps = 0;
    while round_end(&out).is_none() {
        let step = readings(&out);
        assert_eq!(step.iter().map(|r| r.robot).collect::<Vec<_>>(), vec![0, 1]);
        assert!(step.iter().all(|r| r.step == steps));
        steps += 1;
        out = answer(&mut m, 3 * MS, &step);
    }
    assert_eq!(steps, 4);
    assert_eq!(round_end(&out).unwrap(), RoundEnd { round: 0, robots: vec![0, 1], global_fitness: None });
    assert_eq!(m.round(), 1);
}

#[test]
fn duplicated_stale_and_foreign_commands_do_not_complete_a_step() {
    let mut m = machine(2, ArenaOptions::default());
    let out = started(&mut m, &[0, 1]);
    let step0 = readings(&out);
    // Robot 0 answers twice; a command for another step and one of a robot
    // not in the round come too: robot 1 is still awaited.
    m.handle(MS, command(&step0[0]));
    m.handle(MS, command(&step0[0]));
    m.handle(MS, command(&SensorReading { step: 3, ..step0[1].clone() }));
    m.handle(MS, command(&SensorReading { robot: 7, ..step0[1].clone() }));
    assert!(sent(&mut m).is_empty(), "the step waits for robot 1");
    m.handle(MS, command(&step0[1]));
    let step1 = readings(&sent(&mut m));
    assert_eq!(step1.iter().map(|r| r.step).collect::<Vec<_>>(), vec![1, 1]);
}

#[test]
fn an_agent_lost_mid_step_stops_its_robot_and_is_retired_at_the_next_barrier() {
    let mut m = machine(3, ArenaOptions::default());
    let out = started(&mut m, &[0, 1, 2]);
    let step0 = readings(&out);
    m.handle(MS, command(&step0[0]));
    m.handle(MS, command(&step0[2]));
    // Robot 1's agent dies before it answers: the step goes on without it.
    m.handle(2 * MS, Input::AgentGone(1));
    let mut out = sent(&mut m);
    let step1 = readings(&out);
    assert_eq!(step1.iter().map(|r| r.robot).collect::<Vec<_>>(), vec![0, 2], "robot 1 stopped");
    while round_end(&out).is_none() {
        out = answer(&mut m, 3 * MS, &readings(&out));
    }
    assert_eq!(round_end(&out).unwrap().robots, vec![0, 2]);
    // The survivors' Ready complete the barrier: robot 1 is retired.
    m.handle(4 * MS, Input::Message(Message::Ready(Ready { frontier: 3, ..ready_of(0, 1) })));
    m.handle(4 * MS, Input::Message(Message::Ready(Ready { frontier: 5, ..ready_of(2, 1) })));
    let start = round_start(&sent(&mut m)).expect("round 1 starts");
    assert_eq!(start.robots, vec![0, 2]);
    assert_eq!(start.changes, vec![RingChange { robot: 1, kind: ChangeKind::Retire, at: 5 }]);
    assert_eq!(start.retired, vec![1]);
}

fn ready_of(robot: RobotId, round: u64) -> Ready {
    Ready { robot, round, done: false, frontier: 0, joining: false, proposals: vec![], retired: vec![] }
}

#[test]
fn a_missed_command_deadline_stops_the_robot_for_the_round() {
    let options = ArenaOptions { command_timeout: 50 * MS, ..ArenaOptions::default() };
    let mut m = machine(2, options);
    let step0 = readings(&started(&mut m, &[0, 1]));
    m.handle(MS, command(&step0[0]));
    assert!(sent(&mut m).is_empty());
    assert_eq!(m.deadline(), Some(50 * MS), "the step's deadline");
    m.handle_timeout(49 * MS);
    assert!(sent(&mut m).is_empty(), "not yet");
    m.handle_timeout(50 * MS);
    let mut out = sent(&mut m);
    assert_eq!(readings(&out).iter().map(|r| r.robot).collect::<Vec<_>>(), vec![0]);
    while round_end(&out).is_none() {
        out = answer(&mut m, 60 * MS, &readings(&out));
    }
    assert_eq!(round_end(&out).unwrap().robots, vec![0], "the evaluation cut short does not count");
}

#[test]
fn a_barrier_that_times_out_starts_the_round_without_the_silent_and_announces_no_change() {
    let options = ArenaOptions { round_timeout: 100 * MS, ..ArenaOptions::default() };
    let mut m = machine(2, options);
    m.start(Duration::ZERO);
    m.handle(Duration::ZERO, Input::AgentUp(0));
    m.handle(Duration::ZERO, Input::AgentUp(1));
    m.handle(MS, ready(0, 0));
    m.handle_timeout(100 * MS);
    let start = round_start(&sent(&mut m)).expect("the round starts at the deadline");
    assert_eq!(start.robots, vec![0]);
    assert!(start.changes.is_empty(), "robot 1's frontier is unknown");
}

#[test]
fn a_restarted_arena_resumes_at_the_round_its_agents_are_in() {
    let mut m = machine(2, ArenaOptions::default());
    m.start(Duration::ZERO);
    m.handle(Duration::ZERO, Input::AgentUp(0));
    m.handle(Duration::ZERO, Input::AgentUp(1));
    // Ready for round 7 arrive after the agents were seen: a running
    // experiment, and every agent heard.
    m.handle(MS, ready(0, 7));
    m.handle(MS, ready(1, 7));
    let start = round_start(&sent(&mut m)).expect("it resumes");
    assert_eq!((start.round, start.robots), (7, vec![0, 1]));
}

#[test]
fn a_resuming_arena_lets_the_running_agents_settle_then_goes_on_without_a_silent_one() {
    let mut m = machine(2, ArenaOptions::default());
    m.start(Duration::ZERO);
    m.handle(Duration::ZERO, Input::AgentUp(0));
    m.handle(MS, ready(0, 4));
    assert!(sent(&mut m).is_empty(), "settling: robot 1 may still speak");
    assert_eq!(m.deadline(), Some(MS + SETTLE));
    m.handle_timeout(MS + SETTLE);
    let start = round_start(&sent(&mut m)).expect("round 4 starts");
    assert_eq!(start.round, 4);
    assert_eq!(start.changes, vec![RingChange { robot: 1, kind: ChangeKind::Retire, at: 0 }]);
}

#[test]
fn a_late_joiner_is_retired_at_the_first_barrier_and_brought_back_when_it_says_joining() {
    let options = ArenaOptions { join_timeout: 500 * MS, ..ArenaOptions::default() };
    let mut m = machine(2, options);
    m.start(Duration::ZERO);
    m.handle(Duration::ZERO, Input::AgentUp(0));
    m.handle_timeout(500 * MS); // robot 1 never came: start without it
    m.handle(501 * MS, ready(0, 0));
    let mut out = sent(&mut m);
    let start = round_start(&out).expect("round 0");
    assert_eq!(start.changes, vec![RingChange { robot: 1, kind: ChangeKind::Retire, at: 0 }]);
    while round_end(&out).is_none() {
        out = answer(&mut m, 502 * MS, &readings(&out));
    }
    // It appears and says it is joining: back in the ring, in from the round after.
    m.handle(600 * MS, Input::AgentUp(1));
    m.handle(601 * MS, Input::Message(Message::Ready(Ready { joining: true, frontier: 2, ..ready_of(1, 0) })));
    m.handle(602 * MS, Input::Message(Message::Ready(Ready { frontier: 2, ..ready_of(0, 1) })));
    let start = round_start(&sent(&mut m)).expect("round 1");
    assert_eq!(start.robots, vec![0]);
    assert_eq!(start.changes, vec![RingChange { robot: 1, kind: ChangeKind::Rejoin, at: 2 }]);
}

#[test]
fn with_no_agent_at_the_join_timeout_the_run_fails_saying_so() {
    let options = ArenaOptions { join_timeout: 200 * MS, ..ArenaOptions::default() };
    let mut m = machine(3, options);
    m.start(Duration::ZERO);
    assert_eq!(m.deadline(), Some(200 * MS));
    m.handle_timeout(200 * MS);
    let Some(Action::Finished(Err(e))) = m.poll() else { panic!("the run should fail") };
    assert_eq!(e.to_string(), "only 0 of 3 agents appeared within 200 ms");
    assert!(m.is_over());
}

#[test]
fn when_every_agent_is_gone_for_the_join_timeout_the_run_ends_with_an_error() {
    let options = ArenaOptions {
        join_timeout: 300 * MS,
        round_timeout: 100 * MS,
        command_timeout: 50 * MS,
        ..Default::default()
    };
    let mut m = machine(1, options);
    let _ = started(&mut m, &[0]);
    m.handle(MS, Input::AgentGone(0));
    let mut now = MS;
    let mut failure = None;
    for _ in 0..100 {
        let Some(d) = m.deadline() else { break };
        now = d;
        m.handle_timeout(now);
        while let Some(a) = m.poll() {
            if let Action::Finished(r) = a {
                failure = r.err();
            }
        }
    }
    let failure = failure.expect("the arena gives up");
    assert!(failure.to_string().starts_with("every agent is gone"), "{failure}");
    assert!(now >= 300 * MS, "not before the join timeout: {now:?}");
}

#[test]
fn a_stop_ends_the_run_after_the_round_in_progress() {
    let mut m = machine(1, ArenaOptions::default());
    let mut out = started(&mut m, &[0]);
    m.handle(MS, Input::Message(Message::Control(Control::Stop)));
    while round_end(&out).is_none() {
        out = answer(&mut m, 2 * MS, &readings(&out));
    }
    let end = out.iter().find_map(|m| if let Message::RunEnd(e) = m { Some(*e) } else { None });
    assert_eq!(end, Some(protocol::RunEnd { rounds: 1, completed: false }));
}

#[test]
fn with_a_coordinator_the_run_ends_when_its_assignment_says_done() {
    let options = ArenaOptions { coordinator: true, ..ArenaOptions::default() };
    let mut m = machine(1, options);
    let mut out = started(&mut m, &[0]);
    while round_end(&out).is_none() {
        out = answer(&mut m, MS, &readings(&out));
    }
    m.handle(2 * MS, Input::Message(Message::Assignment(Assignment { round: 1, entries: vec![], done: true })));
    let end = sent(&mut m).into_iter().find_map(|m| if let Message::RunEnd(e) = m { Some(e) } else { None });
    assert_eq!(end, Some(protocol::RunEnd { rounds: 1, completed: true }));
}

#[test]
fn real_time_pacing_holds_each_step_to_its_period() {
    let options = ArenaOptions { pacing: Pacing::RealTime, ..ArenaOptions::default() };
    let mut m = machine(1, options);
    let step0 = readings(&started(&mut m, &[0]));
    let period = Duration::from_secs_f64(0.032);
    assert!(answer(&mut m, MS, &step0).is_empty(), "step 1 waits for its period");
    assert_eq!(m.deadline(), Some(period));
    m.handle_timeout(period);
    assert_eq!(readings(&sent(&mut m))[0].step, 1);
}

#[test]
fn a_new_arena_resumes_agents_back_from_their_resume_points_with_no_ring_change() {
    // Every role gave up and was started again: agents 0 and 1 come back at
    // round 9 (one of them over a second later, as a client retrying its
    // connection does), holding robot 2 (dead) as retired.
    let mut m = machine(3, ArenaOptions::default());
    let holding = |robot| Input::Message(Message::Ready(Ready { retired: vec![2], ..ready_of(robot, 9) }));
    m.start(Duration::ZERO);
    m.handle(Duration::ZERO, Input::AgentUp(0));
    m.handle(MS, holding(0));
    assert!(sent(&mut m).is_empty(), "settling");
    m.handle(1200 * MS, Input::AgentUp(1));
    m.handle(1201 * MS, holding(1));
    assert!(sent(&mut m).is_empty(), "robot 2 may still come");
    m.handle_timeout(MS + SETTLE);
    let start = round_start(&sent(&mut m)).expect("round 9 starts");
    assert_eq!((start.round, start.robots.clone()), (9, vec![0, 1]));
    assert!(start.changes.is_empty(), "robot 2 was retired before: {:?}", start.changes);
    assert_eq!(start.retired, vec![2]);
}
