//! Range and consistency checks shared by every stage's config section. At
//! the bottom of the import graph: it imports nothing of the crate, so each
//! stage can own its config type and `config` only aggregates them.

use std::fmt;

/// A range or consistency problem in one section, `key` relative to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    pub key: &'static str,
    pub msg: String,
}

impl Invalid {
    pub(crate) fn new(key: &'static str, msg: impl Into<String>) -> Self {
        Invalid {
            key,
            msg: msg.into(),
        }
    }
}

/// Checks `lo <= v <= hi` for a config value.
pub(crate) fn in_range<T: PartialOrd + fmt::Display + Copy>(
    key: &'static str,
    v: T,
    lo: T,
    hi: T,
) -> Result<(), Invalid> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be between {lo} and {hi}, got {v}"),
        ))
    }
}
