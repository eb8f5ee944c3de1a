// libtorch's global determinism switches, which tch 0.27 does not bind: the C++ side of
// `steerlab_nn::backend::set_deterministic` (torch.use_deterministic_algorithms and
// torch.backends.cudnn.deterministic / .benchmark in PyTorch's Python API).
#include <ATen/Context.h>

#include <cstring>
#include <exception>

extern "C" {

// Sets deterministic algorithms (errors, not warnings, for operations that have none),
// cuDNN's deterministic mode, and cuDNN's benchmark mode off when `on`; the defaults when
// not. Returns 0, or 1 with libtorch's message in `err` (NUL-terminated, at most `len` bytes).
int steerlab_set_deterministic(int on, char *err, size_t len) {
  try {
    at::globalContext().setDeterministicAlgorithms(on != 0, false);
    at::globalContext().setDeterministicCuDNN(on != 0);
    at::globalContext().setBenchmarkCuDNN(false);
    return 0;
  } catch (const std::exception &e) {
    if (len > 0) {
      std::strncpy(err, e.what(), len - 1);
      err[len - 1] = '\0';
    }
    return 1;
  }
}

// 1 when libtorch's deterministic algorithms are on, and cuDNN's deterministic mode with
// them; 0 otherwise.
int steerlab_deterministic() {
  return at::globalContext().deterministicAlgorithms() &&
                 at::globalContext().deterministicCuDNN()
             ? 1
             : 0;
}
}
