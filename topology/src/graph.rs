//! The weighted digraph over followers `1..=m` plus the leader `0`, its matrices
//! `L`, `B`, `H` (thesis Ch. 2), their eigenvalues, and reachability from the leader.

use std::collections::VecDeque;

use nalgebra::{Complex, DMatrix, Schur};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Edge, GraphError, GraphReport, MAX_VEHICLES, parse_edge};

/// A communication graph: `a[(j-1, i-1)] = a_ji` (follower `j` receives from `i`) and
/// `b[j-1] = b_j` (from the leader). docs/control-laws.md §1.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    m: usize,
    a: DMatrix<f64>,
    b: Vec<f64>,
}

impl Graph {
    /// Builds the graph of `m` followers from its edges.
    ///
    /// Errors: `m == 0`, `m > MAX_VEHICLES`, a vehicle outside `1..=m` (a sender may also
    /// be the leader `0`), a leader receiver, a self loop, a weight that is not positive
    /// and finite, and the same (receiver, sender) pair twice.
    pub fn from_edges(m: usize, edges: &[Edge]) -> Result<Graph, GraphError> {
        check_follower_count(m)?;
        let mut a = DMatrix::zeros(m, m);
        let mut b = vec![0.0; m];
        // Weights are positive, so a non-zero entry means "already listed".
        for edge in edges {
            let text = edge.to_string();
            edge.check(&text)?;
            for vehicle in [edge.receiver, edge.sender] {
                if vehicle > m {
                    return Err(GraphError::VehicleOutOfRange {
                        edge: text,
                        vehicle,
                        m,
                    });
                }
            }
            let slot = if edge.sender == 0 {
                &mut b[edge.receiver - 1]
            } else {
                &mut a[(edge.receiver - 1, edge.sender - 1)]
            };
            if *slot != 0.0 {
                return Err(GraphError::DuplicateEdge { edge: text });
            }
            *slot = edge.weight;
        }
        Ok(Graph { m, a, b })
    }

    /// Parses every edge with [`parse_edge`] and builds the graph with
    /// [`Graph::from_edges`]: `Graph::parse(3, &["1<-0", "2<-1", "3<-2:0.5"])`.
    pub fn parse<S: AsRef<str>>(m: usize, edges: &[S]) -> Result<Graph, GraphError> {
        let edges = edges
            .iter()
            .map(|e| parse_edge(e.as_ref()))
            .collect::<Result<Vec<_>, _>>()?;
        Graph::from_edges(m, &edges)
    }

    /// A random graph for tests and benchmarks: every link `j <- i` (`i` in `0..=m`,
    /// `i != j`) is present with probability `p`, weight 1. The same seed always gives
    /// the same graph (ChaCha8).
    pub fn random(m: usize, p: f64, seed: u64) -> Result<Graph, GraphError> {
        check_follower_count(m)?;
        let p = if p.is_nan() { 0.0 } else { p.clamp(0.0, 1.0) };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut a = DMatrix::zeros(m, m);
        let mut b = vec![0.0; m];
        for j in 0..m {
            if rng.random_bool(p) {
                b[j] = 1.0;
            }
            for i in 0..m {
                if i != j && rng.random_bool(p) {
                    a[(j, i)] = 1.0;
                }
            }
        }
        Ok(Graph { m, a, b })
    }

    /// The number of followers `m`.
    pub fn followers(&self) -> usize {
        self.m
    }

    /// `a_ji`, the weight with which `receiver` (`j`) receives from `sender` (`i`);
    /// `sender == 0` gives `b_j`. Zero when there is no such link, including for
    /// numbers outside the graph and for the leader as receiver.
    pub fn weight(&self, receiver: usize, sender: usize) -> f64 {
        if receiver == 0 || receiver > self.m || sender > self.m {
            0.0
        } else if sender == 0 {
            self.b[receiver - 1]
        } else {
            self.a[(receiver - 1, sender - 1)]
        }
    }

    /// `b_j`, the weight with which follower `j` receives from the leader.
    pub fn leader_weight(&self, j: usize) -> f64 {
        self.weight(j, 0)
    }

