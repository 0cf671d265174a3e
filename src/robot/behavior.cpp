#include "grpo/robot/behavior.hpp"

#include "detail/text_util.hpp"

#include <algorithm>
#include <charconv>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace grpo::robot {
namespace {

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }

std::string quoted(std::string_view token) { return "'" + grpo::detail::printable(token, 60) + "'"; }

// A strict decimal: [+-]digits[.digits] or [+-].digits; no exponent, no spaces, no hex.
bool parse_number(std::string_view s, double* out) {
  std::size_t i = 0;
  if (i < s.size() && (s[i] == '-' || s[i] == '+')) ++i;
  std::size_t digits = 0;
  while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i, ++digits;
  if (i < s.size() && s[i] == '.') {
    ++i;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i, ++digits;
  }
  if (digits == 0 || i != s.size() || s.size() > 32) return false;
  const std::string copy(s);
  *out = std::strtod(copy.c_str(), nullptr);
  return std::isfinite(*out);
}

// The shortest fixed-point text that reads back to `v` exactly.
std::string number_text(double v) {
  char buf[512];
  const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed);
  std::string s(buf, r.ptr);
  if (s == "-0") s = "0";
  return s;
}

struct Prefix {
  const char* text;
  ActionKind kind;
};

constexpr Prefix kPrefixes[] = {
    {"display_oled_face_image_face", ActionKind::kFace}, {"say_text_", ActionKind::kSay},
    {"turn_in_place_", ActionKind::kTurn},               {"drive_straight_", ActionKind::kDrive},
    {"set_head_angle_", ActionKind::kHead},              {"set_lift_height_", ActionKind::kLift},
};

// What the two numbers of each action mean, for error messages.
const char* argument_names(ActionKind kind) {
  switch (kind) {
    case ActionKind::kFace: return "face{N}_{seconds}";
    case ActionKind::kSay: return "{text}_{a}_{b}";
    case ActionKind::kTurn: return "{degrees}_{speed}";
    case ActionKind::kDrive: return "{mm}_{speed}";
    case ActionKind::kHead: return "{degrees}_{duration}";
    case ActionKind::kLift: return "{fraction}_{duration}";
  }
  return "";
}

void clamp_value(double& v, double lo, double hi, const std::string& what, const char* unit,
                 std::vector<std::string>& notes) {
  const double before = v;
  if (!std::isfinite(v)) v = std::isnan(v) ? lo : (v > 0 ? hi : lo);
  v = std::min(hi, std::max(lo, v));
  if (v != before || std::isnan(before))
    notes.push_back(what + ": " + number_text(before) + unit + " -> " + number_text(v));
}

// A turn or drive: the signed amount within ±max_amount, the speed positive (the amount carries
// the direction) within [speed_min, speed_max].
void clamp_move(Action& a, double max_amount, double speed_min, double speed_max, const std::string& what,
                const std::string& unit, const char* amount_name, std::vector<std::string>& notes) {
  clamp_value(a.amount, -max_amount, max_amount, what, unit.c_str(), notes);
  if (a.rate < 0) {
    notes.push_back(what + ": speed " + number_text(a.rate) + " -> " + number_text(-a.rate) + " (the sign is the " + amount_name +
                    "'s)");
    a.rate = -a.rate;
  }
  clamp_value(a.rate, speed_min, speed_max, what + " speed", (unit + "/s").c_str(), notes);
}

}  // namespace

const char* action_name(ActionKind kind) {
  switch (kind) {
    case ActionKind::kFace: return "display_oled_face_image";
    case ActionKind::kSay: return "say_text";
    case ActionKind::kTurn: return "turn_in_place";
    case ActionKind::kDrive: return "drive_straight";
    case ActionKind::kHead: return "set_head_angle";
    case ActionKind::kLift: return "set_lift_height";
  }
  return "?";
}

bool Action::operator==(const Action& o) const {
  return kind == o.kind && face == o.face && text == o.text && flag_a == o.flag_a && flag_b == o.flag_b &&
         amount == o.amount && rate == o.rate && seconds == o.seconds;
}

