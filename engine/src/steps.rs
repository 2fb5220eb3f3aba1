//! The role step functions: one struct per process role, holding that role's mutable
//! state, with the one function its process loop calls each tick. The in-process engine
//! calls the same functions in the same order, so both engines compute the same bits.
//! The topology manager's role is in `manager.rs`.

use cohort_agents::safety::{SafetySpec, Sensed};
use cohort_agents::{Agent, Broadcast, Inputs, LeaderLink, Neighbour};
use cohort_leader::LeaderSample;
use cohort_plant::{Input, State};
use cohort_topology::{Link, LossyLink, MAX_VEHICLES, OnDisable, unreachable_in_masks};

use crate::step_times::{Series, StepTimes, timed};
use crate::{Divergence, Freshness, Model, Stamped};

/// How many law-internal values a command carries for the recorder (e.g. `m_hat, I_hat`).
pub const EXTRA_LEN: usize = 4;

/// A state whose magnitude passes this is reported as divergence: nothing physical in a
/// formation-tracking run gets there, and it keeps overflow from reaching the CSV.
const DIVERGENCE_BOUND: f64 = 1e6;

/// The communication graph in force at one tick, as the topology manager publishes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveTopology {
    /// Index into the scenario's graphs.
    pub graph: u32,
    /// Increases with every change of graph or link mask.
    pub epoch: u64,
    /// Row `j-1`, bit `i-1`: link `j <- i` is enabled.
    pub links: [u64; MAX_VEHICLES],
    /// Bit `j-1`: link `j <- 0` (from the leader) is enabled.
    pub leader_links: u64,
    /// Bit `j-1`: vehicle `j` is alive.
    pub alive: u64,
}

impl ActiveTopology {
    pub fn link(&self, receiver: usize, sender: usize) -> bool {
        if sender == 0 {
            self.leader_links >> (receiver - 1) & 1 == 1
        } else {
            self.links[receiver - 1] >> (sender - 1) & 1 == 1
        }
    }

    pub fn is_alive(&self, j: usize) -> bool {
        self.alive >> (j - 1) & 1 == 1
    }

    /// Bit `j-1`: alive vehicle `j` is not reached from the leader through enabled
    /// links between alive vehicles. Zero iff the graph in force has a spanning tree
    /// rooted at the leader over the survivors.
    pub fn unreachable(&self) -> u64 {
        unreachable_in_masks(&self.links, self.leader_links, self.alive)
    }

    /// Whether the graph in force has a spanning tree rooted at the leader over the
    /// alive vehicles.
    pub fn has_spanning_tree(&self) -> bool {
        self.unreachable() == 0
    }
}

/// Every vehicle of `m` alive.
pub fn all_alive(m: usize) -> u64 {
    if m >= 64 { u64::MAX } else { (1u64 << m) - 1 }
}

/// Something that happened at a tick, for `events.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub tick: u64,
    pub kind: &'static str,
    pub detail: String,
}

/// Time constant (s) of the brake applied to a disabled vehicle with inertia (double
/// integrator, dynamic unicycle): its velocities decay as `exp(-t / BRAKE_TIME)`.
pub const BRAKE_TIME: f64 = 0.5;

/// The input the plant applies to a disabled vehicle (`faults.on_disable`).
///
/// * `hold`: `held`, the last command the vehicle's controller sent while alive
///   (zero if it never sent one);
/// * `brake`, single integrator: `u = 0` (it stops at once);
/// * `brake`, double integrator: `u = -d / T`, so `d' = -d / T`;
/// * `brake`, kinematic unicycle or car: `(v, w) = (0, 0)` (it stops at once; the car
///   holds its steering angle);
/// * `brake`, dynamic unicycle: the wheel torques that give `v' = -v / T` and
///   `w' = -w / T` through (5.5), `m v' = tau1/R1 + tau2/R2`,
///   `I w' = b (tau1/R1 - tau2/R2)`:
///   `tau1 = R1 (F + G) / 2`, `tau2 = R2 (F - G) / 2` with `F = -m v / T`,
///   `G = -I w / (b T)`; the torque limit, if any, still applies.
///
/// `T` is [`BRAKE_TIME`]. The dynamic brake uses the plant's true parameters: it is
/// the vehicle's own low-level brake, not the distributed controller.
pub fn disabled_input(
    model: &cohort_plant::Model,
    on_disable: OnDisable,
    state: &State,
    held: &Input,
) -> Input {
    use cohort_plant::Model as M;
    match (on_disable, model) {
        (OnDisable::Hold, _) => *held,
        (OnDisable::Brake, M::SingleIntegrator | M::Unicycle | M::CarLike(_)) => [0.0, 0.0],
        (OnDisable::Brake, M::DoubleIntegrator) => [-state[1] / BRAKE_TIME, 0.0],
        (OnDisable::Brake, M::DynamicUnicycle(p)) => {
            let f = -p.m * state[3] / BRAKE_TIME;
            let g = -p.inertia * state[4] / (p.b * BRAKE_TIME);
            [p.r1 * (f + g) / 2.0, p.r2 * (f - g) / 2.0]
        }
    }
}

