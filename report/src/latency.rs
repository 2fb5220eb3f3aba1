//! The realtime figure: percentile distributions from a run's `latency.json` (written by
//! `cohort run --mode realtime`). HdrHistogram's percentile plot: x is the number of
//! nines, -log10(1 - q) (p50 = 0.3, p99 = 2, p99.9 = 3, max drawn at 4), y the latency on a log axis, so
//! the median and the tail sit on one readable chart. The host's bare timer loop is drawn
//! next to cohort's loops, so a VM stall shows up as the host's.

use std::f64::consts::LOG10_2;
use std::path::Path;

use anyhow::{Context, Result};
use serde_json::Value;

use super::figure::{BLACK, Figure, GREY, Panel, RED, Scale, Stroke, vehicle_colour};

/// x positions of the four percentiles a `latency.json` figure holds.
const NINES: [(&str, f64); 4] = [
    ("p50_us", LOG10_2),
    ("p99_us", 2.0),
    ("p999_us", 3.0),
    ("max_us", 4.0),
];

/// One distribution: a label and its points `(nines, microseconds)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Distribution {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// What the figure draws, read from `latency.json`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Latency {
    /// Loop jitter (lateness past each deadline) per process; the host loop first.
    pub jitter: Vec<Distribution>,
    /// Sample age per link, and the end-to-end sensor -> command time last.
    pub ages: Vec<Distribution>,
}

/// Reads `dir/latency.json` if the run has one.
pub fn load(dir: &Path) -> Result<Option<Latency>> {
    let path = dir.join(cohort_runfolder::LATENCY);
    if !path.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    Ok(Some(extract(&v)))
}

/// The percentile points of one `{p50_us, p99_us, p999_us, max_us}` object.
fn points(v: &Value) -> Vec<(f64, f64)> {
    NINES
        .iter()
        .filter_map(|&(key, x)| {
            v.get(key)
                .and_then(Value::as_f64)
                .map(|us| (x, us.max(1.0)))
        })
        .collect()
}

/// The distributions of a parsed `latency.json`.
pub fn extract(v: &Value) -> Latency {
    let mut out = Latency::default();
    if let Some(host) = v.get("host").and_then(|h| h.get("jitter")) {
        out.jitter.push(Distribution {
            label: "host (bare timer loop)".into(),
            points: points(host),
        });
    }
    if let Some(procs) = v.get("processes").and_then(Value::as_object) {
        for (name, p) in procs {
            if let Some(j) = p.get("jitter") {
                out.jitter.push(Distribution {
                    label: name.clone(),
                    points: points(j),
                });
            }
        }
    }
    if let Some(links) = v.get("links").and_then(Value::as_object) {
        for (name, l) in links {
            if let Some(a) = l.get("age") {
                out.ages.push(Distribution {
                    label: name.clone(),
                    points: points(a),
                });
            }
        }
    }
    if let Some(e) = v.get("end_to_end").filter(|e| !e.is_null()) {
        out.ages.push(Distribution {
            label: "end to end (sensor -> command)".into(),
            points: points(e),
        });
    }
    if let Some(e) = v.get("response").filter(|e| !e.is_null()) {
        out.ages.push(Distribution {
            label: "response (sensor -> command published)".into(),
            points: points(e),
        });
    }
    out.jitter.retain(|d| !d.points.is_empty());
    out.ages.retain(|d| !d.points.is_empty());
    out
}

fn panel(title: &str, y_label: &str) -> Panel {
    let mut p = Panel::new(
        title,
        "percentile in nines (2 = p99, 3 = p99.9, 4 = max)",
        y_label,
    );
    p.y_scale = Scale::Log;
    p.x_range = Some((0.0, 4.2));
    p
}

/// How many links get their own colour and legend entry; the rest are drawn light grey
/// under one entry, so a 64-vehicle run's legend stays readable.
const NAMED_LINKS: usize = 5;

