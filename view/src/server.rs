//! The viewer's web server: one static page (HTML, CSS and plain
//! JavaScript embedded in the binary, `view/assets/`) and what it
//! reads: `/events` (server-sent events: `state`, then `frame`s and every
//! change of `state`), `/state.json` (the state now), `/replay.json` (a
//! replay's data).
//!
//! Every page gets the frames through its own slot of a bounded broadcast
//! channel: a page that stops reading (a stalled tab, a stopped process)
//! misses frames and nothing else notices, neither the other pages nor
//! the observer, and so never the run.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Router;
use axum::extract::{Query, State};
use axum::http::{StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::stream::{self, Stream, StreamExt};
use tokio::sync::broadcast;

use super::state::ViewState;

const INDEX: &str = include_str!("../assets/index.html");
const SCRIPT: &str = include_str!("../assets/view.js");
const STYLE: &str = include_str!("../assets/view.css");

/// Frames and state changes a page may fall behind by before it misses
/// some (about a second of frames).
const PAGE_BACKLOG: usize = 32;

/// The longest `/settle` holds a request: long enough for a slow machine
/// to reach an iteration a few minutes away, short enough that a page
/// asked for an iteration the run never reaches still loads.
const MAX_SETTLE: Duration = Duration::from_secs(300);

/// How often `/settle?iteration=` looks at the state.
const SETTLE_POLL: Duration = Duration::from_millis(50);

/// One server-sent event, ready to go.
#[derive(Clone, Debug)]
pub struct Push {
    pub kind: &'static str,
    pub json: Arc<str>,
}

/// What the server shares with the observer (or the replay): the state,
/// the pages' channel, the replay's data.
pub struct Hub {
    state: Mutex<ViewState>,
    pages: broadcast::Sender<Push>,
    replay: Option<Arc<str>>,
}

impl Hub {
    pub fn new(state: ViewState, replay: Option<String>) -> Arc<Hub> {
        let (pages, _) = broadcast::channel(PAGE_BACKLOG);
        Arc::new(Hub { state: Mutex::new(state), pages, replay: replay.map(Arc::from) })
    }

    /// Changes the state (`change` says whether it changed anything) and
    /// tells the pages when it did.
    pub fn update(&self, change: impl FnOnce(&mut ViewState) -> bool) -> bool {
        let mut state = self.state.lock().expect("view state");
        let changed = change(&mut state);
        if changed && self.pages.receiver_count() > 0 {
            let json = serde_json::to_string(&*state).expect("the view state is plain data");
            let _ = self.pages.send(Push { kind: "state", json: json.into() });
        }
        changed
    }

    /// Reads the state.
    pub fn read<R>(&self, f: impl FnOnce(&ViewState) -> R) -> R {
        f(&self.state.lock().expect("view state"))
    }

    /// A copy of the state.
    pub fn state(&self) -> ViewState {
        self.state.lock().expect("view state").clone()
    }

    /// Sends a frame to the pages (dropped when none is open).
    pub fn frame(&self, frame: &protocol::ViewFrame) {
        if self.pages.receiver_count() > 0 {
            let json = serde_json::to_string(frame).expect("frames are plain data");
            let _ = self.pages.send(Push { kind: "frame", json: json.into() });
        }
    }

    /// Pages open now.
    pub fn pages(&self) -> usize {
        self.pages.receiver_count()
    }
}

/// The server's routes over `hub`.
pub fn router(hub: Arc<Hub>) -> Router {
    Router::new()
        .route("/", get(|| async { ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], INDEX) }))
        .route("/view.js", get(|| async { ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], SCRIPT) }))
        .route("/view.css", get(|| async { ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], STYLE) }))
        .route("/events", get(events))
        .route("/state.json", get(state_json))
        .route("/replay.json", get(replay_json))
        .route("/settle", get(settle))
        .with_state(hub)
}

/// Serves `hub` on `listener` until `stop` resolves. Not gracefully: an
/// open page's event stream never ends, and would hold the exit for ever.
pub async fn serve(
    listener: tokio::net::TcpListener,
    hub: Arc<Hub>,
    stop: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    tokio::select! {
        served = axum::serve(listener, router(hub)).into_future() => served,
        () = stop => Ok(()),
    }
}

