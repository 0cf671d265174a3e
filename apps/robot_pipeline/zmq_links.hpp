#pragma once
// grpo-robot's ZeroMQ links: Retico ASR words and feedback in (SUB), behaviours out to a pycozmo
// bridge (PUB), a reply peer (REQ) and a GRED peer (PUB request, SUB answer). docs/robot.md.

#include "link_security.hpp"
#include "stages.hpp"

#include <grpo/robot/cozmo_commands.hpp>
#include <grpo/robot/retico_wire.hpp>

#include <zmq.hpp>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <functional>
#include <thread>

namespace grpo::robot_app {

// Whether `socket` has a message within `timeout`; a signal (SIGINT, SIGTERM) interrupting the wait
// counts as none (zmq::poll throws for EINTR, which on a stage's thread would end the process).
inline bool readable(zmq::socket_t& socket, std::chrono::milliseconds timeout) {
  zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
  try {
    zmq::poll(&item, 1, timeout);
  } catch (const zmq::error_t& e) {
    if (e.num() == EINTR) return false;
    throw;
  }
  return (item.revents & ZMQ_POLLIN) != 0;
}

// A frame's payload as text: Retico's text IUs are strings; anything else is kept as JSON text.
inline std::string payload_text(const nlohmann::ordered_json& m) { return m.is_string() ? m.get<std::string>() : m.dump(); }

// A `feedback` message: "yes" / "no" / "that was right" (as spoken), true / false, or an object
// (or a JSON string of one) {"id": "s1-t3", "approved": true} / {"answer": "no"}. Throws
// std::invalid_argument for anything else.
inline TurnEvent parse_feedback_message(const nlohmann::ordered_json& m) {
  TurnEvent ev;
  ev.kind = TurnEvent::Kind::kFeedback;
  ev.feedback_via = "zmq";
  nlohmann::ordered_json v = m;
  if (m.is_string()) {
    const auto s = m.get<std::string>();
    if (s.find_first_not_of(" \t") != std::string::npos && s[s.find_first_not_of(" \t")] == '{')
      v = nlohmann::ordered_json::parse(s, nullptr, /*allow_exceptions=*/false);
  }
  if (v.is_boolean()) {
    ev.approved = v.get<bool>();
  } else if (v.is_string()) {
    ev.feedback_text = v.get<std::string>();
    std::string via;
    const auto a = answer_of(ev.feedback_text, /*typed=*/true, via);
    if (!a) throw std::invalid_argument("feedback \"" + ev.feedback_text + "\" is not a yes or a no");
    ev.approved = *a;
  } else if (v.is_object()) {
    if (v.contains("id") && v["id"].is_string()) ev.id = v["id"].get<std::string>();
    if (v.contains("approved") && v["approved"].is_boolean()) {
      ev.approved = v["approved"].get<bool>();
    } else if (v.contains("answer") && v["answer"].is_string()) {
      ev.feedback_text = v["answer"].get<std::string>();
      std::string via;
      const auto a = answer_of(ev.feedback_text, true, via);
      if (!a) throw std::invalid_argument("feedback \"" + ev.feedback_text + "\" is not a yes or a no");
      ev.approved = *a;
    } else {
      throw std::invalid_argument("feedback object needs \"approved\" (true/false) or \"answer\" (yes/no)");
    }
  } else {
    throw std::invalid_argument("feedback message must be yes/no text, a boolean or an object, got " + m.dump());
  }
  if (ev.feedback_text.empty()) ev.feedback_text = ev.approved ? "yes" : "no";
  return ev;
}

// Reads Retico frames from a SUB socket on its own thread: words of `asr_topic` become units of
// `words` (ADD adds, REVOKE revokes the last uncommitted word with that text, COMMIT commits the
// first one; only the payload ties them, as on Retico's wire), `feedback_topic` frames go to
// `on_feedback`. Bad frames are reported and skipped.
// Retico's words (and answers) in. Its socket connects and subscribes when constructed, so that
// words published while the model loads wait in ZeroMQ's queue until start(). An utterance ends when
// all its words are committed: by COMMIT updates, by an ADD whose message is an object with
// "committed" or "final" true, or after `silence_ms` without a frame (Retico's
// IncrementalizeASRModule marks its words committed inside the IU, which does not cross the bridge:
// it sends ADDs only). Frames it cannot use are explained on stderr once per kind.
class ReticoInput {
 public:
  ReticoInput(zmq::context_t& ctx, const std::string& endpoint, std::string asr_topic, std::string feedback_topic,
              robot::Source<std::string>& words, std::function<void(TurnEvent)> on_feedback, Console& console,
              int silence_ms, LinkSecurity& security)
      : socket_(ctx, zmq::socket_type::sub), asr_(std::move(asr_topic)), feedback_(std::move(feedback_topic)),
        words_(words), on_feedback_(std::move(on_feedback)), console_(console), silence_(silence_ms) {
    security.client(socket_, "--input retico");
    socket_.set(zmq::sockopt::linger, 0);
    socket_.set(zmq::sockopt::maxmsgsize, std::int64_t{1} << 20);
    socket_.connect(endpoint);  // Retico's writer binds its PUB: its readers connect
    // The bare topics, not TOPIC_!_: a pickling writer's frames then arrive too, to be explained.
    socket_.set(zmq::sockopt::subscribe, asr_);
    if (!feedback_.empty()) socket_.set(zmq::sockopt::subscribe, feedback_);
  }
  ~ReticoInput() { stop(); }