/// The physics plant: every vehicle's state, advanced by RK4 with the commands held.
#[derive(Debug, Clone)]
pub struct PlantStep {
    model: cohort_plant::Model,
    torque_limit: Option<cohort_plant::TorqueLimit>,
    speed_limit: Option<cohort_plant::SpeedLimit>,
    on_disable: OnDisable,
    dt: f64,
    tick: u64,
    states: Vec<State>,
    /// Scratch for the next states, so a divergent step leaves `states` untouched.
    next: Vec<State>,
    /// Each vehicle's last command while alive, for `on_disable = "hold"`.
    held: Vec<Input>,
    /// Scratch: the inputs applied this step.
    applied: Vec<Input>,
    saturations: u64,
}

impl PlantStep {
    pub fn new(m: &Model) -> Self {
        PlantStep {
            model: m.r.model,
            torque_limit: m
                .r
                .torque_limit
                .map(|max_abs| cohort_plant::TorqueLimit { max_abs }),
            speed_limit: m.r.speed_limit,
            on_disable: m.r.faults.on_disable,
            dt: m.r.dt,
            tick: 0,
            states: m.r.initial.clone(),
            next: m.r.initial.clone(),
            held: vec![[0.0; 2]; m.r.vehicles],
            applied: vec![[0.0; 2]; m.r.vehicles],
            saturations: 0,
        }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Vehicle states at the current tick, index `j-1`.
    pub fn states(&self) -> &[State] {
        &self.states
    }

    /// How many commands the input limit clipped so far: wheel torques by the torque
    /// limit (dynamic unicycle), `(v, w)` by the speed limit (unicycle, car); a model has
    /// only one of the two.
    pub fn saturations(&self) -> u64 {
        self.saturations
    }

    /// Advances every vehicle from `t_k` to `t_{k+1}` (docs/control-laws.md §10: RK4,
    /// input held). A non-finite or runaway state is quarantined: the step is refused and
    /// the states stay at `t_k`. Every vehicle is taken as alive: see
    /// [`PlantStep::advance_with`].
    pub fn advance(&mut self, commands: &[Input]) -> Result<(), Divergence> {
        self.advance_with(commands, u64::MAX)
    }

    /// The inputs the plant applies at this tick, before the torque limit: `commands[j]`
    /// for an alive vehicle (bit `j` of `alive`), [`disabled_input`] for a disabled one,
    /// whose command is ignored (its controller stopped, or its process is gone and the
    /// entry is whatever the caller put there).
    pub fn inputs(&self, commands: &[Input], alive: u64) -> Vec<Input> {
        let mut out = Vec::with_capacity(self.states.len());
        self.fill_inputs(commands, alive, &mut out);
        out
    }

    fn fill_inputs(&self, commands: &[Input], alive: u64, out: &mut Vec<Input>) {
        out.clear();
        for (j, x) in self.states.iter().enumerate() {
            let u = match commands.get(j) {
                Some(u) if alive >> j & 1 == 1 => *u,
                _ => disabled_input(&self.model, self.on_disable, x, &self.held[j]),
            };
            out.push(u);
        }
    }

    /// [`PlantStep::advance`] with the alive mask of the topology in force (bit `j-1`:
    /// vehicle `j` is alive): disabled vehicles get [`disabled_input`] instead of their
    /// command (see [`PlantStep::inputs`]).
    pub fn advance_with(&mut self, commands: &[Input], alive: u64) -> Result<(), Divergence> {
        let mut applied = std::mem::take(&mut self.applied);
        self.fill_inputs(commands, alive, &mut applied);
        let result = self.step(&applied);
        if result.is_ok() {
            for (j, held) in self.held.iter_mut().enumerate() {
                if alive >> j & 1 == 1
                    && let Some(u) = commands.get(j)
                {
                    *held = *u;
                }
            }
        }
        self.applied = applied;
        result
    }

    fn step(&mut self, inputs: &[Input]) -> Result<(), Divergence> {
        for (j, (x, u)) in self.states.iter().zip(inputs).enumerate() {
            let (u, bit) = match (&self.torque_limit, &self.speed_limit) {
                (Some(limit), _) => cohort_plant::saturate(u, limit),
                (None, Some(limit)) => cohort_plant::clip_speed(u, limit),
                (None, None) => (*u, false),
            };
            self.saturations += u64::from(bit);
            let next = cohort_plant::rk4_step(&self.model, x, &u, self.dt);
            if let Some(reason) = runaway(&next) {
                return Err(Divergence {
                    tick: self.tick,
                    vehicle: j + 1,
                    state: next,
                    reason,
                });
            }
            self.next[j] = next;
        }
        std::mem::swap(&mut self.states, &mut self.next);
        self.tick += 1;
        Ok(())
    }
}

fn runaway(x: &State) -> Option<&'static str> {
    if x.iter().any(|v| !v.is_finite()) {
        Some("state is not finite")
    } else if x.iter().any(|v| v.abs() > DIVERGENCE_BOUND) {
        Some("state exceeds 1e6")
    } else {
        None
    }
}

