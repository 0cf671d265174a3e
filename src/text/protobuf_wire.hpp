#pragma once
// Private: a bounds-checked reader and a writer of the protobuf wire format, enough for
// SentencePiece's ModelProto. Every read checks the remaining bytes first; problems raise
// std::runtime_error("<source>: malformed SentencePiece model: <what> at byte <offset> (<message>)").

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <string_view>

namespace grpo::text::detail {

enum class WireType : int { kVarint = 0, kFixed64 = 1, kLengthDelimited = 2, kStartGroup = 3, kEndGroup = 4, kFixed32 = 5 };

inline const char* wire_type_name(WireType t) {
  switch (t) {
    case WireType::kVarint: return "varint";
    case WireType::kFixed64: return "fixed64";
    case WireType::kLengthDelimited: return "length-delimited";
    case WireType::kStartGroup: return "start-group";
    case WireType::kEndGroup: return "end-group";
    case WireType::kFixed32: return "fixed32";
  }
  return "?";
}

/// Reads the fields of one message held in `data`, which starts at absolute byte `base` of the
/// file called `source`.
class WireReader {
 public:
  WireReader(std::string_view data, std::size_t base, const std::string& source, const char* message)
      : data_(data), base_(base), source_(source), message_(message) {}

  bool at_end() const { return pos_ >= data_.size(); }
  /// Absolute offset of the next byte.
  std::size_t offset() const { return base_ + pos_; }

  /// Reads the next key. Returns false at the end of the message.
  bool next_field(std::uint32_t& number, WireType& type) {
    if (at_end()) return false;
    field_offset_ = offset();
    const std::uint64_t key = read_varint();
    const auto wt = static_cast<int>(key & 7);
    const std::uint64_t n = key >> 3;
    if (n == 0 || n > 536870911u) fail("invalid field number " + std::to_string(n), field_offset_);
    if (wt > 5) fail("invalid wire type " + std::to_string(wt) + " of field " + std::to_string(n), field_offset_);
    number = static_cast<std::uint32_t>(n);
    type = static_cast<WireType>(wt);
    if (type == WireType::kEndGroup)
      fail("end-group of field " + std::to_string(n) + " without a matching start-group", field_offset_);
    return true;
  }

  std::uint64_t read_varint() {
    const std::size_t start = offset();
    std::uint64_t value = 0;
    for (int i = 0; i < 10; ++i) {
      if (at_end()) fail("truncated varint", start);
      const auto byte = static_cast<unsigned char>(data_[pos_++]);
      if (i == 9 && byte > 1) fail("varint longer than 64 bits", start);
      value |= static_cast<std::uint64_t>(byte & 0x7F) << (7 * i);
      if ((byte & 0x80) == 0) return value;
    }
    fail("varint longer than 10 bytes", start);
  }

  std::uint32_t read_fixed32() {
    if (data_.size() - pos_ < 4) fail("truncated fixed32 (needs 4 bytes, " + std::to_string(data_.size() - pos_) + " left)", offset());
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(static_cast<unsigned char>(data_[pos_ + i])) << (8 * i);
    pos_ += 4;
    return v;
  }

  std::uint64_t read_fixed64() {
    if (data_.size() - pos_ < 8) fail("truncated fixed64 (needs 8 bytes, " + std::to_string(data_.size() - pos_) + " left)", offset());
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(data_[pos_ + i])) << (8 * i);
    pos_ += 8;
    return v;
  }

  /// Reads a length-delimited payload; `payload_offset` receives its absolute start.
  std::string_view read_bytes(std::size_t* payload_offset = nullptr) {
    const std::size_t start = offset();
    const std::uint64_t len = read_varint();
    const std::size_t left = data_.size() - pos_;
    if (len > left)
      fail("length-delimited field of " + std::to_string(len) + " bytes but only " + std::to_string(left) +
               " bytes left",
           start);
    if (payload_offset) *payload_offset = offset();
    std::string_view out = data_.substr(pos_, static_cast<std::size_t>(len));
    pos_ += static_cast<std::size_t>(len);
    return out;
  }