fn p99(d: &Distribution) -> f64 {
    d.points.iter().find(|p| p.0 == 2.0).map_or(0.0, |p| p.1)
}

/// The figure of a realtime run, or why there is none.
pub fn figure(latency: &Latency, title: String) -> Result<Figure, String> {
    if latency.jitter.is_empty() && latency.ages.is_empty() {
        return Err("latency: latency.json holds no distributions".into());
    }
    let mut jitter = panel("Loop jitter: lateness past each deadline", "lateness [us]");
    let mut colour = 0;
    for d in &latency.jitter {
        let stroke = if d.label.starts_with("host") {
            Stroke::dashed(BLACK, 3)
        } else {
            colour += 1;
            Stroke::solid(vehicle_colour(colour), 2)
        };
        jitter.line(Some(d.label.clone()), d.points.clone(), stroke);
    }
    let mut ages = panel("Sample age per link, and end to end", "age [us]");
    let (end_to_end, mut links): (Vec<&Distribution>, Vec<&Distribution>) = latency
        .ages
        .iter()
        .partition(|d| d.label.starts_with("end to end") || d.label.starts_with("response"));
    links.sort_by(|a, b| p99(b).total_cmp(&p99(a)));
    for (i, d) in links.iter().enumerate().rev() {
        let (label, stroke) = if i < NAMED_LINKS {
            (
                Some(d.label.clone()),
                Stroke::solid(vehicle_colour(i + 1), 2),
            )
        } else if i == NAMED_LINKS {
            (
                Some(format!("{} other links", links.len() - NAMED_LINKS)),
                Stroke::solid(GREY, 1),
            )
        } else {
            (None, Stroke::solid(GREY, 1))
        };
        ages.line(label, d.points.clone(), stroke);
    }
    for d in end_to_end {
        let stroke = if d.label.starts_with("response") {
            Stroke::dashed(RED, 3)
        } else {
            Stroke::solid(RED, 4)
        };
        ages.line(Some(d.label.clone()), d.points.clone(), stroke);
    }
    Ok(Figure {
        stem: "latency".into(),
        title,
        caption: "Realtime run: percentile distributions from latency.json. Left, how late \
                  each process's loop woke past its deadline, with the launcher's bare \
                  timer loop (dashed) as the host's own share; right, the age of the \
                  newest sample on each link when it was used, the time from the plant \
                  publishing a sensor sample to receiving the command computed from it (end \
                  to end), and to its agent publishing that command (response, dashed)."
            .into(),
        size: (1600, 800),
        columns: 2,
        panels: vec![jitter, ages],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extraction_reads_every_distribution_with_its_percentiles() {
        let v: Value = serde_json::from_str(
            r#"{
              "host": {"jitter": {"p50_us": 34, "p99_us": 74, "p999_us": 644, "max_us": 821}},
              "processes": {"plant": {"jitter": {"p50_us": 51, "p99_us": 126, "p999_us": 2501, "max_us": 5319}}},
              "links": {"plant -> vehicle/1": {"age": {"p50_us": 264, "p99_us": 456, "p999_us": 20415, "max_us": 20415}, "lost": 0}},
              "end_to_end": {"p50_us": 2040, "p99_us": 2109, "p999_us": 6307, "max_us": 6319}
            }"#,
        )
        .expect("JSON");
        let l = extract(&v);
        assert_eq!(l.jitter.len(), 2);
        assert_eq!(
            l.jitter[0].points,
            vec![(LOG10_2, 34.0), (2.0, 74.0), (3.0, 644.0), (4.0, 821.0)]
        );
        assert_eq!(l.jitter[1].label, "plant");
        assert_eq!(l.ages.len(), 2);
        assert_eq!(l.ages[0].points[1], (2.0, 456.0));
        assert!(l.ages[1].label.starts_with("end to end"));
        assert_eq!(l.ages[1].points[0], (LOG10_2, 2040.0));
        assert!(figure(&l, "t".into()).is_ok());
        assert!(figure(&Latency::default(), "t".into()).is_err());
    }
}
