//! Warm start of loopy belief propagation from a client's previous plan.
//!
//! A stack replans every 0.1 s, and consecutive snapshots of one client
//! are nearly the same problem: the same actors at the same node indices
//! get the same sampler seeds, so sample a of an actor now is the
//! trajectory of the same shape as sample a 0.1 s ago, from a start state
//! 0.1 s later. The previous plan's final messages are then a much better
//! first iterate than uniform ones. They only initialise the iteration:
//! LBP still runs until its residual is below the tolerance, so the answer
//! is the converged one (within the tolerance, as a cold start's is).
//!
//! A message is reused only when the request comes from the same client
//! id with the same K and sampler seed (a stack that reseeds every request
//! gets new sample sets, which the old messages do not describe), and both endpoints of its edge are the same agents
//! (by id) at the same node indices as in the stored plan; every other
//! message starts uniform. Non-finite stored values are never copied.

use crate::lbp::Edge;
use crate::sampler::AgentInit;

/// The messages of the last loopy LBP run, with what they were computed for.
#[derive(Debug, Default, Clone)]
pub struct WarmStart {
    /// Whether anything is stored.
    valid: bool,
    client_id: u64,
    k: usize,
    seed: u64,
    /// Agent id per node of the stored plan.
    ids: Vec<u32>,
    /// The stored plan's edges.
    edges: Vec<Edge>,
    /// `slot[i * nodes + j]`: index + 1 of edge (i, j) in `edges`, 0 if none.
    slot: Vec<u32>,
    /// Final log-messages, `2 · edges · k` (directed message d = 2e: i → j,
    /// 2e + 1: j → i).
    logm: Vec<f32>,
}

impl WarmStart {
    /// Storage for up to `nodes` nodes, `edges` edges and `k` samples, so
    /// that storing never allocates.
    pub fn with_capacity(nodes: usize, edges: usize, k: usize) -> WarmStart {
        WarmStart {
            valid: false,
            client_id: 0,
            k: 0,
            seed: 0,
            ids: Vec::with_capacity(nodes),
            edges: Vec::with_capacity(edges),
            slot: vec![0; nodes * nodes],
            logm: Vec::with_capacity(2 * edges * k),
        }
    }

    /// Forgets the stored messages.
    pub fn clear(&mut self) {
        self.valid = false;
    }

    /// Overwrites the messages in `logm` (already uniform) of every edge
    /// that matches the stored plan; returns how many directed messages
    /// were warm-started.
    pub fn seed(
        &self,
        client_id: u64,
        k: usize,
        seed: u64,
        inits: &[AgentInit],
        edges: &[Edge],
        logm: &mut [f32],
    ) -> usize {
        if !self.valid || self.client_id != client_id || self.k != k || self.seed != seed {
            return 0;
        }
        let nodes = self.ids.len();
        let same = |n: usize| n < nodes && inits.get(n).is_some_and(|a| a.id == self.ids[n]);
        let mut seeded = 0;
        for (e, edge) in edges.iter().enumerate() {
            if !(same(edge.i) && same(edge.j)) {
                continue;
            }
            let s = self.slot[edge.i * nodes + edge.j] as usize;
            if s == 0 {
                continue;
            }
            let prev = s - 1;
            for dir in 0..2 {
                let src = &self.logm[(2 * prev + dir) * k..(2 * prev + dir + 1) * k];
                if src.iter().all(|x| x.is_finite()) {
                    logm[(2 * e + dir) * k..(2 * e + dir + 1) * k].copy_from_slice(src);
                    seeded += 1;
                }
            }
        }
        seeded
    }

