//! The role step functions: one struct per process role, holding that role's mutable
//! state, with the one function its process loop calls each tick. The in-process engine
//! calls the same functions in the same order, so both engines compute the same bits.

use cohort_agents::{Agent, Broadcast, Inputs, LeaderLink, Neighbour};
use cohort_leader::LeaderSample;
use cohort_plant::{Input, State};
use cohort_topology::MAX_VEHICLES;

use crate::{Divergence, Model};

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
}

/// Something that happened at a tick, for `events.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub tick: u64,
    pub kind: &'static str,
    pub detail: String,
}

/// The physics plant: every vehicle's state, advanced by RK4 with the commands held.
#[derive(Debug, Clone)]
pub struct PlantRole {
    model: cohort_plant::Model,
    torque_limit: Option<cohort_plant::TorqueLimit>,
    dt: f64,
    tick: u64,
    states: Vec<State>,
    /// Scratch for the next states, so a divergent step leaves `states` untouched.
    next: Vec<State>,
    saturations: u64,
}

impl PlantRole {
    pub fn new(m: &Model) -> Self {
        PlantRole {
            model: m.r.model.clone(),
            torque_limit: m
                .r
                .torque_limit
                .map(|max_abs| cohort_plant::TorqueLimit { max_abs }),
            dt: m.r.dt,
            tick: 0,
            states: m.r.initial.clone(),
            next: m.r.initial.clone(),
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

    /// How many wheel commands the torque limit clipped so far.
    pub fn saturations(&self) -> u64 {
        self.saturations
    }

    /// Advances every vehicle from `t_k` to `t_{k+1}` (control-laws.md section 5: RK4,
    /// input held). A non-finite or runaway state is quarantined: the step is refused and
    /// the states stay at `t_k`.
    pub fn advance(&mut self, commands: &[Input]) -> Result<(), Divergence> {
        for (j, (x, u)) in self.states.iter().zip(commands).enumerate() {
            let u = match &self.torque_limit {
                Some(limit) => {
                    let (u, bit) = cohort_plant::saturate(u, limit);
                    self.saturations += u64::from(bit);
                    u
                }
                None => *u,
            };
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

/// The virtual leader: evaluated analytically at `t_k`, never integrated.
#[derive(Debug, Clone)]
pub struct LeaderRole {
    trajectory: cohort_leader::Trajectory,
    dt: f64,
}

impl LeaderRole {
    pub fn new(m: &Model) -> Self {
        LeaderRole {
            trajectory: m.r.trajectory.clone(),
            dt: m.r.dt,
        }
    }

    pub fn sample(&self, tick: u64) -> LeaderSample {
        self.trajectory.sample(tick as f64 * self.dt)
    }
}

/// The topology manager: the single authority over which links exist at each tick.
#[derive(Debug, Clone)]
pub struct TopologyRole {
    schedule: cohort_topology::Schedule,
    /// Per graph: its full link mask and leader mask.
    masks: Vec<([u64; MAX_VEHICLES], u64)>,
    spanning: Vec<bool>,
    names: Vec<String>,
    alive: u64,
    dt: f64,
    current: Option<ActiveTopology>,
}

impl TopologyRole {
    pub fn new(m: &Model) -> Self {
        let masks = m
            .r
            .graphs
            .iter()
            .map(|(_, g)| graph_masks(g))
            .collect();
        let spanning = m
            .r
            .graphs
            .iter()
            .map(|(_, g)| g.has_spanning_tree_from_leader())
            .collect();
        TopologyRole {
            schedule: m.r.schedule.clone(),
            masks,
            spanning,
            names: m.r.graphs.iter().map(|(n, _)| n.clone()).collect(),
            alive: all_alive(m.r.vehicles),
            dt: m.r.dt,
            current: None,
        }
    }

    /// The topology in force at tick `k`, and what changed since the previous call.
    pub fn at(&mut self, tick: u64) -> (ActiveTopology, Vec<Event>) {
        let t = tick as f64 * self.dt;
        let graph = self.schedule.graph_at(t);
        let (links, leader_links) = self.masks[graph];
        let mut events = Vec::new();
        let epoch = match self.current {
            Some(c) if c.graph == graph as u32 && c.links == links && c.leader_links == leader_links => {
                c.epoch
            }
            previous => {
                events.push(Event {
                    tick,
                    kind: "switch",
                    detail: format!(
                        "graph={} spanning_tree={}",
                        self.names[graph], self.spanning[graph]
                    ),
                });
                previous.map_or(0, |c| c.epoch + 1)
            }
        };
        let active = ActiveTopology {
            graph: graph as u32,
            epoch,
            links,
            leader_links,
            alive: self.alive,
        };
        self.current = Some(active);
        (active, events)
    }
}

fn all_alive(m: usize) -> u64 {
    if m >= 64 { u64::MAX } else { (1u64 << m) - 1 }
}

fn graph_masks(g: &cohort_topology::Graph) -> ([u64; MAX_VEHICLES], u64) {
    let mut links = [0u64; MAX_VEHICLES];
    let mut leader = 0u64;
    for e in g.edges() {
        if e.sender == 0 {
            leader |= 1 << (e.receiver - 1);
        } else {
            links[e.receiver - 1] |= 1 << (e.sender - 1);
        }
    }
    (links, leader)
}

/// One follower's controller: sees only its own sample, the leader's sample when it has
/// that link, and the broadcasts of the neighbours the topology lets it hear.
#[derive(Debug, Clone)]
pub struct AgentRole {
    vehicle: usize,
    agent: Agent,
    dt: f64,
    /// Per graph: `(i, a_ji)` in ascending `i`, and `b_j`.
    neighbourhoods: Vec<(Vec<(usize, f64)>, f64)>,
    /// Scratch: the neighbours heard this tick.
    heard: Vec<Neighbour>,
}

impl AgentRole {
    pub fn new(m: &Model, vehicle: usize) -> Self {
        let offset = m.r.offsets[vehicle - 1];
        AgentRole {
            vehicle,
            agent: Agent::new(&m.r.law, offset),
            dt: m.r.dt,
            neighbourhoods: m
                .r
                .graphs
                .iter()
                .map(|(_, g)| (g.in_neighbours(vehicle), g.leader_weight(vehicle)))
                .collect(),
            heard: Vec::with_capacity(MAX_VEHICLES),
        }
    }

    pub fn vehicle(&self) -> usize {
        self.vehicle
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

    /// The senders whose tick-`k` broadcasts this agent needs under `topo`, ascending.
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

    /// Computes this tick's command and advances the law's internal states by one
    /// control period. Returns the command and the law's recorded internal values
    /// as they were at `t_k`.
    pub fn command(
        &mut self,
        own: &State,
        leader: &LeaderSample,
        topo: &ActiveTopology,
        neighbour: &dyn Fn(usize) -> Broadcast,
    ) -> (Input, [f64; EXTRA_LEN]) {
        let j = self.vehicle;
        let mut extras = [0.0; EXTRA_LEN];
        for (slot, v) in extras.iter_mut().zip(self.agent.extra_values()) {
            *slot = v;
        }
        let b = self.neighbourhoods[topo.graph as usize].1;
        let leader = (b > 0.0 && topo.link(j, 0)).then_some(LeaderLink {
            weight: b,
            sample: leader,
        });
        let mut heard = std::mem::take(&mut self.heard);
        heard.clear();
        heard.extend(self.in_force(topo).map(|(i, weight)| Neighbour {
            weight,
            values: neighbour(i),
        }));
        let input = self.agent.step(&Inputs {
            own,
            leader,
            neighbours: &heard,
            dt: self.dt,
        });
        self.heard = heard;
        (input, extras)
    }
}
