//! The run page's animated view: vehicles, the virtual leader, the formation slots and
//! the links in force, on a canvas with a time slider and a play button. Everything is
//! in the page (inline script, data as JSON), so it works from the folder as shared,
//! without a server or the network.
//!
//! The data is the trajectory resampled to at most [`MAX_HZ`] frames per second and
//! [`MAX_NUMBERS`] numbers in all (fewer frames per second for long runs or big
//! fleets), rounded to 0.1 mm and 1e-4 rad; the links in force are rebuilt from
//! `events.csv` (switches, link faults, vehicles lost or disabled) as a list of epochs.
//!
//! `index.html?t=12` opens the view at t = 12 s. Test hook: opened with `?selftest`, the page moves the slider to its first and last
//! frame, and writes what it saw into `<pre id="selftest">` as JSON: the script errors
//! caught (`window.onerror`), how many frames, whether the vehicles drawn moved and
//! whether the canvas changed (`tests/tests/browser.rs` reads it with headless Chromium).

use std::collections::BTreeSet;
use std::fmt::Write as _;

use crate::run::Run;

/// Frames per second at most.
pub const MAX_HZ: f64 = 25.0;
/// Numbers embedded at most (about 2 MB of JSON).
pub const MAX_NUMBERS: usize = 300_000;
/// Link epochs embedded at most (a run with more link changes shows the first ones).
pub const MAX_EPOCHS: usize = 5_000;

/// One follower's frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    pub id: usize,
    /// `(x, y, theta)` per frame.
    pub pose: Vec<[f64; 3]>,
    /// Its formation slot `(x_ref, y_ref)` per frame.
    pub slot: Vec<[f64; 2]>,
    /// Whether it is lost (disabled, or its process gone) per frame.
    pub lost: Vec<bool>,
}

/// What the animated view shows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Animation {
    /// Frames per second of the resampled data.
    pub hz: f64,
    /// The time of each frame, s.
    pub t: Vec<f64>,
    /// The virtual leader's pose per frame (empty if not recorded).
    pub leader: Vec<[f64; 3]>,
    pub vehicles: Vec<Vehicle>,
    /// The links drawn, from each change on, in time order.
    pub epochs: Vec<Epoch>,
    /// Why something was left out (a cap reached).
    pub notes: Vec<String>,
}

/// A link `(receiver, sender)`.
type Pair = (usize, usize);

/// The links from a time on.
#[derive(Debug, Clone, PartialEq)]
pub struct Epoch {
    pub t: f64,
    /// In force, `(receiver, sender)`.
    pub links: Vec<(usize, usize)>,
    /// Of the graph in force, but down (a fault or a command), between alive vehicles.
    pub down: Vec<(usize, usize)>,
    /// The graph in force: its name and its index in the scenario.
    pub graph: (String, usize),
    /// The vehicles still alive.
    pub live: Vec<usize>,
}

/// The links in force after each change logged in `events.csv`, at most [`MAX_EPOCHS`].
fn epochs(run: &Run, notes: &mut Vec<String>) -> Vec<Epoch> {
    let mut out = link_epochs(run);
    if out.len() > MAX_EPOCHS {
        notes.push(format!(
            "the links drawn change {} times; the view shows the first {MAX_EPOCHS}",
            out.len()
        ));
        out.truncate(MAX_EPOCHS);
    }
    out
}

