//! `crash_writer DIR SEED`: a process that does nothing but what an agent
//! and a run directory do to their files, as fast as it can, so that the
//! crash-safety test (`tests/tests/crash_safety.rs`) can kill it
//! with SIGKILL at random moments and check what it left.
//!
//! It loops forever. Each step drives one optimiser [`Group`] (PSO pbest on
//! the noisy sphere, one robot, so no neighbour delivery between processes
//! is needed) a few evaluations, then writes, each with
//! [`write_atomic`](agent::store::write_atomic):
//!
//! * the group's checkpoint ([`Group::checkpoint`]) to
//!   [`checkpoint_path`]`(DIR, 0)`, exactly as an agent does;
//! * `DIR/summary.json`: the step and iteration counts, the history and a
//!   few hundred kilobytes of bulk, so that a write takes a while and a
//!   torn one cannot parse (there is no checksum: only the atomic rename
//!   protects it);
//! * `DIR/best.json`: the best candidate as [`Weights`] of a brait10
//!   controller (the search space has its dimension), once there is one.
//!
//! (A [`RunDir`](engine::rundir::RunDir) refuses a directory that already
//! holds a `summary.json`, and every restarted writer reuses `DIR`, so the
//! files are written with the `write_atomic` that `RunDir::write` calls.)
//!
//! When the group is done, a new one starts with the next seed of the
//! process ([`generation_seed`]). The process prints nothing and never
//! exits unless something fails, and then says what on stderr and exits
//! with status 1.
//!
//! The crash-safety test includes this file as a module to share
//! [`config`], [`generation_seed`] and the file names.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use agent::controllers::ControllerKind;
use agent::noisy_functions::{Function, Noise, NoisyFunction};
use agent::optim::{AlgorithmKind, Group, OptimizerConfig, PsoConfig};
use agent::store::{checkpoint_path, write_atomic};
use engine::rundir::Weights;
use protocol::{Stream, rng_for};
use rand::Rng;

/// The controller whose weights `best.json` holds; its parameter count is
/// the dimension of the search space.
pub const CONTROLLER: ControllerKind = ControllerKind::Brait10;

/// The robot whose checkpoint the writer keeps (of one robot in all).
pub const ROBOT: usize = 0;

/// The results files the writer keeps next to the checkpoint.
pub const SUMMARY: &str = "summary.json";
pub const BEST: &str = "best.json";

/// How many numbers of bulk `summary.json` carries: ~20 characters each
/// pretty-printed, about 400 KB in all.
pub const BULK: usize = 16_384;

/// Evaluations between two rounds of writes.
const EVALUATIONS_PER_STEP: usize = 4;

/// Seeds of successive generations of one process are `SEED + generation`;
/// the test spaces the seeds it gives processes further apart than this.
pub const MAX_GENERATIONS: u64 = 1_000;

/// The optimiser every writer runs: PSO pbest (table 11.1's weights), 8
/// particles in a ring of 3, 6 iterations, so that one generation is some
/// tens of steps and a process meets the end of a group and the start of
/// the next.
pub fn config() -> OptimizerConfig {
    let pso = PsoConfig {
        dimension: CONTROLLER.param_count(),
        population: 8,
        neighbourhood_size: 3,
        iterations: Some(6),
        initial_range: 5.12,
        ..PsoConfig::table_11_1()
    };
    OptimizerConfig::new(pso, AlgorithmKind::Pbest.thesis_default())
}

/// The seed of generation `generation` of a process started with `seed`.
pub fn generation_seed(seed: u64, generation: u64) -> u64 {
    seed.wrapping_add(generation)
}

/// The path of the checkpoint in `dir`.
pub fn checkpoint_file(dir: &Path) -> PathBuf {
    checkpoint_path(dir, ROBOT as protocol::RobotId)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let (dir, seed) = match args.as_slice() {
        [_, dir, seed] => match seed.parse::<u64>() {
            Ok(seed) => (PathBuf::from(dir), seed),
            Err(e) => {
                eprintln!("crash_writer: seed '{seed}' is not a number: {e}");
                return ExitCode::FAILURE;
            }
        },
        _ => {
            eprintln!("usage: crash_writer DIR SEED");
            return ExitCode::FAILURE;
        }
    };
    match run(&dir, seed) {
        Ok(never) => match never {},
        Err(e) => {
            eprintln!("crash_writer: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The writer's loop; returns only on an error.
fn run(dir: &Path, seed: u64) -> Result<std::convert::Infallible, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let config = config();
    let objective = NoisyFunction::new(Function::Sphere, config.pso.dimension, 5.12, Noise::Gaussian { sigma: 0.1 })
        .map_err(|e| e.to_string())?;
    let ckpt = checkpoint_file(dir);
    let mut step: u64 = 0;
    for generation in 0..MAX_GENERATIONS {
        let gen_seed = generation_seed(seed, generation);
        let mut group = Group::new(&config, gen_seed, ROBOT, 1).map_err(|e| e.to_string())?;
        loop {
            // One robot: every update is for this group's own particles.
            for out in group.outbox() {
                group.deliver(&out.update).map_err(|e| format!("generation {generation}: {e}"))?;
            }
            let requests = group.requests();
            if requests.is_empty() {
                if group.done() {
                    break;
                }
                return Err(format!("generation {generation} stalled at step {step}: no request, not done"));
            }
            for r in requests.iter().take(EVALUATIONS_PER_STEP) {
                let mut noise = r.noise(gen_seed);
                let fitness = objective.fitness(&r.params, &mut noise);
                group.tell(r, fitness).map_err(|e| format!("generation {generation}: {e}"))?;
            }
            step += 1;
            write_atomic(&ckpt, &group.checkpoint()).map_err(|e| format!("cannot write {}: {e}", ckpt.display()))?;
            write_results(dir, seed, generation, gen_seed, step, &group)?;
        }
    }
    Err(format!("ran {MAX_GENERATIONS} generations without being killed"))
}

/// `summary.json` and (once the group has a best) `best.json`.
fn write_results(
    dir: &Path,
    seed: u64,
    generation: u64,
    gen_seed: u64,
    step: u64,
    group: &Group,
) -> Result<(), String> {
    let history = group.history();
    let best = history.last().map(|r| &r.best);
    let mut bulk_rng = rng_for(gen_seed, Stream::Evaluation, 0, step);
    let bulk: Vec<f64> = (0..BULK).map(|_| bulk_rng.random::<f64>()).collect();
    let summary = serde_json::json!({
        "seed": seed,
        "generation": generation,
        "generation_seed": gen_seed,
        "step": step,
        "iterations": history.len(),
        "evaluations": group.evaluations(),
        "done": group.done(),
        "best_estimate": best.map(|b| b.stats.mean),
        "history": history,
        "bulk": bulk,
    });
    write_json(&dir.join(SUMMARY), &summary)?;
    if let Some(b) = best {
        let weights = Weights {
            controller: CONTROLLER,
            params: b.params.clone(),
            estimated_fitness: Some(b.stats.mean),
            samples: Some(b.stats.count),
        };
        let weights = serde_json::to_value(&weights).map_err(|e| format!("cannot encode {BEST}: {e}"))?;
        write_json(&dir.join(BEST), &weights)?;
    }
    Ok(())
}

/// Pretty JSON with a final newline, as `RunDir::write_json` writes it.
fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), String> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| format!("cannot encode {}: {e}", path.display()))?;
    text.push('\n');
    write_atomic(path, text.as_bytes()).map_err(|e| format!("cannot write {}: {e}", path.display()))
}
