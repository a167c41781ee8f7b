//! Planning objectives over the ego candidates: reactive (the paper's),
//! non-reactive and interpolated (conditioning on the k nearest ego
//! samples). Sums run over the actors with a kept ego edge.

/// Per ego candidate: the terms of the objective (each len K).
#[derive(Debug, Default, Clone)]
pub struct ObjectiveTerms {
    /// U_0(a).
    pub unary: Vec<f32>,
    /// w_goal · G(a).
    pub goal: Vec<f32>,
    /// λ_b term.
    pub interaction: Vec<f32>,
    /// λ_c term.
    pub actor: Vec<f32>,
    /// Sum.
    pub total: Vec<f32>,
    /// Whether the candidate is vetoed: its box touches a drivable-area
    /// boundary (with the road veto) or it breaks a rule of the safety
    /// envelope (`crate::safety`).
    pub vetoed: Vec<bool>,
}

impl ObjectiveTerms {
    /// Storage for K candidates.
    pub fn with_capacity(k: usize) -> ObjectiveTerms {
        ObjectiveTerms {
            unary: Vec::with_capacity(k),
            goal: Vec::with_capacity(k),
            interaction: Vec::with_capacity(k),
            actor: Vec::with_capacity(k),
            total: Vec::with_capacity(k),
            vetoed: Vec::with_capacity(k),
        }
    }

    /// Starts a new evaluation with the ego's own terms. `vetoed`: per
    /// candidate, whether it is vetoed (see [`ObjectiveTerms::finish`]);
    /// empty for no veto.
    pub fn reset(&mut self, unary: &[f32], goal: &[f32], w_goal: f32, vetoed: &[bool]) {
        self.unary.clear();
        self.unary.extend_from_slice(unary);
        self.goal.clear();
        self.goal.extend(goal.iter().map(|g| w_goal * g));
        let k = unary.len();
        self.interaction.clear();
        self.interaction.resize(k, 0.0);
        self.actor.clear();
        self.actor.resize(k, 0.0);
        self.total.clear();
        self.total.resize(k, 0.0);
        self.vetoed.clear();
        self.vetoed.resize(k, false);
        if vetoed.len() == k {
            self.vetoed.copy_from_slice(vetoed);
        }
    }

    /// Adds the non-reactive term of one ego edge to every candidate
    /// ([`TermRows::add_nonreactive`]).
    pub fn add_nonreactive(&mut self, belief: &[f32], energy: &[f32], lambda_b: f32) {
        self.all_rows().add_nonreactive(belief, energy, lambda_b);
    }

    /// The λ terms of every candidate, to add edges to.
    pub fn all_rows(&mut self) -> TermRows<'_> {
        TermRows {
            first: 0,
            interaction: &mut self.interaction,
            actor: &mut self.actor,
        }
    }

    /// Sums the terms and returns the argmin (ties to the lower index)
    /// under the veto: the argmin over the candidates not `vetoed` when
    /// there is one, else over all.
    pub fn finish(&mut self) -> usize {
        let mut best = 0;
        for a in 0..self.unary.len() {
            self.total[a] = self.unary[a] + self.goal[a] + self.interaction[a] + self.actor[a];
            // (vetoed, total) in lexicographic order.
            let better = match (self.vetoed[a], self.vetoed[best]) {
                (false, true) => true,
                (true, false) => false,
                _ => self.total[a] < self.total[best],
            };
            if better {
                best = a;
            }
        }
        best
    }
}

/// The λ_b and λ_c terms of candidates `first..first + interaction.len()`
/// of an [`ObjectiveTerms`]: each candidate's sums over the edges are the
/// same operations in the same order whichever rows a thread holds.
#[derive(Debug)]
pub struct TermRows<'a> {
    /// The first candidate of these rows.
    pub first: usize,
    /// λ_b term of the rows.
    pub interaction: &'a mut [f32],
    /// λ_c term of the rows.
    pub actor: &'a mut [f32],
}

