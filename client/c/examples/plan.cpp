// Plans one scene file through a running plannerd from C++: the C ABI
// wrapped in RAII handles, failures as exceptions.
//
//   plannerd serve --service rp/plan &
//   make -C client/c && client/c/build/plan_cpp examples/scenes/lane_merge.json rp/plan
#include <cstdint>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include "rp_client.h"

namespace rp {

// A failed rp_* call: the code's name and the library's message.
struct Error : std::runtime_error {
    rp_Error code;
    Error(const std::string &what, rp_Error c)
        : std::runtime_error(what + ": " + rp_error_name(c) + ": " + rp_last_error_message()),
          code(c) {}
};

inline void check(const char *what, rp_Error e) {
    if (e != RP_ERROR_OK) throw Error(what, e);
}

struct ReplyFree {
    void operator()(rp_Reply *r) const { rp_reply_release(r); }
};
using Reply = std::unique_ptr<rp_Reply, ReplyFree>;

class Client {
  public:
    explicit Client(const std::string &service) {
        check("connect", rp_client_connect(service.c_str(), nullptr, &c_));
    }
    ~Client() { rp_client_disconnect(c_); }
    Client(const Client &) = delete;
    Client &operator=(const Client &) = delete;

    // Loans a snapshot, fills it from `scene_file` with a deadline `budget_ns`
    // from now, sends it and waits up to `timeout_ns` for the plan.
    Reply plan_file(const std::string &scene_file, uint64_t budget_ns, uint64_t timeout_ns) {
        rp_Loan *loan = nullptr;
        check("loan", rp_client_loan(c_, &loan));
        uint64_t now = rp_monotonic_ns();
        rp_Error e = rp_scene_from_json_file(scene_file.c_str(), now, now + budget_ns,
                                             rp_loan_snapshot(loan));
        if (e != RP_ERROR_OK) {
            rp_loan_discard(loan);
            throw Error("scene", e);
        }
        rp_Pending *pending = nullptr;
        check("send", rp_loan_send(loan, &pending));
        rp_Reply *reply = nullptr;
        check("wait", rp_pending_wait(pending, timeout_ns, &reply));
        return Reply(reply);
    }

  private:
    rp_Client *c_ = nullptr;
};

}  // namespace rp

int main(int argc, char **argv) {
    std::string scene = argc > 1 ? argv[1] : "examples/scenes/lane_merge.json";
    std::string service = argc > 2 ? argv[2] : "rp/plan";
    rp_init_logging();
    try {
        rp::Client client(service);
        rp::Reply reply = client.plan_file(scene, 100'000'000, 2'000'000'000);
        const rp_PlanResponse &r = *rp_reply_response(reply.get());
        std::cout << "plan: status=" << rp_status_name(r.status) << " stage=" << unsigned(r.stage)
                  << " degrade=" << rp_degrade_reason_name(r.degrade_reason)
                  << " waypoints=" << r.num_waypoints << " predictions=" << r.num_predictions
                  << " chosen=" << r.chosen_index << " validator=" << rp_validator_name(r.validator)
                  << " rule=" << rp_safety_rule_name(r.validator_rule) << "\n";
        for (unsigned i = 0; i < r.num_predictions && i < 3; ++i) {
            const rp_ActorPrediction &p = r.predictions[i];
            std::cout << "actor " << p.id << ": most likely p=" << p.probability[0]
                      << ((p.from_stack & 1) ? " (a stack mode)" : " (a planner sample)") << "\n";
        }
        std::cout << "cost total=" << r.cost.total << " engine "
                  << double(r.stage_ns[rp_TIMING_TOTAL]) / 1e6 << " ms\n";
        return r.status == rp_STATUS_OK && r.num_waypoints > 0 ? 0 : 1;
    } catch (const rp::Error &e) {
        std::cerr << e.what() << "\n";
        return 1;
    }
}
