#include "grpo/robot/cozmo_commands.hpp"

#include "grpo/robot/command.hpp"

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace grpo::robot {
namespace {

constexpr double kPi = 3.14159265358979323846;

// ------------------------------------------------------------------------------------ faces

enum class EyeShape { kBlock, kArc, kClosed, kRing };

// One eye: a shape centred at (cx, cy), w x h pixels; `cut` slants its top edge: > 0 lowers the
// inner corner (anger), < 0 the outer one (sadness), by that many pixels.
struct Eye {
  EyeShape shape = EyeShape::kBlock;
  int cx = 0, cy = 16, w = 20, h = 20, cut = 0;
};

struct Face {
  Eye left, right;
};

Eye eye(EyeShape s, int w, int h, int dx = 0, int dy = 0, int cut = 0) {
  Eye e;
  e.shape = s;
  e.cx = dx;  // offset until placed
  e.cy = 16 + dy;
  e.w = w;
  e.h = h;
  e.cut = cut;
  return e;
}

Face both(Eye e) {
  Face f{e, e};
  f.left.cx = 40 + e.cx;
  f.right.cx = 88 + e.cx;
  return f;
}

Face pair(Eye l, Eye r) {
  Face f{l, r};
  f.left.cx = 40 + l.cx;
  f.right.cx = 88 + r.cx;
  return f;
}

Face face_spec(int n) {
  using S = EyeShape;
  switch (n) {
    case 1: return both(eye(S::kBlock, 20, 20));                         // neutral
    case 2: return both(eye(S::kBlock, 24, 28));                         // wide open: surprise
    case 3: return both(eye(S::kArc, 24, 14));                           // happy arcs
    case 4: return both(eye(S::kClosed, 24, 3));                         // closed: content, sleepy
    case 5: return both(eye(S::kBlock, 22, 16, 0, 2, -7));               // sad: outer corners droop
    case 6: return both(eye(S::kBlock, 16, 12, 0, 6, -5));               // small and low: down, sad
    case 7: return pair(eye(S::kBlock, 20, 20), eye(S::kBlock, 14, 10, 0, 3));  // uneven: confused
    case 8: return both(eye(S::kArc, 28, 18, 0, -3));                    // big arcs, raised: excited
    case 9: return both(eye(S::kBlock, 22, 18, 0, 1, 7));                // angry: inner corners low
    case 10: return both(eye(S::kBlock, 26, 16, 0, 2, 11));              // furious
    case 11: return both(eye(S::kBlock, 18, 20, -14));                   // looking left
    case 12: return both(eye(S::kBlock, 18, 20, 14));                    // looking right
    case 13: return both(eye(S::kBlock, 12, 28));                        // tall and narrow: alert
    case 14: return both(eye(S::kBlock, 24, 6));                         // squint: doubt
    case 15: return both(eye(S::kRing, 22, 22));                         // rings: amazed
    case 16: return both(eye(S::kBlock, 18, 14, 0, -7));                 // looking up: thinking
    case 17: return both(eye(S::kArc, 30, 20, 0, -1));                   // joy
    case 18: return pair(eye(S::kArc, 22, 14), eye(S::kBlock, 20, 20));  // wink
    default: break;
  }
  throw std::out_of_range("no face image " + std::to_string(n) + " (faces are 1..18)");
}

void set_pixel(FaceBitmap& img, int x, int y) {
  if (x < 0 || x >= kFaceWidth || y < 0 || y >= kFaceHeight) return;
  img[static_cast<std::size_t>(y * (kFaceWidth / 8) + x / 8)] |= static_cast<std::uint8_t>(0x80u >> (x % 8));
}

// Whether (x, y) is inside eye e; `inner_right` says on which side the face's centre is.
bool inside(const Eye& e, int x, int y, bool inner_right) {
  const double hx = e.w / 2.0, hy = e.h / 2.0;
  const double u = (x + 0.5 - e.cx) / hx, v = (y + 0.5 - e.cy) / hy;  // -1..1 inside the box
  if (std::abs(u) > 1 || std::abs(v) > 1) return false;
  switch (e.shape) {
    case EyeShape::kBlock: {
      const double r = 0.35;  // rounded corners
      const double du = std::max(0.0, std::abs(u) - (1 - r)), dv = std::max(0.0, std::abs(v) - (1 - r));
      if (du * du + dv * dv > r * r) return false;
      if (e.cut != 0) {
        // the top edge slants: distance below the box top, growing toward the cut side
        const double toward_inner = inner_right ? (u + 1) / 2 : (1 - u) / 2;  // 0 outer .. 1 inner
        const double frac = e.cut > 0 ? toward_inner : 1 - toward_inner;
        const double drop = std::abs(e.cut) * frac;  // pixels
        if (y + 0.5 < e.cy - hy + drop) return false;
      }
      return true;
    }
    case EyeShape::kArc: {  // the upper half of a thick elliptical ring, standing on the box's bottom: ^
      const double vv = (y + 0.5 - (e.cy + hy)) / (2 * hy);  // -1 at the top .. 0 at the bottom
      const double d = std::sqrt(u * u + vv * vv);
      return d <= 1.0 && d >= 0.55;
    }
    case EyeShape::kClosed: return true;
    case EyeShape::kRing: {
      const double d = std::sqrt(u * u + v * v);
      return d <= 1.0 && d >= 0.6;
    }
  }
  return false;
}

// ------------------------------------------------------------------------------------ WAV

std::uint32_t le32(std::string_view s, std::size_t at) {
  return static_cast<std::uint32_t>(static_cast<unsigned char>(s[at])) |
         static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 1])) << 8 |
         static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 2])) << 16 |
         static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 3])) << 24;
}
std::uint32_t le16(std::string_view s, std::size_t at) {
  return static_cast<std::uint32_t>(static_cast<unsigned char>(s[at])) |
         static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 1])) << 8;
}

