//! `figures/index.html`: one page with the summary table and every figure.
//!
//! The page loads nothing from the network and refers to the figures by relative
//! file names, so a run folder can be zipped and shared as it is.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::figure::Figure;
use super::run::Run;

/// Escapes text for HTML element content and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const STYLE: &str = "\
body { font-family: 'DejaVu Sans', Verdana, sans-serif; margin: 2em auto; max-width: 1300px; \
color: #222; padding: 0 1em; }\n\
h1 { margin-bottom: 0.2em; } .sub { color: #555; margin-top: 0; }\n\
table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }\n\
th, td { border: 1px solid #ccc; padding: 0.25em 0.7em; text-align: left; vertical-align: top; }\n\
th { background: #f3f3f3; } td.num { font-family: 'DejaVu Sans Mono', monospace; }\n\
.ok { color: #17733a; font-weight: bold; } .bad { color: #b41e1e; font-weight: bold; }\n\
figure { margin: 2em 0; border-top: 1px solid #ddd; padding-top: 1em; }\n\
figure img { max-width: 100%; height: auto; }\n\
figcaption { color: #444; margin-top: 0.4em; }\n\
nav a { margin-right: 1em; }\n\
.verdict { font-size: 1.3em; padding: 0.5em 0.8em; border-radius: 4px; background: #f4f4f4; }\n\
.verdict.ok { background: #e6f4ea; } .verdict.bad { background: #fbe9e9; }\n\
table.key th { text-align: left; font-weight: normal; color: #444; background: none; }\n\
.pair { display: grid; grid-template-columns: 1fr 1fr; gap: 1em; }\n\
.pair figure { margin: 1em 0; }\n\
details > summary { cursor: pointer; margin: 1em 0; } details > summary h2 { display: inline; }\n\
details.kind { margin-left: 1em; } details.kind > summary { margin: 0.4em 0; }\n\
.anim canvas { width: 100%; height: auto; border: 1px solid #ddd; }\n\
.controls { margin: 0.5em 0; } .controls input[type=range] { width: 50%; vertical-align: middle; }\n\
.legend { color: #555; font-size: 0.9em; } svg.timeline { max-width: 100%; height: auto; }\n";

fn head(out: &mut String, title: &str) {
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{}</title>\n<style>\n{STYLE}</style>\n</head>\n<body>\n",
        escape(title)
    );
}

fn figure_list(out: &mut String, figures: &[Figure], prefix: &str) {
    out.push_str("<h2>Figures</h2>\n<nav>");
    for f in figures {
        let _ = write!(out, "<a href=\"#{0}\">{0}</a>", escape(&f.stem));
    }
    out.push_str("</nav>\n");
    for f in figures {
        figure_html(out, f, prefix);
    }
}

/// A page of other figures (a campaign's): `title`, `body` (HTML, already escaped),
/// then every figure with its caption; the figures' files are at `prefix` + stem
/// (relative to the page, e.g. `figures/`).
pub fn page(title: &str, body: &str, figures: &[Figure], prefix: &str) -> String {
    let mut out = String::new();
    head(&mut out, title);
    out.push_str(body);
    if !figures.is_empty() {
        figure_list(&mut out, figures, prefix);
    }
    out.push_str("</body>\n</html>\n");
    out
}

/// A number for a person: three significant digits, scientific only when tiny or huge.
pub fn human(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e6).contains(&a) {
        return format!("{v:.2e}");
    }
    let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}

/// The figures shown first, side by side: the paths in the plane and the errors.
const FIRST_FIGURES: [&str; 2] = ["plane", "position_error"];

/// The verdict in one line, with its colour.
fn verdict_banner(run: &Run) -> String {
    let j = &run.summary.json;
    if j.is_null() {
        return "<p class=\"verdict\">No summary.json: no verdict.</p>\n".into();
    }
    let flag = |k: &str| j.get(k).and_then(|v| v.as_bool());
    let outcome = run.summary.text("outcome").unwrap_or_default();
    let tol = run
        .summary
        .tolerance()
        .map(human)
        .unwrap_or_else(|| "?".into());
    let (class, text) = match (flag("diverged"), flag("bound_met")) {
        (Some(true), _) => ("bad", format!("Diverged: {}", escape(&outcome))),
        _ if !outcome.is_empty() && outcome != "completed" => {
            ("bad", format!("Did not complete: {}", escape(&outcome)))
        }
        (_, Some(true)) if run.summary.text("expect").as_deref() == Some("no-convergence") => (
            "ok",
            "Bound met: as this negative control must, the formation did not converge".into(),
        ),
        (_, Some(true)) => (
            "ok",
            match run.summary.convergence_time() {
                Some(t) => format!(
                    "Bound met: the position error stayed below {tol} m from t = {} s on",
                    human(t)
                ),
                None => format!("Bound met (tolerance {tol} m)"),
            },
        ),
        (_, Some(false)) => ("bad", format!("Bound NOT met (tolerance {tol} m)")),
        _ => ("", "No verdict in summary.json".into()),
    };
    format!("<p class=\"verdict {class}\">{text}.</p>\n")
}

/// The numbers a reader wants first, with units.
fn key_numbers(run: &Run) -> String {
    let j = &run.summary.json;
    if j.is_null() {
        return String::new();
    }
    let num = |path: &str| -> Option<f64> {
        let mut v = j;
        for part in path.split('.') {
            v = v.get(part)?;
        }
        v.as_f64()
    };
    let mut rows: Vec<(&str, String)> = Vec::new();
    let m = |v: Option<f64>, unit: &str| v.map(|v| format!("{} {unit}", human(v)));
    if let Some(v) = m(num("final.max_position_error"), "m") {
        rows.push(("final position error (max over vehicles)", v));
    }
    if let Some(v) = m(num("final.max_heading_error"), "rad") {
        rows.push(("final heading error (max)", v));
    }
    if let (Some(v), Some(settle)) = (
        num("max_position_error_after_settle"),
        run.summary.settle_time(),
    ) && run.summary.duration().is_none_or(|d| settle < d)
    {
        rows.push((
            "largest position error after settling",
            format!("{} m (from t = {} s)", human(v), human(settle)),
        ));
    }
    rows.push((
        "convergence time",
        run.summary
            .convergence_time()
            .map_or("never".into(), |t| format!("{} s", human(t))),
    ));
    if let Some(v) = m(run.summary.tolerance(), "m") {
        rows.push(("tolerance", v));
    }
    if let Some(v) = num("fraction_connected") {
        rows.push(("time with a spanning tree", format!("{:.1} %", 100.0 * v)));
    }
    if let Some(lost) = j.get("lost_vehicles").and_then(|v| v.as_array())
        && !lost.is_empty()
    {
        let ids: Vec<String> = lost.iter().map(|v| v.to_string()).collect();
        rows.push(("vehicles lost or disabled", ids.join(", ")));
    }
    if let (Some(vehicles), Some(d), Some(dt)) = (num("vehicles"), num("duration_s"), num("dt")) {
        rows.push((
            "simulated",
            format!(
                "{vehicles} vehicles, {} s in steps of {} ms",
                human(d),
                human(dt * 1e3)
            ),
        ));
    }
    let engine = run.summary.text("engine").unwrap_or_default();
    let mode = run.summary.text("mode").unwrap_or_default();
    if let Some(w) = num("wall_time_s") {
        rows.push((
            "ran",
            format!("{engine} / {mode}, {} s of wall time", human(w)),
        ));
    }
    let mut out = String::from("<table class=\"key\">\n");
    for (k, v) in rows {
        let _ = writeln!(
            out,
            "<tr><th>{}</th><td class=\"num\">{}</td></tr>",
            escape(k),
            escape(&v)
        );
    }
    out.push_str("</table>\n");
    out
}

/// One figure element.
fn figure_html(out: &mut String, f: &Figure, prefix: &str) {
    let stem = escape(&f.stem);
    let _ = write!(
        out,
        "<figure id=\"{stem}\">\n<img src=\"{prefix}{stem}.svg\" alt=\"{title}\" \
         width=\"{w}\" height=\"{h}\">\n<figcaption><b>{title}.</b> {caption} \
         [<a href=\"{prefix}{stem}.png\">PNG</a>, <a href=\"{prefix}{stem}.svg\">SVG</a>]\
         </figcaption>\n</figure>\n",
        prefix = escape(prefix),
        title = escape(&f.title),
        caption = escape(&f.caption),
        w = f.size.0,
        h = f.size.1,
    );
}

/// The events as a timeline (one row per kind) in an inline SVG.
fn timeline(run: &Run, kinds: &[(&str, Vec<&super::run::Event>)]) -> String {
    let end = run.end_time().max(1e-9);
    let (w, left, row) = (1000.0, 150.0, 18.0);
    let h = row * kinds.len() as f64 + 24.0;
    let mut out = format!(
        "<svg class=\"timeline\" viewBox=\"0 0 {w} {h}\" width=\"{w}\" height=\"{h}\" \
         role=\"img\" aria-label=\"events over time\">\n"
    );
    let x = |t: f64| left + (w - left - 30.0) * (t / end).clamp(0.0, 1.0);
    for (i, (kind, events)) in kinds.iter().enumerate() {
        let y = row * i as f64 + row / 2.0;
        let _ = writeln!(
            out,
            "<text x=\"{:.0}\" y=\"{:.1}\" text-anchor=\"end\" font-size=\"12\">{}</text>\
             <line x1=\"{left}\" x2=\"{:.0}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>",
            left - 6.0,
            y + 4.0,
            escape(kind),
            w - 30.0
        );
        for e in events.iter().take(2000) {
            let _ = write!(
                out,
                "<line x1=\"{0:.1}\" x2=\"{0:.1}\" y1=\"{1:.1}\" y2=\"{2:.1}\" stroke=\"#c0392b\"><title>t = {3} s: {4}</title></line>",
                x(e.t),
                y - 6.0,
                y + 6.0,
                e.t,
                escape(&e.detail)
            );
        }
        out.push('\n');
    }
    let y = row * kinds.len() as f64 + 16.0;
    for k in 0..=5 {
        let t = end * k as f64 / 5.0;
        let _ = writeln!(
            out,
            "<text x=\"{:.1}\" y=\"{y:.1}\" text-anchor=\"middle\" font-size=\"11\">{} s</text>",
            x(t),
            super::draw::tick(t)
        );
    }
    out.push_str("</svg>\n");
    out
}

/// The events, grouped by kind, each kind collapsed.
fn events_section(run: &Run) -> String {
    let mut kinds: Vec<(&str, Vec<&super::run::Event>)> = Vec::new();
    for e in &run.events {
        match kinds.iter_mut().find(|(k, _)| *k == e.kind) {
            Some((_, list)) => list.push(e),
            None => kinds.push((e.kind.as_str(), vec![e])),
        }
    }
    let counts: Vec<String> = kinds
        .iter()
        .map(|(k, l)| format!("{} × {}", l.len(), escape(k)))
        .collect();
    let mut out = format!(
        "<details id=\"events\">\n<summary><h2>Events</h2> {} (events.csv)</summary>\n",
        counts.join(", ")
    );
    out.push_str(&timeline(run, &kinds));
    for (kind, list) in &kinds {
        let _ = writeln!(
            out,
            "<details class=\"kind\"><summary>{} × {}</summary>\n<table>\n\
             <tr><th>t [s]</th><th>tick</th><th>detail</th></tr>",
            list.len(),
            escape(kind)
        );
        for e in list.iter().take(500) {
            let _ = writeln!(
                out,
                "<tr><td class=\"num\">{}</td><td class=\"num\">{}</td><td>{}</td></tr>",
                e.t,
                e.tick,
                escape(&e.detail)
            );
        }
        if list.len() > 500 {
            let _ = writeln!(
                out,
                "<tr><td colspan=\"3\">… {} more in events.csv</td></tr>",
                list.len() - 500
            );
        }
        out.push_str("</table>\n</details>\n");
    }
    out.push_str("</details>\n");
    out
}

/// The whole summary.json and the per-vehicle table, collapsed.
fn summary_section(run: &Run) -> String {
    let rows = run.summary.rows();
    if rows.is_empty() {
        return String::new();
    }
    let mut out = format!(
        "<details id=\"summary\">\n<summary><h2>Full summary</h2> {} fields of summary.json</summary>\n<table>\n\
         <tr><th>field</th><th>value</th></tr>\n",
        rows.len()
    );
    for (k, v) in rows {
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"num\">{}</td></tr>",
            escape(&k),
            escape(&v)
        );
    }
    out.push_str("</table>\n");
    if let Some((columns, rows)) = run.summary.records("final.per_vehicle") {
        out.push_str("<h3>At the end of the run, per vehicle</h3>\n<table>\n<tr>");
        for c in &columns {
            let _ = write!(out, "<th>{}</th>", escape(c));
        }
        out.push_str("</tr>\n");
        for row in rows {
            out.push_str("<tr>");
            for v in row {
                let _ = write!(out, "<td class=\"num\">{}</td>", escape(&v));
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</table>\n");
    }
    out.push_str("</details>\n");
    out
}

/// The page of one run: the verdict and the key numbers, the paths and the errors, the
/// animated view, the other figures; the full summary and the events collapsed.
pub fn run_page(run: &Run, figures: &[Figure], skipped: &[String]) -> String {
    let mut out = String::new();
    let name = run.scenario_name();
    head(&mut out, &format!("cohort report: {name}"));
    out.push_str(super::animation::ERROR_HOOK);
    let _ = writeln!(out, "<h1>{}</h1>", escape(&name));
    let description = run
        .summary
        .text("description")
        .or_else(|| run.scenario.as_ref().and_then(|s| s.description.clone()));
    let mut sub = Vec::new();
    if let Some(d) = description {
        sub.push(escape(&d));
    }
    sub.push(format!("law: {}", escape(&run.law_name())));
    sub.push(format!("model: {}", run.trajectory.model.name()));
    if let Some(t) = run.thesis() {
        sub.push(format!("thesis: {}", escape(&t)));
    }
    let _ = writeln!(out, "<p class=\"sub\">{}</p>", sub.join(" · "));
    out.push_str(&verdict_banner(run));
    out.push_str(&key_numbers(run));

    let (first, rest): (Vec<&Figure>, Vec<&Figure>) = figures
        .iter()
        .partition(|f| FIRST_FIGURES.contains(&f.stem.as_str()));
    if !first.is_empty() {
        out.push_str("<div class=\"pair\">\n");
        for stem in FIRST_FIGURES {
            for f in first.iter().filter(|f| f.stem == stem) {
                figure_html(&mut out, f, "");
            }
        }
        out.push_str("</div>\n");
    }
    if let Some(anim) = super::animation::Animation::of(run) {
        out.push_str("<h2 id=\"view\">The run, animated</h2>\n");
        out.push_str(&anim.section());
    }
    if !rest.is_empty() {
        out.push_str("<h2>More figures</h2>\n<nav>");
        for f in &rest {
            let _ = write!(out, "<a href=\"#{0}\">{0}</a>", escape(&f.stem));
        }
        out.push_str("</nav>\n");
        for f in rest {
            figure_html(&mut out, f, "");
        }
    }
    out.push_str(&summary_section(run));
    if !run.events.is_empty() {
        out.push_str(&events_section(run));
    }

    let notes: Vec<&String> = run.notes.iter().chain(skipped).collect();
    if !notes.is_empty() {
        out.push_str("<h2>Not drawn</h2>\n<ul>\n");
        for n in notes {
            let _ = writeln!(out, "<li>{}</li>", escape(n));
        }
        out.push_str("</ul>\n");
    }
    out.push_str("</body>\n</html>\n");
    out
}

/// The page of a comparison of two runs.
pub fn compare_page(a: &Run, b: &Run, name_a: &str, name_b: &str, figures: &[Figure]) -> String {
    let mut out = String::new();
    head(
        &mut out,
        &format!(
            "cohort comparison: {} vs {}",
            a.scenario_name(),
            b.scenario_name()
        ),
    );
    let _ = writeln!(
        out,
        "<h1>A = {} vs B = {}</h1>",
        escape(name_a),
        escape(name_b)
    );
    let _ = writeln!(
        out,
        "<p class=\"sub\">A: {} (law: {}), B: {} (law: {})</p>",
        escape(&a.scenario_name()),
        escape(&a.law_name()),
        escape(&b.scenario_name()),
        escape(&b.law_name())
    );
    let ra: BTreeMap<String, String> = a.summary.rows().into_iter().collect();
    let rb: BTreeMap<String, String> = b.summary.rows().into_iter().collect();
    // Keys in A's order, then those only B has.
    let mut keys: Vec<String> = a.summary.rows().into_iter().map(|(k, _)| k).collect();
    for (k, _) in b.summary.rows() {
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    if !keys.is_empty() {
        out.push_str("<h2>Summaries</h2>\n<table>\n<tr><th>field</th><th>A</th><th>B</th></tr>\n");
        for k in keys {
            let va = ra.get(&k).map_or("", String::as_str);
            let vb = rb.get(&k).map_or("", String::as_str);
            let _ = writeln!(
                out,
                "<tr><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
                escape(&k),
                escape(va),
                escape(vb)
            );
        }
        out.push_str("</table>\n");
    }
    figure_list(&mut out, figures, "");
    out.push_str("</body>\n</html>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::human;

    #[test]
    fn numbers_for_people_have_three_significant_digits() {
        assert_eq!(human(0.03689733485338395), "0.0369");
        assert_eq!(human(9.055), "9.05");
        assert_eq!(human(30.0), "30.0");
        assert_eq!(human(1234.5), "1234");
        assert_eq!(human(0.1), "0.100");
        assert_eq!(human(0.0), "0");
        assert_eq!(human(2.5e-7), "2.50e-7");
        assert_eq!(human(f64::NAN), "—");
    }
}
