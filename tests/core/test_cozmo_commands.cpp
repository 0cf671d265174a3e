// The pycozmo conversion: faces as 1-bit bitmaps, units, turns as wheel speeds, speech as WAV; the
// command runner behind the reply, GRED and speech commands.

#include "test_util.hpp"

#include <grpo/robot/behavior.hpp>
#include <grpo/robot/command.hpp>
#include <grpo/robot/cozmo_commands.hpp>

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <set>
#include <string>

using namespace grpo::robot;

namespace {

// A 16-bit mono WAV of `samples` zero samples at `rate` Hz.
std::string make_wav(std::uint32_t samples, std::uint32_t rate, std::uint16_t bits = 16) {
  auto u32 = [](std::uint32_t v) { return std::string{char(v & 255), char(v >> 8 & 255), char(v >> 16 & 255), char(v >> 24 & 255)}; };
  auto u16 = [](std::uint16_t v) { return std::string{char(v & 255), char(v >> 8 & 255)}; };
  const std::uint32_t bytes = samples * (bits / 8);
  std::string w = "RIFF" + u32(36 + bytes) + "WAVE" + "fmt " + u32(16) + u16(1) + u16(1) + u32(rate) +
                  u32(rate * bits / 8) + u16(bits / 8) + u16(bits) + "data" + u32(bytes);
  w += std::string(bytes, '\0');
  return w;
}

bool have_espeak() { return std::system("command -v espeak-ng >/dev/null 2>&1") == 0; }

}  // namespace

TEST_CASE("faces: 18 distinct 128x32 1-bit images in PIL's raw layout") {
  std::set<std::string> seen;
  for (int n = 1; n <= 18; ++n) {
    const auto img = face_bitmap(n);
    CHECK(img.size() == 512);
    const auto ascii = face_ascii(img);
    CHECK(ascii.size() == 32 * 129);
    int lit = 0, left = 0, right = 0;
    for (int y = 0; y < 32; ++y)
      for (int x = 0; x < 128; ++x)
        if (face_pixel(img, x, y)) {
          ++lit;
          (x < 64 ? left : right)++;
        }
    INFO("face " << n << "\n" << ascii);
    CHECK(lit > 40);          // something is drawn
    CHECK(lit < 128 * 32 / 3);
    CHECK(left > 0);          // two eyes
    CHECK(right > 0);
    CHECK(seen.insert(ascii).second);  // every face its own
  }
  // The layout: row-major, 16 bytes a row, the most significant bit leftmost.
  const auto neutral = face_bitmap(1);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 128; ++x)
      CHECK(face_pixel(neutral, x, y) == ((neutral[static_cast<std::size_t>(y * 16 + x / 8)] >> (7 - x % 8)) & 1));
  CHECK(face_pixel(neutral, 40, 16));   // the neutral eyes are blocks centred at x = 40 and 88
  CHECK(face_pixel(neutral, 88, 16));
  CHECK_FALSE(face_pixel(neutral, 64, 16));
  CHECK_FALSE(face_pixel(neutral, 0, 0));
  // Symmetric faces are mirror images.
  const auto joy = face_bitmap(17);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 128; ++x) CHECK(face_pixel(joy, x, y) == face_pixel(joy, 127 - x, y));
  CHECK_THROWS_AS(face_bitmap(0), std::out_of_range);
  CHECK_THROWS_WITH_AS(face_bitmap(19), "no face image 19 (faces are 1..18)", std::out_of_range);
}

