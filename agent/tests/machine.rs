//! The agents' side of the round protocol, driven directly with scripted
//! inputs: no process, no network, no clock (time is a value). Each case
//! is one situation the distributed run meets by chance (a reading that
//! overtakes its round's start, reports reordered or duplicated, a
//! neighbour or the arena lost mid-round) played on purpose.

use std::time::Duration;

use agent::machine::{Action, AgentMachine, AgentOptions, CoordinatorMachine, Ending, Input};
use agent::session::{AgentSession, Coordinator, LearningConfig};
use protocol::{Message, Pose, Ready, RobotId, RoundEnd, RoundReport, RoundStart, RunEnd, SensorReading, WheelCommand};

const MS: Duration = Duration::from_millis(1);
const ROBOTS: usize = 2;

fn learning(extra: &str) -> LearningConfig {
    let text = format!(
        "controller = \"ann24\"\nmetric = \"obstacle-avoidance\"\n{extra}\n[optimizer.pso]\npopulation = 4\niterations = \
         3\n[optimizer.algorithm]\nkind = \"pbest\"\n"
    );
    toml::from_str(&text).expect("learning config")
}

fn agent(robot: RobotId) -> AgentMachine {
    let session = AgentSession::new(robot, ROBOTS, 9, &learning("")).expect("session");
    AgentMachine::new(session, AgentOptions::default())
}

/// Starts `m` with both agents and the arena up; returns its first actions.
fn up(m: &mut AgentMachine) -> Vec<Action> {
    m.start(Duration::ZERO);
    for r in 0..ROBOTS as RobotId {
        m.handle(Duration::ZERO, Input::RobotUp(r));
    }
    m.handle(Duration::ZERO, Input::ArenaUp);
    actions(m)
}

fn actions(m: &mut AgentMachine) -> Vec<Action> {
    std::iter::from_fn(|| m.poll()).collect()
}

fn sent(actions: &[Action]) -> Vec<&Message> {
    actions.iter().filter_map(|a| if let Action::Send(m) = a { Some(m) } else { None }).collect()
}

fn ready_in(actions: &[Action]) -> Option<Ready> {
    sent(actions).into_iter().find_map(|m| if let Message::Ready(r) = m { Some(r.clone()) } else { None })
}

fn report_in(actions: &[Action]) -> Option<RoundReport> {
    sent(actions).into_iter().find_map(|m| if let Message::Report(r) = m { Some(r.clone()) } else { None })
}

fn commands_in(actions: &[Action]) -> Vec<WheelCommand> {
    sent(actions).into_iter().filter_map(|m| if let Message::Command(c) = m { Some(*c) } else { None }).collect()
}

fn start(round: u64) -> Input {
    Input::Message(Message::RoundStart(RoundStart {
        round,
        robots: vec![0, 1],
        steps: 2,
        step_seconds: 0.032,
        changes: vec![],
        retired: vec![],
    }))
}

fn end(round: u64, robots: &[RobotId]) -> Input {
    Input::Message(Message::RoundEnd(RoundEnd { round, robots: robots.to_vec(), global_fitness: None }))
}

fn reading(robot: RobotId, round: u64, step: u32) -> SensorReading {
    SensorReading {
        robot,
        round,
        step,
        ir: [0.1 * step as f64; 9],
        wheel_travel: [0.004, 0.004],
        odometry: Pose::default(),
        rab: vec![],
    }
}

/// Plays round `round` for `m` (robot `robot`): start, two readings, end.
/// Returns the actions after the end (its report).
fn play(m: &mut AgentMachine, robot: RobotId, round: u64) -> Vec<Action> {
    m.handle(MS, start(round));
    for step in 0..2 {
        assert!(m.answer_reading(MS, &reading(robot, round, step)).is_some(), "a participant answers");
    }
    let _ = actions(m);
    m.handle(2 * MS, end(round, &[0, 1]));
    actions(m)
}