/// The safety filter left the command as the law computed it (or is off).
pub const FILTER_IDLE: u32 = 0;
/// The safety filter changed the command.
pub const FILTER_ACTIVE: u32 = 1;
/// No projection passed the exact check: the filter stopped the vehicle.
pub const FILTER_STOPPED: u32 = 2;

/// What vehicle `j` senses at this tick under `[safety]` (`agents::safety::sense` on the
/// plant's states); empty without the filter. The plant publishes it in `j`'s sensor
/// sample; the in-process engine hands it over directly.
pub fn sense_for(m: &Model, states: &[State], j: usize, out: &mut Vec<Sensed>) {
    match &m.r.safety.filter {
        Some(spec) => cohort_agents::safety::sense(states, j, spec, out),
        None => out.clear(),
    }
}

/// The virtual leader: evaluated analytically at `t_k`, never integrated.
#[derive(Debug, Clone)]
pub struct LeaderStep {
    trajectory: cohort_leader::Trajectory,
    dt: f64,
}

impl LeaderStep {
    pub fn new(m: &Model) -> Self {
        LeaderStep {
            trajectory: m.r.trajectory.clone(),
            dt: m.r.dt,
        }
    }

    pub fn sample(&self, tick: u64) -> LeaderSample {
        self.trajectory.sample(tick as f64 * self.dt)
    }

    /// The reference at any simulated time `t` (the realtime mode samples the leader on
    /// its own timer, off the plant's tick grid).
    pub fn sample_at(&self, t: f64) -> LeaderSample {
        self.trajectory.sample(t)
    }
}

/// One follower's controller: sees only its own sample, the leader's sample when it has
/// that link, and the broadcasts of the neighbours the topology lets it hear, after
/// each link's loss model (`faults.loss`: drops and delay, applied here, at the
/// receiver; see [`cohort_topology::LossyLink`]).
#[derive(Debug, Clone)]
pub struct AgentStep {
    vehicle: usize,
    agent: Agent,
    dt: f64,
    seed: u64,
    /// How old a neighbour's or the leader's sample may be (the realtime link timeout).
    freshness: Freshness,
    /// Samples of links in force left out for being too old or missing.
    stale: u64,
    /// Per graph: `(i, a_ji)` in ascending `i`, and `b_j`.
    neighbourhoods: Vec<(Vec<(usize, f64)>, f64)>,
    /// One receiving end per sender this agent may ever hear, ascending sender.
    inbox: Vec<LossyLink<Broadcast>>,
    /// The receiving end of the leader link, if this agent may ever have it.
    leader_inbox: Option<LossyLink<LeaderSample>>,
    /// Scratch: the neighbours heard this tick.
    heard: Vec<Neighbour>,
    /// `[safety]`: the collision-avoidance filter, if on.
    safety: Option<SafetySpec>,
    /// The plant's speed limit, which the filter's prediction applies.
    speed_limit: Option<cohort_plant::SpeedLimit>,
    /// What the filter did to the last command ([`FILTER_IDLE`], ...).
    filtered: u32,
    /// Times the law and the filter, if handed ([`AgentStep::time_with`]).
    times: Option<StepTimes>,
}