const char kBase64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

// v rounded to `digits` decimals, as the double nearest that decimal (it prints as the decimal:
// 0.2, not the 0.19999999999999998 that multiplying by a step of 1e-3 can give).
double round_to(double v, int digits) {
  const double scale = std::pow(10.0, digits);
  return std::round(v * scale) / scale;
}

}  // namespace

FaceBitmap face_bitmap(int face) {
  const Face f = face_spec(face);
  FaceBitmap img{};
  for (int y = 0; y < kFaceHeight; ++y)
    for (int x = 0; x < kFaceWidth; ++x)
      if (inside(f.left, x, y, /*inner_right=*/true) || inside(f.right, x, y, /*inner_right=*/false)) set_pixel(img, x, y);
  return img;
}

bool face_pixel(const FaceBitmap& img, int x, int y) {
  if (x < 0 || x >= kFaceWidth || y < 0 || y >= kFaceHeight) throw std::out_of_range("face_pixel: outside 128 x 32");
  return (img[static_cast<std::size_t>(y * (kFaceWidth / 8) + x / 8)] & (0x80u >> (x % 8))) != 0;
}

std::string face_ascii(const FaceBitmap& img) {
  std::string s;
  for (int y = 0; y < kFaceHeight; ++y) {
    for (int x = 0; x < kFaceWidth; ++x) s += face_pixel(img, x, y) ? '#' : '.';
    s += '\n';
  }
  return s;
}

SpeechFunction espeak_speech(std::string voice, int words_per_minute, int timeout_ms) {
  return [voice = std::move(voice), words_per_minute, timeout_ms](const std::string& text) {
    CommandOptions o;
    o.what = "speech command";
    o.output = CommandOutput::kAll;
    o.timeout_ms = timeout_ms;
    return with_true_wav_sizes(
        run_command({"espeak-ng", "--stdout", "-v", voice, "-s", std::to_string(words_per_minute)}, text, o));
  };
}

double wav_seconds(std::string_view w) { return wav_info(w).seconds; }

