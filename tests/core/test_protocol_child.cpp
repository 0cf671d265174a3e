// ProtocolChild (grpo/online/protocol_child.hpp): JSON lines both ways with a real child process,
// a start that fails, a child that stops reading (no SIGPIPE here), a silent one (killed at the
// timeout), one that ends early or writes something that is not JSON.

#include <grpo/online/protocol_child.hpp>

#include <doctest/doctest.h>

#include <chrono>
#include <stdexcept>
#include <string>

using grpo::online::ProtocolChild;

TEST_SUITE("online") {

TEST_CASE("protocol child: lines go to the child and come back as JSON, in order; the exit status is its own") {
  ProtocolChild cat({"/bin/cat"});
  CHECK(cat.pid() > 0);
  cat.send({{"type", "turn"}, {"id", "t1"}, {"human", "Look, a rainbow!"}});
  cat.send({{"type", "stats"}, {"id", "s\n2"}});  // a newline inside a string stays one line
  const auto a = cat.receive(5000);
  CHECK(a["id"] == "t1");
  CHECK(a["human"] == "Look, a rainbow!");
  CHECK(cat.receive(5000)["id"] == "s\n2");
  cat.close_input();
  cat.close_input();  // idempotent
  CHECK(cat.wait() == 0);

  ProtocolChild fails({"/bin/sh", "-c", "exit 3"});
  CHECK(fails.wait() == 3);
}

TEST_CASE("protocol child: a program that cannot start is an error with exec's reason") {
  CHECK_THROWS_WITH_AS(ProtocolChild({"/nonexistent/grpo"}),
                       "cannot start /nonexistent/grpo: No such file or directory", std::runtime_error);
  CHECK_THROWS_AS(ProtocolChild({}), std::invalid_argument);
}

TEST_CASE("protocol child: a child that stopped reading makes send() throw, without SIGPIPE") {
  ProtocolChild gone({"/bin/sh", "-c", "exec 0<&-; sleep 0.2"});  // closes its stdin at once
  CHECK(gone.wait() == 0);
  // Far more than a pipe holds, so that the write cannot succeed into the buffer.
  const std::string big(1 << 20, 'x');
  CHECK_THROWS_WITH_AS(gone.send({{"text", big}}), doctest::Contains("stopped reading its input"), std::runtime_error);
  CHECK_THROWS_WITH_AS(gone.send({{"type", "stats"}}), doctest::Contains("stopped reading its input"), std::runtime_error);
}

TEST_CASE("protocol child: a silent child is killed at the timeout; an early end and a non-JSON line are errors") {
  ProtocolChild silent({"/bin/sleep", "30"});
  const auto t0 = std::chrono::steady_clock::now();
  CHECK_THROWS_WITH_AS(silent.receive(200), doctest::Contains("sent nothing for 200 ms: stopped it"), std::runtime_error);
  CHECK(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10));
  CHECK(silent.wait() == 128 + 9);  // SIGKILL

  ProtocolChild ends({"/bin/true"});
  CHECK_THROWS_WITH_AS(ends.receive(5000), doctest::Contains("ended its output early"), std::runtime_error);

  ProtocolChild prose({"/bin/echo", "hello\tworld"});
  CHECK_THROWS_WITH_AS(prose.receive(5000), doctest::Contains("wrote a line that is not JSON: \"hello\\tworld\""),
                       std::runtime_error);
  CHECK(prose.wait() == 0);
}

}  // TEST_SUITE
