#[test]
fn show() {
    for t in ["agnets = 100\nagents = \"many\"\n[target]\nkind=\"line\"\nradius=2\nfrom=[1,2,3,4]\n[runtime]\nfoo=1\n",
              "target = 5\ninitial = {kind=\"point\", at=\"x\"}\nwave_speed = 0.5\ndt_secs=1\n",
              "[target]\nkind = 3\n", "[initial]\nkind=\"curve\"\ncurve={kind=\"knot\", freq=1}\n",
              "a = [\n", "dims = 300\nseed = -1\n", "[target]\nkind=\"points\"\n"] {
        match wavechain_config::from_toml_str(t, "s.toml") { Ok(_) => println!("OK"), Err(e) => println!("{e}\n---") }
    }
    let e = wavechain_config::load(&wavechain_config::Source{preset:Some("x".into()), file:None, overrides: vec![("target.radius".into(),"-1".into()),("agents".into(),"1.5".into())]}).unwrap_err();
    println!("{e}");
}
