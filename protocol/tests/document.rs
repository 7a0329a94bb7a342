//! docs/protocol.md is the specification an outside implementation is
//! written from: the version it states must be the one frames carry, and
//! a frame must start with it as the document says.

use protocol::{Control, Message, PROTOCOL_VERSION, codec};

fn document() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md");
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"))
}

#[test]
fn the_document_states_the_version_frames_carry() {
    let doc = document();
    let marker = "(currently **";
    let at = doc.find(marker).expect("docs/protocol.md states the current protocol version");
    let rest = &doc[at + marker.len()..];
    let stated: u16 =
        rest[..rest.find("**").expect("the version is in bold")].parse().expect("the version is a number");
    assert_eq!(stated, PROTOCOL_VERSION, "docs/protocol.md says version {stated}, frames carry {PROTOCOL_VERSION}");
    // Bytes 0-1 of a frame: the version, little endian.
    let frame = codec::encode(&Message::Control(Control::Stop));
    assert_eq!(u16::from_le_bytes([frame[0], frame[1]]), stated);
}

/// The rows of the table after `heading` in the document: its cells.
fn table(doc: &str, heading: &str) -> Vec<Vec<String>> {
    let at = doc.find(heading).unwrap_or_else(|| panic!("docs/protocol.md has '{heading}'"));
    doc[at..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2) // the header and its rule
        .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().to_string()).collect())
        .collect()
}

/// The names between the first `{` and `}` of a cell, in order.
fn fields(cell: &str) -> Vec<String> {
    let Some(open) = cell.find('{') else { return Vec::new() };
    let close = cell[open..].find('}').expect("a closing brace") + open;
    cell[open + 1..close].split(',').map(|f| f.trim().to_string()).filter(|f| !f.is_empty()).collect()
}

/// The first name in backticks of a cell.
fn name(cell: &str) -> String {
    cell.trim_start_matches('`').split(|c: char| !c.is_alphanumeric() && c != '_').next().unwrap_or("").to_string()
}

/// The field names serde gives a value (a struct: its fields; sorted).
fn serde_fields(value: &impl serde::Serialize) -> Vec<String> {
    match serde_json::to_value(value).expect("serialises") {
        serde_json::Value::Object(map) => map.keys().cloned().collect(),
        other => panic!("not a struct: {other}"),
    }
}

fn sorted(mut v: Vec<String>) -> Vec<String> {
    v.sort();
    v
}

mod samples {
    use protocol::*;

    pub fn stats() -> Stats {
        let mut s = Stats::default();
        s.push(0.5);
        s
    }

    pub fn candidate() -> CandidateId {
        CandidateId { particle: 1, serial: 2 }
    }

    pub fn candidate_stats() -> CandidateStats {
        CandidateStats { id: candidate(), contributor: 1, params: vec![0.1], stats: stats() }
    }

    pub fn robot_view() -> RobotView {
        RobotView {
            robot: 0,
            x: 0.1,
            y: 0.2,
            theta: 0.3,
            status: RobotPresence::Active,
            ir_sensor: 3,
            ir_value: 0.5,
            contact: false,
            neighbours: vec![1],
        }
    }

    pub fn all() -> Vec<Message> {
        let rab = RabObservation { robot: 1, range: 0.5, bearing: 0.1, relative_heading: Some(0.2) };
        let reading = SensorReading {
            robot: 0,
            round: 1,
            step: 2,
            ir: [0.0; IR_SENSORS],
            wheel_travel: [0.0, 0.0],
            odometry: Pose::default(),
            rab: vec![rab],
        };
        let change = RingChange { robot: 1, kind: ChangeKind::Retire, at: 3 };
        let best = BestCandidate { id: candidate(), params: vec![0.1], stats: stats() };
        vec![
            Message::Reading(reading),
            Message::Command(WheelCommand {
                robot: 0,
                round: 1,
                step: 2,
                speeds: WheelSpeeds { left: 0.5, right: -0.5 },
            }),
            Message::Neighbour(NeighbourUpdate { from: 1, iteration: 2, phase: 0, entries: vec![candidate_stats()] }),
            Message::RoundStart(RoundStart {
                round: 1,
                robots: vec![0, 1],
                steps: 10,
                step_seconds: 0.032,
                changes: vec![change],
                retired: vec![1],
            }),
            Message::RoundEnd(RoundEnd { round: 1, robots: vec![0], global_fitness: Some(0.5) }),
            Message::Ready(Ready {
                robot: 0,
                round: 1,
                done: false,
                frontier: 2,
                joining: false,
                proposals: vec![change],
                retired: vec![1],
            }),
            Message::Report(RoundReport {
                robot: 0,
                round: 1,
                evaluation: Some(Evaluation { candidate: candidate(), fitness: 0.5 }),
                updates: vec![],
                done: false,
            }),
            Message::Assignment(Assignment {
                round: 1,
                entries: vec![AssignmentEntry { robot: 0, candidate: Some(candidate()), params: vec![0.1] }],
                done: false,
            }),
            Message::Progress(Progress {
                robot: 0,
                round: 1,
                iteration: 2,
                evaluations: 3,
                best_estimate: 0.5,
                best_samples: 4,
            }),
            Message::Control(Control::Stop),
            Message::History(AgentHistory {
                learner: Learner::Robot(0),
                owns_particles: true,
                retired: false,
                evaluations: 3,
                entries: vec![HistoryEntry { iteration: 0, evaluations: 3, best, skipped: false }],
                fillers: vec![FillerRecord { round: 1, candidate: candidate(), fitness: 0.5 }],
                globals: vec![FillerRecord { round: 1, candidate: candidate(), fitness: 0.25 }],
                final_state: vec![ParticleState {
                    particle: 0,
                    position: vec![0.5],
                    velocity: vec![-0.1],
                    best: Some(CarriedBest {
                        params: vec![0.5],
                        contributions: vec![Contribution { contributor: 0, stats: Stats::from_samples(&[0.5]) }],
                    }),
                }],
                q_learning: None,
            }),
            Message::RunEnd(RunEnd { rounds: 2, completed: true }),
            Message::View(ViewFrame {
                round: 1,
                step: 2,
                steps: 3,
                step_seconds: 0.032,
                layout: 1,
                robots: vec![robot_view()],
            }),
            Message::Layout(ArenaLayout {
                round: 1,
                name: "square-2m".into(),
                interior: Some([-1.0, -1.0, 1.0, 1.0]),
                obstacles: vec![Obstacle::Circle { x: 0.0, y: 0.0, radius: 0.1 }],
                robot_radius: 0.0653,
            }),
        ]
    }
}

