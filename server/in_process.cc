#include "in_process.h"

#include "server.h"

namespace shearjam {

InProcessDaemon::InProcessDaemon(const std::string& db_path, int workers) {
    ServerOptions o;
    o.listen = "";  // no port: only this process talks to it
    o.db = db_path;
    if (workers > 0) o.workers = workers;
    m_server = std::make_unique<Server>(o);
    m_server->start();
}

InProcessDaemon::~InProcessDaemon() { m_server->stop(); }

std::shared_ptr<grpc::Channel> InProcessDaemon::channel() { return m_server->inProcessChannel(); }

}  // namespace shearjam
