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
nav a { margin-right: 1em; }\n";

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
}

fn verdict(run: &Run) -> String {
    if run.summary.json.is_null() {
        return String::new();
    }
    let diverged = run
        .summary
        .json
        .get("diverged")
        .and_then(|v| v.as_bool())
        .unwrap_or(false);
    match (diverged, run.summary.convergence_time()) {
        (true, _) => "<p class=\"bad\">The run diverged.</p>\n".into(),
        (false, Some(t)) => format!(
            "<p class=\"ok\">Converged: the position error stayed below the tolerance \
             from t = {} s on.</p>\n",
            escape(&super::draw::tick(t))
        ),
        (false, None) => "<p class=\"bad\">Did not converge within the tolerance.</p>\n".into(),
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

/// The page of one run.
pub fn run_page(run: &Run, figures: &[Figure], skipped: &[String]) -> String {
    let mut out = String::new();
    let name = run.scenario_name();
    head(&mut out, &format!("cohort report: {name}"));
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
    out.push_str(&verdict(run));

    let rows = run.summary.rows();
    if !rows.is_empty() {
        out.push_str("<h2>Summary</h2>\n<table>\n<tr><th>field</th><th>value</th></tr>\n");
        for (k, v) in rows {
            let _ = writeln!(
                out,
                "<tr><td>{}</td><td class=\"num\">{}</td></tr>",
                escape(&k),
                escape(&v)
            );
        }
        out.push_str("</table>\n");
    }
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

    if !run.events.is_empty() {
        let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
        for e in &run.events {
            *counts.entry(e.kind.as_str()).or_default() += 1;
        }
        out.push_str("<h2>Events</h2>\n<p>");
        let parts: Vec<String> = counts
            .iter()
            .map(|(k, n)| format!("{} × {}", n, escape(k)))
            .collect();
        out.push_str(&parts.join(", "));
        out.push_str(" (events.csv)</p>\n");
        // Switches can number thousands and have their own figure; list the rest.
        let notable: Vec<_> = run.events.iter().filter(|e| e.kind != "switch").collect();
        if !notable.is_empty() {
            out.push_str("<table>\n<tr><th>t [s]</th><th>kind</th><th>detail</th></tr>\n");
            for e in notable.iter().take(200) {
                let _ = writeln!(
                    out,
                    "<tr><td class=\"num\">{}</td><td>{}</td><td>{}</td></tr>",
                    e.t,
                    escape(&e.kind),
                    escape(&e.detail)
                );
            }
            if notable.len() > 200 {
                let _ = writeln!(
                    out,
                    "<tr><td colspan=\"3\">… {} more in events.csv</td></tr>",
                    notable.len() - 200
                );
            }
            out.push_str("</table>\n");
        }
    }

    figure_list(&mut out, figures, "");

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
