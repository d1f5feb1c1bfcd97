// The Python module hcci_plant (pybind11): the HCCI plant simulator of hcci_plant.hpp, for closed loops in
// Python against the generated solver's module (tests/bindings, examples/hcci/python_closed_loop.py).
// Inputs and outputs are numpy arrays in the order of specs/hcci.json: u = [doi_fuel ms, doi_water ms,
// nvo CAD], y = [imep bar, ca50 CAD aTDC, nox ppm, mprr bar/CAD].
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <string>

#include "hcci_plant.hpp"

namespace py = pybind11;

namespace {

using arg_array = py::array_t<double, py::array::c_style | py::array::forcecast>;

hcci::Actuation actuation(const arg_array& u) {
    if (u.ndim() != 1 || u.shape(0) != 3)
        throw py::value_error("u: expected shape (3,) (doi_fuel, doi_water, nvo), got ndim " + std::to_string(u.ndim()) +
                              (u.ndim() ? ", length " + std::to_string(u.shape(0)) : std::string()));
    hcci::Actuation a;
    a.doi_fuel_ms = u.data()[0];
    a.doi_water_ms = u.data()[1];
    a.nvo_cad = u.data()[2];
    return a;
}

py::array_t<double> four(double a, double b, double c, double d) {
    py::array_t<double> y(4);
    double* p = y.mutable_data();
    p[0] = a;
    p[1] = b;
    p[2] = c;
    p[3] = d;
    return y;
}

struct Cycle {
    py::array_t<double> y, y_true;
    bool misfire, partial_burn;
};

}  // namespace

PYBIND11_MODULE(hcci_plant, m) {
    m.doc() = "HCCI engine plant simulator (examples/hcci/plant)";
    m.def("mismatch_case_names", &hcci::mismatch_case_names);
    py::class_<Cycle>(m, "Cycle", "One simulated cycle: y measured (noise included), y_true, misfire, partial_burn")
        .def_readonly("y", &Cycle::y)
        .def_readonly("y_true", &Cycle::y_true)
        .def_readonly("misfire", &Cycle::misfire)
        .def_readonly("partial_burn", &Cycle::partial_burn);
    py::class_<hcci::Plant>(m, "Plant")
        .def(py::init([](std::uint64_t seed, bool noise, const std::string& mismatch) {
                 try {
                     return hcci::Plant(hcci::PlantConfig{seed, noise, mismatch});
                 } catch (const std::invalid_argument& e) {
                     throw py::value_error(std::string("mismatch: ") + e.what());
                 }
             }),
             py::arg("seed") = 0, py::arg("noise") = true, py::arg("mismatch") = "nominal")
        .def("step",
             [](hcci::Plant& p, const arg_array& u) {
                 const hcci::CycleOutput o = p.step(actuation(u));
                 return Cycle{four(o.imep_bar, o.ca50_cad, o.nox_ppm, o.mprr_bar_per_cad),
                              four(o.imep_true_bar, o.ca50_true_cad, o.nox_true_ppm, o.mprr_true_bar_per_cad), o.misfire,
                              o.partial_burn};
             },
             py::arg("u"), "One combustion cycle with the inputs u (3,)")
        .def("set_steady_state",
             [](hcci::Plant& p, const arg_array& u) { p.set_state(hcci::steady_state(actuation(u), p.config().mismatch).state); },
             py::arg("u"), "Start from the noise-free steady state at the constant inputs u (a warm engine)")
        .def("reset", &hcci::Plant::reset, "Back to the initial state and the seed's noise stream");
}
