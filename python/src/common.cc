#include "common.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <thread>

#include "rigsolve/skin/skinning_job.h"

namespace rigsolve::python {

void ThrowIfError(const Status& status) {
  switch (status.code()) {
    case StatusCode::kOk:
      return;
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange:
    case StatusCode::kNotFound:
      throw py::value_error(status.message());
    default:
      throw std::runtime_error(status.message());  // pybind11 translates it to RuntimeError
  }
}

std::string TypeNameOf(py::handle obj) { return py::str(py::type::handle_of(obj).attr("__name__")).cast<std::string>(); }

py::array AsArray(py::handle obj, const std::string& name) {
  if (obj.is_none()) throw py::type_error(name + ": expected an array, got None");
  if (py::isinstance<py::array>(obj)) return py::reinterpret_borrow<py::array>(obj);
  py::object a;
  try {
    a = py::module_::import("numpy").attr("asarray")(obj);
  } catch (py::error_already_set& e) {
    throw py::type_error(name + ": cannot be converted to an array (" + std::string(e.what()) + ")");
  }
  return py::reinterpret_borrow<py::array>(a);
}

namespace {
std::string DtypeName(const py::array& a) { return py::str(a.dtype()).cast<std::string>(); }
}  // namespace

void RequireReal(const py::array& a, const std::string& name) {
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u') {
    throw py::type_error(name + ": expected real numbers (float64 or float32), got dtype " + DtypeName(a));
  }
}

void RequireInteger(const py::array& a, const std::string& name) {
  const char kind = a.dtype().kind();
  if (kind != 'i' && kind != 'u') throw py::type_error(name + ": expected integers, got dtype " + DtypeName(a));
}

std::string ShapeString(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) {
    if (d) s += ", ";
    s += std::to_string(a.shape(d));
  }
  if (a.ndim() == 1) s += ",";
  return s + ")";
}

void CheckShape(const py::array& a, const std::string& name, std::initializer_list<py::ssize_t> dims,
                const char* text) {
  bool ok = a.ndim() == static_cast<py::ssize_t>(dims.size());
  std::string expected = "(";
  int d = 0;
  for (py::ssize_t want : dims) {
    if (d) expected += ", ";
    expected += want < 0 ? "*" : std::to_string(want);
    if (ok && want >= 0 && a.shape(d) != want) ok = false;
    ++d;
  }
  if (dims.size() == 1) expected += ",";
  expected += ")";
  if (!ok) {
    throw py::value_error(name + ": expected shape " + text + " = " + expected + ", got " + ShapeString(a));
  }
}

py::array_t<double, py::array::c_style> Float64Array(py::handle obj, const std::string& name,
                                                     std::initializer_list<py::ssize_t> dims, const char* text) {
  py::array a = AsArray(obj, name);
  RequireReal(a, name);
  CheckShape(a, name, dims, text);
  return py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
}

py::array_t<int64_t, py::array::c_style> Int64Array(py::handle obj, const std::string& name,
                                                    std::initializer_list<py::ssize_t> dims, const char* text) {
  py::array a = AsArray(obj, name);
  RequireInteger(a, name);
  CheckShape(a, name, dims, text);
  return py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
}

void CheckFinite(const py::array_t<double, py::array::c_style>& a, const std::string& name) {
  const double* p = a.data();
  const py::ssize_t n = a.size();
  for (py::ssize_t i = 0; i < n; ++i) {
    if (std::isfinite(p[i])) continue;
    std::string index;
    py::ssize_t rest = i;
    std::vector<py::ssize_t> idx(a.ndim());
    for (py::ssize_t d = a.ndim() - 1; d >= 0; --d) {
      idx[d] = rest % a.shape(d);
      rest /= a.shape(d);
    }
    for (size_t d = 0; d < idx.size(); ++d) index += (d ? ", " : "") + std::to_string(idx[d]);
    throw py::value_error(name + "[" + index + "] is " + (std::isnan(p[i]) ? "nan" : "inf") + " (not finite)");
  }
}

Eigen::Vector3d Vector3(py::handle obj, const std::string& name) {
  CArrayD a = Float64Array(obj, name, {3}, "(3,)");
  CheckFinite(a, name);
  return Eigen::Map<const Eigen::Vector3d>(a.data());
}

Eigen::Quaterniond UnitQuaternion(py::handle obj, const std::string& name) {
  CArrayD a = Float64Array(obj, name, {4}, "(4,)");
  CheckFinite(a, name);
  Eigen::Quaterniond q(a.data()[3], a.data()[0], a.data()[1], a.data()[2]);
  const double n = q.norm();
  if (!(std::abs(n - 1) <= 1e-3)) {
    throw py::value_error(name + ": norm " + std::to_string(n) + " is not 1 (a unit quaternion in x, y, z, w order)");
  }
  q.normalize();
  return q;
}

py::array_t<double> Vector3ToArray(const Eigen::Vector3d& v) {
  py::array_t<double> a({py::ssize_t{3}});
  Eigen::Map<Eigen::Vector3d>(a.mutable_data()) = v;
  return a;
}

py::array_t<double> QuaternionToArray(const Eigen::Quaterniond& q) {
  py::array_t<double> a({py::ssize_t{4}});
  Eigen::Map<Eigen::Vector4d>(a.mutable_data()) = q.coeffs();  // x, y, z, w
  return a;
}

