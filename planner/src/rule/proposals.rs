//! Proposals: the sampler's keep-speed, comfortable-stop and hard-stop
//! candidates, and IDM target speeds along the ego's reference paths at a
//! few lateral offsets (the second path when it is a lane change or, without
//! a route, a fork's other branch).

use super::{Proposal, RulePlanner, N_FIXED};
use crate::map::MapContext;
use crate::params::ModelParams;
use crate::sampler::{self, AgentInit};

impl RulePlanner {
    pub(super) fn proposals(
        &mut self,
        ego: &AgentInit,
        map: &MapContext,
        p: &ModelParams,
        tr: usize,
    ) {
        let rp = &p.rule;
        self.kinds.clear();
        for _ in 0..N_FIXED {
            self.kinds.push(Proposal::default());
        }
        self.refs.build(map, rp);
        let has = |b: usize| map.paths.first().is_some_and(|r| !r[b].is_empty());
        // The second path is proposed when it is a lane change (towards the
        // route or goal), or a fork's other branch without a route to say
        // which branch to take; with a route, a fork's other branch leaves it.
        let lane_change = map
            .path_merge_s
            .first()
            .is_some_and(|m| m[1] == sampler::LANE_CHANGE_S);
        let second = (has(0) || map.has_route()) && has(1) && (lane_change || !map.has_route());
        self.n_paths = if rp.second_path && second { 2 } else { 1 };
        for &o in &rp.lateral_offsets_m {
            for &f in &rp.speed_fractions {
                self.kinds.push(Proposal {
                    path: Some(0),
                    offset_m: o,
                    speed_fraction: f,
                });
            }
        }
        if self.n_paths == 2 {
            for &f in &rp.speed_fractions {
                self.kinds.push(Proposal {
                    path: Some(1),
                    offset_m: 0.0,
                    speed_fraction: f,
                });
            }
        }
        let k = self.kinds.len();
        self.props.reshape(1, k, tr);
        // The sampler's fixed candidates (samples 0, 1, 2) over the rollout;
        // the other columns are overwritten by the rollouts.
        let mut fixed = *p;
        fixed.model.horizon = tr as u16;
        sampler::sample_node(
            ego,
            &fixed,
            N_FIXED,
            tr,
            0,
            &mut self.props.block_mut(0)[..],
        );
        // sample_node wrote a 3-sample layout at the block's start: spread
        // it into the K-sample layout (backwards, so nothing is overwritten
        // before it is read).
        let block = self.props.block_mut(0);
        let m3 = N_FIXED * tr;
        let m = k * tr;
        for ch in (0..sampler::CHANNELS).rev() {
            for step in (0..tr).rev() {
                for a in (0..N_FIXED).rev() {
                    block[ch * m + step * k + a] = block[ch * m3 + step * N_FIXED + a];
                }
            }
        }
    }
}
