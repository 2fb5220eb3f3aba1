//! The grid of a campaign: `--seeds A..B`, `--set KEY=V1,V2,...` (dotted keys of the
//! scenario file), their cartesian product, the runs it enumerates in a fixed order, and
//! the deterministic slices of it that `--shard I/N` runs.
//!
//! Order: the first `--set` varies slowest, the seeds fastest, so the runs of one grid
//! point are neighbours (`index = point * seeds + seed position`). Everything here is a
//! pure function of the flags: two machines given the same flags agree on every index,
//! folder name and shard.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{Result, SweepError};

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Segment {
    Key(String),
    Index(usize),
}

/// A dotted key of the scenario file: `law.k2`, `faults.events[0].duration` (also
/// written `faults.events.0.duration`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyPath {
    text: String,
    pub segments: Vec<Segment>,
}

impl KeyPath {
    /// The key as the user wrote it.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// A form safe in file names: `faults.events.0.duration`.
    pub fn file_safe(&self) -> String {
        self.segments
            .iter()
            .map(|s| match s {
                Segment::Key(k) => cohort_runfolder::claim::file_safe(k),
                Segment::Index(i) => i.to_string(),
            })
            .collect::<Vec<_>>()
            .join(".")
    }
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl FromStr for KeyPath {
    type Err = SweepError;

    fn from_str(text: &str) -> Result<KeyPath> {
        let bad = |why: &str| SweepError::Usage(format!("--set: key `{text}`: {why}"));
        if text.is_empty() {
            return Err(bad("empty key"));
        }
        let mut segments = Vec::new();
        for part in text.split('.') {
            let (name, mut rest) = match part.find('[') {
                Some(i) => part.split_at(i),
                None => (part, ""),
            };
            if name.is_empty() && segments.is_empty() {
                return Err(bad("a key starts with a name"));
            }
            if !name.is_empty() {
                if name.bytes().all(|b| b.is_ascii_digit()) {
                    let i = name.parse().map_err(|_| bad("index too large"))?;
                    segments.push(Segment::Index(i));
                } else if name
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
                {
                    segments.push(Segment::Key(name.to_owned()));
                } else {
                    return Err(bad("names are letters, digits, `_` and `-`"));
                }
            } else if rest.is_empty() {
                return Err(bad("empty part between dots"));
            }
            while !rest.is_empty() {
                let close = rest.find(']').ok_or_else(|| bad("`[` without its `]`"))?;
                let index = rest[1..close]
                    .parse::<usize>()
                    .map_err(|_| bad("an index is a whole number, e.g. `events[0]`"))?;
                segments.push(Segment::Index(index));
                rest = &rest[close + 1..];
                if !rest.is_empty() && !rest.starts_with('[') {
                    return Err(bad("`]` must end the part or be followed by `[`"));
                }
            }
        }
        Ok(KeyPath {
            text: text.to_owned(),
            segments,
        })
    }
}

/// `--set KEY=V1,V2,...`: a key and the values (TOML text, or a bare string) it takes.
#[derive(Debug, Clone, PartialEq)]
pub struct SetArg {
    pub key: KeyPath,
    /// Each value as written (a number, a bool, a string, an array or inline table in
    /// TOML syntax); typed against the scenario in [`crate::apply`].
    pub values: Vec<String>,
}

impl FromStr for SetArg {
    type Err = SweepError;

    fn from_str(text: &str) -> Result<SetArg> {
        let (key, values) = text.split_once('=').ok_or_else(|| {
            SweepError::Usage(format!(
                "--set {text}: write KEY=V1,V2,... (e.g. --set law.k2=1,2,4)"
            ))
        })?;
        let key: KeyPath = key.trim().parse()?;
        if matches!(key.segments.as_slice(), [Segment::Key(k)] if k == "seed") {
            return Err(SweepError::Usage(
                "--set seed=...: sweep seeds with --seeds A..B (each run's seed is in its row)"
                    .into(),
            ));
        }
        let values = split_values(values).map_err(|why| SweepError::Set {
            key: key.to_string(),
            value: values.to_owned(),
            message: why,
        })?;
        Ok(SetArg { key, values })
    }
}

/// Splits `V1,V2,...` at the commas outside brackets, braces and quotes, so that
/// `[0.0, 1.0],[1.0, 2.0]` is two arrays.
pub fn split_values(text: &str) -> std::result::Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut current = String::new();
    let mut escaped = false;
    for c in text.chars() {
        if let Some(q) = quote {
            current.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' && q == '"' {
                escaped = true;
            } else if c == q {
                quote = None;
            }
            continue;
        }
        match c {
            '"' | '\'' => {
                quote = Some(c);
                current.push(c);
            }
            '[' | '{' => {
                depth += 1;
                current.push(c);
            }
            ']' | '}' => {
                depth -= 1;
                if depth < 0 {
                    return Err(format!("unbalanced `{c}`"));
                }
                current.push(c);
            }
            ',' if depth == 0 => out.push(std::mem::take(&mut current)),
            c => current.push(c),
        }
    }
    if quote.is_some() {
        return Err("unterminated quote".into());
    }
    if depth != 0 {
        return Err("unbalanced brackets".into());
    }
    out.push(current);
    let out: Vec<String> = out.into_iter().map(|v| v.trim().to_owned()).collect();
    if out.iter().any(String::is_empty) {
        return Err("an empty value (two commas, or a comma at an end)".into());
    }
    Ok(out)
}

