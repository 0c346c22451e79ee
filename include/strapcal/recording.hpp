#pragma once
/// @file recording.hpp
/// A recording: time-stamped raw outputs of both triads, in device units.
#include <Eigen/Core>
#include <cstddef>
#include <initializer_list>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace strapcal {

/// One column of a recording: its own storage (a std::vector), or a view of
/// memory that someone else owns, such as a numpy array, kept alive by a
/// shared handle. Reading is the same either way (a pointer and a size, as
/// fast as a vector); so the estimators read a Python caller's arrays without
/// a copy. Anything that writes (push_back, a non-const element) first copies
/// a view into storage of its own: the owner's memory is never changed.
/// An (N, 3) C-contiguous float64 array is exactly N Eigen::Vector3d.
template <typename T>
class SampleColumn {
 public:
  using value_type = T;
  using size_type = std::size_t;
  using iterator = T*;
  using const_iterator = const T*;

  SampleColumn() = default;
  SampleColumn(std::vector<T> v) : own_(std::move(v)) { Sync(); }  // NOLINT: a vector is a column
  SampleColumn(std::initializer_list<T> v) : own_(v) { Sync(); }
  SampleColumn(const SampleColumn& o) { *this = o; }
  SampleColumn(SampleColumn&& o) noexcept { *this = std::move(o); }
  SampleColumn& operator=(const SampleColumn& o) {
    if (this == &o) return *this;
    keep_ = o.keep_;
    if (keep_) {
      own_.clear();
      ptr_ = o.ptr_;
      n_ = o.n_;
    } else {
      own_ = o.own_;
      Sync();
    }
    return *this;
  }
  SampleColumn& operator=(SampleColumn&& o) noexcept {
    if (this == &o) return *this;
    keep_ = std::move(o.keep_);
    own_ = std::move(o.own_);
    ptr_ = keep_ ? o.ptr_ : own_.data();
    n_ = keep_ ? o.n_ : own_.size();
    o.own_.clear();
    o.Sync();
    return *this;
  }
  SampleColumn& operator=(std::vector<T> v) {
    keep_.reset();
    own_ = std::move(v);
    Sync();
    return *this;
  }
  SampleColumn& operator=(std::initializer_list<T> v) { return *this = std::vector<T>(v); }

  /// A view of `n` elements at `data`, alive as long as `keep` (or a copy of the column) is.
  static SampleColumn View(const T* data, std::size_t n, std::shared_ptr<const void> keep) {
    SampleColumn c;
    c.keep_ = keep ? std::move(keep) : std::make_shared<int>(0);
    c.ptr_ = data;
    c.n_ = n;
    return c;
  }
  /// True when the column views someone else's memory.
  bool is_view() const { return keep_ != nullptr; }

  std::size_t size() const { return n_; }
  bool empty() const { return n_ == 0; }
  const T* data() const { return ptr_; }
  const T& operator[](std::size_t i) const { return ptr_[i]; }
  const T& front() const { return ptr_[0]; }
  const T& back() const { return ptr_[n_ - 1]; }
  const T* begin() const { return ptr_; }
  const T* end() const { return ptr_ + n_; }

  // Writing: storage of its own first.
  T* data() { return Own().data(); }
  T& operator[](std::size_t i) { return Own()[i]; }
  T& front() { return Own().front(); }
  T& back() { return Own().back(); }
  T* begin() { return Own().data(); }
  T* end() { return Own().data() + n_; }
  void push_back(const T& v) {
    Own().push_back(v);
    Sync();
  }
  template <typename... A>
  T& emplace_back(A&&... a) {
    T& r = Own().emplace_back(std::forward<A>(a)...);
    Sync();
    return r;
  }
  void reserve(std::size_t n) {
    Own().reserve(n);
    Sync();
  }
  void resize(std::size_t n) {
    Own().resize(n);
    Sync();
  }
  void resize(std::size_t n, const T& v) {
    Own().resize(n, v);
    Sync();
  }
  void assign(std::size_t n, const T& v) {
    Own().assign(n, v);
    Sync();
  }
  template <typename It>
  void assign(It first, It last) {
    keep_.reset();
    own_.assign(first, last);
    Sync();
  }
  void clear() {
    keep_.reset();
    own_.clear();
    Sync();
  }
  void shrink_to_fit() {
    Own().shrink_to_fit();
    Sync();
  }
  /// The elements as a vector (a copy).
  std::vector<T> ToVector() const { return std::vector<T>(begin(), end()); }

 private:
  std::vector<T>& Own() {
    if (keep_) {
      own_.assign(ptr_, ptr_ + n_);
      keep_.reset();
      Sync();
    }
    return own_;
  }
  void Sync() {
    ptr_ = own_.data();
    n_ = own_.size();
  }
  std::vector<T> own_;
  const T* ptr_ = nullptr;
  std::size_t n_ = 0;
  std::shared_ptr<const void> keep_;  // set for a view
};

/// Samples in columns. `t` in s, `gyro` and `accel` in counts (or whatever
/// unit the source had: see the reader that filled it). Each column owns its
/// samples or views a caller's memory (SampleColumn).
struct Recording {
  SampleColumn<double> t;                ///< time (s), strictly increasing
  SampleColumn<Eigen::Vector3d> gyro;    ///< gyro outputs (counts)
  SampleColumn<Eigen::Vector3d> accel;   ///< accelerometer outputs (counts)
  std::string source;              ///< where it came from, for messages ("" when built in memory)
  std::size_t size() const { return t.size(); }
  /// Index of the first sample with t >= t_s (size() if none).
  std::size_t LowerIndex(double t_s) const;
};

/// A recording that views memory someone else owns, without a copy: `n`
/// times (s) at `t`, and `n` gyro and accelerometer samples at `gyro` and
/// `accel`, each 3 doubles (x, y, z) per sample in a row (an (n, 3)
/// C-contiguous float64 array); `keep` keeps that memory alive.
Recording ViewRecording(const double* t, const double* gyro, const double* accel, std::size_t n,
                        std::shared_ptr<const void> keep, std::string source = {});

/// What every user of a recording relies on, checked for one built in memory
/// (e.g. from arrays in Python): equal lengths, at least 2 samples, finite
/// values, time strictly increasing. Throws Error naming the first bad sample.
void CheckRecording(const Recording& rec);

}  // namespace strapcal