  void start() { thread_ = std::thread([this] { run(); }); }
  void stop() {
    stopping_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::size_t frames() const { return frames_; }

 private:
  using Clock = std::chrono::steady_clock;

  void run() {
    while (!stopping_) {
      // The silence is counted from the last word frame: answers and other topics do not extend it.
      if (!open_.empty() && silence_.count() > 0 && Clock::now() - last_word_ >= silence_) {
        once(kSilence, "retico: " + std::to_string(silence_.count()) +
                           " ms without a word ended the utterance (no COMMIT came; Retico's "
                           "IncrementalizeASRModule sends none; --asr-silence-ms)");
        commit_all();
      }
      if (!readable(socket_, std::chrono::milliseconds(50))) continue;
      zmq::message_t msg;
      if (!socket_.recv(msg, zmq::recv_flags::dontwait)) continue;
      ++frames_;
      if (msg.more()) {  // [topic, body] as a pickling writer sends it: read the rest, explain once
        while (msg.more() && socket_.recv(msg, zmq::recv_flags::none)) {
        }
        once(kMultipart, "retico: a message of several frames was dropped: grpo-robot reads Retico's JSON frames "
                         "(TOPIC_!_{...}, one frame each); a writer made with use_json=False sends pickles");
        continue;
      }
      const auto text = msg.to_string_view();
      const auto sep = text.find("_!_");
      const auto topic = sep == std::string_view::npos ? text : text.substr(0, sep);
      if (topic != asr_ && topic != feedback_) continue;  // a longer topic with the same prefix
      if (sep == std::string_view::npos || text.size() == sep + 3 || text[sep + 3] != '{') {
        once(kNotJson, "retico: frames on topic " + std::string(topic) + " that are not JSON were dropped (a writer " +
                           "made with use_json=False sends pickles, which only Python reads; use Retico's JSON mode)");
        continue;
      }
      try {
        handle(robot::parse_retico_frame(text));
      } catch (const std::exception& e) {
        console_.error("retico frame skipped: " + std::string(e.what()));
      }
    }
  }

  void handle(const robot::ReticoMessage& m) {
    if (m.topic == feedback_) {
      if (m.update_type == robot::UpdateType::kAdd)
        on_feedback_(parse_feedback_message(m.message));
      else
        once(kFeedbackType, "retico: feedback sent as " + std::string(robot::update_type_name(m.update_type)) +
                                " is ignored: an answer comes as an ADD (this is said once)");
      return;
    }
    // Retico's text IUs are strings; an object may carry its text and whether the utterance ends.
    const bool object = m.message.is_object() && m.message.contains("text") && m.message["text"].is_string();
    const auto text = object ? m.message["text"].get<std::string>() : payload_text(m.message);
    last_word_ = Clock::now();
    switch (m.update_type) {
      case robot::UpdateType::kAdd: {
        open_.push_back(words_.add(text));
        auto flag = [&](const char* key) {
          const auto it = object ? m.message.find(key) : m.message.end();
          return object && it != m.message.end() && it->is_boolean() && it->get<bool>();
        };
        if (flag("committed") || flag("final")) commit_all();
        break;
      }
      case robot::UpdateType::kUpdate:
        break;  // Retico's reader ignores UPDATE too
      case robot::UpdateType::kRevoke:
        for (auto it = open_.rbegin(); it != open_.rend(); ++it)
          if (it->payload == text) {
            words_.emit(robot::UpdateType::kRevoke, *it);
            open_.erase(std::next(it).base());
            return;
          }
        console_.error("retico: revoke of \"" + text + "\", which is not an open word: ignored");
        break;
      case robot::UpdateType::kCommit:
        for (auto it = open_.begin(); it != open_.end(); ++it)
          if (it->payload == text) {
            words_.emit(robot::UpdateType::kCommit, *it);
            open_.erase(it);
            return;
          }
        console_.error("retico: commit of \"" + text + "\", which is not an open word: ignored");
        break;
    }
  }

  void commit_all() {
    for (const auto& w : open_) words_.emit(robot::UpdateType::kCommit, w);
    open_.clear();
  }

  enum Note { kSilence, kMultipart, kNotJson, kFeedbackType, kNotes };
  void once(Note n, const std::string& text) {
    if (said_[n]) return;
    said_[n] = true;
    console_.error(text);
  }

  zmq::socket_t socket_;
  std::string asr_, feedback_;
  robot::Source<std::string>& words_;
  std::function<void(TurnEvent)> on_feedback_;
  Console& console_;
  std::chrono::milliseconds silence_;
  std::vector<robot::IncrementalUnit<std::string>> open_;
  Clock::time_point last_word_ = Clock::now();
  bool said_[kNotes] = {};
  std::atomic<bool> stopping_{false};
  std::atomic<std::size_t> frames_{0};
  std::thread thread_;
};

// Publishes each action of a behaviour as a pycozmo command: two-part messages [topic, JSON], in
// order; the bridge on the robot's host runs them one after another (docs/robot.md).
class ZmqExecutor : public robot::Executor {
 public:
  ZmqExecutor(zmq::context_t& ctx, const std::string& endpoint, std::string topic, robot::PycozmoOptions options,
              robot::SpeechFunction speech, int wait_after_bind_ms, LinkSecurity& security)
      : socket_(ctx, zmq::socket_type::pub), topic_(std::move(topic)), options_(options), speech_(std::move(speech)) {
    security.server(socket_, "--executor zmq");
    socket_.set(zmq::sockopt::linger, 0);
    socket_.bind(endpoint);
    // The slow joiner: a bridge's subscription takes a moment to arrive after the bind.
    std::this_thread::sleep_for(std::chrono::milliseconds(wait_after_bind_ms));
  }
  std::vector<robot::TimedAction> execute(const robot::Behavior& behavior) override {
    const auto commands = robot::pycozmo_commands(behavior, options_, speech_);
    auto timed = robot::timeline(behavior);
    ++behaviors_;
    for (std::size_t i = 0; i < commands.size(); ++i) {
      auto c = commands[i];
      c["behavior"] = behaviors_;
      c["seq"] = i;
      c["count"] = commands.size();
      const auto text = c.dump();
      socket_.send(zmq::buffer(topic_), zmq::send_flags::sndmore);
      socket_.send(zmq::buffer(text), zmq::send_flags::none);
      timed[i].start = c["start"].get<double>();
      timed[i].duration = c["duration"].get<double>();
    }
    return timed;
  }