/// The seeds of a campaign: `A..B` (B excluded, as in Rust), `A..=B`, `N` or `a,b,c`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Seeds(pub Vec<u64>);

/// At most this many seeds: a larger range is a typo, not a campaign.
pub const MAX_SEEDS: u64 = 10_000_000;

impl FromStr for Seeds {
    type Err = SweepError;

    fn from_str(text: &str) -> Result<Seeds> {
        let bad = |why: &str| SweepError::Usage(format!("--seeds {text}: {why}"));
        let number = |s: &str| {
            s.trim()
                .parse::<u64>()
                .map_err(|_| bad("seeds are whole numbers >= 0 (e.g. 0..50, 0..=9, 3 or 1,5,9)"))
        };
        let seeds: Vec<u64> = if let Some((a, b)) = text.split_once("..=") {
            let (a, b) = (number(a)?, number(b)?);
            if b < a {
                return Err(bad("the range is empty"));
            }
            if b - a >= MAX_SEEDS {
                return Err(bad(&format!("more than {MAX_SEEDS} seeds")));
            }
            (a..=b).collect()
        } else if let Some((a, b)) = text.split_once("..") {
            let (a, b) = (number(a)?, number(b)?);
            if b <= a {
                return Err(bad(
                    "the range is empty (A..B leaves B out: 0..4 is 0, 1, 2, 3)",
                ));
            }
            if b - a > MAX_SEEDS {
                return Err(bad(&format!("more than {MAX_SEEDS} seeds")));
            }
            (a..b).collect()
        } else {
            text.split(',').map(number).collect::<Result<_>>()?
        };
        let mut sorted = seeds.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != seeds.len() {
            return Err(bad("a seed is repeated"));
        }
        Ok(Seeds(seeds))
    }
}

/// `--shard I/N`: the I-th (1-based) of N slices of the runs: run `index` belongs to
/// shard `index mod N + 1`. Round robin rather than blocks: neighbouring runs (one grid
/// point's seeds, or one value's neighbours) cost about the same, so every shard gets a
/// fair share of the slow ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Whether run `index` is this shard's.
    pub fn contains(&self, index: usize) -> bool {
        index % self.count == self.index - 1
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = SweepError;

    fn from_str(text: &str) -> Result<Shard> {
        let bad = || {
            SweepError::Usage(format!(
                "--shard {text}: write I/N with 1 <= I <= N (e.g. --shard 2/8)"
            ))
        };
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// One swept key and its values, typed.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub key: KeyPath,
    pub values: Vec<toml::Value>,
}

impl Axis {
    /// Value `i` as a table cell: a string bare, anything else in TOML syntax.
    pub fn text(&self, i: usize) -> String {
        value_text(&self.values[i])
    }

    /// Whether every value is a number (the figures then have a numeric x axis).
    pub fn numeric(&self) -> bool {
        self.values.iter().all(|v| number(v).is_some())
    }
}

/// A value as a table cell: a string bare, anything else in TOML syntax.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// A TOML number as f64.
pub fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// One run of a campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Position in the whole campaign (every shard agrees on it).
    pub index: usize,
    /// The grid point (without the seed).
    pub point: usize,
    /// The value index of each axis.
    pub choice: Vec<usize>,
    pub seed: u64,
    /// The run's folder under `runs/`, e.g. `007-law.k2=2.0-seed3`.
    pub name: String,
}

