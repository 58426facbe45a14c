//! Typed errors of the `core` layer.

/// What can go wrong when building configuration or physical inputs.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The configuration text is not valid TOML, or has a key binast does not know
    /// (unknown keys are rejected so a misspelt threshold is never silently ignored).
    #[error("invalid configuration: {0}")]
    ConfigParse(#[from] toml::de::Error),

    /// A configuration value is outside the range that makes sense for it.
    #[error("configuration value `{key}` = {value} is invalid: {reason}")]
    ConfigValue {
        /// Dotted TOML key, e.g. `crosstrack.upscale`.
        key: &'static str,
        /// The offending value as written.
        value: String,
        /// Which range it must lie in.
        reason: &'static str,
    },

    /// A survey name that has no built-in profile.
    #[error("unknown survey `{0}` (built-in profiles: ps1, lsst)")]
    UnknownSurvey(String),

    /// A physical argument outside its domain (negative diameter, distance ≤ 0, …).
    #[error("invalid argument `{name}` = {value}: {reason}")]
    InvalidArgument {
        /// Argument name as the user sees it.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The domain it must lie in.
        reason: &'static str,
    },
}

/// Returns `Ok(v)` if `v` is finite and strictly positive, else an [`CoreError::InvalidArgument`].
pub fn require_positive(name: &'static str, v: f64) -> Result<f64, CoreError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(CoreError::InvalidArgument {
            name,
            value: v,
            reason: "must be a finite number > 0",
        })
    }
}
