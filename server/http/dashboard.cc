#include "http/dashboard.h"

#include <arpa/inet.h>
#include <google/protobuf/util/json_util.h>
#include <httplib.h>
#include <netinet/in.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <charconv>
#include <cerrno>
#include <algorithm>
#include <cstring>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>

#include "convert.h"
#include "http/pages.h"
#include "shearjam/v1/shearjam.grpc.pb.h"

namespace shearjam {

namespace v1 = ::shearjam::v1;

namespace {

constexpr const char* kCookie = "shearjam_token";
constexpr auto kCallDeadline = std::chrono::seconds(30);

std::string toJson(const google::protobuf::Message& m) {
    google::protobuf::util::JsonPrintOptions o;
    o.preserve_proto_field_names = true;  // the names the Python client and the proto use
    o.always_print_primitive_fields = true;
    std::string out;
    (void)google::protobuf::util::MessageToJsonString(m, &out, o);
    return out;
}

std::string jsonString(const std::string& s) {
    std::string out = "\"";
    for (char c : s) {
        if (c == '"' || c == '\\') out += '\\', out += c;
        else if (static_cast<unsigned char>(c) < 0x20) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\u%04x", c);
            out += buf;
        } else out += c;
    }
    return out + "\"";
}

// gRPC's status, as the HTTP status a browser and curl understand.
int httpStatus(grpc::StatusCode c) {
    switch (c) {
        case grpc::StatusCode::OK: return 200;
        case grpc::StatusCode::INVALID_ARGUMENT: case grpc::StatusCode::OUT_OF_RANGE: return 400;
        case grpc::StatusCode::UNAUTHENTICATED: return 401;
        case grpc::StatusCode::PERMISSION_DENIED: return 403;
        case grpc::StatusCode::NOT_FOUND: return 404;
        case grpc::StatusCode::FAILED_PRECONDITION: case grpc::StatusCode::ALREADY_EXISTS: return 409;
        case grpc::StatusCode::RESOURCE_EXHAUSTED: return 429;
        case grpc::StatusCode::UNAVAILABLE: return 503;
        case grpc::StatusCode::DEADLINE_EXCEEDED: return 504;
        default: return 500;
    }
}

bool sameToken(const std::string& presented, const std::string& token) {
    // As TokenCheck: the time does not depend on where a wrong token differs.
    if (token.empty()) return false;
    unsigned diff = presented.size() != token.size();
    for (size_t i = 0; i < presented.size(); ++i)
        diff |= static_cast<unsigned char>(presented[i] ^ token[i % token.size()]);
    return diff == 0;
}

// A cookie value may not hold ; , spaces or quotes: everything but [A-Za-z0-9-._~] is %XX.
std::string percentEncode(const std::string& s) {
    static const char* hex = "0123456789ABCDEF";
    std::string out;
    for (unsigned char c : s) {
        if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') out += static_cast<char>(c);
        else out += '%', out += hex[c >> 4], out += hex[c & 15];
    }
    return out;
}

std::string cookieValue(const std::string& header, const std::string& name) {
    size_t pos = 0;
    while (pos < header.size()) {
        size_t end = header.find(';', pos);
        if (end == std::string::npos) end = header.size();
        std::string item = header.substr(pos, end - pos);
        size_t start = item.find_first_not_of(' ');
        if (start != std::string::npos) item = item.substr(start);
        if (item.rfind(name + "=", 0) == 0) return httplib::detail::decode_url(item.substr(name.size() + 1), true);
        pos = end + 1;
    }
    return {};
}

// host and port of "host:port", "[v6]:port"; throws naming the address.
std::pair<std::string, int> splitAddress(const std::string& listen) {
    const size_t colon = listen.rfind(':');
    if (colon == std::string::npos || colon + 1 == listen.size())
        throw std::runtime_error("--http " + listen + ": expected HOST:PORT, e.g. 127.0.0.1:8080");
    std::string host = listen.substr(0, colon);
    if (host.size() > 1 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
    const std::string p = listen.substr(colon + 1);
    if (p.find_first_not_of("0123456789") != std::string::npos || p.size() > 5 || std::stoi(p) > 65535)
        throw std::runtime_error("--http " + listen + ": port " + p + " is out of range: allowed [0, 65535]");
    return {host, std::stoi(p)};
}

// Why a bind failed, asked of the kernel directly (httplib reports only false).
std::string bindError(const std::string& host, int port) {
    int fd = ::socket(host.find(':') != std::string::npos ? AF_INET6 : AF_INET, SOCK_STREAM, 0);
    if (fd < 0) return std::strerror(errno);
    std::string why = "not an address of this host";
    if (host.find(':') == std::string::npos) {
        sockaddr_in a{};
        a.sin_family = AF_INET;
        a.sin_port = htons(static_cast<uint16_t>(port));
        if (::inet_pton(AF_INET, host == "localhost" ? "127.0.0.1" : host.c_str(), &a.sin_addr) == 1 &&
            ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
            why = errno == EADDRINUSE ? "address in use" : std::strerror(errno);
    }
    ::close(fd);
    return why;
}

// Writes to an event stream from its reader's thread, and every `interval` of silence a comment
// line from its own thread; on a failed write (the browser went away) it calls `gone`, which ends
// the reader.
class KeepAlive {
public:
    KeepAlive(httplib::DataSink& sink, std::chrono::milliseconds interval, std::function<void()> gone)
        : m_sink(sink), m_gone(std::move(gone)), m_thread([this, interval] { run(interval); }) {}
    ~KeepAlive() { stop(); }
    KeepAlive(const KeepAlive&) = delete;
    KeepAlive& operator=(const KeepAlive&) = delete;

    bool write(const std::string& text) {
        std::lock_guard<std::mutex> lk(m_mu);
        m_ok = m_ok && m_sink.write(text.data(), text.size());
        m_wrote = true;
        return m_ok;
    }
    void stop() {
        {
            std::lock_guard<std::mutex> lk(m_mu);
            m_stop = true;
        }
        m_cv.notify_all();
        if (m_thread.joinable()) m_thread.join();
    }

private:
    void run(std::chrono::milliseconds interval) {
        std::unique_lock<std::mutex> lk(m_mu);
        while (!m_stop) {
            // Woken early only by stop(); a write in between postpones the comment (not needed).
            if (m_cv.wait_for(lk, interval, [this] { return m_stop; })) break;
            if (m_wrote) {
                m_wrote = false;
                continue;
            }
            static constexpr char kComment[] = ": keepalive\n\n";
            if (m_ok && !m_sink.write(kComment, sizeof kComment - 1)) {
                m_ok = false;
                lk.unlock();
                m_gone();
                lk.lock();
            }
        }
    }

    httplib::DataSink& m_sink;
    std::function<void()> m_gone;
    std::mutex m_mu;
    std::condition_variable m_cv;
    bool m_stop = false, m_ok = true, m_wrote = false;
    std::thread m_thread;  // last: started once the members above exist
};

}  // namespace

struct Dashboard::Impl {
    DashboardOptions o;
    std::unique_ptr<v1::ShearJam::Stub> stub;
    std::string token;  // empty: none required (then the listen address is loopback, checkSecurity)
    bool tls = false;
    std::unique_ptr<httplib::Server> http;
    std::thread thread;
    int port = 0;
    std::mutex mu;
    std::set<grpc::ClientContext*> streams;  // open live streams, cancelled by stop()
    bool stopped = false;

    enum class Auth { ok, missing, wrong };

    std::string presented(const httplib::Request& req) const {
        const std::string h = req.get_header_value("Authorization");
        if (h.rfind("Bearer ", 0) == 0) return h.substr(7);
        return cookieValue(req.get_header_value("Cookie"), kCookie);
    }

    Auth auth(const httplib::Request& req) const {
        if (token.empty()) return Auth::ok;
        const std::string p = presented(req);
        if (p.empty()) return Auth::missing;
        return sameToken(p, token) ? Auth::ok : Auth::wrong;
    }

    // The caller's token goes on to the service, which checks it again (the API's own rule).
    void prepare(grpc::ClientContext& ctx, const httplib::Request& req, bool deadline) const {
        if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + presented(req));
        if (deadline) ctx.set_deadline(std::chrono::system_clock::now() + kCallDeadline);
    }

    void page(httplib::Response& res, int status, std::string html) {
        res.status = status;
        res.set_content(std::move(html), "text/html; charset=utf-8");
    }

    void json(httplib::Response& res, const grpc::Status& st, const std::string& body) {
        res.status = httpStatus(st.error_code());
        if (st.ok()) res.set_content(body, "application/json");
        else res.set_content("{\"error\": " + jsonString(st.error_message()) + ", \"code\": " +
                                 std::to_string(st.error_code()) + "}", "application/json");
    }

    // The API routes: one unary call made for `req` (its token passed on), its reply as JSON.
    template <class Req, class Reply>
    void answer(const httplib::Request& req, httplib::Response& res,
                grpc::Status (v1::ShearJam::Stub::*rpc)(grpc::ClientContext*, const Req&, Reply*), const Req& r) {
        grpc::ClientContext ctx;
        prepare(ctx, req, true);
        Reply reply;
        const auto st = ((*stub).*rpc)(&ctx, r, &reply);
        json(res, st, toJson(reply));
    }

    // An API route whose path's one number is the request's id (`set_id`: job_id, sweep_id).
    template <class Req, class Reply>
    httplib::Server::Handler byId(grpc::Status (v1::ShearJam::Stub::*rpc)(grpc::ClientContext*, const Req&, Reply*),
                                  void (Req::*set_id)(uint64_t)) {
        return guarded(false, [this, rpc, set_id](const httplib::Request& req, httplib::Response& res) {
            Req r;
            (r.*set_id)(std::stoull(req.matches[1]));
            answer(req, res, rpc, r);
        });
    }

    // Every page of a paged call, its `rows` gathered into one reply (the queue page shows the whole
    // queue); the first failing page's status answers instead.
    template <class Req, class Reply, class Row>
    void answerAllPages(const httplib::Request& req, httplib::Response& res,
                        grpc::Status (v1::ShearJam::Stub::*rpc)(grpc::ClientContext*, const Req&, Reply*), Req r,
                        google::protobuf::RepeatedPtrField<Row>* (Reply::*rows)()) {
        Reply all;
        grpc::Status st;
        do {
            grpc::ClientContext ctx;
            prepare(ctx, req, true);
            Reply page;
            st = ((*stub).*rpc)(&ctx, r, &page);
            if (!st.ok()) break;
            for (auto& row : *(page.*rows)()) *(all.*rows)()->Add() = std::move(row);
            r.set_page_token(page.next_page_token());
        } while (!r.page_token().empty());
        json(res, st, toJson(all));
    }

    // Wraps a handler: the token rule first (a 401 page with the login form, or JSON for /api).
    httplib::Server::Handler guarded(bool html, httplib::Server::Handler h) {
        return [this, html, h](const httplib::Request& req, httplib::Response& res) {
            const Auth a = auth(req);
            if (a == Auth::ok) return h(req, res);
            const std::string why = a == Auth::missing ? "this dashboard needs the daemon's token"
                                                       : "wrong token: it is not this daemon's";
            res.set_header("WWW-Authenticate", "Bearer realm=\"shearjamd\"");
            if (html) page(res, 401, loginPage(why, req.path));
            else json(res, grpc::Status(grpc::StatusCode::UNAUTHENTICATED, why), "");
        };
    }

    // A page about one job: it must exist (and be a sweep for /sweep); else a page saying so.
    bool jobOr404(const httplib::Request& req, httplib::Response& res, uint64_t id, v1::Job* job) {
        grpc::ClientContext ctx;
        prepare(ctx, req, true);
        v1::GetJobRequest r;
        r.set_job_id(id);
        const grpc::Status st = stub->GetJob(&ctx, r, job);
        if (st.ok()) return true;
        page(res, httpStatus(st.error_code()), errorPage(httpStatus(st.error_code()), "job " + std::to_string(id),
                                                          st.error_message()));
        return false;
    }

    template <class Request, class Reply, class Open>
    void sse(const httplib::Request& req, httplib::Response& res, Request request, Open open) {
        auto ctx = std::make_shared<grpc::ClientContext>();
        prepare(*ctx, req, false);
        {
            std::lock_guard<std::mutex> lk(mu);
            if (stopped) return page(res, 503, errorPage(503, "stopping", "the daemon is stopping"));
            // Each open stream holds an HTTP thread; half of them stay for pages and /api calls.
            const size_t cap = static_cast<size_t>(std::max(1, o.threads / 2));
            if (streams.size() >= cap)
                return json(res, grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                                              "too many live streams open on this dashboard (" + std::to_string(cap) +
                                                  "): close a page, or raise the limit"), "");
            streams.insert(ctx.get());
        }
        res.set_header("Cache-Control", "no-cache");
        res.set_chunked_content_provider(
            "text/event-stream",
            [this, ctx, request, open](size_t, httplib::DataSink& sink) {
                auto reader = open(ctx.get(), request);
                // The reader blocks while the job is idle, so a second thread sends the keepalive
                // comments (SSE: a line starting with ':' is ignored by EventSource); one mutex
                // keeps each chunk whole.
                KeepAlive keep(sink, o.keepalive, [ctx] { ctx->TryCancel(); });
                Reply msg;
                while (reader->Read(&msg)) {
                    if (!keep.write("data: " + toJson(msg) + "\n\n")) {
                        ctx->TryCancel();  // the browser went away
                        break;
                    }
                }
                const grpc::Status st = reader->Finish();
                keep.stop();
                const std::string end = "event: end\ndata: {\"code\": " + std::to_string(st.error_code()) +
                                        ", \"error\": " + jsonString(st.error_message()) + "}\n\n";
                sink.write(end.data(), end.size());
                sink.done();
                return true;
            },
            [this, ctx](bool) {
                std::lock_guard<std::mutex> lk(mu);
                streams.erase(ctx.get());
            });
    }