    /// The followers `j` receives from, as `(i, a_ji)` with `a_ji > 0`, `i` ascending;
    /// the leader is not included (see [`Graph::leader_weight`]).
    pub fn in_neighbours(&self, j: usize) -> Vec<(usize, f64)> {
        if j == 0 || j > self.m {
            return Vec::new();
        }
        (1..=self.m)
            .map(|i| (i, self.a[(j - 1, i - 1)]))
            .filter(|&(_, w)| w > 0.0)
            .collect()
    }

    /// All links, receiver ascending, then sender ascending (leader first). Building a
    /// graph from this list gives the same graph back.
    pub fn edges(&self) -> Vec<Edge> {
        let mut edges = Vec::new();
        for j in 1..=self.m {
            for i in 0..=self.m {
                let w = self.weight(j, i);
                if w > 0.0 {
                    edges.push(Edge::weighted(j, i, w));
                }
            }
        }
        edges
    }

    /// The adjacency matrix `A = [a_ji]` (row = receiver), m x m.
    pub fn adjacency(&self) -> DMatrix<f64> {
        self.a.clone()
    }

    /// `L = D - A`, `D = diag(sum_i a_ji)` (thesis Ch. 2, docs/control-laws.md §1).
    pub fn laplacian(&self) -> DMatrix<f64> {
        let mut l = -self.a.clone();
        for j in 0..self.m {
            l[(j, j)] = self.a.row(j).sum();
        }
        l
    }

    /// `B = diag(b_j)` (thesis Ch. 2).
    pub fn b_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&self.b))
    }

    /// `H = L + B` (thesis Ch. 2). Not symmetric for a directed graph.
    pub fn h(&self) -> DMatrix<f64> {
        self.laplacian() + self.b_matrix()
    }

    /// The eigenvalues of `H`, sorted by real part, then imaginary part.
    ///
    /// `H` is not symmetric in general, so this uses the real Schur decomposition and
    /// reads the eigenvalues off its 1x1 and 2x2 diagonal blocks. Every eigenvalue has
    /// positive real part iff the leader roots a spanning tree (docs/control-laws.md
    /// §1). Repeated eigenvalues of a defective `H` (a chain `1<-0, 2<-1, ...`)
    /// are only accurate to about `eps^(1/k)` for a Jordan block of size `k`, as with
    /// any eigen solver. If the QR iteration fails to converge, even after random
    /// orthogonal similarity transforms, the values are NaN (never seen in practice).
    pub fn eigenvalues_h(&self) -> Vec<Complex<f64>> {
        let mut eig = eigenvalues(&self.h());
        eig.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
        eig
    }

    /// The smallest real part of the eigenvalues of `H`: positive iff the leader roots
    /// a spanning tree; its size sets the convergence rate of every law.
    pub fn min_real_eigenvalue(&self) -> f64 {
        self.eigenvalues_h().first().map_or(f64::NAN, |z| z.re)
    }

    /// Whether every follower is reachable from the leader along `sender -> receiver`
    /// links, i.e. the leader is the root of a directed spanning tree (thesis Ch. 2).
    pub fn has_spanning_tree_from_leader(&self) -> bool {
        self.unreachable_from_leader().is_empty()
    }

    /// The followers no path from the leader reaches (breadth-first search from `0`
    /// along `sender -> receiver`), ascending.
    pub fn unreachable_from_leader(&self) -> Vec<usize> {
        let mut reached = vec![false; self.m + 1];
        reached[0] = true;
        let mut queue = VecDeque::from([0]);
        while let Some(sender) = queue.pop_front() {
            for (receiver, seen) in reached.iter_mut().enumerate().skip(1) {
                if !*seen && self.weight(receiver, sender) > 0.0 {
                    *seen = true;
                    queue.push_back(receiver);
                }
            }
        }
        (1..=self.m).filter(|&j| !reached[j]).collect()
    }

    /// The union of graphs over the same followers: a link is present if it is in any
    /// of them, with the largest of its weights. Used for the switching-graph
    /// condition of Thm 5.4 (docs/control-laws.md §9).
    pub fn union(graphs: &[&Graph]) -> Result<Graph, GraphError> {
        let (first, rest) = graphs.split_first().ok_or(GraphError::EmptyUnion)?;
        let mut union = (*first).clone();
        for g in rest {
            if g.m != union.m {
                return Err(GraphError::FollowerMismatch {
                    first: union.m,
                    other: g.m,
                });
            }
            union.a.zip_apply(&g.a, |x, y| *x = x.max(y));
            for (x, y) in union.b.iter_mut().zip(&g.b) {
                *x = x.max(*y);
            }
        }
        Ok(union)
    }

    /// Everything a user wants to know about the graph, for `cohort validate`.
    pub fn report(&self) -> GraphReport {
        let eigenvalues = self.eigenvalues_h();
        let unreachable = self.unreachable_from_leader();
        GraphReport {
            followers: self.m,
            edges: self.edges(),
            min_real_eig: eigenvalues.first().map_or(f64::NAN, |z| z.re),
            eigenvalues,
            spanning_tree: unreachable.is_empty(),
            unreachable,
        }
    }
}

