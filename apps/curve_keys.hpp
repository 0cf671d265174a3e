#pragma once
// ZeroMQ CURVE for the command line's sockets: key pairs (grpo keygen), a server's and a client's
// socket options. The certificate files are grpo/io/curve_certificate.hpp's. docs/protocol.md
// "Authenticated serving".

#include <grpo/io/curve_certificate.hpp>

#include <zmq.hpp>

#include <stdexcept>
#include <string>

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

}  // namespace grpo
