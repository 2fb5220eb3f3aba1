//! The run page in a real browser: headless Chromium (Debian's `chromium`, which `.ci/run`
//! installs) opens `figures/index.html?selftest` from the run folder, as shared (file://,
//! no server, no network). The page's self test moves the time slider to its first and
//! last frame and writes what it saw into `<pre id="selftest">`: the script errors caught,
//! whether the vehicles drawn moved and the canvas changed. The negative control is the
//! same run with every vehicle held at its first pose: its page must say they did not
//! move. Chromium's own log is searched for uncaught errors too.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use cohort_tests::{output_timeout, scratch, text};

const TIMEOUT: Duration = Duration::from_secs(120);

/// The browser: `$COHORT_CHROMIUM`, else `chromium` or `chromium-browser` on the PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("COHORT_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| [d.join("chromium"), d.join("chromium-browser")])
        .find(|p| p.is_file())
}

/// Chromium's DOM of `page?selftest` after its scripts ran, and its log.
fn dump_dom(browser: &Path, page: &Path, profile: &Path) -> (String, String) {
    let url = format!("file://{}?selftest", page.display());
    let mut cmd = Command::new(browser);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--enable-logging=stderr",
        "--v=0",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .arg("--dump-dom")
    .arg(url);
    let o = output_timeout(cmd, TIMEOUT);
    assert!(o.status.success(), "chromium failed: {}", text(&o));
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The self test's verdict from the DOM.
fn selftest(dom: &str) -> serde_json::Value {
    let start = dom.find("<pre id=\"selftest\">").unwrap_or_else(|| {
        panic!("the page wrote no self test (its script failed?):\n{dom:.2000}")
    });
    let rest = &dom[start + "<pre id=\"selftest\">".len()..];
    let json = &rest[..rest.find("</pre>").expect("</pre>")];
    let json = json.replace("&quot;", "\"").replace("&amp;", "&");
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"))
}

/// `trajectory.csv` with every row of a vehicle at the pose (and slot) of its first row:
/// a run where nothing moves.
fn hold_still(csv: &str) -> String {
    let mut lines = csv.lines();
    let head = lines.next().expect("header");
    let cols: Vec<&str> = head.split(',').collect();
    let held: Vec<usize> = ["x", "y", "theta", "x_ref", "y_ref", "theta_ref"]
        .iter()
        .filter_map(|c| cols.iter().position(|h| h == c))
        .collect();
    let vehicle = cols.iter().position(|c| *c == "vehicle").expect("vehicle");
    let mut first: std::collections::HashMap<String, Vec<String>> = Default::default();
    let mut out = format!("{head}\n");
    for line in lines {
        let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
        let pose = first
            .entry(f[vehicle].clone())
            .or_insert_with(|| held.iter().map(|&c| f[c].clone()).collect());
        for (&c, v) in held.iter().zip(pose.iter()) {
            f[c] = v.clone();
        }
        out.push_str(&f.join(","));
        out.push('\n');
    }
    out
}

#[test]
fn the_run_page_animates_in_a_real_browser() {
    let Some(browser) = chromium() else {
        cohort_tests::skip(
            "the_run_page_animates_in_a_real_browser",
            "no chromium on the PATH (apt-get install -y chromium; .ci/run does it)",
        );
        return;
    };
    let base = scratch("browser");
    let run = base.join("run");
    cohort_tests::run_ok(
        "sim3-switching",
        "in-process",
        &run,
        &["--duration", "6", "--report"],
        TIMEOUT,
    );
    let page = run.join("figures").join("index.html");
    let started = std::time::Instant::now();
    let (dom, log) = dump_dom(&browser, &page, &base.join("profile-a"));
    eprintln!("chromium: {:.2} s", started.elapsed().as_secs_f64());
    let st = selftest(&dom);
    assert_eq!(st["errors"], serde_json::json!([]), "script errors: {st}");
    assert!(
        !log.contains("Uncaught"),
        "chromium logged an error:\n{log}"
    );
    assert_eq!(st["vehicles"], 4, "{st}");
    assert!(
        st["frames"].as_u64().unwrap_or(0) >= 100,
        "6 s at 25 Hz: {st}"
    );
    assert_eq!(st["moved"], true, "the slider moves the vehicles: {st}");
    assert_eq!(st["canvas_changed"], true, "{st}");
    // The page puts the verdict and the first figures before the long tables.
    let at = |s: &str| dom.find(s).unwrap_or_else(|| panic!("{s} not on the page"));
    assert!(at("class=\"verdict") < at("id=\"plane\""));
    assert!(at("id=\"position_error\"") < at("id=\"anim-canvas\""));
    assert!(at("id=\"anim-canvas\"") < at("<details id=\"summary\""));
    assert!(at("<details id=\"summary\"") < at("<details id=\"events\""));

    // Negative control: the same run, nothing moving.
    let still = base.join("still");
    std::fs::create_dir_all(&still).expect("mkdir");
    for f in ["scenario.toml", "summary.json", "events.csv"] {
        std::fs::copy(run.join(f), still.join(f)).expect("copy");
    }
    let csv = std::fs::read_to_string(run.join("trajectory.csv")).expect("csv");
    std::fs::write(still.join("trajectory.csv"), hold_still(&csv)).expect("write");
    let o = cohort_tests::cohort(&["report", &still.to_string_lossy()]);
    assert!(o.status.success(), "cohort report: {}", text(&o));
    let (dom, _) = dump_dom(
        &browser,
        &still.join("figures").join("index.html"),
        &base.join("profile-b"),
    );
    let st = selftest(&dom);
    assert_eq!(st["errors"], serde_json::json!([]), "{st}");
    assert_eq!(st["moved"], false, "a stationary run must not move: {st}");
    let _ = std::fs::remove_dir_all(&base);
}
