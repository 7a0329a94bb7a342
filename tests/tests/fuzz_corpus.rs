//! The fuzz targets' seed corpus (`fuzz/corpus/<target>/seed-*`) replayed
//! through the same checks the targets make (`fuzz/src/lib.rs`, included
//! here), so that `cargo test` keeps every decoder of bytes from the network
//! or the disk honest on these inputs without a nightly toolchain. Crashes
//! the fuzzer found are kept as seeds too (docs/fuzzing.md), so this is
//! their regression test as well.
//!
//! `cargo test -p tests --test fuzz_corpus -- --ignored` writes the seeds
//! again.

#[allow(dead_code, unexpected_cfgs)]
#[path = "../../fuzz/src/lib.rs"]
mod checks;

use std::path::{Path, PathBuf};

use protocol::*;

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus")
}

/// The `Message` variants in declaration order: the index the per-message
/// targets put after the version header.
const KINDS: [&str; 14] = [
    "reading",
    "command",
    "neighbour",
    "round_start",
    "round_end",
    "ready",
    "report",
    "assignment",
    "progress",
    "control",
    "history",
    "run_end",
    "view",
    "layout",
];

fn kind_index(message: &Message) -> usize {
    match message {
        Message::Reading(_) => 0,
        Message::Command(_) => 1,
        Message::Neighbour(_) => 2,
        Message::RoundStart(_) => 3,
        Message::RoundEnd(_) => 4,
        Message::Ready(_) => 5,
        Message::Report(_) => 6,
        Message::Assignment(_) => 7,
        Message::Progress(_) => 8,
        Message::Control(_) => 9,
        Message::History(_) => 10,
        Message::RunEnd(_) => 11,
        Message::View(_) => 12,
        Message::Layout(_) => 13,
    }
}

fn stats() -> Stats {
    Stats::from_samples(&[0.25, 0.5, 0.75])
}

fn update() -> NeighbourUpdate {
    NeighbourUpdate {
        from: 3,
        iteration: 2,
        phase: 1,
        entries: vec![CandidateStats {
            id: CandidateId { particle: 3, serial: 4 },
            contributor: 1,
            params: vec![0.1, -0.2, 0.3],
            stats: stats(),
        }],
    }
}

