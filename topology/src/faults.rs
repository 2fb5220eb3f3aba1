//! Fault plans: timed link outages and vehicle disabling, seeded random link failures,
//! and lossy links (drop probability and delay), as pure functions of the plan, the
//! run's seed and the time or tick.
//!
//! Everything here is deterministic: the topology manager process and the in-process
//! engine build the same [`FaultTimeline`] from the same scenario and seed, and every
//! agent takes the same drop decisions ([`dropped`] hashes `(seed, tick, link)`, it
//! keeps no state), so a multi-process run reproduces the in-process run bit for bit.
//!
//! Robustness of the formation to such faults is outside the thesis's theorems: Thm 5.4
//! (section 5.5) only asks that the union of the graphs in force over every window
//! keeps a spanning tree rooted at the leader, and a fault plan is a way to probe that
//! condition with failures that are not a designed switching schedule.

use std::collections::VecDeque;
use std::fmt;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use crate::{GraphError, parse_edge};

/// Longest delay a lossy link may have, in ticks: every agent keeps a ring buffer of
/// this many broadcasts per neighbour.
pub const MAX_DELAY_TICKS: u64 = 100_000;

/// One directed link `receiver <- sender` without a weight (`sender = 0`: the leader).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Link {
    pub receiver: usize,
    pub sender: usize,
}

impl Link {
    pub fn new(receiver: usize, sender: usize) -> Link {
        Link { receiver, sender }
    }
}

/// `2<-1`, as edges are written; [`parse_link`] reads it back.
impl fmt::Display for Link {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}<-{}", self.receiver, self.sender)
    }
}

/// Parses `"receiver <- sender"` like [`parse_edge`], but refuses a weight: a fault
/// acts on a link, whatever weight the graphs give it.
pub fn parse_link(text: &str) -> Result<Link, FaultError> {
    if text.contains(':') {
        return Err(FaultError::WeightedLink {
            text: text.to_string(),
        });
    }
    let e = parse_edge(text)?;
    Ok(Link::new(e.receiver, e.sender))
}

/// What a timed fault acts on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultTarget {
    /// The link goes down at `at` and comes back at `at + duration`.
    Link(Link),
    /// The vehicle is disabled at `at` for the rest of the run: its controller stops
    /// and the plant applies [`OnDisable`].
    Vehicle(usize),
}

/// `[[faults.events]]`: something that fails at a given time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedFault {
    /// Time (s) from which the fault holds.
    pub at: f64,
    /// How long a link stays down (s); `None`: until the end. Vehicles never come back.
    pub duration: Option<f64>,
    pub target: FaultTarget,
}

/// `[faults.random]`: every link of `links` alternates up and down, with exponentially
/// distributed up times (mean `mean_up`) and down times (mean `mean_down`), starting up.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomFailures {
    /// Mean time (s) a link stays up before it fails.
    pub mean_up: f64,
    /// Mean time (s) a failed link stays down.
    pub mean_down: f64,
    /// The links that fail; `None`: every link of the scenario's graphs.
    pub links: Option<Vec<Link>>,
}

impl RandomFailures {
    /// The long-run fraction of time one link is up: `mean_up / (mean_up + mean_down)`.
    pub fn availability(&self) -> f64 {
        self.mean_up / (self.mean_up + self.mean_down)
    }
}

/// The loss model of one link: each sample is dropped with probability `drop`, and the
/// receiver uses the sample sent `delay` ticks earlier.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkLoss {
    pub drop: f64,
    pub delay: u64,
}

impl LinkLoss {
    /// No drops, no delay.
    pub fn is_lossless(&self) -> bool {
        self.drop == 0.0 && self.delay == 0
    }
}

/// `[faults.loss]`: a default loss for every link and per-link exceptions.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LossModel {
    pub default: LinkLoss,
    /// Per-link losses, each link at most once; these replace the default.
    pub links: Vec<(Link, LinkLoss)>,
}

impl LossModel {
    /// The loss model in force on `link`.
    pub fn for_link(&self, link: Link) -> LinkLoss {
        self.links
            .iter()
            .find(|(l, _)| *l == link)
            .map_or(self.default, |(_, loss)| *loss)
    }

    /// Whether no link drops or delays anything.
    pub fn is_lossless(&self) -> bool {
        self.default.is_lossless() && self.links.iter().all(|(_, l)| l.is_lossless())
    }
}

/// What the plant does with a disabled vehicle (`faults.on_disable`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnDisable {
    /// Keep applying the last command the controller sent.
    Hold,
    /// Bring the vehicle to rest (see the engine's `disabled_input` for the formulas).
    #[default]
    Brake,
}

