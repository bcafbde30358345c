//! The price of the transport's own operations, measured in one process: what a robot's
//! step pays for publishing, receiving and waking, apart from the scheduler. Three ports
//! of a chain of three (0 - 1 - 2) live in this process; robot 1 publishes, 0 and 2
//! receive. A ping-pong between two threads (robots 0 and 1, each in its own thread)
//! gives one wake hand-over through the transport's wake events (the run's mechanism,
//! `EventMechanism::from_env`), beside the same ping-pong over a pair of pipes. It also
//! times what start-up costs per robot on the transport's side, in this process with warm
//! caches (a best case for the robots, which each start cold): creating a chain's
//! services, and a middle robot's `Port::open` (its node, the services it opens and a
//! port on each: three with futex wakes, seven with iceoryx2's event services).

use std::time::{Duration, Instant};

use wavechain_agent::message::AgentState;
use wavechain_agent::transport::{ChainServices, Domain, EventMechanism, Port, Side, TransportError};

/// Nanoseconds per operation.
#[derive(Debug, Clone, Copy, Default)]
pub struct TransportCosts {
    /// `publish_quiet` with two subscribers.
    pub publish_ns: f64,
    /// `receive` of a waiting sample.
    pub receive_ns: f64,
    /// `receive` with nothing there.
    pub receive_empty_ns: f64,
    /// `has_pending` (the look before sleeping).
    pub has_pending_ns: f64,
    /// `wake` of a robot that does not sleep, plus its `try_wait` that consumes it.
    pub wake_no_sleeper_ns: f64,
    /// The wake events measured.
    pub events: Option<EventMechanism>,
    /// One hand-over (half a round trip) between two threads through the wake events.
    pub handover_wake_ns: f64,
    /// The same over pipes.
    pub handover_pipe_ns: f64,
    /// `ChainServices::create` of a chain of three, per robot, in microseconds (its node
    /// and the ready service included: what the orchestrator pays per robot, a bit more).
    pub create_services_per_robot_us: f64,
    /// Robot 1's `Port::open` (a middle robot: a node, 3 services and 3 ports, or 7 and 7
    /// with iceoryx2 event services), microseconds.
    pub open_middle_port_us: f64,
}

/// Measure with `iters` repetitions per operation.
pub fn measure(iters: u32) -> Result<TransportCosts, TransportError> {
    let domain = Domain::new(&Domain::unique_tag(crate::runtime::TAG_BASE))?;
    let t = Instant::now();
    let mut services = ChainServices::create(&domain, 3)?;
    let mut costs = TransportCosts {
        events: Some(domain.events()),
        create_services_per_robot_us: t.elapsed().as_secs_f64() * 1e6 / 3.0,
        ..Default::default()
    };
    {
        // Robot 0 first, so that robot 1's timing does not include this process's first
        // use of iceoryx2.
        let first = Port::open(&domain, 0, 3)?;
        let t = Instant::now();
        let middle = Port::open(&domain, 1, 3)?;
        costs.open_middle_port_us = t.elapsed().as_secs_f64() * 1e6;
        let mut ports = [first, middle, Port::open(&domain, 2, 3)?];
        services.wait_ready(Duration::from_secs(5))?;
        let msg = |k: u64| AgentState::new(1, 1, k, [k as f64, 0.0, 0.0], [0.0; 3]);
        let (mut t_pub, mut t_recv, mut t_empty, mut t_pending) = (0.0, 0.0, 0.0, 0.0);
        for k in 0..u64::from(iters) {
            let t = Instant::now();
            ports[1].publish_quiet(&msg(k))?;
            t_pub += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let pending = ports[0].has_pending(Side::Right);
            t_pending += t.elapsed().as_secs_f64();
            std::hint::black_box(pending);
            let t = Instant::now();
            let a = ports[0].receive(Side::Right)?;
            let b = ports[2].receive(Side::Left)?;
            t_recv += t.elapsed().as_secs_f64();
            std::hint::black_box((a, b));
            let t = Instant::now();
            let e = ports[0].receive(Side::Right)?;
            t_empty += t.elapsed().as_secs_f64();
            std::hint::black_box(e);
        }
        let per = |s: f64, ops: f64| s * 1e9 / (f64::from(iters) * ops);
        costs.publish_ns = per(t_pub, 1.0);
        costs.receive_ns = per(t_recv, 2.0);
        costs.receive_empty_ns = per(t_empty, 1.0);
        costs.has_pending_ns = per(t_pending, 1.0);
        let t = Instant::now();
        for _ in 0..iters {
            ports[1].wake(Side::Left)?;
            ports[0].try_wait()?;
        }
        costs.wake_no_sleeper_ns = per(t.elapsed().as_secs_f64(), 1.0);
    }
    costs.handover_wake_ns = wake_pingpong(&domain, iters / 10)?;
    costs.handover_pipe_ns = pipe_pingpong(iters / 10).unwrap_or(f64::NAN);
    drop(services);
    Ok(costs)
}

