#pragma once
// ZeroMQ CURVE for the command line's sockets: key pairs (grpo keygen), a server's and a client's
// socket options. The certificate files are grpo/io/curve_certificate.hpp's. docs/protocol.md
// "Authenticated serving".

#include <grpo/io/curve_certificate.hpp>

#include <zmq.hpp>

#include <algorithm>
#include <filesystem>
#include <map>
#include <optional>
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