/// What the launcher does when a vehicle's process dies (`faults.on_vehicle_loss`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnVehicleLoss {
    /// Stop the run and report it as aborted.
    #[default]
    Abort,
    /// Treat the vehicle as disabled and go on with the others.
    Continue,
}

/// The resolved `[faults]` section of a scenario. The default is no fault at all.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultPlan {
    pub events: Vec<TimedFault>,
    pub random: Option<RandomFailures>,
    pub loss: LossModel,
    pub on_disable: OnDisable,
    pub on_vehicle_loss: OnVehicleLoss,
    /// Window (s) of the connectivity monitor's union graph; `None`: the schedule's
    /// period, or 1 s for a schedule that does not repeat.
    pub window: Option<f64>,
}

/// Why a fault plan is unusable (the scenario crate reports these with file and key;
/// this is the last word for plans built in code).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FaultError {
    #[error(transparent)]
    Link(#[from] GraphError),
    #[error("link \"{text}\": a fault acts on a link, write it without a weight")]
    WeightedLink { text: String },
    #[error("link {link}: vehicle {vehicle} does not exist; followers are 1..={m}")]
    LinkOutOfRange {
        link: Link,
        vehicle: usize,
        m: usize,
    },
    #[error("link {link} is in none of the scenario's graphs, so it can never fail")]
    UnknownLink { link: Link },
    #[error("vehicle {vehicle} does not exist; followers are 1..={m}")]
    VehicleOutOfRange { vehicle: usize, m: usize },
    #[error("{what} = {value}: must be finite and >= 0")]
    BadTime { what: &'static str, value: f64 },
    #[error("{what} = {value}: must be finite and > 0")]
    BadPositive { what: &'static str, value: f64 },
    #[error("drop probability {value} of {which}: must be in [0, 1]")]
    BadDrop { which: String, value: f64 },
    #[error("delay {delay} ticks of {which}: at most {MAX_DELAY_TICKS}")]
    DelayTooLong { which: String, delay: u64 },
    #[error("link {link} is listed twice in {what}")]
    DuplicateLink { link: Link, what: &'static str },
}

impl FaultPlan {
    /// Whether the plan does anything at all.
    pub fn is_empty(&self) -> bool {
        self.events.is_empty() && self.random.is_none() && self.loss.is_lossless()
    }

    /// Whether a vehicle may be disabled during the run: by a timed event, or because
    /// `on_vehicle_loss = continue` lets the run go on after a vehicle's process died.
    /// Decides whether `trajectory.csv` gets its `lost` column.
    pub fn can_lose_vehicles(&self) -> bool {
        self.on_vehicle_loss == OnVehicleLoss::Continue
            || self
                .events
                .iter()
                .any(|e| matches!(e.target, FaultTarget::Vehicle(_)))
    }

    /// Checks the plan against `m` followers and the links of the scenario's graphs.
    pub fn validate(&self, m: usize, links: &[Link]) -> Result<(), FaultError> {
        let check_link = |link: Link| -> Result<(), FaultError> {
            for vehicle in [link.receiver, link.sender] {
                if vehicle > m {
                    return Err(FaultError::LinkOutOfRange { link, vehicle, m });
                }
            }
            if links.contains(&link) {
                Ok(())
            } else {
                Err(FaultError::UnknownLink { link })
            }
        };
        let non_negative = |what, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(FaultError::BadTime { what, value })
            }
        };
        let positive = |what, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(FaultError::BadPositive { what, value })
            }
        };
        for e in &self.events {
            non_negative("at", e.at)?;
            if let Some(d) = e.duration {
                positive("duration", d)?;
            }
            match e.target {
                FaultTarget::Link(link) => check_link(link)?,
                FaultTarget::Vehicle(vehicle) => {
                    if vehicle == 0 || vehicle > m {
                        return Err(FaultError::VehicleOutOfRange { vehicle, m });
                    }
                }
            }
        }
        if let Some(r) = &self.random {
            positive("mean_up", r.mean_up)?;
            positive("mean_down", r.mean_down)?;
            let list = r.links.as_deref().unwrap_or(&[]);
            for (i, &link) in list.iter().enumerate() {
                check_link(link)?;
                if list[..i].contains(&link) {
                    return Err(FaultError::DuplicateLink {
                        link,
                        what: "faults.random.links",
                    });
                }
            }
        }
        let loss = |which: String, l: &LinkLoss| {
            if !(0.0..=1.0).contains(&l.drop) {
                return Err(FaultError::BadDrop {
                    which,
                    value: l.drop,
                });
            }
            if l.delay > MAX_DELAY_TICKS {
                return Err(FaultError::DelayTooLong {
                    which,
                    delay: l.delay,
                });
            }
            Ok(())
        };
        loss("every link".to_owned(), &self.loss.default)?;
        for (i, (link, l)) in self.loss.links.iter().enumerate() {
            check_link(*link)?;
            loss(format!("link {link}"), l)?;
            if self.loss.links[..i].iter().any(|(x, _)| x == link) {
                return Err(FaultError::DuplicateLink {
                    link: *link,
                    what: "faults.loss.links",
                });
            }
        }
        if let Some(w) = self.window {
            positive("window", w)?;
        }
        Ok(())
    }
}

