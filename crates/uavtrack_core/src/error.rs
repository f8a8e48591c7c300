//! The one error type of the core; the binding crate maps each variant to a Python exception.

use thiserror::Error;

/// Everything that can go wrong in the core, each variant naming what was wrong and what was expected.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A town name that is not one of the eight procedural towns.
    #[error("unknown town {name:?}; expected one of {expected}")]
    UnknownTown { name: String, expected: String },

    /// A parameter outside its documented range.
    #[error("invalid {name}: got {got}; expected {expected}")]
    InvalidParameter {
        name: String,
        got: String,
        expected: String,
    },

    /// An action chunk of the wrong length or width.
    #[error("invalid action chunk shape: got {got}; expected {expected}")]
    ActionShape { got: String, expected: String },

    /// `step` called before `reset`, or after the episode ended.
    #[error("episode is not running: {0}")]
    EpisodeNotRunning(String),

    /// The sampler could not place a valid start (target in view, in its distance category, free space).
    #[error("could not sample an episode for {what}: {why}")]
    Sampling { what: String, why: String },

    /// A malformed episode spec (JSON or values).
    #[error("invalid episode spec: {0}")]
    Spec(String),

    /// An episode result that the summary cannot read (a damaged or hand-made line).
    #[error("invalid episode result: {0}")]
    EpisodeResult(String),
}

pub type Result<T> = std::result::Result<T, CoreError>;

/// An [`CoreError::InvalidParameter`]: `name` got `got`, `expected` was expected.
pub fn invalid(name: &str, got: impl std::fmt::Display, expected: &str) -> CoreError {
    CoreError::InvalidParameter {
        name: name.to_string(),
        got: got.to_string(),
        expected: expected.to_string(),
    }
}