/// The links in force after each change logged in `events.csv` (a switch, a link down
/// or up, a vehicle lost or disabled), from the scenario's first graph at 0; empty
/// without the scenario.
pub(crate) fn link_epochs(run: &Run) -> Vec<Epoch> {
    let Some(info) = &run.scenario else {
        return Vec::new();
    };
    let m = info
        .vehicles
        .unwrap_or_else(|| run.trajectory.follower_count());
    let index_of = |name: &str| info.graphs.iter().position(|(n, _)| n == name);
    let graph_links = |name: &str| -> Option<Vec<(usize, usize)>> {
        info.graphs
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, l)| l.iter().map(|l| (l.receiver, l.sender)).collect())
    };
    let mut graph = info
        .graphs
        .first()
        .map(|(_, l)| l.iter().map(|l| (l.receiver, l.sender)).collect())
        .unwrap_or_default();
    let mut failed: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut gone: BTreeSet<usize> = BTreeSet::new();
    let mut out: Vec<Epoch> = Vec::new();
    let link = |detail: &str| -> Option<(usize, usize)> {
        let text = detail
            .split_whitespace()
            .find_map(|w| w.strip_prefix("link="))?;
        let (r, s) = text.split_once("<-")?;
        Some((r.parse().ok()?, s.parse().ok()?))
    };
    let mut name = (
        info.graphs
            .first()
            .map_or_else(String::new, |(n, _)| n.clone()),
        0,
    );
    let mut push = |t: f64,
                    graph: &Vec<(usize, usize)>,
                    name: &(String, usize),
                    failed: &BTreeSet<_>,
                    gone: &BTreeSet<_>| {
        let alive = |l: &(usize, usize)| !gone.contains(&l.0) && !gone.contains(&l.1);
        let (links, down): (Vec<Pair>, Vec<Pair>) = graph
            .iter()
            .copied()
            .filter(alive)
            .partition(|l| !failed.contains(l));
        let live = (1..=m).filter(|j| !gone.contains(j)).collect();
        let e = Epoch {
            t,
            links,
            down,
            graph: name.clone(),
            live,
        };
        match out.last_mut() {
            Some(last)
                if last.links == e.links
                    && last.down == e.down
                    && last.graph == e.graph
                    && last.live == e.live => {}
            Some(last) if last.t == t => *last = e,
            _ => out.push(e),
        }
    };
    push(0.0, &graph, &name, &failed, &gone);
    for e in &run.events {
        match e.kind.as_str() {
            "switch" => {
                if let Some(g) = e.detail_value("graph")
                    && let (Some(l), Some(k)) = (graph_links(g), index_of(g))
                {
                    graph = l;
                    name = (g.to_string(), k);
                }
            }
            "link-down" => failed.extend(link(&e.detail)),
            "link-up" => {
                if let Some(l) = link(&e.detail) {
                    failed.remove(&l);
                }
            }
            "vehicle-lost" | "vehicle-disabled" => {
                gone.extend(
                    e.detail_value("vehicle")
                        .and_then(|v| v.parse::<usize>().ok()),
                );
            }
            _ => continue,
        }
        push(e.t, &graph, &name, &failed, &gone);
    }
    out
}

/// Frames per second for `span` seconds of `per_frame` numbers a frame: [`MAX_HZ`], or
/// fewer so that the data stays under [`MAX_NUMBERS`].
pub fn frame_rate(span: f64, per_frame: usize) -> f64 {
    let full = span * MAX_HZ * per_frame as f64;
    if full > MAX_NUMBERS as f64 {
        MAX_NUMBERS as f64 / (span * per_frame as f64)
    } else {
        MAX_HZ
    }
}