impl TermRows<'_> {
    fn candidates(&self) -> std::ops::Range<usize> {
        self.first..self.first + self.interaction.len()
    }

    /// Adds the reactive terms of one ego edge (p(b|a), E_0i and U_i in
    /// `edge`), weighted by (λ_b, λ_c). With yield
    /// doubt ε = `doubts.yield_doubt` > 0 the interaction is expected under
    /// `(1 − ε)·p(b|a) + ε·belief_i(b)` (see `ObjectiveParams::yield_doubt`).
    /// With `doubts.speedup = (δ, cavity)` (see [`speedup_doubt`]), the share
    /// δ(b) of p(b|a) on each response b is moved to the actor's cavity
    /// distribution before that mixing: the interaction is expected under
    /// `(1 − ε)·[p(b|a)(1 − δ(b)) + m_a·cavity(b)] + ε·belief_i(b)` with
    /// `m_a = Σ_b p(b|a) δ(b)`.
    /// With `doubts.cavity` (see [`CavityDoubt`]) the share η_a of the
    /// expected interaction (after the speed-up doubt, before the ε mixing)
    /// is taken under the actor's cavity distribution instead: with
    /// probability η_a the actor ignores candidate a.
    pub fn add_reactive(
        &mut self,
        edge: &EgoEdge<'_>,
        belief_i: &[f32],
        doubts: ResponseDoubts<'_>,
        (lambda_b, lambda_c): (f32, f32),
    ) {
        let (cond, energy, unary_i) = (edge.cond, edge.energy, edge.unary_i);
        let ResponseDoubts {
            yield_doubt: doubt,
            speedup,
            cavity: cavity_doubt,
        } = doubts;
        let k = unary_i.len();
        for (r, a) in self.candidates().enumerate() {
            let e = &energy[a * k..(a + 1) * k];
            let p = &cond[a * k..(a + 1) * k];
            let mut ie = 0.0;
            let mut iu = 0.0;
            for b in 0..k {
                ie += p[b] * e[b];
                iu += p[b] * unary_i[b];
            }
            if let Some((delta, cav)) = speedup {
                let mut moved = 0.0;
                let mut mass = 0.0;
                let mut ce = 0.0;
                for b in 0..k {
                    moved += p[b] * delta[b] * e[b];
                    mass += p[b] * delta[b];
                    ce += cav[b] * e[b];
                }
                ie += mass * ce - moved;
            }
            if let Some(d) = cavity_doubt {
                let eta = d.share;
                if eta > 0.0 {
                    let ce: f32 = d.cavity.iter().zip(e).map(|(q, x)| q * x).sum();
                    ie = (1.0 - eta) * ie + eta * ce;
                }
            }
            if doubt > 0.0 {
                let ne: f32 = belief_i.iter().zip(e).map(|(q, x)| q * x).sum();
                ie = (1.0 - doubt) * ie + doubt * ne;
            }
            self.interaction[r] += lambda_b * ie;
            self.actor[r] += lambda_c * iu;
        }
    }

    /// Adds the non-reactive term of one ego edge: `belief` is b_i.
    pub fn add_nonreactive(&mut self, belief: &[f32], energy: &[f32], lambda_b: f32) {
        let k = belief.len();
        for (r, a) in self.candidates().enumerate() {
            let e = &energy[a * k..(a + 1) * k];
            let ie: f32 = belief.iter().zip(e).map(|(p, x)| p * x).sum();
            self.interaction[r] += lambda_b * ie;
        }
    }

    /// Adds the interpolated terms of one ego edge: for candidate a,
    /// p(b | S_a) = Σ_{a'∈S_a} w_a(a') p(b|a'), with `sets` (K×k indices)
    /// and `weights` (K×k, each row summing to 1), weighted by (λ_b, λ_c).
    pub fn add_interpolated(
        &mut self,
        edge: &EgoEdge<'_>,
        (sets, weights): (&[u16], &[f32]),
        kc: usize,
        (lambda_b, lambda_c): (f32, f32),
    ) {
        let (cond, energy, unary_i) = (edge.cond, edge.energy, edge.unary_i);
        let k = unary_i.len();
        for (r, a) in self.candidates().enumerate() {
            let e = &energy[a * k..(a + 1) * k];
            let mut ie = 0.0;
            let mut iu = 0.0;
            for s in 0..kc {
                let ap = sets[a * kc + s] as usize;
                let w = weights[a * kc + s];
                if w == 0.0 {
                    continue;
                }
                let p = &cond[ap * k..(ap + 1) * k];
                let mut pe = 0.0;
                let mut pu = 0.0;
                for b in 0..k {
                    pe += p[b] * e[b];
                    pu += p[b] * unary_i[b];
                }
                ie += w * pe;
                iu += w * pu;
            }
            self.interaction[r] += lambda_b * ie;
            self.actor[r] += lambda_c * iu;
        }
    }
}

