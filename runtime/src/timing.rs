//! Realtime timing: every process's loop on absolute deadlines and what it measured.
//!
//! * [`Pacer`]: sleeps to absolute deadlines (`clock_nanosleep(TIMER_ABSTIME)`, so a late
//!   wake-up never shifts the later deadlines) and measures the loop: lateness of each
//!   wake-up past its deadline (the jitter), the period between wake-ups, deadline misses,
//!   the longest stall, and every stall longer than [`STALL_NS`] with its time.
//! * [`Dist`]: an `hdrhistogram` distribution in microseconds and its JSON figures.
//! * [`Meter`]: what a driver measures on top of its loop (sample age per link, end to
//!   end, counters), with the links registered once so that recording allocates nothing;
//!   [`Probe`]: the meter's hook at one port, where a task's phase uses a sample.
//! * [`Part`]: what one process writes at exit (`--latency-out`); the launcher merges the
//!   parts and its own bare timer loop (the host's share of the jitter) into
//!   `latency.json` ([`LatencyReport`]).

use std::collections::BTreeMap;
use std::path::Path;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use std::cell::RefCell;
use std::rc::Rc;

use cohort_engine::Freshness;

use cohort_os::clock::monotonic_ns;
use cohort_os::sched::Sched;
use cohort_os::signals;

/// Delay between the launcher's `START` and the common time origin `t = 0` of a
/// realtime run, so that every process has seen `START` before its first deadline.
pub const START_LEAD_NS: u64 = 50_000_000;

/// A distribution of durations, in microseconds.
#[derive(Debug, Clone)]
pub struct Dist(Histogram<u64>);

impl Default for Dist {
    fn default() -> Self {
        Self::new()
    }
}

impl Dist {
    pub fn new() -> Self {
        // 1 us to 100 s at 3 significant digits; larger values saturate (and a 100 s
        // stall would be reported as such anyway).
        let h = Histogram::new_with_bounds(1, 100_000_000, 3)
            .unwrap_or_else(|_| Histogram::new(3).unwrap_or_else(|_| unreachable!()));
        Dist(h)
    }

    /// Records a duration given in nanoseconds.
    pub fn record_ns(&mut self, ns: u64) {
        self.0.saturating_record(ns / 1000);
    }

    pub fn count(&self) -> u64 {
        self.0.len()
    }

    pub fn max_us(&self) -> u64 {
        self.0.max()
    }

    /// The figures written to `latency.json`.
    pub fn figures(&self) -> Figures {
        let h = &self.0;
        let q = |p: f64| {
            if h.is_empty() {
                0
            } else {
                h.value_at_quantile(p)
            }
        };
        Figures {
            count: h.len(),
            p50_us: q(0.5),
            p99_us: q(0.99),
            p999_us: q(0.999),
            max_us: if h.is_empty() { 0 } else { h.max() },
            mean_us: if h.is_empty() { 0.0 } else { h.mean() },
        }
    }
}

/// The summary figures of a [`Dist`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    pub count: u64,
    pub p50_us: u64,
    pub p99_us: u64,
    pub p999_us: u64,
    pub max_us: u64,
    pub mean_us: f64,
}

/// The timing of one periodic loop.
#[derive(Debug, Clone, Default)]
pub struct LoopStats {
    /// Wake-up time minus deadline: the loop's jitter.
    pub lateness: Dist,
    /// Time between consecutive wake-ups.
    pub period: Dist,
    /// Deadlines whose loop started only after the next deadline had passed.
    pub misses: u64,
    /// Longest time between consecutive wake-ups, ns.
    pub longest_stall_ns: u64,
    /// Every gap between wake-ups longer than [`STALL_NS`] and longer than three periods
    /// (at most [`MAX_STALLS`], the longest kept).
    pub stalls: Vec<Stall>,
}

/// A gap between wake-ups this long (and longer than three periods) is a stall, listed
/// with its time in the loop's [`Part`].
pub const STALL_NS: u64 = 10_000_000;
/// How many stalls a part lists at most (the longest ones).
pub const MAX_STALLS: usize = 200;

pub use cohort_runfolder::Stall;

/// Sleeps a loop to absolute deadlines `origin + n * period` and measures it.
#[derive(Debug)]
pub struct Pacer {
    period_ns: u64,
    origin_ns: u64,
    /// Index of the next deadline.
    next: u64,
    last_wake: Option<u64>,
    catch_up: bool,
    pub stats: LoopStats,
}

