//! `--set key=value`: the value is a TOML value; a bare word is taken as a string.

use super::ScenarioError;

/// Splits `key=value` and parses the value as TOML (a bare word becomes a string).
pub fn parse_override(text: &str) -> Result<(String, toml::Value), ScenarioError> {
    let Some((key, raw)) = text.split_once('=') else {
        return Err(ScenarioError::new(
            text,
            "an override must look like key=value (e.g. trigger.sigma=0.5)",
        ));
    };
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(ScenarioError::new(
            text,
            "the key must be a dotted path like trigger.sigma",
        ));
    }
    let raw = raw.trim();
    let value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").expect("parsed key"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    Ok((key.to_string(), value))
}

/// Sets `value` at the dotted `key`, creating tables on the way.
pub fn apply_override(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), ScenarioError> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = table;
    for (i, part) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            cur.insert((*part).to_string(), value);
            return Ok(());
        }
        let entry = cur
            .entry((*part).to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(ScenarioError::new(
                    parts[..=i].join("."),
                    format!("is not a table, so `{key}` cannot be set"),
                ))
            }
        };
    }
    unreachable!("split always yields at least one part")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_toml_and_bare_words_are_strings() {
        assert_eq!(
            parse_override("a.b=0.5").unwrap().1,
            toml::Value::Float(0.5)
        );
        assert_eq!(parse_override("a=3").unwrap().1, toml::Value::Integer(3));
        assert_eq!(
            parse_override("network.delay.kind=constant").unwrap().1,
            toml::Value::String("constant".into())
        );
        let (_, v) = parse_override("experiment.x0=[0.5,0.0,0.0]").unwrap();
        assert_eq!(v.as_array().unwrap().len(), 3);
    }

    #[test]
    fn malformed_overrides_are_rejected() {
        assert!(parse_override("sigma").is_err());
        assert!(parse_override("=1").is_err());
        assert!(parse_override("a..b=1").is_err());
    }

    #[test]
    fn overrides_create_and_replace_nested_keys() {
        let mut t: toml::Table = "[trigger]\nh = 0.2\n".parse().unwrap();
        apply_override(&mut t, "trigger.h", toml::Value::Float(0.3)).unwrap();
        apply_override(&mut t, "network.delay.max", toml::Value::Float(0.1)).unwrap();
        assert_eq!(t["trigger"]["h"].as_float(), Some(0.3));
        assert_eq!(t["network"]["delay"]["max"].as_float(), Some(0.1));
        assert!(apply_override(&mut t, "trigger.h.x", toml::Value::Float(1.0)).is_err());
    }
}
