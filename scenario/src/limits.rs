//! Bounds on scenario text, checked before the TOML parser sees it: a size limit, a
//! nesting-depth limit on arrays and inline tables, and a limit on the segments of a
//! dotted key or table header, the last two found by a small scanner.
//!
//! The `toml` parser's memory grows with the square of the nesting depth (a 20 KB file
//! nesting 10 000 arrays takes 1.2 GB) and with the square of a dotted key's length (a
//! 20 KB `a.a.a...` key takes 130 MB, 80 KB take 1.7 GB), and the key locator of
//! [`crate::locate`] recurses once per level and keeps every prefix of a key; a real
//! scenario nests three levels at most and its longest key has three segments.

use std::io::Read;

use crate::error::ScenarioError;
use crate::locate;

/// The largest scenario file cohort reads, in bytes (1 MiB). The largest built-in,
/// `sim2-novel-64`, is about 4 KB.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// The deepest nesting of arrays `[` and inline tables `{` a scenario may have. Table
/// headers (`[a]`, `[[a]]`) are not nested values and do not count.
pub const MAX_NESTING_DEPTH: usize = 32;

/// The most segments a dotted key (`a.b."c d" = 1`, also inside an inline table) or a
/// table header (`[a.b]`, `[[a.b]]`) may have; a quoted segment counts as one, whatever
/// dots it holds. The deepest key of the schema, `faults.loss.links`, has three.
pub const MAX_KEY_SEGMENTS: usize = 32;

/// Checks `source` against [`MAX_SCENARIO_BYTES`], [`MAX_NESTING_DEPTH`] and
/// [`MAX_KEY_SEGMENTS`]; `origin` names it in the error. [`crate::parse`] calls this
/// first; it is public for tools that hand scenario text to a TOML parser of their own.
pub fn check_limits(source: &str, origin: &str) -> Result<(), ScenarioError> {
    if source.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(ScenarioError::limit(
            origin,
            None,
            None,
            too_large(Some(source.len() as u64)),
        ));
    }
    match scan(source.as_bytes()) {
        None => Ok(()),
        Some(Refusal::Deep(deep)) => {
            // The text before the offending bracket nests at most MAX_NESTING_DEPTH deep
            // and has no key past MAX_KEY_SEGMENTS (the first refusal is reported), so
            // the locator's recursion and its records are bounded there.
            let key = locate::path_at(&source[..deep.at], deep.outermost);
            Err(ScenarioError::limit(
                origin,
                key,
                Some(locate::line_col(source, deep.at)),
                format!(
                    "arrays and inline tables nest more than {MAX_NESTING_DEPTH} levels \
                     deep here (the limit): cohort refuses deeper nesting, which no \
                     scenario needs and which would make the TOML parser's memory grow \
                     with the square of the depth"
                ),
            ))
        }
        Some(Refusal::Long(long)) => {
            let what = if long.header {
                "a table header"
            } else {
                "a dotted key"
            };
            // The key as written: the locator would keep every one of its prefixes.
            Err(ScenarioError::limit(
                origin,
                Some(source[long.key.clone()].to_owned()),
                Some(locate::line_col(source, long.at)),
                format!(
                    "{what} of more than {MAX_KEY_SEGMENTS} segments (the limit; this one \
                     has {}): cohort refuses longer keys, which no scenario needs and \
                     which would make the TOML parser's memory grow with the square of \
                     the key's length",
                    long.segments
                ),
            ))
        }
    }
}

/// Reads a scenario file, refusing one larger than [`MAX_SCENARIO_BYTES`] from its
/// metadata and again while reading (a device or pipe reports no size: `/dev/zero`
/// would otherwise be read forever).
pub(crate) fn read_file(path: &std::path::Path, spec: &str) -> Result<String, ScenarioError> {
    let cannot = |e: std::io::Error| ScenarioError::io(spec, format!("cannot read: {e}"));
    let file = std::fs::File::open(path).map_err(cannot)?;
    let size = file.metadata().map_err(cannot)?.len();
    if size > MAX_SCENARIO_BYTES {
        return Err(ScenarioError::limit(
            spec,
            None,
            None,
            too_large(Some(size)),
        ));
    }
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(cannot)?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(ScenarioError::limit(spec, None, None, too_large(None)));
    }
    String::from_utf8(bytes)
        .map_err(|e| ScenarioError::io(spec, format!("cannot read: not UTF-8 text ({e})")))
}

