#pragma once
// The viewer's HTTP server (cpp-httplib): the embedded page and the API of docs/viewer.md,
// mapped onto host/viewer/viewer.h. Request handlers parse and check their input, then call
// the Viewer, whose work runs on the render worker; they never touch the renderer.
#include <memory>
#include <string>

#include "host/viewer/viewer.h"

namespace tinviz {

struct ServerOptions {
    std::string host = "127.0.0.1";  // nothing is exposed unless the user says so
    // A port to insist on; unset: 8080, or the next free one up to 8099; 0: any free port.
    std::optional<int> port;
};

class ViewerServer {
public:
    // Binds the socket (tinviz::Error if it cannot); serving starts with run().
    ViewerServer(Viewer& viewer, const ServerOptions& options);
    ~ViewerServer();

    int port() const { return port_; }
    std::string url() const;
    void run();   // serves until stop()
    void stop();  // safe from any thread (not from a signal handler)

private:
    struct Routes;
    Viewer& viewer_;
    std::string host_;
    int port_ = 0;
    std::unique_ptr<Routes> routes_;
};

// The largest request body the server accepts (413 above).
constexpr std::size_t kMaxRequestBytes = std::size_t(1) << 20;

}  // namespace tinviz
