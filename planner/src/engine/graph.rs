//! The joint model's graph: candidate pairs, their energies, pruning,
//! interaction features and the planning-γ energies of the ego edges.

use super::deadline::{Guard, PAIRS_PER_POLL};
use super::workspace::{Workspace, PAIR_SCRATCH};
use crate::energy::{self, PairGeom, PairSide};
use crate::lbp::Edge;
use crate::params::ModelParams;
use crate::pool::{chunks_mut, items_mut, WorkPool};

/// The parameters the planner's own costs use: `p` with γ replaced by the
/// weights' planning γ when they set one.
pub(super) fn plan_params(p: &ModelParams, weights: &crate::params::Weights) -> ModelParams {
    let mut pp = *p;
    pp.model.gamma = weights.interaction.plan_gamma.unwrap_or(p.model.gamma);
    pp
}

/// When the planning γ differs from the model's, writes the objective's
/// cost of every kept ego edge into `plan_energy`: the model energy plus
/// (γ_plan − γ) on the sample pairs in contact (`ego_contacts`, written
/// by the ego edges' pass of [`compute_pairs`]). Returns whether it did
/// (otherwise the objective uses the model energies, bit for bit). With
/// `fresh` false it keeps what the stage-1 objective wrote: the ego edges
/// and their energies are the same in stage 2 (`build_graph` keeps them
/// first, in order).
pub(super) fn fill_plan_energy(
    ws: &mut Workspace,
    weights: &crate::params::Weights,
    fresh: bool,
) -> bool {
    if !fresh || !ws.plan_energy_on {
        return ws.plan_energy_on;
    }
    let p = ws.params;
    // Only the contact term, scaled by the difference; added to the model's
    // energy in the order the kernel's second pass used to (the same sums).
    let excess = plan_params(&p, weights).model.gamma - p.model.gamma;
    let kk = (p.model.num_samples as usize).pow(2);
    let n = ws.n_ego_edges * kk;
    if ws.plan_energy.len() < n {
        ws.plan_energy.resize(n, 0.0);
    }
    let (model, contacts) = (&ws.energy[..n], &ws.ego_contacts[..n]);
    for (o, (&m, &c)) in ws.plan_energy[..n]
        .iter_mut()
        .zip(model.iter().zip(contacts))
    {
        *o = m + if c != 0 { excess } else { 0.0 };
    }
    true
}

/// Computes the energies of candidates `start..end` (the last of the list)
/// into their arena slots and returns the new end of the list: on a pool
/// every candidate keeps its slot (`end`); on one thread the zero ones are
/// dropped as they are found (the kept ones compacted from `start`).
pub(super) fn compute_pairs(
    ws: &mut Workspace,
    pool: Option<&WorkPool>,
    start: usize,
    end: usize,
    guard: &Guard<'_>,
    pair_est: f64,
) -> Option<usize> {
    let clock = &guard.clock;
    debug_assert_eq!(end, ws.cands.len());
    let p = ws.params;
    let k = p.model.num_samples as usize;
    let kk = k * k;
    if ws.energy.len() < end * kk {
        ws.energy.resize(end * kk, 0.0);
    }
    // The ego edges' pass also writes their contacts when the planning γ
    // needs them (`fill_plan_energy`).
    let with_contacts = start == 0 && ws.plan_energy_on;
    if with_contacts && ws.ego_contacts.len() < end * kk {
        ws.ego_contacts.resize(end * kk, 0);
    }
    let samples = &ws.samples;
    let bounds = &ws.bounds;
    let inits = &ws.inits;
    let keep = &ws.keep;
    let pruned = p.lbp.prune_mass > 0.0;
    let side = |n: usize| PairSide {
        samples: samples.node(n),
        bounds: &bounds[n],
        keep: if pruned {
            &keep[n * k..(n + 1) * k]
        } else {
            &[]
        },
    };
    let f = |c: &mut (usize, usize, bool), out: &mut [f32], contacts: &mut [u8]| {
        if !clock.fits(pair_est) {
            return;
        }
        let (i, j, _) = *c;
        let g = PairGeom::new(&inits[i], &inits[j], p.model.d_safe);
        PAIR_SCRATCH.with(|s| {
            let s = &mut *s.borrow_mut();
            let pair = (&side(i), &side(j), &g, &p);
            c.2 = energy::interaction_matrix_and_contacts(pair, pruned, s, (out, contacts));
        });
    };
    let cands = &mut ws.cands[start..end];
    let arena = &mut ws.energy[start * kk..end * kk];
    let contacts: &mut [u8] = if with_contacts {
        &mut ws.ego_contacts[..end * kk]
    } else {
        &mut []
    };
    let kept_end = match pool {
        Some(pool) if end - start > 1 => {
            // In batches, with a preemption poll between them.
            let per = PAIRS_PER_POLL * pool.threads();
            let mut rest = contacts;
            for (bi, (cs, ar)) in cands
                .chunks_mut(per)
                .zip(arena.chunks_mut(per * kk))
                .enumerate()
            {
                if bi > 0 && !guard.poll(pair_est) {
                    break;
                }
                let n = if with_contacts { cs.len() * kk } else { 0 };
                let (hs, r) = std::mem::take(&mut rest).split_at_mut(n);
                rest = r;
                let pairs = (items_mut(cs), chunks_mut(ar, kk));
                if with_contacts {
                    let pieces = (pairs, chunks_mut(hs, kk));
                    pool.for_each_piece(pieces, |_, ((c, o), h)| f(c, o, h));
                } else {
                    pool.for_each_piece(pairs, |_, (c, o)| f(c, o, &mut []));
                }
            }
            end
        }
        _ => {
            // In order on one thread: each matrix is written into the next
            // free slot and a zero one's slot is reused, so the arena and
            // the list come out as `build_graph`'s compaction would leave
            // them, without moving the matrices.
            let mut w = 0;
            for ci in 0..cands.len() {
                let polled = ci > 0 && ci.is_multiple_of(PAIRS_PER_POLL);
                if clock.is_cut() || (polled && !guard.poll(pair_est)) {
                    break;
                }
                let mut c = cands[ci];
                let h = if with_contacts {
                    &mut contacts[w * kk..(w + 1) * kk]
                } else {
                    &mut []
                };
                f(&mut c, &mut arena[w * kk..(w + 1) * kk], h);
                cands[w] = c;
                w += c.2 as usize;
            }
            start + w
        }
    };
    if clock.is_cut() {
        return None;
    }
    ws.cands.truncate(kept_end);
    Some(kept_end)
}

