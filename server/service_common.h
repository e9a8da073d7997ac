// What the shearjam.v1 handler files share (service.cc: jobs and streams; service_results.cc:
// results and states; service_phase.cc: ensembles, phase diagrams, bisection): the error replies,
// the guard every call runs in, paging. Private to the service.
#pragma once

#include <spdlog/spdlog.h>

#include <optional>
#include <string>
#include <vector>

#include "service.h"

namespace shearjam::service_detail {

using grpc::Status;
using grpc::StatusCode;

inline Status invalid(const std::vector<dem::FieldError>& errors) {
    return Status(StatusCode::INVALID_ARGUMENT, dem::describe(errors));
}
inline Status invalid(const std::string& field, const std::string& value, const std::string& allowed) {
    return invalid({dem::FieldError{field, value, allowed}});
}

// Runs a handler body, mapping unexpected exceptions to INTERNAL with the message (logged).
// Every shearjam.v1 call passes here first: the bearer token (auth.h) is checked before the body runs,
// so a rejected call reads and stores nothing.
template <class F>
Status guarded(const ServiceContext& c, const grpc::ServerContext* ctx, const char* rpc, F body) {
    try {
        if (Status a = c.auth.check(ctx); !a.ok()) {
            spdlog::warn("{} from {}: {}", rpc, ctx->peer(), a.error_message());
            return a;
        }
        return body();
    } catch (const DiskFull& e) {
        return Status(StatusCode::RESOURCE_EXHAUSTED, e.what());
    } catch (const SqliteError& e) {
        if ((e.code & 0xff) == SQLITE_FULL) return Status(StatusCode::RESOURCE_EXHAUSTED, c.store.diskFullMessage());
        spdlog::error("{}: database error: {}", rpc, e.what());
        return Status(StatusCode::UNAVAILABLE, std::string("database error: ") + e.what());
    } catch (const std::exception& e) {
        spdlog::error("{}: {}", rpc, e.what());
        return Status(StatusCode::INTERNAL, e.what());
    }
}

// guarded() for a call whose request `validate` first canonicalizes (defaults filled in, on a
// copy): a bad request gets INVALID_ARGUMENT naming every bad field, and the body never runs.
template <class Req, class V, class F>
Status guardedValid(const ServiceContext& c, const grpc::ServerContext* ctx, const char* rpc, const Req& in, V validate,
                    F body) {
    return guarded(c, ctx, rpc, [&]() -> Status {
        Req req = in;
        auto errors = validate(req);
        if (!errors.empty()) return invalid(errors);
        return body(req);
    });
}

inline bool parseToken(const std::string& token, uint64_t& after, const char* field, Status& status) {
    after = 0;
    if (token.empty()) return true;
    try {
        std::size_t used = 0;
        after = std::stoull(token, &used);
        if (used == token.size()) return true;
    } catch (...) {
    }
    status = invalid(field, "'" + token + "'", "a next_page_token from a previous response");
    return false;
}

inline int pageSize(int32_t requested, int32_t fallback) { return requested == 0 ? fallback : requested; }

// A sweep_id field names a sweep: an unknown one is NOT_FOUND (not an empty table that reads "no
// results yet"), another job's id INVALID_ARGUMENT. `row`, if given, gets the sweep's job row.
inline Status requireSweep(JobQueue& queue, uint64_t sweep_id, JobRow* row = nullptr) {
    auto sweep = queue.get(sweep_id);
    if (!sweep) return Status(StatusCode::NOT_FOUND, "sweep_id = " + std::to_string(sweep_id) + " does not exist");
    if (sweep->kind != JobKind::Sweep) return invalid("sweep_id", std::to_string(sweep_id), "the id of a sweep job");
    if (row) *row = std::move(*sweep);
    return Status::OK;
}

// The provenance of what job `job_id` produced (service_results.cc): the recorded one, or, for a
// job that finished before it was recorded, the job's own spec hash and engine version with git
// revision "unknown"; the seed then comes from `seed_hint` (a results row has it) or the specs.
// False for no such job.
bool fillProvenance(Connection& c, uint64_t job_id, v1::Provenance* out, std::optional<uint64_t> seed_hint = {});

}  // namespace shearjam::service_detail
