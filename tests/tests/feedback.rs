//! Beyond the paper, on the reference simulator: feedback after arrival (math note,
//! section 8) and re-formation through several targets.

use wavechain::sim::simulate;
use wavechain::summary::{PerfSummary, Summary};
use wavechain::Setup;
use wavechain_config::{load, Scenario, Source};

fn scenario(preset: Option<&str>, text: Option<&str>, overrides: &[(&str, &str)]) -> Result<Scenario, String> {
    let file = text.map(|t| {
        let dir = std::env::temp_dir().join(format!("wavechain-feedback-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join(format!("s{}.toml", t.len() ^ (t.as_ptr() as usize)));
        std::fs::write(&f, t).unwrap();
        f
    });
    let source = Source {
        preset: preset.map(Into::into),
        file,
        overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
    };
    load(&source).map_err(|e| e.to_string())
}

fn preset(name: &str, overrides: &[(&str, &str)]) -> Scenario {
    scenario(Some(name), None, overrides).unwrap_or_else(|e| panic!("{e}"))
}

fn run(s: Scenario) -> Summary {
    let setup = Setup::new(s).unwrap_or_else(|e| panic!("{e}"));
    let out = simulate(&setup, &mut |_| {});
    let mut summary = Summary::new("simulate", &setup, &out.metrics, out.steps_done, PerfSummary::default());
    summary.legs = out.legs;
    summary
}

/// T + 6/c with the paper's T = 2, c = 2.
const DURATION: &str = "5";

#[test]
fn damping_after_arrival_removes_the_knot_residual() {
    let open = run(preset("knot", &[("duration_secs", DURATION)]));
    let damped = run(preset("knot", &[("duration_secs", DURATION), ("post_arrival.damping", "0.02")]));
    let (o, d) = (open.error.late_window_max.unwrap(), damped.error.late_window_max.unwrap());
    eprintln!("knot N=100 late window: open {o:e}, damped {d:e}: {}x", o / d);
    assert!(o / d >= 100.0, "open {o:e} damped {d:e}: only {}x", o / d);
    // Before T nothing changes.
    assert_eq!(open.error.at_arrival_max, damped.error.at_arrival_max);
}

#[test]
fn damping_and_absorbing_leader_at_n_1000() {
    let base = [("agents", "1000"), ("duration_secs", DURATION)];
    let with = |extra: &[(&'static str, &'static str)]| {
        let mut o = base.to_vec();
        o.extend_from_slice(extra);
        run(preset("circle", &o))
    };
    let open = with(&[]);
    let both = with(&[("post_arrival.damping", "0.02"), ("post_arrival.absorbing_leader", "true")]);
    let absorb = with(&[("post_arrival.absorbing_leader", "true")]);
    let late = |s: &Summary| s.error.late_window_max.unwrap();
    let later = |s: &Summary| s.error.later_window_max.unwrap();
    eprintln!(
        "circle N=1000 late: open {:e} both {:e} ({}x); later: open {:e} absorbing {:e} ({}x)",
        late(&open),
        late(&both),
        late(&open) / late(&both),
        later(&open),
        later(&absorb),
        later(&open) / later(&absorb)
    );
    assert!(late(&open) / late(&both) >= 20.0);
    assert!(later(&open) / later(&absorb) >= 5.0);
}
