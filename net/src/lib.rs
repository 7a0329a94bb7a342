//! The Zenoh transport of the process shells (arena, agent, launcher).
//!
//! This crate is the only one that talks to Zenoh. It gives the shells:
//! * [`ZenohArgs`], the one CLI struct every binary flattens (`--mode`,
//!   `--connect`, `--listen`, `--multicast-scouting`, `--lease-ms`, and
//!   TLS with mutual authentication and a router's access control:
//!   `--tls-ca`, `--tls-cert`, `--tls-key`, `--access-control`; plain TCP
//!   beyond loopback gets a one-line warning);
//! * [`Bus`], an open session bound to one experiment's [`KeySpace`], with
//!   typed publishers ([`Pub`]) and subscribers ([`Sub`]) that encode and
//!   decode through `protocol::codec`, counting rejected frames;
//! * liveliness tokens and a watcher ([`LiveWatch`]) that reports processes
//!   appearing and disappearing.
//!
//! Every wait takes a deadline: nothing here can block forever.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use protocol::{KeySpace, Message, RejectCounter, RejectCounts};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;

pub use zenoh;

/// Zenoh session mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Peer,
    Client,
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// An experiment file as a role process reads it: the header every role
/// needs (the experiment's name, giving its key space; seed; robots) and
/// the role's own part `T` (the sections it reads; the rest is ignored).
#[derive(Debug)]
pub struct RoleConfig<T> {
    pub keys: KeySpace,
    pub seed: u64,
    pub robots: usize,
    pub part: T,
}

#[derive(serde::Deserialize)]
struct Header {
    name: String,
    #[serde(default = "default_seed")]
    seed: u64,
    robots: usize,
}

fn default_seed() -> u64 {
    1
}

/// An experiment file a role could not use.
#[derive(Debug, thiserror::Error)]
#[error("cannot read experiment file {path}: {reason}")]
pub struct RoleConfigError {
    pub path: String,
    pub reason: String,
}

/// Reads the experiment file at `path` for a role whose own part is `T`.
pub fn read_role_config<T: serde::de::DeserializeOwned>(
    path: &std::path::Path,
) -> Result<RoleConfig<T>, RoleConfigError> {
    let fail = |reason: String| RoleConfigError { path: path.display().to_string(), reason };
    let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
    let header: Header = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
    let part: T = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
    let keys = KeySpace::new(&header.name).map_err(|e| fail(e.to_string()))?;
    Ok(RoleConfig { keys, seed: header.seed, robots: header.robots, part })
}

/// Default loopback endpoint of the router (the arena, by default).
pub const DEFAULT_ROUTER: &str = "tcp/127.0.0.1:7447";

/// Network options shared by every binary (flatten into its CLI).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ZenohArgs {
    /// Zenoh mode; each binary has its own default (arena: router, others: client).
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoint(s) to connect to, e.g. tcp/10.0.0.2:7447 (repeatable).
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint(s) to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Enable multicast scouting (off by default: explicit endpoints are
    /// predictable, work in containers and never cross experiments).
    #[arg(long)]
    pub multicast_scouting: bool,
    /// Transport lease in milliseconds: how long a silent peer is trusted.
    #[arg(long, value_name = "MS")]
    pub lease_ms: Option<u64>,
    /// How long a client keeps trying to reach its router at start, ms.
    #[arg(long, value_name = "MS", default_value_t = 10_000)]
    pub connect_timeout_ms: u64,
    /// TLS with mutual authentication: the experiment's CA certificate
    /// (PEM); with it, `--tls-cert` and `--tls-key`, and `tls/` endpoints.
    #[arg(long, value_name = "FILE", requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<PathBuf>,
    /// This process's certificate (PEM), signed by the CA.
    #[arg(long, value_name = "FILE", requires = "tls_ca")]
    pub tls_cert: Option<PathBuf>,
    /// This process's private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_ca")]
    pub tls_key: Option<PathBuf>,
    /// A router's access control (zenoh's `access_control` section, JSON5,
    /// e.g. the one `swarm certs` writes).
    #[arg(long, value_name = "FILE")]
    pub access_control: Option<PathBuf>,
    /// Zenoh's low-latency unicast transport: a message is written to the
    /// socket by the thread that sends it (no batching pipeline, one thread
    /// hand-off fewer each way) and QoS is off (priorities are not used;
    /// every publication blocks until written, whatever its congestion
    /// control). Both ends of a link must ask for it, or they fall back to
    /// the default transport; the launcher gives it to every role at once.
    #[arg(long)]
    pub low_latency: bool,
}

