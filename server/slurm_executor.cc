#include "slurm_executor.h"

#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <sstream>

#include "worker_service.h"

namespace shearjam {

CommandResult runCommand(const std::vector<std::string>& argv) {
    CommandResult r;
    int fds[2];
    if (argv.empty() || ::pipe(fds) != 0) return r;
    pid_t pid = ::fork();
    if (pid < 0) {
        ::close(fds[0]);
        ::close(fds[1]);
        return r;
    }
    if (pid == 0) {
        ::dup2(fds[1], 1);
        ::dup2(fds[1], 2);
        ::close(fds[0]);
        ::close(fds[1]);
        std::vector<char*> args;
        for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
        args.push_back(nullptr);
        ::execvp(args[0], args.data());
        std::fprintf(stderr, "cannot run %s\n", args[0]);
        ::_exit(127);
    }
    ::close(fds[1]);
    char buf[4096];
    ssize_t k;
    while ((k = ::read(fds[0], buf, sizeof buf)) > 0) r.output.append(buf, static_cast<std::size_t>(k));
    ::close(fds[0]);
    int st = 0;
    ::waitpid(pid, &st, 0);
    r.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
    return r;
}

SlurmExecutor::SlurmExecutor(JobQueue& queue, SlurmOptions options) : m_queue(queue), m_options(std::move(options)) {
    char host[256] = {0};
    ::gethostname(host, sizeof host - 1);
    m_prefix = std::string("slurm-executor/") + host + "/" + std::to_string(::getpid()) + "/";
    if (m_options.max_parallel < 1) m_options.max_parallel = 1;
    if (m_options.max_array < 1) m_options.max_array = 1;
}

SlurmExecutor::~SlurmExecutor() { shutdown(); }

void SlurmExecutor::start() {
    runCommand({"true"});  // fork once before threads multiply (cheap sanity of fork/exec)
    m_thread = std::thread([this] { loop(); });
}

void SlurmExecutor::wake() {
    {
        std::lock_guard lock(m_mutex);
        ++m_wakes;
    }
    m_cv.notify_all();
}

void SlurmExecutor::cancel(uint64_t) {}

int SlurmExecutor::runningCount() const {
    std::lock_guard lock(m_mutex);
    int n = 0;
    for (const auto& [id, tasks] : m_arrays) n += tasks;
    return n;
}

std::vector<std::string> SlurmExecutor::sbatchCommand(int n) const {
    const auto& o = m_options;
    std::vector<std::string> cmd{"sbatch", "--parsable", "--job-name=shearjam-worker",
                                 "--array=0-" + std::to_string(n - 1) + "%" + std::to_string(o.max_parallel),
                                 "--cpus-per-task=" + std::to_string(o.cpus_per_task), "--time=" + o.time_limit};
    if (!o.partition.empty()) cmd.push_back("--partition=" + o.partition);
    if (!o.log_dir.empty()) cmd.push_back("--output=" + o.log_dir + "/shearjam-worker-%A_%a.out");
    std::string exports = "ALL,SHEARJAM_SERVER=" + o.server_address + ",SHEARJAM_TOKEN_FILE=" + o.token_file;
    if (!o.worker.empty()) exports += ",SHEARJAM_WORKER=" + o.worker;
    if (!o.tls_ca.empty()) exports += ",SHEARJAM_TLS_CA=" + o.tls_ca;
    cmd.push_back("--export=" + exports);
    std::istringstream extra(o.extra_args);
    for (std::string a; extra >> a;) cmd.push_back(a);
    cmd.push_back(o.batch_script);
    return cmd;
}

int SlurmExecutor::runnableCount() {
    auto r = m_queue.store().read();
    return static_cast<int>(records::runnableCount(*r));
}

int SlurmExecutor::leasedCount() {
    auto r = m_queue.store().read();
    return static_cast<int>(records::leasedCount(*r, WorkerService::kOwnerPrefix));
}

void SlurmExecutor::pollSlurm() {
    std::vector<std::string> ids;
    {
        std::lock_guard lock(m_mutex);
        for (const auto& [id, n] : m_arrays) ids.push_back(id);
    }
    m_last_poll = std::chrono::steady_clock::now();
    if (ids.empty()) return;
    std::string list;
    for (const auto& id : ids) list += (list.empty() ? "" : ",") + id;
    // One squeue for all our arrays; -r lists each task. %F is the array's job id.
    CommandResult r = runCommand({"squeue", "-h", "-r", "-o", "%F %T", "--jobs=" + list});
    std::map<std::string, int> alive;
    if (r.status != 0) {
        // squeue refuses a list of ids it no longer knows at all ("Invalid job id"): all finished.
        if (r.output.find("Invalid job id") == std::string::npos) {
            spdlog::warn("squeue failed ({}): {}", r.status, r.output);
            return;
        }
    } else {
        std::istringstream in(r.output);
        for (std::string line; std::getline(in, line);) {
            std::istringstream ls(line);
            std::string id, state;
            if (!(ls >> id >> state)) continue;
            if (state == "PENDING" || state == "RUNNING" || state == "CONFIGURING" || state == "COMPLETING" ||
                state == "REQUEUED" || state == "SUSPENDED" || state == "RESIZING")
                ++alive[id];
        }
    }
    std::lock_guard lock(m_mutex);
    for (auto it = m_arrays.begin(); it != m_arrays.end();) {
        auto a = alive.find(it->first);
        if (a == alive.end()) {
            spdlog::info("slurm array {}: finished", it->first);
            it = m_arrays.erase(it);
        } else {
            it->second = a->second;
            ++it;
        }
    }
}

void SlurmExecutor::submit(int n) {
    auto cmd = sbatchCommand(n);
    std::string line;
    for (const auto& a : cmd) line += a + " ";
    CommandResult r = runCommand(cmd);
    if (r.status != 0) {
        spdlog::error("sbatch failed ({}): {} -- {}", r.status, r.output, line);
        return;
    }
    std::string id = r.output.substr(0, r.output.find_first_of(";\n"));
    spdlog::info("slurm array {}: submitted {} worker(s), at most {} at once", id, n, m_options.max_parallel);
    std::lock_guard lock(m_mutex);
    m_arrays[id] = n;
}

void SlurmExecutor::loop() {
    while (true) {
        uint64_t wakes;
        {
            std::lock_guard lock(m_mutex);
            if (m_stop) return;
            wakes = m_wakes;
        }
        try {
            if (std::chrono::steady_clock::now() - m_last_poll >= m_options.poll_interval) pollSlurm();
            // Workers still pending or free (alive but without a lease) will take runnable jobs;
            // submit workers only for the rest.
            int runnable = runnableCount();
            int free_workers = runningCount() - leasedCount();
            int need = std::min(runnable - std::max(0, free_workers), m_options.max_array);
            if (need > 0) submit(need);
        } catch (const std::exception& e) {
            spdlog::error("slurm executor: {}", e.what());
        }
        std::unique_lock lock(m_mutex);
        // Wake on new work, otherwise look again at the poll interval.
        m_cv.wait_for(lock, m_options.poll_interval, [&] { return m_stop || m_wakes != wakes; });
    }
}

void SlurmExecutor::shutdown() {
    std::vector<std::string> ids;
    {
        std::lock_guard lock(m_mutex);
        if (m_stop && !m_thread.joinable()) return;
        m_stop = true;
        for (const auto& [id, n] : m_arrays) ids.push_back(id);
        m_arrays.clear();
    }
    m_cv.notify_all();
    if (m_thread.joinable()) m_thread.join();
    if (!ids.empty()) {
        std::vector<std::string> cmd{"scancel"};
        cmd.insert(cmd.end(), ids.begin(), ids.end());
        CommandResult r = runCommand(cmd);
        spdlog::info("slurm: cancelled array(s) {} ({})", fmt::join(ids, ","), r.status);
    }
}

}  // namespace shearjam
