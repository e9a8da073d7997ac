#include "embedded.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdlib>

#include "exit_codes.h"
#include "in_process.h"

namespace shearjam::cli {
namespace {

class InProcess final : public EmbeddedDaemon {
public:
    InProcess(const std::string& db, int workers) : m_daemon(db, workers) {}
    std::shared_ptr<grpc::Channel> channel() override { return m_daemon.channel(); }

private:
    InProcessDaemon m_daemon;
};

}  // namespace

std::unique_ptr<EmbeddedDaemon> EmbeddedDaemon::start(const std::string& db_path, int workers) {
    // The daemon's log must not mix with the CLI's stdout (CSV, tables): warnings and errors only,
    // on stderr. SHEARJAM_LOG=info|debug shows more.
    auto logger = spdlog::stderr_color_mt("shearjamd(embedded)");
    spdlog::set_default_logger(logger);
    const char* level = std::getenv("SHEARJAM_LOG");
    spdlog::set_level(level ? spdlog::level::from_str(level) : spdlog::level::warn);
    try {
        return std::make_unique<InProcess>(db_path, workers);
    } catch (const std::exception& e) {
        throw CliError(kUsage, "cannot start the embedded daemon on " + db_path + ": " + e.what(),
                       "if a shearjamd already uses that file, talk to it with --server; else choose another --db");
    }
}

}  // namespace shearjam::cli