int JointIndex(const Skeleton& skeleton, py::handle joint, const std::string& name) {
  if (py::isinstance<py::str>(joint)) {
    const std::string s = joint.cast<std::string>();
    const int j = skeleton.FindJoint(s);
    if (j < 0) throw py::value_error(name + ": no joint named '" + s + "' in the skeleton");
    return j;
  }
  if (py::isinstance<py::bool_>(joint) || !PyIndex_Check(joint.ptr())) {
    throw py::type_error(name + ": expected a joint index (int) or name (str), got " +
                         TypeNameOf(joint));
  }
  const long long j = py::reinterpret_steal<py::int_>(PyNumber_Index(joint.ptr())).cast<long long>();
  if (j < 0 || j >= skeleton.num_joints()) {
    throw py::value_error(name + ": joint " + std::to_string(j) + " is out of range for " +
                          std::to_string(skeleton.num_joints()) + " joints");
  }
  return static_cast<int>(j);
}

py::array ReadOnly(py::array a) {
  a.attr("flags").attr("writeable") = false;
  return a;
}

py::array_t<double> AffinesToArray(const std::vector<Affine3<double>>& m) {
  py::array_t<double> out({static_cast<py::ssize_t>(m.size()), py::ssize_t{4}, py::ssize_t{4}});
  double* p = out.mutable_data();
  for (size_t j = 0; j < m.size(); ++j) {
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> dst(p + 16 * j);
    dst.setIdentity();
    dst.topRows<3>() = m[j].matrix();
  }
  return out;
}

std::vector<Affine3<double>> ArrayToAffines(py::handle obj, const std::string& name, py::ssize_t j) {
  py::array a = AsArray(obj, name);
  RequireReal(a, name);
  if (a.ndim() != 3 || (j >= 0 && a.shape(0) != j) || (a.shape(1) != 4 && a.shape(1) != 3) || a.shape(2) != 4) {
    const std::string want =
        j >= 0 ? "(" + std::to_string(j) + ", 4, 4) or (" + std::to_string(j) + ", 3, 4)" : "(J, 4, 4) or (J, 3, 4)";
    throw py::value_error(name + ": expected shape " + want + ", got " + ShapeString(a));
  }
  py::array_t<double, py::array::c_style> c = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  CheckFinite(c, name);
  const py::ssize_t n = c.shape(0), rows = c.shape(1);
  std::vector<Affine3<double>> out(n);
  const double* p = c.data();
  for (py::ssize_t i = 0; i < n; ++i) {
    const double* m = p + i * rows * 4;
    if (rows == 4) {
      const double* last = m + 12;
      if (std::abs(last[0]) > 1e-9 || std::abs(last[1]) > 1e-9 || std::abs(last[2]) > 1e-9 ||
          std::abs(last[3] - 1) > 1e-9) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "[%zd]: bottom row (%g, %g, %g, %g) is not (0, 0, 0, 1): not an affine map",
                      static_cast<ssize_t>(i), last[0], last[1], last[2], last[3]);
        throw py::value_error(name + buf);
      }
    }
    out[i].matrix() = Eigen::Map<const Eigen::Matrix<double, 3, 4, Eigen::RowMajor>>(m);
  }
  return out;
}

namespace {
std::vector<std::pair<std::string, std::function<py::dict()>>>& DefaultOptionRegistry() {
  static std::vector<std::pair<std::string, std::function<py::dict()>>> registry;
  return registry;
}
}  // namespace

void AddDefaultOptions(const std::string& name, std::function<py::dict()> defaults) {
  DefaultOptionRegistry().emplace_back(name, std::move(defaults));
}

std::vector<std::string> DefaultOptionNames() {
  std::vector<std::string> names;
  for (const auto& [n, f] : DefaultOptionRegistry()) names.push_back(n);
  return names;
}

py::dict DefaultOptions(const std::string& name) {
  std::string known;
  for (const auto& [n, f] : DefaultOptionRegistry()) {
    if (n == name) return f();
    known += (known.empty() ? "'" : ", '") + n + "'";
  }
  throw py::value_error("default_options: '" + name + "' is not one of " + known);
}

ParallelRunner* Pool() {
  // Never freed (see common.h). Recreated in a forked child (multiprocessing's default on Linux), where
  // the parent's worker threads do not exist and a ParallelFor on the old pool would wait forever.
  static std::mutex mutex;
  static ThreadPool* pool = nullptr;
  static pid_t owner = 0;
  std::lock_guard<std::mutex> lock(mutex);
  if (pool == nullptr || owner != getpid()) {
    pool = new ThreadPool(static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
    owner = getpid();
  }
  return pool;
}

int ResolveThreads(int requested, size_t work) {
  if (requested < 0)
    throw py::value_error("threads: expected 0 (automatic) or a positive count, got " + std::to_string(requested));
  if (requested > 0) return requested;
  // Automatic: every core, but no range smaller than ~4096 items (thread wake-up costs more than that).
  const size_t cores = std::max(1u, std::thread::hardware_concurrency());
  return static_cast<int>(std::clamp<size_t>(work / 4096, 1, cores));
}

}  // namespace rigsolve::python
