#pragma once
// CURVE on grpo-robot's ZeroMQ links (docs/robot.md "Encrypted links"): with --curve-key, every
// link it connects to (Retico, the reply peer, GRED's answers) is a CURVE client of the peer whose
// public certificate --curve-server-key names, and every link it binds (the pycozmo bridge,
// GRED's requests) is a CURVE server that admits only the keys in --curve-clients DIR. One thread
// answers the handshakes (ZAP) and says on stderr which it refused and why any link's handshake
// failed (socket monitors: a misconfigured peer is named, not silent).

#include "stages.hpp"
#include "../curve_keys.hpp"

#include <algorithm>
#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

namespace grpo::robot_app {

struct LinkSecurityOptions {
  std::string key;         // --curve-key: grpo-robot's own secret certificate ("" = no CURVE)
  std::string server_key;  // --curve-server-key: the public certificate of the peers it connects to
  std::string clients;     // --curve-clients: NAME.key of every peer allowed on the links it binds
};

class LinkSecurity {
 public:
  LinkSecurity(zmq::context_t& ctx, const LinkSecurityOptions& o, Console& console) : ctx_(ctx), console_(console) {
    if (o.key.empty()) {
      if (!o.server_key.empty() || !o.clients.empty())
        throw std::invalid_argument("--curve-server-key and --curve-clients need --curve-key (grpo-robot's own key pair)");
      return;
    }
    own_ = io::read_curve_certificate(o.key);
    if (own_->secret_key.empty()) throw std::invalid_argument("--curve-key " + o.key + ": a public certificate (give the .key_secret file)");
    if (!o.server_key.empty()) server_public_ = io::read_curve_certificate(o.server_key).public_key;
    if (!o.clients.empty()) {
      clients_ = read_curve_clients(o.clients);
      zap_ = zmq::socket_t(ctx, zmq::socket_type::rep);
      zap_.set(zmq::sockopt::linger, 0);
      zap_.bind("inproc://zeromq.zap.01");  // before any link binds: libzmq admits everyone without a handler
    }
    thread_ = std::thread([this] { watch_handshakes(); });
  }
  ~LinkSecurity() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  LinkSecurity(const LinkSecurity&) = delete;
  LinkSecurity& operator=(const LinkSecurity&) = delete;

  /// A link grpo-robot connects to (`what` names it in errors); call before it connects.
  void client(zmq::socket_t& socket, const std::string& what) {
    if (!own_) return;
    if (server_public_.empty()) throw std::invalid_argument(what + " connects to a peer: --curve-key needs --curve-server-key");
    make_curve_client(socket, server_public_, *own_);
    watch(socket, what, true);
  }
  /// A link grpo-robot binds; call before it binds.
  void server(zmq::socket_t& socket, const std::string& what) {
    if (!own_) return;
    if (clients_.empty()) throw std::invalid_argument(what + " binds: --curve-key needs --curve-clients (who may connect)");
    make_curve_server(socket, *own_);
    watch(socket, what, false);
  }

 private:
  struct Watched {
    Watched(std::string w, HandshakeWatch h) : what(std::move(w)), watch(std::move(h)) {}
    std::string what;
    HandshakeWatch watch;
    bool given_up = false;  // libzmq will not retry this link
    // The first of a run of failures that count only once they go on: a plain peer can close
    // the connection a few times before one attempt sees its greeting (mechanism mismatch).
    std::optional<std::chrono::steady_clock::time_point> unclear_since;
  };

  void watch(zmq::socket_t& socket, const std::string& what, bool connects) {
    auto w = std::make_unique<Watched>(what, HandshakeWatch(ctx_, socket, connects));
    std::lock_guard<std::mutex> lock(mutex_);
    new_watches_.push_back(std::move(w));
  }

  // One thread answers the ZAP handshakes of the links grpo-robot binds and says on stderr why a
  // handshake of any link failed. Each (link, reason) is said once: a peer retrying every 100 ms
  // cannot flood stderr. Nothing escapes the thread: an error is said once and the thread stops
  // (handshakes of the bound links then fail).
  void watch_handshakes() {
    SaidOnce said;
    auto say_once = [&](const std::string& key, const std::string& line) {
      if (said.first(key)) console_.error(line);
    };
    std::vector<std::unique_ptr<Watched>> watches;
    try {
      while (!stop_) {
        {
          std::lock_guard<std::mutex> lock(mutex_);
          for (auto& w : new_watches_) watches.push_back(std::move(w));
          new_watches_.clear();
        }
        std::vector<zmq::pollitem_t> items;
        if (zap_) items.push_back({zap_.handle(), 0, ZMQ_POLLIN, 0});
        for (auto& w : watches) items.push_back({w->watch.events().handle(), 0, ZMQ_POLLIN, 0});
        try {
          zmq::poll(items.data(), items.size(), std::chrono::milliseconds(100));
        } catch (const zmq::error_t& e) {
          if (e.num() == EINTR) continue;
          throw;
        }
        if (zap_)
          while (const auto d = answer_zap_request(zap_, clients_))
            if (!d->admitted)
              say_once(d->address + " " + d->why, "grpo-robot: refused a connection from " + d->address + ": " + d->why +
                                                      " (further refusals of it are not logged)");
        for (auto& w : watches)
          while (const auto f = w->watch.next()) {
            const auto& [endpoint, failure] = *f;
            if (failure.only_if_repeated) {
              const auto now = std::chrono::steady_clock::now();
              if (!w->unclear_since) w->unclear_since = now;
              if (w->given_up || now - *w->unclear_since < std::chrono::seconds(3)) continue;
            }
            if (!failure.retried) w->given_up = true;
            const std::string retry = failure.retried ? "; libzmq keeps retrying (said once)"
                                                      : "; libzmq does not retry this link: restart grpo-robot once the peer is fixed";
            say_once(w->what + " " + endpoint + " " + failure.why,
                     "grpo-robot: a CURVE handshake on " + w->what + " (" + endpoint + ") failed: " + failure.why +
                         (w->watch.connects() ? retry : std::string(" (further ones are not logged)")));
          }
        watches.erase(std::remove_if(watches.begin(), watches.end(), [](const auto& w) { return w->watch.stopped(); }),
                      watches.end());
      }
    } catch (const zmq::error_t& e) {
      if (e.num() != ETERM) console_.error(std::string("grpo-robot: the CURVE handshake handler stopped: ") + e.what());
    } catch (const std::exception& e) {
      console_.error(std::string("grpo-robot: the CURVE handshake handler stopped: ") + e.what());
    }
  }

  zmq::context_t& ctx_;
  Console& console_;
  std::optional<io::CurveCertificate> own_;
  std::string server_public_;
  std::map<std::string, std::string> clients_;
  zmq::socket_t zap_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<Watched>> new_watches_;  // guarded by mutex_: handed to the thread
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace grpo::robot_app