/// A time span `[from, to)` during which a link is down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outage {
    pub from: f64,
    pub to: f64,
}

/// Why a link is down at some time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkDown {
    /// A timed event (`[[faults.events]]`) holds it down.
    pub event: bool,
    /// A random failure (`[faults.random]`) holds it down.
    pub random: bool,
}

impl LinkDown {
    pub fn any(&self) -> bool {
        self.event || self.random
    }
}

/// Every outage of one link, from timed events and from random failures, each list
/// sorted and free of overlaps.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkOutages {
    pub link: Link,
    pub events: Vec<Outage>,
    pub random: Vec<Outage>,
}

/// The fault plan laid out in time: the down intervals of every link that can fail
/// and the disabling time of every vehicle, precomputed at construction (random
/// failures from the seed) so that every query is a pure function of `t`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultTimeline {
    links: Vec<LinkOutages>,
    /// `(vehicle, from)`: disabled for every `t >= from`; earliest event per vehicle.
    vehicles: Vec<(usize, f64)>,
}

impl FaultTimeline {
    /// Lays out `plan` over `[0, horizon]`. `links` are the links of the scenario's
    /// graphs (the default set of random failures); `seed` is the run's seed.
    pub fn new(plan: &FaultPlan, links: &[Link], seed: u64, horizon: f64) -> FaultTimeline {
        let mut out: Vec<LinkOutages> = Vec::new();
        fn entry(out: &mut Vec<LinkOutages>, link: Link) -> &mut LinkOutages {
            let i = match out.iter().position(|o| o.link == link) {
                Some(i) => i,
                None => {
                    out.push(LinkOutages {
                        link,
                        events: Vec::new(),
                        random: Vec::new(),
                    });
                    out.len() - 1
                }
            };
            &mut out[i]
        }
        let mut vehicles: Vec<(usize, f64)> = Vec::new();
        for e in &plan.events {
            match e.target {
                FaultTarget::Link(link) => {
                    let to = e.duration.map_or(f64::INFINITY, |d| e.at + d);
                    entry(&mut out, link).events.push(Outage { from: e.at, to });
                }
                FaultTarget::Vehicle(j) => match vehicles.iter_mut().find(|(v, _)| *v == j) {
                    Some((_, from)) => *from = from.min(e.at),
                    None => vehicles.push((j, e.at)),
                },
            }
        }
        if let Some(r) = &plan.random {
            for &link in r.links.as_deref().unwrap_or(links) {
                entry(&mut out, link).random =
                    random_outages(r.mean_up, r.mean_down, seed, link, horizon);
            }
        }
        for l in &mut out {
            l.events = merge(std::mem::take(&mut l.events));
        }
        out.sort_by_key(|l| l.link);
        vehicles.sort_by_key(|&(j, _)| j);
        FaultTimeline {
            links: out,
            vehicles,
        }
    }

    /// Every link that can fail, sorted by receiver then sender.
    pub fn links(&self) -> &[LinkOutages] {
        &self.links
    }

    /// Why link number `index` of [`FaultTimeline::links`] is down at `t`.
    pub fn link_down(&self, index: usize, t: f64) -> LinkDown {
        let l = &self.links[index];
        LinkDown {
            event: covers(&l.events, t),
            random: covers(&l.random, t),
        }
    }

    /// Whether `link` is down at `t` (false for a link that never fails).
    pub fn is_down(&self, link: Link, t: f64) -> bool {
        self.links
            .iter()
            .position(|l| l.link == link)
            .is_some_and(|i| self.link_down(i, t).any())
    }

    /// Bit `j-1`: vehicle `j` is disabled at `t` by a timed event.
    pub fn disabled_at(&self, t: f64) -> u64 {
        self.vehicles
            .iter()
            .filter(|&&(_, from)| from <= t)
            .fold(0, |mask, &(j, _)| mask | 1 << (j - 1))
    }

