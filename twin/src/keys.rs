//! `InvalidKey`: a configuration key whose value is not allowed, and why: what the config
//! tables' `validate` functions return (the file is added by `experiment::Config`, which reads it).

/// A config key (dotted, e.g. `robot.speed`) and why its value is refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("config key `{key}`: {reason}")]
pub struct InvalidKey {
    pub key: String,
    pub reason: String,
}

/// An [`InvalidKey`].
pub fn bad(key: impl Into<String>, reason: impl Into<String>) -> InvalidKey {
    InvalidKey { key: key.into(), reason: reason.into() }
}
