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

    /// Adds the reactive terms of one ego edge: `cond` is p(b|a) (K×K,
    /// row a), `energy` is E_0i (row a), `unary_i` is U_i. With yield
    /// doubt `doubt` = ε > 0 the interaction is expected under
    /// `(1 − ε)·p(b|a) + ε·belief_i(b)` (see `ModelParams::yield_doubt`).
    /// With `speedup = (δ, cavity)` (see [`speedup_doubt`]), the share
    /// δ(b) of p(b|a) on each response b is moved to the actor's cavity
    /// distribution before that mixing: the interaction is expected under
    /// `(1 − ε)·[p(b|a)(1 − δ(b)) + m_a·cavity(b)] + ε·belief_i(b)` with
    /// `m_a = Σ_b p(b|a) δ(b)`.
    /// With `cavity_doubt` (see [`CavityDoubt`]) the share η_a of the
    /// expected interaction (after the speed-up doubt, before the ε mixing)
    /// is taken under the actor's cavity distribution instead: with
    /// probability η_a the actor ignores candidate a.
    /// With rear blindness, `blind = (reacts, cavity)`: where `reacts[a]`
    /// is false (see [`reacts_to_ego`]) both terms are expected under the
    /// actor's cavity distribution instead (its distribution as if it
    /// ignored the ego): it does not respond to candidate a.
    #[allow(clippy::too_many_arguments)]
    pub fn add_reactive(
        &mut self,
        cond: &[f32],
        energy: &[f32],
        unary_i: &[f32],
        belief_i: &[f32],
        blind: Option<(&[bool], &[f32])>,
        doubt: f32,
        speedup: Option<(&[f32], &[f32])>,
        cavity_doubt: Option<CavityDoubt<'_>>,
        lambda_b: f32,
        lambda_c: f32,
    ) {
        let k = self.unary.len();
        // E_cavity[v̄]: the mean speed of the actor ignoring the ego.
        let v_cav: f32 = cavity_doubt.filter(|d| d.shift_cap > 0.0).map_or(0.0, |d| {
            d.cavity.iter().zip(d.mean_speed).map(|(q, x)| q * x).sum()
        });
        for a in 0..k {
            let e = &energy[a * k..(a + 1) * k];
            if let Some((_, cav)) = blind.filter(|(r, _)| !r[a]) {
                let mut ie = 0.0;
                let mut iu = 0.0;
                for b in 0..k {
                    ie += cav[b] * e[b];
                    iu += cav[b] * unary_i[b];
                }
                self.interaction[a] += lambda_b * ie;
                self.actor[a] += lambda_c * iu;
                continue;
            }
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
                let eta = d.share_for(p, v_cav);
                if eta > 0.0 {
                    let ce: f32 = d.cavity.iter().zip(e).map(|(q, x)| q * x).sum();
                    ie = (1.0 - eta) * ie + eta * ce;
                }
            }
            if doubt > 0.0 {
                let ne: f32 = belief_i.iter().zip(e).map(|(q, x)| q * x).sum();
                ie = (1.0 - doubt) * ie + doubt * ne;
            }
            self.interaction[a] += lambda_b * ie;
            self.actor[a] += lambda_c * iu;
        }
    }

    /// Adds the non-reactive term of one ego edge: `belief` is b_i.
    pub fn add_nonreactive(&mut self, belief: &[f32], energy: &[f32], lambda_b: f32) {
        let k = self.unary.len();
        for a in 0..k {
            let e = &energy[a * k..(a + 1) * k];
            let ie: f32 = belief.iter().zip(e).map(|(p, x)| p * x).sum();
            self.interaction[a] += lambda_b * ie;
        }
    }

    /// Adds the interpolated terms of one ego edge: for candidate a,
    /// p(b | S_a) = Σ_{a'∈S_a} w_a(a') p(b|a'), with `sets` (K×k indices)
    /// and `weights` (K×k, each row summing to 1).
    #[allow(clippy::too_many_arguments)]
    pub fn add_interpolated(
        &mut self,
        cond: &[f32],
        energy: &[f32],
        unary_i: &[f32],
        sets: &[u16],
        weights: &[f32],
        kc: usize,
        lambda_b: f32,
        lambda_c: f32,
    ) {
        let k = self.unary.len();
        for a in 0..k {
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
            self.interaction[a] += lambda_b * ie;
            self.actor[a] += lambda_c * iu;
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

/// Doubt of one actor's response, expected under its cavity distribution
/// (the actor ignoring the ego) by [`ObjectiveTerms::add_reactive`].
#[derive(Debug, Clone, Copy)]
pub struct CavityDoubt<'a> {
    /// The actor's cavity distribution, len K.
    pub cavity: &'a [f32],
    /// Share η taken under the cavity for every candidate, in [0, 1]
    /// (`ModelParams::yield_doubt_cross` for crossing actors, else 0).
    pub share: f32,
    /// Per actor sample, its mean speed over the horizon, m/s (used only
    /// with `shift_cap` > 0).
    pub mean_speed: &'a [f32],
    /// Yield shift cap c, m/s (0: none; `ModelParams::yield_shift_cap_mps`):
    /// where candidate a's conditional `p` expects a mean speed
    /// Δ_a = v̄_cav − Σ_b p(b) v̄_b > c below the cavity's `v_cav`, the
    /// share is at least 1 − c / Δ_a, so at most a slow-down of c is
    /// counted on.
    pub shift_cap: f32,
}

impl CavityDoubt<'_> {
    /// The share η_a for the conditional row `p` of candidate a.
    pub fn share_for(&self, p: &[f32], v_cav: f32) -> f32 {
        let mut eta = self.share;
        if self.shift_cap > 0.0 {
            let v_cond: f32 = p.iter().zip(self.mean_speed).map(|(q, x)| q * x).sum();
            let slow = v_cav - v_cond;
            if slow > self.shift_cap {
                eta = eta.max(1.0 - self.shift_cap / slow);
            }
        }
        eta
    }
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

/// Appends, per sample b of `actor`, its mean speed over the horizon, m/s
/// (the v̄_b of [`speedup_doubt`] and of the yield shift cap of
/// [`ObjectiveTerms::add_reactive`]).
pub fn mean_speeds(actor: &crate::sampler::NodeSamples<'_>, out: &mut Vec<f32>) {
    let (k, t) = (actor.k, actor.t);
    for b in 0..k {
        out.push((0..t).map(|s| actor.v[s * k + b]).sum::<f32>() / t.max(1) as f32);
    }
}

/// The speed-up doubt's slack for one actor, m/s (0: no doubt): `cross` =
/// `ModelParams::yield_speedup_cross_mps` when it is positive and the
/// actor's heading is more than 60° from the ego's (cos below
/// [`crate::energy::LANE_DIRECTION_COS`]: oncoming or crossing traffic,
/// whose speeding up means passing through the ego's path first), else
/// `slack` = `ModelParams::yield_speedup_mps`.
pub fn speedup_slack(slack: f32, cross: f32, ego_heading: f32, actor_heading: f32) -> f32 {
    if cross > 0.0 && crosses_ego(ego_heading, actor_heading) {
        cross
    } else {
        slack
    }
}

/// Whether an actor heading `actor_heading` is oncoming or crossing
/// traffic for an ego heading `ego_heading`: more than 60° apart (cos
/// below [`crate::energy::LANE_DIRECTION_COS`]). The heading test of the
/// speed-up doubt's crossing slack and of the cavity doubt
/// (`ModelParams::yield_doubt_cross`).
pub fn crosses_ego(ego_heading: f32, actor_heading: f32) -> bool {
    (ego_heading - actor_heading).cos() < crate::energy::LANE_DIRECTION_COS
}

/// Rear blindness: for each ego candidate a, whether actor i can react to
/// it, i.e. whether the ego's centre is ahead of the actor's (along the
/// actor's heading) at the first step where candidate a comes within
/// `reach` of the actor's keep-speed sample (sample 0), or at their closest
/// approach if it never does. Drivers respond to what is in front of them
/// when it first concerns them; a leader does not make way for a follower.
/// An ego exactly abreast counts as ahead (the actor may react).
pub fn reacts_to_ego(
    ego: &crate::sampler::NodeSamples<'_>,
    actor: &crate::sampler::NodeSamples<'_>,
    reach: f32,
    out: &mut [bool],
) {
    let (k, t) = (ego.k, ego.t.min(actor.t));
    let reach2 = reach * reach;
    for (a, o) in out.iter_mut().enumerate().take(k) {
        let mut best = (f32::INFINITY, 0.0f32);
        for step in 0..t {
            let (ie, ia) = (step * k + a, step * actor.k);
            let dx = ego.x[ie] - actor.x[ia];
            let dy = ego.y[ie] - actor.y[ia];
            let d2 = dx * dx + dy * dy;
            let ahead = dx * actor.c[ia] + dy * actor.s[ia];
            if d2 < reach2 {
                best.1 = ahead;
                break;
            }
            if d2 < best.0 {
                best = (d2, ahead);
            }
        }
        *o = best.1 >= 0.0;
    }
}

/// Conditioning sets of the interpolated objective: for each ego sample a,
/// {a} plus the k − 1 other samples with the smallest (D, index), where D
/// is the L2 distance over the T future positions. Writes K×k indices.
pub fn conditioning_sets(
    xs: &[f32],
    ys: &[f32],
    k: usize,
    t: usize,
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
            t.add_reactive(
                &cond, &energy, &unary_i, &belief, None, doubt, None, None, 2.0, 1.0,
            );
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
            t.add_reactive(
                &cond, &energy, &unary_i, &belief, None, doubt, sp, None, 2.0, 1.0,
            );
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
    /// the yield-doubt mixing; the actor term keeps the conditional. With
    /// the shift cap, hand values: mean speeds (10, 8, 2) m/s and the
    /// cavity (0.6, 0.3, 0.1) give v̄_cav = 8.6; the rows' expected speeds
    /// are 8.8, 7.6 and 6.2, so with c = 1.2 only row 2 (slow-down 2.4)
    /// is doubted, by 1 − 1.2 / 2.4 = 0.5.
    #[test]
    fn cavity_doubt_moves_a_share_to_the_cavity() {
        let k = 3;
        let (cond, energy, unary_i, belief) = fixture();
        let cavity = [0.6, 0.3, 0.1];
        let speeds = [10.0, 8.0, 2.0];
        let zero = [0.0; 3];
        for (share, cap, etas) in [
            (0.5, 0.0, [0.5, 0.5, 0.5]),
            (1.0, 0.0, [1.0, 1.0, 1.0]),
            (0.0, 1.2, [0.0, 0.0, 0.5]),
            (0.25, 1.2, [0.25, 0.25, 0.5]),
        ] {
            for doubt in [0.0, 0.2] {
                let mut t = ObjectiveTerms::with_capacity(k);
                t.reset(&zero, &zero, 0.0, &[]);
                let d = CavityDoubt {
                    cavity: &cavity,
                    share,
                    mean_speed: &speeds,
                    shift_cap: cap,
                };
                t.add_reactive(
                    &cond,
                    &energy,
                    &unary_i,
                    &belief,
                    None,
                    doubt,
                    None,
                    Some(d),
                    2.0,
                    1.0,
                );
                for a in 0..k {
                    let p = &cond[a * k..(a + 1) * k];
                    let eta: f32 = etas[a];
                    let ie: f32 = (0..k)
                        .map(|b| {
                            let r = (1.0 - eta) * p[b] + eta * cavity[b];
                            ((1.0 - doubt) * r + doubt * belief[b]) * energy[a * k + b]
                        })
                        .sum();
                    let iu: f32 = (0..k).map(|b| p[b] * unary_i[b]).sum();
                    assert!(
                        (t.interaction[a] - 2.0 * ie).abs() < 1e-4,
                        "share {share} cap {cap} a = {a}"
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

    /// Rear blindness: a candidate the actor does not react to gets both
    /// terms under the cavity distribution; the others keep the
    /// conditional.
    #[test]
    fn rear_blind_candidates_use_the_cavity() {
        let k = 3;
        let (cond, energy, unary_i, belief) = fixture();
        let cavity = [0.6, 0.3, 0.1];
        let reacts = [true, false, true];
        let zero = [0.0; 3];
        let mut t = ObjectiveTerms::with_capacity(k);
        t.reset(&zero, &zero, 0.0, &[]);
        let blind = Some((&reacts[..], &cavity[..]));
        t.add_reactive(
            &cond, &energy, &unary_i, &belief, blind, 0.0, None, None, 2.0, 1.0,
        );
        for a in 0..k {
            let q = if reacts[a] {
                &cond[a * k..(a + 1) * k]
            } else {
                &cavity[..]
            };
            let ie: f32 = (0..k).map(|b| q[b] * energy[a * k + b]).sum();
            let iu: f32 = (0..k).map(|b| q[b] * unary_i[b]).sum();
            assert!((t.interaction[a] - 2.0 * ie).abs() < 1e-4, "a = {a}");
            assert!((t.actor[a] - iu).abs() < 1e-4, "a = {a}");
        }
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

    /// An actor reacts to an ego candidate that first comes near it from
    /// ahead (cutting in, crossing in front) and not to one that closes in
    /// from behind; a candidate that never comes near is judged at the
    /// closest approach.
    #[test]
    fn rear_blindness_tells_leaders_from_followers() {
        let t = 30;
        // The actor at the origin, 10 m/s along +x, in lane y = 0.
        let actor = straight(&[0.0], &[0.0], &[10.0], t);
        // Ego candidates: 0 closes in from 20 m behind at 15 m/s; 1 merges
        // from the next lane 3 m ahead at 8 m/s (the actor catches up);
        // 2 far behind and slower (never near: closest at the start);
        // 3 far ahead and faster.
        let ego = straight(
            &[-20.0, 3.0, -60.0, 60.0],
            &[0.0, -3.0, 0.0, 0.0],
            &[15.0, 8.0, 5.0, 20.0],
            t,
        );
        let mut out = [false; 4];
        reacts_to_ego(
            &NodeSamples::from_columns(&ego, 4, t),
            &NodeSamples::from_columns(&actor, 1, t),
            6.0,
            &mut out,
        );
        assert_eq!(out, [false, true, false, true]);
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

    /// The crossing slack applies to actors heading more than 60° from
    /// the ego (oncoming at 180°, crossing at 90°), not to one at 45° or
    /// to same-direction traffic; off (0) everyone gets the common slack.
    #[test]
    fn speedup_slack_by_heading() {
        use std::f32::consts::PI;
        assert_eq!(speedup_slack(8.0, 2.0, 0.0, PI), 2.0);
        assert_eq!(speedup_slack(8.0, 2.0, 0.3, 0.3 - 0.5 * PI), 2.0);
        assert_eq!(speedup_slack(8.0, 2.0, 0.0, 0.25 * PI), 8.0);
        assert_eq!(speedup_slack(8.0, 2.0, 1.0, 1.0 + 2.0 * PI), 8.0);
        assert_eq!(speedup_slack(8.0, 0.0, 0.0, PI), 8.0);
        assert_eq!(speedup_slack(0.0, 2.0, 0.0, 0.0), 0.0);
    }
}