/// What went wrong on the network.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("invalid zenoh option {key}={value}: {reason}")]
    Config { key: &'static str, value: String, reason: String },
    #[error("cannot open zenoh session ({mode}, connect {connect:?}, listen {listen:?})")]
    Open { mode: &'static str, connect: Vec<String>, listen: Vec<String>, source: zenoh::Error },
    #[error("cannot declare {what} on '{key}'")]
    Declare { what: &'static str, key: String, source: zenoh::Error },
    #[error("cannot publish on '{key}'")]
    Put { key: String, source: zenoh::Error },
    #[error("subscription on '{key}' closed")]
    Closed { key: String },
    #[error(
        "message on '{key}' is {bytes} bytes, more than the {max} zenoh's low-latency transport carries (it does not \
         fragment); use a link without --low-latency (swarm run --transport unix or tcp)"
    )]
    TooLarge { key: String, bytes: usize, max: usize },
}

/// The largest frame a publisher sends over the low-latency transport: it
/// writes each message as one batch and does not fragment, and a batch is
/// at most 65,535 bytes (zenoh's `batch_size`) including the message's
/// headers and key, which this leaves room for.
pub const LOW_LATENCY_MAX_FRAME: usize = 65_535 - 1_024;

/// The tracing filter of every process when `RUST_LOG` is not set:
/// warnings and errors, without the warning zenoh's Unix-socket link gives
/// for every client connection (a client socket has no path; zenoh names
/// it with a UUID and goes on).
pub const LOG_FILTER: &str = "warn,zenoh_link_unixsock_stream=error";

/// What every process does first: logs go to standard error through
/// [`LOG_FILTER`] unless `RUST_LOG` says otherwise, and zenoh's runtimes
/// are its defaults unless `ZENOH_RUNTIME` sets them. For the arena and
/// every command but an agent: the router must keep them (see
/// [`CLIENT_RUNTIME`]).
pub fn init_process() {
    init_process_with(None)
}

/// Zenoh's runtime settings for a process that routes nothing (an agent):
/// its receive and accept tasks handed over to the application runtime,
/// which gets two workers so that a callback blocking on a publication
/// cannot stall the only one. The router (the arena) keeps zenoh's
/// defaults: forwarding a large message with blocking congestion control
/// waits on the receiving thread, which handed over would hold back every
/// other link (docs/decisions.md, "Transport").
pub const CLIENT_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), app: (worker_threads: 2))";

/// [`init_process`], with `runtime` as zenoh's runtime settings unless
/// `ZENOH_RUNTIME` already names some (`ZENOH_RUNTIME='()'` restores
/// zenoh's defaults). Call it first in `main`, before any thread starts.
pub fn init_process_with(runtime: Option<&str>) {
    if let Some(runtime) = runtime
        && std::env::var_os(ZENOH_RUNTIME_ENV).is_none()
    {
        // SAFETY: called first in `main`, while the process has one thread,
        // so nothing reads the environment concurrently.
        unsafe { std::env::set_var(ZENOH_RUNTIME_ENV, runtime) };
    }
    init_tracing();
}

/// The environment variable zenoh reads its runtime settings from.
const ZENOH_RUNTIME_ENV: &str = "ZENOH_RUNTIME";

fn init_tracing() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| LOG_FILTER.into()))
        .with_writer(std::io::stderr)
        .init();
}

