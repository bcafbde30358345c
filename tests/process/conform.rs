//! `wavechain conform`: the shipped robots keep the robot protocol; a robot of another
//! layout version is refused with a clear message. (The example crate's tests check its
//! own robots and one that never takes a step.)

mod support;

use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use support::*;

/// `wavechain ARGS` with a deadline.
fn wavechain(args: &[&str], secs: u64) -> Output {
    let mut child = Command::new(wavechain_exe())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("starting wavechain: {e}"));
    let deadline = Instant::now() + Duration::from_secs(secs);
    while child.try_wait().ok().flatten().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("wavechain {args:?} did not finish within {secs} s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap_or_else(|e| panic!("{e}"))
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn the_shipped_robots_conform() {
    let dir = scratch("conform-ok");
    let exe = wavechain_exe();
    let out = wavechain(
        &["conform", "--robots", exe.to_str().unwrap_or_default(), "--out", dir.to_str().unwrap_or_default()],
        300,
    );
    let t = text(&out);
    assert!(out.status.success(), "{t}");
    for case in ["ends", "middle", "all", "next to a fault", "stop"] {
        assert!(t.lines().any(|l| l.starts_with(case) && l.ends_with("pass")), "no passing `{case}` row: {t}");
    }
    assert!(!t.contains("FAIL"), "{t}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_robot_of_another_layout_version_is_refused() {
    use std::os::unix::fs::PermissionsExt as _;
    let dir = scratch("conform-bad");
    for name in ["wavechain-agent", "wavechain-leader"] {
        let p = dir.join(name);
        std::fs::write(&p, "#!/bin/sh\necho wavechain-robot layout=00000000deadbeef laws=paper\n")
            .unwrap_or_else(|e| panic!("{e}"));
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap_or_else(|e| panic!("{e}"));
    }
    let out = wavechain(&["conform", "--robots", dir.to_str().unwrap_or_default()], 60);
    let t = text(&out);
    assert_eq!(out.status.code(), Some(1), "{t}");
    assert!(t.contains("protocol") && t.contains("FAIL") && t.contains("layout version 00000000deadbeef"), "{t}");
    assert!(t.contains("does not conform to the robot protocol"), "{t}");
    let _ = std::fs::remove_dir_all(&dir);
}