impl Pacer {
    /// A loop of `rate_hz` whose deadline 0 is at `origin_ns` (`CLOCK_MONOTONIC`).
    /// `catch_up`: after a stall, run the missed iterations back to back (the plant: every
    /// tick must be integrated, so simulated time keeps up with the wall clock); otherwise
    /// skip them (a controller only wants the newest state).
    pub fn new(rate_hz: f64, origin_ns: u64, catch_up: bool) -> Pacer {
        Pacer {
            period_ns: (1e9 / rate_hz).round().max(1.0) as u64,
            origin_ns,
            next: 0,
            last_wake: None,
            catch_up,
            stats: LoopStats::default(),
        }
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Deadline `n`, ns of `CLOCK_MONOTONIC`.
    pub fn deadline(&self, n: u64) -> u64 {
        self.origin_ns + n * self.period_ns
    }

    /// Sleeps to the next deadline and returns its index, or `None` on a stop request.
    pub fn wait(&mut self) -> Option<u64> {
        let mut n = self.next;
        let now = monotonic_ns();
        if !self.catch_up && now > self.deadline(n) + self.period_ns {
            // Skip to the newest deadline already passed; the skipped ones are misses.
            let newest = (now - self.origin_ns) / self.period_ns;
            self.stats.misses += newest - n;
            n = newest;
        }
        let deadline = self.deadline(n);
        sleep_until(deadline)?;
        let woke = monotonic_ns();
        self.stats.lateness.record_ns(woke.saturating_sub(deadline));
        if woke > deadline + self.period_ns {
            self.stats.misses += 1;
        }
        if let Some(last) = self.last_wake {
            let gap = woke.saturating_sub(last);
            self.stats.period.record_ns(gap);
            self.stats.longest_stall_ns = self.stats.longest_stall_ns.max(gap);
            if gap > STALL_NS && gap > 3 * self.period_ns {
                self.stall(last, gap);
            }
        }
        self.last_wake = Some(woke);
        self.next = n + 1;
        Some(n)
    }

    fn stall(&mut self, from_ns: u64, gap_ns: u64) {
        let stall = Stall {
            t: from_ns.saturating_sub(self.origin_ns) as f64 * 1e-9,
            length_ms: gap_ns as f64 * 1e-6,
        };
        let stalls = &mut self.stats.stalls;
        if stalls.len() < MAX_STALLS {
            stalls.push(stall);
        } else if let Some((i, shortest)) = stalls
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.length_ms.total_cmp(&b.1.length_ms))
            && shortest.length_ms < stall.length_ms
        {
            stalls[i] = stall;
        }
    }

    /// The time origin `t = 0` of the loop's deadlines, ns of the run clock.
    pub fn origin_ns(&self) -> u64 {
        self.origin_ns
    }

    /// The process's report of this loop.
    pub fn report(&self, role: &str, rate_hz: f64, sched: &Sched) -> Part {
        let mut stalls = self.stats.stalls.clone();
        stalls.sort_by(|a, b| a.t.total_cmp(&b.t));
        Part {
            role: role.to_string(),
            rate_hz,
            loops: self.next,
            deadline_misses: self.stats.misses,
            longest_stall_us: self.stats.longest_stall_ns / 1000,
            jitter: self.stats.lateness.figures(),
            period: self.stats.period.figures(),
            sched: sched.clone(),
            stalls,
            ..Part::default()
        }
    }
}

/// Sleeps until `deadline_ns` of the run clock (see `cohort_os::clock`). `None` if a
/// stop was requested.
pub fn sleep_until(deadline_ns: u64) -> Option<()> {
    // The deadline is on the run clock; the kernel sleeps on this host's.
    let deadline_ns = cohort_os::clock::to_raw_monotonic(deadline_ns);
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        if signals::stop_requested() {
            return None;
        }
        // SAFETY: a valid timespec, and no remainder pointer (TIMER_ABSTIME ignores it).
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        // EINTR (a signal): check the stop flag and sleep on to the same deadline.
        if rc != libc::EINTR {
            return Some(());
        }
    }
}

/// One link's figures: the age of the newest sample each time the consumer used it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkFigures {
    pub age: Figures,
    /// Loops in which the sample was older than the link timeout (or none had come yet)
    /// and was left out.
    pub lost: u64,
}

