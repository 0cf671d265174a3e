#include "grpo/io/safetensors.hpp"

#include "detail/text_util.hpp"
#include "io/file_util.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

static_assert(sizeof(void*) == 8, "grpo assumes a 64-bit platform");
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "safetensors data is little-endian");

namespace grpo::io {
namespace {

using nlohmann::json;

struct DTypeEntry {
  DType dtype;
  std::string_view name;
  std::size_t size;
};

constexpr DTypeEntry kDTypes[] = {
    {DType::BOOL, "BOOL", 1}, {DType::U8, "U8", 1},     {DType::I8, "I8", 1},
    {DType::I16, "I16", 2},   {DType::U16, "U16", 2},   {DType::F16, "F16", 2},
    {DType::BF16, "BF16", 2}, {DType::I32, "I32", 4},   {DType::U32, "U32", 4},
    {DType::F32, "F32", 4},   {DType::F64, "F64", 8},   {DType::I64, "I64", 8},
    {DType::U64, "U64", 8},
};

[[noreturn]] void fail(const std::string& source, const std::string& what) {
  throw std::runtime_error(source + ": invalid safetensors file: " + what);
}

std::uint64_t read_u64_le(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

// Product of the shape times the element size, or nullopt on overflow / negative dims.
std::optional<std::uint64_t> byte_count(const std::vector<std::int64_t>& shape, std::size_t elem) {
  std::uint64_t n = elem;
  for (auto d : shape) {
    if (d < 0) return std::nullopt;
    const auto ud = static_cast<std::uint64_t>(d);
    if (ud != 0 && n > std::numeric_limits<std::uint64_t>::max() / ud) return std::nullopt;
    n *= ud;
  }
  return n;
}

TensorInfo parse_entry(const std::string& source, const std::string& name, const json& e,
                       std::uint64_t buffer_size) {
  const std::string where = "tensor '" + grpo::detail::printable(name) + "'";
  if (!e.is_object()) fail(source, where + " is not a JSON object");
  for (const auto& [key, _] : e.items())
    if (key != "dtype" && key != "shape" && key != "data_offsets")
      fail(source, where + " has an unknown field '" + grpo::detail::printable(key) + "'");
  if (!e.contains("dtype") || !e["dtype"].is_string()) fail(source, where + " has no string 'dtype'");
  if (!e.contains("shape") || !e["shape"].is_array()) fail(source, where + " has no 'shape' array");
  if (!e.contains("data_offsets") || !e["data_offsets"].is_array() || e["data_offsets"].size() != 2)
    fail(source, where + " has no 'data_offsets' pair");

  TensorInfo info;
  info.name = name;
  const auto dtype_str = e["dtype"].get<std::string>();
  const auto dtype = parse_dtype(dtype_str);
  if (!dtype) fail(source, where + " has unknown dtype '" + grpo::detail::printable(dtype_str) + "'");
  info.dtype = *dtype;
  for (const auto& d : e["shape"]) {
    if (!d.is_number_unsigned())
      fail(source, where + " has a shape entry that is not a non-negative integer: " + d.dump());
    info.shape.push_back(d.get<std::int64_t>());
    if (info.shape.back() < 0) fail(source, where + " has a shape entry that is too large");
  }
  for (const auto& o : e["data_offsets"])
    if (!o.is_number_unsigned()) fail(source, where + " has a data offset that is not a non-negative integer");
  info.begin = e["data_offsets"][0].get<std::uint64_t>();
  info.end = e["data_offsets"][1].get<std::uint64_t>();
  if (info.end < info.begin)
    fail(source, where + " has data_offsets [" + std::to_string(info.begin) + ", " +
                     std::to_string(info.end) + "] that end before they begin");
  if (info.end > buffer_size)
    fail(source, where + " has data_offsets [" + std::to_string(info.begin) + ", " +
                     std::to_string(info.end) + "] past the end of the " + std::to_string(buffer_size) +
                     "-byte data buffer");
  const auto expected = byte_count(info.shape, dtype_size(info.dtype));
  if (!expected) fail(source, where + " has a shape whose size overflows");
  if (*expected != info.nbytes())
    fail(source, where + " holds " + std::to_string(info.nbytes()) + " bytes but its shape and dtype " +
                     dtype_str + " need " + std::to_string(*expected));
  return info;
}

}  // namespace

std::size_t dtype_size(DType dtype) {
  for (const auto& e : kDTypes)
    if (e.dtype == dtype) return e.size;
  throw std::invalid_argument("dtype_size: unknown dtype");
}

std::string_view dtype_name(DType dtype) {
  for (const auto& e : kDTypes)
    if (e.dtype == dtype) return e.name;
  throw std::invalid_argument("dtype_name: unknown dtype");
}

std::optional<DType> parse_dtype(std::string_view name) {
  for (const auto& e : kDTypes)
    if (e.name == name) return e.dtype;
  return std::nullopt;
}

std::int64_t TensorInfo::numel() const {
  std::int64_t n = 1;
  for (auto d : shape) n *= d;
  return n;
}

SafetensorsHeader parse_safetensors(const std::uint8_t* bytes, std::size_t size, const std::string& source) {
  if (size < 8)
    fail(source, "file is " + std::to_string(size) + " bytes, shorter than the 8-byte header length");
  SafetensorsHeader header;
  header.header_length = read_u64_le(bytes);
  const std::uint64_t n = header.header_length;
  if (n > kMaxHeaderLength)
    fail(source, "header length " + std::to_string(n) + " exceeds the limit of " +
                     std::to_string(kMaxHeaderLength) + " bytes");
  if (n > size - 8)
    fail(source, "header length " + std::to_string(n) + " runs past the end of the " + std::to_string(size) +
                     "-byte file (truncated?)");
  if (n < 2 || bytes[8] != '{') fail(source, "header does not start with '{'");
  const std::uint64_t buffer_size = size - 8 - n;

  // nlohmann::json keeps the last of duplicate keys silently; the parser callback sees every key.
  std::set<std::string> seen;
  std::string duplicate;
  json::parser_callback_t on_event = [&](int depth, json::parse_event_t event, json& parsed) {
    if (depth == 1 && event == json::parse_event_t::key) {
      const auto key = parsed.get<std::string>();
      if (!seen.insert(key).second && duplicate.empty()) duplicate = key;
    }
    return true;
  };
  const char* text = reinterpret_cast<const char*>(bytes + 8);
  json root = json::parse(text, text + n, on_event, /*allow_exceptions=*/false);
  if (root.is_discarded()) fail(source, "header is not valid JSON");
  if (!root.is_object()) fail(source, "header is not a JSON object");
  if (!duplicate.empty()) fail(source, "tensor '" + grpo::detail::printable(duplicate) + "' appears twice in the header");

  for (const auto& [name, entry] : root.items()) {
    if (name == "__metadata__") {
      if (!entry.is_object()) fail(source, "__metadata__ is not a JSON object");
      for (const auto& [key, value] : entry.items()) {
        if (!value.is_string()) fail(source, "__metadata__ value of '" + grpo::detail::printable(key) + "' is not a string");
        header.metadata[key] = value.get<std::string>();
      }
      continue;
    }
    header.tensors.push_back(parse_entry(source, name, entry, buffer_size));
  }

  // The tensors must tile [0, buffer_size) exactly.
  std::stable_sort(header.tensors.begin(), header.tensors.end(),
                   [](const TensorInfo& a, const TensorInfo& b) {
                     return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
                   });
  std::uint64_t cursor = 0;
  for (const auto& t : header.tensors) {
    if (t.begin < cursor)
      fail(source, "tensor '" + grpo::detail::printable(t.name) + "' at bytes [" + std::to_string(t.begin) + ", " + std::to_string(t.end) +
                       ") overlaps the previous tensor, which ends at " + std::to_string(cursor));
    if (t.begin > cursor)
      fail(source, "hole in the data buffer: bytes [" + std::to_string(cursor) + ", " + std::to_string(t.begin) +
                       ") before tensor '" + grpo::detail::printable(t.name) + "' belong to no tensor");
    cursor = t.end;
  }
  if (cursor != buffer_size)
    fail(source, "data buffer is " + std::to_string(buffer_size) + " bytes but the tensors cover " +
                     std::to_string(cursor));
  return header;
}

// ---------------------------------------------------------------------------------------------

struct SafetensorsFile::Storage {
  const std::uint8_t* bytes = nullptr;
  std::size_t size = 0;
  void* mapping = nullptr;  // non-null when memory-mapped
  std::vector<std::uint8_t> owned;

