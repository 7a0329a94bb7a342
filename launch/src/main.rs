//! `swarm`: the command-line front door of the project.
//!
//! Every subcommand is a thin shell over a library: it parses arguments,
//! calls the core, and reports. Errors carry context and say which value was
//! wrong.

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(name = "swarm", version, about = "Distributed multi-robot learning with Particle Swarm Optimization")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {}
}