    void routes();
};

void Dashboard::Impl::routes() {
    auto& s = *http;
    s.Get("/login", [this](const httplib::Request& req, httplib::Response& res) {
        page(res, 200, loginPage("", req.has_param("next") ? req.get_param_value("next") : "/"));
    });
    s.Post("/login", [this](const httplib::Request& req, httplib::Response& res) {
        const std::string t = req.get_param_value("token");
        std::string next = req.has_param("next") ? req.get_param_value("next") : "/";
        if (next.empty() || next[0] != '/' || next.rfind("//", 0) == 0) next = "/";  // no open redirect
        if (!token.empty() && !sameToken(t, token)) return page(res, 401, loginPage("wrong token: it is not this daemon's", next));
        // A session cookie (no expiry): the browser forgets it when it closes. HttpOnly: no script reads it.
        res.set_header("Set-Cookie", std::string(kCookie) + "=" + percentEncode(t) +
                                         "; Path=/; HttpOnly; SameSite=Strict" + (tls ? "; Secure" : ""));
        res.status = 303;
        res.set_header("Location", next);
    });
    s.Get("/static/app.js", [](const httplib::Request&, httplib::Response& res) {
        res.set_content(appScript(), "text/javascript; charset=utf-8");
    });
    s.Get("/", guarded(true, [this](const httplib::Request&, httplib::Response& res) { page(res, 200, queuePage()); }));
    s.Get(R"(/job/(\d{1,19}))", guarded(true, [this](const httplib::Request& req, httplib::Response& res) {
        v1::Job job;
        const uint64_t id = std::stoull(req.matches[1]);
        if (!jobOr404(req, res, id, &job)) return;
        if (job.kind() == v1::JOB_KIND_SWEEP) {
            res.status = 303;
            res.set_header("Location", "/sweep/" + std::to_string(id));
            return;
        }
        page(res, 200, jobPage(id));
    }));
    s.Get(R"(/sweep/(\d{1,19}))", guarded(true, [this](const httplib::Request& req, httplib::Response& res) {
        v1::Job job;
        const uint64_t id = std::stoull(req.matches[1]);
        if (!jobOr404(req, res, id, &job)) return;
        if (job.kind() != v1::JOB_KIND_SWEEP)
            return page(res, 404, errorPage(404, "job " + std::to_string(id), "job " + std::to_string(id) +
                                                                                  " is not a sweep; see /job/" + std::to_string(id)));
        page(res, 200, sweepPage(id));
    }));
    s.Get(R"(/(job|sweep)/([^/]*))", guarded(true, [this](const httplib::Request& req, httplib::Response& res) {
        page(res, 400, errorPage(400, "bad job id", "job id = '" + std::string(req.matches[2]) +
                                                        "' is not a job id: allowed a whole number, e.g. /job/12"));
    }));

    s.Get("/api/info", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        answer(req, res, &v1::ShearJam::Stub::GetServerInfo, v1::GetServerInfoRequest{});
    }));
    s.Get("/api/jobs", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        v1::ListJobsRequest r;
        r.set_page_size(1000);
        if (req.has_param("parent")) r.set_parent_id(std::stoull("0" + req.get_param_value("parent")));
        answerAllPages(req, res, &v1::ShearJam::Stub::ListJobs, r, &v1::ListJobsResponse::mutable_jobs);
    }));
    s.Get(R"(/api/jobs/(\d{1,19}))", byId(&v1::ShearJam::Stub::GetJob, &v1::GetJobRequest::set_job_id));
    s.Post(R"(/api/jobs/(\d{1,19})/cancel)", byId(&v1::ShearJam::Stub::CancelJob, &v1::CancelJobRequest::set_job_id));
    // ?priority=P (or the same as a form field): SetPriority, whose own checks (range, state) answer.
    s.Post(R"(/api/jobs/(\d{1,19})/priority)", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        const std::string text = req.get_param_value("priority");
        int priority = 0;
        const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), priority);
        if (text.empty() || ec != std::errc() || end != text.data() + text.size())
            return json(res, grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                          "priority = '" + text + "' is not a whole number: allowed " +
                                              describeRange(apiLimit("SubmitJobRequest.priority"))), "");
        v1::SetPriorityRequest r;
        r.set_job_id(std::stoull(req.matches[1]));
        r.set_priority(priority);
        answer(req, res, &v1::ShearJam::Stub::SetPriority, r);
    }));
    s.Get("/api/results", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        v1::QueryResultsRequest r;
        if (req.has_param("sweep")) r.set_sweep_id(std::stoull("0" + req.get_param_value("sweep")));
        r.set_include_cycles(req.get_param_value("cycles") == "1");
        answerAllPages(req, res, &v1::ShearJam::Stub::QueryResults, r, &v1::QueryResultsResponse::mutable_rows);
    }));
    s.Get(R"(/api/phase/(\d{1,19}))", byId(&v1::ShearJam::Stub::GetPhaseDiagram, &v1::GetPhaseDiagramRequest::set_sweep_id));
    s.Get(R"(/api/ensemble/(\d{1,19}))", byId(&v1::ShearJam::Stub::QueryEnsemble, &v1::QueryEnsembleRequest::set_sweep_id));
    s.Get(R"(/state/(\d{1,19}))", guarded(true, [this](const httplib::Request& req, httplib::Response& res) {
        grpc::ClientContext ctx;
        prepare(ctx, req, true);
        v1::GetForceChainsRequest r;
        const uint64_t id = std::stoull(req.matches[1]);
        r.mutable_state()->set_state_id(id);
        v1::GetForceChainsResponse fc;
        const auto st = stub->GetForceChains(&ctx, r, &fc);
        if (!st.ok())
            return page(res, httpStatus(st.error_code()),
                        errorPage(httpStatus(st.error_code()), "state " + std::to_string(id), st.error_message()));
        page(res, 200, statePage(id));
    }));
    s.Get(R"(/state/([^/]*))", guarded(true, [this](const httplib::Request& req, httplib::Response& res) {
        page(res, 400, errorPage(400, "bad state id", "state id = '" + std::string(req.matches[1]) +
                                                          "' is not a state id: allowed a whole number, e.g. /state/3"));
    }));
    s.Get(R"(/api/forces/(\d{1,19}))", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        v1::GetForceChainsRequest r;
        r.mutable_state()->set_state_id(std::stoull(req.matches[1]));
        answer(req, res, &v1::ShearJam::Stub::GetForceChains, r);
    }));
    // Downloads: the LAMMPS data file and the dump frame, as `shearjam state ID --lammps|--dump` writes them.
    s.Get(R"(/api/states/(\d{1,19})/(lammps|dump))", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        grpc::ClientContext ctx;
        prepare(ctx, req, true);
        const std::string id = req.matches[1], kind = req.matches[2];
        v1::GetStateRequest r;
        r.mutable_state()->set_state_id(std::stoull(id));
        r.set_format(kind == "lammps" ? v1::STATE_FORMAT_LAMMPS_DATA : v1::STATE_FORMAT_LAMMPS_DUMP);
        v1::GetStateResponse st_reply;
        const auto st = stub->GetState(&ctx, r, &st_reply);
        if (!st.ok()) return json(res, st, "");
        res.set_header("Content-Disposition", "attachment; filename=\"state_" + id + (kind == "lammps" ? ".data\"" : ".dump\""));
        res.set_content(kind == "lammps" ? st_reply.lammps_data() : st_reply.lammps_dump(), "text/plain; charset=utf-8");
    }));
    // Live: the loop replayed from from_seq then followed (StreamLoop), and a job's events (WatchJob).
    s.Get(R"(/events/loop/(\d{1,19}))", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        v1::StreamLoopRequest r;
        r.set_job_id(std::stoull(req.matches[1]));
        if (req.has_param("from")) r.set_from_seq(std::stoull("0" + req.get_param_value("from")));
        sse<v1::StreamLoopRequest, v1::LoopSample>(req, res, r, [this](grpc::ClientContext* c, const v1::StreamLoopRequest& q) {
            return stub->StreamLoop(c, q);
        });
    }));
    s.Get(R"(/events/job/(\d{1,19}))", guarded(false, [this](const httplib::Request& req, httplib::Response& res) {
        v1::WatchJobRequest r;
        r.set_job_id(std::stoull(req.matches[1]));
        sse<v1::WatchJobRequest, v1::JobEvent>(req, res, r, [this](grpc::ClientContext* c, const v1::WatchJobRequest& q) {
            return stub->WatchJob(c, q);
        });
    }));
    s.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
        if (res.status == 404 && res.body.empty())
            page(res, 404, errorPage(404, "not found", "no page at " + req.path + "; the queue is at /"));
    });
}

