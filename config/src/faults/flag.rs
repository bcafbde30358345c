//! The `--fault` flag's syntax, `kind:key=value,...`, turned into the TOML table a
//! `[[fault]]` would be (then parsed as any other).

/// Turn a command-line fault `kind:key=value,key=value` into a TOML inline table.
/// Values are TOML values (numbers, arrays like `[1,2,3]`, quoted strings) or bare words.
pub fn fault_flag_to_toml(spec: &str) -> Result<String, String> {
    let (kind, rest) = spec.split_once(':').unwrap_or((spec, ""));
    let kind = kind.trim();
    if kind.is_empty() {
        return Err("expected kind:key=value,... (e.g. crash:agent=37,at_secs=1)".into());
    }
    let mut items = vec![format!("kind = {}", quote(kind))];
    // Split on commas outside brackets, so bias=[0,0.1,0] stays whole.
    let mut depth = 0i32;
    let mut cur = String::new();
    let mut parts = Vec::new();
    for ch in rest.chars() {
        match ch {
            '[' => depth += 1,
            ']' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    parts.push(cur);
    for part in parts.iter().map(|p| p.trim()).filter(|p| !p.is_empty()) {
        let (k, v) = part.split_once('=').ok_or_else(|| format!("`{part}` is not key=value"))?;
        let k = k.trim().replace('-', "_");
        let v = v.trim();
        // `value=nan` names a corrupt value, not the float NaN; a named robot is a string.
        let word = matches!(k.as_str(), "value" | "kind") || (k == "agent" && v.starts_with(char::is_alphabetic));
        let is_toml = !word && toml::from_str::<toml::Table>(&format!("v = {v}")).is_ok();
        items.push(format!("{k} = {}", if is_toml { v.to_string() } else { quote(v) }));
    }
    Ok(format!("{{ {} }}", items.join(", ")))
}

fn quote(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}
