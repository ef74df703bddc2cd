//! Small helpers that turn a bad config value into an [`Error::InvalidConfig`] naming the field.

use crate::error::{Error, Result};

/// Joins a section prefix and a field name into the dotted path users see in errors.
pub fn path(prefix: &str, field: &str) -> String {
    if prefix.is_empty() {
        field.to_owned()
    } else {
        format!("{prefix}.{field}")
    }
}

/// `v` is a finite number.
pub fn finite(prefix: &str, field: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(
            path(prefix, field),
            v,
            "must be a finite number",
        ))
    }
}

/// `v` is finite and > 0.
pub fn positive(prefix: &str, field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            path(prefix, field),
            v,
            "must be finite and > 0",
        ))
    }
}

/// `v` is finite and >= 0.
pub fn non_negative(prefix: &str, field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            path(prefix, field),
            v,
            "must be finite and >= 0",
        ))
    }
}

/// `v` is finite and in `[lo, hi]`.
pub fn in_range(prefix: &str, field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Error::invalid(
            path(prefix, field),
            v,
            format!("must lie in [{lo}, {hi}]"),
        ))
    }
}

/// An interval `[lo, hi]` with `lo <= hi`, both finite and inside `[min, max]`.
pub fn interval(prefix: &str, field: &str, v: [f64; 2], min: f64, max: f64) -> Result<()> {
    let ok = v.iter().all(|x| x.is_finite() && *x >= min && *x <= max) && v[0] <= v[1];
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(
            path(prefix, field),
            format!("[{}, {}]", v[0], v[1]),
            format!("must be an interval [low, high] with low <= high inside [{min}, {max}]"),
        ))
    }
}

/// `v` is at least `min`.
pub fn at_least_usize(prefix: &str, field: &str, v: usize, min: usize) -> Result<()> {
    if v >= min {
        Ok(())
    } else {
        Err(Error::invalid(
            path(prefix, field),
            v,
            format!("must be >= {min}"),
        ))
    }
}