/// The whole grid: axes in the order of the `--set` flags, and the seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub axes: Vec<Axis>,
    pub seeds: Vec<u64>,
}

impl Grid {
    /// Grid points (products of the axes' values), without seeds.
    pub fn points(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }

    /// Runs: points times seeds.
    pub fn len(&self) -> usize {
        self.points() * self.seeds.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The value index of every axis at grid point `point` (the first axis slowest).
    pub fn choice(&self, point: usize) -> Vec<usize> {
        let mut rest = point;
        let mut out = vec![0; self.axes.len()];
        for (slot, axis) in out.iter_mut().zip(&self.axes).rev() {
            *slot = rest % axis.values.len();
            rest /= axis.values.len();
        }
        out
    }

    /// The axes swept over more than one value (the figures' x axes).
    pub fn swept(&self) -> Vec<usize> {
        (0..self.axes.len())
            .filter(|&i| self.axes[i].values.len() > 1)
            .collect()
    }

    /// Run `index`.
    pub fn run(&self, index: usize) -> RunSpec {
        let s = self.seeds.len();
        let point = index / s;
        let seed = self.seeds[index % s];
        let choice = self.choice(point);
        let width = (self.len().max(1) - 1).to_string().len().max(3);
        let mut name = format!("{index:0width$}");
        // A key set to one value is the same in every run: it names none of them.
        for (axis, &c) in self
            .axes
            .iter()
            .zip(&choice)
            .filter(|(a, _)| a.values.len() > 1)
        {
            name.push('-');
            name.push_str(&axis.key.file_safe());
            name.push('=');
            name.push_str(&cohort_runfolder::claim::file_safe(&axis.text(c)));
        }
        // Long arrays would make unwieldy names: the index keeps them unique anyway.
        if name.len() > 150 {
            let mut cut = 150;
            while !name.is_char_boundary(cut) {
                cut -= 1;
            }
            name.truncate(cut);
        }
        name.push_str(&format!("-seed{seed}"));
        RunSpec {
            index,
            point,
            choice,
            seed,
            name,
        }
    }

    /// Every run, in index order.
    pub fn runs(&self) -> impl Iterator<Item = RunSpec> + '_ {
        (0..self.len()).map(|i| self.run(i))
    }

    /// The runs of one shard (all of them without one), in index order.
    pub fn shard_runs(&self, shard: Option<Shard>) -> Vec<RunSpec> {
        (0..self.len())
            .filter(|&i| shard.is_none_or(|s| s.contains(i)))
            .map(|i| self.run(i))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(key: &str, values: &[f64]) -> Axis {
        Axis {
            key: key.parse().unwrap(),
            values: values.iter().map(|&v| toml::Value::Float(v)).collect(),
        }
    }

    #[test]
    fn keys_parse_with_indices_either_way() {
        let k: KeyPath = "faults.events[0].duration".parse().unwrap();
        let same: KeyPath = "faults.events.0.duration".parse().unwrap();
        assert_eq!(k.segments, same.segments);
        assert_eq!(
            k.segments,
            vec![
                Segment::Key("faults".into()),
                Segment::Key("events".into()),
                Segment::Index(0),
                Segment::Key("duration".into()),
            ]
        );
        assert_eq!(k.file_safe(), "faults.events.0.duration");
        assert_eq!(k.as_str(), "faults.events[0].duration");
        let m: KeyPath = "agents.initial[2][1]".parse().unwrap();
        assert_eq!(m.segments[2..], [Segment::Index(2), Segment::Index(1)]);
        for bad in [
            "",
            ".law",
            "law..k2",
            "law.k 2",
            "events[x]",
            "events[0",
            "a[0]b",
        ] {
            assert!(bad.parse::<KeyPath>().is_err(), "{bad:?} must be refused");
        }
    }

    #[test]
    fn values_split_outside_brackets_and_quotes() {
        assert_eq!(split_values("1,2.5, 3").unwrap(), ["1", "2.5", "3"]);
        assert_eq!(
            split_values("[0.0, 1.0],[1, 2]").unwrap(),
            ["[0.0, 1.0]", "[1, 2]"]
        );
        assert_eq!(split_values("\"a,b\",c").unwrap(), ["\"a,b\"", "c"]);
        assert_eq!(
            split_values("{ m = 1.0, inertia = 2.0 }").unwrap(),
            ["{ m = 1.0, inertia = 2.0 }"]
        );
        assert!(split_values("1,,2").is_err());
        assert!(split_values("[1,2").is_err());
        assert!(split_values("\"open").is_err());
    }

    #[test]
    fn set_args_name_their_key_and_refuse_the_seed() {
        let s: SetArg = "law.k2=1,2,4".parse().unwrap();
        assert_eq!(s.key.as_str(), "law.k2");
        assert_eq!(s.values, ["1", "2", "4"]);
        assert!("law.k2".parse::<SetArg>().is_err());
        let e = "seed=1,2".parse::<SetArg>().unwrap_err().to_string();
        assert!(e.contains("--seeds"), "{e}");
        let e = "law.k2=1,,2".parse::<SetArg>().unwrap_err().to_string();
        assert!(e.contains("law.k2"), "{e}");
    }

    #[test]
    fn seeds_parse_as_rust_ranges_and_lists() {
        assert_eq!("0..4".parse::<Seeds>().unwrap().0, [0, 1, 2, 3]);
        assert_eq!("2..=4".parse::<Seeds>().unwrap().0, [2, 3, 4]);
        assert_eq!("7".parse::<Seeds>().unwrap().0, [7]);
        assert_eq!("1,5,9".parse::<Seeds>().unwrap().0, [1, 5, 9]);
        for bad in ["4..4", "5..1", "a..3", "-1..3", "1,1", "0..100000000"] {
            assert!(bad.parse::<Seeds>().is_err(), "{bad:?} must be refused");
        }
    }

    #[test]
    fn shards_parse_one_based() {
        assert_eq!(
            "2/3".parse::<Shard>().unwrap(),
            Shard { index: 2, count: 3 }
        );
        for bad in ["0/3", "4/3", "1/0", "1", "a/b"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad:?} must be refused");
        }
    }

