//! `[post_arrival]` and `[[legs]]`: parsing, defaults, problems naming their keys.

use wavechain_config::{from_toml_str, max_stable_damping, PostArrivalSpec, Scenario};

#[test]
fn post_arrival_and_legs_parse() {
    let s = from_toml_str(
        "[post_arrival]\ndamping = 0.02\nabsorbing_leader = true\ndamping_substeps = 3\n\
         [[legs]]\nt_arrive_secs = 5.0\n[legs.target]\nkind = \"knot\"\n",
        "s.toml",
    )
    .unwrap();
    assert_eq!(s.post_arrival, PostArrivalSpec { damping: 0.02, damping_substeps: Some(3), absorbing_leader: true });
    assert_eq!(s.legs.len(), 1);
    assert_eq!(s.t_final_secs(), 5.0);
    assert_eq!(s.dims(), 3, "a knot leg makes the scenario 3-D");
    assert_eq!(Scenario::default().post_arrival, PostArrivalSpec::default());
}

#[test]
fn bad_values_name_their_keys() {
    let e = from_toml_str("[post_arrival]\ndampng = 1\n", "s.toml").unwrap_err();
    assert!(e.problems.iter().any(|p| p.key == "post_arrival.dampng" && p.line == Some(2)), "{e}");
    let e = from_toml_str("[post_arrival]\ndamping = -1\n", "s.toml").unwrap_err();
    assert!(e.problems.iter().any(|p| p.key == "post_arrival.damping"), "{e}");
    let e = from_toml_str("[post_arrival]\ndamping_substeps = 0\n", "s.toml").unwrap_err();
    assert!(e.problems.iter().any(|p| p.key == "post_arrival.damping_substeps"), "{e}");
    let e = from_toml_str("integrator = \"rk4\"\n[post_arrival]\nabsorbing_leader = true\n", "s.toml").unwrap_err();
    assert!(e.problems.iter().any(|p| p.key == "integrator"), "{e}");
    let e = from_toml_str("courant = 1.0\n[post_arrival]\ndamping = 1e-9\n", "s.toml").unwrap_err();
    assert!(e.to_string().contains("largest stable damping here is beta = 0"), "{e}");
}

#[test]
fn stability_bound() {
    assert_eq!(max_stable_damping(0.01, 1e-3, 0.5), None);
    assert_eq!(max_stable_damping(0.01, 1e-3, 1.0), Some(0.0));
    let b = max_stable_damping(0.01, 1e-3, 0.9).unwrap();
    // exp(-4 b dt/h^2) = 2 nu^2 - 1 at the bound.
    assert!(((-4.0 * b * 1e-3 / 1e-4).exp() - (2.0 * 0.81 - 1.0)).abs() < 1e-12);
}
