//! The id of a run: part of every service name and of every file name in /dev/shm, so it
//! is checked once, when it is made, and carried as a type from then on.

use std::fmt;

/// Why a run id is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id `{0}` must be 1–40 characters of [A-Za-z0-9_-]")]
pub struct BadRunId(pub String);

/// A valid run id (1–40 characters of `[A-Za-z0-9_-]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct RunId(String);

impl RunId {
    /// Checks `id` and makes it a run id.
    pub fn new(id: &str) -> Result<Self, BadRunId> {
        let ok = !id.is_empty()
            && id.len() <= 40
            && id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if ok {
            Ok(Self(id.to_string()))
        } else {
            Err(BadRunId(id.to_string()))
        }
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for RunId {
    type Err = BadRunId;
    fn from_str(s: &str) -> Result<Self, BadRunId> {
        Self::new(s)
    }
}

impl TryFrom<String> for RunId {
    type Error = BadRunId;
    fn try_from(s: String) -> Result<Self, BadRunId> {
        Self::new(&s)
    }
}

impl From<RunId> for String {
    fn from(id: RunId) -> Self {
        id.0
    }
}

impl AsRef<std::path::Path> for RunId {
    fn as_ref(&self) -> &std::path::Path {
        self.0.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_restricted_to_file_name_characters() {
        assert!(RunId::new("demo").is_ok());
        assert!(RunId::new("t-1_x").is_ok());
        assert!(RunId::new("").is_err());
        assert!(RunId::new("a/b").is_err());
        assert!(RunId::new(&"x".repeat(41)).is_err());
    }

    #[test]
    fn a_run_id_reads_back_from_json_only_when_valid() {
        let id: RunId = serde_json::from_str("\"r1\"").unwrap();
        assert_eq!(id.as_str(), "r1");
        assert!(serde_json::from_str::<RunId>("\"a b\"").is_err());
    }
}
