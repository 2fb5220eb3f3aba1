//! The error type of edge parsing and graph construction.

use thiserror::Error;

/// Why an edge could not be parsed or a graph could not be built.
///
/// Every message names the offending edge as written (or as `receiver<-sender`), so a
/// scenario author can find it in the file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GraphError {
    /// The text has no `<-` between receiver and sender.
    #[error(
        "edge \"{text}\": expected \"receiver <- sender\" (for example \"2<-1\" or \"2<-1:0.5\")"
    )]
    MissingArrow { text: String },
    /// The receiver or the sender is empty.
    #[error("edge \"{text}\": the {role} number is missing")]
    MissingNumber { text: String, role: &'static str },
    /// The receiver or the sender is not a non-negative integer.
    #[error("edge \"{text}\": {role} \"{value}\" is not a vehicle number")]
    NotAVehicleNumber {
        text: String,
        role: &'static str,
        value: String,
    },
    /// The text after `:` is not a number.
    #[error("edge \"{text}\": weight \"{value}\" is not a number")]
    NotAWeight { text: String, value: String },
    /// The weight is zero, negative, infinite or NaN.
    #[error("edge \"{edge}\": weight {weight} must be positive and finite")]
    BadWeight { edge: String, weight: f64 },
    /// An edge `0 <- i`: the virtual leader listens to nobody.
    #[error(
        "edge \"{edge}\": the leader (0) cannot be a receiver; edges are written receiver <- sender"
    )]
    LeaderReceives { edge: String },
    /// An edge `j <- j` (the thesis has `a_jj = 0`).
    #[error("edge \"{edge}\": vehicle {vehicle} cannot receive from itself")]
    SelfLoop { edge: String, vehicle: usize },
    /// `m == 0`.
    #[error("a graph needs at least one follower")]
    NoFollowers,
    /// `m > MAX_VEHICLES`.
    #[error("{m} followers is more than the maximum of {max}")]
    TooManyFollowers { m: usize, max: usize },
    /// A vehicle number outside `1..=m` (or `0..=m` for a sender).
    #[error("edge \"{edge}\": vehicle {vehicle} does not exist; followers are 1..={m}")]
    VehicleOutOfRange {
        edge: String,
        vehicle: usize,
        m: usize,
    },
    /// The same (receiver, sender) pair appears twice, whatever the weights.
    #[error("edge \"{edge}\" is listed twice")]
    DuplicateEdge { edge: String },
    /// [`crate::Graph::union`] of an empty list.
    #[error("the union of no graphs is undefined")]
    EmptyUnion,
    /// [`crate::Graph::union`] of graphs over different follower sets.
    #[error("cannot take the union of a graph with {first} followers and one with {other}")]
    FollowerMismatch { first: usize, other: usize },
}
