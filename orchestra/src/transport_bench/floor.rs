//! The machine's own floor for `swarm bench` (what no transport can beat): a plain
//! two-process ping-pong over loopback TCP and over a Unix socket, no
//! Zenoh, blocking on the socket as our processes do; what every process
//! of a measurement spent ([`Usage`]); and a spinning process that keeps
//! the other core busy, since on these virtual machines waking a sleeping
//! process is most of a round trip and a busy core changes it tenfold.

use std::io::{Read, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Instant;

use anyhow::{Context, bail};

/// Bytes each way of the raw ping-pong: about a reading's frame.
pub const FLOOR_BYTES: usize = 120;

/// CPU time and context switches of this process and its reaped children
/// (`getrusage`), so that a difference of two covers every process of a
/// measurement whose children were waited for before the second.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Usage {
    /// User + system time, microseconds.
    pub cpu_us: f64,
    /// Voluntary + involuntary context switches.
    pub switches: f64,
}

impl Usage {
    pub fn now() -> Usage {
        let of = |who| {
            // SAFETY: getrusage fills the struct it is given; a zeroed
            // rusage is a valid value of it.
            let mut r: libc::rusage = unsafe { std::mem::zeroed() };
            unsafe { libc::getrusage(who, &mut r) };
            let us = |t: libc::timeval| t.tv_sec as f64 * 1e6 + t.tv_usec as f64;
            Usage { cpu_us: us(r.ru_utime) + us(r.ru_stime), switches: (r.ru_nvcsw + r.ru_nivcsw) as f64 }
        };
        let (me, children) = (of(libc::RUSAGE_SELF), of(libc::RUSAGE_CHILDREN));
        Usage { cpu_us: me.cpu_us + children.cpu_us, switches: me.switches + children.switches }
    }

    /// What was spent since `earlier`, per one of `count` operations.
    pub fn per(self, earlier: Usage, count: f64) -> Usage {
        Usage { cpu_us: (self.cpu_us - earlier.cpu_us) / count, switches: (self.switches - earlier.switches) / count }
    }
}

/// Whether the other core is kept busy during a measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Load {
    /// Nothing else runs (as far as this program can tell).
    Idle,
    /// A process spins on a core throughout (`swarm bench --spin`).
    OtherCoreBusy,
}

impl Load {
    pub fn name(self) -> &'static str {
        match self {
            Load::Idle => "idle",
            Load::OtherCoreBusy => "other core busy",
        }
    }
}

/// A spinning process (`swarm bench --spin`), killed and reaped on drop:
/// read [`Usage`] before dropping it, or its time counts too.
pub struct Spinner(Option<Child>);

impl Spinner {
    pub fn start(load: Load) -> anyhow::Result<Spinner> {
        if load == Load::Idle {
            return Ok(Spinner(None));
        }
        let exe = std::env::current_exe().context("cannot find the swarm executable")?;
        let child = Command::new(exe)
            .args(["bench", "--spin"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("cannot start the spinner")?;
        // Let it get going.
        std::thread::sleep(std::time::Duration::from_millis(100));
        Ok(Spinner(Some(child)))
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `swarm bench --spin`: burns a core until killed.
pub fn spin() -> ! {
    loop {
        std::hint::spin_loop();
    }
}

/// The socket of a raw ping-pong.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Socket {
    Tcp,
    Unix,
}

/// `swarm bench --raw-pong ADDR`: answers every [`FLOOR_BYTES`] frame on
/// ADDR (`tcp/127.0.0.1:PORT` or `unix/PATH`) with one of its own until the
/// other side closes.
pub fn raw_pong(address: &str) -> anyhow::Result<()> {
    fn serve(mut s: impl Read + Write) -> anyhow::Result<()> {
        let mut frame = [0u8; FLOOR_BYTES];
        loop {
            match s.read_exact(&mut frame) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
                Err(e) => return Err(e.into()),
            }
            frame[0] = frame[0].wrapping_add(1);
            s.write_all(&frame)?;
        }
    }
    if let Some(a) = address.strip_prefix("tcp/") {
        let s = std::net::TcpStream::connect(a).with_context(|| format!("cannot connect to {a}"))?;
        s.set_nodelay(true)?;
        serve(s)
    } else if let Some(p) = address.strip_prefix("unix/") {
        serve(std::os::unix::net::UnixStream::connect(p).with_context(|| format!("cannot connect to {p}"))?)
    } else {
        bail!("--raw-pong {address} is neither tcp/ADDRESS nor unix/PATH")
    }
}

/// Times `warmup + samples` raw round trips to a `swarm bench --raw-pong`
/// process over `socket`; returns the samples (us) and what every process
/// spent per round trip.
pub fn raw_ping(socket: Socket, samples: usize, work: &Path) -> anyhow::Result<(Vec<f64>, Usage)> {
    let exe = std::env::current_exe().context("cannot find the swarm executable")?;
    let warmup = (samples / 10).max(50);
    let start = |address: String| {
        Command::new(&exe)
            .args(["bench", "--raw-pong", &address])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .context("cannot start the raw pong")
    };
    let before = Usage::now();
    let (times, mut child) = match socket {
        Socket::Tcp => {
            let listener = std::net::TcpListener::bind("127.0.0.1:0").context("cannot listen on 127.0.0.1")?;
            let child = start(format!("tcp/{}", listener.local_addr()?))?;
            let (s, _) = listener.accept().context("the raw pong did not connect")?;
            s.set_nodelay(true)?;
            (pings(s, warmup, samples)?, child)
        }
        Socket::Unix => {
            let path = work.join("floor.sock");
            let _ = std::fs::remove_file(&path);
            let listener = std::os::unix::net::UnixListener::bind(&path)
                .with_context(|| format!("cannot listen on {}", path.display()))?;
            let child = start(format!("unix/{}", path.display()))?;
            let (s, _) = listener.accept().context("the raw pong did not connect")?;
            let times = pings(s, warmup, samples)?;
            let _ = std::fs::remove_file(&path);
            (times, child)
        }
    };
    // The socket is closed: the pong exits; reap it so its time counts.
    let status = child.wait()?;
    if !status.success() {
        bail!("the raw pong failed: {status}");
    }
    Ok((times, Usage::now().per(before, (warmup + samples) as f64)))
}

fn pings(mut s: impl Read + Write, warmup: usize, samples: usize) -> anyhow::Result<Vec<f64>> {
    let mut frame = [7u8; FLOOR_BYTES];
    let mut times = Vec::with_capacity(samples);
    for i in 0..warmup + samples {
        let t0 = Instant::now();
        s.write_all(&frame)?;
        s.read_exact(&mut frame)?;
        if i >= warmup {
            times.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    Ok(times)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_grows_with_work_and_divides_per_operation() {
        // A fixed amount of work, not a wall-clock span: on a loaded machine
        // 30 ms of wall time may be only a third of that on a core, but
        // 100 million dependent multiply-adds take well over 10 ms of CPU
        // on any core (about 0.3 ns each at best, one per cycle).
        let before = Usage::now();
        let mut x = 0u64;
        for _ in 0..100_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(7));
        }
        let spent = Usage::now().per(before, 1.0);
        assert!(spent.cpu_us > 10_000.0, "10^8 multiply-adds cost {} us of CPU", spent.cpu_us);
        let halves = Usage::now().per(before, 2.0);
        assert!(halves.cpu_us >= spent.cpu_us / 2.0, "{halves:?} vs {spent:?}");
    }
}
