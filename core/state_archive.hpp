// The state archive: how each part of a run (the time loop, acoustic emission, the membrane, the
// DIC, the laboratory stages) names the state a restart needs. A part offers
//     void save_checkpoint(StateWriter&) const;
//     void load_checkpoint(StateReader&);
// and writes its scalars, Views, vectors and records by name inside groups. The file format is
// not known here: io/checkpoint.hpp implements both classes over one sealed HDF5 file
// (docs/checkpoint.md), and tests may implement them in memory.
#pragma once
#include <Kokkos_Core.hpp>
#include <csignal>
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "core/transfer.hpp"

namespace fjdem {

namespace detail {

enum class Element : int { kFloat64 = 0, kInt32 = 1, kInt64 = 2, kUInt64 = 3, kUInt8 = 4 };

template <class T>
struct AlwaysFalse : std::false_type {};

template <class T>
constexpr Element element_of() {
  using U = std::remove_cv_t<T>;
  if constexpr (std::is_same_v<U, double>) return Element::kFloat64;
  else if constexpr (std::is_integral_v<U> && std::is_signed_v<U> && sizeof(U) == 4) return Element::kInt32;
  else if constexpr (std::is_integral_v<U> && std::is_signed_v<U> && sizeof(U) == 8) return Element::kInt64;
  else if constexpr (std::is_integral_v<U> && !std::is_signed_v<U> && sizeof(U) == 8) return Element::kUInt64;
  else if constexpr (std::is_same_v<U, unsigned char>) return Element::kUInt8;
  else static_assert(AlwaysFalse<U>::value, "checkpoint arrays hold double, int32, int64, uint64 or bytes");
}

// Copies a host View of rank 0..3, whatever its layout, to row-major order.
template <class HostView, class T>
void to_row_major(const HostView& h, T* out) {
  constexpr int rank = static_cast<int>(HostView::rank);
  if constexpr (rank == 0) {
    out[0] = h();
  } else if constexpr (rank == 1) {
    for (size_t i = 0; i < h.extent(0); ++i) out[i] = h(i);
  } else if constexpr (rank == 2) {
    for (size_t i = 0; i < h.extent(0); ++i)
      for (size_t j = 0; j < h.extent(1); ++j) *out++ = h(i, j);
  } else {
    static_assert(rank == 3, "checkpoint Views have rank 0 to 3");
    for (size_t i = 0; i < h.extent(0); ++i)
      for (size_t j = 0; j < h.extent(1); ++j)
        for (size_t k = 0; k < h.extent(2); ++k) *out++ = h(i, j, k);
  }
}

template <class HostView, class T>
void from_row_major(const T* in, const HostView& h) {
  constexpr int rank = static_cast<int>(HostView::rank);
  if constexpr (rank == 0) {
    h() = in[0];
  } else if constexpr (rank == 1) {
    for (size_t i = 0; i < h.extent(0); ++i) h(i) = in[i];
  } else if constexpr (rank == 2) {
    for (size_t i = 0; i < h.extent(0); ++i)
      for (size_t j = 0; j < h.extent(1); ++j) h(i, j) = *in++;
  } else {
    for (size_t i = 0; i < h.extent(0); ++i)
      for (size_t j = 0; j < h.extent(1); ++j)
        for (size_t k = 0; k < h.extent(2); ++k) h(i, j, k) = *in++;
  }
}

template <class View>
std::vector<std::uint64_t> extents_of(const View& v) {
  std::vector<std::uint64_t> dims;
  for (int r = 0; r < static_cast<int>(View::rank); ++r) dims.push_back(v.extent(r));
  return dims;
}

}  // namespace detail

// Where a part of the run saves its state: named scalars, arrays and groups.
class StateWriter {
 public:
  StateWriter() = default;
  virtual ~StateWriter() = default;
  StateWriter(const StateWriter&) = delete;
  StateWriter& operator=(const StateWriter&) = delete;

  // The current group becomes a new subgroup `name` until the returned guard goes.
  class Group {
   public:
    explicit Group(StateWriter& w) : w_(&w) {}
    Group(Group&& other) noexcept : w_(other.w_) { other.w_ = nullptr; }
    Group(const Group&) = delete;
    ~Group() { if (w_) w_->leave(); }
   private:
    StateWriter* w_;
  };
  [[nodiscard]] Group group(const std::string& name) {
    enter(name);
    return Group(*this);
  }

  // Scalars (attributes of the current group).
  virtual void value(const std::string& name, double v) = 0;
  virtual void value(const std::string& name, const std::string& v) = 0;
  void value(const std::string& name, const char* v) { value(name, std::string(v)); }
  void value(const std::string& name, bool v) { integer(name, v ? 1 : 0); }
  template <class T, std::enable_if_t<std::is_integral_v<T>, int> = 0>
  void value(const std::string& name, T v) {
    integer(name, static_cast<std::int64_t>(v));
  }

