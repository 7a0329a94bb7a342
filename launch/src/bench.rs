//! `swarm bench`'s command line (`orchestra::transport_bench`), with the
//! hidden roles the bench starts of itself (the pong, the raw pong, the
//! spinner).

use std::path::PathBuf;

use orchestra::transport::Transport;
use orchestra::transport_bench::{self, BenchOptions, floor};

/// Command line of `swarm bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Round trips measured by each ping-pong, after a warm-up of a tenth as many.
    #[arg(long, default_value_t = 5_000)]
    pub round_trips: usize,
    /// Robot (agent) counts of the loop experiments, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1, 4, 8])]
    pub agents: Vec<usize>,
    /// Evaluation span t_e of the loop experiments, seconds (the quick preset's is 8).
    #[arg(long, default_value_t = 4.0)]
    pub evaluation_seconds: f64,
    /// PSO iterations of the loop experiments.
    #[arg(long, default_value_t = 3)]
    pub iterations: u32,
    /// A tiny run for tests: 300 round trips, 1 and 2 agents, one iteration of
    /// 1 s rounds (overrides the four options above).
    #[arg(long)]
    pub quick: bool,
    /// Also run table-11.3-ocbad (25 simulated hours) distributed and
    /// in-process. Takes minutes.
    #[arg(long = "table-11-3")]
    pub table_11_3: bool,
    /// Write the figures to this JSON file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Keep the runs' directories (experiment files, process logs) here
    /// instead of in a temporary directory that is removed at the end.
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// Zenoh links measured (round trips and loops), comma separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Transport::CHOICES.to_vec())]
    pub transports: Vec<Transport>,
    /// Internal: be the client side of the cross-process round trip,
    /// answering pings from the router at ENDPOINT.
    #[arg(long, hide = true, value_name = "ENDPOINT")]
    pub pong: Option<String>,
    /// Internal: the pong uses Zenoh's low-latency transport.
    #[arg(long, hide = true)]
    pub pong_low_latency: bool,
    /// Internal: answer raw frames at ADDR (`tcp/...` or `unix/PATH`).
    #[arg(long, hide = true, value_name = "ADDR")]
    pub raw_pong: Option<String>,
    /// Internal: burn a core until killed.
    #[arg(long, hide = true)]
    pub spin: bool,
    /// Internal: the experiment (key prefix) of the round trip.
    #[arg(long, hide = true, default_value = "bench-rtt")]
    pub pong_experiment: String,
}

/// `swarm bench`, or one of the processes it starts of itself.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    if let Some(endpoint) = &args.pong {
        return transport_bench::pong_process(endpoint, &args.pong_experiment, args.pong_low_latency);
    }
    if let Some(address) = &args.raw_pong {
        return floor::raw_pong(address);
    }
    if args.spin {
        floor::spin();
    }
    transport_bench::run(&BenchOptions {
        round_trips: args.round_trips,
        agents: args.agents.clone(),
        evaluation_seconds: args.evaluation_seconds,
        iterations: args.iterations,
        quick: args.quick,
        table_11_3: args.table_11_3,
        json: args.json.clone(),
        keep: args.keep.clone(),
        transports: args.transports.clone(),
    })
}