impl ZenohArgs {
    /// Builds the zenoh configuration. `default_mode` applies when `--mode`
    /// is absent; `default_listen` when `--listen` is absent and the mode is
    /// router; clients with no `--connect` connect to [`DEFAULT_ROUTER`].
    pub fn config(&self, default_mode: Mode) -> Result<(zenoh::Config, Mode, Vec<String>, Vec<String>), NetError> {
        let mode = self.mode.unwrap_or(default_mode);
        let mut listen = self.listen.clone();
        let mut connect = self.connect.clone();
        if mode == Mode::Router && listen.is_empty() {
            listen.push(DEFAULT_ROUTER.to_string());
        }
        if mode == Mode::Client && connect.is_empty() {
            connect.push(DEFAULT_ROUTER.to_string());
        }
        let mut c = zenoh::Config::default();
        let mut set = |key: &'static str, value: String| {
            c.insert_json5(key, &value).map_err(|e| NetError::Config { key, value, reason: e.to_string() })
        };
        set("mode", format!("\"{}\"", mode.as_str()))?;
        set("scouting/multicast/enabled", self.multicast_scouting.to_string())?;
        let list = |v: &[String]| format!("[{}]", v.iter().map(|e| format!("\"{e}\"")).collect::<Vec<_>>().join(","));
        if !listen.is_empty() {
            set("listen/endpoints", list(&listen))?;
        }
        if !connect.is_empty() {
            set("connect/endpoints", list(&connect))?;
            // Wait for the router instead of failing at once (client default is
            // 0), so processes may start in any order.
            set("connect/timeout_ms", self.connect_timeout_ms.to_string())?;
        }
        if let Some(ms) = self.lease_ms {
            set("transport/link/tx/lease", ms.to_string())?;
        }
        if self.low_latency {
            // Zenoh refuses low latency with QoS on ('qos' and 'lowlatency'
            // options are incompatible).
            set("transport/unicast/lowlatency", "true".into())?;
            set("transport/unicast/qos/enabled", "false".into())?;
        }
        if let (Some(ca), Some(cert), Some(key)) = (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            let path = |p: &PathBuf| format!("{:?}", p.display().to_string());
            set("transport/link/tls/root_ca_certificate", path(ca))?;
            set("transport/link/tls/enable_mtls", "true".into())?;
            // The same identity both ways: a router listens with it, a client connects with it.
            set("transport/link/tls/listen_certificate", path(cert))?;
            set("transport/link/tls/listen_private_key", path(key))?;
            set("transport/link/tls/connect_certificate", path(cert))?;
            set("transport/link/tls/connect_private_key", path(key))?;
        }
        if let Some(file) = &self.access_control {
            let text = std::fs::read_to_string(file).map_err(|source| NetError::Read { path: file.clone(), source })?;
            set("access_control", text)?;
        }
        for endpoint in &listen {
            if let Some(warning) = plain_listen_warning(endpoint) {
                tracing::warn!("{warning}");
            }
        }
        Ok((c, mode, connect, listen))
    }
}

/// The one-line warning for a router that listens on `endpoint` beyond
/// loopback without TLS (`None` for TLS, loopback, or a form not understood).
pub fn plain_listen_warning(endpoint: &str) -> Option<String> {
    let address = endpoint.strip_prefix("tcp/")?;
    let host = address.rsplit_once(':').map_or(address, |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let loopback = match host.parse::<std::net::IpAddr>() {
        Ok(ip) => ip.is_loopback(),
        Err(_) => host == "localhost",
    };
    (!loopback).then(|| {
        format!(
            "listening on {endpoint} without TLS: anyone who reaches it can read every key and publish any robot's \
             messages (see docs/security.md: swarm certs, --tls-ca)"
        )
    })
}

/// Quality of service of a key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Qos {
    /// Per-step traffic (readings, commands): express, real-time priority,
    /// blocking congestion control, because a dropped message would stall a
    /// lockstep step.
    Step,
    /// Per-round traffic (round start/end, ready, reports, assignments):
    /// reliable and blocking, interactive priority, batched.
    Round,
    /// Progress for people: may be dropped under load.
    Telemetry,
}

