// safetensors reader and writer: round trips and every kind of corruption.

#include "test_util.hpp"

#include <grpo/io/safetensors.hpp>

#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>

using namespace grpo::io;
using grpo::test::TempDir;

namespace {

std::vector<std::uint8_t> make_file(const std::string& header, std::size_t buffer_bytes, std::uint64_t claimed_len = 0) {
  std::vector<std::uint8_t> out(8);
  const std::uint64_t n = claimed_len ? claimed_len : header.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<std::uint8_t>(n >> (8 * i));
  out.insert(out.end(), header.begin(), header.end());
  out.resize(out.size() + buffer_bytes, 0);
  return out;
}

std::string error_of(const std::vector<std::uint8_t>& bytes) {
  try {
    SafetensorsFile::from_buffer(bytes, "bad.safetensors");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("dtype names and sizes") {
  CHECK(dtype_size(DType::F32) == 4);
  CHECK(dtype_size(DType::BF16) == 2);
  CHECK(dtype_size(DType::BOOL) == 1);
  CHECK(dtype_size(DType::I64) == 8);
  for (auto d : {DType::BOOL, DType::U8, DType::I8, DType::I16, DType::U16, DType::F16, DType::BF16, DType::I32,
                 DType::U32, DType::F32, DType::F64, DType::I64, DType::U64})
    CHECK(parse_dtype(dtype_name(d)) == d);
  CHECK_FALSE(parse_dtype("F8").has_value());
}

TEST_CASE("write then read round trip keeps names, dtypes, shapes, bytes and metadata") {
  TempDir dir;
  const std::vector<float> a = {1.5f, -2.0f, 3.25f, 0.0f, 1e-7f, -1e30f};
  const std::vector<std::int64_t> b = {7, -9, 1LL << 40};
  const std::vector<std::uint16_t> h = {0x3c00, 0xc000};  // F16 1.0, -2.0
  const std::vector<std::uint8_t> flags = {1, 0, 1};
  const auto path = (dir / "t.safetensors").string();
  write_safetensors(path,
                    {{"b.ids", DType::I64, {3}, b.data(), b.size() * 8},
                     {"a.weight", DType::F32, {2, 3}, a.data(), a.size() * 4},
                     {"half", DType::F16, {2}, h.data(), 4},
                     {"mask", DType::BOOL, {3}, flags.data(), 3},
                     {"empty", DType::F32, {0, 4}, nullptr, 0}},
                    {{"step", "12"}});
  const auto f = SafetensorsFile::open(path);
  CHECK(f.metadata().at("format") == "pt");
  CHECK(f.metadata().at("step") == "12");
  REQUIRE(f.tensors().size() == 5);
  const auto& ta = f.tensor("a.weight");
  CHECK(ta.dtype == DType::F32);
  CHECK(ta.shape == std::vector<std::int64_t>{2, 3});
  CHECK(std::memcmp(f.data(ta), a.data(), 24) == 0);
  CHECK(std::memcmp(f.data(f.tensor("b.ids")), b.data(), 24) == 0);
  CHECK(std::memcmp(f.data(f.tensor("half")), h.data(), 4) == 0);
  CHECK(f.tensor("empty").numel() == 0);
  CHECK(f.find("nope") == nullptr);
  CHECK_THROWS_WITH_AS(f.tensor("nope"), doctest::Contains("no tensor named 'nope'"), std::runtime_error);

  // The header is padded so the data buffer starts on an 8-byte boundary.
  const auto bytes = grpo::test::read_file(path);
  std::uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  CHECK(n % 8 == 0);
}

TEST_CASE("the committed fixture parses") {
  const auto f = SafetensorsFile::open(grpo::test::fixture("deberta/model.safetensors").string());
  CHECK(f.tensors().size() == 38);
  CHECK(f.tensor("deberta.embeddings.word_embeddings.weight").shape == std::vector<std::int64_t>{300, 32});
}

TEST_CASE("corrupt files are rejected with a message naming the file and the problem") {
  const std::string good = R"({"x":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  REQUIRE(error_of(make_file(good, 8)).empty());

  SUBCASE("shorter than the length field") { CHECK(error_of({1, 2, 3}).find("shorter than the 8-byte") != std::string::npos); }
  SUBCASE("truncated data") { CHECK(error_of(make_file(good, 4)).find("tensor 'x'") != std::string::npos); }
  SUBCASE("truncated header") {
    auto bytes = make_file(good, 8);
    bytes.resize(20);
    CHECK(error_of(bytes).find("runs past the end") != std::string::npos);
  }
  SUBCASE("huge header length") {
    CHECK(error_of(make_file(good, 8, 1ULL << 60)).find("exceeds the limit") != std::string::npos);
  }
  SUBCASE("bad JSON") {
    CHECK(error_of(make_file(R"({"x":{"dtype":"F32",)", 8)).find("not valid JSON") != std::string::npos);
  }
  SUBCASE("not starting with a brace") { CHECK(error_of(make_file(R"([1,2])", 0)).find("'{'") != std::string::npos); }
  SUBCASE("offsets past the end") {
    const auto e = error_of(make_file(R"({"x":{"dtype":"F32","shape":[2],"data_offsets":[0,800]}})", 8));
    CHECK(e.find("past the end") != std::string::npos);
    CHECK(e.find("bad.safetensors") != std::string::npos);
  }
  SUBCASE("size that does not match the shape") {
    CHECK(error_of(make_file(R"({"x":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8)).find("need 12") !=
          std::string::npos);
  }
  SUBCASE("unknown dtype") {
    CHECK(error_of(make_file(R"({"x":{"dtype":"F12","shape":[2],"data_offsets":[0,8]}})", 8)).find("unknown dtype") !=
          std::string::npos);
  }
  SUBCASE("overlap") {
    const auto h = R"({"x":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"y":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})";
    CHECK(error_of(make_file(h, 8)).find("overlaps") != std::string::npos);
  }
  SUBCASE("hole") {
    const auto h = R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})";
    CHECK(error_of(make_file(h, 8)).find("hole") != std::string::npos);
  }
  SUBCASE("trailing bytes") { CHECK(error_of(make_file(good, 12)).find("cover 8") != std::string::npos); }
  SUBCASE("duplicate names") {
    const auto h = R"({"x":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},"x":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})";
    CHECK(error_of(make_file(h, 8)).find("appears twice") != std::string::npos);
  }
  SUBCASE("names with control characters stay on one line (libFuzzer's find)") {
    const auto e = error_of(make_file(R"({"%":{"dtype":"F16","shape":[0,3],"da_\ntffsets":[0,5]}})", 8));
    CHECK(e.find('\n') == std::string::npos);
    CHECK(e.find("unknown field 'da_\\ntffsets'") != std::string::npos);
    const auto t = error_of(make_file(R"({"a\tb":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})", 8));
    CHECK(t.find('\t') == std::string::npos);
    CHECK(t.find("tensor 'a\\tb'") != std::string::npos);
  }
  SUBCASE("negative shape") {
    CHECK(error_of(make_file(R"({"x":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", 8)).find("shape entry") !=
          std::string::npos);
  }
  SUBCASE("overflowing shape") {
    const auto h = R"({"x":{"dtype":"F32","shape":[4294967296,4294967296,4294967296],"data_offsets":[0,8]}})";
    CHECK(error_of(make_file(h, 8)).find("overflows") != std::string::npos);
  }
  SUBCASE("offsets backwards") {
    CHECK(error_of(make_file(R"({"x":{"dtype":"F32","shape":[0],"data_offsets":[8,0]}})", 8)).find("end before") !=
          std::string::npos);
  }
  SUBCASE("metadata that is not strings") {
    CHECK(error_of(make_file(R"({"__metadata__":{"a":1}})", 0)).find("__metadata__") != std::string::npos);
  }
  SUBCASE("entry fields missing") {
    CHECK(error_of(make_file(R"({"x":{"dtype":"F32"}})", 0)).find("shape") != std::string::npos);
  }
}

TEST_CASE("opening a missing file or a directory fails clearly") {
  TempDir dir;
  CHECK_THROWS_WITH_AS(SafetensorsFile::open((dir / "absent.safetensors").string()), doctest::Contains("cannot open"),
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(SafetensorsFile::open(dir.path().string()), doctest::Contains("not a regular file"),
                       std::runtime_error);
}

TEST_CASE("the writer refuses bad tensors and leaves an existing file untouched") {
  TempDir dir;
  const auto path = (dir / "keep.safetensors").string();
  const std::vector<float> v = {1, 2};
  write_safetensors(path, {{"v", DType::F32, {2}, v.data(), 8}});
  const auto before = grpo::test::read_file(path);
  CHECK_THROWS_AS(write_safetensors(path, {{"v", DType::F32, {3}, v.data(), 8}}), std::invalid_argument);
  CHECK_THROWS_AS(write_safetensors(path, {{"v", DType::F32, {2}, v.data(), 8}, {"v", DType::F32, {2}, v.data(), 8}}),
                  std::invalid_argument);
  CHECK(grpo::test::read_file(path) == before);
  // No temporary files are left behind.
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++files;
  CHECK(files == 1);
}
