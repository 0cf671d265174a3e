#pragma once
// A progress bar for training on a terminal; plain lines (one per 10%) when stderr is not one.

#include <grpo/train/sft.hpp>

#include <cstdio>
#include <string>
#include <unistd.h>

namespace grpo::apps {

class SftProgressPrinter {
 public:
  SftProgressPrinter() : tty_(::isatty(STDERR_FILENO) != 0) {}

  void operator()(const train::SftProgress& p) {
    const double frac = static_cast<double>(p.step) / static_cast<double>(p.steps_per_epoch);
    if (tty_) {
      const int width = 30, filled = static_cast<int>(frac * width);
      std::fprintf(stderr, "\repoch %d/%d [%s%s] %3.0f%%  loss %.4f  %.0f ex/s  ETA %s ", p.epoch, p.epochs,
                   std::string(static_cast<std::size_t>(filled), '#').c_str(),
                   std::string(static_cast<std::size_t>(width - filled), '.').c_str(), frac * 100, p.loss,
                   p.examples_per_second, eta(p.eta_seconds).c_str());
      if (p.step == p.steps_per_epoch) std::fprintf(stderr, "\n");
    } else {
      const int decile = static_cast<int>(frac * 10);
      if (p.epoch != last_epoch_ || decile > last_decile_) {
        std::fprintf(stderr, "epoch %d/%d %3.0f%% loss %.4f %.0f ex/s ETA %s\n", p.epoch, p.epochs, frac * 100, p.loss,
                     p.examples_per_second, eta(p.eta_seconds).c_str());
        last_epoch_ = p.epoch;
        last_decile_ = decile;
      }
    }
    std::fflush(stderr);
  }

 private:
  static std::string eta(double s) {
    char buf[32];
    const int t = static_cast<int>(s + 0.5);
    std::snprintf(buf, sizeof buf, "%d:%02d", t / 60, t % 60);
    return buf;
  }
  bool tty_;
  int last_epoch_ = 0, last_decile_ = -1;
};

}  // namespace grpo::apps
