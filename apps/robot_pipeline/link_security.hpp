#pragma once
// CURVE on grpo-robot's ZeroMQ links (docs/robot.md "Encrypted links"): with --curve-key, every
// link it connects to (Retico, the reply peer, GRED's answers) is a CURVE client of the peer whose
// public certificate --curve-server-key names, and every link it binds (the pycozmo bridge,
// GRED's requests) is a CURVE server that admits only the keys in --curve-clients DIR; a ZAP
// thread answers the handshakes and says on stderr which it refused.

#include "stages.hpp"
#include "../curve_keys.hpp"

#include <atomic>
#include <optional>
#include <set>
#include <thread>

namespace grpo::robot_app {

struct LinkSecurityOptions {
  std::string key;         // --curve-key: grpo-robot's own secret certificate ("" = no CURVE)
  std::string server_key;  // --curve-server-key: the public certificate of the peers it connects to
  std::string clients;     // --curve-clients: NAME.key of every peer allowed on the links it binds
};

class LinkSecurity {
 public:
  LinkSecurity(zmq::context_t& ctx, const LinkSecurityOptions& o, Console& console) : console_(console) {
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
      thread_ = std::thread([this] { answer_handshakes(); });
    }
  }
  ~LinkSecurity() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  LinkSecurity(const LinkSecurity&) = delete;
  LinkSecurity& operator=(const LinkSecurity&) = delete;

  /// A link grpo-robot connects to (`what` names it in errors).
  void client(zmq::socket_t& socket, const std::string& what) const {
    if (!own_) return;
    if (server_public_.empty()) throw std::invalid_argument(what + " connects to a peer: --curve-key needs --curve-server-key");
    make_curve_client(socket, server_public_, *own_);
  }
  /// A link grpo-robot binds.
  void server(zmq::socket_t& socket, const std::string& what) const {
    if (!own_) return;
    if (clients_.empty()) throw std::invalid_argument(what + " binds: --curve-key needs --curve-clients (who may connect)");
    make_curve_server(socket, *own_);
  }

 private:
  // Each refused (address, reason) is logged once: a peer retrying every 100 ms cannot flood stderr.
  // Nothing escapes the thread: an error is said once and the handler stops (handshakes then fail).
  void answer_handshakes() {
    std::set<std::string> logged;
    try {
      while (!stop_) {
        zmq::pollitem_t item{zap_.handle(), 0, ZMQ_POLLIN, 0};
        try {
          zmq::poll(&item, 1, std::chrono::milliseconds(100));
        } catch (const zmq::error_t& e) {
          if (e.num() == EINTR) continue;
          throw;
        }
        while (const auto d = answer_zap_request(zap_, clients_))
          if (!d->admitted && logged.size() < 1000 && logged.insert(d->address + " " + d->why).second)
            console_.error("grpo-robot: refused a connection from " + d->address + ": " + d->why +
                           " (further refusals of it are not logged)");
      }
    } catch (const zmq::error_t& e) {
      if (e.num() != ETERM) console_.error(std::string("grpo-robot: the CURVE handshake handler stopped: ") + e.what());
    } catch (const std::exception& e) {
      console_.error(std::string("grpo-robot: the CURVE handshake handler stopped: ") + e.what());
    }
  }

  Console& console_;
  std::optional<io::CurveCertificate> own_;
  std::string server_public_;
  std::map<std::string, std::string> clients_;
  zmq::socket_t zap_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace grpo::robot_app
