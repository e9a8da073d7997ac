// Who may call shearjamd: an optional bearer token, checked on every shearjam.v1 call, and the
// server credentials (plaintext, TLS, mutual TLS). Why a check in the handlers and not an
// AuthMetadataProcessor: see docs/RELIABILITY.md "Authentication".
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

namespace shearjam {

struct SecurityOptions {
    std::string token_file;     // empty: no token required
    std::string tls_cert;       // PEM server certificate chain (with tls_key: TLS)
    std::string tls_key;        // PEM private key
    std::string tls_client_ca;  // PEM CA for client certificates (mutual TLS; needs tls_cert)
    bool insecure = false;      // explicitly allow a non-loopback bind with no authentication
};

// True for addresses only this host can reach: 127.0.0.0/8, ::1, localhost, unix sockets.
bool isLoopbackAddress(const std::string& listen);

// Refuses (std::runtime_error with a message naming the flags) a configuration that would expose
// the daemon unauthenticated, or an inconsistent TLS configuration.
void checkSecurity(const std::string& listen, const SecurityOptions& o);

// Reads a token file: surrounding whitespace is dropped; an empty token is refused.
std::string readTokenFile(const std::string& path);

// The credentials for AddListeningPort (reads the PEM files; throws naming the file).
std::shared_ptr<grpc::ServerCredentials> serverCredentials(const SecurityOptions& o);

// Checks `authorization: Bearer <token>` in constant time. Without a token it lets every call through.
class TokenCheck {
public:
    TokenCheck() = default;
    explicit TokenCheck(std::string token) : m_token(std::move(token)) {}
    bool required() const { return !m_token.empty(); }
    // OK, or UNAUTHENTICATED with a message saying what was missing or wrong (never the token).
    grpc::Status check(const grpc::ServerContext* ctx) const;

private:
    std::string m_token;
};

}  // namespace shearjam
