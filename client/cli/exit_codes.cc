#include "exit_codes.h"

namespace shearjam::cli {

CliError fromStatus(const grpc::Status& status, const std::string& what, const std::string& server) {
    const std::string msg = what + ": " + status.error_message();
    switch (status.error_code()) {
    case grpc::StatusCode::INVALID_ARGUMENT:
        return CliError(kUsage, msg, "fix the value named above; `shearjam <command> --help` lists the flags");
    case grpc::StatusCode::NOT_FOUND:
        return CliError(kNotFound, msg, "`shearjam list` shows the jobs this daemon knows");
    case grpc::StatusCode::UNAVAILABLE:
        return CliError(kUnreachable, what + ": no daemon answered at " + server + " (" + status.error_message() + ")",
                        "start one with `shearjamd --listen " + server +
                            "`, or leave out --server to run an embedded daemon on ./shearjam.db; if the daemon "
                            "uses TLS, give --tls-ca (and --tls-cert/--tls-key for mutual TLS)");
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
        return CliError(kUnauthenticated, msg, "pass the daemon's token with --token (or $SHEARJAM_TOKEN)");
    case grpc::StatusCode::DEADLINE_EXCEEDED:
        return CliError(kDeadline, msg, "the daemon did not answer in time; raise --deadline (seconds)");
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
        return CliError(kLimit, msg, "the request exceeds a limit of the daemon; `shearjam info` shows them");
    case grpc::StatusCode::FAILED_PRECONDITION:
        return CliError(kNotReady, msg, "wait for the job with `shearjam watch ID`");
    case grpc::StatusCode::CANCELLED:
        return CliError(kInterrupted, msg);
    default:
        return CliError(kInternal, msg + " (gRPC status " + std::to_string(status.error_code()) + ")");
    }
}

}  // namespace shearjam::cli
