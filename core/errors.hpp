#pragma once
#include <stdexcept>
#include <string>

namespace fjdem {

// A bad scene or command line: names the key, the value and what is allowed. Exit code 2.
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Instability, NaN, escaped particles, capacity exceeded. Exit code 2.
struct RuntimeError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace fjdem
