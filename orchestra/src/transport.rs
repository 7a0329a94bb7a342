//! How the processes of a run on this host reach each other:
//! the Zenoh link ([`Transport`]) the launcher gives every role, and the
//! endpoint it makes of it ([`Link`]).
//!
//! Every option keeps the protocol's guarantees: readings and commands are
//! delivered in order, none lost or duplicated (TCP and Unix stream sockets
//! are both reliable byte streams, and Zenoh's reliable channel runs over
//! them), and a publication on a step key blocks rather than drops. What
//! changes is the cost of a message: the low-latency transport writes it to
//! the socket from the sending thread (no batching pipeline: one thread
//! hand-off fewer each way) and turns QoS off, so priorities are not used;
//! a Unix socket skips the TCP/IP stack. The choice and its measurements
//! are in docs/decisions.md ("Transport").

use std::path::PathBuf;
use std::time::Duration;

/// The Zenoh link of a run whose roles are all on this host.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// The fastest correct link for the run: [`Transport::SAME_HOST`], or,
    /// for a secured run, TLS over TCP ([`Transport::SECURED`]).
    #[default]
    Auto,
    /// Zenoh's default: TCP on loopback, the universal transport with QoS.
    Tcp,
    /// TCP on loopback, the low-latency transport.
    TcpLowLatency,
    /// A Unix stream socket, the universal transport with QoS.
    Unix,
    /// A Unix stream socket, the low-latency transport.
    UnixLowLatency,
}

/// A transport a run cannot use.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TransportError {
    #[error(
        "--transport {0} cannot be secured: a unix socket carries no TLS (use tcp or tcp-low-latency with --secure)"
    )]
    UnixWithTls(&'static str),
}

impl Transport {
    /// What `auto` is for roles on one host: measured by `swarm bench`
    /// (docs/decisions.md, "Transport"). Not the low-latency transport,
    /// whatever it gains: it does not fragment, so a message over 64 KB
    /// cannot cross it (a Q-table's history is 100 KB), and `auto` must
    /// carry every experiment.
    pub const SAME_HOST: Transport = Transport::Unix;

    /// What `auto` is for a secured run: TLS needs TCP.
    pub const SECURED: Transport = Transport::Tcp;

    /// Every transport `auto` can stand for, and so every one the
    /// equivalence tests run under.
    pub const CHOICES: [Transport; 4] =
        [Transport::Tcp, Transport::TcpLowLatency, Transport::Unix, Transport::UnixLowLatency];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Auto => "auto",
            Transport::Tcp => "tcp",
            Transport::TcpLowLatency => "tcp-low-latency",
            Transport::Unix => "unix",
            Transport::UnixLowLatency => "unix-low-latency",
        }
    }

    /// The transport a run uses: `auto` made concrete, and a choice TLS
    /// cannot secure refused.
    pub fn resolve(self, tls: bool) -> Result<Transport, TransportError> {
        match (self, tls) {
            (Transport::Auto, false) => Ok(Self::SAME_HOST),
            (Transport::Auto, true) => Ok(Self::SECURED),
            (Transport::Unix | Transport::UnixLowLatency, true) => Err(TransportError::UnixWithTls(self.name())),
            (t, _) => Ok(t),
        }
    }

    /// Whether it is Zenoh's low-latency transport.
    pub fn low_latency(self) -> bool {
        matches!(self, Transport::TcpLowLatency | Transport::UnixLowLatency)
    }

    fn unix(self) -> bool {
        matches!(self, Transport::Unix | Transport::UnixLowLatency)
    }

    /// The link of a run on `port` (a TCP port on loopback; for a Unix
    /// socket, what makes its path unique with this process's id), TLS or
    /// not. `auto` must have been resolved.
    pub fn link(self, port: u16, tls: bool) -> Link {
        debug_assert_ne!(self, Transport::Auto, "resolve the transport first");
        let (endpoint, socket) = if self.unix() {
            let path = std::env::temp_dir().join(format!("swarm-{}-{port}.sock", std::process::id()));
            (format!("unixsock-stream/{}", path.display()), Some(path))
        } else {
            (format!("{}/127.0.0.1:{port}", if tls { "tls" } else { "tcp" }), None)
        };
        Link { transport: self, endpoint, port, socket }
    }
}

/// Where the roles of a run meet, and how.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    pub transport: Transport,
    /// The router's Zenoh endpoint (`tcp/127.0.0.1:PORT`,
    /// `tls/127.0.0.1:PORT` or `unixsock-stream/PATH`).
    pub endpoint: String,
    /// The TCP port (of a TCP link).
    pub port: u16,
    /// The socket file (of a Unix link).
    pub socket: Option<PathBuf>,
}

impl Link {
    /// The arguments every role (and the viewer) gets besides `--connect`
    /// or `--listen`: all ends must agree on the low-latency transport.
    pub fn role_args(&self) -> Vec<String> {
        if self.transport.low_latency() { vec!["--low-latency".to_string()] } else { Vec::new() }
    }

    /// Whether the router accepts connections yet (one attempt, at most
    /// `timeout`).
    pub fn accepts(&self, timeout: Duration) -> bool {
        match &self.socket {
            Some(path) => std::os::unix::net::UnixStream::connect(path).is_ok(),
            None => {
                let address = std::net::SocketAddr::from(([127, 0, 0, 1], self.port));
                std::net::TcpStream::connect_timeout(&address, timeout).is_ok()
            }
        }
    }

    /// Removes what a router killed on purpose leaves behind (its socket
    /// file and zenoh's lock file beside it); nothing for TCP.
    pub fn clean_up(&self) {
        if let Some(path) = &self.socket {
            let _ = std::fs::remove_file(path);
            let _ = std::fs::remove_file(format!("{}.lock", path.display()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_is_the_same_host_choice_and_tls_refuses_unix_sockets() {
        assert_eq!(Transport::Auto.resolve(false), Ok(Transport::SAME_HOST));
        assert_eq!(Transport::Auto.resolve(true), Ok(Transport::SECURED));
        assert_eq!(Transport::Tcp.resolve(true), Ok(Transport::Tcp));
        let e = Transport::UnixLowLatency.resolve(true).unwrap_err();
        assert!(e.to_string().contains("unix-low-latency"), "{e}");
        assert!(Transport::CHOICES.contains(&Transport::SAME_HOST));
    }

    #[test]
    fn links_name_their_endpoint_and_low_latency() {
        let tcp = Transport::Tcp.link(7447, false);
        assert_eq!(tcp.endpoint, "tcp/127.0.0.1:7447");
        assert!(tcp.role_args().is_empty() && tcp.socket.is_none());
        assert_eq!(Transport::TcpLowLatency.link(7447, true).endpoint, "tls/127.0.0.1:7447");
        let unix = Transport::UnixLowLatency.link(7447, false);
        let path = unix.socket.clone().expect("a socket path");
        assert_eq!(unix.endpoint, format!("unixsock-stream/{}", path.display()));
        assert!(path.to_string_lossy().len() < 100, "a unix socket path must stay short: {}", path.display());
        assert_eq!(unix.role_args(), ["--low-latency"]);
        assert!(!unix.accepts(Duration::from_millis(10)), "nobody listens there");
    }
}
