//! The one error type of scenario loading and resolution, with the file, the dotted key
//! and `line:column` of the offending text.
//!
//! Display format: `origin:line:col: key: message`, parts omitted when unknown, e.g.
//! ``scenarios/my.toml:14:1: law.alpah1: unknown field `alpah1` for a `novel` law,
//! expected one of `kind`, `alpha1`, ... (did you mean `alpha1`?)``.
//!
//! What the file says is echoed cut to [`SHOWN_CHARS`] characters ([`shorten`]): the key,
//! and the names and values a message quotes, so a 200 KB key makes a readable line.

use std::borrow::Cow;
use std::fmt;
use std::ops::Range;

use crate::locate;

/// What went wrong, coarsely: the CLI maps every kind to exit status 2, tests and tools
/// may want to tell them apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The spec is neither a readable file nor the name of a built-in scenario.
    NotFound,
    /// The file exists but could not be read (permissions, not UTF-8, ...).
    Io,
    /// Larger, nested deeper, or with longer keys than cohort reads
    /// ([`crate::MAX_SCENARIO_BYTES`], [`crate::MAX_NESTING_DEPTH`],
    /// [`crate::MAX_KEY_SEGMENTS`]); checked before the TOML parser runs.
    Limit,
    /// Not valid TOML.
    Syntax,
    /// Valid TOML that does not fit the schema: unknown key, wrong type, unknown kind,
    /// missing key.
    Schema,
    /// Fits the schema but makes no sense: counts that disagree, a law unfit for the
    /// model, a non-positive time step, ...
    Invalid,
}

/// An error with enough context for the user to find and fix it. Boxed, so that
/// `Result<_, ScenarioError>` stays one pointer wide.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ScenarioError(Box<Details>);

#[derive(Debug, Clone, PartialEq)]
struct Details {
    kind: ErrorKind,
    origin: Option<String>,
    key: Option<String>,
    location: Option<(usize, usize)>,
    message: String,
    span: Option<Range<usize>>,
    /// Whether [`ScenarioError::locate`] may look the key up in the source: not for a
    /// value that was filled in or overridden (it is not what the file says).
    lookup: bool,
}

impl ScenarioError {
    /// Coarse classification.
    pub fn kind(&self) -> ErrorKind {
        self.0.kind
    }

    /// The file path, `builtin:<name>`, or `None` for text without an origin.
    pub fn origin(&self) -> Option<&str> {
        self.0.origin.as_deref()
    }

    /// Dotted key path, e.g. `law.alpha1` or `agents.initial[2]`, whole (the Display
    /// cuts a long one).
    pub fn key(&self) -> Option<&str> {
        self.0.key.as_deref()
    }

    /// 1-based `(line, column)` in the source, where known.
    pub fn location(&self) -> Option<(usize, usize)> {
        self.0.location
    }

    /// What is wrong and, where possible, how to fix it.
    pub fn message(&self) -> &str {
        &self.0.message
    }

    /// Byte range in the source, where known.
    pub fn span(&self) -> Option<Range<usize>> {
        self.0.span.clone()
    }

    fn new(
        kind: ErrorKind,
        origin: Option<String>,
        key: Option<String>,
        message: String,
        span: Option<Range<usize>>,
    ) -> Self {
        ScenarioError(Box::new(Details {
            kind,
            origin,
            key,
            location: None,
            // Every message, once: they quote names and values from the file.
            message: shorten_quoted(&message),
            span,
            lookup: true,
        }))
    }
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let d = &self.0;
        if let Some(origin) = &d.origin {
            write!(f, "{origin}:")?;
            if let Some((line, col)) = d.location {
                write!(f, "{line}:{col}:")?;
            }
            write!(f, " ")?;
        } else if let Some((line, col)) = d.location {
            write!(f, "{line}:{col}: ")?;
        }
        if let Some(key) = &d.key {
            write!(f, "{}: ", shorten(key))?;
        }
        write!(f, "{}", d.message)
    }
}

impl ScenarioError {
    /// A semantic error on `key`, at `span` when the value carries one.
    pub(crate) fn invalid(
        key: impl Into<String>,
        span: Option<Range<usize>>,
        message: impl Into<String>,
    ) -> Self {
        // An empty span is a filled-in default or an override, not a place in the file.
        let unplaced = span.as_ref().is_some_and(|s| s.is_empty());
        let span = span.filter(|s| !s.is_empty());
        let mut e = Self::new(
            ErrorKind::Invalid,
            None,
            Some(key.into()),
            message.into(),
            span,
        );
        e.0.lookup = !unplaced;
        e
    }