/// The rejected frames of one session and the origin of the times its
/// rate-limited log is given (the protocol crate reads no clock).
struct Rejects {
    counter: RejectCounter,
    origin: std::time::Instant,
}

impl Rejects {
    fn decode(&self, key: &str, frame: &[u8]) -> Option<Message> {
        self.counter.decode(key, frame, self.origin.elapsed())
    }
}

/// An open session bound to one experiment.
#[derive(Clone)]
pub struct Bus {
    session: zenoh::Session,
    keys: KeySpace,
    rejects: Arc<Rejects>,
    /// The largest frame a publisher may send (low latency only).
    max_frame: Option<usize>,
}

impl Bus {
    /// Opens a session. Returns within `connect_timeout_ms` or with an error.
    pub async fn open(args: &ZenohArgs, default_mode: Mode, keys: KeySpace) -> Result<Bus, NetError> {
        let (config, mode, connect, listen) = args.config(default_mode)?;
        let session = zenoh::open(config).await.map_err(|e| NetError::Open {
            mode: mode.as_str(),
            connect: connect.clone(),
            listen: listen.clone(),
            source: e,
        })?;
        let rejects = Rejects { counter: RejectCounter::new(), origin: std::time::Instant::now() };
        let max_frame = args.low_latency.then_some(LOW_LATENCY_MAX_FRAME);
        Ok(Bus { session, keys, rejects: Arc::new(rejects), max_frame })
    }

    pub fn keys(&self) -> &KeySpace {
        &self.keys
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Frames rejected by this process's decoders so far.
    pub fn rejected(&self) -> u64 {
        self.rejects.counter.rejected()
    }

    /// Frames rejected by this process's decoders so far, by reason.
    pub fn reject_counts(&self) -> RejectCounts {
        self.rejects.counter.counts()
    }

    /// Declares a typed publisher on `key`.
    pub async fn publisher(&self, key: String, qos: Qos) -> Result<Pub, NetError> {
        let (cc, prio, express) = match qos {
            Qos::Step => (CongestionControl::Block, Priority::RealTime, true),
            Qos::Round => (CongestionControl::Block, Priority::InteractiveHigh, false),
            Qos::Telemetry => (CongestionControl::Drop, Priority::DataLow, false),
        };
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(cc)
            .priority(prio)
            .express(express)
            .await
            .map_err(|e| NetError::Declare { what: "publisher", key: key.clone(), source: e })?;
        Ok(Pub { key, publisher, max_frame: self.max_frame })
    }

    /// Subscribes to a key expression (wildcards allowed).
    pub async fn subscribe(&self, key_expr: String) -> Result<Sub, NetError> {
        let subscriber = self.session.declare_subscriber(key_expr.clone()).await.map_err(|e| NetError::Declare {
            what: "subscriber",
            key: key_expr.clone(),
            source: e,
        })?;
        Ok(Sub { key_expr, subscriber, rejects: self.rejects.clone() })
    }

    /// Subscribes to a key expression with a handler that runs in zenoh's
    /// receive thread for every valid message (bad frames are counted and
    /// skipped). For the per-step path: answering where the message arrives
    /// saves the hand-off to another thread, which is most of a step's cost.
    /// The handler must be quick and must not block on this process's other
    /// tasks.
    pub async fn subscribe_with(
        &self,
        key_expr: String,
        handler: impl Fn(Received) + Send + Sync + 'static,
    ) -> Result<CallbackSub, NetError> {
        let rejects = self.rejects.clone();
        let subscriber = self
            .session
            .declare_subscriber(key_expr.clone())
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_string();
                let bytes = sample.payload().to_bytes();
                if let Some(message) = rejects.decode(&key, &bytes) {
                    handler(Received { key, message });
                }
            })
            .await
            .map_err(|e| NetError::Declare { what: "subscriber", key: key_expr.clone(), source: e })?;
        Ok(CallbackSub { _subscriber: subscriber })
    }

    /// Subscribes to a key expression, delivering every valid message into
    /// `events` from zenoh's receive thread (no forwarding task): the one
    /// queue a shell's state machine is fed from. Dropping the returned
    /// handle undeclares the subscription.
    pub async fn subscribe_into(&self, key_expr: String, events: &Events) -> Result<CallbackSub, NetError> {
        let tx = events.sender();
        self.subscribe_with(key_expr, move |received| {
            let _ = tx.send(Event::Message(received));
        })
        .await
    }

    /// Watches liveliness tokens matching `key_expr` (those that exist
    /// already too), delivering each change into `events`.
    pub async fn watch_into(&self, key_expr: String, events: &Events) -> Result<LiveCallback, NetError> {
        let tx = events.sender();
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber(key_expr.clone())
            .history(true)
            .callback(move |sample| {
                let _ = tx.send(Event::Live(to_change(&sample)));
            })
            .await
            .map_err(|e| NetError::Declare { what: "liveliness subscriber", key: key_expr.clone(), source: e })?;
        Ok(LiveCallback { _subscriber: subscriber })
    }

    /// Declares a liveliness token; the process is seen alive while it is held.
    pub async fn token(&self, key: String) -> Result<zenoh::liveliness::LivelinessToken, NetError> {
        self.session.liveliness().declare_token(key.clone()).await.map_err(|e| NetError::Declare {
            what: "liveliness token",
            key,
            source: e,
        })
    }

    /// Watches liveliness tokens matching `key_expr`, including those that
    /// already exist.
    pub async fn watch(&self, key_expr: String) -> Result<LiveWatch, NetError> {
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber(key_expr.clone())
            .history(true)
            .await
            .map_err(|e| NetError::Declare { what: "liveliness subscriber", key: key_expr.clone(), source: e })?;
        Ok(LiveWatch { key_expr, subscriber })
    }

    /// Closes the session, flushing what is queued, and logs the rejected
    /// frames not logged yet and the session's counts (if it rejected any:
    /// `rejected frames this session: total N (...)`).
    pub async fn close(self) {
        let _ = self.session.close().await;
        self.rejects.counter.flush(self.rejects.origin.elapsed());
    }
}