WavInfo wav_info(std::string_view w) {
  if (w.size() < 12 || w.substr(0, 4) != "RIFF" || w.substr(8, 4) != "WAVE")
    throw std::invalid_argument("not a RIFF/WAVE file");
  std::size_t at = 12;
  std::uint32_t channels = 0, rate = 0, bits = 0;
  bool have_fmt = false;
  while (at + 8 <= w.size()) {
    const auto id = w.substr(at, 4);
    std::uint64_t size = le32(w, at + 4);
    if (id == "fmt ") {
      if (size < 16 || at + 8 + 16 > w.size()) throw std::invalid_argument("WAV fmt chunk too short");
      if (le16(w, at + 8) != 1) throw std::invalid_argument("WAV is not PCM");
      channels = le16(w, at + 10);
      rate = le32(w, at + 12);
      bits = le16(w, at + 22);
      if (bits != 16) throw std::invalid_argument("WAV has " + std::to_string(bits) + "-bit samples (need 16)");
      if (channels == 0 || rate == 0) throw std::invalid_argument("WAV has no channels or no sample rate");
      have_fmt = true;
    } else if (id == "data") {
      if (!have_fmt) throw std::invalid_argument("WAV data before its fmt chunk");
      // espeak-ng writing to a pipe cannot seek back: its sizes stay 0x7fffffff; the bytes present count
      const std::uint64_t present = w.size() - (at + 8);
      if (size > present) size = present;
      return WavInfo{channels, rate, static_cast<double>(size) / (static_cast<double>(channels) * 2.0 * rate)};
    }
    at += 8 + size + (size & 1);
  }
  throw std::invalid_argument(have_fmt ? "WAV has no data chunk" : "WAV has no fmt chunk");
}

std::string with_true_wav_sizes(std::string w) {
  wav_info(w);  // a 16-bit PCM WAV with fmt before data, or the reason it is not
  auto put32 = [&w](std::size_t at, std::uint64_t v) {
    for (int k = 0; k < 4; ++k) w[at + k] = static_cast<char>((v >> (8 * k)) & 255);
  };
  std::size_t at = 12;
  for (;;) {  // wav_info found a data chunk, so this loop reaches it
    const auto id = std::string_view(w).substr(at, 4);
    const std::uint64_t size = le32(w, at + 4);
    if (id == "data") {
      const std::uint64_t after = w.size() - (at + 8);
      if (size < after) {  // a true size with chunks after it: the data chunk stays as it is
        put32(4, w.size() - 8);
        return w;
      }
      // A placeholder (or a cut-off file): the data runs to the end, in whole 16-bit samples.
      const std::uint64_t present = after & ~std::uint64_t{1};
      w.resize(at + 8 + present);
      put32(at + 4, present);
      put32(4, w.size() - 8);
      return w;
    }
    at += 8 + size + (size & 1);
  }
}