    pub(crate) fn not_found(spec: &str, message: String) -> Self {
        Self::new(
            ErrorKind::NotFound,
            Some(spec.to_owned()),
            None,
            message,
            None,
        )
    }

    pub(crate) fn io(spec: &str, message: String) -> Self {
        Self::new(ErrorKind::Io, Some(spec.to_owned()), None, message, None)
    }

    /// Text past a limit of [`crate::limits`], at `location` when there is one.
    pub(crate) fn limit(
        origin: &str,
        key: Option<String>,
        location: Option<(usize, usize)>,
        message: String,
    ) -> Self {
        let mut e = Self::new(
            ErrorKind::Limit,
            Some(origin.to_owned()),
            key,
            message,
            None,
        );
        e.0.location = location;
        e
    }

    /// An error writing a scenario back to TOML.
    pub(crate) fn write(message: String) -> Self {
        Self::new(ErrorKind::Invalid, None, None, message, None)
    }

    /// Fills in the origin and `line:column`, looking the key up in the source when the
    /// error has no span of its own.
    pub(crate) fn locate(mut self, origin: &str, source: &str) -> Self {
        let d = &mut *self.0;
        if d.origin.is_none() {
            d.origin = Some(origin.to_owned());
        }
        if d.span.is_none() && d.lookup {
            d.span = d.key.as_deref().and_then(|k| locate::span_of(source, k));
        }
        if d.location.is_none() {
            d.location = d.span.as_ref().map(|s| locate::line_col(source, s.start));
        }
        self
    }

    /// Converts a toml error: the key path comes from the span, the message is
    /// sharpened for the kind-dependent tables.
    pub(crate) fn from_toml(
        err: &toml::de::Error,
        kind: ErrorKind,
        origin: &str,
        source: &str,
        document: Option<&toml::Table>,
    ) -> Self {
        let span = err.span();
        let mut key = span.as_ref().and_then(|s| locate::path_at(source, s.start));
        let mut message = err.message().trim().to_owned();
        if kind == ErrorKind::Schema {
            // Rust type names mean nothing to a scenario author.
            for (rust, plain) in [
                ("expected usize", "expected a whole number >= 0"),
                ("expected u64", "expected a whole number >= 0"),
                ("expected f64", "expected a number"),
                ("expected a string", "expected a quoted string"),
            ] {
                if message.ends_with(rust) {
                    message = format!("{}{plain}", &message[..message.len() - rust.len()]);
                }
            }
            if let Some(field) = between(&message, "missing field `", "`") {
                key = Some(join(key.as_deref(), field));
            }
            if let (Some(field), Some(k)) = (between(&message, "unknown field `", "`"), &key) {
                let parent = k.rsplit_once('.').map_or("", |(p, _)| p);
                message = unknown_field_message(field, parent, document)
                    .unwrap_or_else(|| with_suggestion(&message, field));
            } else if let Some(variant) = between(&message, "unknown variant `", "`") {
                message = with_suggestion(&message, variant);
            }
        }
        Self::new(kind, None, key, message, span).locate(origin, source)
    }
}

/// How many characters of a key or value a message shows.
pub const SHOWN_CHARS: usize = 80;

/// `text` cut to [`SHOWN_CHARS`] characters, followed by `…(N more bytes)` if it was
/// longer: what a message echoes of a key or value from the file.
pub fn shorten(text: &str) -> Cow<'_, str> {
    shorten_to(text, SHOWN_CHARS)
}

fn shorten_to(text: &str, chars: usize) -> Cow<'_, str> {
    match text.char_indices().nth(chars) {
        None => Cow::Borrowed(text),
        Some((cut, _)) => Cow::Owned(format!(
            "{}…({} more bytes)",
            &text[..cut],
            text.len() - cut
        )),
    }
}