/// A typed publisher.
pub struct Pub {
    key: String,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// The largest frame it may send (the low-latency transport's limit).
    max_frame: Option<usize>,
}

impl Pub {
    pub async fn send(&self, message: &Message) -> Result<(), NetError> {
        self.publisher.put(self.frame(message)?).await.map_err(|e| NetError::Put { key: self.key.clone(), source: e })
    }

    /// Sends from synchronous code (a [`Bus::subscribe_with`] handler),
    /// without an async runtime.
    pub fn send_now(&self, message: &Message) -> Result<(), NetError> {
        self.publisher.put(self.frame(message)?).wait().map_err(|e| NetError::Put { key: self.key.clone(), source: e })
    }

    /// The encoded message, refused if the link cannot carry it (zenoh
    /// would drop it with a log line only).
    fn frame(&self, message: &Message) -> Result<Vec<u8>, NetError> {
        let frame = protocol::encode(message);
        match self.max_frame {
            Some(max) if frame.len() > max => {
                Err(NetError::TooLarge { key: self.key.clone(), bytes: frame.len(), max })
            }
            _ => Ok(frame),
        }
    }

    /// Whether any subscriber matches this publisher now (the slow-joiner
    /// check: data sent before a subscriber exists is lost).
    pub async fn has_subscribers(&self) -> bool {
        self.publisher.matching_status().await.map(|s| s.matching()).unwrap_or(false)
    }

    pub fn key(&self) -> &str {
        &self.key
    }
}

