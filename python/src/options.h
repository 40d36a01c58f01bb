// C++ option structs as Python keyword arguments: one table per struct names each field once, and the
// binding reads the defaults from a default-constructed struct (the numbers are never repeated here).
//
//   const OptionTable<CcdOptions>& Table() {
//     static const OptionTable<CcdOptions> t = OptionTable<CcdOptions>()
//         .Add("max_iterations", &CcdOptions::max_iterations, "sweeps, >= 0")
//         .Add("position_tolerance", &CcdOptions::position_tolerance, "metres, > 0");
//     return t;
//   }
//   CcdOptions o;
//   Table().Apply(kwargs, &o);                 // TypeError: unknown keyword or a value of the wrong type
//   py::dict d = Table().ToDict(o);            // {"max_iterations": 200, ...}
//   std::string doc = Table().Doc(CcdOptions{});   // "    max_iterations (int, default 200): sweeps, >= 0\n"
//
// Values are checked for type here (an int field refuses 1.5, a bool field refuses 1); ranges are the
// C++ Validate()'s business, whose message reaches Python as a ValueError. Enum fields map strings to
// values ("builtin" -> IkBackend::kBuiltin); an unknown string is a ValueError listing the choices.
// Fields that need more than a cast (a rig object, a callback, an array) stay outside the table: the
// binding takes them as named keyword arguments and passes the rest of **kwargs to Apply.
#pragma once

#include <pybind11/pybind11.h>

#include <cstdint>
#include <functional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace rigsolve::python {

namespace py = pybind11;

template <typename Options>
class OptionTable {
 public:
  // A plain field: bool, int, uint64_t, double or std::string.
  template <typename T>
  OptionTable&& Add(const char* name, T Options::*member, const char* doc) && {
    Field f{name, doc, TypeName<T>(), {}, {}};
    f.set = [member, name = std::string(name)](Options& o, py::handle v) { o.*member = CastValue<T>(v, name); };
    f.get = [member](const Options& o) { return py::cast(o.*member); };
    fields_.push_back(std::move(f));
    return std::move(*this);
  }

  // An enum field spelled as strings in Python.
  template <typename E>
  OptionTable&& AddEnum(const char* name, E Options::*member, std::vector<std::pair<std::string, E>> names,
                        const char* doc) && {
    std::string choices;
    for (const auto& [s, e] : names) choices += (choices.empty() ? "'" : ", '") + s + "'";
    Field f{name, doc, "str: " + choices, {}, {}};
    f.set = [member, names, choices, name = std::string(name)](Options& o, py::handle v) {
      const std::string s = CastValue<std::string>(v, name);
      for (const auto& [n, e] : names) {
        if (n == s) {
          o.*member = e;
          return;
        }
      }
      throw py::value_error(name + ": '" + s + "' is not one of " + choices);
    };
    f.get = [member, names](const Options& o) -> py::object {
      for (const auto& [n, e] : names) {
        if (e == o.*member) return py::str(n);
      }
      return py::none();
    };
    fields_.push_back(std::move(f));
    return std::move(*this);
  }

  // A field with its own conversions (e.g. a robust loss spelled "huber:0.01").
  OptionTable&& AddCustom(const char* name, std::string type, std::function<void(Options&, py::handle)> set,
                          std::function<py::object(const Options&)> get, const char* doc) && {
    fields_.push_back(Field{name, doc, std::move(type), std::move(set), std::move(get)});
    return std::move(*this);
  }

  // Sets every field named in `kwargs`; TypeError for a name that is not a field (`what` names the call).
  void Apply(const py::dict& kwargs, Options* o, const std::string& what) const {
    for (auto item : kwargs) {
      const std::string key = py::str(item.first).cast<std::string>();
      const Field* f = Find(key);
      if (!f) throw py::type_error(what + "() got an unexpected keyword argument '" + key + "'");
      f->set(*o, item.second);
    }
  }

  py::dict ToDict(const Options& o) const {
    py::dict d;
    for (const Field& f : fields_) d[py::str(f.name)] = f.get(o);
    return d;
  }

  // One line per field: "    name (type, default VALUE): doc", VALUE as Python's repr of the default.
  std::string Doc(const Options& defaults) const {
    std::string s;
    for (const Field& f : fields_) {
      s += "    " + f.name + " (" + f.type + "; default " + py::repr(f.get(defaults)).template cast<std::string>() +
           "): " + f.doc + "\n";
    }
    return s;
  }

 private:
  struct Field {
    std::string name, doc, type;
    std::function<void(Options&, py::handle)> set;
    std::function<py::object(const Options&)> get;
  };

  const Field* Find(const std::string& name) const {
    for (const Field& f : fields_) {
      if (f.name == name) return &f;
    }
    return nullptr;
  }

  template <typename T>
  static const char* TypeName() {
    if constexpr (std::is_same_v<T, bool>) return "bool";
    else if constexpr (std::is_integral_v<T>) return "int";
    else if constexpr (std::is_floating_point_v<T>) return "float";
    else return "str";
  }

  // Strict casts: a bool field takes True/False (numpy.bool_ too), an int field integers but not bools
  // or floats, a float field any real number but not a bool.
  template <typename T>
  static T CastValue(py::handle v, const std::string& name) {
    auto fail = [&]() -> T {
      throw py::type_error(name + ": expected " + TypeName<T>() + ", got " +
                           py::str(py::type::handle_of(v).attr("__name__")).cast<std::string>());
    };
    const bool is_bool = py::isinstance<py::bool_>(v) ||
                         (py::hasattr(v, "dtype") && v.attr("dtype").attr("kind").cast<std::string>() == "b");
    if constexpr (std::is_same_v<T, bool>) {
      if (!is_bool) return fail();
      return v.cast<bool>();
    } else if constexpr (std::is_integral_v<T>) {
      if (is_bool || !PyIndex_Check(v.ptr())) return fail();
      py::int_ i = py::reinterpret_steal<py::int_>(PyNumber_Index(v.ptr()));
      try {
        return i.cast<T>();
      } catch (py::cast_error&) {
        throw py::value_error(name + ": " + py::repr(v).cast<std::string>() + " is out of range");
      }
    } else if constexpr (std::is_floating_point_v<T>) {
      if (is_bool || py::isinstance<py::str>(v) || py::isinstance<py::bytes>(v)) return fail();
      PyObject* f = PyNumber_Float(v.ptr());
      if (!f) {
        PyErr_Clear();
        return fail();
      }
      return static_cast<T>(py::reinterpret_steal<py::float_>(f).cast<double>());
    } else {
      if (!py::isinstance<py::str>(v)) return fail();
      return v.cast<T>();
    }
  }

  std::vector<Field> fields_;
};

}  // namespace rigsolve::python
