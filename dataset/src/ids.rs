//! Pseudonymous identifiers.

use crate::Error;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Accepts ids made of ASCII letters, digits, `-` and `_`, 1–64 characters: safe as
/// folder names, Arrow values and URL parts on every platform.
fn check_id(kind: &'static str, s: &str) -> Result<(), Error> {
    let ok = !s.is_empty()
        && s.len() <= 64
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(Error::UnknownName {
            kind,
            value: s.to_owned(),
            expected: "1-64 characters of A-Z a-z 0-9 - _".to_owned(),
        })
    }
}

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $kind:literal) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[serde(try_from = "String", into = "String")]
        pub struct $name(String);

        impl $name {
            /// Validates and wraps an id.
            pub fn new(id: impl Into<String>) -> Result<Self, Error> {
                let id = id.into();
                check_id($kind, &id)?;
                Ok(Self(id))
            }

            /// The id as text.
            #[must_use]
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl TryFrom<String> for $name {
            type Error = Error;
            fn try_from(s: String) -> Result<Self, Error> {
                Self::new(s)
            }
        }

        impl From<$name> for String {
            fn from(id: $name) -> String {
                id.0
            }
        }

        impl FromStr for $name {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self, Error> {
                Self::new(s)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }
    };
}

id_type!(
    /// A participant's pseudonym (e.g. `P03`); never a real name. Release builds map it to a
    /// second pseudonym kept out of the release.
    ParticipantId,
    "participant id"
);
id_type!(
    /// A recording session's id, unique within a store and used as its folder name.
    SessionId,
    "session id"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_folder_safe() {
        assert!(ParticipantId::new("P03").is_ok());
        assert!(SessionId::new("P03_s1-kitchen").is_ok());
        for bad in ["", "a/b", "..", "P 3", &"x".repeat(65)] {
            assert!(SessionId::new(bad).is_err(), "{bad:?} accepted");
        }
        let err = serde_json::from_str::<ParticipantId>("\"a/b\"").unwrap_err();
        assert!(err.to_string().contains("participant id"));
    }
}