impl AgentStep {
    pub fn new(m: &Model, vehicle: usize) -> Self {
        let offset = m.r.offsets[vehicle - 1];
        let neighbourhoods: Vec<(Vec<(usize, f64)>, f64)> =
            m.r.graphs
                .iter()
                .map(|(_, g)| (g.in_neighbours(vehicle), g.leader_weight(vehicle)))
                .collect();
        let loss = &m.r.faults.loss;
        let link = |i| Link::new(vehicle, i);
        let mut role = AgentStep {
            vehicle,
            agent: Agent::new(&m.r.law, offset),
            dt: m.r.dt,
            seed: m.r.seed,
            freshness: Freshness::from_seconds(m.r.realtime.link_timeout, m.r.dt),
            stale: 0,
            neighbourhoods,
            inbox: Vec::new(),
            leader_inbox: None,
            heard: Vec::with_capacity(MAX_VEHICLES),
            safety: m.r.safety.filter,
            speed_limit: m.r.speed_limit,
            filtered: FILTER_IDLE,
            times: None,
        };
        role.inbox = role
            .listens_to()
            .into_iter()
            .map(|i| LossyLink::new(link(i), loss.for_link(link(i))))
            .collect();
        if role.listens_to_leader() {
            role.leader_inbox = Some(LossyLink::new(link(0), loss.for_link(link(0))));
        }
        role
    }

    pub fn vehicle(&self) -> usize {
        self.vehicle
    }

    /// Sets the control period: the Euler step of the law's internal states (default the
    /// scenario's `dt`). The realtime mode runs the law at `1 / agent_rate` instead.
    pub fn with_control_period(mut self, dt: f64) -> Self {
        self.dt = dt;
        self
    }

    /// Times every call of the law and of the safety filter into `times`.
    pub fn time_with(&mut self, times: StepTimes) {
        self.times = Some(times);
    }

    /// Every sender this agent may ever hear, over all the scenario's graphs.
    pub fn listens_to(&self) -> Vec<usize> {
        let mut all: Vec<usize> = self
            .neighbourhoods
            .iter()
            .flat_map(|(n, _)| n.iter().map(|&(i, _)| i))
            .collect();
        all.sort_unstable();
        all.dedup();
        all
    }

    /// Whether the leader link may ever be in force for this agent.
    pub fn listens_to_leader(&self) -> bool {
        self.neighbourhoods.iter().any(|&(_, b)| b > 0.0)
    }

    /// What this agent publishes at tick `k`: a function of its own tick-`k` state.
    pub fn broadcast(&self, own: &State) -> Broadcast {
        self.agent.broadcast(own)
    }

    /// The senders whose tick-`k` broadcasts this agent needs under `topo`, ascending:
    /// the links in force at `k`. With a delayed link the broadcast goes into the
    /// link's delay line and is used `delay` ticks later; the caller does not see the
    /// difference.
    pub fn hears(&self, topo: &ActiveTopology) -> Vec<usize> {
        self.in_force(topo).map(|(i, _)| i).collect()
    }

    fn in_force<'a>(&'a self, topo: &'a ActiveTopology) -> impl Iterator<Item = (usize, f64)> + 'a {
        let j = self.vehicle;
        self.neighbourhoods[topo.graph as usize]
            .0
            .iter()
            .copied()
            .filter(move |&(i, _)| topo.link(j, i) && topo.is_alive(i))
    }

    /// How many samples the loss model dropped at this agent so far (leader included).
    pub fn dropped(&self) -> u64 {
        self.inbox.iter().map(LossyLink::dropped).sum::<u64>()
            + self.leader_inbox.as_ref().map_or(0, LossyLink::dropped)
    }

    /// The broadcast of `sender` this agent used at the last tick (`None`: the link was
    /// absent, or no sample had arrived on it yet). Sender 0 is not a broadcast: see
    /// [`AgentStep::leader_sample_used`].
    pub fn sample_used(&self, sender: usize) -> Option<Broadcast> {
        self.inbox
            .iter()
            .find(|l| l.link().sender == sender)
            .and_then(LossyLink::held)
    }

    /// The leader sample this agent used at the last tick, if it had the leader link.
    pub fn leader_sample_used(&self) -> Option<LeaderSample> {
        self.leader_inbox.as_ref().and_then(LossyLink::held)
    }

    /// How many samples of links in force were left out so far for being older than the
    /// link timeout, or missing (the realtime mode; never in lockstep, where every
    /// sample is of the tick it is used at).
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// What the safety filter did to the last command: [`FILTER_IDLE`] (also without
    /// `[safety]`), [`FILTER_ACTIVE`] or [`FILTER_STOPPED`].
    pub fn filtered(&self) -> u32 {
        self.filtered
    }