/// The message of a size error; `size` is unknown when the read itself went past the
/// limit (a device or pipe).
fn too_large(size: Option<u64>) -> String {
    let size = size.map_or_else(String::new, |n| format!(" ({n} bytes)"));
    format!(
        "the file{size} is larger than the {MAX_SCENARIO_BYTES} bytes (1 MiB) cohort reads \
         from a scenario (the limit; a scenario is a few KB)"
    )
}

/// What the scanner refuses, the first in source order.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Refusal {
    Deep(TooDeep),
    Long(TooLong),
}

/// Where the nesting first goes past the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct TooDeep {
    /// Byte offset of the first bracket past [`MAX_NESTING_DEPTH`].
    at: usize,
    /// Byte offset of the outermost bracket of that nest (where its value starts).
    outermost: usize,
}

/// A dotted key or table header of more than [`MAX_KEY_SEGMENTS`] segments.
#[derive(Debug, Clone, PartialEq, Eq)]
struct TooLong {
    /// Byte offset of the first segment past the limit.
    at: usize,
    /// The whole key, as written (without the brackets of a header).
    key: std::ops::Range<usize>,
    segments: usize,
    header: bool,
}

/// A run of key segments joined by dots (blanks allowed around the dots, as TOML
/// allows them in keys). Values never make a long run: a float or a time has one dot.
#[derive(Debug, Default)]
struct DottedRun {
    start: usize,
    /// Where the last segment ends.
    stop: usize,
    segments: usize,
    /// The first segment past the limit.
    past: Option<usize>,
    /// A dot followed the last segment: the next segment continues the run.
    after_dot: bool,
    /// The last thing seen was a segment: a dot continues the run.
    after_segment: bool,
}

impl DottedRun {
    /// A bare or quoted segment at `start..end`: it continues the run after a dot, else
    /// it ends the run (returned if too long) and starts another.
    fn segment(&mut self, start: usize, end: usize, header: bool) -> Option<TooLong> {
        if !self.after_dot {
            let long = self.end(header);
            if long.is_some() {
                return long;
            }
            self.start = start;
        }
        self.segments += 1;
        if self.segments > MAX_KEY_SEGMENTS && self.past.is_none() {
            self.past = Some(start);
        }
        self.stop = end;
        self.after_dot = false;
        self.after_segment = true;
        None
    }

    /// A dot: it continues the run after a segment, else it ends it.
    fn dot(&mut self, header: bool) -> Option<TooLong> {
        if !self.after_segment {
            return self.end(header);
        }
        self.after_dot = true;
        self.after_segment = false;
        None
    }

    /// Anything but a segment, a dot or a blank: the run is over. Returns it if it was
    /// too long.
    fn end(&mut self, header: bool) -> Option<TooLong> {
        let long = self.past.map(|at| TooLong {
            at,
            key: self.start..self.stop,
            segments: self.segments,
            header,
        });
        *self = DottedRun::default();
        long
    }
}

fn is_bare(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_' || c == b'-'
}

/// Scans for nesting deeper than [`MAX_NESTING_DEPTH`] and keys longer than
/// [`MAX_KEY_SEGMENTS`], skipping comments and the four string forms. Malformed text is
/// the parser's business: this only has to never under-count the brackets the parser
/// will nest on or the segments of a key it will build.
fn scan(src: &[u8]) -> Option<Refusal> {
    let mut depth = 0usize;
    let mut outermost = 0;
    // Only blanks since the last newline: a `[` here at depth 0 opens a table header.
    let mut line_start = true;
    // Inside a table header's brackets (which do not nest).
    let mut header = false;
    let mut run = DottedRun::default();
    let mut i = 0;
    while i < src.len() {
        let c = src[i];
        match c {
            b' ' | b'\t' => {
                i += 1;
                continue;
            }
            b'"' | b'\'' => {
                let end = skip_string(src, i);
                if let Some(long) = run.segment(i, end, header) {
                    return Some(Refusal::Long(long));
                }
                i = end;
            }
            c if is_bare(c) => {
                let end = src[i..]
                    .iter()
                    .position(|&c| !is_bare(c))
                    .map_or(src.len(), |n| i + n);
                if let Some(long) = run.segment(i, end, header) {
                    return Some(Refusal::Long(long));
                }
                i = end;
            }
            b'.' => {
                if let Some(long) = run.dot(header) {
                    return Some(Refusal::Long(long));
                }
                i += 1;
            }
            _ => {
                if let Some(long) = run.end(header) {
                    return Some(Refusal::Long(long));
                }
                match c {
                    b'\n' => {
                        line_start = true;
                        header = false;
                        i += 1;
                        continue;
                    }
                    b'\r' => {
                        i += 1;
                        continue;
                    }
                    b'#' => i = skip_comment(src, i),
                    b'[' if depth == 0 && line_start => {
                        header = true;
                        i += if src.get(i + 1) == Some(&b'[') { 2 } else { 1 };
                    }
                    b']' if header => {
                        header = false;
                        i += 1;
                    }
                    b'[' | b'{' if !header => {
                        if depth == 0 {
                            outermost = i;
                        }
                        depth += 1;
                        if depth > MAX_NESTING_DEPTH {
                            return Some(Refusal::Deep(TooDeep { at: i, outermost }));
                        }
                        i += 1;
                    }
                    b']' | b'}' if !header => {
                        depth = depth.saturating_sub(1);
                        i += 1;
                    }
                    _ => i += 1,
                }
            }
        }
        line_start = false;
    }
    run.end(header).map(Refusal::Long)
}

