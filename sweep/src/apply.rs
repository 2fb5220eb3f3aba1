//! Applying a grid point to a scenario: each `--set` key is written into the scenario's
//! TOML table, the text is parsed again with `cohort_scenario::parse` and resolved into
//! a [`Model`], exactly as if the file had said it. So a `--set` is checked like a value
//! in the file (unknown keys, wrong types, semantic checks), and the run folder's
//! `scenario.toml` is a file that reproduces the run alone.
//!
//! Values are typed by the key: the value the scenario has there (as written, or as the
//! resolved scenario fills it in) says whether `3` is an integer or the float `3.0`,
//! whether `novel` is a string, and refuses `abc` for a number before any run starts.

use cohort_engine::{Model, Overrides};
use cohort_scenario::{Loaded, ScenarioError};
use toml::{Table, Value};

use crate::error::{Result, SweepError};
use crate::grid::{Axis, KeyPath, Segment, SetArg};

/// The scenario a campaign starts from: its text as a TOML table, and the resolved
/// scenario's table (every default written out) to type keys the file leaves out.
#[derive(Debug, Clone)]
pub struct Base {
    pub origin: String,
    pub source: String,
    table: Table,
    resolved: Table,
}

impl Base {
    /// Parses `source` (named `origin` in messages) and checks that it runs as it is.
    pub fn new(source: &str, origin: &str) -> Result<Base> {
        let loaded = cohort_scenario::parse(source, origin)
            .map_err(|e| SweepError::Scenario(e.to_string()))?;
        let model = Model::from_loaded(&loaded, &Overrides::default())
            .map_err(|e| SweepError::Scenario(e.to_string()))?;
        let table: Table =
            toml::from_str(source).map_err(|e| SweepError::Scenario(format!("{origin}: {e}")))?;
        let resolved: Table = toml::from_str(&model.resolved_toml)
            .map_err(|e| SweepError::Scenario(format!("{origin} (resolved): {e}")))?;
        Ok(Base {
            origin: origin.to_owned(),
            source: source.to_owned(),
            table,
            resolved,
        })
    }

    /// From a loaded scenario (a built-in name or a path).
    pub fn from_loaded(loaded: &Loaded) -> Result<Base> {
        Base::new(&loaded.source, &loaded.origin)
    }

    /// Whether the scenario file has the top-level table `name` (e.g. `faults`).
    pub fn has_table(&self, name: &str) -> bool {
        self.table.get(name).is_some_and(Value::is_table)
    }

    /// The scenario's own seed (the campaign's seed when `--seeds` is not given).
    pub fn seed(&self) -> u64 {
        self.resolved
            .get("seed")
            .and_then(Value::as_integer)
            .and_then(|s| u64::try_from(s).ok())
            .unwrap_or(0)
    }

    /// Types every value of `set` by its key, and checks each one alone against the
    /// scenario, so that an error names the one key and value at fault.
    pub fn axis(&self, set: &SetArg) -> Result<Axis> {
        let mut values = Vec::with_capacity(set.values.len());
        for raw in &set.values {
            let v = self.typed(&set.key, raw)?;
            self.model(&[(&set.key, &v)]).map_err(|e| match e {
                SweepError::Scenario(message) => SweepError::Set {
                    key: set.key.to_string(),
                    value: raw.clone(),
                    message,
                },
                other => other,
            })?;
            values.push(v);
        }
        let mut seen: Vec<&Value> = Vec::new();
        for v in &values {
            if seen.contains(&v) {
                return Err(SweepError::Set {
                    key: set.key.to_string(),
                    value: set.values.join(","),
                    message: format!("the value {v} is given twice"),
                });
            }
            seen.push(v);
        }
        Ok(Axis {
            key: set.key.clone(),
            values,
        })
    }

