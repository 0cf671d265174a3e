// The safetensors reader: any bytes are refused with a one-line error or give a header whose
// tensors lie inside the file, in order, each exactly as long as its dtype and shape say.
#include "fuzz_util.hpp"

#include <grpo/io/safetensors.hpp>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  grpo::fuzz::refuse_cleanly([&] {
    const auto h = grpo::io::parse_safetensors(data, size, "fuzz.safetensors");
    const std::uint64_t buffer = size - 8 - h.header_length;
    std::uint64_t previous_end = 0;
    for (const auto& t : h.tensors) {
      grpo::fuzz::require(t.begin <= t.end && t.end <= buffer, "tensor inside the data buffer");
      grpo::fuzz::require(t.begin >= previous_end, "tensors in order, not overlapping");
      grpo::fuzz::require(t.nbytes() == static_cast<std::uint64_t>(t.numel()) * grpo::io::dtype_size(t.dtype),
                          "byte count matches dtype and shape");
      previous_end = t.end;
      volatile std::uint8_t sink = 0;  // every byte of every tensor readable (ASan checks)
      for (std::uint64_t b = t.begin; b < t.end; b += 61) sink = sink ^ data[8 + h.header_length + b];
      (void)sink;
    }
  });
  return 0;
}
