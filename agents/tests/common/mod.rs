//! Closed-loop test harness: `m` followers with their laws and plants, stepped exactly
//! as docs/control-laws.md §10 prescribes (at tick k every agent broadcasts from its
//! tick-k state, then each computes its command from the tick-k broadcasts, then RK4
//! advances every plant with the input held), plus the scenarios of docs/scenarios.md.

#![allow(dead_code)]

use std::f64::consts::PI;

use cohort_agents::{Agent, Broadcast, Inputs, LawSpec, LeaderLink, Neighbour};
use cohort_leader::LeaderSample;
use cohort_plant::{DynamicParams, Input, Model, State, rk4_step};

pub const DT: f64 = 1e-3;

/// Start poses of followers 1..5 (docs/scenarios.md).
pub const POSES: [[f64; 3]; 5] = [
    [1.0, -3.0, 0.0],
    [-1.5, -1.0, 0.5],
    [0.5, 1.0, -0.5],
    [-2.0, -3.0, 1.0],
    [2.5, 0.0, 0.3],
];

/// Sim I/II graph `1<-0, 2<-1, 3<-1, 4<-3, 5<-4, 2<-5`, as (receiver, sender).
pub const SIM1_EDGES: [(usize, usize); 6] = [(1, 0), (2, 1), (3, 1), (4, 3), (5, 4), (2, 5)];
/// Ex 3.1/3.2 graph `1<-0, 2<-1, 3<-1, 4<-2, 5<-3`.
pub const EX3_EDGES: [(usize, usize); 5] = [(1, 0), (2, 1), (3, 1), (4, 2), (5, 3)];
/// Sim III graph `1<-0, 2<-1, 3<-2, 4<-3, 4<-1`.
pub const SIM3_EDGES: [(usize, usize); 5] = [(1, 0), (2, 1), (3, 2), (4, 3), (4, 1)];

/// The true dynamic vehicle of docs/scenarios.md.
pub const TRUTH: DynamicParams = DynamicParams {
    m: 1.0,
    inertia: 1.0,
    r1: 0.1,
    r2: 0.1,
    b: 0.25,
};

/// What controllers that do not know the truth believe.
pub const NOMINAL: DynamicParams = DynamicParams {
    m: 0.8,
    inertia: 0.8,
    ..TRUTH
};