/// What one process reports at exit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Part {
    pub role: String,
    pub rate_hz: f64,
    pub loops: u64,
    pub deadline_misses: u64,
    pub longest_stall_us: u64,
    /// Lateness of each wake-up past its deadline.
    pub jitter: Figures,
    /// Time between consecutive wake-ups.
    pub period: Figures,
    pub sched: Sched,
    /// The loop's stalls (see [`STALL_NS`]), in time order.
    #[serde(default)]
    pub stalls: Vec<Stall>,
    /// `sender -> receiver` (e.g. `vehicle/2 -> vehicle/3`): sample age at use.
    pub links: BTreeMap<String, LinkFigures>,
    /// The plant only: sensor sample published to the command computed from it received.
    pub end_to_end: Option<Figures>,
    /// The plant only: sensor sample published to the command computed from it published
    /// (the command's send time): the controller's response, without the plant's wait
    /// for its next period.
    #[serde(default)]
    pub response: Option<Figures>,
    /// Counters worth a look (samples dropped by overflow, ...).
    pub notes: BTreeMap<String, u64>,
    /// The launcher's bare loop only: how the host's CPUs were kept out of their idle
    /// sleep during the run (`cohort run --idle`); `None`: left to the OS.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub awake: Option<cohort_os::awake::Awake>,
}

impl Part {
    /// Writes the part to `path` (if given), whole or not at all.
    pub fn write(&self, path: Option<&Path>) -> std::io::Result<()> {
        let Some(path) = path else { return Ok(()) };
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        cohort_runfolder::write_atomic(path, text.as_bytes())
    }
}

/// A link a [`Meter`] measures, by index (registered once, so recording allocates
/// nothing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkId(usize);

/// What a driver measures besides its loop: the age of each sample a phase used, per link
/// (`sender -> receiver`), the samples left out as too old, the end-to-end time of the
/// answers to a published sample, and counters. Off in lockstep, where ages mean nothing:
/// every call returns at once.
#[derive(Debug, Default)]
pub struct Meter {
    on: bool,
    links: Vec<(String, Dist, u64)>,
    end_to_end: Option<Dist>,
    response: Option<Dist>,
    /// Per question key (a vehicle): when each recent tick's question was published, and
    /// the last tick whose answer was timed.
    questions: BTreeMap<usize, Question>,
    pub notes: BTreeMap<String, u64>,
}

/// How many ticks back a meter remembers when each question was published.
const QUESTION_RING: usize = 4096;

#[derive(Debug)]
struct Question {
    sent: Vec<(u64, u64)>,
    answered: Option<u64>,
}

impl Meter {
    /// A meter that measures (`on`) or ignores everything.
    pub fn new(on: bool) -> Meter {
        Meter {
            on,
            ..Meter::default()
        }
    }

    /// A meter shared by a driver and the probes of its ports.
    pub fn shared(on: bool) -> Rc<RefCell<Meter>> {
        Rc::new(RefCell::new(Meter::new(on)))
    }

    pub fn is_on(&self) -> bool {
        self.on
    }

    /// Registers the link `name` (`sender -> receiver`).
    pub fn link(&mut self, name: String) -> LinkId {
        self.links.push((name, Dist::new(), 0));
        LinkId(self.links.len() - 1)
    }

    /// The sample used on `link` was sent `ns` ago.
    pub fn age(&mut self, link: LinkId, ns: u64) {
        if self.on
            && let Some(l) = self.links.get_mut(link.0)
        {
            l.1.record_ns(ns);
        }
    }

    /// The link's sample was too old, or none had come yet, and was left out.
    pub fn lost(&mut self, link: LinkId) {
        if self.on
            && let Some(l) = self.links.get_mut(link.0)
        {
            l.2 += 1;
        }
    }

    /// One end-to-end time (the plant: sensor sample published to the command computed
    /// from it received).
    pub fn end_to_end(&mut self, ns: u64) {
        if self.on {
            self.end_to_end.get_or_insert_with(Dist::new).record_ns(ns);
        }
    }

    /// The question `key` of `tick` (a vehicle's sensor sample) was published at `ns`.
    pub fn asked(&mut self, key: usize, tick: u64, ns: u64) {
        if !self.on {
            return;
        }
        let q = self.questions.entry(key).or_insert_with(|| Question {
            sent: vec![(u64::MAX, 0); QUESTION_RING],
            answered: None,
        });
        q.sent[tick as usize % QUESTION_RING] = (tick, ns);
    }

