//! Bounds on scenario text, checked before the TOML parser sees it: a size limit, and a
//! nesting-depth limit on arrays and inline tables found by a small scanner.
//!
//! The `toml` parser's memory grows with the square of the nesting depth (a 20 KB file
//! nesting 10 000 arrays takes 1.2 GB), and the key locator of [`crate::locate`]
//! recurses once per level; a real scenario nests three levels at most.

use std::io::Read;

use crate::error::ScenarioError;
use crate::locate;

/// The largest scenario file cohort reads, in bytes (1 MiB). The largest built-in,
/// `sim2-novel-64`, is about 4 KB.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// The deepest nesting of arrays `[` and inline tables `{` a scenario may have. Table
/// headers (`[a]`, `[[a]]`) are not nested values and do not count.
pub const MAX_NESTING_DEPTH: usize = 32;

/// Checks `source` against [`MAX_SCENARIO_BYTES`] and [`MAX_NESTING_DEPTH`]; `origin`
/// names it in the error. [`crate::parse`] calls this first; it is public for tools
/// that hand scenario text to a TOML parser of their own.
pub fn check_limits(source: &str, origin: &str) -> Result<(), ScenarioError> {
    if source.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(ScenarioError::limit(
            origin,
            None,
            None,
            too_large(Some(source.len() as u64)),
        ));
    }
    if let Some(deep) = too_deep(source.as_bytes()) {
        // The text before the offending bracket nests at most MAX_NESTING_DEPTH deep,
        // so the locator's recursion is bounded there.
        let key = locate::path_at(&source[..deep.at], deep.outermost);
        return Err(ScenarioError::limit(
            origin,
            key,
            Some(locate::line_col(source, deep.at)),
            format!(
                "arrays and inline tables nest more than {MAX_NESTING_DEPTH} levels deep \
                 here (the limit): cohort refuses deeper nesting, which no scenario needs \
                 and which would make the TOML parser's memory grow with the square of \
                 the depth"
            ),
        ));
    }
    Ok(())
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

/// Where the nesting first goes past the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct TooDeep {
    /// Byte offset of the first bracket past [`MAX_NESTING_DEPTH`].
    at: usize,
    /// Byte offset of the outermost bracket of that nest (where its value starts).
    outermost: usize,
}

/// Scans for nesting deeper than [`MAX_NESTING_DEPTH`], skipping comments and the four
/// string forms. Malformed text is the parser's business: this only has to never
/// under-count the brackets the parser will nest on.
fn too_deep(src: &[u8]) -> Option<TooDeep> {
    let mut depth = 0usize;
    let mut outermost = 0;
    // Only blanks since the last newline: a `[` here at depth 0 opens a table header.
    let mut line_start = true;
    let mut i = 0;
    while i < src.len() {
        let c = src[i];
        match c {
            b'\n' => {
                line_start = true;
                i += 1;
                continue;
            }
            b' ' | b'\t' | b'\r' => {
                i += 1;
                continue;
            }
            b'#' => i = skip_comment(src, i),
            b'"' | b'\'' => i = skip_string(src, i),
            b'[' if depth == 0 && line_start => i = skip_header(src, i),
            b'[' | b'{' => {
                if depth == 0 {
                    outermost = i;
                }
                depth += 1;
                if depth > MAX_NESTING_DEPTH {
                    return Some(TooDeep { at: i, outermost });
                }
                i += 1;
            }
            b']' | b'}' => {
                depth = depth.saturating_sub(1);
                i += 1;
            }
            _ => i += 1,
        }
        line_start = false;
    }
    None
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

/// A table header `[a.b]` or `[[a]]` starting at `i`: up to its closing bracket(s), with
/// quoted keys skipped as strings (`["a]b"]`). Stops at a newline if unclosed.
fn skip_header(src: &[u8], i: usize) -> usize {
    let mut j = i + 1;
    if src.get(j) == Some(&b'[') {
        j += 1;
    }
    while j < src.len() {
        match src[j] {
            b'"' | b'\'' => j = skip_string(src, j),
            b'\n' => return j,
            b']' => {
                j += 1;
                if src.get(j) == Some(&b']') {
                    j += 1;
                }
                return j;
            }
            _ => j += 1,
        }
    }
    src.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth_error(src: &str) -> Option<usize> {
        too_deep(src.as_bytes()).map(|d| d.at)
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
    fn malformed_text_terminates() {
        for text in ["\"", "'''", "\"\"\"\\", "[", "[[\"", "x = [", "#", "\"\\"] {
            let _ = too_deep(text.as_bytes());
        }
    }
}
