//! What every fuzz target checks, shared so that the seed-corpus replay
//! test (`tests/tests/fuzz_corpus.rs`) and the targets agree. Each check
//! feeds hostile bytes to one decoder of bytes from the network or the
//! disk; a decoder may refuse them, but it must never panic, hang or run
//! out of memory, and what it accepts must be consistent.

//! Built without its default `files` feature (the protocol targets
//! alone), the checks of files are left out (`--cfg no_file_decoders`,
//! which the fuzz build sets through `build.rs`).

use protocol::PROTOCOL_VERSION;

/// A frame with the right version header and `Message` variant `index`,
/// then `body`: the input of the per-message targets.
pub fn framed(index: u8, body: &[u8]) -> Vec<u8> {
    let mut frame = PROTOCOL_VERSION.to_le_bytes().to_vec();
    frame.push(index);
    frame.extend_from_slice(body);
    frame
}

/// A decoded frame is valid and survives a round trip.
pub fn check_frame(frame: &[u8]) {
    if let Ok(message) = protocol::decode(frame) {
        use protocol::Validate;
        assert!(message.validate().is_ok(), "decode returned an invalid message");
        let again = protocol::decode(&protocol::encode(&message)).expect("a decoded message encodes and decodes");
        assert_eq!(again, message, "a decoded message changed in a round trip");
    }
}

#[cfg(not(no_file_decoders))]
/// The experiment checkpoints are read for: the quick preset (4 robots).
fn experiment() -> &'static engine::Experiment {
    static EXP: std::sync::OnceLock<engine::Experiment> = std::sync::OnceLock::new();
    EXP.get_or_init(|| engine::Experiment::preset("quick").expect("the quick preset loads"))
}

#[cfg(not(no_file_decoders))]
/// A checkpoint file as an agent reads it when it restarts (robot 1 of the
/// quick preset) and as the launcher reads a dead agent's: resume the
/// session, then use it.
pub fn check_checkpoint(bytes: &[u8]) {
    let exp = experiment();
    if let Ok(session) = agent::session::AgentSession::resume(1, exp.robots, exp.seed, &exp.learning, bytes) {
        let again = session.checkpoint().expect("a robot's session holds particles");
        let _ = session.final_history();
        let _ = agent::optim::Group::restore(&again).expect("a restored group checkpoints and restores");
    }
    let _ = engine::outcome::checkpoint_history(exp, 1, bytes);
}

#[cfg(not(no_file_decoders))]
/// A resume point as an agent reads it when every role restarts (robot 1
/// of the quick preset): resume the session in the ring, then leave a
/// resume point again, which resumes the same.
pub fn check_resume_point(bytes: &[u8]) {
    let exp = experiment();
    if let Ok((session, round)) = agent::session::AgentSession::resume_at(1, exp.robots, exp.seed, &exp.learning, bytes)
    {
        let again = session.resume_point(round).expect("a resumed session is in the ring and holds particles");
        let (back, r) = agent::session::AgentSession::resume_at(1, exp.robots, exp.seed, &exp.learning, &again)
            .expect("a resume point it wrote resumes");
        assert_eq!(r, round, "a resume point changed its round");
        assert_eq!(back.checkpoint(), session.checkpoint(), "a resume point changed its state");
        let _ = session.final_history();
    }
}

#[cfg(not(no_file_decoders))]
/// A checkpoint whose header is right for `body` (magic, version, length,
/// hash): the fuzzer's bytes reach the body's decoder and the consistency
/// checks, past the checksum that random bytes never pass.
pub fn with_header(body: &[u8]) -> Vec<u8> {
    use agent::optim::checkpoint::{FORMAT_VERSION, MAGIC, fnv1a64};
    let mut bytes = MAGIC.to_vec();
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&fnv1a64(body).to_le_bytes());
    bytes.extend_from_slice(body);
    bytes
}

#[cfg(not(no_file_decoders))]
/// An experiment file: parsed and validated, then what `swarm run` does
/// before it starts anything (its budget, its TOML read back).
pub fn check_experiment(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    if let Ok(exp) = engine::Experiment::from_toml(text, "fuzz") {
        let _ = exp.budget();
        let _ = exp.learning.check_learnable();
        let back = engine::Experiment::from_toml(&exp.to_toml(), "fuzz round trip")
            .expect("a valid experiment's TOML reads back");
        assert_eq!(back.to_toml(), exp.to_toml(), "an experiment changed in a TOML round trip");
    }
}

#[cfg(not(no_file_decoders))]
/// An arena file: parsed and validated, then read back from its TOML.
pub fn check_arena(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    if let Ok(env) = arena::environment::Environment::from_toml(text) {
        let back = arena::environment::Environment::from_toml(&env.to_toml()).expect("a valid arena's TOML reads back");
        assert_eq!(back.to_toml(), env.to_toml(), "an arena changed in a TOML round trip");
    }
}
