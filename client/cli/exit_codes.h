// Exit codes of the shearjam CLI and the error type that carries one to main().
// Scripts rely on these numbers: they are documented in docs/CLIENTS.md and must not change.
#pragma once

#include <grpcpp/support/status.h>

#include <stdexcept>
#include <string>

namespace shearjam::cli {

enum ExitCode : int {
    kOk = 0,
    kInternal = 1,          // a bug or an unexpected daemon answer
    kUsage = 2,             // bad flags, bad spec file, a field the daemon refused (INVALID_ARGUMENT)
    kUnreachable = 3,       // no daemon at the address (UNAVAILABLE)
    kJobFailed = 4,         // the job ended FAILED or CANCELLED
    kNotFound = 5,          // unknown job, state or sweep id
    kUnauthenticated = 6,   // missing or wrong token, or TLS refused
    kDeadline = 7,          // the call ran past --deadline
    kLimit = 8,             // RESOURCE_EXHAUSTED: over a limit of the daemon
    kNotReady = 9,          // FAILED_PRECONDITION: e.g. the results of an unfinished job
    kInterrupted = 130,     // Ctrl-C
};

// An error meant for the user: what went wrong, and what to do about it.
class CliError : public std::runtime_error {
public:
    CliError(int code, const std::string& message, std::string hint = "")
        : std::runtime_error(message), m_code(code), m_hint(std::move(hint)) {}
    int code() const { return m_code; }
    const std::string& hint() const { return m_hint; }

private:
    int m_code;
    std::string m_hint;
};

// Turns a failed gRPC status into a CliError with the matching exit code and a hint.
// `what` names the call, e.g. "submit" or "job 12".
CliError fromStatus(const grpc::Status& status, const std::string& what, const std::string& server);

}  // namespace shearjam::cli
