//! Maps byte offsets in a TOML source to dotted key paths (`law.alpha1`,
//! `agents.initial[2]`) and back, and offsets to `line:column`.
//!
//! toml's deserialisation errors carry a byte span but not the key path (and never an
//! array index), and a semantic check on a table (not a scalar) has no
//! `serde_spanned::Spanned` to hold on to. A small scanner that knows just enough TOML
//! to record where every key, value and array element sits answers both questions. It
//! runs only when an error is reported, and on malformed input it simply stops early:
//! the worst case is a less precise key.

use std::ops::Range;

/// One step of a key path.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Seg {
    Key(String),
    Index(usize),
}

/// A key as it appears in a dotted path: bare if it can be, quoted otherwise.
pub(crate) fn key_segment(key: &str) -> String {
    render(&[Seg::Key(key.to_owned())])
}

fn render(path: &[Seg]) -> String {
    let mut out = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                let bare = !k.is_empty()
                    && k.chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
                if bare {
                    out.push_str(k);
                } else {
                    out.push('"');
                    out.push_str(&k.replace('"', "\\\""));
                    out.push('"');
                }
            }
            Seg::Index(i) => {
                out.push('[');
                out.push_str(&i.to_string());
                out.push(']');
            }
        }
    }
    out
}

/// Every `(byte range, key path)` the scanner recognised, in source order.
struct Scanner<'a> {
    src: &'a [u8],
    pos: usize,
    records: Vec<(Range<usize>, String)>,
}

impl<'a> Scanner<'a> {
    fn new(source: &'a str) -> Self {
        Scanner {
            src: source.as_bytes(),
            pos: 0,
            records: Vec::new(),
        }
    }

    fn peek(&self) -> Option<u8> {
        self.src.get(self.pos).copied()
    }

    fn peek_at(&self, ahead: usize) -> Option<u8> {
        self.src.get(self.pos + ahead).copied()
    }

    fn starts_with(&self, s: &[u8]) -> bool {
        self.src[self.pos.min(self.src.len())..].starts_with(s)
    }

    fn record(&mut self, range: Range<usize>, path: &[Seg]) {
        self.records.push((range, render(path)));
    }

