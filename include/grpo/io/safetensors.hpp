#pragma once
/// \file
/// Reader and writer of the safetensors format (torch-free).
///
/// Byte layout of a `.safetensors` file:
///
///     [0, 8)        N: header length, unsigned 64-bit little-endian (at most 100,000,000)
///     [8, 8+N)      header: UTF-8 JSON object starting with '{', possibly padded with spaces
///     [8+N, end)    data buffer: the tensors' bytes, little-endian, row-major
///
/// The header maps each tensor name to `{"dtype": "F32", "shape": [2, 3], "data_offsets": [b, e]}`
/// where `[b, e)` is relative to the start of the data buffer, and may hold one
/// `"__metadata__": {"key": "value"}` object of strings. A valid file has no duplicate names,
/// `e - b == product(shape) * dtype_size`, and tensors that tile the buffer exactly: no holes, no
/// overlaps, no trailing bytes.
///
/// Every field is validated before a tensor byte is touched; a bad file raises std::runtime_error
/// whose message names the file and the problem.
///
/// Example:
///
///     auto file = grpo::io::SafetensorsFile::open("model.safetensors");
///     const auto& w = file.tensor("embeddings.word_embeddings.weight");
///     const float* values = reinterpret_cast<const float*>(file.data(w));  // w.dtype == DType::F32

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace grpo::io {

/// Element types of the safetensors format.
enum class DType { BOOL, U8, I8, I16, U16, F16, BF16, I32, U32, F32, F64, I64, U64 };

/// Bytes per element (BOOL is one byte).
std::size_t dtype_size(DType dtype);
/// The header spelling ("F32", "BF16", ...).
std::string_view dtype_name(DType dtype);
/// Parses a header spelling; std::nullopt for an unknown one.
std::optional<DType> parse_dtype(std::string_view name);

/// One tensor entry of a header.
struct TensorInfo {
  std::string name;
  DType dtype = DType::F32;
  std::vector<std::int64_t> shape;
  std::uint64_t begin = 0;  ///< First byte, relative to the data buffer.
  std::uint64_t end = 0;    ///< One past the last byte.

  std::int64_t numel() const;
  std::uint64_t nbytes() const { return end - begin; }
};

/// A validated header: tensors in file order (sorted by offset) and the metadata strings.
struct SafetensorsHeader {
  std::vector<TensorInfo> tensors;
  std::map<std::string, std::string> metadata;
  std::uint64_t header_length = 0;  ///< N, the JSON header's byte count.
};

/// Largest header the reader accepts, as the format specifies.
inline constexpr std::uint64_t kMaxHeaderLength = 100'000'000;

/// Validates the bytes of a whole file and returns its header. `source` names the file in errors.
/// Pure function: reads only `[bytes, bytes + size)`.
SafetensorsHeader parse_safetensors(const std::uint8_t* bytes, std::size_t size, const std::string& source);

/// A read-only safetensors file, memory-mapped (or held in memory when built from a buffer).
class SafetensorsFile {
 public:
  /// Maps and validates `path`. Throws std::runtime_error naming the file on any problem.
  static SafetensorsFile open(const std::string& path);
  /// Validates an in-memory copy of a file (used by tests and fuzzers).
  static SafetensorsFile from_buffer(std::vector<std::uint8_t> bytes, const std::string& source = "<buffer>");

  SafetensorsFile(SafetensorsFile&&) noexcept;
  SafetensorsFile& operator=(SafetensorsFile&&) noexcept;
  ~SafetensorsFile();

  const std::string& path() const { return source_; }
  const std::vector<TensorInfo>& tensors() const { return header_.tensors; }
  const std::map<std::string, std::string>& metadata() const { return header_.metadata; }
  /// The entry called `name`, or nullptr.
  const TensorInfo* find(std::string_view name) const;
  /// The entry called `name`; throws std::runtime_error naming the file when absent.
  const TensorInfo& tensor(std::string_view name) const;
  /// First byte of `info`'s data (valid while this object lives).
  const std::uint8_t* data(const TensorInfo& info) const;
  /// Tells the kernel that `info`'s mapped pages are not needed any more (after copying them), so a
  /// large checkpoint does not stay resident beside its copy. data() stays valid: the pages are read
  /// from the file again when touched. No effect on an in-memory file.
  void release(const TensorInfo& info) const;
  /// The byte range [offset, offset + length) of a tensor's data: release() of that range, and
  /// prefetch(), which maps the range's pages in one call (MADV_POPULATE_READ where the kernel has
  /// it) instead of one page fault per page. Both are advice: nothing changes when they fail.
  void release(const TensorInfo& info, std::size_t offset, std::size_t length) const;
  void prefetch(const TensorInfo& info, std::size_t offset, std::size_t length) const;

 private:
  struct Storage;
  SafetensorsFile(std::unique_ptr<Storage> storage, std::string source);
  std::unique_ptr<Storage> storage_;
  std::string source_;
  SafetensorsHeader header_;
  std::map<std::string, std::size_t, std::less<>> index_;
};

/// A tensor to write: raw little-endian row-major bytes of `dtype` elements.
struct TensorData {
  std::string name;
  DType dtype = DType::F32;
  std::vector<std::int64_t> shape;
  const void* data = nullptr;  ///< `product(shape) * dtype_size(dtype)` bytes.
  std::size_t nbytes = 0;
};

/// Serialises tensors (sorted by name, as the Python library does) and metadata to bytes.
/// `{"format": "pt"}` is added to the metadata unless it sets "format" itself. Throws
/// std::invalid_argument on a duplicate name or a size that does not match the shape.
std::vector<std::uint8_t> serialize_safetensors(const std::vector<TensorData>& tensors,
                                                std::map<std::string, std::string> metadata = {});

/// Writes `serialize_safetensors(...)` to `path` atomically: a temporary file in the same
/// directory, flushed, then renamed over `path`, so a crash never leaves a half-written file and an
/// existing file survives a failed write.
void write_safetensors(const std::string& path, const std::vector<TensorData>& tensors,
                       std::map<std::string, std::string> metadata = {});

}  // namespace grpo::io
