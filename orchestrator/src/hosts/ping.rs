//! The cut link's cost, measured: a zenoh round trip (two sessions over TCP on
//! 127.0.0.1, one `AgentState` each way, `express`, the same publications a cut uses)
//! next to a raw TCP ping-pong of the same 72 bytes (`TCP_NODELAY`), the floor for any
//! engine over TCP. Printed by `wavechain bench --link`.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use wavechain_agent::message::AgentState;

use super::link::{Cut, STATE_BYTES};
use super::session::{free_local_endpoint, SessionSpec};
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
/// on the other).
pub fn zenoh_round_trips(samples: usize) -> Result<RoundTrips, HostError> {
    let ep = free_local_endpoint().map_err(|e| HostError::zenoh("choosing a local port", e))?;
    let a = SessionSpec { listen: vec![ep.clone()], ..Default::default() }.open()?;
    let b = SessionSpec { connect: vec![ep], connect_deadline: Some(TIMEOUT), ..Default::default() }.open()?;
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

/// Both, as printed by `wavechain bench --link`.
pub fn print_link_bench(samples: usize) -> anyhow::Result<()> {
    use anyhow::Context;
    let z = zenoh_round_trips(samples).context("zenoh round trips")?;
    let t = tcp_round_trips(samples).context("TCP round trips")?;
    outln!(
        "{:<34} {:>8} {:>12} {:>10} {:>10}",
        "link round trip (127.0.0.1)",
        "samples",
        "median us",
        "p99 us",
        "mean us"
    );
    for (name, r) in [("zenoh 1.10 (express, 72 B)", z), ("raw TCP ping-pong (nodelay, 72 B)", t)] {
        outln!("{:<34} {:>8} {:>12.1} {:>10.1} {:>10.1}", name, r.samples, r.median_us, r.p99_us, r.mean_us);
    }
    outln!("zenoh / TCP (median): {:.2}x", z.median_us / t.median_us.max(1e-9));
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
    fn both_round_trips_complete() {
        let z = zenoh_round_trips(50).expect("zenoh");
        let t = tcp_round_trips(50).expect("tcp");
        assert_eq!((z.samples, t.samples), (50, 50));
        assert!(z.median_us > 0.0 && t.median_us > 0.0);
    }
}