#[test]
fn an_agent_says_ready_once_the_arena_is_up_and_listens_to_its_neighbours_first() {
    let mut m = agent(0);
    m.start(Duration::ZERO);
    let first = actions(&mut m);
    assert!(matches!(first.as_slice(), [Action::Listen(1)]), "it subscribes before it speaks: {first:?}");
    m.handle(MS, Input::RobotUp(1));
    assert!(ready_in(&actions(&mut m)).is_none(), "no arena yet");
    m.handle(MS, Input::ArenaUp);
    let ready = ready_in(&actions(&mut m)).expect("Ready");
    assert_eq!((ready.robot, ready.round, ready.joining, ready.done), (0, 0, false, false));
}

#[test]
fn readings_that_overtake_their_round_start_are_answered_in_step_order_when_it_starts() {
    let mut m = agent(0);
    let _ = up(&mut m);
    assert_eq!(m.answer_reading(MS, &reading(0, 0, 1)), None, "held: the round has not started here");
    assert_eq!(m.answer_reading(MS, &reading(0, 0, 0)), None);
    m.handle(2 * MS, start(0));
    let commands = commands_in(&actions(&mut m));
    assert_eq!(commands.iter().map(|c| (c.round, c.step)).collect::<Vec<_>>(), vec![(0, 0), (0, 1)]);
}

#[test]
fn a_participant_reports_once_and_waits_for_its_live_neighbours_reports() {
    let (mut a, mut b) = (agent(0), agent(1));
    let _ = (up(&mut a), up(&mut b));
    let after_a = play(&mut a, 0, 0);
    let report_a = report_in(&after_a).expect("robot 0 reports");
    assert!(ready_in(&after_a).is_none(), "it waits for robot 1's report");
    let report_b = report_in(&play(&mut b, 1, 0)).expect("robot 1 reports");
    a.handle(3 * MS, Input::Message(Message::Report(report_b)));
    let next = actions(&mut a);
    assert_eq!(ready_in(&next).expect("round 1").round, 1);
    assert!(sent(&next).iter().any(|m| matches!(m, Message::Progress(_))), "progress after learning");
    assert_eq!(report_a.round, 0);
}

#[test]
fn a_dead_neighbour_is_not_waited_for_and_a_silent_one_only_until_the_wait_timeout() {
    let mut a = agent(0);
    let _ = up(&mut a);
    let _ = play(&mut a, 0, 0);
    a.handle(3 * MS, Input::RobotGone(1));
    assert_eq!(ready_in(&actions(&mut a)).expect("goes on").round, 1);

    let mut a = agent(0);
    let _ = up(&mut a);
    let _ = play(&mut a, 0, 0);
    let timeout = AgentOptions::default().wait_timeout;
    assert_eq!(a.deadline(), Some(2 * MS + timeout));
    a.handle_timeout(2 * MS + timeout);
    assert_eq!(ready_in(&actions(&mut a)).expect("goes on after the wait timeout").round, 1);
}

#[test]
fn reordered_and_duplicated_reports_leave_the_same_learner() {
    // Four rounds; robot 1's reports reach one copy of robot 0 after its
    // round's end, and the other before it (overtaking the RoundEnd) and
    // then again (a duplicate).
    let (mut a, mut b) = (agent(0), agent(1));
    let mut twin = agent(0);
    let _ = (up(&mut a), up(&mut b), up(&mut twin));
    for round in 0..4 {
        let report_b = report_in(&play(&mut b, 1, round)).expect("b reports");
        let report_a = report_in(&play(&mut a, 0, round)).expect("a reports");
        a.handle(3 * MS, Input::Message(Message::Report(report_b.clone())));
        let _ = actions(&mut a);
        twin.handle(MS, start(round));
        for step in 0..2 {
            assert!(twin.answer_reading(MS, &reading(0, round, step)).is_some());
        }
        twin.handle(MS, Input::Message(Message::Report(report_b.clone())));
        let _ = actions(&mut twin);
        twin.handle(2 * MS, end(round, &[0, 1]));
        let report_t = report_in(&actions(&mut twin)).expect("twin reports");
        assert_eq!(report_a, report_t, "same state, same report (round {round})");
        twin.handle(3 * MS, Input::Message(Message::Report(report_b.clone())));
        let _ = actions(&mut twin);
        b.handle(3 * MS, Input::Message(Message::Report(report_a)));
        let _ = actions(&mut b);
    }
    assert_eq!(a.session().history(), twin.session().history());
    assert_eq!(a.session().checkpoint(), twin.session().checkpoint());
    assert!(!a.session().history().is_empty(), "the reports completed an iteration");
}

