//! What `cohort bench latency` measured: the figures of each cell, the report with its
//! printed table, and the CDF plot.

use std::path::{Path, PathBuf};

use anyhow::Result;
use hdrhistogram::Histogram;

use super::PLOT_STEM;
use super::args::Settings;
use crate::machine::Machine;
use crate::plot;
use crate::wire::{Payload, Transport};

/// Latency figures of one distribution, in ns.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    pub min: f64,
    pub mean: f64,
    pub stdev: f64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl Stats {
    pub(super) fn of(h: &Histogram<u64>, scale: f64) -> Stats {
        let q = |q: f64| h.value_at_quantile(q) as f64 * scale;
        Stats {
            min: h.min() as f64 * scale,
            mean: h.mean() * scale,
            stdev: h.stdev() * scale,
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p999: q(0.999),
            max: h.max() as f64 * scale,
        }
    }
}

/// The figures of one transport x payload.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CellResult {
    pub transport: Transport,
    /// The table's name of the transport.
    pub label: String,
    pub payload: Payload,
    /// Bytes of the message, each way.
    pub bytes: usize,
    /// Round trips recorded.
    pub samples: u64,
    /// Round trips run before recording.
    pub warmup: u64,
    /// Round-trip times, ns.
    pub rtt_ns: Stats,
    /// One-way latency = RTT/2, ns.
    pub one_way_ns: Stats,
    /// This median over iceoryx2-poll's median for the same payload (None if that row was
    /// not measured).
    pub ratio_p50_to_iox_poll: Option<f64>,
    /// The one-way CDF: `[latency ns, fraction of round trips at most that]`.
    pub cdf_one_way_ns: Vec<[f64; 2]>,
    /// Wall time of the cell (start-up, warm-up, measurement, shut-down), s.
    pub wall_s: f64,
    /// How the peer process ended.
    pub peer_exit: String,
    /// The CPU this process ran on at the end of the measurement.
    pub cpu: Option<usize>,
    /// The CPU the peer last ran on at the end of the measurement.
    pub peer_cpu: Option<usize>,
    /// Anything particular about how the bytes travelled.
    pub note: Option<String>,
}

/// Everything `cohort bench latency` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LatencyReport {
    /// [`JSON_SCHEMA`].
    pub schema: String,
    pub machine: Machine,
    pub settings: Settings,
    /// How the figures were obtained, in a sentence.
    pub method: String,
    /// One per transport x payload, grouped by payload.
    pub results: Vec<CellResult>,
    /// iceoryx2 files of this benchmark still present after it ended (should be none).
    pub leftover_files: Vec<String>,
    /// The JSON written, if any.
    pub json: Option<PathBuf>,
    /// The plot files written.
    pub plots: Vec<PathBuf>,
    /// One hop through the Zenoh tunnel (`--tunnel`).
    pub tunnel: Option<crate::tunnel::TunnelHop>,
}

impl LatencyReport {
    /// The figures of one cell.
    pub fn get(&self, transport: Transport, payload: Payload) -> Option<&CellResult> {
        self.results
            .iter()
            .find(|r| r.transport == transport && r.payload == payload)
    }

    /// The aligned table printed on stdout.
    pub fn table(&self) -> String {
        let us = |ns: f64| format!("{:.2}", ns / 1000.0);
        let header = [
            "transport",
            "payload",
            "bytes",
            "n",
            "p50",
            "p90",
            "p99",
            "p99.9",
            "max",
            "mean",
            "p50/poll",
            "cpus",
        ];
        let mut rows: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
        for r in &self.results {
            let o = &r.one_way_ns;
            rows.push(vec![
                r.label.clone(),
                r.payload.name().to_string(),
                r.bytes.to_string(),
                r.samples.to_string(),
                us(o.p50),
                us(o.p90),
                us(o.p99),
                us(o.p999),
                us(o.max),
                us(o.mean),
                r.ratio_p50_to_iox_poll
                    .map_or_else(|| "-".to_string(), |x| format!("{x:.2}x")),
                // Same CPU or not decides what a wake-up costs.
                match (r.cpu, r.peer_cpu) {
                    (Some(a), Some(b)) => format!("{a},{b}"),
                    _ => "?".to_string(),
                },
            ]);
        }
        let m = &self.machine;
        let mut out = format!(
            "one-way latency = RTT/2, in us (ping-pong, {} warm-up round trips per row; cpus: \
             where this process and the peer ran); {} CPUs, {}, {} build\n",
            self.settings.warmup, m.nproc, m.kernel, m.build
        );
        out.push_str(&crate::table::aligned(&rows, &[0, 1], true));
        for r in &self.results {
            if let Some(note) = &r.note {
                out.push_str(&format!("note: {} {}: {note}\n", r.label, r.payload.name()));
            }
        }
        out
    }
}

/// The one-way CDF at quantiles dense enough for the plot: every percent, then the tail
/// down to one in 10^5, then the maximum.
pub(super) fn cdf(rtt: &Histogram<u64>) -> Vec<[f64; 2]> {
    let mut quantiles: Vec<f64> = (0..100).map(|i| f64::from(i) / 100.0).collect();
    quantiles.extend((1..=30).map(|i| 1.0 - 10f64.powf(-2.0 - f64::from(i) / 10.0)));
    quantiles.push(1.0);
    let mut points: Vec<[f64; 2]> = Vec::with_capacity(quantiles.len());
    for q in quantiles {
        let v = rtt.value_at_quantile(q) as f64 * 0.5;
        points.push([v, q]);
    }
    points
}

pub(super) fn write_plot(report: &LatencyReport, dir: &Path) -> Result<Vec<PathBuf>> {
    let panels: Vec<plot::Panel> = report
        .settings
        .payloads
        .iter()
        .map(|&payload| plot::Panel {
            title: format!("{} ({} B)", payload.name(), payload.bytes()),
            curves: report
                .results
                .iter()
                .filter(|r| r.payload == payload)
                .map(|r| plot::Curve {
                    label: r.label.clone(),
                    colour: colour_of(r.transport),
                    points: r
                        .cdf_one_way_ns
                        .iter()
                        .map(|[ns, q]| (ns / 1000.0, *q))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    let m = &report.machine;
    let title = format!(
        "cohort bench latency: one-way latency CDF, ping-pong RTT/2 ({} CPUs, {})",
        m.nproc, m.date_utc
    );
    plot::write(&panels, &title, dir, PLOT_STEM)
}

/// A fixed colour per transport, so the figures of two runs compare at a glance.
fn colour_of(t: Transport) -> (u8, u8, u8) {
    let index = match t {
        Transport::IoxPoll => 1,
        Transport::IoxEvent => 2,
        Transport::Uds => 3,
        Transport::Udp => 4,
        Transport::UdsPoll => 5,
        Transport::UdpPoll => 6,
    };
    cohort_report::figure::vehicle_colour(index)
}
