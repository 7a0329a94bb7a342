//! `swarm`: the command-line front door of the project.
//!
//! Every subcommand is a thin shell over a library: it parses arguments,
//! calls the core, and reports. Errors carry context and say which value was
//! wrong.

mod bench;
mod bench_fn;
mod certs_cmd;
mod collect;
mod compose;
mod run;
mod sim_cmd;
mod study_cmd;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(name = "swarm", version, about = "Distributed multi-robot learning with Particle Swarm Optimization")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a learning experiment (arena and agents as processes, or --in-process)
    Run(run::RunArgs),
    /// The docker-compose file of an experiment: the arena, one container
    /// per agent, the coordinator and the collector (`deploy/`)
    Compose(compose::ComposeArgs),
    /// Watch a run whose roles were started elsewhere (containers, other
    /// hosts) and write its results as `swarm run` does
    Collect(collect::CollectArgs),
    /// List the shipped experiments with their evaluation budgets (eqs 5.1, 5.2)
    Presets,
    /// Many runs over a grid of conditions, in parallel and resumable; their
    /// tables, plots and report (`swarm study --list`)
    Study(study_cmd::StudyArgs),
    /// Simulate robots with a fixed controller and write their trajectories
    Sim(sim_cmd::SimArgs),
    /// Run one optimiser on a noisy benchmark function
    BenchFn(study::function_runs::OneRun),
    /// The noisy benchmark table of the five algorithms
    BenchFnTable(study::function_runs::Table),
    /// Measure the transport, the distributed loop and the in-process engine
    Bench(bench::BenchArgs),
    /// Watch a running experiment in a web page, or replay a finished run
    View(view::ViewArgs),
    /// The CA, a certificate per role and the router's access control of a
    /// secured swarm (docs/security.md)
    Certs(certs_cmd::CertsArgs),
    /// The arena process (what `swarm run` starts; same as the `arena` binary)
    #[command(hide = true)]
    Arena(roles::arena::ArenaArgs),
    /// An agent process (what `swarm run` starts; same as the `agent` binary)
    #[command(hide = true)]
    Agent(roles::agent::AgentArgs),
    /// A bare Zenoh router (what `swarm run` starts when the arena may be
    /// killed, so that the network outlives it); runs until killed
    #[command(hide = true)]
    Router(RouterArgs),
}

/// Command line of the router role.
#[derive(clap::Args, Debug)]
struct RouterArgs {
    /// Accepted for symmetry with the other roles (the router reads nothing).
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    #[command(flatten)]
    zenoh: net::ZenohArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    // An agent, and the bench's stand-in for one, routes nothing: it gets
    // the client runtime (net::CLIENT_RUNTIME); every other command keeps
    // zenoh's defaults.
    let client = match &cli.command {
        Command::Agent(_) => true,
        Command::Bench(a) => a.pong.is_some(),
        _ => false,
    };
    net::init_process_with(client.then_some(net::CLIENT_RUNTIME));
    // A command that only prints ends quietly when its reader goes away
    // (`swarm study --list | head`), as Unix tools do. The networked ones
    // keep Rust's ignored SIGPIPE, so that a closed socket is an error to
    // handle rather than the death of the launcher or a role.
    if matches!(
        cli.command,
        Command::Presets
            | Command::Compose(_)
            | Command::Study(_)
            | Command::BenchFn(_)
            | Command::BenchFnTable(_)
            | Command::Certs(_)
    ) || matches!(&cli.command, Command::Sim(a) if a.view.is_none())
    {
        // SAFETY: called before any thread starts; SIG_DFL is a valid disposition.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    let result = match cli.command {
        Command::Run(a) if a.in_process => orchestra::run::in_process(&a.options()),
        Command::Run(a) => orchestra::distributed::run(&a.options()),
        Command::Presets => run::list_presets(),
        Command::Compose(a) => orchestra::compose::run(&a.options()),
        Command::Collect(a) => orchestra::collect::run(&a.options()),
        Command::Study(a) => study_cmd::run(&a),
        Command::Sim(a) => sim_cmd::run(&a),
        Command::BenchFn(a) => bench_fn::run(&a),
        Command::BenchFnTable(a) => bench_fn::run_table(&a),
        Command::Bench(a) => bench::run(&a),
        Command::View(a) => view::run(&a),
        Command::Certs(a) => orchestra::certs::run(&a.options()),
        Command::Arena(a) => return roles::arena::main(a),
        Command::Agent(a) => return roles::agent::main(a),
        Command::Router(a) => orchestra::system::run_router(&a.zenoh),
    };
    if let Err(e) = result {
        // Print the chain ourselves: with RUST_BACKTRACE set, returning the
        // error from main would print a backtrace nobody asked for.
        eprintln!("error: {e}");
        for cause in e.chain().skip(1) {
            eprintln!("  caused by: {cause}");
        }
        return std::process::ExitCode::FAILURE;
    }
    std::process::ExitCode::SUCCESS
}