    /// `(vehicle, from)` of every vehicle a timed event disables, ascending.
    pub fn disabled_vehicles(&self) -> &[(usize, f64)] {
        &self.vehicles
    }
}

/// Sorts outages and merges the ones that overlap or touch.
fn merge(mut v: Vec<Outage>) -> Vec<Outage> {
    v.sort_by(|a, b| a.from.total_cmp(&b.from));
    let mut out: Vec<Outage> = Vec::with_capacity(v.len());
    for o in v {
        match out.last_mut() {
            Some(last) if o.from <= last.to => last.to = last.to.max(o.to),
            _ => out.push(o),
        }
    }
    out
}

/// Whether a sorted, disjoint list of half-open intervals contains `t`.
fn covers(v: &[Outage], t: f64) -> bool {
    // The last outage starting at or before t is the only candidate.
    let i = v.partition_point(|o| o.from <= t);
    i > 0 && t < v[i - 1].to
}

/// SplitMix64's finaliser: a bijective mix of 64 bits (Steele, Lea, Flood 2014).
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Domain separation of the two random uses of the seed.
const RANDOM_LINKS: u64 = 0x6c69_6e6b_2d66_6169; // "link-fai"
const DROPS: u64 = 0x6c6f_7373_2d64_726f; // "loss-dro"

fn link_word(link: Link) -> u64 {
    (link.receiver as u64) << 32 | link.sender as u64
}

/// An exponentially distributed time with the given mean, by inversion:
/// `-mean ln(1 - U)`, `U` uniform on `[0, 1)` (so the logarithm is finite).
pub fn exponential(rng: &mut impl Rng, mean: f64) -> f64 {
    let u: f64 = rng.random();
    -mean * (1.0 - u).ln()
}

/// The random outages of one link over `[0, horizon]`: up for an exponential time of
/// mean `mean_up`, then down for one of mean `mean_down`, and so on, starting up at
/// `t = 0`. Each link draws from its own ChaCha8 stream, seeded from `(seed, link)`,
/// so adding a link to the plan does not change the outages of the others.
pub fn random_outages(
    mean_up: f64,
    mean_down: f64,
    seed: u64,
    link: Link,
    horizon: f64,
) -> Vec<Outage> {
    let mut rng = ChaCha8Rng::seed_from_u64(mix(mix(seed ^ RANDOM_LINKS) ^ link_word(link)));
    let mut out = Vec::new();
    let mut t = 0.0;
    loop {
        t += exponential(&mut rng, mean_up);
        if t > horizon || t.is_nan() {
            return out;
        }
        let to = t + exponential(&mut rng, mean_down);
        out.push(Outage { from: t, to });
        t = to;
    }
}

