//! The `agent` process: one robot's learner (or the coordinator of a
//! centralised algorithm) over Zenoh. See `roles::agent` and
//! `docs/protocol.md`.

use clap::Parser;

#[derive(Parser, Debug)]
#[command(name = "agent", version, about = "The agent process of a swarm learning run: one robot's learner")]
struct Cli {
    #[command(flatten)]
    args: roles::agent::AgentArgs,
}

fn main() -> std::process::ExitCode {
    net::init_process_with(Some(net::CLIENT_RUNTIME));
    roles::agent::main(Cli::parse().args)
}