    /// The answer to question `key` of `tick`, published at `answer_ns`, was used at
    /// `ns`: its end-to-end time and the response time, the first time only.
    pub fn answered(&mut self, key: usize, tick: u64, answer_ns: u64, ns: u64) {
        let Some(q) = self.questions.get_mut(&key) else {
            return;
        };
        let (sent_tick, sent_ns) = q.sent[tick as usize % QUESTION_RING];
        if q.answered != Some(tick) && sent_tick == tick {
            q.answered = Some(tick);
            self.end_to_end(ns.saturating_sub(sent_ns));
            if self.on {
                self.response
                    .get_or_insert_with(Dist::new)
                    .record_ns(answer_ns.saturating_sub(sent_ns));
            }
        }
    }

    /// Adds `n` to the counter `name`.
    pub fn count(&mut self, name: &str, n: u64) {
        if !self.on {
            return;
        }
        // Found by `&str`: a realtime agent counts every command, and `entry` would make
        // a `String` of the name each time.
        match self.notes.get_mut(name) {
            Some(count) => *count += n,
            None => {
                self.notes.insert(name.to_string(), n);
            }
        }
    }

    /// Adds what was measured to a loop's part.
    pub fn fill(&self, part: &mut Part) {
        part.links = self
            .links
            .iter()
            .map(|(name, d, lost)| {
                (
                    name.clone(),
                    LinkFigures {
                        age: d.figures(),
                        lost: *lost,
                    },
                )
            })
            .collect();
        part.end_to_end = self.end_to_end.as_ref().map(Dist::figures);
        part.response = self.response.as_ref().map(Dist::figures);
        part.notes.extend(self.notes.clone());
    }
}

/// A meter's hook at one port, installed by the driver that measures (realtime).
#[derive(Clone)]
pub struct Probe {
    meter: Rc<RefCell<Meter>>,
    kind: ProbeKind,
}

#[derive(Clone, Copy)]
enum ProbeKind {
    /// An inbox: the age of every sample a phase uses; one older than the link timeout
    /// (or none at all) counts as lost; an answer to question `answers` is timed end to
    /// end.
    Link {
        link: LinkId,
        timeout: Option<Freshness>,
        answers: Option<usize>,
    },
    /// An outbox whose samples are question `key`.
    Question(usize),
}

impl Probe {
    /// The probe of an inbox measured as link `name`; `timeout`: the link timeout past
    /// which a sample counts as lost; `answers`: the question its samples answer.
    pub fn link(
        meter: &Rc<RefCell<Meter>>,
        name: String,
        timeout: Option<Freshness>,
        answers: Option<usize>,
    ) -> Probe {
        let link = meter.borrow_mut().link(name);
        Probe {
            meter: meter.clone(),
            kind: ProbeKind::Link {
                link,
                timeout,
                answers,
            },
        }
    }

    /// The probe of an outbox whose samples are question `key`.
    pub fn question(meter: &Rc<RefCell<Meter>>, key: usize) -> Probe {
        Probe {
            meter: meter.clone(),
            kind: ProbeKind::Question(key),
        }
    }

    /// A phase of tick `k` used `sample` (`(tick, send time)`; `None`: there was none).
    pub fn used(&self, k: u64, sample: Option<(u64, u64)>) {
        let ProbeKind::Link {
            link,
            timeout,
            answers,
        } = self.kind
        else {
            return;
        };
        let mut meter = self.meter.borrow_mut();
        let now = monotonic_ns();
        match sample {
            Some((tick, sent_ns)) => {
                meter.age(link, now.saturating_sub(sent_ns));
                if timeout.is_some_and(|t| !t.fresh(tick, k)) {
                    meter.lost(link);
                }
                if let Some(key) = answers {
                    meter.answered(key, tick, sent_ns, now);
                }
            }
            None => meter.lost(link),
        }
    }

    /// A sample of `tick` was published now.
    pub fn sent(&self, tick: u64) {
        if let ProbeKind::Question(key) = self.kind {
            self.meter.borrow_mut().asked(key, tick, monotonic_ns());
        }
    }
}