#[test]
fn an_arena_lost_mid_round_abandons_the_round_and_the_agent_says_ready_again_to_the_next() {
    let mut m = agent(0);
    let _ = up(&mut m);
    m.handle(MS, start(0));
    assert!(m.answer_reading(MS, &reading(0, 0, 0)).is_some());
    m.handle(2 * MS, Input::ArenaGone);
    let after = actions(&mut m);
    assert!(report_in(&after).is_none() && ready_in(&after).is_none(), "nothing of the round counts");
    // A reading of the dead arena still in flight is dropped.
    assert_eq!(m.answer_reading(3 * MS, &reading(0, 0, 1)), None);
    m.handle(4 * MS, Input::ArenaUp);
    let ready = ready_in(&actions(&mut m)).expect("Ready again");
    assert_eq!(ready.round, 0, "the same round again");
    m.handle(5 * MS, start(0));
    let commands = commands_in(&actions(&mut m));
    assert!(commands.is_empty(), "the stale reading was not kept: {commands:?}");
    assert_eq!(m.answer_reading(6 * MS, &reading(0, 0, 0)).map(|c| c.step), Some(0));
}

#[test]
fn with_nothing_heard_for_give_up_the_agent_fails_naming_what_it_waited_for() {
    let options = AgentOptions { give_up: 500 * MS, ..AgentOptions::default() };
    let mut m = AgentMachine::new(AgentSession::new(0, ROBOTS, 9, &learning("")).unwrap(), options);
    m.start(Duration::ZERO);
    let _ = actions(&mut m);
    assert_eq!(m.deadline(), Some(500 * MS));
    m.handle(100 * MS, Input::RobotUp(1)); // not the arena: the start-up wait counts from the start
    m.handle_timeout(500 * MS);
    let failure = actions(&mut m)
        .into_iter()
        .find_map(|a| if let Action::Finished(Err(e)) = a { Some(e) } else { None })
        .expect("it gives up");
    assert_eq!(failure.to_string(), "no arena for 500 ms; giving up");
    assert!(m.is_over());
}

#[test]
fn the_run_end_makes_every_learner_hand_over_its_history() {
    let mut m = agent(1);
    let _ = up(&mut m);
    m.handle(MS, Input::Message(Message::RunEnd(RunEnd { rounds: 0, completed: true })));
    let out = actions(&mut m);
    assert!(sent(&out).iter().any(|m| matches!(m, Message::History(h) if h.learner == protocol::Learner::Robot(1))));
    assert!(matches!(out.last(), Some(Action::Finished(Ok(Ending::RunEnd)))));
}

#[test]
fn the_coordinator_assigns_once_every_agent_is_up_and_learns_from_the_reports() {
    let config = learning("team = \"homogeneous\"");
    let mut c = CoordinatorMachine::new(Coordinator::new(9, &config).unwrap(), ROBOTS, AgentOptions::default());
    c.start(Duration::ZERO);
    c.handle(MS, Input::ArenaUp);
    c.handle(MS, Input::RobotUp(0));
    assert!(c.poll().is_none(), "robot 1 is not there yet");
    c.handle(MS, Input::RobotUp(1));
    let Some(Action::Send(Message::Assignment(a))) = c.poll() else { panic!("an assignment") };
    assert_eq!(a.round, 0);
    assert_eq!(a.entries.iter().map(|e| e.robot).collect::<Vec<_>>(), vec![0, 1]);
    assert_eq!(a.entries[0].candidate, a.entries[1].candidate, "a homogeneous team runs one candidate");
    c.handle(2 * MS, end(0, &[0, 1]));
    assert!(c.poll().is_none(), "it waits for the reports");
    for robot in 0..2 {
        let candidate = a.entries[0].candidate.expect("the first assignment runs a request");
        let evaluation = Some(protocol::Evaluation { candidate, fitness: 0.5 });
        let report = RoundReport { robot, round: 0, evaluation, updates: vec![], done: false };
        c.handle(3 * MS, Input::Message(Message::Report(report)));
    }
    let Some(Action::Send(Message::Assignment(next))) = c.poll() else { panic!("the next assignment") };
    assert_eq!(next.round, 1);
    assert_ne!(next.entries[0].candidate, a.entries[0].candidate, "the first candidate was scored");
}