  // A View of rank 0..3 (any memory space), as a dataset of its shape: one copy to the host.
  template <class View>
  void view(const std::string& name, const View& v) {
    using T = typename View::non_const_value_type;
    auto host = mirror_on_host(v);
    std::vector<T> flat(host.size());
    if (!flat.empty()) detail::to_row_major(host, flat.data());
    array(name, detail::element_of<T>(), detail::extents_of(v), flat.data());
  }
  template <class T>
  void vector(const std::string& name, const std::vector<T>& values) {
    array(name, detail::element_of<T>(), std::vector<std::uint64_t>{values.size()}, values.data());
  }
  // n contiguous values (an Eigen matrix's data()), as a flat dataset.
  template <class T>
  void values(const std::string& name, const T* data, std::size_t n) {
    array(name, detail::element_of<T>(), std::vector<std::uint64_t>{n}, data);
  }
  // Plain structs (no pointers), stored as bytes with their size: for state that only this
  // build reads back (a checkpoint is not an archive format).
  template <class T>
  void records(const std::string& name, const std::vector<T>& values) {
    static_assert(std::is_trivially_copyable_v<T>, "records are plain structs");
    array(name, detail::Element::kUInt8, std::vector<std::uint64_t>{values.size(), sizeof(T)}, values.data());
  }
  virtual void strings(const std::string& name, const std::vector<std::string>& values) = 0;

 protected:
  virtual void enter(const std::string& name) = 0;
  virtual void leave() = 0;
  virtual void integer(const std::string& name, std::int64_t v) = 0;
  virtual void array(const std::string& name, detail::Element element, const std::vector<std::uint64_t>& dims,
                     const void* data) = 0;
};

// Reads back what a StateWriter saved; every failure is an InputError naming the source and the
// missing or malformed object.
class StateReader {
 public:
  StateReader() = default;
  virtual ~StateReader() = default;
  StateReader(const StateReader&) = delete;
  StateReader& operator=(const StateReader&) = delete;

  class Group {
   public:
    explicit Group(StateReader& r) : r_(&r) {}
    Group(Group&& other) noexcept : r_(other.r_) { other.r_ = nullptr; }
    Group(const Group&) = delete;
    ~Group() { if (r_) r_->leave(); }
   private:
    StateReader* r_;
  };
  [[nodiscard]] Group group(const std::string& name) {
    enter(name);
    return Group(*this);
  }
  virtual bool has_group(const std::string& name) const = 0;

  virtual double real(const std::string& name) const = 0;
  virtual std::int64_t integer(const std::string& name) const = 0;
  virtual std::string text(const std::string& name) const = 0;
  bool flag(const std::string& name) const { return integer(name) != 0; }
  // A scalar by the type of `v`: what StateWriter::value wrote from it. With it a part names
  // its scalars once, in one visit(name, field) list that both its save and its load walk.
  void value_into(const std::string& name, double& v) const { v = real(name); }
  void value_into(const std::string& name, std::string& v) const { v = text(name); }
  void value_into(const std::string& name, bool& v) const { v = flag(name); }
  template <class T, std::enable_if_t<std::is_integral_v<T>, int> = 0>
  void value_into(const std::string& name, T& v) const {
    v = static_cast<T>(integer(name));
  }

  // The shape of a dataset.
  virtual std::vector<std::uint64_t> shape(const std::string& name) const = 0;

  // Fills an existing View, whose shape must be the saved one: one copy to the device.
  template <class View>
  void view_into(const std::string& name, const View& v) const {
    using T = typename View::non_const_value_type;
    require_shape(name, detail::extents_of(v));
    std::vector<T> flat(v.size());
    array(name, detail::element_of<T>(), flat.data());
    auto host = Kokkos::create_mirror_view(v);
    if (!flat.empty()) detail::from_row_major(flat.data(), host);
    copy_to_device(v, host);
  }
  // A new View of the saved shape (static extents must agree), filled.
  template <class View>
  View view(const std::string& name, const std::string& label) const {
    const auto dims = shape(name);
    constexpr int rank = static_cast<int>(View::rank), dynamic = static_cast<int>(View::rank_dynamic);
    if (static_cast<int>(dims.size()) != rank) wrong_rank(name, rank);
    View v;
    if constexpr (dynamic == 0) v = View(label);
    else if constexpr (dynamic == 1) v = View(label, dims[0]);
    else if constexpr (dynamic == 2) v = View(label, dims[0], dims[1]);
    else v = View(label, dims[0], dims[1], dims[2]);
    view_into(name, v);
    return v;
  }
  template <class T>
  std::vector<T> vector(const std::string& name) const {
    const auto dims = shape(name);
    if (dims.size() != 1) wrong_rank(name, 1);
    std::vector<T> values(dims[0]);
    array(name, detail::element_of<T>(), values.data());
    return values;
  }
  // Fills n contiguous values (an Eigen matrix of the saved size); the dataset must hold n.
  template <class T>
  void values_into(const std::string& name, T* data, std::size_t n) const {
    require_shape(name, {n});
    array(name, detail::element_of<T>(), data);
  }
  template <class T>
  std::vector<T> records(const std::string& name) const {
    static_assert(std::is_trivially_copyable_v<T>, "records are plain structs");
    const auto dims = shape(name);
    if (dims.size() != 2 || dims[1] != sizeof(T)) wrong_record(name, sizeof(T));
    std::vector<T> values(dims[0]);
    array(name, detail::Element::kUInt8, values.data());
    return values;
  }
  virtual std::vector<std::string> strings(const std::string& name) const = 0;

  virtual const std::string& path() const = 0;
  // An InputError "checkpoint "FILE": what".
  [[noreturn]] virtual void fail(const std::string& what) const = 0;

 protected:
  virtual void enter(const std::string& name) = 0;
  virtual void leave() = 0;
  virtual void require_shape(const std::string& name, const std::vector<std::uint64_t>& expected) const = 0;
  [[noreturn]] virtual void wrong_rank(const std::string& name, int rank) const = 0;
  [[noreturn]] virtual void wrong_record(const std::string& name, std::size_t bytes) const = 0;
  virtual void array(const std::string& name, detail::Element element, void* out) const = 0;
};

}  // namespace fjdem