Behavior parse_behavior(std::string_view s) {
  Behavior b;
  std::size_t i = 0, token = 0;
  while (true) {
    while (i < s.size() && is_space(s[i])) ++i;
    if (i >= s.size()) break;
    ++token;
    const Prefix* prefix = nullptr;
    for (const auto& p : kPrefixes)
      if (s.compare(i, std::char_traits<char>::length(p.text), p.text) == 0) {
        prefix = &p;
        break;
      }
    std::size_t end = i;
    while (end < s.size() && !is_space(s[end])) ++end;
    const auto word = s.substr(i, end - i);
    const auto where = "behaviour token " + std::to_string(token) + " " + quoted(word) + ": ";
    if (prefix == nullptr)
      throw BehaviorError(token, where + "not one of the six actions (display_oled_face_image_face, say_text, "
                                         "turn_in_place, drive_straight, set_head_angle, set_lift_height)");
    const auto args_begin = i + std::char_traits<char>::length(prefix->text);
    Action a;
    a.kind = prefix->kind;
    if (prefix->kind == ActionKind::kSay) {
      // The text runs to the first _{0|1}_{0|1} that ends the token.
      std::size_t j = args_begin, found = std::string_view::npos;
      for (; j + 4 <= s.size(); ++j) {
        if (s[j] == '_' && (s[j + 1] == '0' || s[j + 1] == '1') && s[j + 2] == '_' && (s[j + 3] == '0' || s[j + 3] == '1') &&
            (j + 4 == s.size() || is_space(s[j + 4]))) {
          found = j;
          break;
        }
      }
      if (found == std::string_view::npos)
        throw BehaviorError(token, where + "say_text needs {text}_{a}_{b} with a and b 0 or 1 (the token is incomplete)");
      const auto text = s.substr(args_begin, found - args_begin);
      std::size_t first = 0, last = text.size();
      while (first < last && text[first] == ' ') ++first;
      while (last > first && text[last - 1] == ' ') --last;
      if (first == last) throw BehaviorError(token, where + "say_text has no text");
      for (char c : text)
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
          throw BehaviorError(token, where + "say_text holds a control character");
      a.text = std::string(text.substr(first, last - first));
      a.flag_a = s[found + 1] == '1';
      a.flag_b = s[found + 3] == '1';
      b.actions.push_back(std::move(a));
      i = found + 4;
      continue;
    }
    const auto args = s.substr(args_begin, end - args_begin);
    const auto sep = args.find('_');
    double x = 0, y = 0;
    if (sep == std::string_view::npos || args.find('_', sep + 1) != std::string_view::npos ||
        !parse_number(args.substr(0, sep), &x) || !parse_number(args.substr(sep + 1), &y))
      throw BehaviorError(token, where + std::string(action_name(prefix->kind)) + " needs two decimal numbers " +
                                     argument_names(prefix->kind));
    switch (prefix->kind) {
      case ActionKind::kFace:
        if (x != std::floor(x) || std::abs(x) > 1e6)
          throw BehaviorError(token, where + "the face image is not a whole number");
        a.face = static_cast<int>(x);
        a.seconds = y;
        break;
      case ActionKind::kTurn:
      case ActionKind::kDrive:
        a.amount = x;
        a.rate = y;
        break;
      case ActionKind::kHead:
      case ActionKind::kLift:
        a.amount = x;
        a.seconds = y;
        break;
      case ActionKind::kSay: break;
    }
    b.actions.push_back(a);
    i = end;
  }
  if (b.actions.empty()) throw BehaviorError(0, "the behaviour is empty");
  return b;
}

std::string to_string(const Action& a) {
  switch (a.kind) {
    case ActionKind::kFace: return "display_oled_face_image_face" + std::to_string(a.face) + "_" + number_text(a.seconds);
    case ActionKind::kSay:
      return std::string("say_text_") + a.text + "_" + (a.flag_a ? "1" : "0") + "_" + (a.flag_b ? "1" : "0");
    case ActionKind::kTurn: return "turn_in_place_" + number_text(a.amount) + "_" + number_text(a.rate);
    case ActionKind::kDrive: return "drive_straight_" + number_text(a.amount) + "_" + number_text(a.rate);
    case ActionKind::kHead: return "set_head_angle_" + number_text(a.amount) + "_" + number_text(a.seconds);
    case ActionKind::kLift: return "set_lift_height_" + number_text(a.amount) + "_" + number_text(a.seconds);
  }
  return "";
}

std::string to_string(const Behavior& b) {
  std::string out;
  for (const auto& a : b.actions) {
    if (!out.empty()) out += ' ';
    out += to_string(a);
  }
  return out;
}