Dashboard::Dashboard(std::shared_ptr<grpc::Channel> channel, DashboardOptions options)
    : m_impl(std::make_unique<Impl>()) {
    m_impl->o = std::move(options);
    m_impl->stub = v1::ShearJam::NewStub(std::move(channel));
}

Dashboard::~Dashboard() { stop(); }

void Dashboard::checkOptions(const DashboardOptions& o) {
    splitAddress(o.listen);
    // The gRPC port's rules (auth.h): beyond loopback only with a token or TLS, or --insecure.
    try {
        checkSecurity(o.listen, o.security);
    } catch (const std::exception& e) {
        throw std::runtime_error(std::string("--http: ") + e.what());
    }
}

void Dashboard::start() {
    Impl& d = *m_impl;
    checkOptions(d.o);
    const auto [host, port] = splitAddress(d.o.listen);
    if (!d.o.security.token_file.empty()) d.token = readTokenFile(d.o.security.token_file);
    if (!d.o.security.tls_cert.empty()) {
        d.tls = true;
        d.http = std::make_unique<httplib::SSLServer>(
            d.o.security.tls_cert.c_str(), d.o.security.tls_key.c_str(),
            d.o.security.tls_client_ca.empty() ? nullptr : d.o.security.tls_client_ca.c_str());
        if (!d.http->is_valid())
            throw std::runtime_error("--http: cannot use --tls-cert " + d.o.security.tls_cert + " / --tls-key " +
                                     d.o.security.tls_key + " for HTTPS");
    } else {
        d.http = std::make_unique<httplib::Server>();
    }
    const int threads = d.o.threads;
    d.http->new_task_queue = [threads] { return new httplib::ThreadPool(static_cast<size_t>(threads)); };
    // SO_REUSEADDR only: httplib's default adds SO_REUSEPORT, which lets a second daemon share the
    // port and answer half the requests (issue 11.2, the same trap as gRPC's).
    d.http->set_socket_options([](socket_t sock) {
        int yes = 1;
        ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    });
    d.routes();
    if (port == 0) {
        d.port = d.http->bind_to_any_port(host);
        if (d.port <= 0) throw std::runtime_error("--http " + d.o.listen + ": cannot bind: " + bindError(host, 0));
    } else {
        if (!d.http->bind_to_port(host, port))
            throw std::runtime_error("--http " + d.o.listen + ": cannot bind port " + std::to_string(port) + ": " +
                                     bindError(host, port));
        d.port = port;
    }
    d.thread = std::thread([&d] { d.http->listen_after_bind(); });
    spdlog::info("dashboard on {}://{}:{}/{}", d.tls ? "https" : "http", host, d.port,
                 d.token.empty() ? "" : " (token required)");
}

void Dashboard::stop() {
    Impl& d = *m_impl;
    {
        std::lock_guard<std::mutex> lk(d.mu);
        if (d.stopped) return;
        d.stopped = true;
        for (auto* c : d.streams) c->TryCancel();
    }
    if (d.http) d.http->stop();
    if (d.thread.joinable()) d.thread.join();
}

int Dashboard::port() const { return m_impl->port; }

}  // namespace shearjam
