// tinviz view: the interactive tool — a local web server with the renderer behind it, and a
// page (embedded in the binary) that answers every change with a new image. docs/viewer.md.
#include <csignal>
#include <cstdio>
#include <memory>
#include <pthread.h>
#include <thread>

#include <fmt/format.h>

#include "host/cli/commands.h"
#include "host/error.h"
#include "host/viewer/viewer_server.h"

namespace tinviz::cli {

namespace {

struct ViewOptions {
    InputOptions input;
    BackendOptions backend;
    std::string scene_file;
    std::string host = "127.0.0.1";
    std::optional<int> port;
};

void run(const ViewOptions& o) {
    const InputSpec input = inputSpec(o.input);
    Scene scene = !o.scene_file.empty() ? loadScene(o.scene_file) : startingScene(input);
    SessionOptions options;
    options.backend = backendChoice(o.backend);
    options.keep_raw = true;  // the page can change or drop any channel's pre-processing
    // The loaded voxels stay (release_voxels off): a change of classification reads them in half
    // the time it takes from the bricks, and the page changes classifications all the time
    // (docs/decisions.md, "One copy of the voxels").

    // SIGINT and SIGTERM are blocked in every thread (the server's and the worker's inherit the
    // mask) and taken by one thread with sigwait, which may then stop the server safely.
    sigset_t stop_signals;
    sigemptyset(&stop_signals);
    sigaddset(&stop_signals, SIGINT);
    sigaddset(&stop_signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

    Session session(loadInput(input), std::move(scene), options);
    Viewer viewer(session);
    ServerOptions server_options;
    server_options.host = o.host;
    server_options.port = o.port;
    ViewerServer server(viewer, server_options);

    const Volume& v = session.volume();
    fmt::print("tinviz: viewing {} channel(s) of {}x{}x{} {}\n", v.channels.size(), v.size[0], v.size[1], v.size[2],
               sampleTypeName(v.sample_type));
    fmt::print("tinviz: open {}  (Ctrl-C stops)\n", server.url());
    std::fflush(stdout);

    std::thread signals([&] {
        int signal = 0;
        sigwait(&stop_signals, &signal);
        server.stop();
    });
    server.run();
    // The server stopped by itself (it cannot fail after binding, but be sure the waiter ends).
    if (signals.joinable()) {
        pthread_kill(signals.native_handle(), SIGTERM);
        signals.join();
    }
    viewer.stop();
    fmt::print("tinviz: viewer stopped\n");
}

}  // namespace

void addViewCommand(CLI::App& app) {
    auto o = std::make_shared<ViewOptions>();
    CLI::App* cmd = app.add_subcommand(
        "view", "The interactive viewer: serves a page (combined, channel and overview views, Bezier editors over the "
                "histograms, navigation, key frames) on a local port; open the printed URL");
    addInputOptions(*cmd, o->input);
    addBackendOptions(*cmd, o->backend);
    addDeviceBudgetOption(*cmd, o->backend);
    cmd->add_option("--scene", o->scene_file, "Scene file (JSON) to start from");
    cmd->add_option("--host", o->host, "Address to listen on (default 127.0.0.1: this machine only)")
        ->capture_default_str();
    cmd->add_option("--port", o->port, "Port (default 8080, or the next free one up to 8099; 0: any free port)")
        ->check(CLI::Range(0, 65535));
    cmd->callback([o] { run(*o); });
}

}  // namespace tinviz::cli