async fn events(State(hub): State<Arc<Hub>>) -> Sse<impl Stream<Item = Result<Event, std::convert::Infallible>>> {
    let pages = hub.pages.subscribe();
    let first = {
        let state = hub.state.lock().expect("view state");
        serde_json::to_string(&*state).expect("the view state is plain data")
    };
    let first = stream::once(async move { Ok(Event::default().event("state").data(first)) });
    let rest = stream::unfold(pages, |mut pages| async move {
        loop {
            match pages.recv().await {
                Ok(push) => return Some((Ok(Event::default().event(push.kind).data(&*push.json)), pages)),
                // This page fell behind: it misses what it could not take.
                Err(broadcast::error::RecvError::Lagged(_)) => continue,
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        }
    });
    Sse::new(first.chain(rest)).keep_alive(KeepAlive::default())
}

async fn state_json(State(hub): State<Arc<Hub>>) -> Response {
    let json = serde_json::to_string(&hub.state()).expect("the view state is plain data");
    ([(header::CONTENT_TYPE, "application/json")], json).into_response()
}

async fn replay_json(State(hub): State<Arc<Hub>>) -> Response {
    match &hub.replay {
        Some(json) => ([(header::CONTENT_TYPE, "application/json")], json.to_string()).into_response(),
        None => (StatusCode::NOT_FOUND, "this viewer shows a live run, not a replay").into_response(),
    }
}

#[derive(serde::Deserialize)]
struct SettleQuery {
    ms: Option<u64>,
    /// Answer as soon as the swarm is in this iteration (or the run has
    /// ended), before `ms` is up.
    iteration: Option<u32>,
}

/// Answers after `ms` milliseconds (at most [`MAX_SETTLE`]), or sooner
/// once the swarm's iteration (the learning curve's, the least of the
/// robots') is `iteration` or the run has ended. The page asks for it
/// when its address says `?settle=MS` (and `&iteration=N`), which holds
/// its load event, so that a headless browser's `--dump-dom` or
/// `--screenshot` (taken at load) shows the page after that long, or at
/// that point of the run however fast the machine plays it.
async fn settle(State(hub): State<Arc<Hub>>, Query(q): Query<SettleQuery>) -> StatusCode {
    let deadline = tokio::time::Instant::now() + Duration::from_millis(q.ms.unwrap_or(0)).min(MAX_SETTLE);
    let Some(iteration) = q.iteration else {
        tokio::time::sleep_until(deadline).await;
        return StatusCode::NO_CONTENT;
    };
    let reached = |s: &ViewState| s.run_end.is_some() || s.curve.last().is_some_and(|p| p.iteration >= iteration);
    while !hub.read(reached) {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        if left.is_zero() {
            break;
        }
        tokio::time::sleep(SETTLE_POLL.min(left)).await;
    }
    StatusCode::NO_CONTENT
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::{CurvePoint, Mode};

    fn at(iteration: u32) -> CurvePoint {
        CurvePoint { iteration, evaluations: 0, best: 0.0, samples: 1, truth: None }
    }

    /// `/settle?iteration=N` answers when the swarm gets to N, long before
    /// its `ms`, and without it only when `ms` is up.
    #[tokio::test]
    async fn settle_answers_at_the_iteration_or_when_its_time_is_up() {
        let hub = Hub::new(ViewState::new(Mode::Live, "e", "s"), None);
        hub.update(|s| {
            s.curve.push(at(2));
            true
        });
        let later = hub.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(100)).await;
            later.update(|s| {
                s.curve.push(at(3));
                true
            });
        });
        let started = tokio::time::Instant::now();
        let query = SettleQuery { ms: Some(120_000), iteration: Some(3) };
        let answer = tokio::time::timeout(Duration::from_secs(20), settle(State(hub.clone()), Query(query))).await;
        assert_eq!(answer.expect("settle answers once iteration 3 is there"), StatusCode::NO_CONTENT);
        assert!(started.elapsed() >= Duration::from_millis(100), "not before iteration 3: {:?}", started.elapsed());

        let started = tokio::time::Instant::now();
        let query = SettleQuery { ms: Some(300), iteration: Some(9) };
        let answer = tokio::time::timeout(Duration::from_secs(20), settle(State(hub), Query(query))).await;
        assert_eq!(answer.expect("settle answers when its time is up"), StatusCode::NO_CONTENT);
        assert!(started.elapsed() >= Duration::from_millis(300), "held for its ms: {:?}", started.elapsed());
    }
}
