//! Built-in scenarios, embedded from `config/presets/*.toml`.

const PRESETS: &[(&str, &str)] = &[
    ("line", include_str!("../presets/line.toml")),
    ("circle", include_str!("../presets/circle.toml")),
    ("knot", include_str!("../presets/knot.toml")),
    ("sine", include_str!("../presets/sine.toml")),
];

const NAMES: &[&str] = &["line", "circle", "knot", "sine"];

/// The names of the built-in presets.
pub fn preset_names() -> &'static [&'static str] {
    NAMES
}

/// The TOML text of a preset, or `None` for an unknown name.
pub fn preset_toml(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}