/// The inner value of a message, as serde sees it.
fn inner(message: &Message) -> serde_json::Value {
    match serde_json::to_value(message).expect("serialises") {
        serde_json::Value::Object(map) => map.into_iter().next().expect("one variant").1,
        other => other,
    }
}

#[test]
fn the_document_lists_every_message_with_its_tag_and_fields() {
    let doc = document();
    let rows = table(&doc, "## Messages");
    let messages = samples::all();
    assert_eq!(
        rows.len(),
        messages.len(),
        "docs/protocol.md lists {} messages, the code has {}",
        rows.len(),
        messages.len()
    );
    for (row, message) in rows.iter().zip(&messages) {
        let tag: u8 = row[0].parse().expect("a tag number");
        let frame = codec::encode(message);
        assert_eq!(frame[2], tag, "{}: the document's tag is {tag}, the frame's {}", row[1], frame[2]);
        let variant = serde_json::to_value(message).unwrap();
        let code_name = match &variant {
            serde_json::Value::Object(map) => map.keys().next().cloned().unwrap(),
            serde_json::Value::String(s) => s.clone(),
            other => panic!("{other}"),
        };
        assert_eq!(name(&row[1]), code_name, "tag {tag}");
        let documented = fields(&row[2]);
        if let serde_json::Value::Object(map) = inner(message) {
            let code: Vec<String> = map.keys().cloned().collect();
            assert_eq!(sorted(documented), code, "{code_name}: the document's fields are not the code's");
        }
    }
}

#[test]
fn the_document_lists_the_fields_of_every_structure_inside_them() {
    use protocol::*;
    let doc = document();
    let rows = table(&doc, "The structures inside them");
    let messages = samples::all();
    let reading = match &messages[0] {
        Message::Reading(r) => r.clone(),
        _ => unreachable!(),
    };
    let assignment = match &messages[7] {
        Message::Assignment(a) => a.clone(),
        _ => unreachable!(),
    };
    let command = match &messages[1] {
        Message::Command(c) => *c,
        _ => unreachable!(),
    };
    let history = match &messages[10] {
        Message::History(h) => h.clone(),
        _ => unreachable!(),
    };
    let change = RingChange { robot: 1, kind: ChangeKind::Rejoin, at: 3 };
    let evaluation = Evaluation { candidate: samples::candidate(), fitness: 0.5 };
    let code: Vec<(&str, Vec<String>)> = vec![
        ("Pose", serde_fields(&reading.odometry)),
        ("WheelSpeeds", serde_fields(&command.speeds)),
        ("RabObservation", serde_fields(&reading.rab[0])),
        ("CandidateId", serde_fields(&samples::candidate())),
        ("CandidateStats", serde_fields(&samples::candidate_stats())),
        ("Stats", serde_fields(&samples::stats())),
        ("RingChange", serde_fields(&change)),
        ("Evaluation", serde_fields(&evaluation)),
        ("AssignmentEntry", serde_fields(&assignment.entries[0])),
        ("HistoryEntry", serde_fields(&history.entries[0])),
        ("BestCandidate", serde_fields(&history.entries[0].best)),
        ("FillerRecord", serde_fields(&history.fillers[0])),
        ("RobotView", serde_fields(&samples::robot_view())),
        ("QHistory", serde_fields(&QHistory { rewards: vec![0.5], policy: vec![0.1] })),
    ];
    for (ty, fields_in_code) in code {
        let row = rows.iter().find(|r| name(&r[0]) == ty).unwrap_or_else(|| panic!("docs/protocol.md lists no {ty}"));
        assert_eq!(sorted(fields(&row[1])), fields_in_code, "{ty}: the document's fields are not the code's");
    }
}