/// A subscription whose handler runs in zenoh's receive thread; dropping it
/// undeclares it.
pub struct CallbackSub {
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// A liveliness watch whose changes go into an [`Events`] queue; dropping
/// it undeclares it.
pub struct LiveCallback {
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// What reaches a shell: a message with its key, or a liveliness change.
#[derive(Debug, Clone)]
pub enum Event {
    Message(Received),
    Live(Liveliness),
}

/// The one queue a shell reads its [`Event`]s from, filled by
/// [`Bus::subscribe_into`] and [`Bus::watch_into`] from zenoh's receive
/// thread. Unbounded: the protocol bounds what is in flight (one reading
/// per robot per step, one round message per learner per round).
pub struct Events {
    tx: tokio::sync::mpsc::UnboundedSender<Event>,
    rx: tokio::sync::mpsc::UnboundedReceiver<Event>,
}

impl Default for Events {
    fn default() -> Self {
        Self::new()
    }
}

impl Events {
    pub fn new() -> Events {
        let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
        Events { tx, rx }
    }

    /// A sender for other producers (a shell's own callbacks).
    pub fn sender(&self) -> tokio::sync::mpsc::UnboundedSender<Event> {
        self.tx.clone()
    }

    /// The next event, or `None` when `deadline` passes first.
    pub async fn next_before(&mut self, deadline: tokio::time::Instant) -> Option<Event> {
        tokio::time::timeout_at(deadline, self.rx.recv()).await.ok().flatten()
    }

    /// An event already queued, without waiting.
    pub fn try_next(&mut self) -> Option<Event> {
        self.rx.try_recv().ok()
    }
}

/// A typed subscriber; bad frames are counted, logged and skipped.
pub struct Sub {
    key_expr: String,
    subscriber: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    rejects: Arc<Rejects>,
}

/// A message with the key it arrived on.
#[derive(Debug, Clone)]
pub struct Received {
    pub key: String,
    pub message: Message,
}

impl Sub {
    /// The next valid message, or `Ok(None)` when `timeout` passes first.
    pub async fn recv(&self, timeout: Duration) -> Result<Option<Received>, NetError> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let sample = match tokio::time::timeout_at(deadline, self.subscriber.recv_async()).await {
                Err(_) => return Ok(None),
                Ok(Err(_)) => return Err(NetError::Closed { key: self.key_expr.clone() }),
                Ok(Ok(sample)) => sample,
            };
            let key = sample.key_expr().as_str().to_string();
            let bytes = sample.payload().to_bytes();
            if let Some(message) = self.rejects.decode(&key, &bytes) {
                return Ok(Some(Received { key, message }));
            }
        }
    }

    /// A message already queued, without waiting.
    pub fn try_recv(&self) -> Result<Option<Received>, NetError> {
        loop {
            match self.subscriber.try_recv() {
                Err(_) => return Err(NetError::Closed { key: self.key_expr.clone() }),
                Ok(None) => return Ok(None),
                Ok(Some(sample)) => {
                    let key = sample.key_expr().as_str().to_string();
                    let bytes = sample.payload().to_bytes();
                    if let Some(message) = self.rejects.decode(&key, &bytes) {
                        return Ok(Some(Received { key, message }));
                    }
                }
            }
        }
    }
}

/// A liveliness change.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Liveliness {
    Alive(String),
    Gone(String),
}

/// Watches liveliness tokens.
pub struct LiveWatch {
    key_expr: String,
    subscriber: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
}

impl LiveWatch {
    /// The next change, or `Ok(None)` when `timeout` passes first.
    pub async fn next(&self, timeout: Duration) -> Result<Option<Liveliness>, NetError> {
        match tokio::time::timeout(timeout, self.subscriber.recv_async()).await {
            Err(_) => Ok(None),
            Ok(Err(_)) => Err(NetError::Closed { key: self.key_expr.clone() }),
            Ok(Ok(sample)) => Ok(Some(to_change(&sample))),
        }
    }