  float read_float() {
    const std::uint32_t bits = read_fixed32();
    float f;
    std::memcpy(&f, &bits, sizeof f);
    return f;
  }

  /// Checks that field `number` has wire type `expected`.
  void expect(std::uint32_t number, WireType actual, WireType expected) const {
    if (actual != expected)
      fail(std::string("field ") + std::to_string(number) + " has wire type " + wire_type_name(actual) +
               ", expected " + wire_type_name(expected),
           field_offset_);
  }

  /// Skips the value of a field whose key was just read.
  void skip(std::uint32_t number, WireType type, int depth = 0) {
    switch (type) {
      case WireType::kVarint: read_varint(); return;
      case WireType::kFixed64: read_fixed64(); return;
      case WireType::kFixed32: read_fixed32(); return;
      case WireType::kLengthDelimited: read_bytes(); return;
      case WireType::kStartGroup: {
        if (depth > 64) fail("groups nested too deeply", field_offset_);
        const std::size_t start = field_offset_;
        for (;;) {
          if (at_end()) fail("unterminated group of field " + std::to_string(number), start);
          const std::size_t key_offset = offset();
          const std::uint64_t key = read_varint();
          const auto wt = static_cast<int>(key & 7);
          const std::uint64_t n = key >> 3;
          if (n == 0 || n > 536870911u) fail("invalid field number " + std::to_string(n), key_offset);
          if (wt > 5) fail("invalid wire type " + std::to_string(wt) + " of field " + std::to_string(n), key_offset);
          if (static_cast<WireType>(wt) == WireType::kEndGroup) {
            if (n != number)
              fail("end-group of field " + std::to_string(n) + " inside group " + std::to_string(number), key_offset);
            return;
          }
          field_offset_ = key_offset;
          skip(static_cast<std::uint32_t>(n), static_cast<WireType>(wt), depth + 1);
        }
      }
      case WireType::kEndGroup: fail("unexpected end-group", field_offset_);
    }
  }

  [[noreturn]] void fail(const std::string& what, std::size_t at) const {
    throw std::runtime_error(source_ + ": malformed SentencePiece model: " + what + " at byte " +
                             std::to_string(at) + " (in " + message_ + ")");
  }
  [[noreturn]] void fail_field(const std::string& what) const { fail(what, field_offset_); }

 private:
  std::string_view data_;
  std::size_t base_;
  std::size_t pos_ = 0;
  std::size_t field_offset_ = 0;
  const std::string& source_;
  const char* message_;
};

/// Appends fields in the wire format.
class WireWriter {
 public:
  void varint_field(std::uint32_t number, std::uint64_t v) {
    key(number, WireType::kVarint);
    varint(v);
  }
  void int32_field(std::uint32_t number, std::int32_t v) {
    // Negative int32 values are sign-extended to 64 bits, as protobuf does.
    varint_field(number, static_cast<std::uint64_t>(static_cast<std::int64_t>(v)));
  }
  void bool_field(std::uint32_t number, bool v) { varint_field(number, v ? 1 : 0); }
  void float_field(std::uint32_t number, float f) {
    key(number, WireType::kFixed32);
    std::uint32_t bits;
    std::memcpy(&bits, &f, sizeof bits);
    for (int i = 0; i < 4; ++i) out_ += static_cast<char>((bits >> (8 * i)) & 0xFF);
  }
  void bytes_field(std::uint32_t number, std::string_view bytes) {
    key(number, WireType::kLengthDelimited);
    varint(bytes.size());
    out_.append(bytes.data(), bytes.size());
  }
  const std::string& bytes() const { return out_; }

 private:
  void key(std::uint32_t number, WireType t) { varint((static_cast<std::uint64_t>(number) << 3) | static_cast<unsigned>(t)); }
  void varint(std::uint64_t v) {
    while (v >= 0x80) {
      out_ += static_cast<char>((v & 0x7F) | 0x80);
      v >>= 7;
    }
    out_ += static_cast<char>(v);
  }
  std::string out_;
};

}  // namespace grpo::text::detail