/// Unary energy above its node's minimum given to a pruned sample: its
/// weight e^−U is then exactly 0 in every product (approximate mode).
pub(super) const PRUNED_UNARY_NATS: f32 = 1e4;

/// Approximate mode ([`LbpParams::prune_mass`]): per actor, marks the
/// samples outside the smallest set holding 1 − `prune_mass` of
/// softmax(−U) (samples 0–2 always kept) as pruned, in `ws.keep` and by a
/// unary energy that gives them no mass. The ego keeps every sample. Off:
/// everything kept, unaries untouched.
pub(super) fn prune_samples(ws: &mut Workspace) {
    let p = ws.params;
    let k = p.model.num_samples as usize;
    ws.keep.clear();
    ws.keep.resize(ws.nodes * k, 1.0);
    if p.lbp.prune_mass <= 0.0 {
        return;
    }
    for n in 1..ws.nodes {
        let u = &mut ws.unary[n * k..(n + 1) * k];
        let keep = &mut ws.keep[n * k..(n + 1) * k];
        let u_min = u.iter().copied().fold(f32::INFINITY, f32::min);
        if !u_min.is_finite() {
            continue;
        }
        let order = &mut ws.prune_order;
        order.clear();
        order.extend(u.iter().enumerate().map(|(b, &x)| (x, b as u16)));
        order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let total: f32 = order.iter().map(|&(x, _)| (u_min - x).exp()).sum();
        let need = (1.0 - p.lbp.prune_mass) * total;
        let mut mass = 0.0;
        keep.fill(0.0);
        for &(x, b) in order.iter() {
            if mass >= need {
                break;
            }
            mass += (u_min - x).exp();
            keep[b as usize] = 1.0;
        }
        for (b, kb) in keep.iter_mut().enumerate() {
            if b < 3 {
                *kb = 1.0;
            }
            if *kb == 0.0 {
                u[b] = u_min + PRUNED_UNARY_NATS;
            }
        }
    }
}

/// Adds the "who reacts to whom" feature energies
/// ([`crate::interaction`]) to the kept candidates `start..end`, after
/// their symmetric matrices are built; nothing when every feature weight is
/// 0 (the default).
pub(super) fn add_interaction_features(
    ws: &mut Workspace,
    weights: &crate::params::Weights,
    pool: Option<&WorkPool>,
    start: usize,
    end: usize,
) {
    let iw = &weights.interaction;
    if iw.features_off() {
        return;
    }
    let p = ws.params;
    let kk = (p.model.num_samples as usize).pow(2);
    let samples = &ws.samples;
    let inits = &ws.inits;
    let f = |(c, out): (&mut (usize, usize, bool), &mut [f32])| {
        let (i, j, keep) = *c;
        if keep {
            let g = PairGeom::new(&inits[i], &inits[j], p.model.d_safe);
            let pair = crate::interaction::SamplePair {
                i: samples.node(i),
                j: samples.node(j),
                geom: g,
                d_safe: p.model.d_safe,
                dt: p.model.dt,
            };
            c.2 = crate::interaction::add_extra_energy(&pair, iw, i == 0, out);
        }
    };
    let cands = &mut ws.cands[start..end];
    let arena = &mut ws.energy[start * kk..end * kk];
    match pool {
        Some(pool) => pool.for_each_piece((items_mut(cands), chunks_mut(arena, kk)), |_, x| f(x)),
        None => cands.iter_mut().zip(arena.chunks_mut(kk)).for_each(f),
    }
}

/// Compacts kept candidates (non-zero energy) into edges; ego edges first.
/// With `with_actors` false only ego candidates are considered (stage 1).
pub(super) fn build_graph(ws: &mut Workspace, with_actors: bool) {
    let k = ws.params.model.num_samples as usize;
    let kk = k * k;
    ws.graph.edges.clear();
    let mut n_ego = 0;
    for ci in 0..ws.cands.len() {
        let (i, j, keep) = ws.cands[ci];
        if !keep || (!with_actors && i != 0) {
            continue;
        }
        let e = ws.graph.edges.len();
        if e != ci {
            ws.energy.copy_within(ci * kk..(ci + 1) * kk, e * kk);
            if i == 0 && ws.plan_energy_on {
                ws.ego_contacts.copy_within(ci * kk..(ci + 1) * kk, e * kk);
            }
            ws.cands[e] = ws.cands[ci];
        }
        ws.graph.edges.push(Edge { i, j });
        if i == 0 {
            n_ego += 1;
        }
    }
    // Compaction moved candidates: the list now matches the arena (in
    // stage 1 no actor candidates exist yet, so nothing is lost).
    ws.cands.truncate(ws.graph.edges.len());
    ws.n_ego_edges = n_ego;
    ws.graph.finish(ws.nodes);
}
