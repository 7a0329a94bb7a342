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
    net::init_process();
    arena::node::main(Cli::parse().args)
}