/// The resume point of `m` when it gives up at `now`, and the failure.
fn give_up(m: &mut AgentMachine, now: Duration) -> Vec<u8> {
    m.handle_timeout(now);
    let after = actions(m);
    assert!(matches!(after.last(), Some(Action::Finished(Err(_)))), "it gave up: {after:?}");
    after
        .into_iter()
        .find_map(|a| if let Action::ResumePoint(b) = a { Some(b) } else { None })
        .expect("between rounds, it leaves a resume point")
}

#[test]
fn agents_that_gave_up_on_a_lost_arena_resume_from_their_resume_points_exactly_where_they_stopped() {
    let options = AgentOptions { give_up: 500 * MS, ..AgentOptions::default() };
    let config = learning("");
    let make = |robot| AgentMachine::new(AgentSession::new(robot, ROBOTS, 9, &config).unwrap(), options);
    // `cut` loses its arena in round 2 and gives up; `twin` never does.
    let (mut cut, mut twin) = ([make(0), make(1)], [make(0), make(1)]);
    for m in cut.iter_mut().chain(twin.iter_mut()) {
        let _ = up(m);
    }
    let round_of = |ms: &mut [AgentMachine; 2], round: u64| {
        let reports: Vec<RoundReport> =
            (0..2).map(|r| report_in(&play(&mut ms[r], r as RobotId, round)).expect("reports")).collect();
        for r in 0..2 {
            ms[r].handle(3 * MS, Input::Message(Message::Report(reports[1 - r].clone())));
            assert_eq!(ready_in(&actions(&mut ms[r])).expect("ready for the next round").round, round + 1);
        }
    };
    for round in 0..2 {
        round_of(&mut cut, round);
        round_of(&mut twin, round);
    }
    // Round 2 starts, the arena goes mid-round, nobody hears anything more.
    let mut points = Vec::new();
    for (r, m) in cut.iter_mut().enumerate() {
        m.handle(4 * MS, start(2));
        assert!(m.answer_reading(4 * MS, &reading(r as RobotId, 2, 0)).is_some());
        m.handle(5 * MS, Input::ArenaGone);
        assert!(ready_in(&actions(m)).is_none());
        points.push(give_up(m, 5 * MS + options.give_up));
    }
    // Every agent starts again from its resume point: in the ring, at round 2.
    let mut back: Vec<AgentMachine> = points
        .iter()
        .enumerate()
        .map(|(r, bytes)| {
            let (session, round) = AgentSession::resume_at(r as RobotId, ROBOTS, 9, &config, bytes).expect("resumes");
            assert_eq!(round, 2);
            AgentMachine::at_round(session, options, round)
        })
        .collect();
    for m in back.iter_mut() {
        m.start(Duration::ZERO);
        for r in 0..ROBOTS as RobotId {
            m.handle(Duration::ZERO, Input::RobotUp(r));
        }
        m.handle(Duration::ZERO, Input::ArenaUp);
        let ready = ready_in(&actions(m)).expect("Ready");
        assert_eq!((ready.round, ready.joining), (2, false), "in the ring, at the abandoned round");
    }
    let mut back: [AgentMachine; 2] = back.try_into().ok().expect("two");
    for round in 2..6 {
        round_of(&mut back, round);
        round_of(&mut twin, round);
    }
    for r in 0..2 {
        assert_eq!(back[r].session().history(), twin[r].session().history(), "robot {r}");
        assert_eq!(back[r].session().checkpoint(), twin[r].session().checkpoint(), "robot {r}");
        assert_eq!(back[r].session().final_history(), twin[r].session().final_history(), "robot {r}");
    }
    assert!(back[0].session().history().len() >= 2, "iterations completed after the resume");
    // A resume point is its robot's and its run's only.
    assert!(AgentSession::resume_at(1, ROBOTS, 9, &config, &points[0]).is_err(), "another robot's");
    assert!(AgentSession::resume_at(0, ROBOTS, 10, &config, &points[0]).is_err(), "another seed's");
    let mut torn = points[0].clone();
    torn.truncate(torn.len() - 1);
    assert!(AgentSession::resume_at(0, ROBOTS, 9, &config, &torn).is_err(), "a torn one");
}
