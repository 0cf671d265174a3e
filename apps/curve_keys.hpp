#pragma once
// ZeroMQ CURVE for the command line's sockets: key pairs (grpo keygen), a server's and a client's
// socket options. The certificate files are grpo/io/curve_certificate.hpp's. docs/protocol.md
// "Authenticated serving".

#include <grpo/io/curve_certificate.hpp>

#include <zmq.hpp>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace grpo {

/// A fresh key pair from libzmq (zmq_curve_keypair); throws when libzmq was built without CURVE.
inline io::CurveCertificate new_curve_key_pair() {
  if (zmq_has("curve") == 0) throw std::runtime_error("this libzmq was built without CURVE");
  char pub[41], sec[41];
  if (zmq_curve_keypair(pub, sec) != 0) throw std::runtime_error(std::string("zmq_curve_keypair: ") + zmq_strerror(zmq_errno()));
  return {pub, sec};
}

/// The Z85 text of a 32-byte key as ZAP hands it over.
inline std::string z85_of(const std::string& raw32) {
  char out[41];
  if (raw32.size() != 32 || zmq_z85_encode(out, reinterpret_cast<const std::uint8_t*>(raw32.data()), 32) == nullptr)
    throw std::invalid_argument("a CURVE key has 32 bytes");
  return out;
}

/// Makes `socket` a CURVE server with `server`'s secret key (clients are checked by a ZAP handler).
inline void make_curve_server(zmq::socket_t& socket, const io::CurveCertificate& server) {
  socket.set(zmq::sockopt::curve_server, 1);
  socket.set(zmq::sockopt::curve_secretkey, server.secret_key);
  socket.set(zmq::sockopt::zap_domain, "grpo");
}

/// Makes `socket` a CURVE client of the server whose public key is `server_public`, as `client`.
inline void make_curve_client(zmq::socket_t& socket, const std::string& server_public, const io::CurveCertificate& client) {
  socket.set(zmq::sockopt::curve_serverkey, server_public);
  socket.set(zmq::sockopt::curve_publickey, client.public_key);
  socket.set(zmq::sockopt::curve_secretkey, client.secret_key);
}

/// The clients a CURVE server admits: every NAME.key in `dir` is the public certificate of client
/// NAME; returns public key (Z85) -> NAME. A secret certificate there is refused (it belongs to its
/// client alone), as a key given twice and a directory without any. Throws std::runtime_error
/// naming the file.
inline std::map<std::string, std::string> read_curve_clients(const std::string& dir) {
  namespace fs = std::filesystem;
  std::map<std::string, std::string> clients;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw std::runtime_error(dir + ": not a directory of client certificates");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    const auto ext = f.extension().string();
    if (ext == ".key_secret")
      throw std::runtime_error(f.string() + ": a secret key in the clients directory (give it to that client; keep only " +
                               f.stem().string() + ".key here)");
    if (ext != ".key") continue;
    const auto cert = io::read_curve_certificate(f.string());
    if (!cert.secret_key.empty())
      throw std::runtime_error(f.string() + ": holds a secret key (a client's secret certificate; keep only its public one here)");
    auto [it, fresh] = clients.emplace(cert.public_key, f.stem().string());
    if (!fresh) throw std::runtime_error(f.string() + ": the same key as " + it->second + ".key");
  }
  if (clients.empty()) throw std::runtime_error(dir + ": no NAME.key client certificates");
  return clients;
}

/// The frames of one message waiting on `socket` (empty when none is): never blocks.
inline std::vector<zmq::message_t> receive_waiting_message(zmq::socket_t& socket) {
  std::vector<zmq::message_t> frames;
  for (;;) {
    zmq::message_t m;
    if (!socket.recv(m, zmq::recv_flags::dontwait)) break;
    const bool more = m.more();
    frames.push_back(std::move(m));
    if (!more) break;
  }
  return frames;
}

/// Keys of what was already said on stderr: a peer retrying every 100 ms (libzmq's reconnect
/// interval), or many of them, cannot flood it. Bounded: after 1000 distinct keys nothing new is said.
class SaidOnce {
 public:
  /// Whether `key` is new (and now remembered).
  bool first(const std::string& key) { return seen_.size() < 1000 && seen_.insert(key).second; }

 private:
  std::set<std::string> seen_;
};

/// Why a CURVE handshake failed, from a socket monitor's event (ZMQ_EVENT_HANDSHAKE_FAILED_*): in
/// words, and whether libzmq tries again. Measured on libzmq 4.3.4: a connecting socket whose
/// peer does not speak CURVE (mechanism mismatch) or refused its key (ZAP status) never
/// reconnects; one whose server key is wrong is dropped by the server and retries every
/// reconnect interval. `connects`: the socket connects (else it binds and the peer connects).
struct HandshakeFailure {
  std::string why;
  bool retried = true;           ///< libzmq reconnects by itself (only meaningful when `connects`)
  bool only_if_repeated = false; ///< worth saying only when it goes on: alone it can be a side effect of another failure
};
inline std::optional<HandshakeFailure> handshake_failure(std::uint16_t event, std::uint32_t value, bool connects) {
  switch (event) {
    case ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL:
      if (value == ZMQ_PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH)
        return HandshakeFailure{connects ? "the peer does not use CURVE (mechanism mismatch)"
                                         : "a peer that does not use CURVE tried to connect (mechanism mismatch)",
                                false};
      if (value == ZMQ_PROTOCOL_ERROR_ZMTP_CRYPTOGRAPHIC)
        return HandshakeFailure{connects ? "the peer's reply does not decrypt (cryptographic error)"
                                         : "a peer's hello does not decrypt: it holds another server key than this one's public key",
                                !connects};
      {
        char hex[16];
        std::snprintf(hex, sizeof hex, "0x%08x", value);
        return HandshakeFailure{std::string("a ZMTP protocol error (libzmq code ") + hex + ")", false};
      }
    case ZMQ_EVENT_HANDSHAKE_FAILED_AUTH:
      if (!connects) return std::nullopt;  // this side's own ZAP handler refused it and says so
      return HandshakeFailure{"the peer refused this key (ZAP status " + std::to_string(value) +
                                  "): the peer's allowed clients lack its public certificate",
                              false};
    case ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL:
      if (!connects) return std::nullopt;  // a peer that went away mid-handshake
      return HandshakeFailure{std::string("the peer closed the connection during the handshake (") + std::strerror(static_cast<int>(value)) +
                                  "): is the server key given the peer's public key?",
                              true, true};
    default:
      return std::nullopt;
  }
}

