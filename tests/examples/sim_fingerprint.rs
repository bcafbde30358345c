//! The simulator's results as bits, for refactors of the step path that must not change
//! a single floating-point operation: `cargo run --release -p wavechain-tests --example
//! sim_fingerprint`, before and after, and compare the lines. A tool, not a test: the
//! figures depend on the platform's libm (the planner's sin/cos), so they are compared
//! between two builds on one machine, not against constants (the bit-identity tests
//! compare the simulator with the runtime in one build).

use wavechain::sim::{simulate_with_faults, Outcome};
use wavechain::Setup;
use wavechain_config::{fault_flag_to_toml, load, Source};

fn setup_from(preset: Option<&str>, file: Option<&str>, overrides: &[(&str, &str)], faults: &[&str]) -> Setup {
    let mut o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    for f in faults {
        o.push(("fault[]".into(), fault_flag_to_toml(f).unwrap_or_else(|e| panic!("{f}: {e}"))));
    }
    let file = file.map(|f| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(f));
    let source = Source { preset: preset.map(Into::into), file, overrides: o };
    Setup::new(load(&source).unwrap_or_else(|e| panic!("{e}"))).unwrap_or_else(|e| panic!("{e}"))
}

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f(&mut self, v: &[f64]) {
        v.iter().for_each(|x| self.word(x.to_bits()));
    }
}

fn fingerprint(o: &Outcome) -> [u64; 4] {
    let mut rec = Fnv(0xcbf2_9ce4_8422_2325);
    o.recording.steps.iter().for_each(|&s| rec.word(s));
    o.recording.positions.iter().for_each(|p| rec.f(p));
    for l in &o.recording.leaders {
        for k in l {
            rec.f(&k.position);
            rec.f(&k.velocity);
            rec.f(&k.acceleration);
        }
    }
    let mut met = Fnv(0xcbf2_9ce4_8422_2325);
    for m in &o.metrics {
        met.f(&[m.at_arrival, m.accel_max]);
        for w in &m.windows {
            met.f(&[w.max_sq, w.sum_sq]);
            met.word(w.count);
        }
        met.word(m.last_step);
    }
    for e in &o.legs {
        met.f(&[e.at_arrival_max, e.window_max, e.window_end_secs]);
    }
    let mut fin = Fnv(0xcbf2_9ce4_8422_2325);
    for k in &o.final_state {
        fin.f(&k.position);
        fin.f(&k.velocity);
        fin.f(&k.acceleration);
    }
    let mut cnt = Fnv(0xcbf2_9ce4_8422_2325);
    for c in &o.counters {
        [c.rejected, c.stale, c.dropped].into_iter().for_each(|w| cnt.word(w));
    }
    o.lost.iter().for_each(|&j| cnt.word(j as u64));
    cnt.word(o.steps_done);
    [rec.0, met.0, fin.0, cnt.0]
}

fn main() {
    let short: &[(&str, &str)] = &[("agents", "20"), ("duration_secs", "2.5")];
    let with = |extra: &[(&'static str, &'static str)]| -> Vec<(&'static str, &'static str)> {
        let mut o = vec![("agents", "20"), ("duration_secs", "2.5")];
        o.extend_from_slice(extra);
        o
    };
    let hold = with(&[("on_neighbor_loss", "hold")]);
    let bridge = with(&[("on_neighbor_loss", "bridge")]);
    let feedback = [
        ("agents", "16"),
        ("duration_secs", "3"),
        ("post_arrival.damping", "0.02"),
        ("post_arrival.damping_substeps", "1"),
        ("post_arrival.absorbing_leader", "true"),
    ];
    type Case<'a> = (&'a str, Option<&'a str>, Option<&'a str>, Vec<(&'a str, &'a str)>, Vec<&'a str>);
    let cases: Vec<Case> = vec![
        ("nominal-100", Some("circle"), None, vec![("agents", "100"), ("record_stride", "1")], vec![]),
        ("nominal-1000", Some("knot"), None, vec![("agents", "1000"), ("duration_secs", "0.5")], vec![]),
        ("line-two-sided", Some("line"), None, with(&[("method", "two-sided")]), vec![]),
        ("sine", Some("sine"), None, short.to_vec(), vec![]),
        ("crash-hold", Some("circle"), None, hold.clone(), vec!["crash:agent=7,at_step=40"]),
        ("crash-leader", Some("circle"), None, hold.clone(), vec!["crash:agent=right-leader,at_step=30"]),
        ("crash-bridge", Some("circle"), None, bridge.clone(), vec!["crash:agent=9,at_step=50"]),
        ("crash-abort", Some("circle"), None, short.to_vec(), vec!["crash:agent=9,at_step=50"]),
        ("drop", Some("circle"), None, short.to_vec(), vec!["drop:agent=[4,12],p=0.3"]),
        ("delay", Some("circle"), None, short.to_vec(), vec!["delay:agent=6,steps=3,at_step=20,until_step=70"]),
        (
            "sensor-noise",
            Some("circle"),
            None,
            short.to_vec(),
            vec!["sensor-noise:agent=[3,10],sigma=0.002,bias=[0.001,0,0]"],
        ),
        ("actuator-noise", Some("circle"), None, short.to_vec(), vec!["actuator-noise:agent=11,sigma=0.05"]),
        ("corrupt-nan", Some("circle"), None, short.to_vec(), vec!["corrupt:agent=5,at_step=30,value=nan"]),
        ("corrupt-absurd", Some("circle"), None, short.to_vec(), vec!["corrupt:agent=14,at_step=60,value=absurd"]),
        (
            "feedback-faults",
            Some("knot"),
            None,
            feedback.to_vec(),
            vec!["drop:agent=5,p=0.2", "sensor-noise:agent=9,sigma=0.001"],
        ),
        (
            "substeps",
            Some("knot"),
            None,
            vec![("agents", "40"), ("duration_secs", "4"), ("post_arrival.damping", "0.05")],
            vec![],
        ),
        (
            "absorbing",
            Some("line"),
            None,
            vec![("agents", "30"), ("duration_secs", "4"), ("post_arrival.absorbing_leader", "true")],
            vec![],
        ),
        (
            "legs-faults",
            None,
            Some("../examples/reformation.toml"),
            vec![("agents", "14")],
            vec!["actuator-noise:agent=4,sigma=0.02"],
        ),
        ("legs", None, Some("../examples/reformation.toml"), vec![("agents", "50")], vec![]),
        (
            "legs-damped",
            None,
            Some("../examples/reformation.toml"),
            vec![("agents", "30"), ("post_arrival.damping", "0.02"), ("post_arrival.absorbing_leader", "true")],
            vec![],
        ),
    ];
    for (tag, preset, file, overrides, faults) in cases {
        let s = setup_from(preset, file, &overrides, &faults);
        let records = wavechain::faults::records(&s.scenario);
        let o = simulate_with_faults(&s, &records, &mut |_| {});
        let [a, b, c, d] = fingerprint(&o);
        println!(
            "fingerprint {tag:>16}: steps {:>5} rec {a:016x} metrics {b:016x} final {c:016x} counters {d:016x}",
            o.steps_done
        );
    }
}
