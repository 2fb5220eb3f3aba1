//! `cohort report`: the thesis's figures from a run folder (crate `cohort-report`, called
//! by `cohort report` and `cohort run --report`; a crate of its own so that the figures
//! build and test without the process runtime and iceoryx2).
//!
//! [`render`] reads `trajectory.csv`, `events.csv`, `summary.json` and `scenario.toml`
//! of a run and writes `RUN_DIR/figures/`: every figure as PNG and SVG, and an
//! `index.html` with the summary table and all figures. [`compare`] overlays the error
//! plots of two runs. [`mcap`](mod@mcap) exports a run folder for Foxglove
//! (`cohort export mcap`).
//!
//! The work is cut in four steps that can be tested apart: [`run`] parses the folder,
//! [`series`] extracts the exact series behind each plot, `figures` turns them into
//! declarative [`figure::Figure`]s (decimated for drawing), and `draw` renders those
//! with plotters. What the files hold (names, columns, headers, summary) is
//! `cohort-runfolder`'s, the same definition the engine writes with.

pub mod animation;
mod draw;
pub mod figure;
mod figures;
/// Public for `cohort bench`, whose plots use the same embedded font.
pub mod font;
pub mod foxglove;
mod html;
pub mod latency;
pub mod mcap;
pub mod run;
pub mod series;

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use cohort_runfolder::FIGURES;

pub use figures::MAX_POINTS;
pub use html::escape;
pub use run::Run;

/// Draws one declarative figure (any crate's: `cohort sweep` builds its own) into
/// `dir` as `STEM.png` and `STEM.svg`, with the report's font and style.
pub fn draw_figure(fig: &figure::Figure, dir: &Path) -> Result<Vec<PathBuf>> {
    draw::render(fig, dir)
}

/// A self-contained HTML page in the report's style: `title`, `body` (HTML, already
/// escaped with [`escape`]), then every figure with its caption and links to its PNG
/// and SVG, found at `prefix` + stem relative to the page (e.g. `figures/`).
pub fn figure_page(title: &str, body: &str, figures: &[figure::Figure], prefix: &str) -> String {
    html::page(title, body, figures, prefix)
}

/// What a report wrote.
#[derive(Debug, Clone, Default)]
pub struct ReportOutput {
    /// The folder the files were written to.
    pub dir: PathBuf,
    /// Every file written: `STEM.png`, `STEM.svg` per figure, then `index.html`.
    pub files: Vec<PathBuf>,
    /// Figures that were not drawn, with the reason (e.g. no switch events).
    pub skipped: Vec<String>,
}

impl ReportOutput {
    /// The page to open.
    pub fn index(&self) -> PathBuf {
        self.dir.join("index.html")
    }
}

/// Writes `RUN_DIR/figures/` for the run in `run_dir`.
pub fn render(run_dir: &Path) -> Result<ReportOutput> {
    render_to(run_dir, &run_dir.join(FIGURES))
}

/// Writes the figures of the run in `run_dir` to `out`.
pub fn render_to(run_dir: &Path, out: &Path) -> Result<ReportOutput> {
    let run = Run::load(run_dir)?;
    let built = figures::build(&run);
    fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut files = Vec::new();
    for fig in &built.figures {
        files.extend(draw::render(fig, out).with_context(|| format!("figure {}", fig.stem))?);
    }
    let mut skipped = run.notes.clone();
    skipped.extend(built.skipped.iter().cloned());
    let index = out.join("index.html");
    draw::save(
        &index,
        html::run_page(&run, &built.figures, &built.skipped).as_bytes(),
    )?;
    files.push(index);
    Ok(ReportOutput {
        dir: out.to_path_buf(),
        files,
        skipped,
    })
}

/// Overlays the error plots of the runs in `a` and `b`, written to `out` with an
/// `index.html` that shows both summaries side by side.
pub fn compare(a: &Path, b: &Path, out: &Path) -> Result<ReportOutput> {
    let run_a = Run::load(a)?;
    let run_b = Run::load(b)?;
    let name = |p: &Path| {
        p.file_name().map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    };
    let (mut name_a, mut name_b) = (name(a), name(b));
    if name_a == name_b {
        name_a = a.display().to_string();
        name_b = b.display().to_string();
    }
    let figs = figures::compare(&run_a, &run_b, &name_a, &name_b);
    fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut files = Vec::new();
    for fig in &figs {
        files.extend(draw::render(fig, out).with_context(|| format!("figure {}", fig.stem))?);
    }
    let index = out.join("index.html");
    draw::save(
        &index,
        html::compare_page(&run_a, &run_b, &name_a, &name_b, &figs).as_bytes(),
    )?;
    files.push(index);
    let skipped = if figs.is_empty() {
        vec!["the runs have no error columns in common".to_string()]
    } else {
        Vec::new()
    };
    Ok(ReportOutput {
        dir: out.to_path_buf(),
        files,
        skipped,
    })
}

/// The figures a run would get, without drawing them (for tests and dry runs).
pub fn figures_of(run: &Run) -> Vec<figure::Figure> {
    figures::build(run).figures
}
