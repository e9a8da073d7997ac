#include "connection.h"

#include <cstdlib>
#include <iostream>

#include "embedded.h"
#include "exit_codes.h"
#include "values.h"

namespace shearjam::cli {
namespace {

std::string readFile(const std::string& path, const std::string& flag) {
    return readFileNamed(path, flag + " = " + path, "give the path of a PEM file");
}

std::shared_ptr<grpc::Channel> makeChannel(const std::string& address, const ConnectionOptions& o) {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(256 << 20);  // states of large N come back in one message
    std::shared_ptr<grpc::ChannelCredentials> creds;
    if (!o.tls_ca.empty() || !o.tls_cert.empty()) {
        grpc::SslCredentialsOptions ssl;
        if (!o.tls_ca.empty()) ssl.pem_root_certs = readFile(o.tls_ca, "--tls-ca");
        if (!o.tls_cert.empty()) {
            if (o.tls_key.empty()) throw CliError(kUsage, "--tls-cert needs --tls-key (the client certificate's key)");
            ssl.pem_cert_chain = readFile(o.tls_cert, "--tls-cert");
            ssl.pem_private_key = readFile(o.tls_key, "--tls-key");
        }
        creds = grpc::SslCredentials(ssl);
    } else {
        creds = grpc::InsecureChannelCredentials();
    }
    return grpc::CreateCustomChannel(address, creds, args);
}

bool answers(const std::shared_ptr<grpc::Channel>& ch, std::chrono::milliseconds wait) {
    return ch->WaitForConnected(std::chrono::system_clock::now() + wait);
}

}  // namespace

std::unique_ptr<Connection> Connection::open(const ConnectionOptions& o) {
    std::unique_ptr<Connection> c(new Connection());
    c->m_options = o;
    if (!o.server.empty()) {
        // A named server: never fall back to an embedded one (the user asked for that daemon).
        c->m_channel = makeChannel(o.server, o);
        c->m_description = o.server;
    } else {
        // $SHEARJAM_DEFAULT_SERVER moves the probed address (tests use it on a shared machine).
        const char* env = std::getenv("SHEARJAM_DEFAULT_SERVER");
        const std::string probe = env && *env ? env : kDefaultServer;
        auto ch = makeChannel(probe, o);
        if (answers(ch, std::chrono::milliseconds(400))) {
            c->m_channel = ch;
            c->m_description = probe;
        } else if (o.no_embedded) {
            throw CliError(kUnreachable, "no daemon answered at " + probe,
                           "start one with `shearjamd`, name one with --server, or drop --no-embedded");
        } else {
            c->m_embedded = EmbeddedDaemon::start(o.db, o.workers);
            c->m_channel = c->m_embedded->channel();
            c->m_description = "embedded daemon on " + o.db;
            if (!o.quiet)
                std::cerr << "shearjam: no daemon at " << probe << "; running an embedded one on " << o.db
                          << " (jobs run only while this command runs)\n";
        }
    }
    c->m_stub = ::shearjam::v1::ShearJam::NewStub(c->m_channel);
    return c;
}

Connection::~Connection() {
    // The stub and channel go before the daemon they talk to.
    m_stub.reset();
    m_channel.reset();
    m_embedded.reset();
}

std::unique_ptr<grpc::ClientContext> Connection::context(bool stream) const {
    auto ctx = std::make_unique<grpc::ClientContext>();
    if (!m_options.token.empty()) ctx->AddMetadata("authorization", "Bearer " + m_options.token);
    if (!stream && m_options.deadline_s > 0)
        ctx->set_deadline(std::chrono::system_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(m_options.deadline_s * 1000)));
    return ctx;
}

void Connection::check(const grpc::Status& status, const std::string& what) const {
    if (!status.ok()) throw fromStatus(status, what, m_options.server.empty() ? kDefaultServer : m_options.server);
}

}  // namespace shearjam::cli