 private:
  zmq::socket_t socket_;
  std::string topic_;
  robot::PycozmoOptions options_;
  robot::SpeechFunction speech_;
  std::int64_t behaviors_ = 0;
};

// A reply peer (where ChildLM runs): a REQ socket, the utterance out, the reply back. A peer that
// does not answer within the timeout is an error; the socket is then made anew (a REQ socket that
// lost its answer cannot send again).
class ZmqResponder : public robot::Responder {
 public:
  ZmqResponder(zmq::context_t& ctx, std::string endpoint, int timeout_ms, LinkSecurity& security, std::size_t max_words = 10)
      : ctx_(ctx), endpoint_(std::move(endpoint)), timeout_ms_(timeout_ms), max_words_(max_words), security_(security) {
    connect();
  }
  std::string reply(const std::string& human) override {
    socket_->send(zmq::buffer(human), zmq::send_flags::none);
    const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms_);
    bool ready = false;
    while (!ready && Clock::now() < deadline)
      ready = readable(*socket_, std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()));
    zmq::message_t msg;
    if (!ready || !socket_->recv(msg, zmq::recv_flags::dontwait)) {
      connect();
      throw std::runtime_error("reply peer " + endpoint_ + ": no reply within " + std::to_string(timeout_ms_) + " ms");
    }
    const auto r = robot::first_words(msg.to_string(), max_words_);
    if (r.empty()) throw std::runtime_error("reply peer " + endpoint_ + ": sent an empty reply");
    return r;
  }