/// The handshake failures of one socket, from a ZeroMQ socket monitor: construct it on the
/// socket's thread before the socket connects or binds; afterwards `next()` and `events()` may be
/// used on any one thread. It may outlive the socket: `stopped()` then says so.
class HandshakeWatch {
 public:
  HandshakeWatch(zmq::context_t& ctx, zmq::socket_t& socket, bool connects) : connects_(connects) {
    static std::atomic<unsigned> count{0};
    const auto address = "inproc://grpo-handshakes-" + std::to_string(count++);
    if (zmq_socket_monitor(socket.handle(), address.c_str(),
                           ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL | ZMQ_EVENT_HANDSHAKE_FAILED_AUTH |
                               ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL | ZMQ_EVENT_MONITOR_STOPPED) != 0)
      throw std::runtime_error(std::string("zmq_socket_monitor: ") + zmq_strerror(zmq_errno()));
    events_ = zmq::socket_t(ctx, zmq::socket_type::pair);
    events_.set(zmq::sockopt::linger, 0);
    events_.connect(address);
  }
  /// The monitor's socket, to poll for ZMQ_POLLIN.
  zmq::socket_t& events() { return events_; }
  /// Whether the watched socket connects (else it binds).
  bool connects() const { return connects_; }
  /// Whether the watched socket has closed (seen by next()): nothing more will come.
  bool stopped() const { return stopped_; }
  /// The next failure reported (its endpoint and what it means), skipping events that say
  /// nothing to act on; std::nullopt when none is waiting. Never blocks.
  std::optional<std::pair<std::string, HandshakeFailure>> next() {
    for (;;) {
      auto frames = receive_waiting_message(events_);
      if (frames.empty()) return std::nullopt;
      if (frames.size() != 2 || frames[0].size() != 6) continue;
      std::uint16_t event;
      std::uint32_t value;
      std::memcpy(&event, frames[0].data(), 2);
      std::memcpy(&value, static_cast<const char*>(frames[0].data()) + 2, 4);
      if (event == ZMQ_EVENT_MONITOR_STOPPED) stopped_ = true;  // the socket closed
      if (auto f = handshake_failure(event, value, connects_)) return std::make_pair(frames[1].to_string(), *f);
    }
  }

 private:
  bool connects_;
  bool stopped_ = false;
  zmq::socket_t events_;
};

/// What answer_zap_request() decided about one handshake.
struct ZapDecision {
  bool admitted = false;
  std::string client;   ///< the admitted client's name (its User-Id)
  std::string address;  ///< the peer's IP address
  std::string why;      ///< why it was refused
};

/// Answers one ZAP request (RFC 27) waiting on `zap`, a REP socket bound to
/// inproc://zeromq.zap.01: a CURVE client whose key `clients` names is admitted with that name as
/// its User-Id (what zmq_msg_gets(msg, "User-Id") gives on its messages); anything else is refused.
/// Returns std::nullopt when no request was waiting.
inline std::optional<ZapDecision> answer_zap_request(zmq::socket_t& zap, const std::map<std::string, std::string>& clients) {
  auto f = receive_waiting_message(zap);
  if (f.empty()) return std::nullopt;
  // version, request id, domain, address, routing id, mechanism, credentials...
  ZapDecision d;
  const std::string request_id = f.size() > 1 ? f[1].to_string() : "";
  d.address = f.size() > 3 ? f[3].to_string() : "?";
  const std::string mechanism = f.size() > 5 ? f[5].to_string() : "";
  if (mechanism != "CURVE" || f.size() < 7 || f[6].size() != 32) {
    d.why = "not a CURVE handshake (" + mechanism + ")";
  } else {
    const auto key = z85_of(f[6].to_string());
    auto it = clients.find(key);
    if (it != clients.end()) {
      d.admitted = true;
      d.client = it->second;
    } else {
      d.why = "unknown client key " + key;
    }
  }
  const std::string status = d.admitted ? "200" : "400", text = d.admitted ? "OK" : "unknown key";
  zap.send(zmq::buffer(std::string("1.0")), zmq::send_flags::sndmore);
  zap.send(zmq::buffer(request_id), zmq::send_flags::sndmore);
  zap.send(zmq::buffer(status), zmq::send_flags::sndmore);
  zap.send(zmq::buffer(text), zmq::send_flags::sndmore);
  zap.send(zmq::buffer(d.client), zmq::send_flags::sndmore);
  zap.send(zmq::buffer(std::string()), zmq::send_flags::none);
  return d;
}

}  // namespace grpo

