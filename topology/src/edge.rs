//! One directed link `receiver <- sender` with its weight, and its text form.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::GraphError;

/// A directed link: `receiver` receives from `sender` with weight `a_ji > 0`
/// (`b_j` when `sender == 0`, the leader). docs/control-laws.md §1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    pub receiver: usize,
    pub sender: usize,
    pub weight: f64,
}

impl Edge {
    /// An edge of weight 1, the thesis's default.
    pub fn new(receiver: usize, sender: usize) -> Edge {
        Edge {
            receiver,
            sender,
            weight: 1.0,
        }
    }

    /// An edge with an explicit weight.
    pub fn weighted(receiver: usize, sender: usize, weight: f64) -> Edge {
        Edge {
            receiver,
            sender,
            weight,
        }
    }

    /// The checks that do not need the follower count: no leader receiver, no self
    /// loop, a positive finite weight. `text` is what the user wrote, for the message.
    pub(crate) fn check(&self, text: &str) -> Result<(), GraphError> {
        if self.receiver == 0 {
            return Err(GraphError::LeaderReceives {
                edge: text.to_string(),
            });
        }
        if self.receiver == self.sender {
            return Err(GraphError::SelfLoop {
                edge: text.to_string(),
                vehicle: self.receiver,
            });
        }
        if !(self.weight.is_finite() && self.weight > 0.0) {
            return Err(GraphError::BadWeight {
                edge: text.to_string(),
                weight: self.weight,
            });
        }
        Ok(())
    }
}

/// `2<-1` for weight 1, `2<-1:0.5` otherwise; [`parse_edge`] reads it back.
impl fmt::Display for Edge {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.weight == 1.0 {
            write!(f, "{}<-{}", self.receiver, self.sender)
        } else {
            write!(f, "{}<-{}:{}", self.receiver, self.sender, self.weight)
        }
    }
}

impl FromStr for Edge {
    type Err = GraphError;

    fn from_str(s: &str) -> Result<Edge, GraphError> {
        parse_edge(s)
    }
}

/// Parses `"receiver <- sender"` with an optional `": weight"` (default 1), spaces
/// allowed anywhere between the parts: `"2<-1"`, `"2 <- 1"`, `"2<-1:0.5"`.
///
/// The follower count is not known here, so numbers are range-checked later by
/// [`crate::Graph::from_edges`]; this rejects a leader receiver, self loops and
/// non-positive or non-finite weights.
pub fn parse_edge(text: &str) -> Result<Edge, GraphError> {
    let trimmed = text.trim();
    let Some((receiver_text, rest)) = trimmed.split_once("<-") else {
        return Err(GraphError::MissingArrow {
            text: text.to_string(),
        });
    };
    let (sender_text, weight_text) = match rest.split_once(':') {
        Some((sender, weight)) => (sender, Some(weight)),
        None => (rest, None),
    };
    let receiver = parse_vehicle(text, "receiver", receiver_text)?;
    let sender = parse_vehicle(text, "sender", sender_text)?;
    let weight = match weight_text {
        None => 1.0,
        Some(w) => {
            let w = w.trim();
            w.parse::<f64>().map_err(|_| GraphError::NotAWeight {
                text: text.to_string(),
                value: w.to_string(),
            })?
        }
    };
    let edge = Edge {
        receiver,
        sender,
        weight,
    };
    edge.check(text)?;
    Ok(edge)
}

fn parse_vehicle(text: &str, role: &'static str, part: &str) -> Result<usize, GraphError> {
    let part = part.trim();
    if part.is_empty() {
        return Err(GraphError::MissingNumber {
            text: text.to_string(),
            role,
        });
    }
    // Only plain digits: `usize::from_str` would also take "+1".
    if !part.bytes().all(|c| c.is_ascii_digit()) {
        return Err(GraphError::NotAVehicleNumber {
            text: text.to_string(),
            role,
            value: part.to_string(),
        });
    }
    part.parse::<usize>()
        .map_err(|_| GraphError::NotAVehicleNumber {
            text: text.to_string(),
            role,
            value: part.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_plain_spaced_and_weighted_edges() {
        assert_eq!(parse_edge("2<-1").unwrap(), Edge::new(2, 1));
        assert_eq!(parse_edge("  2 <- 1 ").unwrap(), Edge::new(2, 1));
        assert_eq!(parse_edge("1<-0").unwrap(), Edge::new(1, 0));
        assert_eq!(parse_edge("2<-1:0.5").unwrap(), Edge::weighted(2, 1, 0.5));
        assert_eq!(
            parse_edge("12 <- 3 : 2.5").unwrap(),
            Edge::weighted(12, 3, 2.5)
        );
        assert_eq!("3<-2".parse::<Edge>().unwrap(), Edge::new(3, 2));
    }

    #[test]
    fn display_round_trips() {
        for e in [
            Edge::new(2, 1),
            Edge::weighted(4, 0, 0.25),
            Edge::weighted(5, 3, 3.0),
        ] {
            assert_eq!(parse_edge(&e.to_string()).unwrap(), e);
        }
        assert_eq!(Edge::new(2, 1).to_string(), "2<-1");
        assert_eq!(Edge::weighted(2, 1, 0.5).to_string(), "2<-1:0.5");
    }

    #[test]
    fn rejects_bad_edges_with_a_message_naming_the_problem() {
        let msg = |s: &str| parse_edge(s).unwrap_err().to_string();
        assert_eq!(
            msg("2<-x"),
            "edge \"2<-x\": sender \"x\" is not a vehicle number"
        );
        assert_eq!(
            msg("y<-1"),
            "edge \"y<-1\": receiver \"y\" is not a vehicle number"
        );
        assert_eq!(
            msg("-1<-2"),
            "edge \"-1<-2\": receiver \"-1\" is not a vehicle number"
        );
        assert_eq!(msg("<-1"), "edge \"<-1\": the receiver number is missing");
        assert_eq!(msg("2<-"), "edge \"2<-\": the sender number is missing");
        assert!(msg("2-1").contains("expected \"receiver <- sender\""));
        assert!(msg("").contains("expected"));
        assert!(msg("3<-3").contains("vehicle 3 cannot receive from itself"));
        assert!(msg("0<-1").contains("leader (0) cannot be a receiver"));
        assert!(msg("2<-1:abc").contains("weight \"abc\" is not a number"));
        assert!(msg("2<-1:").contains("weight \"\" is not a number"));
        assert!(msg("2<-1:0").contains("weight 0 must be positive"));
        assert!(msg("2<-1:-1").contains("weight -1 must be positive"));
        assert!(msg("2<-1:inf").contains("must be positive and finite"));
        assert!(msg("2<-1:NaN").contains("must be positive and finite"));
        assert!(msg("2<-1<-0").contains("sender \"1<-0\" is not a vehicle number"));
        assert!(msg("+2<-1").contains("receiver \"+2\""));
        assert!(
            msg("99999999999999999999999<-1")
                .contains("\"99999999999999999999999\" is not a vehicle number")
        );
    }
}