TEST_CASE("base64 round trip and strict decoding") {
  CHECK(base64_encode("") == "");
  CHECK(base64_encode("f") == "Zg==");
  CHECK(base64_encode("fo") == "Zm8=");
  CHECK(base64_encode("foo") == "Zm9v");
  CHECK(base64_encode("foobar") == "Zm9vYmFy");
  std::string all;
  for (int i = 0; i < 256; ++i) all += static_cast<char>(i);
  for (std::size_t n = 0; n < 10; ++n) CHECK(base64_decode(base64_encode(all.substr(0, 250 + n % 6))) == all.substr(0, 250 + n % 6));
  CHECK(base64_decode("Zm9vYg==") == "foob");
  CHECK_THROWS_WITH_AS(base64_decode("Zm9"), "base64: length 3 is not a multiple of 4", std::invalid_argument);
  CHECK_THROWS_WITH_AS(base64_decode("Zm!v"), "base64: bad character at 2", std::invalid_argument);
  CHECK_THROWS_AS(base64_decode("Z=9v"), std::invalid_argument);
}

TEST_CASE("wav_seconds reads 16-bit PCM and refuses anything else") {
  CHECK(wav_seconds(make_wav(22050, 22050)) == doctest::Approx(1.0));
  CHECK(wav_seconds(make_wav(11025, 22050)) == doctest::Approx(0.5));
  auto streamed = make_wav(4410, 22050);  // espeak-ng on a pipe: the data size is left at 0x7fffffff
  streamed[40] = streamed[41] = streamed[42] = '\xff';
  streamed[43] = '\x7f';
  CHECK(wav_seconds(streamed) == doctest::Approx(0.2));
  // espeak-ng's placeholders (RIFF 0x7ffff024, data 0x7ffff000) made true; a true WAV is unchanged.
  auto placeholder = make_wav(4410, 22050);
  for (const auto& [at, value] : {std::pair<int, std::uint32_t>{4, 0x7ffff024u}, {40, 0x7ffff000u}})
    for (int k = 0; k < 4; ++k) placeholder[at + k] = static_cast<char>(value >> (8 * k) & 255);
  const auto fixed = with_true_wav_sizes(placeholder);
  CHECK(fixed == make_wav(4410, 22050));
  CHECK(with_true_wav_sizes(make_wav(100, 8000)) == make_wav(100, 8000));
  CHECK(with_true_wav_sizes(placeholder + "x") == make_wav(4410, 22050));  // half a sample dropped
  CHECK_THROWS_WITH_AS(with_true_wav_sizes("hello"), "not a RIFF/WAVE file", std::invalid_argument);
  CHECK_THROWS_WITH_AS(wav_seconds("hello"), "not a RIFF/WAVE file", std::invalid_argument);
  CHECK_THROWS_WITH_AS(wav_seconds(make_wav(10, 8000).substr(0, 20)), "WAV fmt chunk too short", std::invalid_argument);
  CHECK_THROWS_WITH_AS(wav_seconds(make_wav(10, 8000, 8)), "WAV has 8-bit samples (need 16)", std::invalid_argument);
  CHECK_THROWS_WITH_AS(wav_seconds(make_wav(10, 8000).substr(0, 12)), "WAV has no fmt chunk", std::invalid_argument);
}