  ~Storage() {
    if (mapping != nullptr) ::munmap(mapping, size);
  }
};

SafetensorsFile::SafetensorsFile(std::unique_ptr<Storage> storage, std::string source)
    : storage_(std::move(storage)), source_(std::move(source)) {
  header_ = parse_safetensors(storage_->bytes, storage_->size, source_);
  for (std::size_t i = 0; i < header_.tensors.size(); ++i) index_.emplace(header_.tensors[i].name, i);
}

SafetensorsFile::SafetensorsFile(SafetensorsFile&&) noexcept = default;
SafetensorsFile& SafetensorsFile::operator=(SafetensorsFile&&) noexcept = default;
SafetensorsFile::~SafetensorsFile() = default;

SafetensorsFile SafetensorsFile::open(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error("cannot open " + path + ": " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const std::string reason = std::strerror(errno);
    ::close(fd);
    throw std::runtime_error("cannot stat " + path + ": " + reason);
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    throw std::runtime_error(path + ": not a regular file");
  }
  auto storage = std::make_unique<Storage>();
  storage->size = static_cast<std::size_t>(st.st_size);
  if (storage->size > 0) {
    void* m = ::mmap(nullptr, storage->size, PROT_READ, MAP_PRIVATE, fd, 0);
    if (m == MAP_FAILED) {
      const std::string reason = std::strerror(errno);
      ::close(fd);
      throw std::runtime_error("cannot map " + path + ": " + reason);
    }
    storage->mapping = m;
    storage->bytes = static_cast<const std::uint8_t*>(m);
  }
  ::close(fd);
  return SafetensorsFile(std::move(storage), path);
}

SafetensorsFile SafetensorsFile::from_buffer(std::vector<std::uint8_t> bytes, const std::string& source) {
  auto storage = std::make_unique<Storage>();
  storage->owned = std::move(bytes);
  storage->bytes = storage->owned.data();
  storage->size = storage->owned.size();
  return SafetensorsFile(std::move(storage), source);
}

const TensorInfo* SafetensorsFile::find(std::string_view name) const {
  auto it = index_.find(name);
  return it == index_.end() ? nullptr : &header_.tensors[it->second];
}

const TensorInfo& SafetensorsFile::tensor(std::string_view name) const {
  if (const auto* t = find(name)) return *t;
  throw std::runtime_error(source_ + ": no tensor named '" + std::string(name) + "'");
}

const std::uint8_t* SafetensorsFile::data(const TensorInfo& info) const {
  return storage_->bytes + 8 + header_.header_length + info.begin;
}

void SafetensorsFile::release(const TensorInfo& info) const {
  release(info, 0, static_cast<std::size_t>(info.end - info.begin));
}

namespace {
#ifndef MADV_POPULATE_READ
constexpr int MADV_POPULATE_READ = 22;  // Linux 5.14; older kernels answer EINVAL, which is ignored
#endif
}  // namespace

// The whole pages of the mapping that hold bytes [offset, offset + length) of `info`'s data.
static std::pair<std::uint8_t*, std::size_t> page_span(void* mapping, std::size_t size, const std::uint8_t* base,
                                                       const std::uint8_t* data, std::uint64_t tensor_bytes,
                                                       std::size_t offset, std::size_t length) {
  static const auto page = static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
  const auto tensor_begin = static_cast<std::size_t>(data - base);
  const auto begin = tensor_begin + std::min<std::size_t>(offset, tensor_bytes);
  const auto tensor_end = std::min(size, tensor_begin + static_cast<std::size_t>(tensor_bytes));
  const auto end = length > tensor_end - std::min(begin, tensor_end) ? tensor_end : begin + length;  // no overflow
  const auto first = begin / page * page;
  if (end <= first) return {nullptr, 0};
  return {static_cast<std::uint8_t*>(mapping) + first, end - first};
}

void SafetensorsFile::release(const TensorInfo& info, std::size_t offset, std::size_t length) const {
  if (storage_->mapping == nullptr) return;
  const auto [p, n] = page_span(storage_->mapping, storage_->size, storage_->bytes, data(info), info.end - info.begin,
                                offset, length);
  if (n > 0) (void)::madvise(p, n, MADV_DONTNEED);  // advice only: a failure leaves the pages resident
}

void SafetensorsFile::prefetch(const TensorInfo& info, std::size_t offset, std::size_t length) const {
  if (storage_->mapping == nullptr) return;
  const auto [p, n] = page_span(storage_->mapping, storage_->size, storage_->bytes, data(info), info.end - info.begin,
                                offset, length);
  if (n > 0) (void)::madvise(p, n, MADV_POPULATE_READ);
}

// ---------------------------------------------------------------------------------------------

std::vector<std::uint8_t> serialize_safetensors(const std::vector<TensorData>& tensors,
                                                std::map<std::string, std::string> metadata) {
  metadata.emplace("format", "pt");
  std::vector<const TensorData*> sorted;
  for (const auto& t : tensors) sorted.push_back(&t);
  std::sort(sorted.begin(), sorted.end(), [](auto* a, auto* b) { return a->name < b->name; });

  json header = json::object();
  header["__metadata__"] = metadata;
  std::uint64_t offset = 0;
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    const auto& t = *sorted[i];
    if (t.name == "__metadata__") throw std::invalid_argument("safetensors: '__metadata__' is not a tensor name");
    if (i > 0 && sorted[i - 1]->name == t.name)
      throw std::invalid_argument("safetensors: tensor '" + t.name + "' given twice");
    const auto expected = byte_count(t.shape, dtype_size(t.dtype));
    if (!expected || *expected != t.nbytes)
      throw std::invalid_argument("safetensors: tensor '" + t.name + "' has " + std::to_string(t.nbytes) +
                                  " bytes, which does not match its shape and dtype");
    if (t.nbytes > 0 && t.data == nullptr)
      throw std::invalid_argument("safetensors: tensor '" + t.name + "' has no data");
    header[t.name] = {{"dtype", std::string(dtype_name(t.dtype))},
                      {"shape", t.shape},
                      {"data_offsets", {offset, offset + t.nbytes}}};
    offset += t.nbytes;
  }
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');  // align the data buffer to 8 bytes

  std::vector<std::uint8_t> out;
  out.reserve(8 + text.size() + offset);
  const std::uint64_t n = text.size();
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<std::uint8_t>(n >> (8 * i)));
  out.insert(out.end(), text.begin(), text.end());
  for (const auto* t : sorted) {
    const auto* p = static_cast<const std::uint8_t*>(t->data);
    out.insert(out.end(), p, p + t->nbytes);
  }
  return out;
}

void write_safetensors(const std::string& path, const std::vector<TensorData>& tensors,
                       std::map<std::string, std::string> metadata) {
  const auto bytes = serialize_safetensors(tensors, std::move(metadata));
  write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

}  // namespace grpo::io