impl Animation {
    /// The view of a run in the plane; `None` for scalar agents (thesis Ch. 3) or a
    /// trajectory without rows.
    pub fn of(run: &Run) -> Option<Animation> {
        let tr = &run.trajectory;
        let col = |name: &str| tr.column(name);
        let (x, y, th) = (col("x")?, col("y")?, col("theta")?);
        let (xr, yr) = (col("x_ref")?, col("y_ref")?);
        let lost = col("lost");
        let (first, track) = tr.followers().next()?;
        let _ = first;
        let (t0, t1) = (*track.t.first()?, *track.t.last()?);
        let m = tr.follower_count();
        let per_frame = 3 + 6 * m;
        let span = (t1 - t0).max(0.0);
        let hz = frame_rate(span, per_frame);
        let mut notes = Vec::new();
        if hz < MAX_HZ {
            notes.push(format!(
                "resampled to {hz:.1} frames/s (the view embeds at most {MAX_NUMBERS} numbers)"
            ));
        }
        // The row of each frame: the first recorded at or after its time.
        let mut rows = Vec::new();
        let mut times = Vec::new();
        let mut next = t0;
        for (i, &t) in track.t.iter().enumerate() {
            if t + 1e-9 >= next || i + 1 == track.t.len() {
                rows.push(i);
                times.push(t);
                next = t0 + (rows.len() as f64) / hz;
            }
        }
        let at = |values: &Vec<Vec<f64>>, c: usize, i: usize| -> f64 {
            values[c]
                .get(i)
                .or(values[c].last())
                .copied()
                .unwrap_or(0.0)
        };
        let leader = tr.leader().map_or_else(Vec::new, |l| {
            rows.iter()
                .map(|&i| {
                    [
                        at(&l.values, x, i),
                        at(&l.values, y, i),
                        at(&l.values, th, i),
                    ]
                })
                .collect()
        });
        let vehicles = tr
            .followers()
            .map(|(id, v)| Vehicle {
                id,
                pose: rows
                    .iter()
                    .map(|&i| {
                        [
                            at(&v.values, x, i),
                            at(&v.values, y, i),
                            at(&v.values, th, i),
                        ]
                    })
                    .collect(),
                slot: rows
                    .iter()
                    .map(|&i| [at(&v.values, xr, i), at(&v.values, yr, i)])
                    .collect(),
                lost: rows
                    .iter()
                    .map(|&i| lost.is_some_and(|c| at(&v.values, c, i) != 0.0))
                    .collect(),
            })
            .collect();
        let epochs = epochs(run, &mut notes);
        Some(Animation {
            hz,
            t: times,
            leader,
            vehicles,
            epochs,
            notes,
        })
    }

    /// The data as JSON (numbers rounded: 0.1 mm, 1e-4 rad, 1 ms).
    pub fn json(&self) -> String {
        fn num(out: &mut String, v: f64) {
            let r = (v * 1e4).round() / 1e4;
            if r.is_finite() {
                let _ = write!(out, "{r}");
            } else {
                out.push_str("null");
            }
        }
        fn list<T>(out: &mut String, items: &[T], mut each: impl FnMut(&mut String, &T)) {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                each(out, item);
            }
            out.push(']');
        }
        let mut out = String::new();
        let _ = write!(out, "{{\"hz\":{:.3},\"t\":", self.hz);
        list(&mut out, &self.t, |o, v| num(o, *v));
        out.push_str(",\"leader\":");
        list(&mut out, &self.leader, |o, p| list(o, p, |o, v| num(o, *v)));
        out.push_str(",\"vehicles\":");
        list(&mut out, &self.vehicles, |o, v| {
            let (r, g, b) = crate::figure::vehicle_colour(v.id);
            let _ = write!(
                o,
                "{{\"id\":{},\"color\":\"#{r:02x}{g:02x}{b:02x}\",\"pose\":",
                v.id
            );
            list(o, &v.pose, |o, p| list(o, p, |o, v| num(o, *v)));
            o.push_str(",\"slot\":");
            list(o, &v.slot, |o, p| list(o, p, |o, v| num(o, *v)));
            o.push_str(",\"lost\":");
            list(o, &v.lost, |o, l| o.push(if *l { '1' } else { '0' }));
            o.push('}');
        });
        out.push_str(",\"epochs\":");
        list(&mut out, &self.epochs, |o, e| {
            o.push('[');
            num(o, e.t);
            for links in [&e.links, &e.down] {
                o.push(',');
                list(o, links, |o, (r, s)| {
                    let _ = write!(o, "[{r},{s}]");
                });
            }
            o.push(']');
        });
        out.push('}');
        out
    }

    /// The view's HTML: canvas, controls, the data and the script.
    pub fn section(&self) -> String {
        // `</` cannot occur in the JSON (numbers and brackets only), so it is safe
        // inside a script element.
        let mut out = String::new();
        out.push_str(
            "<div class=\"anim\">\n<canvas id=\"anim-canvas\" width=\"1200\" height=\"640\" \
             aria-label=\"the run, animated\"></canvas>\n<div class=\"controls\">\
             <button id=\"anim-play\" type=\"button\">&#9654; play</button> \
             <input id=\"anim-slider\" type=\"range\" min=\"0\" value=\"0\" step=\"1\"> \
             <span id=\"anim-time\" class=\"num\"></span> \
             <label>speed <select id=\"anim-speed\"><option value=\"0.5\">0.5x</option>\
             <option value=\"1\" selected>1x</option><option value=\"2\">2x</option>\
             <option value=\"5\">5x</option></select></label> \
             <label><input id=\"anim-follow\" type=\"checkbox\"> follow the formation</label></div>\n",
        );
        let _ = writeln!(
            out,
            "<p class=\"legend\">Triangles: the vehicles, heading as drawn (grey with a cross \
             once lost); circles: their formation slots; black star: the virtual leader; \
             arrows: the links in force, sender to receiver (dashed from the leader); red and \
             crossed: a link of the graph in force that is down. \
             {} frames at {:.1} frames/s.{}</p>\n</div>",
            self.t.len(),
            self.hz,
            self.notes
                .iter()
                .map(|n| format!(" {}.", crate::escape(n)))
                .collect::<String>()
        );
        let _ = writeln!(
            out,
            "<script type=\"application/json\" id=\"anim-data\">{}</script>\n<script>\n{SCRIPT}</script>",
            self.json()
        );
        out
    }
}

