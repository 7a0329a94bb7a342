//! The viewer's Zenoh side: an observer of one experiment. It joins the
//! network as a client, listens to the view stream, the round messages,
//! progress, the end of the run and every liveliness token, and declares
//! nothing but its own token (`alive/viewer/<pid>`): it publishes no
//! message, so a run cannot tell whether it is watched.
//!
//! It says on the page and on the terminal, within seconds, when the router
//! cannot be reached (a wrong port) or nothing of the experiment arrives (a
//! wrong name, naming the experiments it does see).

use std::sync::Arc;
use std::time::Duration;

use net::{Bus, Event, Events, Liveliness, Mode, ZenohArgs};
use protocol::{KeySpace, Message};
use tokio::time::Instant;

use super::server::Hub;
use super::state::Level;

/// How long one attempt to reach the router lasts, ms.
const CONNECT_ATTEMPT_MS: u64 = 2_000;
/// How long the observer waits between attempts.
const RETRY: Duration = Duration::from_secs(1);
/// How long it waits for anything of the experiment before it says so.
pub const NOTHING_HEARD: Duration = Duration::from_secs(3);
/// How often it looks at the time when nothing arrives.
const TICK: Duration = Duration::from_millis(250);

/// Prints each new status on the terminal.
fn say(hub: &Hub, level: Level, text: String) {
    if hub.update(|s| s.set_status(level, text.clone())) {
        let tag = match level {
            Level::Ok => "viewer",
            Level::Waiting => "viewer",
            Level::Error => "viewer: problem",
        };
        eprintln!("{tag}: {text}");
    }
}

/// Watches the experiment of `keys` at `endpoint` for ever (until the
/// task is dropped), feeding `hub`.
pub async fn observe(endpoint: String, keys: KeySpace, hub: Arc<Hub>) {
    let origin = Instant::now();
    let args =
        ZenohArgs { connect: vec![endpoint.clone()], connect_timeout_ms: CONNECT_ATTEMPT_MS, ..Default::default() };
    let bus = loop {
        say(&hub, Level::Waiting, format!("connecting to {endpoint}"));
        match Bus::open(&args, Mode::Client, keys.clone()).await {
            Ok(bus) => break bus,
            Err(e) => {
                say(
                    &hub,
                    Level::Error,
                    format!(
                        "cannot reach a zenoh router at {endpoint} ({e}): is the port right and the run started? retrying"
                    ),
                );
                tokio::time::sleep(RETRY).await;
            }
        }
    };
    if let Err(e) = watch(&bus, &keys, &endpoint, &hub, origin).await {
        say(&hub, Level::Error, format!("lost the network: {e}"));
    }
    bus.close().await;
}

async fn watch(bus: &Bus, keys: &KeySpace, endpoint: &str, hub: &Hub, origin: Instant) -> Result<(), net::NetError> {
    let mut events = Events::new();
    let _subscriptions = [
        bus.subscribe_into(keys.view_frame(), &events).await?,
        bus.subscribe_into(keys.view_layout(), &events).await?,
        bus.subscribe_into(keys.round_start(), &events).await?,
        bus.subscribe_into(keys.round_end(), &events).await?,
        bus.subscribe_into(keys.run_end(), &events).await?,
        bus.subscribe_into(keys.all_progress(), &events).await?,
    ];
    let _live = bus.watch_into(keys.all_alive(), &events).await?;
    let arenas = bus.watch(KeySpace::every_arena()).await?;
    let _token = bus.token(keys.alive_viewer(u64::from(std::process::id()))).await?;
    let connected = Instant::now();
    let name = keys.prefix().trim_start_matches("swarm/").to_string();
    say(hub, Level::Waiting, format!("connected to {endpoint}; waiting for experiment '{name}'"));
    let mut last_frame: Option<Instant> = None;
    loop {
        let now = || origin.elapsed().as_secs_f64();
        match events.next_before(Instant::now() + TICK).await {
            Some(Event::Message(received)) => {
                if let Message::View(frame) = &received.message {
                    last_frame = Some(Instant::now());
                    hub.frame(frame);
                }
                hub.update(|s| s.message(now(), &received.message));
            }
            Some(Event::Live(change)) => {
                let (key, alive) = match &change {
                    Liveliness::Alive(k) => (k, true),
                    Liveliness::Gone(k) => (k, false),
                };
                hub.update(|s| s.liveliness(now(), keys, key, alive));
            }
            None => {}
        }
        while let Some(change) = arenas.try_next()? {
            let (key, alive) = match &change {
                Liveliness::Alive(k) => (k, true),
                Liveliness::Gone(k) => (k, false),
            };
            if let Some(other) = KeySpace::experiment_of(key).filter(|e| *e != name).map(str::to_string) {
                hub.update(
                    |s| if alive { s.other_experiments.insert(other) } else { s.other_experiments.remove(&other) },
                );
            }
        }
        let frame_recent = last_frame.is_some_and(|t| t.elapsed() <= NOTHING_HEARD);
        let waited = connected.elapsed() >= NOTHING_HEARD;
        if let Some((level, text)) = hub.read(|s| status(s, &name, endpoint, frame_recent, waited)) {
            say(hub, level, text);
        }
    }
}

/// What the viewer says of itself, from what it heard (`None`: nothing new
/// to say yet).
fn status(
    state: &super::state::ViewState,
    name: &str,
    endpoint: &str,
    frame_recent: bool,
    waited: bool,
) -> Option<(Level, String)> {
    Some(if let Some(end) = state.run_end {
        let how = if end.completed { "completed" } else { "was stopped" };
        (Level::Ok, format!("the run {how} after {} rounds", end.rounds))
    } else if !state.heard() {
        if !waited {
            return None;
        }
        let others = if state.other_experiments.is_empty() {
            "no arena is on this network".to_string()
        } else {
            let list: Vec<&str> = state.other_experiments.iter().map(String::as_str).collect();
            format!("arenas on this network: {}", list.join(", "))
        };
        (
            Level::Error,
            format!(
                "connected to {endpoint}, but nothing of experiment '{name}' arrived in {} s: is the name right? ({others})",
                NOTHING_HEARD.as_secs()
            ),
        )
    } else if !state.arena_alive && state.arena_seen {
        (Level::Error, "the arena is gone; waiting for it to come back".to_string())
    } else if !frame_recent && state.arena_alive {
        (Level::Waiting, "the arena is up; no frame lately (between rounds, or its view stream is off)".to_string())
    } else {
        (Level::Ok, format!("watching '{name}' at {endpoint}"))
    })
}
