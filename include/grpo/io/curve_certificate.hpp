#pragma once
/// \file
/// ZeroMQ CURVE key files (torch-free, libzmq-free): the certificate format of ZeroMQ's czmq and
/// pyzmq (`zmq.auth.create_certificates` / `load_certificate`), so that keys made by `grpo keygen`
/// work in a Python peer and keys made there work here. A public certificate `NAME.key`:
///
///     #   ZeroMQ CURVE Public Certificate
///     metadata
///     curve
///         public-key = "rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7"
///
/// and the secret one `NAME.key_secret`, which also has `secret-key = "..."`. Keys are 40
/// characters of Z85 (32 bytes). `grpo serve --clients DIR` takes every `NAME.key` in DIR as the
/// key of user NAME (docs/protocol.md "Authenticated serving").
///
/// Example:
///
///     const auto server = grpo::io::read_curve_certificate("server.key_secret");
///     socket.set(zmq::sockopt::curve_secretkey, server.secret_key);

#include <string>

namespace grpo::io {

struct CurveCertificate {
  std::string public_key;  ///< Z85, 40 characters
  std::string secret_key;  ///< Z85, 40 characters; "" in a public certificate
};

/// Whether `key` is 40 characters of ZeroMQ's Z85 alphabet that decode to 32 bytes.
bool is_z85_key(const std::string& key);

/// Parses a certificate's text. A file holding just one key (40 Z85 characters and whitespace) is
/// taken as a public certificate. Throws std::runtime_error "WHERE:LINE: ..." (a key that is not
/// Z85, a key given twice, no public key).
CurveCertificate parse_curve_certificate(const std::string& text, const std::string& where);
/// Reads and parses a certificate file; throws std::runtime_error naming the path.
CurveCertificate read_curve_certificate(const std::string& path);

/// The text of a certificate (public only when `with_secret` is false), in the czmq/pyzmq layout.
std::string curve_certificate_text(const CurveCertificate& cert, bool with_secret);

}  // namespace grpo::io
