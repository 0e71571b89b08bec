// The one HDF5 layer's shared pieces: an identifier that closes itself, and HDF5's error stack as
// text. Only io/ sources include this (HDF5 is io's business).
#pragma once
#include <hdf5.h>

#include <string>

namespace fjdem {

// An HDF5 identifier that closes itself with the close function of its kind.
class Hid {
 public:
  using Closer = herr_t (*)(hid_t);
  Hid() = default;
  Hid(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Hid(Hid&& other) noexcept : id_(other.id_), closer_(other.closer_) { other.id_ = -1; }
  Hid& operator=(Hid&& other) noexcept {
    if (this != &other) {
      reset();
      id_ = other.id_;
      closer_ = other.closer_;
      other.id_ = -1;
    }
    return *this;
  }
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  ~Hid() { reset(); }

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  // Returns the close status, for the one close whose failure must be reported (the file's).
  herr_t reset() {
    herr_t status = 0;
    if (id_ >= 0 && closer_ != nullptr) status = closer_(id_);
    id_ = -1;
    return status;
  }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

// The most specific message on HDF5's error stack (where the error was detected), then clears
// the stack. HDF5's own printing is switched off, so this is the only report of the cause.
std::string hdf5_message();
void silence_hdf5_errors();

}  // namespace fjdem
