#pragma once
// The stages of grpo-robot, each a module on its own thread (grpo/robot/incremental.hpp):
//
//   words --> UtteranceStage --> ReplyStage --> EmotionStage --> BehaviorStage --> RobotStage --> log
//
// Words arrive as incremental units (typed text: one per word, committed at the end of the line;
// Retico ASR: added, revoked and committed as recognised). A committed utterance that is an answer
// ("y", "yes", "that was right", "no", "wrong") becomes a feedback event about the turn just shown;
// anything else a turn. Feedback that comes another way (a ZeroMQ `feedback` message) is put into
// the reply stage's queue, so it reaches the emotion stage in order with the turns.

#include "turn_event.hpp"

#include <grpo/online/protocol.hpp>
#include <grpo/robot/behavior_library.hpp>
#include <grpo/robot/command.hpp>
#include <grpo/robot/incremental.hpp>
#include <grpo/robot/responder.hpp>
#include <grpo/robot/spoken_feedback.hpp>

#include <cstdio>
#include <iostream>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

namespace grpo::robot_app {

using robot::Update;
using robot::UpdateType;

// Whole lines to the terminal from several threads.
class Console {
 public:
  explicit Console(std::ostream& out, bool quiet = false) : out_(out), quiet_(quiet) {}
  void line(const std::string& text) {
    if (quiet_) return;
    std::lock_guard<std::mutex> lock(mutex_);
    out_ << text << "\n" << std::flush;
  }
  void error(const std::string& text) {
    std::lock_guard<std::mutex> lock(mutex_);
    std::cerr << text << "\n" << std::flush;
  }

 private:
  std::ostream& out_;
  bool quiet_;
  std::mutex mutex_;
};

// An answer about the emotion just shown, or nothing for a dialogue turn. Typed "y"/"n" count as
// the keyboard's answer, whole-utterance phrases as spoken ones.
inline std::optional<bool> answer_of(const std::string& text, bool typed, std::string& via) {
  if (typed) {
    try {
      const auto a = online::parse_answer(text);
      if (a) {
        via = "keyboard";
        return a;
      }
    } catch (const std::invalid_argument&) {
    }
  }
  const auto a = robot::spoken_feedback(text);
  if (a) via = "spoken";
  return a;
}

class UtteranceStage : public robot::Module<std::string, TurnEvent> {
 public:
  UtteranceStage(std::string input, bool typed) : Module("utterance"), input_(std::move(input)), typed_(typed) {}
  ~UtteranceStage() override { stop(); }

 protected:
  void process(const Update<std::string>& u) override {
    const auto at = [&] {
      for (std::size_t i = 0; i < words_.size(); ++i)
        if (words_[i].id == u.unit.id) return static_cast<std::ptrdiff_t>(i);
      return static_cast<std::ptrdiff_t>(-1);
    };
    switch (u.type) {
      case UpdateType::kAdd:
        words_.push_back({u.unit.id, u.unit.payload, false});
        break;
      case UpdateType::kUpdate:
        if (at() >= 0) words_[static_cast<std::size_t>(at())].text = u.unit.payload;
        break;
      case UpdateType::kRevoke:
        if (at() >= 0) words_.erase(words_.begin() + at());
        break;
      case UpdateType::kCommit:
        if (at() >= 0) words_[static_cast<std::size_t>(at())].committed = true;
        break;
    }
    bool all = !words_.empty();
    for (const auto& w : words_) all = all && w.committed;
    if (all) finish();
  }

 private:
  struct Word {
    std::uint64_t id;
    std::string text;
    bool committed;
  };

  void finish() {
    TurnEvent ev;
    ev.input = input_;
    std::string text;
    for (const auto& w : words_) {
      if (w.text.find_first_not_of(" \t\r\n") == std::string::npos) continue;
      ev.words.push_back(w.text);
      text += (text.empty() ? "" : " ") + w.text;
    }
    words_.clear();
    if (text.empty()) return;
    ev.utterance = text;
    std::string via;
    if (const auto a = answer_of(text, typed_, via)) {
      ev.kind = TurnEvent::Kind::kFeedback;
      ev.approved = *a;
      ev.feedback_via = via;
      ev.feedback_text = text;
    }
    emit_committed(std::move(ev));
  }

  std::string input_;
  bool typed_;
  std::vector<Word> words_;
};

class ReplyStage : public robot::Module<TurnEvent, TurnEvent> {
 public:
  explicit ReplyStage(std::unique_ptr<robot::Responder> responder) : Module("reply"), responder_(std::move(responder)) {}
  ~ReplyStage() override { stop(); }

 protected:
  void process(const Update<TurnEvent>& u) override {
    if (u.type != UpdateType::kCommit) return;
    auto ev = u.unit.payload;
    if (ev.kind == TurnEvent::Kind::kTurn && responder_) {
      const auto t0 = Clock::now();
      try {
        ev.reply = responder_->reply(ev.utterance);
      } catch (const std::exception& e) {
        ev.reply_error = e.what();  // the turn goes on without a reply
      }
      ev.reply_ms = ms_since(t0);
    }
    emit_committed(std::move(ev), u.unit.id);
  }

 private:
  std::unique_ptr<robot::Responder> responder_;
};

class EmotionStage : public robot::Module<TurnEvent, TurnEvent> {
 public:
  EmotionStage(online::EmotionManager& manager, Console& console) : Module("emotion"), manager_(manager), console_(console) {}
  ~EmotionStage() override { stop(); }

