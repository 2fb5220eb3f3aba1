//! The checks every section's resolution shares: a number finite, positive or
//! non-negative, a pair of them, a key the kind needs, no key of another kind. Each
//! error names the dotted key and carries the span of the value (or of `kind = ...`).

use std::ops::Range;

use serde_spanned::Spanned;

use crate::error::ScenarioError;
use crate::schema::{Present, keys_for};

pub(super) type Result<T> = std::result::Result<T, ScenarioError>;

pub(super) fn err(
    key: impl Into<String>,
    span: Option<Range<usize>>,
    message: impl Into<String>,
) -> ScenarioError {
    ScenarioError::invalid(key, span, message)
}

pub(super) fn finite(key: &str, v: &Spanned<f64>) -> Result<f64> {
    let x = *v.get_ref();
    if x.is_finite() {
        Ok(x)
    } else {
        Err(err(
            key,
            Some(v.span()),
            format!("{x} is not a finite number"),
        ))
    }
}

pub(super) fn positive(key: &str, v: &Spanned<f64>) -> Result<f64> {
    let x = finite(key, v)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(err(key, Some(v.span()), format!("{x} must be > 0")))
    }
}

pub(super) fn non_negative(key: &str, v: &Spanned<f64>) -> Result<f64> {
    let x = finite(key, v)?;
    if x >= 0.0 {
        Ok(x)
    } else {
        Err(err(key, Some(v.span()), format!("{x} must be >= 0")))
    }
}

pub(super) fn pair(
    key: &str,
    v: &Spanned<[f64; 2]>,
    need: fn(f64) -> bool,
    what: &str,
) -> Result<[f64; 2]> {
    let x = *v.get_ref();
    if x.iter().all(|c| c.is_finite() && need(*c)) {
        Ok(x)
    } else {
        Err(err(
            key,
            Some(v.span()),
            format!("[{}, {}]: both entries must be {what}", x[0], x[1]),
        ))
    }
}

/// A key the kind needs: its absence is reported at the `kind = ...` line.
pub(super) fn required<'a, T>(
    section: &str,
    name: &str,
    v: &'a Option<Spanned<T>>,
    kind: &str,
    kind_span: &Range<usize>,
) -> Result<&'a Spanned<T>> {
    v.as_ref().ok_or_else(|| {
        err(
            format!("{section}.{name}"),
            Some(kind_span.clone()),
            format!("missing: kind = \"{kind}\" needs `{name}`"),
        )
    })
}

/// Rejects keys that belong to another kind of the same section.
pub(super) fn only_keys_of(section: &str, kind: &str, present: &Present) -> Result<()> {
    let Some((what, allowed)) = keys_for(section, kind) else {
        return Ok(());
    };
    for (key, span) in present {
        if !allowed.contains(key) {
            let list: Vec<String> = allowed.iter().map(|k| format!("`{k}`")).collect();
            return Err(err(
                format!("{section}.{key}"),
                span.clone(),
                format!(
                    "`{key}` is not a parameter of {what} `{kind}`, which takes {}",
                    list.join(", ")
                ),
            ));
        }
    }
    Ok(())
}
