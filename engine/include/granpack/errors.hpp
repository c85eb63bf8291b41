#pragma once
#include <stdexcept>
#include <string>

namespace granpack {

// Bad input, found before any work: the CLI exits with 2 and the API answers 400.
// `field` is a JSON-pointer-like path ("material.poisson_ratio", "initial.file:12").
class InputError : public std::runtime_error {
 public:
  InputError(std::string field, std::string detail)
      : std::runtime_error(field + ": " + detail), field_(std::move(field)), detail_(std::move(detail)) {}
  const std::string& field() const { return field_; }
  const std::string& detail() const { return detail_; }

 private:
  std::string field_;
  std::string detail_;
};

// The run went wrong while integrating (non-finite value, runaway overlap, escape).
// Never leaves NaN in a result; the CLI exits with 1.
class SimulationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The caller's cancel flag was seen; the partial state is discarded.
class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("run cancelled") {}
};

}  // namespace granpack