/// A uniform number on `[0, 1)` that is a pure function of `(seed, tick, link)`:
/// hashing, not a random stream, so every process draws the same number for the same
/// sample without sharing any state.
pub fn loss_uniform(seed: u64, tick: u64, link: Link) -> f64 {
    let h = mix(mix(mix(seed ^ DROPS) ^ tick) ^ link_word(link));
    // The top 53 bits as a fraction: exactly representable, strictly below 1.
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Whether the sample arriving on `link` at `tick` is dropped, with probability `p`.
pub fn dropped(seed: u64, tick: u64, link: Link, p: f64) -> bool {
    p > 0.0 && loss_uniform(seed, tick, link) < p
}

/// The receiving end of one lossy link, at the receiver: the samples in flight on it and
/// the sample currently held.
///
/// Semantics, per step at tick `k` (see [`LossyLink::step`]): a link in force carries
/// the sender's newest sample, stamped with the tick it belongs to, into the delay line;
/// a sample stamped `s` is due at tick `s + delay` and arrives then, unless [`dropped`]
/// (decided by `(seed, s + delay, link)`); the receiver uses the last sample that
/// arrived and holds it through drops. A link that is not in force is absent: it forgets
/// its held sample, and a sample that falls due while it is absent is lost, so a link
/// that (re)appears counts as absent until its first sample arrives, `delay` ticks
/// later.
///
/// Stepped at every tick with that tick's samples (the lockstep engines), this is a
/// delay line of `delay` ticks. Stepped less often (a controller slower than the plant:
/// the realtime mode, or the in-process engine's slow-control option), a sample due at
/// a tick between two steps arrives at the next step, and a sample seen again at a
/// later step is not sent twice: one mechanism for every mode.
#[derive(Debug, Clone, PartialEq)]
pub struct LossyLink<T> {
    link: Link,
    loss: LinkLoss,
    /// Samples sent and not yet due, oldest first, with the tick each belongs to.
    in_flight: VecDeque<(u64, T)>,
    /// The tick of the newest sample sent.
    last_sent: Option<u64>,
    held: Option<T>,
    dropped: u64,
}

impl<T: Copy> LossyLink<T> {
    pub fn new(link: Link, loss: LinkLoss) -> Self {
        LossyLink {
            link,
            loss,
            in_flight: VecDeque::with_capacity(loss.delay.min(MAX_DELAY_TICKS) as usize + 1),
            last_sent: None,
            held: None,
            dropped: 0,
        }
    }

    pub fn link(&self) -> Link {
        self.link
    }

    pub fn loss(&self) -> LinkLoss {
        self.loss
    }

    /// Advances to tick `k` (ticks increase from call to call; they may skip).
    /// `sent` is the sender's newest sample and the tick it belongs to if the link is in
    /// force at `k`, `None` if not. Returns the sample the receiver uses at `k`, `None`
    /// if the link counts as absent.
    pub fn step(&mut self, seed: u64, k: u64, sent: Option<(u64, T)>) -> Option<T> {
        let present = sent.is_some();
        // A perfect link (no delay, no drops) with nothing in flight: a newer sample
        // arrives at once, what the general path below does without moving the sample
        // through the delay line (the in-process engine steps thousands of links a tick).
        if self.loss.delay == 0 && self.loss.drop <= 0.0 && self.in_flight.is_empty() {
            match sent {
                Some((tick, value)) if self.last_sent.is_none_or(|last| tick > last) => {
                    self.last_sent = Some(tick);
                    self.held = Some(value);
                }
                Some(_) => {}
                None => self.held = None,
            }
            return self.held;
        }
        if let Some((tick, value)) = sent
            && self.last_sent.is_none_or(|last| tick > last)
        {
            self.in_flight.push_back((tick, value));
            self.last_sent = Some(tick);
        }
        let d = self.loss.delay;
        while let Some(&(tick, value)) = self.in_flight.front()
            && tick + d <= k
        {
            self.in_flight.pop_front();
            if !present {
                continue;
            }
            if dropped(seed, tick + d, self.link, self.loss.drop) {
                self.dropped += 1;
            } else {
                self.held = Some(value);
            }
        }
        if !present {
            self.held = None;
        }
        self.held
    }

    /// The sample held now (what the last [`LossyLink::step`] returned).
    pub fn held(&self) -> Option<T> {
        self.held
    }

    /// How many arriving samples were dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// Bit mask of the alive followers that no path from the leader reaches, through
/// enabled links between alive vehicles only. `links[j-1]` bit `i-1`: `j` hears `i`;
/// `leader` bit `j-1`: `j` hears the leader; `alive` bit `j-1`: `j` is alive.
/// Zero iff the graph in force has a spanning tree rooted at the leader over the
/// surviving vehicles (thesis Ch. 2; the condition of Thm 5.4 per window).
pub fn unreachable_in_masks(links: &[u64], leader: u64, alive: u64) -> u64 {
    let mut reached = leader & alive;
    loop {
        let mut next = reached;
        for (j, row) in links.iter().enumerate().take(64) {
            let bit = 1u64 << j;
            if alive & bit != 0 && row & reached != 0 {
                next |= bit;
            }
        }
        if next == reached {
            return alive & !reached;
        }
        reached = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_parse_and_print() {
        assert_eq!(parse_link("1<-0").unwrap(), Link::new(1, 0));
        assert_eq!(parse_link(" 12 <- 3 ").unwrap(), Link::new(12, 3));
        assert_eq!(Link::new(2, 1).to_string(), "2<-1");
        assert!(matches!(
            parse_link("2<-1:0.5"),
            Err(FaultError::WeightedLink { .. })
        ));
        assert!(matches!(parse_link("2-1"), Err(FaultError::Link(_))));
        assert!(matches!(parse_link("2<-2"), Err(FaultError::Link(_))));
    }

    #[test]
    fn exponential_times_have_the_right_means() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 200_000;
        let mean: f64 = (0..n).map(|_| exponential(&mut rng, 2.5)).sum::<f64>() / n as f64;
        // Standard error 2.5 / sqrt(n) = 0.0056.
        assert!((mean - 2.5).abs() < 0.03, "{mean}");

        // The up and down times of the outages themselves, over a long horizon.
        let link = Link::new(2, 1);
        let v = random_outages(4.0, 0.5, 42, link, 200_000.0);
        let downs: Vec<f64> = v.iter().map(|o| o.to - o.from).collect();
        let ups: Vec<f64> = std::iter::once(v[0].from)
            .chain(v.windows(2).map(|w| w[1].from - w[0].to))
            .collect();
        let avg = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        assert!(v.len() > 40_000, "{}", v.len());
        assert!((avg(&ups) - 4.0).abs() < 0.08, "mean up {}", avg(&ups));
        assert!(
            (avg(&downs) - 0.5).abs() < 0.01,
            "mean down {}",
            avg(&downs)
        );
        // Exponential: standard deviation = mean.
        let sd = |x: &[f64]| {
            let m = avg(x);
            (x.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / x.len() as f64).sqrt()
        };
        assert!((sd(&ups) - 4.0).abs() < 0.15, "sd up {}", sd(&ups));
        // Down fraction: 0.5 / 4.5.
        let down: f64 = downs.iter().sum::<f64>() / 200_000.0;
        assert!((down - 0.5 / 4.5).abs() < 0.005, "{down}");
        assert!(v.windows(2).all(|w| w[0].to <= w[1].from));
        assert!(v.iter().all(|o| o.from < o.to && o.from <= 200_000.0));
    }

    #[test]
    fn random_outages_follow_the_seed_and_the_link() {
        let l = Link::new(3, 1);
        let a = random_outages(2.0, 1.0, 5, l, 100.0);
        assert_eq!(a, random_outages(2.0, 1.0, 5, l, 100.0));
        assert_ne!(a, random_outages(2.0, 1.0, 6, l, 100.0));
        assert_ne!(a, random_outages(2.0, 1.0, 5, Link::new(3, 2), 100.0));
        // A longer horizon extends the same draws.
        let b = random_outages(2.0, 1.0, 5, l, 200.0);
        assert_eq!(&b[..a.len()], &a[..]);
    }

    #[test]
    fn drop_decisions_have_the_right_frequency_and_no_state() {
        let link = Link::new(4, 2);
        for p in [0.0, 0.01, 0.1, 0.5, 1.0] {
            let n = 200_000u64;
            let hits = (0..n).filter(|&k| dropped(9, k, link, p)).count() as f64;
            let f = hits / n as f64;
            // 5 standard errors.
            let tol = 5.0 * (p * (1.0 - p) / n as f64).sqrt() + 1e-12;
            assert!((f - p).abs() <= tol, "p = {p}: {f}");
        }
        // The same question, the same answer; other ticks, links and seeds differ.
        assert_eq!(loss_uniform(1, 2, link), loss_uniform(1, 2, link));
        assert_ne!(loss_uniform(1, 2, link), loss_uniform(1, 3, link));
        assert_ne!(loss_uniform(1, 2, link), loss_uniform(2, 2, link));
        assert_ne!(
            loss_uniform(1, 2, link),
            loss_uniform(1, 2, Link::new(2, 4))
        );
        // Independence of neighbouring ticks: P(both dropped) = p^2.
        let both = (0..100_000u64)
            .filter(|&k| dropped(3, k, link, 0.3) && dropped(3, k + 1, link, 0.3))
            .count() as f64
            / 100_000.0;
        assert!((both - 0.09).abs() < 0.005, "{both}");
    }

    #[test]
    fn a_delayed_link_delivers_exactly_d_ticks_late() {
        for d in [0u64, 1, 3, 10] {
            let mut l = LossyLink::new(
                Link::new(2, 1),
                LinkLoss {
                    drop: 0.0,
                    delay: d,
                },
            );
            for k in 0..50u64 {
                let got = l.step(0, k, Some((k, k)));
                let want = k.checked_sub(d);
                assert_eq!(got, want, "d = {d}, k = {k}");
            }
        }
    }

    #[test]
    fn a_perfect_link_holds_the_newest_sample_since_it_was_last_absent() {
        // Steps that skip ticks, see a sample again, or find the link absent; the
        // expectation is the delay line's rule written out for delay 0.
        let mut l = LossyLink::new(Link::new(3, 1), LinkLoss::default());
        let (mut state, mut tick, mut last_sent, mut want) = (7u64, 0u64, None::<u64>, None);
        for k in 0..2000u64 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let roll = state >> 61;
            if roll >= 2 {
                tick += (roll - 2) % 2;
            }
            let sent = (roll != 0).then_some((tick, tick * 10));
            match sent {
                Some((t, v)) if last_sent.is_none_or(|s| t > s) => {
                    last_sent = Some(t);
                    want = Some(v);
                }
                Some(_) => {}
                None => want = None,
            }
            assert_eq!(l.step(0, k, sent), want, "k = {k}");
        }
        assert_eq!(l.dropped(), 0);
    }

    #[test]
    fn dropped_samples_are_held_and_absent_links_forget() {
        let link = Link::new(2, 1);
        let mut l = LossyLink::new(
            link,
            LinkLoss {
                drop: 0.4,
                delay: 2,
            },
        );
        let mut last = None;
        let mut drops = 0;
        for k in 0..1000u64 {
            let got = l.step(11, k, Some((k, k)));
            if k >= 2 && !dropped(11, k, link, 0.4) {
                last = Some(k - 2);
            } else if k >= 2 {
                drops += 1;
            }
            assert_eq!(got, last, "k = {k}");
        }
        assert_eq!(l.dropped(), drops);
        assert!((350..450).contains(&drops), "{drops}");
        // Down for one tick: absent, and after it the link waits for a fresh sample
        // (the samples sent while it was down never arrive).
        let mut l = LossyLink::new(
            link,
            LinkLoss {
                drop: 0.0,
                delay: 2,
            },
        );
        for k in 0..5 {
            l.step(0, k, Some((k, k)));
        }
        assert_eq!(l.step(0, 5, None), None);
        assert_eq!(l.step(0, 6, Some((6, 6))), Some(4));
        // Nothing arrives (tick 5's sample was never sent): the receiver holds 4.
        assert_eq!(l.step(0, 7, Some((7, 7))), Some(4));
        assert_eq!(l.step(0, 8, Some((8, 8))), Some(6));
    }

    #[test]
    fn a_link_stepped_less_often_than_every_tick_delivers_what_fell_due() {
        let link = Link::new(2, 1);
        let loss = |delay| LinkLoss { drop: 0.0, delay };
        // Stepped every 5 ticks, delay 2: each step receives the previous step's sample.
        let mut l = LossyLink::new(link, loss(2));
        assert_eq!(l.step(0, 0, Some((0, 0))), None);
        assert_eq!(l.step(0, 5, Some((5, 5))), Some(0));
        assert_eq!(l.step(0, 10, Some((10, 10))), Some(5));
        // Delay 0: the sample sent is the sample used, as at every tick.
        let mut l = LossyLink::new(link, loss(0));
        assert_eq!(l.step(0, 3, Some((1, 7))), Some(7));
        // A sample seen again at the next step (the sender had nothing newer) is not
        // sent twice, so it cannot be dropped twice either.
        let mut l = LossyLink::new(
            link,
            LinkLoss {
                drop: 1.0,
                delay: 0,
            },
        );
        for k in 0..4 {
            assert_eq!(l.step(0, k, Some((0, 9))), None);
        }
        assert_eq!(l.dropped(), 1);
        // A sample due while the link is absent is lost.
        let mut l = LossyLink::new(link, loss(2));
        l.step(0, 0, Some((0, 1)));
        assert_eq!(l.step(0, 5, None), None);
        assert_eq!(l.step(0, 6, Some((6, 2))), None);
        assert_eq!(l.step(0, 8, Some((6, 2))), Some(2));
    }

    fn plan(events: Vec<TimedFault>) -> FaultPlan {
        FaultPlan {
            events,
            ..FaultPlan::default()
        }
    }

    #[test]
    fn timeline_of_timed_events() {
        let l10 = Link::new(1, 0);
        let p = plan(vec![
            TimedFault {
                at: 8.0,
                duration: Some(3.0),
                target: FaultTarget::Link(l10),
            },
            TimedFault {
                at: 10.0,
                duration: Some(2.0),
                target: FaultTarget::Link(l10),
            },
            TimedFault {
                at: 20.0,
                duration: None,
                target: FaultTarget::Link(l10),
            },
            TimedFault {
                at: 5.0,
                duration: None,
                target: FaultTarget::Vehicle(3),
            },
        ]);
        let tl = FaultTimeline::new(&p, &[l10, Link::new(2, 1)], 0, 30.0);
        assert_eq!(tl.links().len(), 1);
        assert_eq!(
            tl.links()[0].events,
            vec![
                Outage {
                    from: 8.0,
                    to: 12.0
                },
                Outage {
                    from: 20.0,
                    to: f64::INFINITY
                }
            ]
        );
        for (t, down) in [
            (0.0, false),
            (7.999, false),
            (8.0, true),
            (11.999, true),
            (12.0, false),
            (19.9, false),
            (20.0, true),
            (1e9, true),
        ] {
            assert_eq!(tl.is_down(l10, t), down, "t = {t}");
        }
        assert!(!tl.is_down(Link::new(2, 1), 9.0));
        assert_eq!(tl.disabled_at(4.9), 0);
        assert_eq!(tl.disabled_at(5.0), 0b100);
        assert!(p.can_lose_vehicles());
        assert!(!plan(vec![]).can_lose_vehicles());
        assert!(plan(vec![]).is_empty());
    }

    #[test]
    fn timeline_of_random_failures_covers_the_graph_links() {
        let links = [Link::new(1, 0), Link::new(2, 1), Link::new(3, 1)];
        let p = FaultPlan {
            random: Some(RandomFailures {
                mean_up: 3.0,
                mean_down: 1.0,
                links: None,
            }),
            ..FaultPlan::default()
        };
        let tl = FaultTimeline::new(&p, &links, 1, 1000.0);
        assert_eq!(tl.links().len(), 3);
        for (i, l) in tl.links().iter().enumerate() {
            assert_eq!(l.link, links[i]);
            let down = (0..100_000)
                .filter(|&k| tl.link_down(i, k as f64 * 0.01).random)
                .count() as f64
                / 100_000.0;
            assert!((down - 0.25).abs() < 0.06, "{}: {down}", l.link);
        }
        let only = FaultPlan {
            random: Some(RandomFailures {
                mean_up: 3.0,
                mean_down: 1.0,
                links: Some(vec![Link::new(2, 1)]),
            }),
            ..FaultPlan::default()
        };
        let tl = FaultTimeline::new(&only, &links, 1, 1000.0);
        assert_eq!(tl.links().len(), 1);
    }

    #[test]
    fn validation() {
        let links = [Link::new(1, 0), Link::new(2, 1)];
        let ev = |at, duration, target| {
            plan(vec![TimedFault {
                at,
                duration,
                target,
            }])
        };
        assert!(
            ev(1.0, Some(1.0), FaultTarget::Link(Link::new(2, 1)))
                .validate(2, &links)
                .is_ok()
        );
        assert_eq!(
            ev(1.0, None, FaultTarget::Link(Link::new(1, 2))).validate(2, &links),
            Err(FaultError::UnknownLink {
                link: Link::new(1, 2)
            })
        );
        assert!(matches!(
            ev(1.0, None, FaultTarget::Link(Link::new(3, 1))).validate(2, &links),
            Err(FaultError::LinkOutOfRange { vehicle: 3, .. })
        ));
        assert!(matches!(
            ev(-1.0, None, FaultTarget::Vehicle(1)).validate(2, &links),
            Err(FaultError::BadTime { .. })
        ));
        assert!(matches!(
            ev(1.0, Some(0.0), FaultTarget::Link(Link::new(1, 0))).validate(2, &links),
            Err(FaultError::BadPositive { .. })
        ));
        assert!(matches!(
            ev(1.0, None, FaultTarget::Vehicle(3)).validate(2, &links),
            Err(FaultError::VehicleOutOfRange { vehicle: 3, m: 2 })
        ));
        let lossy = |drop, delay| FaultPlan {
            loss: LossModel {
                default: LinkLoss { drop, delay },
                links: vec![],
            },
            ..FaultPlan::default()
        };
        assert!(lossy(0.5, 3).validate(2, &links).is_ok());
        assert!(matches!(
            lossy(1.5, 0).validate(2, &links),
            Err(FaultError::BadDrop { .. })
        ));
        assert!(matches!(
            lossy(0.0, MAX_DELAY_TICKS + 1).validate(2, &links),
            Err(FaultError::DelayTooLong { .. })
        ));
        let mut twice = lossy(0.0, 0);
        twice.loss.links = vec![
            (Link::new(2, 1), LinkLoss::default()),
            (Link::new(2, 1), LinkLoss::default()),
        ];
        assert!(matches!(
            twice.validate(2, &links),
            Err(FaultError::DuplicateLink { .. })
        ));
        let m = lossy(0.1, 2);
        assert_eq!(m.loss.for_link(Link::new(2, 1)).delay, 2);
        assert!(!m.is_empty());
    }

    #[test]
    fn spanning_tree_on_masks() {
        // 1<-0, 2<-1, 3<-2: a chain.
        let links = [0, 0b001, 0b010];
        assert_eq!(unreachable_in_masks(&links, 0b001, 0b111), 0);
        // Without the leader link nobody is reached.
        assert_eq!(unreachable_in_masks(&links, 0, 0b111), 0b111);
        // Vehicle 2 dead: 3 is cut off, 2 itself does not count.
        assert_eq!(unreachable_in_masks(&links, 0b001, 0b101), 0b100);
        // Vehicle 3 dead: the rest is still a tree.
        assert_eq!(unreachable_in_masks(&links, 0b001, 0b011), 0);
    }
}
