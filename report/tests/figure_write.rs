//! Figures are written whole or not at all: each file is drawn in memory and renamed
//! over the old one, so a reader holding the old file (or a full disk) never sees a
//! torn figure, and no temporary file is left behind.

use std::path::Path;

use cohort_report::draw_figure;
use cohort_report::figure::{BLACK, Figure, Panel, Stroke};

fn figure() -> Figure {
    let mut panel = Panel::new("p", "t [s]", "x [m]");
    panel.line(
        Some("x".into()),
        vec![(0.0, 0.0), (1.0, 1.0), (2.0, 0.5)],
        Stroke::solid(BLACK, 2),
    );
    Figure {
        stem: "fig".into(),
        title: "a figure".into(),
        caption: "a line".into(),
        size: (320, 240),
        columns: 1,
        panels: vec![panel],
    }
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_figure_replaces_the_old_file_rather_than_writing_into_it() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("fig.png");
    let svg = dir.path().join("fig.svg");
    std::fs::write(&png, b"old png").unwrap();
    std::fs::write(&svg, b"old svg").unwrap();
    // A reader's hold on the old files: a second name for the same inode.
    let held_png = dir.path().join("held.png");
    let held_svg = dir.path().join("held.svg");
    std::fs::hard_link(&png, &held_png).unwrap();
    std::fs::hard_link(&svg, &held_svg).unwrap();

    let files = draw_figure(&figure(), dir.path()).expect("drawn");
    assert_eq!(files, vec![png.clone(), svg.clone()]);
    // The old inodes are untouched: the new figures are new files renamed into place.
    assert_eq!(std::fs::read(&held_png).unwrap(), b"old png");
    assert_eq!(std::fs::read(&held_svg).unwrap(), b"old svg");
    // The new ones are whole: a PNG of twice the size, an SVG that ends.
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    let img = image::load_from_memory(&bytes).expect("decodes");
    assert_eq!((img.width(), img.height()), (640, 480));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.trim_end().ends_with("</svg>"), "{text}");
    // Nothing else is left in the folder (no temporary file).
    assert_eq!(
        names(dir.path()),
        ["fig.png", "fig.svg", "held.png", "held.svg"]
    );

    // The negative control: a write into the file in place does change what the
    // reader holds, so the check above can fail.
    let held_new = dir.path().join("held-new.png");
    std::fs::hard_link(&png, &held_new).unwrap();
    std::fs::write(&png, b"in place").unwrap();
    assert_eq!(std::fs::read(&held_new).unwrap(), b"in place");
}

#[test]
fn a_failed_write_leaves_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    // A folder where the PNG goes: the rename over it fails.
    std::fs::create_dir(dir.path().join("fig.png")).unwrap();
    let err = draw_figure(&figure(), dir.path()).expect_err("cannot replace a folder");
    assert!(format!("{err:#}").contains("fig.png"), "{err:#}");
    assert_eq!(names(dir.path()), ["fig.png"]);
}