    /// The value `raw` typed for `key`.
    pub fn typed(&self, key: &KeyPath, raw: &str) -> Result<Value> {
        let err = |message: String| SweepError::Set {
            key: key.to_string(),
            value: raw.to_owned(),
            message,
        };
        let current =
            lookup(&self.table, &key.segments).or_else(|| lookup(&self.resolved, &key.segments));
        let parsed = parse_value(raw);
        match (current, parsed) {
            (Some(Value::Float(_)), Some(Value::Integer(i))) => Ok(Value::Float(i as f64)),
            (Some(Value::Float(_)), Some(v @ Value::Float(_))) => Ok(v),
            (Some(Value::Float(_)), _) => Err(err(format!(
                "`{raw}` is not a number (the key takes a float)"
            ))),
            (Some(Value::Integer(_)), Some(v @ Value::Integer(_))) => Ok(v),
            (Some(Value::Integer(_)), _) => Err(err(format!(
                "`{raw}` is not a whole number (the key takes an integer)"
            ))),
            (Some(Value::Boolean(_)), Some(v @ Value::Boolean(_))) => Ok(v),
            (Some(Value::Boolean(_)), _) => Err(err(format!("`{raw}` is not true or false"))),
            // A string key takes the text as it is, quoted or not (`novel` or `"novel"`).
            (Some(Value::String(_)), Some(v @ Value::String(_))) => Ok(v),
            (Some(Value::String(_)), _) => Ok(Value::String(raw.to_owned())),
            (Some(Value::Array(_)), Some(v @ Value::Array(_))) => Ok(v),
            (Some(Value::Array(_)), _) => Err(err(format!(
                "`{raw}` is not an array in TOML syntax (e.g. [1.0, 2.0])"
            ))),
            (Some(Value::Table(_)), Some(v @ Value::Table(_))) => Ok(v),
            (Some(Value::Table(_)), _) => Err(err(format!(
                "`{raw}` is not an inline table in TOML syntax (e.g. {{ m = 1.0 }})"
            ))),
            (Some(Value::Datetime(_)), _) => Err(err("dates are not scenario values".into())),
            // A key the scenario leaves out: TOML if it reads as TOML, else a string; the
            // parse below says whether the scenario takes it.
            (None, Some(v)) => Ok(v),
            (None, None) => Ok(Value::String(raw.to_owned())),
        }
    }

    /// The scenario with `assignments` written in, parsed and resolved.
    pub fn model(&self, assignments: &[(&KeyPath, &Value)]) -> Result<Model> {
        let mut table = self.table.clone();
        let mut label = Vec::new();
        for (key, value) in assignments {
            set(&mut table, &key.segments, (*value).clone()).map_err(|message| {
                SweepError::Set {
                    key: key.to_string(),
                    value: crate::grid::value_text(value),
                    message,
                }
            })?;
            label.push(format!("{key}={}", crate::grid::value_text(value)));
        }
        let text = toml::to_string(&table).map_err(|e| {
            SweepError::Scenario(format!("{}: cannot write the scenario: {e}", self.origin))
        })?;
        let origin = if label.is_empty() {
            self.origin.clone()
        } else {
            format!("{} with {}", self.origin, label.join(" "))
        };
        let describe = |e: ScenarioError| {
            // The line and column of `e` are in the generated text, not in the user's
            // file: name the key and the problem instead.
            let key = e.key().map(|k| format!("{k}: ")).unwrap_or_default();
            SweepError::Scenario(format!("{origin}: {key}{}", e.message()))
        };
        let loaded = cohort_scenario::parse(&text, &self.origin).map_err(describe)?;
        Model::from_loaded(&loaded, &Overrides::default()).map_err(|e| match e {
            cohort_engine::EngineError::Scenario(s) => describe(s),
            other => SweepError::Scenario(format!("{origin}: {other}")),
        })
    }
}

/// Parses `raw` as one TOML value, if it is one.
fn parse_value(raw: &str) -> Option<Value> {
    let doc: Table = toml::from_str(&format!("v = {raw}")).ok()?;
    doc.get("v").cloned()
}

fn lookup<'a>(table: &'a Table, path: &[Segment]) -> Option<&'a Value> {
    let (first, rest) = path.split_first()?;
    let Segment::Key(k) = first else {
        return None;
    };
    let mut v = table.get(k)?;
    for seg in rest {
        v = match (seg, v) {
            (Segment::Key(k), Value::Table(t)) => t.get(k)?,
            (Segment::Index(i), Value::Array(a)) => a.get(*i)?,
            _ => return None,
        };
    }
    Some(v)
}

/// Writes `value` at `path`, creating the tables on the way; an array index must exist.
fn set(table: &mut Table, path: &[Segment], value: Value) -> std::result::Result<(), String> {
    let Some((Segment::Key(first), rest)) = path.split_first() else {
        return Err("a key starts with a name".into());
    };
    if rest.is_empty() {
        table.insert(first.clone(), value);
        return Ok(());
    }
    let slot = table.entry(first.clone()).or_insert_with(|| match rest[0] {
        Segment::Index(_) => Value::Array(Vec::new()),
        Segment::Key(_) => Value::Table(Table::new()),
    });
    set_in(slot, first, rest, value)
}

