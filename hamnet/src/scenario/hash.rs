//! The identity of a resolved scenario: SHA-256 of its canonical TOML. Certificates and
//! the processes of a run compare it; it is written as 64 hex digits.

use std::fmt;

/// SHA-256 of a scenario's canonical TOML.
#[derive(Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct ScenarioHash([u8; 32]);

/// Text that is not 64 hex digits.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a scenario hash (64 hex digits)")]
pub struct BadScenarioHash(pub String);

impl ScenarioHash {
    /// The hash of `canonical` (the scenario's canonical TOML).
    pub fn of(canonical: &str) -> Self {
        use sha2::{Digest, Sha256};
        Self(Sha256::digest(canonical.as_bytes()).into())
    }

    /// The 32 bytes (what the start barrier's message carries).
    pub fn bytes(&self) -> [u8; 32] {
        self.0
    }

    /// From the 32 bytes.
    pub fn from_bytes(b: [u8; 32]) -> Self {
        Self(b)
    }

    /// The first 16 hex digits, for messages.
    pub fn short(&self) -> String {
        self.to_string()[..16].to_string()
    }
}

impl fmt::Display for ScenarioHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

impl fmt::Debug for ScenarioHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ScenarioHash({self})")
    }
}

impl std::str::FromStr for ScenarioHash {
    type Err = BadScenarioHash;
    fn from_str(s: &str) -> Result<Self, BadScenarioHash> {
        let bad = || BadScenarioHash(s.to_string());
        if s.len() != 64 || !s.is_ascii() {
            return Err(bad());
        }
        let mut out = [0u8; 32];
        for (i, b) in out.iter_mut().enumerate() {
            *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
        }
        Ok(Self(out))
    }
}

impl TryFrom<String> for ScenarioHash {
    type Error = BadScenarioHash;
    fn try_from(s: String) -> Result<Self, BadScenarioHash> {
        s.parse()
    }
}

impl From<ScenarioHash> for String {
    fn from(h: ScenarioHash) -> Self {
        h.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hash_round_trips_through_its_hex_form_and_rejects_anything_else() {
        let h = ScenarioHash::of("x = 1");
        assert_eq!(h.to_string().len(), 64);
        assert_eq!(h.to_string().parse::<ScenarioHash>().unwrap(), h);
        assert!("abc".parse::<ScenarioHash>().is_err());
        assert!("g".repeat(64).parse::<ScenarioHash>().is_err());
        assert_eq!(h.short().len(), 16);
    }
}