    /// Spaces and tabs only.
    fn skip_blank(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t')) {
            self.pos += 1;
        }
    }

    /// Whitespace, newlines and comments.
    fn skip_trivia(&mut self) {
        loop {
            match self.peek() {
                Some(b' ' | b'\t' | b'\r' | b'\n') => self.pos += 1,
                Some(b'#') => self.skip_line(),
                _ => return,
            }
        }
    }

    fn skip_line(&mut self) {
        while let Some(c) = self.peek() {
            self.pos += 1;
            if c == b'\n' {
                return;
            }
        }
    }

    fn scan(mut self) -> Vec<(Range<usize>, String)> {
        let mut table: Vec<Seg> = Vec::new();
        let mut table_start = 0;
        let mut aot_counts: Vec<(String, usize)> = Vec::new();
        loop {
            self.skip_trivia();
            let Some(c) = self.peek() else { break };
            let before = self.pos;
            if c == b'[' {
                self.record(table_start..before, &table);
                let array_of_tables = self.peek_at(1) == Some(b'[');
                self.pos += if array_of_tables { 2 } else { 1 };
                let keep = self.records.len();
                let mut path = self.dotted_key(&[]);
                // A header is located by its whole `[...]`, not by its key segments.
                self.records.truncate(keep);
                self.skip_blank();
                if self.starts_with(b"]]") {
                    self.pos += 2;
                } else if self.peek() == Some(b']') {
                    self.pos += 1;
                }
                if array_of_tables {
                    let name = render(&path);
                    let index = match aot_counts.iter_mut().find(|(n, _)| *n == name) {
                        Some((_, count)) => {
                            *count += 1;
                            *count - 1
                        }
                        None => {
                            aot_counts.push((name, 1));
                            0
                        }
                    };
                    path.push(Seg::Index(index));
                }
                self.record(before..self.pos, &path);
                table = path;
                table_start = before;
                self.skip_line();
            } else {
                self.key_value(&table);
                self.skip_blank();
                if self.peek() != Some(b'\n') {
                    self.skip_line();
                }
            }
            if self.pos == before {
                // Malformed input: never loop in place.
                self.pos += 1;
            }
        }
        self.record(table_start..self.src.len(), &table);
        self.records
    }

    /// `a.b."c d"`: records each prefix and returns the full path below `base`.
    fn dotted_key(&mut self, base: &[Seg]) -> Vec<Seg> {
        let mut path = base.to_vec();
        loop {
            self.skip_blank();
            let start = self.pos;
            let key = match self.peek() {
                Some(b'"') => self.basic_string(),
                Some(b'\'') => self.literal_string(),
                _ => {
                    while matches!(self.peek(), Some(c) if c.is_ascii_alphanumeric() || c == b'_' || c == b'-')
                    {
                        self.pos += 1;
                    }
                    String::from_utf8_lossy(&self.src[start..self.pos]).into_owned()
                }
            };
            if self.pos == start {
                return path;
            }
            path.push(Seg::Key(key));
            self.record(start..self.pos, &path);
            self.skip_blank();
            if self.peek() == Some(b'.') {
                self.pos += 1;
            } else {
                return path;
            }
        }
    }

    fn key_value(&mut self, base: &[Seg]) {
        let start = self.pos;
        let path = self.dotted_key(base);
        if path.len() == base.len() {
            return;
        }
        self.skip_blank();
        if self.peek() != Some(b'=') {
            return;
        }
        self.pos += 1;
        self.skip_blank();
        self.value(&path);
        self.record(start..self.pos, &path);
    }

    fn value(&mut self, path: &[Seg]) {
        let start = self.pos;
        match self.peek() {
            Some(b'"') => {
                self.basic_string();
            }
            Some(b'\'') => {
                self.literal_string();
            }
            Some(b'[') => {
                self.pos += 1;
                let mut index = 0;
                loop {
                    self.skip_trivia();
                    match self.peek() {
                        None => break,
                        Some(b']') => {
                            self.pos += 1;
                            break;
                        }
                        _ => {}
                    }
                    let mut element = path.to_vec();
                    element.push(Seg::Index(index));
                    let element_start = self.pos;
                    self.value(&element);
                    if self.pos == element_start {
                        break;
                    }
                    self.record(element_start..self.pos, &element);
                    self.skip_trivia();
                    match self.peek() {
                        Some(b',') => {
                            self.pos += 1;
                            index += 1;
                        }
                        Some(b']') => {
                            self.pos += 1;
                            break;
                        }
                        _ => break,
                    }
                }
            }
            Some(b'{') => {
                self.pos += 1;
                loop {
                    self.skip_trivia();
                    match self.peek() {
                        None => break,
                        Some(b'}') => {
                            self.pos += 1;
                            break;
                        }
                        _ => {}
                    }
                    let before = self.pos;
                    self.key_value(path);
                    if self.pos == before {
                        break;
                    }
                    self.skip_trivia();
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b'}') => {
                            self.pos += 1;
                            break;
                        }
                        _ => break,
                    }
                }
            }
            _ => {
                while let Some(c) = self.peek() {
                    if matches!(c, b',' | b']' | b'}' | b'\n' | b'\r' | b'#' | b' ' | b'\t') {
                        break;
                    }
                    self.pos += 1;
                }
            }
        }
        self.record(start..self.pos, path);
    }

    /// `"..."` or `"""..."""`; returns the raw contents (escapes kept, good enough for
    /// key names).
    fn basic_string(&mut self) -> String {
        self.string(b'"')
    }

    fn literal_string(&mut self) -> String {
        self.string(b'\'')
    }

    fn string(&mut self, quote: u8) -> String {
        let triple = [quote; 3];
        let multiline = self.starts_with(&triple);
        self.pos += if multiline { 3 } else { 1 };
        let start = self.pos;
        while let Some(c) = self.peek() {
            if quote == b'"' && c == b'\\' {
                self.pos += 2;
                continue;
            }
            if multiline {
                if self.starts_with(&triple) {
                    let end = self.pos;
                    self.pos += 3;
                    // `""""` closes with the extra quote inside the string.
                    while self.peek() == Some(quote) {
                        self.pos += 1;
                    }
                    return String::from_utf8_lossy(&self.src[start..end]).into_owned();
                }
            } else if c == quote || c == b'\n' {
                let end = self.pos;
                if c == quote {
                    self.pos += 1;
                }
                return String::from_utf8_lossy(&self.src[start..end]).into_owned();
            }
            self.pos += 1;
        }
        self.pos = self.pos.min(self.src.len());
        String::from_utf8_lossy(&self.src[start..self.pos]).into_owned()
    }
}

