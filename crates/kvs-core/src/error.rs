//! The one error of a configuration field out of range, shared by every part's `validate`.

/// A configuration field that is out of range: which one, and what is wrong with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FieldError {
    /// The field (dotted, as in the configuration's TOML form where it has one).
    pub field: &'static str,
    /// What is wrong.
    pub reason: &'static str,
}

impl FieldError {
    /// `Ok(())` when `ok`, otherwise the error for `field`.
    pub fn check(ok: bool, field: &'static str, reason: &'static str) -> Result<(), Self> {
        if ok {
            Ok(())
        } else {
            Err(Self { field, reason })
        }
    }
}

impl core::fmt::Display for FieldError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl core::error::Error for FieldError {}