/// How the CPUs idled during the run, for the end-of-run table.
fn idle_line(awake: Option<&cohort_os::awake::Awake>) -> String {
    let Some(a) = awake else {
        return "idle: left to the OS (--idle os)\n".into();
    };
    let request = if a.latency_request {
        "zero-latency PM QoS request held".to_string()
    } else {
        format!(
            "no PM QoS request ({})",
            a.latency_error.as_deref().unwrap_or("refused")
        )
    };
    let driver = a.cpuidle_driver.as_deref().unwrap_or("unknown");
    let spinners = if a.spinning_cpus.is_empty() {
        String::new()
    } else {
        let cpus: Vec<String> = a.spinning_cpus.iter().map(usize::to_string).collect();
        format!("; idle-class spinners on CPUs {}", cpus.join(","))
    };
    format!("idle: CPUs kept awake ({request}, cpuidle driver {driver}{spinners})\n")
}

/// `latency.json`: every process's part, the launcher's bare timer loop, and the
/// end-to-end figures, side by side.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct LatencyReport {
    /// A bare `clock_nanosleep` loop at the plant's rate in a launcher thread, during the
    /// run: the host's own jitter and stalls, for comparison with every process's.
    pub host: Part,
    /// Per process (`plant`, `leader`, `topology`, `agent-<j>`, `recorder`).
    pub processes: BTreeMap<String, Part>,
    /// Every link, `sender -> receiver`.
    pub links: BTreeMap<String, LinkFigures>,
    /// Sensor sample published by the plant to the command computed from it received by
    /// the plant.
    pub end_to_end: Option<Figures>,
    /// Sensor sample published by the plant to the command computed from it published by
    /// its agent: the controllers' response.
    #[serde(default)]
    pub response: Option<Figures>,
    /// Roles whose part is missing (the process died before writing it).
    pub missing: Vec<String>,
}

impl LatencyReport {
    /// Merges the parts in `dir` (`<role>.json`) with the host loop's.
    pub fn merge(dir: &Path, roles: &[String], host: Part) -> LatencyReport {
        let mut r = LatencyReport {
            host,
            ..Default::default()
        };
        for role in roles {
            let path = dir.join(format!("{role}.json"));
            let part: Option<Part> = std::fs::read_to_string(&path)
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok());
            match part {
                Some(p) => {
                    r.links.extend(p.links.clone());
                    if p.end_to_end.is_some() {
                        r.end_to_end = p.end_to_end;
                    }
                    if p.response.is_some() {
                        r.response = p.response;
                    }
                    r.processes.insert(role.clone(), p);
                }
                None => r.missing.push(role.clone()),
            }
        }
        r
    }

    /// The end-of-run table: per process jitter and misses next to the host's.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let head = format!(
            "{:<12} {:>7} {:>8} {:>8} {:>8} {:>9} {:>7} {:>9} {:>5}\n",
            "loop", "Hz", "p50 us", "p99 us", "p99.9 us", "max us", "misses", "stall us", "fifo"
        );
        out.push_str(&head);
        let row = |name: &str, p: &Part| {
            format!(
                "{:<12} {:>7.0} {:>8} {:>8} {:>8} {:>9} {:>7} {:>9} {:>5}\n",
                name,
                p.rate_hz,
                p.jitter.p50_us,
                p.jitter.p99_us,
                p.jitter.p999_us,
                p.jitter.max_us,
                p.deadline_misses,
                p.longest_stall_us,
                if p.sched.fifo { "yes" } else { "no" }
            )
        };
        out.push_str(&row("host (bare)", &self.host));
        for (name, p) in &self.processes {
            out.push_str(&row(name, p));
        }
        out.push_str(&idle_line(self.host.awake.as_ref()));
        if let Some(e) = &self.response {
            out.push_str(&format!(
                "response (sensor published -> command published): p50 {} us, p99 {} us, p99.9 {} us, max {} us ({} commands)\n",
                e.p50_us, e.p99_us, e.p999_us, e.max_us, e.count
            ));
        }
        if let Some(e) = &self.end_to_end {
            out.push_str(&format!(
                "end to end (sensor -> command at the plant): p50 {} us, p99 {} us, p99.9 {} us, max {} us ({} commands)\n",
                e.p50_us, e.p99_us, e.p999_us, e.max_us, e.count
            ));
        }
        let worst = self
            .links
            .iter()
            .max_by_key(|(_, l)| l.age.p99_us)
            .map(|(k, l)| (k.clone(), l.clone()));
        let lost: u64 = self.links.values().map(|l| l.lost).sum();
        if let Some((k, l)) = worst {
            out.push_str(&format!(
                "sample age: {} links, worst p99 {} us ({k}), max {} us; {lost} samples past the link timeout\n",
                self.links.len(),
                l.age.p99_us,
                l.age.max_us
            ));
        }
        out
    }
}