/// The dotted key path of the innermost key, value or array element containing byte
/// `offset` (the table in force when the offset is between entries). `None` at the top
/// level.
pub(crate) fn path_at(source: &str, offset: usize) -> Option<String> {
    let records = Scanner::new(source).scan();
    let mut best: Option<(usize, &String)> = None;
    for (range, path) in &records {
        let inside = range.contains(&offset) || (range.is_empty() && range.start == offset);
        if inside && !path.is_empty() && best.is_none_or(|(len, _)| range.len() <= len) {
            best = Some((range.len(), path));
        }
    }
    best.map(|(_, p)| p.clone())
}

/// Where the key path `path` (as rendered by [`path_at`]) is first written: the key of
/// a key/value pair or a table header, or an array element. Used for semantic errors
/// about tables, which carry no span of their own.
pub(crate) fn span_of(source: &str, path: &str) -> Option<Range<usize>> {
    let records = Scanner::new(source).scan();
    // The smallest record with that exact path is the key itself (for `a = ...`) or
    // the header (for `[a]`); the element for `a[2]`.
    records
        .iter()
        .filter(|(range, p)| p == path && !range.is_empty())
        .min_by_key(|(range, _)| (range.len(), range.start))
        .map(|(range, _)| range.clone())
}

/// 1-based line and column (in characters) of byte `offset`.
pub(crate) fn line_col(source: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(source.len());
    while !source.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &source[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = r#"name = "x"   # comment
[timing]
dt = 0.001

[agents]
initial = [
    [1.0, -3.0],   # one
    [2.0, "a"],
]
formation = { polygon = { radius = 0.5 } }
a.b = 3

[[schedule.intervals]]
from = 1
[[schedule.intervals]]
graph = "G1"
"#;

    fn at(needle: &str) -> Option<String> {
        let offset = SRC.find(needle).expect("needle");
        path_at(SRC, offset)
    }

    #[test]
    fn paths_of_keys_values_and_elements() {
        assert_eq!(at("name").as_deref(), Some("name"));
        assert_eq!(at("dt").as_deref(), Some("timing.dt"));
        assert_eq!(at("0.001").as_deref(), Some("timing.dt"));
        assert_eq!(at("[1.0").as_deref(), Some("agents.initial[0]"));
        assert_eq!(at("-3.0").as_deref(), Some("agents.initial[0][1]"));
        assert_eq!(at("\"a\"").as_deref(), Some("agents.initial[1][1]"));
        assert_eq!(
            at("radius").as_deref(),
            Some("agents.formation.polygon.radius")
        );
        assert_eq!(at("b = 3").as_deref(), Some("agents.a.b"));
        assert_eq!(at("[timing]").as_deref(), Some("timing"));
        assert_eq!(at("from").as_deref(), Some("schedule.intervals[0].from"));
        assert_eq!(at("graph").as_deref(), Some("schedule.intervals[1].graph"));
        // Between entries: the table in force.
        let blank = SRC.find("0.001\n").expect("dt") + 6;
        assert_eq!(path_at(SRC, blank).as_deref(), Some("timing"));
    }

    #[test]
    fn spans_of_paths() {
        let span = span_of(SRC, "agents.initial[1]").expect("span");
        assert_eq!(&SRC[span], "[2.0, \"a\"]");
        let span = span_of(SRC, "agents.formation").expect("span");
        assert_eq!(&SRC[span], "formation");
        let span = span_of(SRC, "timing").expect("span");
        assert_eq!(&SRC[span], "[timing]");
        assert!(span_of(SRC, "law").is_none());
    }

    #[test]
    fn line_and_column() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("é\nx", 3), (2, 1));
        assert_eq!(line_col("éx", 2), (1, 2));
        assert_eq!(line_col("ab", 99), (1, 3));
    }

    #[test]
    fn malformed_input_terminates() {
        for src in [
            "[",
            "a = [1, ",
            "a = {",
            "= = =",
            "a = \"unterminated",
            "[[x",
            "'''",
        ] {
            let _ = path_at(src, 0);
            let _ = span_of(src, "a");
        }
    }
}
