/* Fills a snapshot from code (no scene file) through the C ABI and plans
 * it: the ego and one actor, two lanes, where the ego's lane has a traffic
 * light's stop line (red, seen 0.3 s ago) and the other lane gives way to
 * it at a yield line at its end, and two predicted modes of the actor (one
 * with a per-point standard deviation). A mode that would make the actor's
 * probabilities sum above 1 and one with a NaN point are refused locally,
 * naming the field, before anything is sent.
 *
 *   plannerd serve --service rp/plan &
 *   make -C client/c && client/c/build/build_snapshot rp/plan
 */
#include <inttypes.h>
#include <math.h>
#include <stdio.h>

#include "rp_client.h"

static int fail(const char *what, rp_Error e) {
    fprintf(stderr, "%s: %s: %s\n", what, rp_error_name(e), rp_last_error_message());
    return 1;
}

/* One pose at the stamp: box centre (x, y), heading 0, speed v. */
static void agent(rp_AgentState *a, uint32_t id, uint64_t stamp_ns, float x, float y, float v) {
    a->id = id;
    a->class_ = rp_CLASS_VEHICLE;
    a->length = 4.5f;
    a->width = 2.0f;
    a->history_len = 1;
    a->history[0].stamp_ns = stamp_ns;
    a->history[0].x = x;
    a->history[0].y = y;
    a->history[0].heading = 0.0f;
    a->history[0].speed = v;
}

/* A straight lane from (-20, y) to (80, y). */
static void lane(rp_Lane *l, float y) {
    l->num_points = 2;
    l->speed_limit = 15.0f;
    l->width = 3.5f;
    l->points[0].x = -20.0f;
    l->points[0].y = y;
    l->points[1].x = 80.0f;
    l->points[1].y = y;
}

/* Fills `s` stamped `now`; returns RP_ERROR_OK or the first failure. */
static rp_Error fill(rp_SceneSnapshot *s, uint64_t now, uint64_t deadline) {
    rp_Error e;
    if ((e = rp_snapshot_init(s, now, deadline)) != RP_ERROR_OK) return e;
    agent(&s->ego, 0, now, 0.0f, 0.0f, 10.0f);
    agent(&s->actors[0], 7, now, 25.0f, 3.5f, 8.0f);
    s->header.num_actors = 1;
    lane(&s->lanes[0], 0.0f);
    lane(&s->lanes[1], 3.5f);
    s->header.num_lanes = 2;
    s->route.num_lanes = 1;
    s->route.lanes[0] = 0;
    s->goal.kind = rp_GOAL_ROUTE;

    /* Lane 0: a traffic light's stop line 60 m along it, red, seen 0.3 s ago. */
    if ((e = rp_lane_set_stop_line(s, 0, rp_STOP_KIND_SIGNAL, 60.0f)) != RP_ERROR_OK) return e;
    if ((e = rp_lane_set_signal(s, 0, rp_SIGNAL_RED, 0.3f)) != RP_ERROR_OK) return e;
    /* Lane 1 gives way to lane 0, at a yield line at its end. */
    const uint8_t priority[] = {0};
    if ((e = rp_lane_set_yield_to(s, 1, priority, 1)) != RP_ERROR_OK) return e;
    e = rp_lane_set_stop_line(s, 1, rp_STOP_KIND_YIELD, rp_lane_length(&s->lanes[1]));
    if (e != RP_ERROR_OK) return e;

    /* The actor's modes: keeps its lane (p 0.8, 3 s at 0.1 s, std growing),
     * or slows down (p 0.15, 3 s at 0.2 s, no std). */
    rp_Point2 keep[30], slow[15];
    float std_m[30];
    for (int k = 0; k < 30; ++k) {
        keep[k].x = 25.0f + 8.0f * 0.1f * (float)(k + 1);
        keep[k].y = 3.5f;
        std_m[k] = 0.1f + 0.05f * (float)k;
    }
    for (int k = 0; k < 15; ++k) {
        float t = 0.2f * (float)(k + 1);
        slow[k].x = 25.0f + 8.0f * t - 1.0f * t * t;
        slow[k].y = 3.5f;
    }
    if ((e = rp_actor_add_mode(s, 0, 0.8f, 0.1f, keep, 30, std_m)) != RP_ERROR_OK) return e;
    if ((e = rp_actor_add_mode(s, 0, 0.15f, 0.2f, slow, 15, NULL)) != RP_ERROR_OK) return e;
    return rp_snapshot_validate(s);
}