/// A few well-formed messages of every kind.
fn samples() -> Vec<Message> {
    let reading = SensorReading {
        robot: 1,
        round: 7,
        step: 12,
        ir: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 1.0],
        wheel_travel: [0.001, -0.002],
        odometry: Pose { x: 0.3, y: -0.2, theta: 1.5 },
        rab: vec![RabObservation { robot: 2, range: 0.4, bearing: -0.5, relative_heading: Some(0.25) }],
    };
    let change = RingChange { robot: 2, kind: ChangeKind::Retire, at: 3 };
    vec![
        Message::Reading(reading.clone()),
        Message::Reading(SensorReading { rab: vec![], ..reading }),
        Message::Command(WheelCommand { robot: 1, round: 7, step: 12, speeds: WheelSpeeds { left: 0.5, right: -1.0 } }),
        Message::Neighbour(update()),
        Message::RoundStart(RoundStart {
            round: 7,
            robots: vec![0, 1, 3],
            steps: 62,
            step_seconds: 0.032,
            changes: vec![change, RingChange { robot: 2, kind: ChangeKind::Rejoin, at: 5 }],
            retired: vec![2],
        }),
        Message::RoundEnd(RoundEnd { round: 7, robots: vec![0, 1, 3], global_fitness: Some(0.4) }),
        Message::RoundEnd(RoundEnd { round: 8, robots: vec![], global_fitness: None }),
        Message::Ready(Ready {
            robot: 1,
            round: 8,
            done: false,
            frontier: 3,
            joining: true,
            proposals: vec![change],
            retired: vec![2],
        }),
        Message::Report(RoundReport {
            robot: 1,
            round: 7,
            evaluation: Some(Evaluation { candidate: CandidateId { particle: 1, serial: 2 }, fitness: 0.61 }),
            updates: vec![update()],
            done: false,
        }),
        Message::Report(RoundReport { robot: 0, round: 7, evaluation: None, updates: vec![], done: true }),
        Message::Assignment(Assignment {
            round: 3,
            done: false,
            entries: vec![
                AssignmentEntry {
                    robot: 0,
                    candidate: Some(CandidateId { particle: 2, serial: 1 }),
                    params: vec![0.5; 4],
                },
                AssignmentEntry { robot: 1, candidate: None, params: vec![0.0] },
            ],
        }),
        Message::Progress(Progress {
            robot: 2,
            round: 9,
            iteration: 3,
            evaluations: 20,
            best_estimate: 0.7,
            best_samples: 4,
        }),
        Message::Control(Control::Stop),
        Message::History(AgentHistory {
            learner: Learner::Robot(1),
            owns_particles: true,
            retired: false,
            evaluations: 6,
            entries: vec![HistoryEntry {
                iteration: 0,
                evaluations: 6,
                best: BestCandidate {
                    id: CandidateId { particle: 1, serial: 0 },
                    params: vec![0.2, 0.3],
                    stats: stats(),
                },
                skipped: false,
            }],
            fillers: vec![FillerRecord { round: 2, candidate: CandidateId { particle: 1, serial: 0 }, fitness: 0.3 }],
            globals: vec![FillerRecord { round: 1, candidate: CandidateId { particle: 1, serial: 0 }, fitness: 0.6 }],
            final_state: vec![ParticleState {
                particle: 1,
                position: vec![0.2, 0.3],
                velocity: vec![-0.1, 0.05],
                best: Some(CarriedBest {
                    params: vec![0.2, 0.3],
                    contributions: vec![Contribution { contributor: 1, stats: stats() }],
                }),
            }],
            q_learning: None,
        }),
        Message::History(AgentHistory {
            learner: Learner::Coordinator,
            owns_particles: false,
            retired: false,
            evaluations: 0,
            entries: vec![],
            fillers: vec![],
            globals: vec![],
            final_state: vec![],
            q_learning: None,
        }),
        Message::History(AgentHistory {
            learner: Learner::Robot(2),
            owns_particles: false,
            retired: false,
            evaluations: 3,
            entries: vec![],
            fillers: vec![],
            globals: vec![],
            final_state: vec![],
            q_learning: Some(QHistory { rewards: vec![0.1, 0.4, 0.35], policy: vec![0.2, -0.1, 0.05] }),
        }),
        Message::RunEnd(RunEnd { rounds: 30, completed: true }),
        Message::View(ViewFrame {
            round: 3,
            step: 10,
            steps: 625,
            step_seconds: 0.032,
            layout: 3,
            robots: vec![RobotView {
                robot: 0,
                x: 0.1,
                y: -0.2,
                theta: 0.5,
                status: RobotPresence::Active,
                ir_sensor: 2,
                ir_value: 0.4,
                contact: false,
                neighbours: vec![1],
            }],
        }),
        Message::Layout(ArenaLayout {
            round: 3,
            name: "square-1m".into(),
            interior: Some([-0.5, -0.5, 0.5, 0.5]),
            obstacles: vec![Obstacle::Circle { x: 0.1, y: 0.2, radius: 0.05 }],
            robot_radius: 0.065,
        }),
    ]
}