/// One ego edge's terms as the reactive and interpolated objectives read
/// them.
#[derive(Debug, Clone, Copy)]
pub struct EgoEdge<'a> {
    /// p(b | a): the actor's response b to ego sample a, K×K, row a.
    pub cond: &'a [f32],
    /// E_0i, K×K, row a.
    pub energy: &'a [f32],
    /// The actor's unary U_i, len K.
    pub unary_i: &'a [f32],
}

/// How far the reactive objective doubts one actor's response to the plan
/// ([`TermRows::add_reactive`]); the default doubts nothing (the
/// paper's objective).
#[derive(Debug, Clone, Copy, Default)]
pub struct ResponseDoubts<'a> {
    /// Yield doubt ε in [0, 1] (`ObjectiveParams::yield_doubt`).
    pub yield_doubt: f32,
    /// Speed-up doubt: δ(b) per response and the actor's cavity
    /// ([`speedup_doubt`]).
    pub speedup: Option<(&'a [f32], &'a [f32])>,
    /// Cavity doubt ([`CavityDoubt`]).
    pub cavity: Option<CavityDoubt<'a>>,
}

/// Doubt of one actor's response, expected under its cavity distribution
/// (the actor ignoring the ego) by [`TermRows::add_reactive`].
#[derive(Debug, Clone, Copy)]
pub struct CavityDoubt<'a> {
    /// The actor's cavity distribution, len K.
    pub cavity: &'a [f32],
    /// Share η taken under the cavity for every candidate, in [0, 1]
    /// (1 for an actor with right of way over the ego,
    /// `ObjectiveParams::yield_doubt_cross` for crossing actors, at least the
    /// online calibration's share of the actor's track, else 0).
    pub share: f32,
}

/// Speed-up doubt of one actor: appends, per sample b, the share δ(b) =
/// clamp((v̄_b − v̄_cav) / s, 0, 1) of a response that the reactive
/// objective takes as the actor not reacting, where v̄_b is the sample's
/// mean speed over the horizon, v̄_cav the mean speed expected under the
/// actor's cavity distribution `cavity` (as if it ignored the ego) and s
/// = `slack` > 0, m/s. Drivers respond to another car by slowing down,
/// not by speeding up: the pairwise energy is symmetric, so without this
/// the conditional lets an ego that closes in on an actor push it forward.
pub fn speedup_doubt(
    actor: &crate::sampler::NodeSamples<'_>,
    cavity: &[f32],
    slack: f32,
    out: &mut Vec<f32>,
) {
    let (k, t) = (actor.k, actor.t);
    let mean_v = |b: usize| (0..t).map(|s| actor.v[s * k + b]).sum::<f32>() / t.max(1) as f32;
    let v_cav: f32 = (0..k).map(|b| cavity[b] * mean_v(b)).sum();
    for b in 0..k {
        out.push(((mean_v(b) - v_cav) / slack).clamp(0.0, 1.0));
    }
}

/// Whether an actor heading `actor_heading` is oncoming or crossing
/// traffic for an ego heading `ego_heading`: more than 60° apart (cos
/// below [`crate::energy::LANE_DIRECTION_COS`]). The heading test of the
/// cavity doubt (`ObjectiveParams::yield_doubt_cross`).
pub fn crosses_ego(ego_heading: f32, actor_heading: f32) -> bool {
    (ego_heading - actor_heading).cos() < crate::energy::LANE_DIRECTION_COS
}