/// From `#` to the end of the line (the newline is left for the caller).
fn skip_comment(src: &[u8], i: usize) -> usize {
    src[i..]
        .iter()
        .position(|&c| c == b'\n')
        .map_or(src.len(), |n| i + n)
}

/// A string starting at `i` (a quote): basic `"..."` with backslash escapes, literal
/// `'...'`, multi-line `"""..."""` and `'''...'''`. Returns the offset after it. A
/// single-line string ends at a newline too, as the parser would refuse it there.
fn skip_string(src: &[u8], i: usize) -> usize {
    let quote = src[i];
    let escapes = quote == b'"';
    let triple = [quote; 3];
    let multiline = src[i..].starts_with(&triple);
    let mut j = i + if multiline { 3 } else { 1 };
    while j < src.len() {
        let c = src[j];
        if escapes && c == b'\\' {
            j += 2;
            continue;
        }
        if multiline {
            if src[j..].starts_with(&triple) {
                j += 3;
                // `""""` and `"""""`: up to two quotes before the closing three belong
                // to the string.
                let mut extra = 0;
                while extra < 2 && src.get(j) == Some(&quote) {
                    j += 1;
                    extra += 1;
                }
                return j;
            }
        } else if c == quote {
            return j + 1;
        } else if c == b'\n' {
            return j;
        }
        j += 1;
    }
    src.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth_error(src: &str) -> Option<usize> {
        match scan(src.as_bytes()) {
            Some(Refusal::Deep(d)) => Some(d.at),
            _ => None,
        }
    }

    /// The refused key's text and segment count.
    fn key_error(src: &str) -> Option<(&str, usize)> {
        match scan(src.as_bytes()) {
            Some(Refusal::Long(l)) => Some((&src[l.key.clone()], l.segments)),
            _ => None,
        }
    }

    fn dotted(segments: usize, segment: &str) -> String {
        vec![segment; segments].join(".")
    }

    fn nested(levels: usize) -> String {
        format!("x = {}{}\n", "[".repeat(levels), "]".repeat(levels))
    }

    #[test]
    fn counts_arrays_and_inline_tables() {
        assert_eq!(depth_error(&nested(MAX_NESTING_DEPTH)), None);
        assert_eq!(
            depth_error(&nested(MAX_NESTING_DEPTH + 1)),
            Some(4 + MAX_NESTING_DEPTH)
        );
        let tables = format!(
            "x = {}1{}\n",
            "{a=".repeat(MAX_NESTING_DEPTH + 1),
            "}".repeat(MAX_NESTING_DEPTH + 1)
        );
        assert!(depth_error(&tables).is_some());
        // Siblings do not add up.
        let wide = format!("x = [{}]\n", "[[1]], ".repeat(100));
        assert_eq!(depth_error(&wide), None);
    }

    #[test]
    fn skips_strings_comments_and_headers() {
        let deep = "[".repeat(100);
        for text in [
            format!("x = \"{deep}\"\n"),
            format!("x = \"\\\"{deep}\"\n"),
            format!("x = '{deep}'\n"),
            format!("x = \"\"\"\n{deep}\n\"\"\"\n"),
            format!("x = \"\"\"\"\"{deep}\"\"\"\"\"\n"),
            format!("x = '''\n{deep}'''\n"),
            format!("x = 1 # {deep}\n"),
            format!("# {deep}\n"),
            format!("[\"{deep}\"]\n[[a.'{deep}']]\n"),
        ] {
            assert_eq!(depth_error(&text), None, "{text}");
        }
        // After the string, brackets count again.
        let after = format!("x = \"a\" {}\n", "[".repeat(MAX_NESTING_DEPTH + 1));
        assert!(depth_error(&after).is_some());
        // A header only at the start of a line at depth 0: inside an array, a line
        // starting with `[` is a nested value.
        let lines = format!("x = [\n{}\n", "[".repeat(MAX_NESTING_DEPTH));
        assert!(depth_error(&lines).is_some());
        let indented = format!("  [{}]\n", "a".repeat(10));
        assert_eq!(depth_error(&indented), None);
    }

    #[test]
    fn counts_the_segments_of_keys_and_headers() {
        let at = dotted(MAX_KEY_SEGMENTS, "a");
        let past = dotted(MAX_KEY_SEGMENTS + 1, "a");
        for ok in [
            format!("{at} = 1\n"),
            format!("[{at}]\n"),
            format!("[[{at}]]\n"),
            format!("x = {{ {at} = 1 }}\n"),
            // Blanks around the dots, as TOML allows.
            format!("{} = 1\n", vec!["a"; MAX_KEY_SEGMENTS].join(" . ")),
        ] {
            assert_eq!(key_error(&ok), None, "{ok}");
        }
        for (text, key) in [
            (format!("{past} = 1\n"), past.clone()),
            (format!("[{past}]\n"), past.clone()),
            (format!("[[ {past} ]]\n"), past.clone()),
            (format!("x = {{ b = 2, {past} = 1 }}\n"), past.clone()),
            (format!("[t]\n  {past}=1\n"), past.clone()),
        ] {
            assert_eq!(
                key_error(&text),
                Some((key.as_str(), MAX_KEY_SEGMENTS + 1)),
                "{text}"
            );
        }
        // The refusal points at the first segment past the limit.
        let Some(Refusal::Long(l)) = scan(format!("{past} = 1").as_bytes()) else {
            panic!("not refused");
        };
        assert_eq!(l.at, 2 * MAX_KEY_SEGMENTS);
        assert!(!l.header);
    }

    #[test]
    fn a_quoted_segment_counts_once() {
        // Dots inside quotes are part of one segment.
        let inner = dotted(100, "a");
        for quoted in [format!("\"{inner}\""), format!("'{inner}'")] {
            let key = dotted(MAX_KEY_SEGMENTS - 1, "b") + "." + &quoted;
            assert_eq!(key_error(&format!("{key} = 1\n")), None, "{key}");
            assert_eq!(key_error(&format!("[{key}]\n")), None, "{key}");
            let past = format!("{key}.c");
            assert_eq!(
                key_error(&format!("{past} = 1\n")),
                Some((past.as_str(), MAX_KEY_SEGMENTS + 1))
            );
        }
        // Escaped quotes do not end a segment.
        let escaped = format!("\"x\\\".{inner}\"");
        assert_eq!(key_error(&format!("{escaped} = 1\n")), None);
    }

    #[test]
    fn values_strings_and_comments_are_not_keys() {
        let long = dotted(1000, "a");
        for text in [
            format!("x = \"{long}\"\n"),
            format!("x = '{long}'\n"),
            format!("x = \"\"\"\n{long}\n\"\"\"\n"),
            format!("# {long}\n"),
            format!("x = 1 # {long}\n"),
            format!("[t] # {long}\n"),
            // Floats, times and arrays of them: one dot each.
            format!("x = [{}]\n", vec!["1.5"; 1000].join(", ")),
            "t = 1979-05-27T07:32:00.999999-07:00\n".to_string(),
            // Separate keys, one per line or pair, do not add up.
            format!("{}\n", vec!["a.b = 1"; 1000].join("\n")),
            format!("x = {{ {} }}\n", vec!["a.b = 1"; 30].join(", ")),
        ] {
            assert_eq!(key_error(&text), None, "{text}");
        }
    }

    #[test]
    fn malformed_text_terminates() {
        for text in [
            "\"", "'''", "\"\"\"\\", "[", "[[\"", "x = [", "#", "\"\\", ".", "a.", "[a.", "a..b",
        ] {
            let _ = scan(text.as_bytes());
        }
    }
}