fn set_in(
    slot: &mut Value,
    at: &str,
    path: &[Segment],
    value: Value,
) -> std::result::Result<(), String> {
    let Some((seg, rest)) = path.split_first() else {
        *slot = value;
        return Ok(());
    };
    match (seg, slot) {
        (Segment::Key(k), Value::Table(t)) => {
            if rest.is_empty() {
                t.insert(k.clone(), value);
                return Ok(());
            }
            let next = t.entry(k.clone()).or_insert_with(|| match rest[0] {
                Segment::Index(_) => Value::Array(Vec::new()),
                Segment::Key(_) => Value::Table(Table::new()),
            });
            set_in(next, k, rest, value)
        }
        (Segment::Index(i), Value::Array(a)) => {
            let len = a.len();
            let next = a.get_mut(*i).ok_or_else(|| {
                format!(
                    "`{at}` has {len} element(s): index {i} is out of range (indices start at 0)"
                )
            })?;
            set_in(next, at, rest, value)
        }
        (Segment::Key(k), other) => Err(format!(
            "`{at}` is a {}, not a table: it has no key `{k}`",
            other.type_str()
        )),
        (Segment::Index(i), other) => Err(format!(
            "`{at}` is a {}, not an array: it has no element [{i}]",
            other.type_str()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base(name: &str) -> Base {
        let loaded = cohort_scenario::load(name).expect("a built-in");
        Base::from_loaded(&loaded).expect("valid")
    }

    fn set_arg(text: &str) -> SetArg {
        text.parse().expect("parses")
    }

    #[test]
    fn values_are_typed_by_the_key() {
        let b = base("faults-link-outage");
        let k: KeyPath = "law.k2".parse().unwrap();
        assert_eq!(b.typed(&k, "3").unwrap(), Value::Float(3.0));
        assert_eq!(b.typed(&k, "2.5").unwrap(), Value::Float(2.5));
        let k: KeyPath = "timing.record_every".parse().unwrap();
        assert_eq!(b.typed(&k, "10").unwrap(), Value::Integer(10));
        assert!(b.typed(&k, "1.5").is_err());
        let k: KeyPath = "law.kind".parse().unwrap();
        assert_eq!(b.typed(&k, "novel").unwrap(), Value::String("novel".into()));
        assert_eq!(
            b.typed(&k, "\"novel\"").unwrap(),
            Value::String("novel".into())
        );
        let k: KeyPath = "leader.center".parse().unwrap();
        assert!(matches!(
            b.typed(&k, "[1.0, 2.0]").unwrap(),
            Value::Array(_)
        ));
        assert!(b.typed(&k, "1.0").is_err());
    }

    #[test]
    fn a_bad_value_names_its_key_and_value() {
        let b = base("faults-link-outage");
        let e = b.axis(&set_arg("law.k2=1,abc")).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let text = e.to_string();
        assert!(text.contains("law.k2=abc"), "{text}");
        assert!(text.contains("not a number"), "{text}");
    }

    #[test]
    fn a_misspelt_key_is_refused_naming_it() {
        let b = base("faults-link-outage");
        let e = b.axis(&set_arg("law.k9=1,2")).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("--set law.k9=1"), "{text}");
        assert!(text.contains("k9"), "{text}");
        assert!(text.contains("builtin:faults-link-outage"), "{text}");
        let e = b.axis(&set_arg("lw.k2=1")).unwrap_err().to_string();
        assert!(e.contains("lw"), "{e}");
    }

    #[test]
    fn a_semantically_bad_value_is_refused() {
        let b = base("faults-link-outage");
        // A negative time step resolves to an error naming timing.dt.
        let e = b
            .axis(&set_arg("timing.dt=-0.001"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("timing.dt"), "{e}");
        // An index past the end of an array of tables.
        let e = b
            .axis(&set_arg("faults.events[3].duration=1"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("out of range"), "{e}");
    }

    #[test]
    fn a_point_is_the_scenario_with_the_values_written_in() {
        let b = base("faults-link-outage");
        let a = b.axis(&set_arg("faults.events[0].duration=0.5,8")).unwrap();
        let d = b.axis(&set_arg("timing.duration=20")).unwrap();
        let m = b
            .model(&[(&a.key, &a.values[1]), (&d.key, &d.values[0])])
            .unwrap();
        assert_eq!(m.r.duration, 20.0);
        let again: Table = toml::from_str(&m.resolved_toml).unwrap();
        let dur = lookup(
            &again,
            &"faults.events[0].duration"
                .parse::<KeyPath>()
                .unwrap()
                .segments,
        );
        assert_eq!(dur, Some(&Value::Float(8.0)));
        // The model's TOML reproduces it.
        let reloaded = Model::from_loaded(
            &cohort_scenario::parse(&m.resolved_toml, "builtin:faults-link-outage").unwrap(),
            &Overrides::default(),
        )
        .unwrap();
        assert_eq!(reloaded.resolved_toml, m.resolved_toml);
    }

    #[test]
    fn keys_the_file_leaves_out_can_be_set() {
        let b = base("faults-link-outage");
        // [faults.loss] is absent in this scenario: a new table.
        let a = b.axis(&set_arg("faults.loss.drop=0,0.2")).unwrap();
        assert_eq!(a.values, [Value::Integer(0), Value::Float(0.2)]);
        let m = b.model(&[(&a.key, &a.values[1])]).unwrap();
        assert!(
            m.resolved_toml.contains("drop = 0.2"),
            "{}",
            m.resolved_toml
        );
    }

    #[test]
    fn repeated_values_are_refused() {
        let b = base("faults-link-outage");
        let e = b.axis(&set_arg("law.k2=1,1.0")).unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
    }
}