/// Catches script errors from the start of the page, for the self test.
pub const ERROR_HOOK: &str = "<script>window.cohortErrors=[];window.onerror=function(m,s,l,c){\
window.cohortErrors.push(String(m)+' at '+l+':'+c);};</script>\n";

/// A page holding only the view (for tests of the view itself: a stationary run must
/// fail the self test).
pub fn standalone_page(anim: &Animation) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>view</title>\n\
         {ERROR_HOOK}</head>\n<body>\n{}</body>\n</html>\n",
        anim.section()
    )
}

const SCRIPT: &str = r#"(function () {
  'use strict';
  var D = JSON.parse(document.getElementById('anim-data').textContent);
  var canvas = document.getElementById('anim-canvas');
  var ctx = canvas.getContext('2d');
  var slider = document.getElementById('anim-slider');
  var play = document.getElementById('anim-play');
  var label = document.getElementById('anim-time');
  var speed = document.getElementById('anim-speed');
  var n = D.t.length;
  slider.max = Math.max(0, n - 1);
  var follow = document.getElementById('anim-follow');
  var labels = D.vehicles.length <= 16;
  // A big fleet starts spread out and ends a small formation: follow it.
  follow.checked = !labels;
  // The world shown: every pose, slot and the leader of the whole run, or (follow) of
  // the frame shown, with a margin.
  var lo, hi, scale, ox, oy, size;
  function fit(each, margin, least) {
    lo = [Infinity, Infinity]; hi = [-Infinity, -Infinity];
    each(function (p) {
      for (var k = 0; k < 2; k++) {
        if (p[k] === null) continue;
        lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]);
      }
    });
    if (!isFinite(lo[0])) { lo = [-1, -1]; hi = [1, 1]; }
    var pad = margin * Math.max(hi[0] - lo[0], hi[1] - lo[1], least);
    lo = [lo[0] - pad, lo[1] - pad]; hi = [hi[0] + pad, hi[1] + pad];
    scale = Math.min(canvas.width / (hi[0] - lo[0]), canvas.height / (hi[1] - lo[1]));
    ox = (canvas.width - scale * (hi[0] - lo[0])) / 2;
    oy = (canvas.height - scale * (hi[1] - lo[1])) / 2;
    size = Math.max(6, Math.min(14, 0.04 * scale));
  }
  function fitAll() {
    fit(function (g) {
      D.leader.forEach(g);
      D.vehicles.forEach(function (v) { v.pose.forEach(g); v.slot.forEach(g); });
    }, 0.06, 0.5);
  }
  function fitFrame(f) {
    fit(function (g) {
      if (D.leader.length) g(D.leader[f]);
      D.vehicles.forEach(function (v) { g(v.pose[f]); g(v.slot[f]); });
    }, 0.25, 1.0);
  }
  function sx(x) { return ox + (x - lo[0]) * scale; }
  function sy(y) { return canvas.height - oy - (y - lo[1]) * scale; }
  // The figures' colours (figure::vehicle_colour), embedded with the data.
  function color(i) { return D.vehicles[i].color; }
  function epochAt(t) {
    var e = null;
    for (var i = 0; i < D.epochs.length && D.epochs[i][0] <= t + 1e-9; i++) e = D.epochs[i];
    return e ? { up: e[1], down: e[2] } : { up: [], down: [] };
  }
  function posOf(id, f) {
    if (id === 0) return D.leader.length ? D.leader[f] : null;
    for (var i = 0; i < D.vehicles.length; i++) if (D.vehicles[i].id === id) return D.vehicles[i].pose[f];
    return null;
  }
  function arrow(a, b, dashed, cut) {
    var x1 = sx(a[0]), y1 = sy(a[1]), x2 = sx(b[0]), y2 = sy(b[1]);
    var dx = x2 - x1, dy = y2 - y1, len = Math.sqrt(dx * dx + dy * dy);
    if (len < 2 * size) return;
    var ux = dx / len, uy = dy / len;
    x1 += ux * size; y1 += uy * size; x2 -= ux * size; y2 -= uy * size;
    ctx.setLineDash(dashed ? [5, 4] : []);
    ctx.beginPath(); ctx.moveTo(x1, y1); ctx.lineTo(x2, y2); ctx.stroke();
    ctx.setLineDash([]);
    ctx.beginPath(); ctx.moveTo(x2, y2);
    ctx.lineTo(x2 - 8 * ux + 4 * uy, y2 - 8 * uy - 4 * ux);
    ctx.lineTo(x2 - 8 * ux - 4 * uy, y2 - 8 * uy + 4 * ux);
    ctx.closePath(); ctx.fill();
    if (cut) {
      var mx = (x1 + x2) / 2, my = (y1 + y2) / 2;
      ctx.beginPath(); ctx.moveTo(mx - 6, my - 6); ctx.lineTo(mx + 6, my + 6);
      ctx.moveTo(mx + 6, my - 6); ctx.lineTo(mx - 6, my + 6); ctx.stroke();
    }
  }
  function tri(p, fill, lost) {
    var x = sx(p[0]), y = sy(p[1]), th = p[2];
    var c = Math.cos(th), s = Math.sin(th);
    function pt(a, b) { return [x + a * c * size - b * s * size, y - (a * s * size + b * c * size)]; }
    var p1 = pt(1.2, 0), p2 = pt(-0.8, 0.7), p3 = pt(-0.8, -0.7);
    ctx.fillStyle = lost ? '#aaa' : fill;
    ctx.beginPath(); ctx.moveTo(p1[0], p1[1]); ctx.lineTo(p2[0], p2[1]); ctx.lineTo(p3[0], p3[1]);
    ctx.closePath(); ctx.fill();
    if (lost) {
      ctx.strokeStyle = '#444'; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(x - size, y - size); ctx.lineTo(x + size, y + size);
      ctx.moveTo(x + size, y - size); ctx.lineTo(x - size, y + size); ctx.stroke();
      ctx.lineWidth = 1;
    }
  }
  function star(p) {
    var x = sx(p[0]), y = sy(p[1]);
    ctx.fillStyle = '#000'; ctx.beginPath();
    for (var k = 0; k < 10; k++) {
      var r = k % 2 ? size * 0.5 : size * 1.2, a = -Math.PI / 2 + k * Math.PI / 5;
      ctx.lineTo(x + r * Math.cos(a), y + r * Math.sin(a));
    }
    ctx.closePath(); ctx.fill();
  }
  var drawn = [];
  function draw(f) {
    if (follow.checked) fitFrame(f); else fitAll();
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.fillStyle = '#fcfcfc'; ctx.fillRect(0, 0, canvas.width, canvas.height);
    // Trails: the last 10 s.
    var from = Math.max(0, f - Math.round(10 * D.hz));
    if (D.leader.length) {
      ctx.strokeStyle = '#bbb'; ctx.beginPath();
      for (var k = from; k <= f; k++) ctx.lineTo(sx(D.leader[k][0]), sy(D.leader[k][1]));
      ctx.stroke();
    }
    D.vehicles.forEach(function (v, i) {
      ctx.strokeStyle = color(i); ctx.globalAlpha = labels ? 0.35 : 0.12; ctx.beginPath();
      for (var k = from; k <= f; k++) ctx.lineTo(sx(v.pose[k][0]), sy(v.pose[k][1]));
      ctx.stroke(); ctx.globalAlpha = 1;
    });
    // Links in force, and in red the graph's links that are down.
    var ep = epochAt(D.t[f]);
    ctx.strokeStyle = '#555'; ctx.fillStyle = '#555';
    ep.up.forEach(function (l) {
      var a = posOf(l[1], f), b = posOf(l[0], f);
      if (a && b) arrow(a, b, l[1] === 0, false);
    });
    ctx.strokeStyle = '#d62728'; ctx.fillStyle = '#d62728'; ctx.lineWidth = 1.5;
    ep.down.forEach(function (l) {
      var a = posOf(l[1], f), b = posOf(l[0], f);
      if (a && b) arrow(a, b, true, true);
    });
    ctx.lineWidth = 1;
    // Slots, vehicles, leader.
    drawn = [];
    D.vehicles.forEach(function (v, i) {
      var s = v.slot[f];
      ctx.strokeStyle = color(i); ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.arc(sx(s[0]), sy(s[1]), size * 0.7, 0, 2 * Math.PI); ctx.stroke();
      ctx.lineWidth = 1;
      tri(v.pose[f], color(i), v.lost[f] === 1);
      if (labels) {
        ctx.fillStyle = '#222'; ctx.font = '12px sans-serif';
        ctx.fillText(String(v.id), sx(v.pose[f][0]) + size, sy(v.pose[f][1]) - size);
      }
      drawn.push([sx(v.pose[f][0]), sy(v.pose[f][1])]);
    });
    if (D.leader.length) star(D.leader[f]);
    label.textContent = 't = ' + D.t[f].toFixed(2) + ' s of ' + D.t[n - 1].toFixed(2) + ' s';
  }
  function show() { draw(Number(slider.value)); }
  slider.addEventListener('input', show);
  follow.addEventListener('change', show);
  var timer = null, last = 0;
  function step(now) {
    if (timer === null) return;
    var dt = (now - last) / 1000; last = now;
    var f = Number(slider.value) + dt * D.hz * Number(speed.value);
    if (f >= n - 1) { slider.value = n - 1; show(); stop(); return; }
    slider.value = f; draw(Math.floor(f));
    timer = requestAnimationFrame(step);
  }
  function stop() { timer = null; play.innerHTML = '&#9654; play'; }
  play.addEventListener('click', function () {
    if (timer !== null) { stop(); return; }
    if (Number(slider.value) >= n - 1) slider.value = 0;
    play.innerHTML = '&#10074;&#10074; pause';
    last = performance.now(); timer = requestAnimationFrame(step);
  });
  // `index.html?t=12` opens the view at t = 12 s (a link to a moment of the run).
  var want = /[?&]t=([0-9.]+)/.exec(location.search);
  if (want && n > 0) {
    var f0 = 0;
    while (f0 + 1 < n && D.t[f0 + 1] <= Number(want[1]) + 1e-9) f0++;
    slider.value = f0;
  }
  if (n > 0) show();
  window.cohortView = { frames: n, drawn: function () { return drawn.slice(); } };
  if (/[?&]selftest\b/.test(location.search)) {
    var out = { frames: n };
    // Drawn once following the formation (must not fail), then measured on the whole
    // run's world, where a moving vehicle moves on the screen.
    follow.checked = true; show();
    follow.checked = false;
    function at(f) {
      slider.value = f; slider.dispatchEvent(new Event('input'));
      return { drawn: window.cohortView.drawn(), image: canvas.toDataURL() };
    }
    var a = at(0), b = at(Math.max(0, n - 1));
    var moved = 0;
    for (var i = 0; i < a.drawn.length; i++) {
      var dx = a.drawn[i][0] - b.drawn[i][0], dy = a.drawn[i][1] - b.drawn[i][1];
      moved = Math.max(moved, Math.sqrt(dx * dx + dy * dy));
    }
    out.vehicles = a.drawn.length;
    out.max_moved_px = moved;
    out.moved = moved > 1;
    out.canvas_changed = a.image !== b.image;
    out.errors = window.cohortErrors || [];
    var pre = document.createElement('pre');
    pre.id = 'selftest'; pre.textContent = JSON.stringify(out);
    document.body.appendChild(pre);
  }
})();
"#;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{Run, ScenarioInfo, Summary, Trajectory, parse_events};

    /// Two unicycles recorded every 10 ms for 2 s, vehicle j at x = j + t.
    fn run(events: &str) -> Run {
        let mut csv = String::from(
            "tick,t,vehicle,x,y,theta,v,w,x_ref,y_ref,theta_ref,position_error,heading_error,lost\n",
        );
        for k in 0..=200u32 {
            let t = f64::from(k) * 0.01;
            for j in 0..=2u32 {
                let lost = u8::from(j == 2 && t >= 1.5);
                csv.push_str(&format!(
                    "{},{t},{j},{},0,0,1,0,{},0.5,0,0,0,{lost}\n",
                    k * 10,
                    f64::from(j) + t,
                    f64::from(j) + t
                ));
            }
        }
        Run {
            dir: ".".into(),
            trajectory: Trajectory::parse(csv.as_bytes()).unwrap(),
            events: parse_events(format!("tick,t,kind,detail\n{events}").as_bytes()).unwrap(),
            summary: Summary::default(),
            scenario: Some(ScenarioInfo::parse("[graph]\nedges = [\"1<-0\", \"2<-1\"]\n").unwrap()),
            latency: None,
            notes: Vec::new(),
        }
    }

    #[test]
    fn frames_and_links_follow_the_run() {
        let r = run("500,0.5,link-down,\"link=1<-0 cause=command\"\n\
                     800,0.8,link-up,\"link=1<-0\"\n\
                     1500,1.5,vehicle-lost,\"vehicle=2 on_vehicle_loss=continue\"\n");
        let a = Animation::of(&r).unwrap();
        // 2 s at 25 frames/s, both ends included.
        assert_eq!(a.t.len(), 51, "{:?}", a.t);
        assert_eq!(a.t[1], 0.04);
        assert_eq!(a.vehicles.len(), 2);
        assert_eq!(a.vehicles[1].pose[50], [4.0, 0.0, 0.0]);
        assert_eq!(a.vehicles[0].slot[0], [1.0, 0.5]);
        assert!(!a.vehicles[1].lost[37] && a.vehicles[1].lost[38]);
        let at: Vec<(f64, Vec<Pair>, Vec<Pair>)> = a
            .epochs
            .iter()
            .map(|e| (e.t, e.links.clone(), e.down.clone()))
            .collect();
        assert_eq!(
            at,
            vec![
                (0.0, vec![(1, 0), (2, 1)], vec![]),
                (0.5, vec![(2, 1)], vec![(1, 0)]),
                (0.8, vec![(1, 0), (2, 1)], vec![]),
                (1.5, vec![(1, 0)], vec![]),
            ]
        );
        // The embedded data is JSON, with the figures' colours.
        let v: serde_json::Value = serde_json::from_str(&a.json()).unwrap();
        assert_eq!(v["vehicles"][0]["color"], "#1f77b4");
        assert_eq!(v["epochs"][1][2], serde_json::json!([[1, 0]]));
        assert!(!a.section().contains("</script>\n<script>\n</script>"));
    }

    #[test]
    fn long_runs_are_resampled_under_the_cap() {
        assert_eq!(frame_rate(30.0, 3 + 6 * 4), MAX_HZ);
        // 64 vehicles for an hour: 25 * 3600 * 387 numbers would be 35 million.
        let per_frame = 3 + 6 * 64;
        let hz = frame_rate(3600.0, per_frame);
        assert!(hz < 1.0, "{hz}");
        assert!(hz * 3600.0 * per_frame as f64 <= MAX_NUMBERS as f64 + 1.0);
        let r = run("");
        let a = Animation::of(&r).unwrap();
        assert!(a.notes.is_empty());
    }
}