fn check_follower_count(m: usize) -> Result<(), GraphError> {
    if m == 0 {
        Err(GraphError::NoFollowers)
    } else if m > MAX_VEHICLES {
        Err(GraphError::TooManyFollowers {
            m,
            max: MAX_VEHICLES,
        })
    } else {
        Ok(())
    }
}

/// General (non-symmetric) eigenvalues through the real Schur form.
///
/// nalgebra's QR iteration can stall on matrices with an exact cyclic structure, and its
/// own block reader returns NaN for a 2x2 block with real eigenvalues (nalgebra issues
/// #611, #655). So the iteration count is bounded, the blocks are read here, and on
/// failure the matrix is replaced by `Q^T M Q` for a random orthogonal `Q`, which has
/// the same eigenvalues and none of the exact structure.
fn eigenvalues(m: &DMatrix<f64>) -> Vec<Complex<f64>> {
    const MAX_ITER: usize = 100_000;
    const ATTEMPTS: u64 = 5;
    let n = m.nrows();
    let trace = m.trace();
    for attempt in 0..ATTEMPTS {
        let matrix = if attempt == 0 {
            m.clone()
        } else {
            let q = random_orthogonal(n, attempt);
            q.transpose() * m * &q
        };
        let Some(schur) = Schur::try_new(matrix, f64::EPSILON, MAX_ITER) else {
            continue;
        };
        let (_, t) = schur.unpack();
        let eig = quasi_triangular_eigenvalues(&t);
        // The sum of the eigenvalues is the trace; a large mismatch means the
        // decomposition went wrong.
        let sum: f64 = eig.iter().map(|z| z.re).sum();
        let scale = 1.0 + m.amax() * n as f64;
        if eig.iter().all(|z| z.re.is_finite() && z.im.is_finite())
            && (sum - trace).abs() <= 1e-8 * scale
        {
            return eig;
        }
    }
    vec![Complex::new(f64::NAN, f64::NAN); n]
}

/// Eigenvalues of a real quasi-upper-triangular matrix: 1x1 blocks are real
/// eigenvalues, each 2x2 block gives a pair from its characteristic quadratic.
fn quasi_triangular_eigenvalues(t: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let n = t.nrows();
    let mut out = Vec::with_capacity(n);
    let mut k = 0;
    while k < n {
        if k + 1 < n && t[(k + 1, k)] != 0.0 {
            let (a, b, c, d) = (t[(k, k)], t[(k, k + 1)], t[(k + 1, k)], t[(k + 1, k + 1)]);
            let half_trace = 0.5 * (a + d);
            let disc = 0.25 * (a - d) * (a - d) + b * c;
            if disc >= 0.0 {
                let r = disc.sqrt();
                out.push(Complex::new(half_trace - r, 0.0));
                out.push(Complex::new(half_trace + r, 0.0));
            } else {
                let r = (-disc).sqrt();
                out.push(Complex::new(half_trace, r));
                out.push(Complex::new(half_trace, -r));
            }
            k += 2;
        } else {
            out.push(Complex::new(t[(k, k)], 0.0));
            k += 1;
        }
    }
    out
}