    /// Computes the command of tick `k` and advances the law's internal states by one
    /// control period. Returns the command and the law's recorded internal values
    /// as they were at `t_k`.
    ///
    /// Call with increasing ticks (every tick in lockstep; the ticks of the states it
    /// acts on when it runs slower than the plant): the loss model's drop decisions and
    /// delay lines are indexed by them. `neighbour(i)` gives `i`'s newest broadcast and
    /// the tick of the state it was computed from, and is asked only for the links in
    /// force ([`AgentStep::hears`]); `leader` is the leader's newest sample. A sample older
    /// than the link timeout ([`Freshness`]), or none at all, leaves its link out of this
    /// tick's sums, as a link not in force. A vehicle that is not alive in `topo` stops
    /// controlling: its law does not advance and the command is zero (the plant ignores
    /// it and applies `faults.on_disable`).
    ///
    /// With `[safety]` on, the law's command then goes through the collision-avoidance
    /// filter with `sensed`, the vehicles the own sensor sees at `k` ([`sense_for`]; the
    /// plant's to publish), held for one control period.
    #[allow(clippy::too_many_arguments)]
    pub fn command(
        &mut self,
        k: u64,
        own: &State,
        leader: Option<Stamped<&LeaderSample>>,
        topo: &ActiveTopology,
        neighbour: &dyn Fn(usize) -> Option<Stamped<Broadcast>>,
        sensed: &[Sensed],
    ) -> (Input, [f64; EXTRA_LEN]) {
        let j = self.vehicle;
        let mut extras = [0.0; EXTRA_LEN];
        for (slot, v) in extras.iter_mut().zip(self.agent.extra_values()) {
            *slot = v;
        }
        self.filtered = FILTER_IDLE;
        if !topo.is_alive(j) {
            return ([0.0; 2], extras);
        }
        let (in_force, b) = {
            let (n, b) = &self.neighbourhoods[topo.graph as usize];
            (n, *b)
        };
        let freshness = self.freshness;
        let mut stale = 0;
        let mut usable = |sample: Option<Stamped<Broadcast>>| {
            let fresh = sample.filter(|s| freshness.fresh(s.tick, k));
            stale += u64::from(fresh.is_none());
            fresh.map(|s| (s.tick, s.value))
        };
        // Every receiving end steps every tick (links not in force step with `None`),
        // so each delay line sees every tick this agent acts at.
        let mut heard = std::mem::take(&mut self.heard);
        heard.clear();
        let mut next = in_force.iter().peekable();
        for link in &mut self.inbox {
            let i = link.link().sender;
            while next.next_if(|&&(x, _)| x < i).is_some() {}
            let weight = next
                .next_if(|&&(x, _)| x == i)
                .map(|&(_, w)| w)
                .filter(|_| topo.link(j, i) && topo.is_alive(i));
            let sent = weight.and_then(|_| usable(neighbour(i)));
            if let (Some(values), Some(weight)) = (link.step(self.seed, k, sent), weight) {
                heard.push(Neighbour { weight, values });
            }
        }
        let leader_sample = match &mut self.leader_inbox {
            Some(link) => {
                let sent = if b > 0.0 && topo.link(j, 0) {
                    let fresh = leader.filter(|s| freshness.fresh(s.tick, k));
                    stale += u64::from(fresh.is_none());
                    fresh.map(|s| (s.tick, *s.value))
                } else {
                    None
                };
                link.step(self.seed, k, sent)
            }
            None => None,
        };
        self.stale += stale;
        let leader = leader_sample
            .as_ref()
            .map(|sample| LeaderLink { weight: b, sample });
        let times = self.times.as_ref();
        let inputs = Inputs {
            own,
            leader,
            neighbours: &heard,
            dt: self.dt,
        };
        let input = timed(times, || self.agent.step(&inputs), |_| Series::Law);
        self.heard = heard;
        let input = match &self.safety {
            Some(spec) => {
                let f = timed(
                    times,
                    || {
                        cohort_agents::safety::filter(
                            spec,
                            own,
                            input,
                            sensed,
                            self.dt,
                            self.speed_limit.as_ref(),
                        )
                    },
                    |f| {
                        if f.active {
                            Series::FilterActive
                        } else {
                            Series::FilterIdle
                        }
                    },
                );
                self.filtered = match (f.active, f.stopped) {
                    (_, true) => FILTER_STOPPED,
                    (true, false) => FILTER_ACTIVE,
                    (false, false) => FILTER_IDLE,
                };
                f.input
            }
            None => input,
        };
        (input, extras)
    }
}