/// The seeds of each target: (target, file name, bytes).
fn seeds() -> Vec<(String, String, Vec<u8>)> {
    let mut out = Vec::new();
    for (i, m) in samples().iter().enumerate() {
        let frame = encode(m);
        let kind = KINDS[kind_index(m)];
        // The per-message targets get the body after the header and the variant index.
        out.push((format!("decode_{kind}"), format!("seed-{i}"), frame[3..].to_vec()));
        out.push(("decode".into(), format!("seed-{kind}-{i}"), frame));
    }
    let exp = engine::Experiment::preset("quick").unwrap();
    for robot in [0u16, 1] {
        let session = agent::session::AgentSession::new(robot, exp.robots, exp.seed, &exp.learning).unwrap();
        let checkpoint = session.checkpoint().unwrap();
        let body = checkpoint[agent::optim::checkpoint::HEADER_LEN..].to_vec();
        out.push(("checkpoint".into(), format!("seed-robot-{robot}"), checkpoint));
        out.push(("checkpoint_body".into(), format!("seed-robot-{robot}"), body));
        out.push(("resume_point".into(), format!("seed-robot-{robot}"), session.resume_point(7).unwrap()));
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (target, dir) in [("experiment_toml", "engine/presets"), ("arena_toml", "arena/presets")] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(dir)).unwrap().map(|e| e.unwrap().path()).collect();
        files.sort();
        for path in files.iter().filter(|p| p.extension().is_some_and(|e| e == "toml")) {
            let name = path.file_stem().unwrap().to_string_lossy();
            out.push((target.into(), format!("seed-{name}"), std::fs::read(path).unwrap()));
        }
    }
    out
}

/// Runs `bytes` through the check of `target`.
fn replay(target: &str, bytes: &[u8]) {
    match target {
        "decode" => checks::check_frame(bytes),
        "checkpoint" => checks::check_checkpoint(bytes),
        "checkpoint_body" => checks::check_checkpoint(&checks::with_header(bytes)),
        "resume_point" => checks::check_resume_point(bytes),
        "experiment_toml" => checks::check_experiment(bytes),
        "arena_toml" => checks::check_arena(bytes),
        other => {
            let kind = other.strip_prefix("decode_").unwrap_or_else(|| panic!("unknown fuzz target {other}"));
            let index = KINDS.iter().position(|k| *k == kind).unwrap_or_else(|| panic!("unknown message {kind}"));
            checks::check_frame(&checks::framed(index as u8, bytes));
        }
    }
}

#[test]
fn every_seed_goes_through_its_decoder() {
    let mut replayed = 0;
    let mut targets = 0;
    for entry in std::fs::read_dir(corpus()).expect("fuzz/corpus exists") {
        let dir = entry.unwrap().path();
        let target = dir.file_name().unwrap().to_string_lossy().to_string();
        targets += 1;
        for file in std::fs::read_dir(&dir).unwrap() {
            let path = file.unwrap().path();
            let bytes = std::fs::read(&path).unwrap();
            replay(&target, &bytes);
            replayed += 1;
        }
    }
    assert_eq!(targets, KINDS.len() + 6, "a corpus directory per fuzz target");
    assert!(replayed >= 40, "only {replayed} seeds");
}

/// The seeds are what [`seeds`] makes now: the samples decode as
/// themselves, the checkpoints resume, the presets parse.
#[test]
fn the_committed_seeds_are_current_and_accepted() {
    for (target, name, bytes) in seeds() {
        let path = corpus().join(&target).join(&name);
        let committed =
            std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e} (run the ignored test)", path.display()));
        assert_eq!(committed, bytes, "{} is stale: run the ignored test write_seed_corpus", path.display());
    }
    for m in samples() {
        assert_eq!(decode(&encode(&m)), Ok(m.clone()), "sample {m:?}");
    }
    let exp = engine::Experiment::preset("quick").unwrap();
    let bytes = std::fs::read(corpus().join("checkpoint/seed-robot-1")).unwrap();
    assert!(agent::session::AgentSession::resume(1, exp.robots, exp.seed, &exp.learning, &bytes).is_ok());
    let bytes = std::fs::read(corpus().join("resume_point/seed-robot-1")).unwrap();
    assert!(agent::session::AgentSession::resume_at(1, exp.robots, exp.seed, &exp.learning, &bytes).is_ok());
}

#[test]
#[ignore = "writes fuzz/corpus/*/seed-*"]
fn write_seed_corpus() {
    for (target, name, bytes) in seeds() {
        let dir = corpus().join(&target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}
