//! Random 128-bit identifiers, as 32 lowercase hex digits, parsed strictly: every
//! store path is built from a parsed id, never from request text.

use std::fmt;

#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Id(u128);

/// Why a path segment is not an id.
#[derive(Debug, thiserror::Error)]
#[error("'{shown}' is not an id: expected 32 lowercase hexadecimal digits")]
pub struct BadId {
    shown: String,
}

impl Id {
    /// A fresh random id from the operating system's generator.
    pub fn random() -> Id {
        let mut b = [0u8; 16];
        // The OS generator failing is not recoverable in a server; it does not happen
        // on Linux once booted.
        getrandom::fill(&mut b).expect("the operating system's random generator");
        Id(u128::from_le_bytes(b))
    }

    pub fn parse(s: &str) -> Result<Id, BadId> {
        let ok = s.len() == 32 && s.bytes().all(|c| matches!(c, b'0'..=b'9' | b'a'..=b'f'));
        if !ok {
            let shown: String = s.chars().take(40).collect();
            return Err(BadId { shown });
        }
        u128::from_str_radix(s, 16)
            .map(Id)
            .map_err(|_| BadId { shown: s.into() })
    }
}

impl fmt::Display for Id {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:032x}", self.0)
    }
}

impl fmt::Debug for Id {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_anything_else() {
        let id = Id::random();
        assert_eq!(Id::parse(&id.to_string()).unwrap(), id);
        assert_ne!(Id::random(), id);
        for bad in [
            "",
            "../../etc/passwd",
            "0123456789abcdef0123456789abcde",
            "0123456789ABCDEF0123456789abcdef",
            "0123456789abcdef0123456789abcdeg",
            "+123456789abcdef0123456789abcdef",
        ] {
            assert!(Id::parse(bad).is_err(), "{bad}");
        }
    }
}