 private:
  void connect() {
    socket_ = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::req);
    security_.client(*socket_, "--responder zmq");
    socket_->set(zmq::sockopt::linger, 0);
    socket_->set(zmq::sockopt::maxmsgsize, std::int64_t{1} << 20);
    socket_->connect(endpoint_);
  }
  zmq::context_t& ctx_;
  std::string endpoint_;
  int timeout_ms_;
  std::size_t max_words_;
  LinkSecurity& security_;
  std::unique_ptr<zmq::socket_t> socket_;
};

// A GRED model as a Retico peer: each decided turn is published as an `emotion` frame (Retico's
// wire format; the message a JSON string {"turn", "emotion", "prompt"}; the first one once the
// peer has subscribed), and the behaviour text is the next `gred` frame (its message the
// behaviour, or a JSON string with "behavior"). No answer in time: a synthesized behaviour, with a
// note.
class GredTopicBehaviors : public BehaviorMaker {
 public:
  GredTopicBehaviors(zmq::context_t& ctx, const std::string& request_bind, const std::string& answer_connect,
                     std::string answer_topic, int timeout_ms, robot::CozmoLimits limits,
                     std::unique_ptr<BehaviorMaker> when_silent, LinkSecurity& security)
      : pub_(ctx, zmq::socket_type::xpub), sub_(ctx, zmq::socket_type::sub), topic_(std::move(answer_topic)),
        timeout_ms_(timeout_ms), limits_(limits), when_silent_(std::move(when_silent)) {
    security.server(pub_, "--gred-request-bind");
    security.client(sub_, "--gred-connect");
    pub_.set(zmq::sockopt::linger, 0);
    sub_.set(zmq::sockopt::linger, 0);
    pub_.bind(request_bind);
    sub_.connect(answer_connect);
    sub_.set(zmq::sockopt::subscribe, topic_ + "_!_");
  }
  void make(TurnEvent& ev) override {
    zmq::message_t stale;
    while (sub_.recv(stale, zmq::recv_flags::dontwait)) {  // answers to turns already done
    }
    robot::ReticoMessage req;
    req.topic = "emotion";
    req.originating_time = robot::retico_time_now();
    req.message = nlohmann::ordered_json({{"turn", ev.id}, {"emotion", ev.decision->emotion},
                                          {"prompt", gred_prompt(ev.decision->emotion)}}).dump();
    req.update_type = robot::UpdateType::kAdd;
    const auto frame = robot::format_retico_frame(req);
    const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms_);
    // A PUB drops what it sends before a subscription arrives: the XPUB tells when the peer has one.
    while (!subscribed_ && Clock::now() < deadline) {
      zmq::message_t sub;
      if (readable(pub_, std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now())) &&
          pub_.recv(sub, zmq::recv_flags::dontwait) && sub.size() > 0 && sub.data<char>()[0] == 1)
        subscribed_ = true;
    }
    pub_.send(zmq::buffer(frame), zmq::send_flags::none);
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) break;
      zmq::message_t msg;
      if (!readable(sub_, left) || !sub_.recv(msg, zmq::recv_flags::dontwait)) continue;
      robot::ReticoMessage m;
      try {
        m = robot::parse_retico_frame(msg.to_string_view());
      } catch (const std::exception& e) {
        ev.behavior_notes.push_back(std::string("GRED frame skipped: ") + e.what());
        continue;
      }
      if (m.topic != topic_ || m.update_type != robot::UpdateType::kAdd) continue;
      std::string text = payload_text(m.message);
      const auto inner = nlohmann::json::parse(text, nullptr, false);
      if (inner.is_object() && inner.contains("behavior") && inner["behavior"].is_string()) {
        if (inner.contains("turn") && inner["turn"] != ev.id) continue;  // another turn's answer
        text = inner["behavior"].get<std::string>();
      }
      use_gred_text(ev, text, limits_);
      return;
    }
    ev.behavior_notes.push_back("GRED peer: no behaviour within " + std::to_string(timeout_ms_) + " ms; a synthesized behaviour is used");
    when_silent_->make(ev);
  }

 private:
  zmq::socket_t pub_, sub_;
  bool subscribed_ = false;
  std::string topic_;
  int timeout_ms_;
  robot::CozmoLimits limits_;
  std::unique_ptr<BehaviorMaker> when_silent_;
};

}  // namespace grpo::robot_app
