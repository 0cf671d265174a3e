// ZeroMQ CURVE certificate files: the czmq/pyzmq layout read and written, bare keys, strict errors.

#include "test_util.hpp"

#include <grpo/io/curve_certificate.hpp>

#include <doctest/doctest.h>

using namespace grpo::io;

namespace {
// ZeroMQ's own test vector (RFC 32, Z85): these 40 characters are a valid key.
const std::string kPublic = "rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7";
const std::string kSecret = "JTKVSB%%)wK0E.X)V>+}o?pNmC{O&4W4b!Ni{Lh6";
}  // namespace

TEST_CASE("curve certificates: pyzmq's files read, grpo's round trip, a bare key is a public certificate") {
  // As zmq.auth.create_certificates writes them.
  const std::string pyzmq_secret =
      "#   ****  Generated on 2026-12-20 10:00:00.000000 by pyzmq  ****\n"
      "#   ZeroMQ CURVE **Secret** Certificate\n"
      "#   DO NOT PROVIDE THIS FILE TO OTHER USERS nor change its permissions.\n\n"
      "metadata\ncurve\n    public-key = \"" + kPublic + "\"\n    secret-key = \"" + kSecret + "\"\n";
  const auto c = parse_curve_certificate(pyzmq_secret, "ann.key_secret");
  CHECK(c.public_key == kPublic);
  CHECK(c.secret_key == kSecret);
  const auto back = parse_curve_certificate(curve_certificate_text(c, true), "x");
  CHECK(back.public_key == kPublic);
  CHECK(back.secret_key == kSecret);
  const auto pub = parse_curve_certificate(curve_certificate_text(c, false), "x");
  CHECK(pub.public_key == kPublic);
  CHECK(pub.secret_key.empty());
  CHECK(curve_certificate_text(c, false).find(kSecret) == std::string::npos);
  CHECK(parse_curve_certificate(kPublic + "\n", "bare.key").public_key == kPublic);
  const std::string with_equals = "=" + kPublic.substr(1);  // '=' is a Z85 character too
  REQUIRE(is_z85_key(with_equals));
  CHECK(parse_curve_certificate(with_equals, "bare.key").public_key == with_equals);
  CHECK(is_z85_key(kPublic));
  CHECK_FALSE(is_z85_key(kPublic.substr(1)));
  CHECK_FALSE(is_z85_key("~" + kPublic.substr(1)));       // not in the alphabet
  CHECK_FALSE(is_z85_key("#####" + kPublic.substr(5)));   // a group above 2^32
}

TEST_CASE("curve certificates: bad files get one line naming file and line") {
  CHECK_THROWS_WITH(parse_curve_certificate("metadata\ncurve\n    public-key = \"short\"\n", "a.key"),
                    "a.key:3: public-key is not a 40-character Z85 CURVE key");
  CHECK_THROWS_WITH(parse_curve_certificate("curve\n public-key = \"" + kPublic + "\"\n public-key = \"" + kPublic + "\"\n", "b.key"),
                    "b.key:3: public-key given twice");
  CHECK_THROWS_WITH(parse_curve_certificate("metadata\ncurve\n", "c.key"), "c.key: no public-key (not a ZeroMQ CURVE certificate)");
  CHECK_THROWS_WITH(read_curve_certificate("/nonexistent/d.key"), doctest::Contains("cannot read /nonexistent/d.key"));
}