    /// A change already queued, without waiting.
    pub fn try_next(&self) -> Result<Option<Liveliness>, NetError> {
        match self.subscriber.try_recv() {
            Err(_) => Err(NetError::Closed { key: self.key_expr.clone() }),
            Ok(None) => Ok(None),
            Ok(Some(sample)) => Ok(Some(to_change(&sample))),
        }
    }
}

fn to_change(sample: &zenoh::sample::Sample) -> Liveliness {
    let key = sample.key_expr().as_str().to_string();
    match sample.kind() {
        SampleKind::Put => Liveliness::Alive(key),
        SampleKind::Delete => Liveliness::Gone(key),
    }
}

/// Resolves on SIGINT or SIGTERM (never, if no handler can be installed).
pub async fn stop_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match (signal(SignalKind::interrupt()), signal(SignalKind::terminate())) {
            (Ok(mut int), Ok(mut term)) => {
                tokio::select! {
                    _ = int.recv() => {}
                    _ = term.recv() => {}
                }
            }
            _ => std::future::pending::<()>().await,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{WheelCommand, WheelSpeeds};

    fn args_for(mode: Mode, port: u16) -> ZenohArgs {
        let ep = format!("tcp/127.0.0.1:{port}");
        match mode {
            Mode::Router => ZenohArgs { listen: vec![ep], ..Default::default() },
            _ => ZenohArgs { connect: vec![ep], ..Default::default() },
        }
    }

    fn cmd(left: f64) -> Message {
        Message::Command(WheelCommand { robot: 1, round: 0, step: 0, speeds: WheelSpeeds { left, right: 0.0 } })
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn pub_sub_liveliness_and_rejects_over_a_router() {
        let keys = KeySpace::new("net-test").unwrap();
        let router = Bus::open(&args_for(Mode::Router, 17501), Mode::Router, keys.clone()).await.unwrap();
        let client = Bus::open(&args_for(Mode::Client, 17501), Mode::Client, keys.clone()).await.unwrap();
        let watch = router.watch(keys.all_alive()).await.unwrap();
        let token = client.token(keys.alive_robot(1)).await.unwrap();
        let change = watch.next(Duration::from_secs(5)).await.unwrap();
        assert_eq!(change, Some(Liveliness::Alive(keys.alive_robot(1))));

        let sub = router.subscribe(keys.all_commands()).await.unwrap();
        let publisher = client.publisher(keys.command(1), Qos::Step).await.unwrap();
        let t0 = tokio::time::Instant::now();
        while !publisher.has_subscribers().await {
            assert!(t0.elapsed() < Duration::from_secs(5), "subscriber never matched");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        publisher.send(&cmd(0.5)).await.unwrap();
        let got = sub.recv(Duration::from_secs(5)).await.unwrap().expect("command arrives");
        assert_eq!(got.key, keys.command(1));
        assert_eq!(got.message, cmd(0.5));

        // A NaN command and raw garbage are rejected and counted; the next good
        // frame still arrives.
        publisher.send(&cmd(f64::NAN)).await.unwrap();
        client.session().put(keys.command(1), vec![9u8, 9, 9]).await.unwrap();
        publisher.send(&cmd(-0.25)).await.unwrap();
        let got = sub.recv(Duration::from_secs(5)).await.unwrap().expect("good frame after bad ones");
        assert_eq!(got.message, cmd(-0.25));
        // The raw put travels at another priority and may land after it.
        let t0 = tokio::time::Instant::now();
        while router.rejected() < 2 {
            assert!(t0.elapsed() < Duration::from_secs(5), "rejected {} of 2 bad frames", router.rejected());
            assert!(sub.recv(Duration::from_millis(20)).await.unwrap().is_none(), "no other valid frame expected");
        }
        assert_eq!(router.rejected(), 2);

        assert!(sub.recv(Duration::from_millis(50)).await.unwrap().is_none(), "timeout yields None");

        drop(token);
        let change = watch.next(Duration::from_secs(5)).await.unwrap();
        assert_eq!(change, Some(Liveliness::Gone(keys.alive_robot(1))));
        client.close().await;
        router.close().await;
    }

    /// A layout message whose frame is exactly `bytes` long.
    fn frame_of(bytes: usize) -> Message {
        let layout = |n: usize| {
            Message::Layout(protocol::ArenaLayout {
                round: 0,
                name: "x".repeat(n),
                interior: None,
                obstacles: Vec::new(),
                robot_radius: 0.05,
            })
        };
        let base = protocol::encode(&layout(0)).len();
        let mut n = bytes - base;
        while protocol::encode(&layout(n)).len() > bytes {
            n -= 1;
        }
        let m = layout(n);
        assert_eq!(protocol::encode(&m).len(), bytes);
        m
    }

    /// Zenoh's low-latency transport over a Unix socket (what `swarm run`
    /// picks on one host when asked) carries a frame of the largest size
    /// the publisher allows, in order with small ones, and a publisher
    /// refuses a larger frame with an error naming its key and size instead
    /// of zenoh dropping it with a log line.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn low_latency_over_a_unix_socket_carries_frames_up_to_its_limit() {
        let path = std::env::temp_dir().join(format!("net-test-{}.sock", std::process::id()));
        let endpoint = format!("unixsock-stream/{}", path.display());
        let keys = KeySpace::new("net-ll").unwrap();
        let router_args = ZenohArgs { listen: vec![endpoint.clone()], low_latency: true, ..Default::default() };
        let client_args = ZenohArgs { connect: vec![endpoint], low_latency: true, ..Default::default() };
        let router = Bus::open(&router_args, Mode::Router, keys.clone()).await.unwrap();
        let client = Bus::open(&client_args, Mode::Client, keys.clone()).await.unwrap();
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<usize>();
        let _raw = router
            .session()
            .declare_subscriber(keys.view_layout())
            .callback(move |s| {
                let _ = tx.send(s.payload().len());
            })
            .await
            .unwrap();
        let publisher = client.publisher(keys.view_layout(), Qos::Round).await.unwrap();
        let t0 = tokio::time::Instant::now();
        while !publisher.has_subscribers().await {
            assert!(t0.elapsed() < Duration::from_secs(5), "subscriber never matched");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let sizes = [100, LOW_LATENCY_MAX_FRAME, 200];
        for &n in &sizes {
            publisher.send(&frame_of(n)).await.unwrap();
        }
        for &n in &sizes {
            let got = tokio::time::timeout(Duration::from_secs(5), rx.recv()).await.expect("a frame in time");
            assert_eq!(got, Some(n));
        }
        let e = publisher.send(&frame_of(LOW_LATENCY_MAX_FRAME + 1)).await.unwrap_err();
        assert!(matches!(e, NetError::TooLarge { bytes, .. } if bytes == LOW_LATENCY_MAX_FRAME + 1), "{e}");
        assert!(e.to_string().contains(&keys.view_layout()), "{e}");
        client.close().await;
        router.close().await;
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_plain_listener_beyond_loopback_is_warned_about() {
        for quiet in ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/localhost:7447", "tls/0.0.0.0:7447"] {
            assert_eq!(plain_listen_warning(quiet), None, "{quiet}");
        }
        for loud in ["tcp/0.0.0.0:7447", "tcp/10.1.2.3:7447", "tcp/[::]:7447", "tcp/arena:7447"] {
            let w = plain_listen_warning(loud).unwrap_or_else(|| panic!("{loud} is not warned about"));
            assert!(w.contains(loud) && !w.contains('\n'), "{w}");
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn client_without_router_fails_within_its_timeout() {
        let keys = KeySpace::new("net-test-2").unwrap();
        let args =
            ZenohArgs { connect: vec!["tcp/127.0.0.1:17502".into()], connect_timeout_ms: 300, ..Default::default() };
        let t0 = std::time::Instant::now();
        let r = Bus::open(&args, Mode::Client, keys).await;
        assert!(r.is_err());
        assert!(t0.elapsed() < Duration::from_secs(5));
    }
}
