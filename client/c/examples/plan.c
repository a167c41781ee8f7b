/* Plans one scene file through a running plannerd with the C ABI:
 * connect, loan a snapshot in shared memory, fill it from the JSON file,
 * send, wait, read the response in shared memory, release.
 *
 *   plannerd serve --service rp/plan &
 *   make -C client/c && client/c/build/plan_c examples/scenes/lane_merge.json rp/plan
 */
#include <inttypes.h>
#include <stdio.h>

#include "rp_client.h"

static int fail(const char *what, rp_Error e) {
    fprintf(stderr, "%s: %s: %s\n", what, rp_error_name(e), rp_last_error_message());
    return 1;
}

int main(int argc, char **argv) {
    const char *scene = argc > 1 ? argv[1] : "examples/scenes/lane_merge.json";
    const char *service = argc > 2 ? argv[2] : "rp/plan";
    const uint64_t budget_ns = 100000000;   /* 100 ms from now */
    const uint64_t timeout_ns = 2000000000; /* wait at most 2 s */
    rp_init_logging();

    rp_Client *client = NULL;
    rp_Error e = rp_client_connect(service, NULL, &client);
    if (e != RP_ERROR_OK) return fail("connect", e);

    rp_Loan *loan = NULL;
    if ((e = rp_client_loan(client, &loan)) != RP_ERROR_OK) return fail("loan", e);
    uint64_t now = rp_monotonic_ns();
    e = rp_scene_from_json_file(scene, now, now + budget_ns, rp_loan_snapshot(loan));
    if (e != RP_ERROR_OK) {
        fail("scene", e);
        rp_loan_discard(loan);
        rp_client_disconnect(client);
        return 1;
    }
    rp_SceneSnapshot *snap = rp_loan_snapshot(loan);
    printf("request: %u actors, %u lanes, %u boundaries, %u predicted modes\n",
           (unsigned)snap->header.num_actors, (unsigned)snap->header.num_lanes,
           (unsigned)snap->header.num_boundaries, (unsigned)snap->header.num_modes);

    rp_Pending *pending = NULL;
    if ((e = rp_loan_send(loan, &pending)) != RP_ERROR_OK) return fail("send", e);
    rp_Reply *reply = NULL;
    e = rp_pending_wait(pending, timeout_ns, &reply);
    if (e == RP_ERROR_REJECTED) {
        uint16_t reason, field, index;
        rp_last_rejection(&reason, &field, &index);
        fprintf(stderr, "rejected: %s in %s[%u]\n", rp_reason_name(reason), rp_field_name(field),
                (unsigned)index);
    }
    if (e != RP_ERROR_OK) {
        fail("wait", e);
        rp_client_disconnect(client);
        return 1;
    }

    const rp_PlanResponse *r = rp_reply_response(reply);
    const rp_Waypoint *last = &r->waypoints[r->num_waypoints - 1];
    printf("plan: status=%s stage=%u degrade=%s waypoints=%u predictions=%u chosen=%u "
           "validator=%s rule=%s\n",
           rp_status_name(r->status), (unsigned)r->stage, rp_degrade_reason_name(r->degrade_reason),
           (unsigned)r->num_waypoints, (unsigned)r->num_predictions, (unsigned)r->chosen_index,
           rp_validator_name(r->validator), rp_safety_rule_name(r->validator_rule));
    printf("last waypoint: t=%.2f s x=%.2f m y=%.2f m speed=%.2f m/s\n", last->t, last->x, last->y,
           last->speed);
    printf("cost total=%.3f lbp iterations=%u (%s) engine %.2f ms\n", r->cost.total,
           r->lbp_iterations, rp_stop_reason_name(r->stop_reason),
           (double)r->stage_ns[rp_TIMING_TOTAL] / 1e6);
    int ok = r->status == rp_STATUS_OK && r->num_waypoints > 0;
    rp_reply_release(reply);
    if ((e = rp_client_disconnect(client)) != RP_ERROR_OK) return fail("disconnect", e);
    return ok ? 0 : 1;
}
