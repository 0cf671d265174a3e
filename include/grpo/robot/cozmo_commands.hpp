#pragma once
/// \file
/// A behaviour as commands for a pycozmo bridge on the robot's host (torch-free).
///
/// pycozmo drives Cozmo directly but speaks other units than GRED's grammar and lacks two of its
/// actions. `pycozmo_commands` converts a behaviour's timeline into one JSON object per action, in
/// pycozmo's units, that a small Python bridge turns into calls (docs/robot.md has the bridge):
///
/// | action | command | conversion |
/// |---|---|---|
/// | face N | `display_image` | a 128 x 32 1-bit bitmap of face N (face_bitmap), base64 |
/// | say | `play_audio` | a WAV made with espeak-ng (16-bit mono), base64; `say_text` without a speech function |
/// | turn | `drive_wheels` | opposite wheel speeds for the turn's duration (pycozmo has no turn in place) |
/// | drive | `drive_wheels` | equal wheel speeds, mm/s, for distance / speed seconds |
/// | head | `set_head_angle` | radians |
/// | lift | `set_lift_height` | millimetres, 32 (down) .. 92 (up) |
///
/// Every command has `cmd`, `start` (seconds from the behaviour's start) and `duration` (seconds);
/// the bridge runs them one after another.
///
///     auto commands = grpo::robot::pycozmo_commands(behavior, grpo::robot::PycozmoOptions(),
///                                                   grpo::robot::espeak_speech());

#include "grpo/robot/behavior.hpp"
#include "grpo/robot/executor.hpp"

#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace grpo::robot {

constexpr int kFaceWidth = 128, kFaceHeight = 32;

/// A 128 x 32 1-bit image: 512 bytes, rows from the top, 16 bytes a row, the most significant bit
/// the leftmost pixel. This is PIL's raw layout for mode "1": `Image.frombytes("1", (128, 32), data)`.
using FaceBitmap = std::array<std::uint8_t, kFaceWidth * kFaceHeight / 8>;

/// Face image `face` (1..18, the numbers of GRED's `display_oled_face_image_face{N}`), drawn for
/// this project: two eyes whose shape carries the expression (wide, happy arcs, angry slants, sad
/// droops, closed, looking aside, ...). Throws std::out_of_range for another number.
FaceBitmap face_bitmap(int face);
/// Whether pixel (x, y) is lit; x in 0..127 from the left, y in 0..31 from the top.
bool face_pixel(const FaceBitmap& image, int x, int y);
/// The image as 32 lines of 128 characters, '#' lit, '.' dark (for logs and tests).
std::string face_ascii(const FaceBitmap& image);

/// Robot geometry and pycozmo's limits.
struct PycozmoOptions {
  double track_width_mm = 45;      ///< distance between the wheels' treads (pycozmo's TRACK_WIDTH)
  double max_wheel_speed = 200;    ///< mm/s
  double lift_low_mm = 32, lift_high_mm = 92;  ///< pycozmo's lift range (MIN/MAX_LIFT_HEIGHT)
  std::uint32_t audio_rate = 22050;  ///< what Cozmo's speaker plays: 16-bit mono at this rate
};

/// Makes the audio of an utterance: a complete WAV file (16-bit PCM), as bytes.
using SpeechFunction = std::function<std::string(const std::string& text)>;

/// espeak-ng as the speech function: `espeak-ng --stdout -v VOICE -s WPM` with the text on its
/// standard input (16-bit mono, 22050 Hz), its header's sizes made true (with_true_wav_sizes).
/// Throws std::runtime_error when it cannot run.
SpeechFunction espeak_speech(std::string voice = "en-us", int words_per_minute = 170, int timeout_ms = 10000);

/// What a 16-bit PCM WAV file holds.
struct WavInfo {
  std::uint32_t channels = 0, sample_rate = 0;
  double seconds = 0;
};
/// Reads a 16-bit PCM WAV file's format and length. Throws std::invalid_argument naming what is
/// wrong ("not a RIFF/WAVE file", "no fmt chunk", "8-bit samples", ...).
WavInfo wav_info(std::string_view wav);
/// wav_info(wav).seconds.
double wav_seconds(std::string_view wav);
/// The same WAV with its RIFF size and its data chunk's size set to the bytes that are there (a WAV
/// streamed to a pipe, as espeak-ng --stdout writes it, leaves placeholders near 0x7fffffff that
/// make Python's `wave` read some 48,000 s); a trailing odd byte is dropped. Throws like wav_info.
std::string with_true_wav_sizes(std::string wav);

/// Standard base64 with padding.
std::string base64_encode(std::string_view bytes);
std::string base64_decode(std::string_view text);  ///< throws std::invalid_argument on a bad character or length

/// The commands of a behaviour, in order. `speech` empty: speech goes out as
/// `{"cmd": "say_text", "text": ...}` (for a bridge with its own text-to-speech); so does speech
/// whose function fails or gives a WAV Cozmo cannot play (not mono at audio_rate), with
/// `"speech_error"` saying why: a broken speech synthesizer never costs the rest of a behaviour. A turn whose
/// wheel speed would pass max_wheel_speed is slowed down and takes longer; the timeline's starts
/// follow the real durations (speech: the WAV's length).
std::vector<nlohmann::json> pycozmo_commands(const Behavior& behavior, const PycozmoOptions& options = PycozmoOptions(),
                                             const SpeechFunction& speech = nullptr,
                                             const TimingOptions& timing = TimingOptions());

}  // namespace grpo::robot