TEST_CASE("pycozmo commands: units, turns as opposite wheel speeds, a known behaviour") {
  const auto b = parse_behavior(
      "display_oled_face_image_face17_1 say_text_yay!_1_1 turn_in_place_90_180 drive_straight_-100_50 "
      "set_head_angle_-20_0.5 set_lift_height_0.75_0.2 turn_in_place_-90_500");
  auto speech = [](const std::string& text) { return make_wav(static_cast<std::uint32_t>(2205 * text.size()), 22050); };
  const auto c = pycozmo_commands(b, PycozmoOptions(), speech);
  REQUIRE(c.size() == 7);
  CHECK(c[0]["cmd"] == "display_image");
  CHECK(c[0]["face"] == 17);
  CHECK(base64_decode(c[0]["image"].get<std::string>()).size() == 512);
  CHECK(c[0]["duration"] == 1.0);
  CHECK(c[1]["cmd"] == "play_audio");
  CHECK(c[1]["text"] == "yay!");
  CHECK(c[1]["duration"].get<double>() == doctest::Approx(0.4));  // the WAV's own length: 4 chars x 0.1 s
  CHECK(wav_seconds(base64_decode(c[1]["wav"].get<std::string>())) == doctest::Approx(0.4));
  // 90 degrees at 180 degrees/s: omega = pi rad/s, wheels at pi * 45 / 2 = 70.686 mm/s, 0.5 s
  CHECK(c[2]["cmd"] == "drive_wheels");
  CHECK(c[2]["lwheel_speed"].get<double>() == doctest::Approx(-70.686).epsilon(1e-4));
  CHECK(c[2]["rwheel_speed"].get<double>() == doctest::Approx(70.686).epsilon(1e-4));
  CHECK(c[2]["duration"].get<double>() == doctest::Approx(0.5));
  CHECK(c[2]["start"].get<double>() == doctest::Approx(1.4));
  // backwards 100 mm at 50 mm/s
  CHECK(c[3]["lwheel_speed"] == -50.0);
  CHECK(c[3]["rwheel_speed"] == -50.0);
  CHECK(c[3]["duration"].get<double>() == doctest::Approx(2.0));
  CHECK(c[4]["cmd"] == "set_head_angle");
  CHECK(c[4]["angle"].get<double>() == doctest::Approx(-20 * M_PI / 180).epsilon(1e-6));
  CHECK(c[4]["duration"] == 0.5);
  CHECK(c[5]["cmd"] == "set_lift_height");
  CHECK(c[5]["height"].get<double>() == doctest::Approx(32 + 0.75 * 60));
  // 500 degrees/s would need 196 mm/s: within 200, clockwise (right wheel backwards)
  CHECK(c[6]["lwheel_speed"].get<double>() == doctest::Approx(196.35).epsilon(1e-3));
  CHECK(c[6]["rwheel_speed"].get<double>() < 0);
  // A narrow robot's limit: wheels capped at the maximum, the turn takes longer.
  PycozmoOptions wide;
  wide.track_width_mm = 100;
  const auto slow = pycozmo_commands(parse_behavior("turn_in_place_-90_500"), wide);
  CHECK(slow[0]["lwheel_speed"] == 200.0);
  CHECK(slow[0]["rwheel_speed"] == -200.0);
  CHECK(slow[0]["duration"].get<double>() == doctest::Approx((M_PI / 2) / (2 * 200.0 / 100)));
  // A speech function that fails, or gives audio Cozmo cannot play, leaves the speech as text and
  // the rest of the behaviour as it is.
  const auto broken = pycozmo_commands(parse_behavior("say_text_hi_1_1 set_head_angle_10_0.5"), PycozmoOptions(),
                                       [](const std::string&) -> std::string { throw std::runtime_error("speech command 'espeak-ng': exited with status 127"); });
  REQUIRE(broken.size() == 2);
  CHECK(broken[0]["cmd"] == "say_text");
  CHECK(broken[0]["speech_error"] == "speech command 'espeak-ng': exited with status 127");
  CHECK(broken[1]["cmd"] == "set_head_angle");
  const auto wide_band = pycozmo_commands(parse_behavior("say_text_hi_1_1"), PycozmoOptions(),
                                       [](const std::string&) { return make_wav(4800, 48000); });
  CHECK(wide_band[0]["cmd"] == "say_text");
  CHECK(wide_band[0]["speech_error"] == "the WAV is 48000 Hz with 1 channel(s); Cozmo plays 22050 Hz mono");
  // Without a speech function speech stays text.
  const auto text = pycozmo_commands(parse_behavior("say_text_hello there_0_1"));
  CHECK(text[0]["cmd"] == "say_text");
  CHECK(text[0]["text"] == "hello there");
}