/// Conditioning sets of the interpolated objective: for each ego sample a,
/// {a} plus the k − 1 other samples with the smallest (D, index), where D
/// is the L2 distance over the T future positions. Writes K×k indices.
pub fn conditioning_sets(
    (xs, ys): (&[f32], &[f32]),
    (k, t): (usize, usize),
    kc: usize,
    scratch: &mut Vec<(f32, u16)>,
    out: &mut [u16],
) {
    for a in 0..k {
        scratch.clear();
        for b in 0..k {
            if b == a {
                continue;
            }
            let mut d2 = 0.0;
            for step in 0..t {
                let dx = xs[step * k + a] - xs[step * k + b];
                let dy = ys[step * k + a] - ys[step * k + b];
                d2 += dx * dx + dy * dy;
            }
            scratch.push((d2.sqrt(), b as u16));
        }
        let take = kc.saturating_sub(1).min(scratch.len());
        if take > 0 && take < scratch.len() {
            scratch
                .select_nth_unstable_by(take - 1, |p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
        }
        scratch[..take].sort_unstable_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
        out[a * kc] = a as u16;
        for s in 0..take {
            out[a * kc + 1 + s] = scratch[s].1;
        }
    }
}

/// Weights w_a(a') ∝ b_0(a') over each conditioning set, computed from
/// log-beliefs minus their max over the set.
pub fn set_weights(log_b0: &[f32], sets: &[u16], k: usize, kc: usize, out: &mut [f32]) {
    for a in 0..k {
        let idx = &sets[a * kc..(a + 1) * kc];
        let mx = idx
            .iter()
            .map(|&i| log_b0[i as usize])
            .fold(f32::NEG_INFINITY, f32::max);
        let mut s = 0.0;
        for (o, &i) in out[a * kc..(a + 1) * kc].iter_mut().zip(idx) {
            *o = crate::math::fast_exp(log_b0[i as usize] - mx);
            s += *o;
        }
        for o in out[a * kc..(a + 1) * kc].iter_mut() {
            *o /= s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::NodeSamples;

    fn edge<'a>(cond: &'a [f32], energy: &'a [f32], unary_i: &'a [f32]) -> EgoEdge<'a> {
        EgoEdge {
            cond,
            energy,
            unary_i,
        }
    }

    /// A 3-candidate, 3-sample edge: p(b|a), E_0i, U_i and the marginal.
    #[allow(clippy::type_complexity)]
    fn fixture() -> ([f32; 9], [f32; 9], [f32; 3], [f32; 3]) {
        (
            [0.7, 0.2, 0.1, 0.1, 0.8, 0.1, 0.3, 0.3, 0.4],
            [0.0, 5.0, 100.0, 2.0, 0.0, 1.0, 0.5, 0.5, 0.5],
            [1.0, 2.0, 3.0],
            [0.2, 0.5, 0.3],
        )
    }

    /// Yield doubt mixes the conditional and the marginal: ε = 0 is the
    /// reactive expectation, ε = 1 the non-reactive one, 0.25 in between.
    #[test]
    fn yield_doubt_mixes_conditional_and_marginal() {
        let k = 3;
        let (cond, energy, unary_i, belief) = fixture();
        let zero = [0.0; 3];
        let run = |doubt: f32| {
            let mut t = ObjectiveTerms::with_capacity(k);
            t.reset(&zero, &zero, 0.0, &[]);
            let doubts = ResponseDoubts {
                yield_doubt: doubt,
                ..Default::default()
            };
            t.all_rows()
                .add_reactive(&edge(&cond, &energy, &unary_i), &belief, doubts, (2.0, 1.0));
            t
        };
        let mut nr = ObjectiveTerms::with_capacity(k);
        nr.reset(&zero, &zero, 0.0, &[]);
        nr.add_nonreactive(&belief, &energy, 2.0);
        let (r0, r1, rq) = (run(0.0), run(1.0), run(0.25));
        for a in 0..k {
            let by_hand: f32 = (0..k).map(|b| cond[a * k + b] * energy[a * k + b]).sum();
            assert!((r0.interaction[a] - 2.0 * by_hand).abs() < 1e-4);
            assert!((r1.interaction[a] - nr.interaction[a]).abs() < 1e-4);
            let mix = 0.75 * r0.interaction[a] + 0.25 * r1.interaction[a];
            assert!((rq.interaction[a] - mix).abs() < 1e-4);
            // The actor term stays the conditional expectation.
            assert_eq!(r0.actor[a], r1.actor[a]);
        }
    }

    /// Speed-up doubt moves the share δ(b) of each row's conditional mass
    /// to the cavity before the yield-doubt mixing; the actor term keeps
    /// the conditional.
    #[test]
    fn speedup_doubt_moves_mass_to_the_cavity() {
        let k = 3;
        let (cond, energy, unary_i, belief) = fixture();
        let delta = [0.0, 0.5, 1.0];
        let cavity = [0.6, 0.3, 0.1];
        let zero = [0.0; 3];
        for doubt in [0.0, 0.2] {
            let mut t = ObjectiveTerms::with_capacity(k);
            t.reset(&zero, &zero, 0.0, &[]);
            let sp = Some((&delta[..], &cavity[..]));
            let doubts = ResponseDoubts {
                yield_doubt: doubt,
                speedup: sp,
                cavity: None,
            };
            t.all_rows()
                .add_reactive(&edge(&cond, &energy, &unary_i), &belief, doubts, (2.0, 1.0));
            for a in 0..k {
                let p = &cond[a * k..(a + 1) * k];
                let m: f32 = (0..k).map(|b| p[b] * delta[b]).sum();
                let q: Vec<f32> = (0..k)
                    .map(|b| {
                        (1.0 - doubt) * (p[b] * (1.0 - delta[b]) + m * cavity[b])
                            + doubt * belief[b]
                    })
                    .collect();
                assert!((q.iter().sum::<f32>() - 1.0).abs() < 1e-5);
                let ie: f32 = (0..k).map(|b| q[b] * energy[a * k + b]).sum();
                let iu: f32 = (0..k).map(|b| p[b] * unary_i[b]).sum();
                assert!((t.interaction[a] - 2.0 * ie).abs() < 1e-4, "a = {a}");
                assert!((t.actor[a] - iu).abs() < 1e-5, "a = {a}");
            }
        }
    }

    /// The cavity doubt moves the share η of each row to the cavity before
    /// the yield-doubt mixing; the actor term keeps the conditional.
    #[test]
    fn cavity_doubt_moves_a_share_to_the_cavity() {
        let k = 3;
        let (cond, energy, unary_i, belief) = fixture();
        let cavity = [0.6, 0.3, 0.1];
        let zero = [0.0; 3];
        for share in [0.0, 0.25, 0.5, 1.0] {
            for doubt in [0.0, 0.2] {
                let mut t = ObjectiveTerms::with_capacity(k);
                t.reset(&zero, &zero, 0.0, &[]);
                let d = CavityDoubt {
                    cavity: &cavity,
                    share,
                };
                let doubts = ResponseDoubts {
                    yield_doubt: doubt,
                    speedup: None,
                    cavity: Some(d),
                };
                t.all_rows().add_reactive(
                    &edge(&cond, &energy, &unary_i),
                    &belief,
                    doubts,
                    (2.0, 1.0),
                );
                for a in 0..k {
                    let p = &cond[a * k..(a + 1) * k];
                    let eta: f32 = share;
                    let ie: f32 = (0..k)
                        .map(|b| {
                            let r = (1.0 - eta) * p[b] + eta * cavity[b];
                            ((1.0 - doubt) * r + doubt * belief[b]) * energy[a * k + b]
                        })
                        .sum();
                    let iu: f32 = (0..k).map(|b| p[b] * unary_i[b]).sum();
                    assert!(
                        (t.interaction[a] - 2.0 * ie).abs() < 1e-4,
                        "share {share} a = {a}"
                    );
                    assert!((t.actor[a] - iu).abs() < 1e-5, "a = {a}");
                }
            }
        }
    }

    /// δ(b) rises from 0 at the cavity's mean speed to 1 at `slack` above
    /// it; slower responses (yields) are not doubted.
    #[test]
    fn speedup_doubt_of_faster_responses() {
        let t = 30;
        let actor = straight(&[0.0; 4], &[0.0; 4], &[8.0, 10.0, 11.0, 14.0], t);
        let cavity = [0.0, 1.0, 0.0, 0.0];
        let mut out = Vec::new();
        speedup_doubt(
            &NodeSamples::from_columns(&actor, 4, t),
            &cavity,
            2.0,
            &mut out,
        );
        let want = [0.0, 0.0, 0.5, 1.0];
        for (d, w) in out.iter().zip(want) {
            assert!((d - w).abs() < 1e-5, "{out:?}");
        }
        // The cavity's expectation, not its mode: half on 8, half on 10.
        out.clear();
        speedup_doubt(
            &NodeSamples::from_columns(&actor, 4, t),
            &[0.5, 0.5, 0.0, 0.0],
            2.0,
            &mut out,
        );
        assert!((out[1] - 0.5).abs() < 1e-5 && out[0] == 0.0, "{out:?}");
    }

    /// Straight-line samples along +x: one node, K = `x0.len()` samples
    /// starting at `x0[s]` (y = `y0[s]`) with speed `v[s]`.
    fn straight(x0: &[f32], y0: &[f32], v: &[f32], t: usize) -> Vec<Vec<f32>> {
        let k = x0.len();
        let mut cols = vec![vec![0.0; k * t]; 8];
        for step in 0..t {
            for s in 0..k {
                let i = step * k + s;
                cols[0][i] = x0[s] + v[s] * 0.1 * (step + 1) as f32;
                cols[1][i] = y0[s];
                cols[2][i] = 1.0;
                cols[4][i] = v[s];
            }
        }
        cols
    }

    /// The road veto: a candidate off the road is not chosen while one on
    /// it exists, however much cheaper; with all off the road (or no
    /// flags) the cheapest is.
    #[test]
    fn road_veto_prefers_any_clean_candidate() {
        let unary = [5.0, 100.0, 1000.0];
        let goal = [0.0, 0.0, 0.0];
        let mut t = ObjectiveTerms::with_capacity(3);
        // Candidate 0 is cheapest but touches a boundary; 1 is clean.
        t.reset(&unary, &goal, 1.0, &[true, false, false]);
        t.actor.copy_from_slice(&[0.0, 950.0, 0.0]);
        assert_eq!(t.finish(), 2, "1050 vs 1000 among the clean ones");
        assert_eq!(t.total, vec![5.0, 1050.0, 1000.0]);
        t.reset(&unary, &goal, 1.0, &[true, false, false]);
        assert_eq!(t.finish(), 1);
        t.reset(&unary, &goal, 1.0, &[true, true, true]);
        assert_eq!(t.finish(), 0, "all off the road: the cheapest");
        t.reset(&unary, &goal, 1.0, &[]);
        assert_eq!(t.finish(), 0, "no veto");
        t.reset(&[7.0, 7.0, 3.0], &goal, 1.0, &[false, false, true]);
        assert_eq!(t.finish(), 0, "ties to the lower index");
    }

    /// Oncoming (180°) and crossing (90°) actors cross the ego's way; one
    /// at 45° and same-direction traffic do not.
    #[test]
    fn crossing_is_more_than_60_degrees() {
        use std::f32::consts::PI;
        assert!(crosses_ego(0.0, PI));
        assert!(crosses_ego(0.3, 0.3 - 0.5 * PI));
        assert!(!crosses_ego(0.0, 0.25 * PI));
        assert!(!crosses_ego(1.0, 1.0 + 2.0 * PI));
    }
}
