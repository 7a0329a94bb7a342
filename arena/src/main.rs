//! The `arena` process: simulates the robots of one experiment and serves
//! their readings over Zenoh. See `arena::node` and `docs/protocol.md`.

use clap::Parser;

#[derive(Parser, Debug)]
#[command(name = "arena", version, about = "The arena process of a swarm learning run")]
struct Cli {
    #[command(flatten)]
    args: arena::node::ArenaArgs,
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    arena::node::main(Cli::parse().args)
}