    /// Stores the final messages of a plan for the next request of the
    /// same client.
    pub fn store(
        &mut self,
        client_id: u64,
        k: usize,
        seed: u64,
        inits: &[AgentInit],
        edges: &[Edge],
        logm: &[f32],
    ) {
        // Clear the slots of the previous plan only (the table stays zero
        // elsewhere).
        let old_nodes = self.ids.len();
        for e in &self.edges {
            self.slot[e.i * old_nodes + e.j] = 0;
        }
        let nodes = inits.len();
        if self.slot.len() < nodes * nodes {
            self.slot.resize(nodes * nodes, 0);
        }
        self.ids.clear();
        self.ids.extend(inits.iter().map(|a| a.id));
        self.edges.clear();
        self.edges.extend_from_slice(edges);
        for (e, edge) in edges.iter().enumerate() {
            self.slot[edge.i * nodes + edge.j] = e as u32 + 1;
        }
        self.logm.clear();
        self.logm.extend_from_slice(&logm[..2 * edges.len() * k]);
        self.client_id = client_id;
        self.k = k;
        self.seed = seed;
        self.valid = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(id: u32) -> AgentInit {
        AgentInit {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            speed: 0.0,
            accel: 0.0,
            yaw_rate: 0.0,
            length: 4.5,
            width: 1.9,
            class: 0,
            id,
        }
    }

    #[test]
    fn only_matching_edges_of_the_same_client_are_seeded() {
        let k = 3;
        let inits = [agent(7), agent(1), agent(2)];
        let edges = [Edge { i: 0, j: 1 }, Edge { i: 1, j: 2 }];
        let stored: Vec<f32> = (0..2 * 2 * k).map(|x| -(x as f32)).collect();
        let mut w = WarmStart::with_capacity(8, 8, k);
        w.store(5, k, 9, &inits, &edges, &stored);

        // Same client, node 2 now another actor, a new edge (0, 2).
        let now = [agent(7), agent(1), agent(9)];
        let now_edges = [
            Edge { i: 0, j: 2 },
            Edge { i: 0, j: 1 },
            Edge { i: 1, j: 2 },
        ];
        let u = -(k as f32).ln();
        let mut logm = vec![u; 2 * now_edges.len() * k];
        assert_eq!(w.seed(5, k, 9, &now, &now_edges, &mut logm), 2);
        // Edge (0, 1) was stored as edge 0: its two messages are copied.
        assert_eq!(&logm[2 * k..4 * k], &stored[..2 * k]);
        // (0, 2) is new and (1, 2) has another actor at node 2: uniform.
        assert!(logm[..2 * k].iter().all(|&x| x == u));
        assert!(logm[4 * k..].iter().all(|&x| x == u));

        // Another client, K or seed: nothing.
        let mut fresh = vec![u; logm.len()];
        assert_eq!(w.seed(6, k, 9, &now, &now_edges, &mut fresh), 0);
        assert_eq!(w.seed(5, k + 1, 9, &now, &now_edges, &mut fresh), 0);
        assert_eq!(w.seed(5, k, 10, &now, &now_edges, &mut fresh), 0);
        w.clear();
        assert_eq!(w.seed(5, k, 9, &now, &now_edges, &mut fresh), 0);
        assert!(fresh.iter().all(|&x| x == u));
    }

    #[test]
    fn storing_again_forgets_the_old_edges_and_skips_non_finite_messages() {
        let k = 2;
        let inits = [agent(0), agent(1), agent(2)];
        let mut w = WarmStart::with_capacity(4, 4, k);
        w.store(1, k, 3, &inits, &[Edge { i: 0, j: 2 }], &[0.0; 4]);
        let mut bad = vec![-1.0f32; 4];
        bad[1] = f32::NAN;
        w.store(1, k, 3, &inits, &[Edge { i: 0, j: 1 }], &bad);
        let u = -(k as f32).ln();
        let mut logm = vec![u; 8];
        let edges = [Edge { i: 0, j: 2 }, Edge { i: 0, j: 1 }];
        // (0, 2) is no longer stored; of (0, 1) only the finite direction.
        assert_eq!(w.seed(1, k, 3, &inits, &edges, &mut logm), 1);
        assert!(logm[..4].iter().all(|&x| x == u));
        assert_eq!(&logm[4..6], &[u, u]);
        assert_eq!(&logm[6..8], &[-1.0, -1.0]);
    }
}