/// Robots 0 and 1 in two threads: 0 wakes 1, 1 wakes 0, `rounds` times.
fn wake_pingpong(domain: &Domain, rounds: u32) -> Result<f64, TransportError> {
    let slice = Duration::from_millis(250);
    let d1 = domain.clone();
    let both_open = std::sync::Arc::new(std::sync::Barrier::new(2));
    let b1 = both_open.clone();
    let other = std::thread::spawn(move || -> Result<(), TransportError> {
        let p = Port::open(&d1, 1, 3);
        b1.wait();
        let mut p = p?;
        for _ in 0..rounds {
            while !p.wait(slice)? {}
            p.wake(Side::Left)?;
        }
        Ok(())
    });
    let p = Port::open(domain, 0, 3);
    both_open.wait();
    let mut p = p?;
    let t = Instant::now();
    for _ in 0..rounds {
        p.wake(Side::Right)?;
        while !p.wait(slice)? {
            p.wake(Side::Right)?;
        }
    }
    let secs = t.elapsed().as_secs_f64();
    other.join().unwrap_or(Ok(()))?;
    Ok(secs * 1e9 / (2.0 * f64::from(rounds.max(1))))
}

fn pipe_pingpong(rounds: u32) -> std::io::Result<f64> {
    use std::io::{Read, Write};
    let (mut a_r, mut b_w) = std::io::pipe()?;
    let (mut b_r, mut a_w) = std::io::pipe()?;
    let other = std::thread::spawn(move || -> std::io::Result<()> {
        let mut byte = [0u8; 1];
        for _ in 0..rounds {
            a_r.read_exact(&mut byte)?;
            a_w.write_all(&byte)?;
        }
        Ok(())
    });
    let t = Instant::now();
    let mut byte = [1u8; 1];
    for _ in 0..rounds {
        b_w.write_all(&byte)?;
        b_r.read_exact(&mut byte)?;
    }
    let secs = t.elapsed().as_secs_f64();
    other.join().map_err(|_| std::io::Error::other("ping-pong thread panicked"))??;
    Ok(secs * 1e9 / (2.0 * f64::from(rounds.max(1))))
}

pub fn print(c: &TransportCosts) {
    outln!();
    outln!("== transport operations, in one process (ns each) ==");
    outln!(
        "publish {:.0} | receive {:.0} (empty {:.0}) | has_pending {:.0} | wake, no sleeper {:.0} | \
         hand-over between threads: {} {:.0}, pipe {:.0}",
        c.publish_ns,
        c.receive_ns,
        c.receive_empty_ns,
        c.has_pending_ns,
        c.wake_no_sleeper_ns,
        c.events.map_or("wake", EventMechanism::name),
        c.handover_wake_ns,
        c.handover_pipe_ns
    );
    outln!(
        "start-up, warm, per robot: services created {:.0} us (orchestrator) | a middle robot's port opened \
         {:.0} us (node, {})",
        c.create_services_per_robot_us,
        c.open_middle_port_us,
        match c.events {
            Some(EventMechanism::Futex) => "3 services, 3 ports, its wake segment mapped",
            _ => "7 services, 7 ports",
        }
    );
}
