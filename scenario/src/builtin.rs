//! The built-in scenarios of `docs/scenarios.md`, embedded from `scenarios/*.toml` so that
//! the binaries need no data directory. The files are the source of truth; a test
//! checks that the names and descriptions listed here match them.

/// One built-in scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Builtin {
    /// The name `cohort run <name>` accepts (also the file stem and the `name` key).
    pub name: &'static str,
    /// The thesis section and figures it reproduces.
    pub thesis: &'static str,
    /// One line: what it runs (the file's `description`).
    pub description: &'static str,
    /// The TOML text.
    pub toml: &'static str,
}

macro_rules! builtin {
    ($name:literal, $thesis:literal, $description:literal) => {
        Builtin {
            name: $name,
            thesis: $thesis,
            description: $description,
            toml: include_str!(concat!("../../scenarios/", $name, ".toml")),
        }
    };
}

static BUILTINS: &[Builtin] = &[
    builtin!(
        "ex3.1-first-order",
        "Ex. 3.1, Fig 3.2-3.3",
        "Sliding-mode consensus (3.8), 5 single integrators tracking s0 = sin t"
    ),
    builtin!(
        "ex3.2-double-integrator",
        "Ex. 3.2, Fig 3.5-3.8",
        "Consensus (3.20), 5 double integrators tracking (cos t, -sin t)"
    ),
    builtin!(
        "single-vehicle",
        "Thm 4.4",
        "Full-reference tracking law (Thm 4.4), 1 unicycle, circle leader"
    ),
    builtin!(
        "sim1-cascade",
        "Sim. I, Fig 4.4-4.9",
        "Cascade law (Thm 4.5-4.7), 5 unicycles, circle leader, tree with a cycle"
    ),
    builtin!(
        "sim1-cascade-ring",
        "Sim. I (variant)",
        "Cascade law (Thm 4.5-4.7), 5 unicycles, circle leader, directed ring"
    ),
    builtin!(
        "sim2-novel",
        "Sim. II, Fig 4.10-4.15",
        "Novel law (Thm 4.8-4.10), 5 unicycles, circle leader, tree with a cycle"
    ),
    builtin!(
        "sim2-car",
        "Sim. II (car-like, beyond the thesis)",
        "Look-ahead law, 5 car-like vehicles with steering lag and limits, circle leader"
    ),
    builtin!(
        "sim2-car-tight-steering",
        "Sim. II (car-like, beyond the thesis)",
        "Negative control: sim2-car with phi_max = 0.1 rad, turning radius 2.99 m > the 2 m circle"
    ),
    builtin!(
        "sim2-novel-64",
        "Sim. II (scaled to 64 vehicles)",
        "Novel law (Thm 4.8-4.10), 64 unicycles, circle leader, sim2-novel's graph in blocks of 5"
    ),
    builtin!(
        "sim3-exact",
        "Thm 5.1, Fig 5.1-5.6",
        "Cascade law + exact torque law (Thm 5.1), 4 dynamic unicycles, true parameters"
    ),
    builtin!(
        "sim3-robust",
        "Thm 5.2, Fig 5.7-5.12",
        "Cascade law + sliding-mode torque law (Thm 5.2), 4 dynamic unicycles, nominal parameters"
    ),
    builtin!(
        "sim3-adaptive",
        "Thm 5.3, Fig 5.13-5.18",
        "Novel law + adaptive torque law (Thm 5.3), 5 dynamic unicycles, estimated parameters"
    ),
    builtin!(
        "sim3-switching",
        "Thm 5.4, Fig 5.19-5.24",
        "Robust torque law on a switching graph (Thm 5.4): only the union has a spanning tree"
    ),
    builtin!(
        "sim3-switching-g1-only",
        "Thm 5.4 (negative control)",
        "Negative control: G1 of sim3-switching alone has no spanning tree, must not converge"
    ),
    builtin!(
        "faults-link-outage",
        "Sim. I + link outage",
        "Cascade law, Sim. I graph, the only leader link 1<-0 down for 3 s from t = 8 s"
    ),
    builtin!(
        "faults-vehicle-loss",
        "Sim. II + vehicle loss",
        "Novel law, Sim. II graph, vehicle 5 disabled (braking) at t = 8 s, the rest converge"
    ),
    builtin!(
        "faults-random-links",
        "Sim. I + random link failures",
        "Cascade law, 5 unicycles, seeded random link failures, 5% drops and 2-tick delay"
    ),
    builtin!(
        "sim2-novel-safe",
        "Beyond the thesis: Sim. II with collision avoidance",
        "Novel law with boundary layer, Sim. II, with the decentralised safety filter (D = 0.2 m)"
    ),
    builtin!(
        "crossing",
        "Beyond the thesis: collision avoidance",
        "Novel law, Sim. II formation starting mirrored through its centre, safety filter on"
    ),
    builtin!(
        "crossing-unsafe",
        "Beyond the thesis: negative control of crossing",
        "The same formation swap without the safety filter: vehicles collide"
    ),
    builtin!(
        "crossing-car",
        "Beyond the thesis: collision avoidance for cars",
        "Look-ahead law, sim2-car's cars starting mirrored through the formation centre, safety filter on"
    ),
    builtin!(
        "crossing-car-unsafe",
        "Beyond the thesis: negative control of crossing-car",
        "The same crossing of cars without the safety filter: cars collide"
    ),
];

/// Every built-in scenario, in the order of `docs/scenarios.md` (Ch. 3 to Ch. 5), then the
/// fault-injection scenarios (`faults-*`), then collision avoidance (`crossing*`).
pub fn builtins() -> &'static [Builtin] {
    BUILTINS
}

/// The built-in scenario called `name`, if any.
pub fn builtin(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}
