#include "auth.h"

#include <arpa/inet.h>
#include <sys/stat.h>

#include <spdlog/spdlog.h>

#include <fstream>
#include <sstream>
#include <stdexcept>

namespace shearjam {

namespace {

std::string readFile(const std::string& path, const char* flag) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error(std::string(flag) + " " + path + ": cannot read the file");
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

std::string hostOf(const std::string& listen) {
    if (!listen.empty() && listen.front() == '[') {
        auto end = listen.find(']');
        return end == std::string::npos ? listen : listen.substr(1, end - 1);
    }
    auto colon = listen.rfind(':');
    return colon == std::string::npos ? listen : listen.substr(0, colon);
}

}  // namespace

bool isLoopbackAddress(const std::string& listen) {
    if (listen.rfind("unix:", 0) == 0 || listen.rfind("unix-abstract:", 0) == 0) return true;
    std::string host = hostOf(listen);
    if (host.rfind("ipv4:", 0) == 0) host = host.substr(5);
    if (host.rfind("ipv6:", 0) == 0) host = host.substr(5);
    if (host == "localhost") return true;
    in_addr v4{};
    if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
    in6_addr v6{};
    if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
    return false;  // a host name or a wildcard (0.0.0.0, [::]) may be reachable from elsewhere
}

void checkSecurity(const std::string& listen, const SecurityOptions& o) {
    if (o.tls_cert.empty() != o.tls_key.empty())
        throw std::runtime_error("--tls-cert and --tls-key go together (the server certificate and its private key)");
    if (!o.tls_client_ca.empty() && o.tls_cert.empty())
        throw std::runtime_error("--tls-client-ca (mutual TLS) needs --tls-cert and --tls-key");
    if (listen.empty() || isLoopbackAddress(listen)) return;
    // Mutual TLS authenticates each client by its certificate, so it is enough on its own.
    if (!o.token_file.empty() || !o.tls_client_ca.empty() || o.insecure) {
        if (o.insecure && o.token_file.empty() && o.tls_client_ca.empty())
            spdlog::warn("--insecure: serving {} without authentication; anyone who can reach it can submit and cancel jobs",
                         listen);
        return;
    }
    throw std::runtime_error("refusing to listen on " + listen +
                             ", which is not a loopback address, without authentication: pass --token-file FILE "
                             "(bearer token; add --tls-cert/--tls-key so that it is not sent in clear), "
                             "--tls-client-ca FILE (mutual TLS), or --insecure to accept the risk");
}

std::string readTokenFile(const std::string& path) {
    std::string s = readFile(path, "--token-file");
    auto b = s.find_first_not_of(" \t\r\n"), e = s.find_last_not_of(" \t\r\n");
    if (b == std::string::npos) throw std::runtime_error("--token-file " + path + ": the file holds no token");
    s = s.substr(b, e - b + 1);
    if (s.find_first_of(" \t\r\n") != std::string::npos)
        throw std::runtime_error("--token-file " + path + ": the token must be one line without spaces");
    struct stat st{};
    if (stat(path.c_str(), &st) == 0 && (st.st_mode & (S_IRWXG | S_IRWXO)))
        spdlog::warn("--token-file {}: readable by group or others (chmod 600 it)", path);
    return s;
}

std::shared_ptr<grpc::ServerCredentials> serverCredentials(const SecurityOptions& o) {
    if (o.tls_cert.empty()) return grpc::InsecureServerCredentials();
    grpc::SslServerCredentialsOptions ssl(o.tls_client_ca.empty()
                                              ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                              : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    ssl.pem_key_cert_pairs.push_back({readFile(o.tls_key, "--tls-key"), readFile(o.tls_cert, "--tls-cert")});
    if (!o.tls_client_ca.empty()) ssl.pem_root_certs = readFile(o.tls_client_ca, "--tls-client-ca");
    return grpc::SslServerCredentials(ssl);
}

grpc::Status TokenCheck::check(const grpc::ServerContext* ctx) const {
    if (m_token.empty()) return grpc::Status::OK;
    const auto& md = ctx->client_metadata();
    auto it = md.find("authorization");
    if (it == md.end())
        return {grpc::StatusCode::UNAUTHENTICATED, "this shearjamd needs a bearer token: send 'authorization: Bearer <token>'"};
    std::string_view v(it->second.data(), it->second.size());
    constexpr std::string_view kPrefix = "Bearer ";
    if (v.substr(0, kPrefix.size()) != kPrefix)
        return {grpc::StatusCode::UNAUTHENTICATED, "the authorization metadata must read 'Bearer <token>'"};
    v.remove_prefix(kPrefix.size());
    // Constant time in the token's content, so that timing does not reveal a matching prefix.
    unsigned char diff = v.size() == m_token.size() ? 0 : 1;
    for (std::size_t k = 0; k < v.size(); ++k)
        diff |= static_cast<unsigned char>(v[k] ^ m_token[k % m_token.size()]);
    if (diff != 0) return {grpc::StatusCode::UNAUTHENTICATED, "wrong bearer token"};
    return grpc::Status::OK;
}

}  // namespace shearjam