/// `polygon(n, r, phase)`: offsets `r (cos(phase + 2 pi k/n), sin(phase + 2 pi k/n))`.
pub fn polygon(n: usize, r: f64, phase: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let a = phase + 2.0 * PI * k as f64 / n as f64;
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

/// Circle leader `(2 sin 0.5t, -2 cos 0.5t, 0.5t)`, `v0 = 1`, `w0 = 0.5`.
pub fn circle(t: f64) -> LeaderSample {
    LeaderSample {
        t,
        pose: [2.0 * (0.5 * t).sin(), -2.0 * (0.5 * t).cos(), 0.5 * t],
        vel: [1.0, 0.5],
        acc: [0.0, 0.0],
    }
}

/// A scalar leader sample `(s0, ds0, dds0)`.
pub fn scalar(t: f64, s0: f64, ds0: f64, dds0: f64) -> LeaderSample {
    LeaderSample {
        t,
        pose: [s0, 0.0, 0.0],
        vel: [ds0, 0.0],
        acc: [dds0, 0.0],
    }
}

/// A closed loop under test.
pub struct Sim {
    pub model: Model,
    pub agents: Vec<Agent>,
    pub states: Vec<State>,
    pub offsets: Vec<[f64; 2]>,
    /// `(receiver, sender)`, weight 1.
    pub edges: Vec<(usize, usize)>,
    pub leader: Box<dyn Fn(f64) -> LeaderSample>,
    pub dt: f64,
    pub k: usize,
    /// Inputs applied at the last tick.
    pub last_inputs: Vec<Input>,
}

impl Sim {
    pub fn new(
        model: Model,
        spec: &LawSpec,
        edges: &[(usize, usize)],
        offsets: Vec<[f64; 2]>,
        states: Vec<State>,
        leader: impl Fn(f64) -> LeaderSample + 'static,
    ) -> Sim {
        assert_eq!(offsets.len(), states.len());
        Sim {
            model,
            agents: offsets.iter().map(|&o| Agent::new(spec, o)).collect(),
            states,
            offsets,
            edges: edges.to_vec(),
            leader: Box::new(leader),
            dt: DT,
            k: 0,
            last_inputs: Vec::new(),
        }
    }

    /// A vehicle scenario: followers start at `POSES[..n]` at rest.
    pub fn vehicles(
        model: Model,
        spec: &LawSpec,
        edges: &[(usize, usize)],
        offsets: Vec<[f64; 2]>,
    ) -> Sim {
        let states = POSES[..offsets.len()]
            .iter()
            .map(|p| [p[0], p[1], p[2], 0.0, 0.0])
            .collect();
        Sim::new(model, spec, edges, offsets, states, circle)
    }

    pub fn t(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// One control tick, section 5.
    pub fn tick(&mut self) {
        let sample = (self.leader)(self.t());
        let broadcasts: Vec<Broadcast> = self
            .agents
            .iter()
            .zip(&self.states)
            .map(|(a, s)| a.broadcast(s))
            .collect();
        let mut inputs = Vec::with_capacity(self.agents.len());
        for (j, agent) in self.agents.iter_mut().enumerate() {
            let me = j + 1;
            let mut senders: Vec<usize> = self
                .edges
                .iter()
                .filter(|&&(r, s)| r == me && s != 0)
                .map(|&(_, s)| s)
                .collect();
            senders.sort_unstable();
            let neighbours: Vec<Neighbour> = senders
                .iter()
                .map(|&i| Neighbour {
                    weight: 1.0,
                    values: broadcasts[i - 1],
                })
                .collect();
            let leader = self.edges.contains(&(me, 0)).then_some(LeaderLink {
                weight: 1.0,
                sample: &sample,
            });
            inputs.push(agent.step(&Inputs {
                own: &self.states[j],
                leader,
                neighbours: &neighbours,
                dt: self.dt,
            }));
        }
        for (x, u) in self.states.iter_mut().zip(&inputs) {
            *x = rk4_step(&self.model, x, u, self.dt);
        }
        self.last_inputs = inputs;
        self.k += 1;
    }

    /// Run until `t_end`, calling `observe` on every state from now to `t_end`
    /// (inclusive).
    pub fn run(&mut self, t_end: f64, mut observe: impl FnMut(&Sim)) {
        let steps = (t_end / self.dt).round() as usize;
        observe(self);
        while self.k < steps {
            self.tick();
            observe(self);
        }
    }

    /// Max over followers of the formation position error `|(x - px, y - py) - (x0, y0)|`.
    pub fn position_error(&self) -> f64 {
        let l = (self.leader)(self.t());
        self.states
            .iter()
            .zip(&self.offsets)
            .map(|(x, o)| (x[0] - o[0] - l.pose[0]).hypot(x[1] - o[1] - l.pose[1]))
            .fold(0.0, f64::max)
    }

    /// Max over followers of `|th - th0|` (nothing is wrapped).
    pub fn heading_error(&self) -> f64 {
        let l = (self.leader)(self.t());
        self.states
            .iter()
            .map(|x| (x[2] - l.pose[2]).abs())
            .fold(0.0, f64::max)
    }

    /// Max over agents of `|s - s0|` (scalar laws).
    pub fn scalar_error(&self) -> f64 {
        let l = (self.leader)(self.t());
        self.states
            .iter()
            .map(|x| (x[0] - l.pose[0]).abs())
            .fold(0.0, f64::max)
    }

    /// True when every state is finite and moderate.
    pub fn bounded(&self, limit: f64) -> bool {
        self.states
            .iter()
            .all(|x| x.iter().all(|v| v.is_finite() && v.abs() < limit))
    }

    /// Max error over `[t_from, t_end]` of `error`.
    pub fn max_error_from(&mut self, t_from: f64, t_end: f64, error: impl Fn(&Sim) -> f64) -> f64 {
        let mut worst: f64 = 0.0;
        self.run(t_end, |s| {
            if s.t() >= t_from - 1e-12 {
                let e = error(s);
                // NaN must fail the bound, not vanish in max.
                worst = if e.is_nan() {
                    f64::INFINITY
                } else {
                    worst.max(e)
                };
            }
        });
        worst
    }
}
