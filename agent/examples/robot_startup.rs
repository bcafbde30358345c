//! What a robot's start-up costs on the transport's side, in one process: a middle
//! robot's `Port::open` (its node, the services it opens and a port on each), opened and
//! dropped `ROUNDS` times on a chain of three whose services this process created.
//! `vendor/measure.sh` builds it against each subset of the vendored patches and runs the
//! builds alternately, to say what each patch buys.
//!
//! ```text
//! cargo run --release -p wavechain-agent --example robot_startup -- [ROUNDS]
//! ```
//!
//! Prints one line: `cold_us=<first open> warm_us=<mean of the others>
//! warm_cpu_us=<user + system CPU of this process per warm open> rounds=<ROUNDS>`; the CPU
//! time counts what the kernel does for the opens (files under `/proc`, shared memory),
//! and, unlike the wall time, not the time other processes hold the CPU.

use std::time::Instant;

use wavechain_agent::transport::{ChainServices, Domain, Port};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rounds: u32 = match std::env::args().nth(1) {
        Some(a) => a.parse().map_err(|e| format!("ROUNDS `{a}`: {e}"))?,
        None => 300,
    };
    let domain = Domain::new(&Domain::unique_tag("wcstartup"))?;
    let _services = ChainServices::create(&domain, 3)?;
    // The first open pays this process's first use of iceoryx2, as every robot does.
    let t = Instant::now();
    let first = Port::open(&domain, 0, 3)?;
    let cold_us = t.elapsed().as_secs_f64() * 1e6;
    let (t, cpu) = (Instant::now(), cpu_secs());
    for _ in 0..rounds {
        drop(std::hint::black_box(Port::open(&domain, 1, 3)?));
    }
    let per = |secs: f64| secs * 1e6 / f64::from(rounds.max(1));
    let (warm_us, warm_cpu_us) = (per(t.elapsed().as_secs_f64()), per(cpu_secs() - cpu));
    drop(first);
    println!("cold_us={cold_us:.1} warm_us={warm_us:.1} warm_cpu_us={warm_cpu_us:.1} rounds={rounds}");
    Ok(())
}

/// User plus system CPU time of this process so far.
fn cpu_secs() -> f64 {
    let mut ru = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a whole `rusage` into the pointer it is given, which points
    // to one (zeroed, so every byte is initialised either way).
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, ru.as_mut_ptr()) };
    if rc != 0 {
        return f64::NAN;
    }
    // SAFETY: zeroed memory is a valid `rusage` (integers only), written by getrusage.
    let ru = unsafe { ru.assume_init() };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(ru.ru_utime) + secs(ru.ru_stime)
}