 protected:
  void process(const Update<TurnEvent>& u) override {
    if (u.type != UpdateType::kCommit) return;
    auto ev = u.unit.payload;
    if (ev.kind == TurnEvent::Kind::kTurn) {
      if (!ev.reply_error.empty()) console_.error("reply failed: " + ev.reply_error);
      try {
        ev.decision = manager_.decide(ev.utterance, ev.reply.empty() ? std::nullopt : std::optional<std::string>(ev.reply));
        ev.id = ev.decision->id;
        last_id_ = ev.id;
      } catch (const std::exception& e) {
        ev.decision_error = e.what();
        console_.error("no decision: " + ev.decision_error);
      }
    } else {
      if (ev.id.empty()) ev.id = last_id_;
      if (ev.id.empty()) {
        ev.feedback_error = "no turn to answer yet";
      } else {
        try {
          ev.feedback = manager_.feedback(ev.id, ev.approved);
        } catch (const std::exception& e) {
          ev.feedback_error = e.what();
        }
      }
      if (!ev.feedback_error.empty()) console_.error("answer \"" + ev.feedback_text + "\" not used: " + ev.feedback_error);
    }
    emit_committed(std::move(ev), u.unit.id);
  }

 private:
  online::EmotionManager& manager_;
  Console& console_;
  std::string last_id_;
};

// Makes the behaviour of a decided turn.
class BehaviorMaker {
 public:
  virtual ~BehaviorMaker() = default;
  virtual void make(TurnEvent& ev) = 0;
};

// Recombines the emotion's behaviours from the library, with the novelty rule.
class SynthesizedBehaviors : public BehaviorMaker {
 public:
  SynthesizedBehaviors(robot::BehaviorLibrary library, robot::SynthesisOptions options)
      : library_(std::move(library)), synth_(library_, options) {}
  void make(TurnEvent& ev) override {
    ev.behavior = synth_.next(static_cast<std::size_t>(ev.decision->emotion_index));
    ev.behavior_source = "synthesized";
  }

 private:
  robot::BehaviorLibrary library_;
  robot::BehaviorSynthesizer synth_;
};

// GRED's prompt for an emotion.
inline std::string gred_prompt(const std::string& emotion) {
  return "<|startoftext|>Emotion: " + emotion + " <|endoftext|> Behaviors:";
}

// Text from a GRED model through the strict parser: an unparsable one gives the emotion's fallback;
// a model that cannot answer gives a synthesized behaviour (and says so in the notes).
inline void use_gred_text(TurnEvent& ev, const std::string& text, const robot::CozmoLimits& limits) {
  ev.gred_text = text;
  const auto k = static_cast<std::size_t>(ev.decision->emotion_index);
  try {
    ev.behavior = robot::parse_behavior(text);
    ev.behavior_source = "gred";
  } catch (const robot::BehaviorError& e) {
    ev.behavior_notes.push_back(std::string(e.what()) + "; the fallback behaviour is used");
    ev.behavior = robot::fallback_behavior(k);
    ev.behavior_source = "fallback";
  }
  auto changes = robot::clamp_behavior(ev.behavior, limits);
  ev.behavior_notes.insert(ev.behavior_notes.end(), changes.begin(), changes.end());
}

// A GRED model run as a command: its prompt on stdin, the behaviour as the first line it prints.
class GredCommandBehaviors : public BehaviorMaker {
 public:
  GredCommandBehaviors(std::vector<std::string> argv, int timeout_ms, robot::CozmoLimits limits,
                       std::unique_ptr<BehaviorMaker> when_silent)
      : argv_(std::move(argv)), timeout_ms_(timeout_ms), limits_(limits), when_silent_(std::move(when_silent)) {}
  void make(TurnEvent& ev) override {
    robot::CommandOptions o;
    o.what = "GRED command";
    o.timeout_ms = timeout_ms_;
    std::string text;
    try {
      text = robot::run_command(argv_, gred_prompt(ev.decision->emotion), o);
    } catch (const std::exception& e) {
      ev.behavior_notes.push_back(std::string(e.what()) + "; a synthesized behaviour is used");
      when_silent_->make(ev);
      return;
    }
    use_gred_text(ev, text, limits_);
  }

 private:
  std::vector<std::string> argv_;
  int timeout_ms_;
  robot::CozmoLimits limits_;
  std::unique_ptr<BehaviorMaker> when_silent_;
};

class BehaviorStage : public robot::Module<TurnEvent, TurnEvent> {
 public:
  explicit BehaviorStage(std::unique_ptr<BehaviorMaker> maker) : Module("behavior"), maker_(std::move(maker)) {}
  ~BehaviorStage() override { stop(); }

 protected:
  void process(const Update<TurnEvent>& u) override {
    if (u.type != UpdateType::kCommit) return;
    auto ev = u.unit.payload;
    if (ev.kind == TurnEvent::Kind::kTurn && ev.decision) {
      maker_->make(ev);
    }
    emit_committed(std::move(ev), u.unit.id);
  }

 private:
  std::unique_ptr<BehaviorMaker> maker_;
};

class RobotStage : public robot::Module<TurnEvent, TurnEvent> {
 public:
  RobotStage(robot::Executor& executor, Console& console) : Module("robot"), executor_(executor), console_(console) {}
  ~RobotStage() override { stop(); }

 protected:
  void process(const Update<TurnEvent>& u) override {
    if (u.type != UpdateType::kCommit) return;
    auto ev = u.unit.payload;
    if (ev.kind == TurnEvent::Kind::kTurn && ev.decision) {
      try {
        ev.executed = executor_.execute(ev.behavior);
      } catch (const std::exception& e) {
        ev.executor_error = e.what();
        console_.error("[" + ev.id + "] the robot could not run the behaviour: " + ev.executor_error);
      }
      ev.total_ms = ms_since(ev.committed_at);
    }
    emit_committed(std::move(ev), u.unit.id);
  }

 private:
  robot::Executor& executor_;
  Console& console_;
};

}  // namespace grpo::robot_app
