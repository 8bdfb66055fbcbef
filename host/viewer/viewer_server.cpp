#include "host/viewer/viewer_server.h"

#include <chrono>
#include <map>
#include <set>

#include <fmt/format.h>
#include <httplib.h>
#include <spdlog/spdlog.h>

namespace tinviz {

const std::map<std::string, std::string>& embeddedPageFiles();  // generated from viewer/page/

using nlohmann::json;

namespace {

// The one shape every error takes: {"error": "<one line>"}.
void sendError(httplib::Response& res, int status, const std::string& message) {
    res.status = status;
    res.set_content(json{{"error", message}}.dump(), "application/json");
}

void sendJson(httplib::Response& res, const std::string& body, std::uint64_t version = 0) {
    res.status = 200;
    res.set_header("Cache-Control", "no-store");
    if (version) res.set_header("X-Tinviz-Scene-Version", std::to_string(version));
    res.set_content(body, "application/json");
}

// Query parameters: only the named ones, each at most once; anything else is a 400. They are
// read from the request target, not from req.params, which httplib also fills from a
// form-encoded body (curl -d sends JSON bodies as that).
void allowParams(const httplib::Request& req, std::initializer_list<const char*> names) {
    const std::set<std::string> allowed(names.begin(), names.end());
    const auto q = req.target.find('?');
    if (q == std::string::npos) return;
    std::set<std::string> seen;
    std::size_t start = q + 1;
    while (start <= req.target.size()) {
        const std::size_t end = std::min(req.target.find('&', start), req.target.size());
        const std::string item = req.target.substr(start, end - start);
        const std::string key = item.substr(0, item.find('='));
        if (!key.empty()) {
            if (!allowed.count(key)) throw RequestError(400, fmt::format("unknown query parameter \"{}\"", key));
            if (!seen.insert(key).second)
                throw RequestError(400, fmt::format("query parameter \"{}\" given twice", key));
        }
        start = end + 1;
    }
}

int intParam(const httplib::Request& req, const char* name, std::optional<int> fallback) {
    if (!req.has_param(name)) {
        if (fallback) return *fallback;
        throw RequestError(400, fmt::format("query parameter \"{}\" is missing", name));
    }
    const std::string text = req.get_param_value(name);
    std::size_t used = 0;
    int value = 0;
    try {
        value = std::stoi(text, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (text.empty() || used != text.size())
        throw RequestError(400, fmt::format("{} \"{}\": expected an integer", name, text));
    return value;
}

struct Route {
    std::string path;
    std::set<std::string> methods;
};

}  // namespace

struct ViewerServer::Routes {
    httplib::Server http;
    std::vector<Route> known;
};

ViewerServer::ViewerServer(Viewer& viewer, const ServerOptions& options)
    : viewer_(viewer), host_(options.host), routes_(std::make_unique<Routes>()) {
    httplib::Server& http = routes_->http;
    http.set_payload_max_length(kMaxRequestBytes);
    // httplib's default sets SO_REUSEPORT, which would let a second tinviz view share a port
    // already in use (the kernel then splits connections between the two): only SO_REUSEADDR,
    // so a busy port fails to bind and the search moves on.
    http.set_socket_options([](socket_t sock) {
        int yes = 1;
        setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
    });

    // Every handler runs through this: RequestErrors carry their status; tinviz::Errors are
    // the client's (a scene that does not resolve); anything else is ours, a 500.
    const auto handle = [](auto body) {
        return [body](const httplib::Request& req, httplib::Response& res) {
            const auto start = std::chrono::steady_clock::now();
            // SPDLOG_LEVEL=debug shows every request and its time: where latency goes.
            const auto logged = [&] {
                spdlog::debug("{} {} -> {} in {:.1f} ms", req.method, req.target, res.status,
                              std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
            };
            try {
                body(req, res);
                logged();
                return;
            } catch (const RequestError& e) {
                sendError(res, e.status(), e.what());
            } catch (const Error& e) {
                sendError(res, 400, e.what());
            } catch (const std::exception& e) {
                spdlog::error("{} {}: {}", req.method, req.path, e.what());
                sendError(res, 500, e.what());
            }
            logged();
        };
    };
    const auto route = [this](const std::string& path, const std::string& method) {
        for (Route& r : routes_->known)
            if (r.path == path) return void(r.methods.insert(method));
        routes_->known.push_back({path, {method}});
    };

    const std::pair<const char*, const char*> page[] = {
        {"/", "index.html"}, {"/viewer.js", "viewer.js"}, {"/viewer.css", "viewer.css"}};
    for (const auto& [path, file] : page) {
        const std::string name = file;
        const std::string type = name.ends_with(".html") ? "text/html; charset=utf-8"
                               : name.ends_with(".js")   ? "text/javascript; charset=utf-8"
                                                         : "text/css; charset=utf-8";
        route(path, "GET");
        http.Get(path, handle([name, type](const httplib::Request& req, httplib::Response& res) {
            allowParams(req, {});
            res.status = 200;
            res.set_content(embeddedPageFiles().at(name), type.c_str());
        }));
    }

    route("/api/info", "GET");
    http.Get("/api/info", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {});
        sendJson(res, viewer_.info().dump(2));
    }));