/// `message` with every name or value it quotes cut by [`shorten`]: cohort's messages,
/// the toml parser's and serde's quote keys in backquotes (``duplicate key `a.b` ``) and
/// strings in double quotes, with backslash escapes in serde's (`invalid type: string
/// "…"`). Whatever is left is cut at 50 times [`SHOWN_CHARS`] (a list of expected
/// fields or of the built-in scenarios is a few hundred).
fn shorten_quoted(message: &str) -> String {
    let mut out = String::new();
    let mut rest = message;
    while let Some(open) = rest.find(['`', '"']) {
        let quote = rest.as_bytes()[open];
        out.push_str(&rest[..=open]);
        let inner = &rest[open + 1..];
        let mut escaped = false;
        let close = inner
            .char_indices()
            .find(|&(_, c)| {
                let end = c == quote as char && !escaped;
                escaped = quote == b'"' && c == '\\' && !escaped;
                end
            })
            .map_or(inner.len(), |(i, _)| i);
        out.push_str(&shorten(&inner[..close]));
        // The closing quote, if any, and what follows it.
        rest = &inner[close..];
        if let Some(after) = rest.strip_prefix(quote as char) {
            out.push(quote as char);
            rest = after;
        }
    }
    out.push_str(rest);
    shorten_to(&out, 50 * SHOWN_CHARS).into_owned()
}

fn between<'a>(text: &'a str, open: &str, close: &str) -> Option<&'a str> {
    let start = text.find(open)? + open.len();
    let len = text[start..].find(close)?;
    Some(&text[start..start + len])
}

fn join(parent: Option<&str>, key: &str) -> String {
    match parent {
        Some(p) if !p.is_empty() => format!("{p}.{key}"),
        _ => key.to_owned(),
    }
}

/// serde lists every field of the flat section struct; for the sections whose keys
/// depend on `kind`, list only the ones this kind takes.
fn unknown_field_message(
    field: &str,
    parent: &str,
    document: Option<&toml::Table>,
) -> Option<String> {
    let mut table = document?;
    for part in parent.split('.') {
        table = table.get(part)?.as_table()?;
    }
    let kind = table.get("kind")?.as_str()?;
    let (what, keys) = crate::schema::keys_for(parent, kind)?;
    let mut all: Vec<&str> = vec!["kind"];
    all.extend_from_slice(keys);
    let list: Vec<String> = all.iter().map(|k| format!("`{k}`")).collect();
    let mut message = format!(
        "unknown field `{field}` for {what} `{kind}`, expected one of {}",
        list.join(", ")
    );
    if let Some(s) = suggest(field, &all) {
        message.push_str(&format!(" (did you mean `{s}`?)"));
    }
    Some(message)
}

/// Appends "did you mean" to a serde message that lists the candidates in backticks
/// (`expected one of `a`, `b``, `expected `a` or `b``, `expected `a``).
fn with_suggestion(message: &str, word: &str) -> String {
    let Some((_, list)) = message.split_once("expected ") else {
        return message.to_owned();
    };
    let candidates: Vec<&str> = list.split('`').skip(1).step_by(2).collect();
    match suggest(word, &candidates) {
        Some(s) => format!("{message} (did you mean `{s}`?)"),
        None => message.to_owned(),
    }
}

/// A number for a message: as written in a file (`0.001`, `20`) in the usual range,
/// in exponent form (`1e300`, `1e-12`) where Rust's `{}` would print hundreds of digits.
pub(crate) fn number(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && a.is_finite() && !(1e-6..1e16).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// The closest candidate within a small edit distance, if any (none for a word far
/// longer than any key or name, whose distance would cost its length times theirs).
pub(crate) fn suggest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    if word.len() > 4 * SHOWN_CHARS {
        return None;
    }
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .iter()
        .map(|c| (edit_distance(word, c), *c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// Levenshtein distance, counting a swap of two neighbours as one edit (`alpah1`).
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut best = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                best = best.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = best;
        }
    }
    d[a.len()][b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions() {
        assert_eq!(suggest("alpah1", &["alpha1", "ku"]), Some("alpha1"));
        assert_eq!(suggest("novl", &["novel", "cascade"]), Some("novel"));
        assert_eq!(suggest("zzz", &["novel", "cascade"]), None);
    }

    #[test]
    fn numbers_for_messages() {
        assert_eq!(number(0.001), "0.001");
        assert_eq!(number(20.0), "20");
        assert_eq!(number(1e300), "1e300");
        assert_eq!(number(1e-12), "1e-12");
        assert_eq!(number(f64::INFINITY), "inf");
    }

    #[test]
    fn display_omits_unknown_parts() {
        let e = ScenarioError::invalid("law.k2", None, "must be > 0");
        assert_eq!(e.to_string(), "law.k2: must be > 0");
        let e = e.locate("my.toml", "");
        assert_eq!(e.to_string(), "my.toml: law.k2: must be > 0");
        let e = ScenarioError::invalid("law.k2", Some(11..12), "must be > 0")
            .locate("my.toml", "[law]\nk2 = 0\n");
        assert_eq!(e.to_string(), "my.toml:2:6: law.k2: must be > 0");
    }
}
