//! `swarm view`: a web page that shows a swarm, live or replayed.
//!
//! * Live (`swarm view --connect tcp/HOST:PORT --experiment NAME`): the
//!   [`observer`] joins the experiment's Zenoh network and listens to the
//!   arena's view stream (`docs/protocol.md`, "The view stream"), the round
//!   messages, progress and liveliness; it publishes nothing.
//! * Replay (`swarm view RUN_DIR`): [`replay`] reads a finished run's files.
//!
//! Either way [`server`] serves one static page (`view/assets/`,
//! embedded) that draws on a canvas, fed by server-sent events (live) or
//! one JSON document (replay); [`state`] is what it shows besides the
//! frames. The page keeps counters in its DOM (frames received and drawn,
//! robots drawn, frames per second, round, iteration, lost robots) that
//! the browser tests read.

pub mod observer;
pub mod replay;
pub mod server;
pub mod state;

use std::path::PathBuf;

use anyhow::Context;

use self::server::Hub;
use self::state::{Level, Mode, ViewState};

/// Where `swarm view` serves its page by default.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8080";

/// Command line of `swarm view`.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    /// A finished run's directory to replay instead of watching a live run.
    #[arg(value_name = "RUN_DIR", conflicts_with_all = ["connect", "experiment", "config"])]
    pub run_dir: Option<PathBuf>,
    /// The Zenoh router of the run to watch (the arena's, by default on the
    /// port `swarm run --port` gave it).
    #[arg(long, value_name = "ENDPOINT", default_value = net::DEFAULT_ROUTER)]
    pub connect: String,
    /// The experiment to watch: its name, the prefix of its keys (by
    /// default the name in `--config`).
    #[arg(long, required_unless_present_any = ["run_dir", "config"])]
    pub experiment: Option<String>,
    /// The watched run's experiment file (a run directory's
    /// `experiment.toml`; `swarm run --view` passes it): the page then
    /// shows which robot hosts which particles.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Where to serve the page (ADDRESS:PORT; port 0 picks a free one).
    #[arg(long, value_name = "ADDR", default_value = DEFAULT_LISTEN)]
    pub listen: String,
}

/// Serves `replay` on `listen` until Ctrl-C (`swarm sim --view`).
pub fn serve_replay(replay: &replay::Replay, listen: &str) -> anyhow::Result<()> {
    let mut state = ViewState::new(Mode::Replay, &replay.experiment, &replay.dir);
    state.set_status(Level::Ok, replay.dir.clone());
    let json = serde_json::to_string(replay).context("cannot write the replay as JSON")?;
    serve(state, Some(json), None, listen, "")
}

/// `swarm view`: serves the page until Ctrl-C.
pub fn run(args: &ViewArgs) -> anyhow::Result<()> {
    let (state, replay, live) = match (&args.run_dir, &args.experiment) {
        (Some(dir), _) => {
            let replay = replay::Replay::load(dir).with_context(|| format!("cannot replay {}", dir.display()))?;
            for note in &replay.notes {
                eprintln!("viewer: {note}");
            }
            let mut state = ViewState::new(Mode::Replay, &replay.experiment, &dir.display().to_string());
            state.set_status(Level::Ok, format!("replay of {}", dir.display()));
            state.curve = replay.curve.clone();
            let json = serde_json::to_string(&replay).context("cannot write the replay as JSON")?;
            (state, Some(json), None)
        }
        (None, _) => {
            let exp = match &args.config {
                Some(path) => Some(
                    engine::Experiment::from_file(path)
                        .with_context(|| format!("cannot read the experiment {}", path.display()))?,
                ),
                None => None,
            };
            let Some(name) = args.experiment.clone().or_else(|| exp.as_ref().map(|e| e.name.clone())) else {
                anyhow::bail!("give a run directory to replay, or --experiment NAME to watch a live run")
            };
            let keys = protocol::KeySpace::new(&name).with_context(|| format!("bad experiment name '{name}'"))?;
            let mut state = ViewState::new(Mode::Live, &name, &args.connect);
            if let Some(exp) = &exp {
                if exp.name != name {
                    eprintln!(
                        "viewer: --config names experiment '{}' but --experiment is '{name}': the particles shown are the file's",
                        exp.name
                    );
                }
                state.set_hosting(exp.learning.hosting(exp.robots), exp.robots);
            }
            (state, None, Some(keys))
        }
    };
    serve(state, replay, live, &args.listen, &args.connect)
}

/// Serves the page on `listen` until Ctrl-C; with `live` keys, observes
/// that experiment at `connect`.
fn serve(
    state: ViewState,
    replay: Option<String>,
    live: Option<protocol::KeySpace>,
    listen: &str,
    connect: &str,
) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let served = runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(listen)
            .await
            .with_context(|| format!("cannot serve the page on {listen}"))?;
        let address = listener.local_addr()?;
        let hub = Hub::new(state, replay);
        println!("viewer: http://{address}/");
        if let Some(keys) = live {
            tokio::spawn(observer::observe(connect.to_string(), keys, hub.clone()));
        }
        server::serve(listener, hub, net::stop_signal()).await.context("the viewer's web server failed")
    });
    // The observer's session and the pages' connections go with the runtime.
    runtime.shutdown_timeout(SHUTDOWN);
    served
}

/// How long the viewer lets its tasks end when it stops.
const SHUTDOWN: std::time::Duration = std::time::Duration::from_millis(300);
