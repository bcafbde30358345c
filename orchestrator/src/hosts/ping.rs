//! The cut link's cost, measured: a zenoh round trip (two sessions on 127.0.0.1, over
//! mutual TLS with hosts' keys and access control, and over plain TCP; one `AgentState`
//! each way, `express`, the same publications a cut uses) next to a raw TCP ping-pong of the same 72 bytes (`TCP_NODELAY`), the floor for any
//! engine over TCP. Printed by `wavechain bench --link`.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use wavechain_agent::message::AgentState;

use super::link::{Cut, STATE_BYTES};
use super::session::{free_local_port, SessionSpec};
use super::tls::TempKeys;
use super::HostError;

/// Round-trip times, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundTrips {
    pub samples: usize,
    pub median_us: f64,
    pub p99_us: f64,
    pub mean_us: f64,
}

impl RoundTrips {
    pub fn of(mut secs: Vec<f64>) -> RoundTrips {
        secs.sort_by(f64::total_cmp);
        let n = secs.len().max(1);
        let at = |q: f64| secs.get(((n - 1) as f64 * q).round() as usize).copied().unwrap_or(0.0) * 1e6;
        RoundTrips {
            samples: secs.len(),
            median_us: at(0.5),
            p99_us: at(0.99),
            mean_us: secs.iter().sum::<f64>() / n as f64 * 1e6,
        }
    }
}

const WARMUP: usize = 200;
const TIMEOUT: Duration = Duration::from_secs(10);

/// `samples` zenoh round trips through a cut (robot 0 on one session, robot 1 echoing
/// on the other); with `keys`, over mutual TLS between hosts `h0` and `h1` of it, each
/// session with a host's access control, as between two host daemons.
pub fn zenoh_round_trips(samples: usize, keys: Option<&TempKeys>) -> Result<RoundTrips, HostError> {
    let port = free_local_port().map_err(|e| HostError::zenoh("choosing a local port", e))?;
    let (ep, ka, kb) = match keys {
        Some(k) => (format!("tls/127.0.0.1:{port}"), Some(k.host(0)?), Some(k.host(1)?)),
        None => (format!("tcp/127.0.0.1:{port}"), None, None),
    };
    let host_acl = keys.is_some();
    let a = SessionSpec { listen: vec![ep.clone()], keys: ka, host_acl, ..Default::default() }.open()?;
    let b =
        SessionSpec { connect: vec![ep], connect_deadline: Some(TIMEOUT), keys: kb, host_acl, ..Default::default() }
            .open()?;
    let run = format!("bench-{}", std::process::id());
    let mut near = Cut::open(&a, &run, 0, 1)?;
    let mut far = Cut::open(&b, &run, 1, 0)?;
    if !(near.tx.wait_connected(TIMEOUT) && far.tx.wait_connected(TIMEOUT)) {
        return Err(HostError::zenoh("bench link", "the two ends never matched"));
    }
    let total = samples + WARMUP;
    let echo = std::thread::spawn(move || -> Result<(), HostError> {
        for _ in 0..total {
            let mut s = far.rx.recv_state_timeout(TIMEOUT).ok_or_else(|| HostError::zenoh("bench echo", "no ping"))?;
            s.agent = 1;
            far.tx.send(&s)?;
        }
        Ok(())
    });
    let mut times = Vec::with_capacity(samples);
    for k in 0..total as u64 {
        let t0 = Instant::now();
        near.tx.send(&AgentState::new(1, 0, k, [k as f64; 3], [0.0; 3]))?;
        let back = near.rx.recv_state_timeout(TIMEOUT).ok_or_else(|| HostError::zenoh("bench ping", "no pong"))?;
        let dt = t0.elapsed().as_secs_f64();
        if back.step != k {
            return Err(HostError::zenoh("bench ping", format!("pong of step {} for ping {k}", back.step)));
        }
        if k as usize >= WARMUP {
            times.push(dt);
        }
    }
    echo.join().map_err(|_| HostError::zenoh("bench echo", "thread panicked"))??;
    Ok(RoundTrips::of(times))
}