std::vector<std::string> clamp_behavior(Behavior& b, const CozmoLimits& lim) {
  std::vector<std::string> notes;
  const std::size_t room = lim.return_to_heading ? std::max<std::size_t>(lim.actions_max, 2) - 1 : lim.actions_max;
  if (b.actions.size() > room) {
    notes.push_back(std::to_string(b.actions.size()) + " actions -> " + std::to_string(room) + " (the longest behaviour)");
    b.actions.resize(room);
  }
  double heading = 0, last_turn_speed = 0;
  for (std::size_t k = 0; k < b.actions.size(); ++k) {
    auto& a = b.actions[k];
    const auto what = "action " + std::to_string(k + 1) + " " + action_name(a.kind);
    switch (a.kind) {
      case ActionKind::kFace: {
        double face = a.face;
        clamp_value(face, lim.face_min, lim.face_max, what + " image", "", notes);
        a.face = static_cast<int>(face);
        clamp_value(a.seconds, lim.face_seconds_min, lim.face_seconds_max, what + " seconds", " s", notes);
        break;
      }
      case ActionKind::kSay:
        if (a.text.size() > std::max<std::size_t>(lim.text_max_chars, 1)) {
          const auto limit = std::max<std::size_t>(lim.text_max_chars, 1);  // speech is never cut to nothing
          auto cut = a.text.rfind(' ', limit);
          if (cut == std::string::npos || cut == 0) cut = limit;
          while (cut > 1 && (static_cast<unsigned char>(a.text[cut]) & 0xC0) == 0x80) --cut;  // not inside a UTF-8 character
          const auto before = a.text.size();
          a.text.resize(cut);
          while (a.text.size() > 1 && a.text.back() == ' ') a.text.pop_back();  // reads back the same
          notes.push_back(what + ": " + std::to_string(before) + " characters -> " + std::to_string(a.text.size()));
        }
        break;
      case ActionKind::kTurn:
        clamp_move(a, lim.turn_degrees_max, lim.turn_speed_min, lim.turn_speed_max, what, " degrees", "angle", notes);
        heading += a.amount;
        last_turn_speed = a.rate;
        break;
      case ActionKind::kDrive:
        clamp_move(a, lim.drive_mm_max, lim.drive_speed_min, lim.drive_speed_max, what, " mm", "distance", notes);
        break;
      case ActionKind::kHead:
        clamp_value(a.amount, lim.head_min, lim.head_max, what, " degrees", notes);
        clamp_value(a.seconds, lim.move_seconds_min, lim.move_seconds_max, what + " duration", " s", notes);
        break;
      case ActionKind::kLift:
        clamp_value(a.amount, lim.lift_min, lim.lift_max, what, "", notes);
        clamp_value(a.seconds, lim.move_seconds_min, lim.move_seconds_max, what + " duration", " s", notes);
        break;
    }
  }
  if (lim.return_to_heading) {
    double net = std::fmod(heading, 360.0);  // (-360, 360)
    if (net > 180) net -= 360;
    if (net <= -180) net += 360;
    if (std::abs(net) > 1e-9) {
      Action back;
      back.kind = ActionKind::kTurn;
      back.amount = -net;
      back.rate = last_turn_speed > 0 ? last_turn_speed : std::min(lim.turn_speed_max, std::max(lim.turn_speed_min, 100.0));
      b.actions.push_back(back);
      notes.push_back("turned back " + number_text(-net) + " degrees at the end to face the person again");
    }
  }
  return notes;
}

Behavior fallback_behavior(std::size_t emotion_index) {
  // Calm, short, in range, ending where they started: what the robot does when a behaviour
  // cannot be used. Written for this project, one per cluster in EMRO's order.
  static const char* const kFallbacks[] = {
      // anger / frustration
      "display_oled_face_image_face3_1 set_head_angle_-10_0.5 say_text_hmph!_1_1 set_lift_height_0_0.3",
      // confusion / sorrow / boredom
      "display_oled_face_image_face7_1 set_head_angle_-20_1 say_text_oh..._1_0 set_lift_height_0_0.5",
      // disgust / surprise / fear
      "display_oled_face_image_face11_0.5 drive_straight_-50_100 say_text_whoa!_1_1 drive_straight_50_100",
      // interest / desire
      "set_head_angle_30_0.5 display_oled_face_image_face5_1 say_text_ooh, what is that?_1_1",
      // joy / hope
      "display_oled_face_image_face17_0.5 say_text_yay!_1_1 set_lift_height_1_0.2 set_lift_height_0_0.2",
      // understanding / gratitude / relief
      "set_head_angle_10_0.5 display_oled_face_image_face8_1 say_text_thank you!_1_1",
  };
  if (emotion_index >= sizeof kFallbacks / sizeof kFallbacks[0])
    throw std::out_of_range("no fallback behaviour for emotion index " + std::to_string(emotion_index) + " (0..5)");
  return parse_behavior(kFallbacks[emotion_index]);
}

Behavior parse_or_fallback(std::string_view text, std::size_t emotion_index, const CozmoLimits& limits,
                           std::vector<std::string>* notes) {
  Behavior b;
  try {
    b = parse_behavior(text);
  } catch (const BehaviorError& e) {
    if (notes != nullptr) notes->push_back(std::string(e.what()) + "; the fallback behaviour is used");
    b = fallback_behavior(emotion_index);
  }
  auto changes = clamp_behavior(b, limits);
  if (notes != nullptr) notes->insert(notes->end(), changes.begin(), changes.end());
  return b;
}

}  // namespace grpo::robot