TEST_CASE("espeak-ng makes a WAV for play_audio") {
  if (!have_espeak()) {
    MESSAGE("espeak-ng not installed (scripts/install-deps installs it): skipped");
    return;
  }
  const auto wav = espeak_speech()("hello, I am happy");
  const double s = wav_seconds(wav);
  auto le32_at = [&wav](std::size_t at) {
    std::uint32_t v = 0;
    for (int k = 3; k >= 0; --k) v = v << 8 | static_cast<unsigned char>(wav[at + k]);
    return v;
  };
  CHECK(le32_at(4) == wav.size() - 8);  // true sizes, not espeak-ng's streaming placeholders
  CHECK(le32_at(40) == wav.size() - 44);
  CHECK(s > 0.5);
  CHECK(s < 5);
  const auto c = pycozmo_commands(parse_behavior("say_text_woot!_1_1"), PycozmoOptions(), espeak_speech());
  CHECK(c[0]["cmd"] == "play_audio");
  CHECK(c[0]["duration"].get<double>() > 0.2);
}

TEST_CASE("run_command: first line, all output, failures named") {
  CommandOptions o;
  o.what = "test command";
  CHECK(run_command({"sh", "-c", "read x; echo \"got $x\"; echo second"}, "hi", o) == "got hi");
  o.output = CommandOutput::kAll;
  CHECK(run_command({"sh", "-c", "printf 'a\\nb\\n'"}, "", o) == "a\nb\n");
  CHECK_THROWS_WITH_AS(run_command({"sh", "-c", "echo partial; exit 3"}, "", o), "test command 'sh': exited with status 3",
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(run_command({"sh", "-c", "true"}, "", o), "test command 'sh': printed nothing", std::runtime_error);
  CHECK_THROWS_WITH_AS(run_command({"/nonexistent/espeak"}, "", o), "test command '/nonexistent/espeak': cannot start: No such file or directory",
                       std::runtime_error);
  o.timeout_ms = 200;
  CHECK_THROWS_WITH_AS(run_command({"sh", "-c", "echo x; sleep 5"}, "", o), "test command 'sh': not done within 200 ms",
                       std::runtime_error);
  o.output = CommandOutput::kFirstLine;
  CHECK_THROWS_WITH_AS(run_command({"sleep", "5"}, "", o), "test command 'sleep': no reply within 200 ms", std::runtime_error);
  // A command that prints its line and lingers is not waited for.
  o.timeout_ms = 5000;
  const auto t0 = std::chrono::steady_clock::now();
  CHECK(run_command({"sh", "-c", "echo done; sleep 10"}, "", o) == "done");
  CHECK(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(2));
  o.output = CommandOutput::kAll;
  o.max_output = 10;
  o.timeout_ms = 5000;
  CHECK_THROWS_WITH_AS(run_command({"sh", "-c", "echo 0123456789abcdef"}, "", o), "test command 'sh': printed more than 10 bytes",
                       std::runtime_error);
  CHECK_THROWS_AS(run_command({}, "", o), std::invalid_argument);
}

TEST_CASE("pycozmo commands carry short decimals (no 0.19999999999999998) for every behaviour of the library") {
  std::ifstream in(grpo::test::source_dir() / "datasets" / "behaviors" / "cozmo.jsonl");
  REQUIRE(in.good());
  const std::regex long_number(R"([0-9]\.[0-9]{7,}|[0-9][eE][-+]?[0-9])");
  std::size_t behaviours = 0, commands = 0;
  for (std::string line; std::getline(in, line);) {
    const auto b = parse_behavior(nlohmann::json::parse(line).at("behavior").get<std::string>());
    for (const auto& c : pycozmo_commands(b, PycozmoOptions())) {
      auto shown = c;
      shown.erase("image");  // base64, not a number
      const auto text = shown.dump();
      INFO(text);
      CHECK_FALSE(std::regex_search(text, long_number));
      ++commands;
    }
    ++behaviours;
  }
  CHECK(behaviours == 144);
  CHECK(commands > 400);
  // Values that clamping and unit conversions turn into long binary fractions.
  const auto c = pycozmo_commands(parse_behavior("set_lift_height_0.7_0.3 turn_in_place_33.3_70 drive_straight_-0.7_0.3"),
                                  PycozmoOptions());
  CHECK(c[0]["height"].dump() == "74.0");
  CHECK(c[0]["duration"].dump() == "0.3");
  CHECK(c[1]["start"].dump() == "0.3");
}