/// Runs a bare periodic loop (the same [`Pacer`]) at `rate_hz` until `stop` is set: the
/// host's share of the jitter. For a thread of the launcher, at the plant's priority.
///
/// It catches up after a stall as the plant does, so that the two are compared like for
/// like: after a host stall of 60 ms both wake 60 ticks late and run those ticks back to
/// back, and each of them counts as late in both distributions (a loop that skipped them
/// would show one late wake-up where the plant shows sixty, and the plant's 99.9th
/// percentile would look 30 times the host's for no fault of its own).
pub fn host_loop(rate_hz: f64, origin_ns: u64, stop: &std::sync::atomic::AtomicBool) -> Part {
    let mut pacer = Pacer::new(rate_hz, origin_ns, true);
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        if pacer.wait().is_none() {
            break;
        }
    }
    pacer.report("host", rate_hz, &Sched::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pacer_names_its_stalls() {
        let start = monotonic_ns() + 1_000_000;
        let mut p = Pacer::new(1000.0, start, false);
        p.wait();
        std::thread::sleep(std::time::Duration::from_millis(30));
        p.wait();
        p.wait();
        let part = p.report("probe", 1000.0, &Sched::default());
        assert_eq!(part.stalls.len(), 1, "{:?}", part.stalls);
        assert!(part.stalls[0].length_ms >= 30.0);
        assert!(
            part.deadline_misses >= 20,
            "the skipped deadlines are misses"
        );
    }

    #[test]
    fn a_meter_that_is_off_records_nothing() {
        let mut off = Meter::new(false);
        let link = off.link("a -> b".into());
        off.age(link, 1000);
        off.lost(link);
        off.count("x", 1);
        let mut part = Part::default();
        off.fill(&mut part);
        assert_eq!(part.links["a -> b"].age.count, 0);
        assert!(part.notes.is_empty());
        let mut on = Meter::new(true);
        let link = on.link("a -> b".into());
        on.age(link, 2_000_000);
        on.lost(link);
        on.end_to_end(3_000_000);
        on.count("commands", 2);
        on.count("commands", 3);
        let mut part = Part::default();
        on.fill(&mut part);
        assert_eq!(part.notes["commands"], 5);
        assert_eq!(part.links["a -> b"].age.count, 1);
        assert_eq!(part.links["a -> b"].lost, 1);
        assert_eq!(part.end_to_end.map(|f| f.count), Some(1));
    }

    #[test]
    fn an_answer_is_timed_end_to_end_and_as_a_response_once() {
        let mut on = Meter::new(true);
        on.asked(1, 10, 1_000_000);
        // Published 300 us after the question, used by the asker 2 ms after it.
        on.answered(1, 10, 1_300_000, 3_000_000);
        on.answered(1, 10, 1_300_000, 4_000_000);
        // An answer to a question it does not remember is not timed.
        on.answered(1, 11, 1_300_000, 3_000_000);
        let mut part = Part::default();
        on.fill(&mut part);
        let (e, r) = (
            part.end_to_end.unwrap_or_default(),
            part.response.unwrap_or_default(),
        );
        assert_eq!((e.count, e.p50_us), (1, 2000));
        assert_eq!((r.count, r.p50_us), (1, 300));
        let mut off = Meter::new(false);
        off.asked(1, 10, 1_000_000);
        off.answered(1, 10, 1_300_000, 3_000_000);
        let mut part = Part::default();
        off.fill(&mut part);
        assert!(part.response.is_none() && part.end_to_end.is_none());
    }

    #[test]
    fn a_pacer_keeps_its_rate() {
        let start = monotonic_ns() + 1_000_000;
        let mut p = Pacer::new(1000.0, start, false);
        let mut last = 0;
        for _ in 0..20 {
            last = p.wait().unwrap_or(0);
        }
        assert!(last >= 19);
        assert!(p.stats.lateness.count() == 20);
    }
}