/// The orthogonal factor of the QR decomposition of a seeded random matrix.
fn random_orthogonal(n: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let g = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    g.qr().q()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TREE: [&str; 6] = ["1<-0", "2<-1", "3<-1", "4<-3", "5<-4", "2<-5"];
    const RING: [&str; 6] = ["1<-0", "2<-1", "3<-2", "4<-3", "5<-4", "1<-5"];

    fn close(x: f64, y: f64, tol: f64) -> bool {
        (x - y).abs() <= tol
    }

    fn matrix(rows: &[[f64; 5]]) -> DMatrix<f64> {
        DMatrix::from_fn(5, 5, |r, c| rows[r][c])
    }

    #[test]
    fn matrices_of_the_sim1_graph() {
        let g = Graph::parse(5, &TREE).unwrap();
        let h = matrix(&[
            [1.0, 0.0, 0.0, 0.0, 0.0],
            [-1.0, 2.0, 0.0, 0.0, -1.0],
            [-1.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, -1.0, 1.0],
        ]);
        assert_eq!(g.h(), h);
        let b = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[
            1.0, 0.0, 0.0, 0.0, 0.0,
        ]));
        assert_eq!(g.b_matrix(), b);
        assert_eq!(g.laplacian(), &h - &b);
        // Rows of L sum to zero.
        for j in 0..5 {
            assert_eq!(g.laplacian().row(j).sum(), 0.0);
        }
    }

    #[test]
    fn eigenvalues_of_the_sim1_graph() {
        // Sending order 1, 3, 4, 5, 2 has no cycle, so H is triangular after a
        // permutation: its eigenvalues are its diagonal, 1, 1, 1, 1, 2. The value 1 is
        // defective (chain 1 -> 3 -> 4 -> 5), so it comes out to about eps^(1/4).
        let g = Graph::parse(5, &TREE).unwrap();
        let eig = g.eigenvalues_h();
        assert_eq!(eig.len(), 5);
        for z in &eig[..4] {
            assert!(close(z.re, 1.0, 1e-3) && close(z.im, 0.0, 1e-3), "{z}");
        }
        assert!(close(eig[4].re, 2.0, 1e-9) && eig[4].im.abs() < 1e-9);
        let sum: f64 = eig.iter().map(|z| z.re).sum();
        assert!(close(sum, 6.0, 1e-12));
        assert!(close(g.min_real_eigenvalue(), 1.0, 1e-3));
        assert!(g.has_spanning_tree_from_leader());
    }

    #[test]
    fn eigenvalues_of_the_directed_ring() {
        let g = Graph::parse(5, &RING).unwrap();
        assert_eq!(
            g.h(),
            matrix(&[
                [2.0, 0.0, 0.0, 0.0, -1.0],
                [-1.0, 1.0, 0.0, 0.0, 0.0],
                [0.0, -1.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, -1.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, -1.0, 1.0],
            ])
        );
        // det(H - l I) = (2 - l)(1 - l)^4 - 1; roots by Durand-Kerner.
        let expected = [
            Complex::new(0.143_325_116_145_497_14, 0.0),
            Complex::new(0.849_948_509_290_515_2, -0.897_460_326_373_393_7),
            Complex::new(0.849_948_509_290_515_2, 0.897_460_326_373_393_7),
            Complex::new(2.078_388_932_636_736, -0.496_939_665_147_452_6),
            Complex::new(2.078_388_932_636_736, 0.496_939_665_147_452_5),
        ];
        let eig = g.eigenvalues_h();
        for (z, e) in eig.iter().zip(&expected) {
            assert!((z - e).norm() < 1e-9, "{z} vs {e}");
            let l = *z;
            let p = (Complex::new(2.0, 0.0) - l) * (Complex::new(1.0, 0.0) - l).powi(4)
                - Complex::new(1.0, 0.0);
            assert!(p.norm() < 1e-9);
        }
        assert!(close(g.min_real_eigenvalue(), 0.143, 1e-3));
    }

    #[test]
    fn eigenvalues_of_small_and_symmetric_graphs() {
        let one = Graph::parse(1, &["1<-0:2.5"]).unwrap();
        assert_eq!(one.eigenvalues_h(), vec![Complex::new(2.5, 0.0)]);
        // Two followers, undirected link, leader to 1: H = [[2, -1], [-1, 1]], real
        // eigenvalues (3 -+ sqrt 5)/2 (the 2x2 case that trips nalgebra's reader).
        let two = Graph::parse(2, &["1<-0", "1<-2", "2<-1"]).unwrap();
        let eig = two.eigenvalues_h();
        assert!(close(eig[0].re, (3.0 - 5f64.sqrt()) / 2.0, 1e-12));
        assert!(close(eig[1].re, (3.0 + 5f64.sqrt()) / 2.0, 1e-12));
        assert!(eig.iter().all(|z| z.im == 0.0));
        // No leader link: H = L has the eigenvalue 0.
        let none = Graph::parse(3, &["2<-1", "3<-2", "1<-3"]).unwrap();
        assert!(none.min_real_eigenvalue().abs() < 1e-12);
    }

    #[test]
    fn eigenvalues_survive_a_matrix_that_stalls_plain_qr() {
        // nalgebra issue #611: this companion matrix makes the unbounded Schur
        // iteration loop forever. Its eigenvalues are the 11th roots of c.
        let c = 1.774_809_211_101_797_7;
        let mut m = DMatrix::zeros(11, 11);
        m[(0, 10)] = c;
        for k in 1..11 {
            m[(k, k - 1)] = 1.0;
        }
        let eig = eigenvalues(&m);
        let r = c.powf(1.0 / 11.0);
        for z in &eig {
            assert!((z.norm() - r).abs() < 1e-9, "{z}");
            assert!((z.powi(11) - Complex::new(c, 0.0)).norm() < 1e-8, "{z}");
        }
    }

    #[test]
    fn accessors() {
        let g = Graph::parse(5, &["1<-0", "2<-1:0.5", "2<-5", "2<-0:3", "4<-3"]).unwrap();
        assert_eq!(g.followers(), 5);
        assert_eq!(g.weight(2, 1), 0.5);
        assert_eq!(g.weight(2, 5), 1.0);
        assert_eq!(g.weight(1, 2), 0.0);
        assert_eq!(g.weight(0, 1), 0.0);
        assert_eq!(g.weight(9, 1), 0.0);
        assert_eq!(g.leader_weight(2), 3.0);
        assert_eq!(g.leader_weight(3), 0.0);
        assert_eq!(g.in_neighbours(2), vec![(1, 0.5), (5, 1.0)]);
        assert_eq!(g.in_neighbours(1), vec![]);
        assert_eq!(g.in_neighbours(0), vec![]);
        let edges = g.edges();
        let text: Vec<String> = edges.iter().map(|e| e.to_string()).collect();
        assert_eq!(text, ["1<-0", "2<-0:3", "2<-1:0.5", "2<-5", "4<-3"]);
        assert_eq!(Graph::from_edges(5, &edges).unwrap(), g);
        assert_eq!(g.adjacency()[(1, 0)], 0.5);
    }

    #[test]
    fn construction_errors() {
        let err = |m: usize, e: &[&str]| Graph::parse(m, e).unwrap_err();
        assert_eq!(err(0, &[]), GraphError::NoFollowers);
        assert_eq!(
            err(MAX_VEHICLES + 1, &[]),
            GraphError::TooManyFollowers { m: 65, max: 64 }
        );
        assert!(Graph::parse(MAX_VEHICLES, &["64<-0"]).is_ok());
        assert_eq!(
            err(3, &["4<-1"]).to_string(),
            "edge \"4<-1\": vehicle 4 does not exist; followers are 1..=3"
        );
        assert!(err(3, &["1<-7"]).to_string().contains("vehicle 7"));
        assert_eq!(
            err(3, &["2<-1", "2<-1:0.5"]).to_string(),
            "edge \"2<-1:0.5\" is listed twice"
        );
        assert!(matches!(
            err(3, &["1<-0", "1<-0"]),
            GraphError::DuplicateEdge { .. }
        ));
        // Edges built in code get the same checks as parsed ones.
        let bad = [Edge::weighted(2, 1, -1.0)];
        assert!(matches!(
            Graph::from_edges(3, &bad),
            Err(GraphError::BadWeight { .. })
        ));
        assert!(matches!(
            Graph::from_edges(3, &[Edge::new(2, 2)]),
            Err(GraphError::SelfLoop { .. })
        ));
        assert!(matches!(
            Graph::from_edges(3, &[Edge::new(0, 2)]),
            Err(GraphError::LeaderReceives { .. })
        ));
        assert!(matches!(
            err(3, &["2<-x"]),
            GraphError::NotAVehicleNumber { .. }
        ));
    }

    #[test]
    fn spanning_trees_of_the_switching_graphs() {
        let g1 = Graph::parse(4, &["1<-0", "2<-1", "4<-3"]).unwrap();
        let g2 = Graph::parse(4, &["1<-0", "3<-2", "4<-1"]).unwrap();
        assert!(!g1.has_spanning_tree_from_leader());
        assert_eq!(g1.unreachable_from_leader(), vec![3, 4]);
        assert!(!g2.has_spanning_tree_from_leader());
        assert_eq!(g2.unreachable_from_leader(), vec![2, 3]);
        let u = Graph::union(&[&g1, &g2]).unwrap();
        assert!(u.has_spanning_tree_from_leader());
        assert!(u.unreachable_from_leader().is_empty());
        assert!(u.min_real_eigenvalue() > 0.1);
        // Neither graph alone has all-positive eigenvalues.
        assert!(g1.min_real_eigenvalue().abs() < 1e-12);
        assert!(g2.min_real_eigenvalue().abs() < 1e-12);
        let r = Graph::parse(5, &RING).unwrap();
        assert!(r.has_spanning_tree_from_leader());
        // No leader link at all: nobody is reachable.
        let cut = Graph::parse(3, &["2<-1", "3<-2"]).unwrap();
        assert_eq!(cut.unreachable_from_leader(), vec![1, 2, 3]);
    }

    #[test]
    fn union_takes_the_largest_weight() {
        let g1 = Graph::parse(3, &["1<-0:0.5", "2<-1:2"]).unwrap();
        let g2 = Graph::parse(3, &["1<-0:1.5", "2<-1:1", "3<-2"]).unwrap();
        let u = Graph::union(&[&g1, &g2]).unwrap();
        assert_eq!(u.leader_weight(1), 1.5);
        assert_eq!(u.weight(2, 1), 2.0);
        assert_eq!(u.weight(3, 2), 1.0);
        assert_eq!(Graph::union(&[&g1]).unwrap(), g1);
        assert_eq!(Graph::union(&[]).unwrap_err(), GraphError::EmptyUnion);
        let g4 = Graph::parse(4, &["1<-0"]).unwrap();
        assert_eq!(
            Graph::union(&[&g1, &g4]).unwrap_err(),
            GraphError::FollowerMismatch { first: 3, other: 4 }
        );
    }

    #[test]
    fn spanning_tree_iff_eigenvalues_in_the_right_half_plane() {
        // H is a non-singular M-matrix exactly when the leader roots a spanning tree.
        let mut with = 0;
        let mut without = 0;
        for seed in 0..200 {
            let m = 1 + (seed as usize % 12);
            let g = Graph::random(m, 0.25, seed).unwrap();
            let min = g.min_real_eigenvalue();
            if g.has_spanning_tree_from_leader() {
                with += 1;
                assert!(min > 1e-6, "seed {seed}: {min}");
            } else {
                without += 1;
                assert!(min.abs() < 1e-6, "seed {seed}: {min}");
            }
            // The eigenvalues sum to the trace.
            let sum: f64 = g.eigenvalues_h().iter().map(|z| z.re).sum();
            assert!(close(sum, g.h().trace(), 1e-9));
        }
        assert!(with > 20 && without > 20, "{with} {without}");
    }

    #[test]
    fn report_collects_everything() {
        let g = Graph::parse(4, &["1<-0", "2<-1", "4<-3"]).unwrap();
        let r = g.report();
        assert_eq!(r.followers, 4);
        assert_eq!(r.edges.len(), 3);
        assert_eq!(r.eigenvalues.len(), 4);
        assert!(!r.spanning_tree);
        assert_eq!(r.unreachable, vec![3, 4]);
        assert!(r.min_real_eig.abs() < 1e-12);
    }
}