std::string base64_encode(std::string_view in) {
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const std::uint32_t v = static_cast<unsigned char>(in[i]) << 16 | static_cast<unsigned char>(in[i + 1]) << 8 |
                            static_cast<unsigned char>(in[i + 2]);
    for (int k = 18; k >= 0; k -= 6) out += kBase64[(v >> k) & 63];
  }
  if (i < in.size()) {
    std::uint32_t v = static_cast<unsigned char>(in[i]) << 16;
    if (i + 1 < in.size()) v |= static_cast<unsigned char>(in[i + 1]) << 8;
    out += kBase64[(v >> 18) & 63];
    out += kBase64[(v >> 12) & 63];
    out += i + 1 < in.size() ? kBase64[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

std::string base64_decode(std::string_view in) {
  if (in.size() % 4 != 0) throw std::invalid_argument("base64: length " + std::to_string(in.size()) + " is not a multiple of 4");
  std::string out;
  out.reserve(in.size() / 4 * 3);
  for (std::size_t i = 0; i < in.size(); i += 4) {
    std::uint32_t v = 0;
    int pad = 0;
    for (std::size_t k = 0; k < 4; ++k) {
      const char c = in[i + k];
      int d;
      if (c == '=' && i + 4 == in.size() && k >= 2) {
        d = 0;
        ++pad;
      } else {
        const char* p = pad == 0 && c != '\0' ? std::strchr(kBase64, c) : nullptr;
        if (p == nullptr) throw std::invalid_argument("base64: bad character at " + std::to_string(i + k));
        d = static_cast<int>(p - kBase64);
      }
      v = v << 6 | static_cast<std::uint32_t>(d);
    }
    out += static_cast<char>((v >> 16) & 255);
    if (pad < 2) out += static_cast<char>((v >> 8) & 255);
    if (pad < 1) out += static_cast<char>(v & 255);
  }
  return out;
}

std::vector<nlohmann::json> pycozmo_commands(const Behavior& behavior, const PycozmoOptions& o,
                                             const SpeechFunction& speech, const TimingOptions& timing) {
  using nlohmann::json;
  std::vector<json> out;
  double t = 0;
  for (const auto& step : robot::timeline(behavior, timing)) {
    const Action& a = step.action;
    json c;
    double duration = step.duration;
    switch (a.kind) {
      case ActionKind::kFace: {
        const auto img = face_bitmap(a.face);
        c = {{"cmd", "display_image"}, {"face", a.face}, {"width", kFaceWidth}, {"height", kFaceHeight},
             {"image", base64_encode(std::string_view(reinterpret_cast<const char*>(img.data()), img.size()))}};
        break;
      }
      case ActionKind::kSay:
        c = {{"cmd", "say_text"}, {"text", a.text}};
        if (speech) {
          try {
            const std::string wav = speech(a.text);
            const auto info = wav_info(wav);
            if (info.channels != 1 || info.sample_rate != o.audio_rate)
              throw std::invalid_argument("the WAV is " + std::to_string(info.sample_rate) + " Hz with " +
                                          std::to_string(info.channels) + " channel(s); Cozmo plays " +
                                          std::to_string(o.audio_rate) + " Hz mono");
            duration = info.seconds;
            c = {{"cmd", "play_audio"}, {"text", a.text}, {"wav", base64_encode(wav)}};
          } catch (const std::exception& e) {
            c["speech_error"] = e.what();
          }
        }
        break;
      case ActionKind::kTurn: {
        // Turning in place: the wheels run at +-v, v = omega * track / 2, for angle / omega seconds.
        const double angle = a.amount * kPi / 180;
        double omega = std::abs(a.rate) * kPi / 180;
        double v = omega * o.track_width_mm / 2;
        if (v > o.max_wheel_speed) {
          v = o.max_wheel_speed;
          omega = 2 * v / o.track_width_mm;
        }
        duration = omega > 0 ? std::abs(angle) / omega : 0;
        const double sign = angle >= 0 ? 1 : -1;  // positive: counter-clockwise, to the robot's left
        c = {{"cmd", "drive_wheels"}, {"lwheel_speed", round_to(-sign * v, 3)}, {"rwheel_speed", round_to(sign * v, 3)},
             {"turn_degrees", round_to(a.amount, 6)}};
        break;
      }
      case ActionKind::kDrive: {
        const double v = std::min(std::abs(a.rate), o.max_wheel_speed) * (a.amount >= 0 ? 1 : -1);
        duration = v != 0 ? std::abs(a.amount / v) : 0;
        c = {{"cmd", "drive_wheels"}, {"lwheel_speed", round_to(v, 3)}, {"rwheel_speed", round_to(v, 3)},
             {"distance_mm", round_to(a.amount, 6)}};
        break;
      }
      case ActionKind::kHead:
        c = {{"cmd", "set_head_angle"}, {"angle", round_to(a.amount * kPi / 180, 6)}, {"degrees", round_to(a.amount, 6)}};
        break;
      case ActionKind::kLift:
        c = {{"cmd", "set_lift_height"},
             {"height", round_to(o.lift_low_mm + a.amount * (o.lift_high_mm - o.lift_low_mm), 3)},
             {"fraction", round_to(a.amount, 6)}};
        break;
    }
    c["start"] = round_to(t, 6);
    c["duration"] = round_to(duration, 6);
    t += duration;
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace grpo::robot