    route("/api/scene", "GET");
    http.Get("/api/scene", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {});
        const auto [scene, version] = viewer_.scene();
        sendJson(res, scene.dump(2), version);
    }));
    route("/api/scene", "PATCH");
    http.Patch("/api/scene", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {});
        const auto [scene, version] = viewer_.patchScene(req.body);
        sendJson(res, scene.dump(2), version);
    }));

    route("/api/frame", "GET");
    http.Get("/api/frame", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {"view", "quality", "format"});
        const ViewName view =
            parseViewName(req.has_param("view") ? req.get_param_value("view") : "combined", viewer_.channelCount());
        const FrameQuality quality = parseFrameQuality(req.has_param("quality") ? req.get_param_value("quality") : "full");
        std::optional<ImageEncoding> encoding;
        if (req.has_param("format")) {
            const std::string f = req.get_param_value("format");
            if (f == "png") encoding = ImageEncoding::Png;
            else if (f == "jpeg" || f == "jpg") encoding = ImageEncoding::Jpeg;
            else throw RequestError(400, fmt::format("format \"{}\": expected png or jpeg", f));
        }
        const EncodedFrame frame = viewer_.frame(view, quality, encoding);
        res.status = 200;
        res.set_header("Cache-Control", "no-store");
        res.set_header("X-Tinviz-Scene-Version", std::to_string(frame.scene_version));
        res.set_header("X-Tinviz-Quality", frame.quality == FrameQuality::Full ? "full" : "preview");
        res.set_header("X-Tinviz-Frame-Ms", fmt::format("{:.1f}", frame.frame_ms));
        res.set_header("X-Tinviz-Size", fmt::format("{}x{}", frame.width, frame.height));
        res.set_content(std::string(frame.bytes.begin(), frame.bytes.end()), frame.content_type.c_str());
    }));

    route("/api/histogram", "GET");
    http.Get("/api/histogram", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {"channel", "bins"});
        const auto [histogram, version] =
            viewer_.histogram(intParam(req, "channel", std::nullopt), intParam(req, "bins", 256));
        sendJson(res, histogram.dump(), version);
    }));

    route("/api/keyframes", "POST");
    http.Post("/api/keyframes", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {});
        std::optional<int> frames;
        if (!req.body.empty()) {
            const json body = [&] {
                try {
                    return json::parse(req.body);
                } catch (const json::exception& e) {
                    throw RequestError(400, fmt::format("request body: not JSON ({})", e.what()));
                }
            }();
            if (!body.is_object()) throw RequestError(400, "request body: expected a JSON object");
            for (auto it = body.begin(); it != body.end(); ++it)
                if (it.key() != "frames_after_previous")
                    throw RequestError(400, fmt::format("request body: {}: unknown field", it.key()));
            if (body.contains("frames_after_previous")) {
                const json& n = body["frames_after_previous"];
                if (!n.is_number_integer()) throw RequestError(400, "frames_after_previous: expected an integer");
                const auto v = n.get<long long>();
                if (v < 1 || v > 10000)
                    throw RequestError(400, fmt::format("frames_after_previous {}: expected 1 to 10000", v));
                frames = int(v);
            }
        }
        sendJson(res, viewer_.addKeyframe(frames).dump(2));
    }));
    route("/api/keyframes", "DELETE");
    http.Delete("/api/keyframes", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {});
        sendJson(res, viewer_.clearKeyframes().dump(2));
    }));
    route("/api/path", "GET");
    http.Get("/api/path", handle([this](const httplib::Request& req, httplib::Response& res) {
        allowParams(req, {});
        sendJson(res, viewer_.path().dump(2));
    }));

    // Whatever no handler answered: 405 for a known path, 404 otherwise; 413 for big bodies.
    // (httplib calls this for every status >= 400; a handler's own error body is kept.)
    http.set_error_handler(httplib::Server::HandlerWithResponse([this](const httplib::Request& req,
                                                                       httplib::Response& res) {
        if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
        if (res.status == 404)
            for (const Route& r : routes_->known)
                if (r.path == req.path) {
                    std::string allow;
                    for (const auto& m : r.methods) allow += (allow.empty() ? "" : ", ") + m;
                    res.set_header("Allow", allow);
                    sendError(res, 405, fmt::format("{} {}: method not allowed (allowed: {})", req.method, req.path, allow));
                    return httplib::Server::HandlerResponse::Handled;
                }
        const std::string message = res.status == 404   ? fmt::format("{}: no such page or API", req.path)
                                  : res.status == 413 ? fmt::format("request body larger than {} bytes", kMaxRequestBytes)
                                                      : fmt::format("{} {}: bad request", req.method, req.path);
        sendError(res, res.status, message);
        return httplib::Server::HandlerResponse::Handled;
    }));

    if (options.port && *options.port == 0) {
        port_ = http.bind_to_any_port(host_);
        if (port_ <= 0) throw Error(fmt::format("--host {}: cannot listen on any port", host_));
    } else if (options.port) {
        if (!http.bind_to_port(host_, *options.port))
            throw Error(fmt::format("--port {}: cannot listen on {}:{} (in use, or not an address of this machine)",
                                    *options.port, host_, *options.port));
        port_ = *options.port;
    } else {
        for (int p = 8080; p <= 8099 && port_ == 0; ++p)
            if (http.bind_to_port(host_, p)) port_ = p;
        if (port_ == 0)
            throw Error(fmt::format("--host {}: ports 8080 to 8099 are all in use (give --port N, or --port 0)", host_));
    }
}

ViewerServer::~ViewerServer() { stop(); }

std::string ViewerServer::url() const {
    const bool v6 = host_.find(':') != std::string::npos;
    return fmt::format("http://{}{}{}:{}/", v6 ? "[" : "", host_, v6 ? "]" : "", port_);
}

void ViewerServer::run() { routes_->http.listen_after_bind(); }

void ViewerServer::stop() { routes_->http.stop(); }

}  // namespace tinviz
