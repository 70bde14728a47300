//! A fixed-capacity, inline UTF-8 name for joints, links and frames (no heap).

use core::fmt;

/// Capacity of a [`Name`] in bytes. Longer names are truncated at a character boundary.
pub const NAME_CAPACITY: usize = 48;

/// An inline string of at most [`NAME_CAPACITY`] bytes.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Name {
    bytes: [u8; NAME_CAPACITY],
    len: u8,
}

impl Default for Name {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Name {
    /// The empty name.
    pub const EMPTY: Self = Self {
        bytes: [0; NAME_CAPACITY],
        len: 0,
    };

    /// Copies `s`, truncating at the last character boundary that fits.
    pub fn new(s: &str) -> Self {
        let mut end = s.len().min(NAME_CAPACITY);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; NAME_CAPACITY];
        bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
        Self {
            bytes,
            len: end as u8,
        }
    }

    /// The name as a string slice.
    pub fn as_str(&self) -> &str {
        // Constructed only from whole characters of a `&str`.
        core::str::from_utf8(&self.bytes[..self.len as usize]).unwrap_or("")
    }

    /// True when the name is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl fmt::Debug for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

impl fmt::Display for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<str> for Name {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncates_on_char_boundary() {
        let long = "é".repeat(40); // 80 bytes
        let n = Name::new(&long);
        assert_eq!(n.as_str().len(), 48);
        assert!(n.as_str().chars().all(|c| c == 'é'));
        assert_eq!(Name::new("joint_1").as_str(), "joint_1");
        assert!(Name::new("").is_empty());
    }
}
