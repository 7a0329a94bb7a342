//! The `arena` process: simulates the robots of one experiment and serves
//! their readings over Zenoh. See `roles::arena` and `docs/protocol.md`.

use clap::Parser;

#[derive(Parser, Debug)]
#[command(name = "arena", version, about = "The arena process of a swarm learning run")]
struct Cli {
    #[command(flatten)]
    args: roles::arena::ArenaArgs,
}

fn main() -> std::process::ExitCode {
    net::init_process();
    roles::arena::main(Cli::parse().args)
}
