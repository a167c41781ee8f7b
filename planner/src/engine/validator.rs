//! The validator: the chosen plan checked against the safety envelope
//! before it is sent, and replaced when it breaks a rule.

use super::workspace::{Answer, Workspace};
use crate::safety::{ValidatorOutcome, Verdict};
use rp_proto::*;

/// The validator: checks the answer against the safety envelope; a plan
/// that breaks a rule is replaced by the best-scored rule-planner proposal
/// that keeps them all, or, when none does, by the plan (the answer or a
/// proposal) whose first violation comes latest (then: fewest rules
/// broken).
pub(super) fn validate_answer(ws: &mut Workspace, ans: &mut Answer) -> ValidatorOutcome {
    // Stage 1 and the rule planner checked their candidates already: their
    // masks decide; the verdicts (with the first breaking step) are only
    // recomputed when the answer fails.
    let own_mask = if ans.rule_proposal {
        ws.rule.scores().get(ans.chosen).map_or(0, |s| s.safety)
    } else {
        ws.ego_unsafe.get(ans.chosen).copied().unwrap_or(0)
    };
    if own_mask == 0 {
        ws.validator = ValidatorOutcome {
            verdict: validator::PASSED,
            own_choice: ans.chosen,
            ..ValidatorOutcome::default()
        };
        return ws.validator;
    }
    let fc = ws.rule.forecast_set();
    let props = ws.rule.proposals_view();
    let check_prop = |i: usize| {
        let off = ws.rule.scores().get(i).is_some_and(|s| s.offroad);
        ws.safety.check(&ws.map, &props, i, &fc, off)
    };
    let own: Verdict = if ans.rule_proposal {
        check_prop(ans.chosen)
    } else {
        let ego = ws.samples.node(0);
        let off = ws.ego_off_road.get(ans.chosen).copied().unwrap_or(false);
        ws.safety.check(&ws.map, &ego, ans.chosen, &fc, off)
    };
    let mut out = ValidatorOutcome {
        verdict: validator::PASSED,
        rule: own.first_rule(),
        own_mask: own.mask,
        sent_mask: 0,
        own_choice: ans.chosen,
        sent_proposal: None,
    };
    // The best passing proposal by the rule planner's score; else the
    // latest first violation.
    let scores = ws.rule.scores();
    let mut best: Option<(f32, usize)> = None;
    let mut least = (
        own.first_step,
        u32::MAX - own.mask.count_ones(),
        None::<usize>,
    );
    for i in 0..props.k.min(scores.len()) {
        if scores[i].safety == 0 {
            if best.is_none_or(|(sc, _)| scores[i].score > sc) {
                best = Some((scores[i].score, i));
            }
        } else if best.is_none() {
            let v = check_prop(i);
            let key = (v.first_step, u32::MAX - v.mask.count_ones(), Some(i));
            if (key.0, key.1) > (least.0, least.1) {
                least = key;
            }
        }
    }
    let replace = |ans: &mut Answer, i: usize| {
        ans.chosen = i;
        ans.rule_proposal = true;
    };
    match (best, least.2) {
        (Some((_, i)), _) => {
            out.verdict = validator::REPLACED;
            out.sent_proposal = Some(i);
            replace(ans, i);
        }
        (None, Some(i)) => {
            out.verdict = validator::NO_SAFE_PLAN;
            out.sent_mask = check_prop(i).mask;
            out.sent_proposal = Some(i);
            replace(ans, i);
        }
        (None, None) => {
            out.verdict = validator::NO_SAFE_PLAN;
            out.sent_mask = own.mask;
        }
    }
    ws.validator = out;
    out
}
