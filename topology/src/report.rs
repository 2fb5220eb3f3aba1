//! A summary of one graph (edges, eigenvalues of `H`, spanning tree) for validation
//! output.

use std::fmt;

use nalgebra::Complex;

use crate::Edge;

/// What [`crate::Graph::report`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphReport {
    pub followers: usize,
    pub edges: Vec<Edge>,
    /// Eigenvalues of `H = L + B`, sorted by real part.
    pub eigenvalues: Vec<Complex<f64>>,
    /// The smallest real part of `eigenvalues` (positive iff `spanning_tree`).
    pub min_real_eig: f64,
    /// Whether the leader roots a directed spanning tree.
    pub spanning_tree: bool,
    /// Followers the leader does not reach, ascending.
    pub unreachable: Vec<usize>,
}

impl GraphReport {
    /// The eigenvalues as `[re, im]` pairs, for JSON or CSV output.
    pub fn eigenvalue_pairs(&self) -> Vec<[f64; 2]> {
        self.eigenvalues.iter().map(|z| [z.re, z.im]).collect()
    }
}

/// Several lines: followers and edges, the eigenvalues, the spanning-tree verdict.
impl fmt::Display for GraphReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let edges: Vec<String> = self.edges.iter().map(Edge::to_string).collect();
        writeln!(
            f,
            "{} followers, edges: {}",
            self.followers,
            edges.join(", ")
        )?;
        let eig: Vec<String> = self
            .eigenvalues
            .iter()
            .map(|z| {
                if z.im == 0.0 {
                    format!("{:.4}", z.re)
                } else {
                    format!("{:.4}{:+.4}i", z.re, z.im)
                }
            })
            .collect();
        writeln!(f, "eig(H): {}", eig.join(", "))?;
        writeln!(f, "min Re eig(H): {:.4}", self.min_real_eig)?;
        if self.spanning_tree {
            write!(f, "spanning tree rooted at the leader: yes")
        } else {
            let ids: Vec<String> = self.unreachable.iter().map(usize::to_string).collect();
            write!(
                f,
                "spanning tree rooted at the leader: no (unreachable: {})",
                ids.join(", ")
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::Graph;

    #[test]
    fn display_names_unreachable_followers() {
        let g = Graph::parse(4, &["1<-0", "2<-1", "4<-3"]).unwrap();
        let text = g.report().to_string();
        assert!(
            text.contains("4 followers, edges: 1<-0, 2<-1, 4<-3"),
            "{text}"
        );
        assert!(text.contains("no (unreachable: 3, 4)"), "{text}");
        let ring = Graph::parse(2, &["1<-0", "2<-1", "1<-2"]).unwrap();
        let text = ring.report().to_string();
        assert!(text.ends_with("yes"), "{text}");
        assert_eq!(ring.report().eigenvalue_pairs().len(), 2);
    }
}