    #[test]
    fn the_grid_is_the_cartesian_product_first_key_slowest_seeds_fastest() {
        let g = Grid {
            axes: vec![
                axis("law.k2", &[1.0, 2.0]),
                axis("law.k3", &[5.0, 6.0, 7.0]),
            ],
            seeds: vec![10, 11],
        };
        assert_eq!(g.points(), 6);
        assert_eq!(g.len(), 12);
        let runs: Vec<RunSpec> = g.runs().collect();
        let seen: Vec<(Vec<usize>, u64)> =
            runs.iter().map(|r| (r.choice.clone(), r.seed)).collect();
        assert_eq!(seen[0], (vec![0, 0], 10));
        assert_eq!(seen[1], (vec![0, 0], 11));
        assert_eq!(seen[2], (vec![0, 1], 10));
        assert_eq!(seen[6], (vec![1, 0], 10));
        assert_eq!(seen[11], (vec![1, 2], 11));
        // Every (point, seed) exactly once.
        let mut sorted = seen.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 12);
        assert_eq!(runs[7].name, "007-law.k2=2.0-law.k3=5.0-seed11");
        assert_eq!(g.swept(), vec![0, 1]);
    }

    #[test]
    fn shards_partition_the_grid_exactly() {
        let g = Grid {
            axes: vec![axis("a", &[1.0, 2.0, 3.0]), axis("b", &[1.0, 2.0])],
            seeds: (0..7).collect(),
        };
        for n in 1..=9 {
            let mut all: Vec<usize> = Vec::new();
            for i in 1..=n {
                let shard = Shard { index: i, count: n };
                let runs = g.shard_runs(Some(shard));
                // Fair: sizes differ by at most one.
                assert!(runs.len() >= g.len() / n && runs.len() <= g.len().div_ceil(n));
                all.extend(runs.iter().map(|r| r.index));
            }
            all.sort_unstable();
            assert_eq!(all, (0..g.len()).collect::<Vec<_>>(), "{n} shards");
        }
        assert_eq!(g.shard_runs(None).len(), g.len());
    }

    #[test]
    fn names_are_file_safe() {
        let g = Grid {
            axes: vec![Axis {
                key: "leader.center".parse().unwrap(),
                values: vec![
                    toml::Value::Array(vec![toml::Value::Float(1.0), toml::Value::Float(-2.0)]),
                    toml::Value::Array(vec![toml::Value::Float(0.0), toml::Value::Float(0.0)]),
                ],
            }],
            seeds: vec![0],
        };
        let name = g.run(0).name;
        assert_eq!(name, "000-leader.center=_1.0__-2.0_-seed0");
        assert!(!name.contains('/'));
    }
}
