#pragma once
/// \file
/// Process-wide compute settings (torch-free header).

#include <string>

namespace grpo {

/// Sets the number of threads libtorch uses inside one operation. `n <= 0` means one per core.
/// libtorch starts with a single thread on some machines, so grpo's loaders call this once.
void set_num_threads(int n);
/// Threads libtorch currently uses.
int num_threads();
/// Which kernels compute the linear layers of the encoder on the CPU.
///  - kOneDnn: oneDNN (inside libtorch), which picks its kernels for the CPU it runs on (AVX-512 here);
///  - kBlas: whatever `libblas.so.3` is (OpenBLAS, or the slow reference BLAS), libtorch's default;
///  - kAuto: oneDNN when libtorch was built with it, else BLAS. The default.
/// Both give the same results to float32 rounding (about 1e-6 relative). Layers whose weights train
/// (full fine-tuning) always use BLAS; frozen layers under an adapter use oneDNN forward and backward.
enum class MatmulKernels { kAuto, kBlas, kOneDnn };
void set_matmul_kernels(MatmulKernels kernels);
/// The kernels in use, resolved: kBlas or kOneDnn, never kAuto.
MatmulKernels matmul_kernels();
/// "auto", "blas", "onednn" -> the enum; throws std::invalid_argument naming the choices otherwise.
MatmulKernels parse_matmul_kernels(const std::string& name);
/// "blas" or "onednn" (kAuto resolves first).
std::string matmul_kernels_name(MatmulKernels kernels);

/// Whether libtorch sees a CUDA device.
bool cuda_available();
/// Checks a device string ("cpu", "cuda", "cuda:1") and that it is usable here; throws
/// std::invalid_argument with the reason otherwise.
void check_device(const std::string& device);

}  // namespace grpo
