#pragma once
/// \file
/// Cozmo behaviours in GRED's token grammar (torch-free): a strict parser, range clamping to what
/// the robot can do, a fallback behaviour per emotion, and the text form back.
///
/// A behaviour is a sequence of action tokens separated by whitespace, each `action_arg1_arg2`.
/// Each token is one of six kinds of action (a behaviour holds any number of them):
///
///     display_oled_face_image_face{N}_{seconds}   face image N (1..18), shown for `seconds`
///     say_text_{text}_{a}_{b}                     `text` may hold spaces and punctuation; a, b: 0 or 1
///     turn_in_place_{degrees}_{speed}             signed degrees, degrees per second
///     drive_straight_{mm}_{speed}                 signed millimetres, mm per second
///     set_head_angle_{degrees}_{duration}         degrees (Cozmo: -25 .. 44.5), seconds
///     set_lift_height_{fraction}_{duration}       0 (down) .. 1 (up), seconds
///
/// Numbers are decimal (`-30`, `0.5`). A `say_text` token ends at the first `_{0|1}_{0|1}` that is
/// followed by whitespace or the end, so `say_text_boo hoo!_1_1` is one token with text "boo hoo!".
///
/// Example:
///
///     auto b = grpo::robot::parse_behavior("say_text_woot!_1_1 display_oled_face_image_face17_0.2 "
///                                          "turn_in_place_30_500 set_head_angle_60_1");
///     auto notes = grpo::robot::clamp_behavior(b, grpo::robot::CozmoLimits());  // head 60 -> 44.5
///     std::string text = grpo::robot::to_string(b);
///     auto safe = grpo::robot::parse_or_fallback("turn_in_place_30", 4, {}, &notes);  // joy's fallback

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace grpo::robot {

enum class ActionKind { kFace, kSay, kTurn, kDrive, kHead, kLift };

/// The token name of an action kind ("display_oled_face_image", "say_text", ...).
const char* action_name(ActionKind kind);

/// One action. Which fields apply depends on `kind`; the others stay at their defaults.
struct Action {
  ActionKind kind = ActionKind::kFace;
  int face = 1;            ///< kFace: the face image number
  std::string text;        ///< kSay: what to say (never empty)
  bool flag_a = false;     ///< kSay: GRED's first flag (the `a` of say_text_{text}_{a}_{b})
  bool flag_b = false;     ///< kSay: GRED's second flag
  double amount = 0;       ///< kTurn: degrees; kDrive: mm; kHead: degrees; kLift: fraction 0..1
  double rate = 0;         ///< kTurn: degrees/s; kDrive: mm/s
  double seconds = 0;      ///< kFace: how long it shows; kHead, kLift: the movement's duration

  bool operator==(const Action& o) const;
  bool operator!=(const Action& o) const { return !(*this == o); }
};

struct Behavior {
  std::vector<Action> actions;
  bool operator==(const Behavior& o) const { return actions == o.actions; }
  bool operator!=(const Behavior& o) const { return !(*this == o); }
};

/// A behaviour text that is not in the grammar; what() names the token (1-based), its text and
/// what was expected, in one line.
class BehaviorError : public std::runtime_error {
 public:
  BehaviorError(std::size_t token, const std::string& message)
      : std::runtime_error(message), token_(token) {}
  std::size_t token() const { return token_; }

 private:
  std::size_t token_;
};

/// Parses a behaviour; throws BehaviorError for anything outside the grammar (an unknown action,
/// a missing or extra argument, a number that is not one, a flag other than 0 or 1, an empty text,
/// an empty behaviour). Values are kept as written: clamp_behavior() fits them to a robot.
Behavior parse_behavior(std::string_view text);

/// The token form, which parse_behavior() reads back to an equal behaviour (numbers are written
/// with up to 4 significant decimals; a parsed behaviour's numbers round-trip exactly).
std::string to_string(const Action& action);
std::string to_string(const Behavior& behavior);

/// What a Cozmo can do (pycozmo's ranges) and the house rules of a behaviour.
struct CozmoLimits {
  int face_min = 1, face_max = 18;           ///< face images that exist
  double face_seconds_min = 0.1, face_seconds_max = 5;
  double head_min = -25, head_max = 44.5;    ///< degrees
  double lift_min = 0, lift_max = 1;         ///< fraction of the lift's travel
  double move_seconds_min = 0.1, move_seconds_max = 5;  ///< head and lift movements
  double turn_degrees_max = 360;             ///< per turn, either sign
  double turn_speed_min = 10, turn_speed_max = 500;     ///< degrees/s
  double drive_mm_max = 300;                 ///< per drive, either sign
  double drive_speed_min = 10, drive_speed_max = 200;   ///< mm/s (pycozmo's wheel maximum)
  std::size_t text_max_chars = 80;           ///< longer speech is cut at a word boundary
  std::size_t actions_max = 16;              ///< longer behaviours lose their tail
  /// Turn back at the end so the robot faces the person again (GRED behaviours often leave it
  /// turned away): a final turn_in_place that cancels the net rotation.
  bool return_to_heading = true;
};

/// Fits every value into `limits` (in place) and returns one line per change ("action 3
/// set_head_angle: 60 degrees -> 44.5"), empty when nothing changed.
std::vector<std::string> clamp_behavior(Behavior& behavior, const CozmoLimits& limits);

/// A safe behaviour for each of the paper's six clusters (class index 0..5 in EMRO's order,
/// grpo/data/labels.hpp); throws std::out_of_range for another index.
Behavior fallback_behavior(std::size_t emotion_index);

/// parse_behavior() then clamp_behavior(); an unparsable or empty text gives the emotion's
/// fallback instead. Every change and the parse error, if any, are appended to `notes`.
Behavior parse_or_fallback(std::string_view text, std::size_t emotion_index, const CozmoLimits& limits,
                           std::vector<std::string>* notes = nullptr);

}  // namespace grpo::robot