/* Prints why a call was refused: "refused WHAT: REASON in FIELD[INDEX]"
 * (rejections), else the error's name. */
static void refused(const char *what, rp_Error e) {
    uint16_t reason = 0, field = 0, index = 0;
    if (rp_last_rejection(&reason, &field, &index))
        printf("refused %s: %s in %s[%u]\n", what, rp_reason_name(reason), rp_field_name(field),
               (unsigned)index);
    else
        printf("refused %s: %s\n", what, rp_error_name(e));
}

int main(int argc, char **argv) {
    const char *service = argc > 1 ? argv[1] : "rp/plan";
    rp_init_logging();

    rp_Client *client = NULL;
    rp_Error e = rp_client_connect(service, NULL, &client);
    if (e != RP_ERROR_OK) return fail("connect", e);
    rp_Loan *loan = NULL;
    if ((e = rp_client_loan(client, &loan)) != RP_ERROR_OK) return fail("loan", e);
    rp_SceneSnapshot *s = rp_loan_snapshot(loan);
    uint64_t now = rp_monotonic_ns();
    if ((e = fill(s, now, now + 100000000)) != RP_ERROR_OK) {
        fail("fill", e);
        rp_loan_discard(loan);
        rp_client_disconnect(client);
        return 1;
    }

    /* Refused before sending, and the snapshot stays as it was. */
    rp_Point2 p[2] = {{30.0f, 3.5f}, {35.0f, 3.5f}};
    refused("probability", rp_actor_add_mode(s, 0, 0.5f, 0.1f, p, 2, NULL));
    p[1].y = NAN;
    refused("point", rp_actor_add_mode(s, 0, 0.05f, 0.1f, p, 2, NULL));
    printf("request: %u actors, %u lanes, %u modes, lane 0 %s line (%s), lane 1 %s line, "
           "yields to %u lane\n",
           (unsigned)s->header.num_actors, (unsigned)s->header.num_lanes,
           (unsigned)s->header.num_modes, rp_stop_kind_name(s->lanes[0].stop_kind),
           rp_signal_name(s->lanes[0].signal), rp_stop_kind_name(s->lanes[1].stop_kind),
           (unsigned)s->lanes[1].num_yield_to);

    rp_Pending *pending = NULL;
    if ((e = rp_loan_send(loan, &pending)) != RP_ERROR_OK) return fail("send", e);
    rp_Reply *reply = NULL;
    e = rp_pending_wait(pending, 2000000000, &reply);
    if (e == RP_ERROR_REJECTED) refused("by the daemon", e);
    if (e != RP_ERROR_OK) {
        fail("wait", e);
        rp_client_disconnect(client);
        return 1;
    }
    const rp_PlanResponse *r = rp_reply_response(reply);
    printf("plan: status=%s stage=%u waypoints=%u predictions=%u validator=%s rule=%s",
           rp_status_name(r->status), (unsigned)r->stage, (unsigned)r->num_waypoints,
           (unsigned)r->num_predictions, rp_validator_name(r->validator),
           rp_safety_rule_name(r->validator_rule));
    for (unsigned c = 1; c < 32; ++c)
        if (r->violations & (UINT32_C(1) << c)) printf(" violates=%s", rp_safety_rule_name(c));
    printf("\n");
    for (unsigned i = 0; i < r->num_predictions; ++i) {
        const rp_ActorPrediction *a = &r->predictions[i];
        for (unsigned k = 0; k < a->num_trajectories; ++k)
            printf("actor %" PRIu32 " trajectory %u: p=%.2f %s\n", a->id, k, a->probability[k],
                   (a->from_stack >> k) & 1 ? "stack mode" : "planner sample");
    }
    int ok = r->status == rp_STATUS_OK && r->num_waypoints > 0;
    rp_reply_release(reply);
    if ((e = rp_client_disconnect(client)) != RP_ERROR_OK) return fail("disconnect", e);
    return ok ? 0 : 1;
}