/// `samples` round trips of 72 bytes over a plain TCP connection on 127.0.0.1.
pub fn tcp_round_trips(samples: usize) -> std::io::Result<RoundTrips> {
    let listener = TcpListener::bind("127.0.0.1:0")?;
    let addr = listener.local_addr()?;
    let total = samples + WARMUP;
    let echo = std::thread::spawn(move || -> std::io::Result<()> {
        let (mut s, _) = listener.accept()?;
        s.set_nodelay(true)?;
        s.set_read_timeout(Some(TIMEOUT))?;
        let mut buf = [0u8; STATE_BYTES];
        for _ in 0..total {
            s.read_exact(&mut buf)?;
            s.write_all(&buf)?;
        }
        Ok(())
    });
    let mut s = TcpStream::connect(addr)?;
    s.set_nodelay(true)?;
    s.set_read_timeout(Some(TIMEOUT))?;
    let mut buf = [0u8; STATE_BYTES];
    let mut times = Vec::with_capacity(samples);
    for k in 0..total {
        let t0 = Instant::now();
        buf[0] = k as u8;
        s.write_all(&buf)?;
        s.read_exact(&mut buf)?;
        if k >= WARMUP {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    echo.join().map_err(|_| std::io::Error::other("echo thread panicked"))??;
    Ok(RoundTrips::of(times))
}

/// All three, as printed by `wavechain bench --link`: zenoh over mutual TLS (keys made
/// for the bench under `dir`), zenoh over plain TCP, raw TCP, in this one invocation.
pub fn print_link_bench(samples: usize, dir: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    let keys = TempKeys::make(dir, 2).context("bench keys")?;
    let tls = zenoh_round_trips(samples, Some(&keys)).context("zenoh round trips over TLS")?;
    drop(keys);
    let z = zenoh_round_trips(samples, None).context("zenoh round trips")?;
    let t = tcp_round_trips(samples).context("TCP round trips")?;
    outln!(
        "{:<38} {:>8} {:>12} {:>10} {:>10}",
        "link round trip (127.0.0.1)",
        "samples",
        "median us",
        "p99 us",
        "mean us"
    );
    for (name, r) in [
        ("zenoh 1.10 mutual TLS (express, 72 B)", tls),
        ("zenoh 1.10 plain TCP (express, 72 B)", z),
        ("raw TCP ping-pong (nodelay, 72 B)", t),
    ] {
        outln!("{:<38} {:>8} {:>12.1} {:>10.1} {:>10.1}", name, r.samples, r.median_us, r.p99_us, r.mean_us);
    }
    outln!("zenoh TLS / zenoh TCP (median): {:.2}x", tls.median_us / z.median_us.max(1e-9));
    outln!("zenoh TCP / raw TCP (median): {:.2}x", z.median_us / t.median_us.max(1e-9));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_come_from_the_samples() {
        let r = RoundTrips::of((1..=100).map(|i| i as f64 * 1e-6).collect());
        assert_eq!(r.samples, 100);
        assert!((r.median_us - 51.0).abs() < 1e-9 || (r.median_us - 50.0).abs() < 1e-9, "{r:?}");
        assert!((r.p99_us - 99.0).abs() < 1e-9, "{r:?}");
        assert!((r.mean_us - 50.5).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn every_round_trip_completes() {
        let keys = TempKeys::make(&std::env::temp_dir(), 2).expect("keys");
        let tls = zenoh_round_trips(50, Some(&keys)).expect("zenoh over TLS");
        let z = zenoh_round_trips(50, None).expect("zenoh");
        let t = tcp_round_trips(50).expect("tcp");
        assert_eq!((tls.samples, z.samples, t.samples), (50, 50, 50));
        assert!(tls.median_us > 0.0 && z.median_us > 0.0 && t.median_us > 0.0);
    }
}
