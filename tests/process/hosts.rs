//! Chains across hosts, as a user runs them: `wavechain host` daemons on 127.0.0.1 (ports
//! chosen here), `wavechain run --hosts ...` against them. Every start-up failure must be
//! a clear error (exit 2) before any robot starts, with nothing written; daemons stop on
//! SIGTERM and leave no process and no listening socket behind.

mod support;

use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use support::{scratch, watchdog, wavechain_exe};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

fn ep(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A running `wavechain host`, stopped (SIGTERM, then SIGKILL) and reaped on drop.
struct Host {
    child: Child,
    port: u16,
}

impl Host {
    fn start(port: u16, extra: &[&str]) -> Host {
        let child = Command::new(wavechain_exe())
            .args(["host", "--listen", &ep(port)])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn wavechain host");
        let mut h = Host { child, port };
        // Ready once its port accepts connections (bounded).
        let until = Instant::now() + Duration::from_secs(60);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            if let Ok(Some(status)) = h.child.try_wait() {
                panic!("wavechain host on {port} exited early: {status}");
            }
            assert!(Instant::now() < until, "wavechain host on {port} never listened");
            std::thread::sleep(Duration::from_millis(50));
        }
        h
    }

    /// SIGTERM, wait (bounded), and return the exit status.
    fn stop(&mut self) -> std::process::ExitStatus {
        // Safety: a pid of our own child, not yet reaped.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let until = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(s) = self.child.try_wait().expect("wait") {
                return s;
            }
            if Instant::now() > until {
                let _ = self.child.kill();
                return self.child.wait().expect("wait");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn wavechain(args: &[&str]) -> Output {
    Command::new(wavechain_exe()).args(args).stdin(Stdio::null()).output().expect("run wavechain")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `run --hosts` with these hosts; asserts exit code 2, nothing written, and returns stderr.
fn refused(hosts: &[String], extra: &[&str], out: &Path) -> String {
    let hosts = hosts.join(",");
    let mut args = vec!["run", "--preset", "line", "--agents", "20", "--hosts", &hosts, "--out"];
    let out_s = out.to_string_lossy().into_owned();
    args.push(&out_s);
    args.extend_from_slice(extra);
    let o = wavechain(&args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "expected bad input (2): {e}");
    assert!(!out.exists(), "{} was written on bad input", out.display());
    e
}

#[test]
fn bad_hosts_are_refused_before_any_robot_starts() {
    watchdog(300, "bad hosts", || {
        let dir = scratch("hosts-bad");
        let out = dir.join("run");
        let (pa, pb) = (free_port(), free_port());
        let mut a = Host::start(pa, &[]);
        let mut b = Host::start(pb, &["--connect", &ep(pa)]);

        // An unreachable host is named.
        let nobody = ep(free_port());
        let e = refused(&[ep(pa), nobody.clone()], &[], &out);
        assert!(e.contains(&nobody) && e.contains("unreachable"), "{e}");

        // Impossible slices: sizes that do not add up, more hosts than robots.
        let e = refused(&[ep(pa), ep(pb)], &["--slices", "10,5"], &out);
        assert!(e.contains("slices") && e.contains("15..=19"), "{e}");
        let e = refused(&[ep(pa), ep(pb)], &["--slices", "10,5,5"], &out);
        assert!(e.contains("3 slice sizes for 2 hosts"), "{e}");
        let e = refused(&[ep(pa), ep(pb)], &["--slices", "20,0"], &out);
        assert!(e.contains("is empty"), "{e}");
        let e = refused(&[ep(pa), ep(pa)], &[], &out);
        assert!(e.contains("named twice"), "{e}");

        // A host of another build refuses, and the error says so.
        let pc = free_port();
        let mut c = Host::start(pc, &["--connect", &ep(pb), "--pretend-build", "wavechain 0.0.0 robots 0 protocol 1"]);
        let e = refused(&[ep(pb), ep(pc)], &[], &out);
        assert!(e.contains("127.0.0.1_") && e.contains("wavechain 0.0.0") && e.contains("same build"), "{e}");

        // Hosts of neighbouring slices that are not connected to each other.
        let pd = free_port();
        let mut d = Host::start(pd, &[]);
        let e = refused(&[ep(pa), ep(pd)], &[], &out);
        assert!(e.contains("not connected") && e.contains("--connect"), "{e}");

        // A port in use: the daemon refuses to start, naming it.
        let held = TcpListener::bind("127.0.0.1:0").expect("bind");
        let busy = held.local_addr().expect("addr").port();
        let o = wavechain(&["host", "--listen", &ep(busy)]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(&ep(busy)) && stderr(&o).contains("cannot listen"), "{}", stderr(&o));
        drop(held);

        // A well-formed request gets through every check; this build then says plainly
        // that it does not run slices yet (exit 1, nothing written).
        let o = wavechain(&[
            "run",
            "--preset",
            "line",
            "--agents",
            "20",
            "--hosts",
            &format!("{},{}", ep(pa), ep(pb)),
            "--out",
            &out.to_string_lossy(),
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(e.contains("robots 0..=9") && e.contains("robots 10..=19") && e.contains("cannot run them yet"), "{e}");
        assert!(!out.exists());

        // Daemons stop cleanly on SIGTERM and leave no listening socket.
        for h in [&mut a, &mut b, &mut c, &mut d] {
            let s = h.stop();
            assert!(s.success(), "host on {} exited with {s}", h.port);
            TcpListener::bind(("127.0.0.1", h.port)).unwrap_or_else(|e| panic!("port {} still taken: {e}", h.port));
        }
        let _ = std::fs::remove_dir_all(&dir);
    });
}
