#include "ocp_ir.hpp"

#include <algorithm>
#include <cctype>

namespace nmpcgen {

namespace {
std::string upper(std::string s) {
    for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    return s;
}
}  // namespace

OcpIR build_ocp_ir(const Spec& s, const ModelIR& m) {
    const Mpc& mpc = *s.mpc;
    OcpIR o;
    o.horizon = mpc.horizon;
    for (const auto& ni : m.network_inputs)
        if (ni.from_output && std::find(o.fb_output.begin(), o.fb_output.end(), ni.index) == o.fb_output.end())
            o.fb_output.push_back(ni.index);
    std::sort(o.fb_output.begin(), o.fb_output.end());
    o.nf = static_cast<int>(o.fb_output.size());
    o.nz = m.nx + o.nf + m.nu;
    o.s_u.assign(m.nu, 0.0);
    for (size_t p = 0; p < m.network_inputs.size(); ++p) {
        const auto& ni = m.network_inputs[p];
        if (ni.from_output) {
            o.v_kind.push_back(1);
            o.v_index.push_back(static_cast<int>(std::find(o.fb_output.begin(), o.fb_output.end(), ni.index) - o.fb_output.begin()));
        } else {
            o.v_kind.push_back(0);
            o.v_index.push_back(ni.index);
            if (o.s_u[ni.index] == 0.0) o.s_u[ni.index] = m.input_scale[p];
        }
    }
    o.s_y = m.output_scale;

    std::vector<const MpcInput*> in(m.nu, nullptr);
    for (const auto& mi : mpc.inputs) in[mi.index] = &mi;
    std::vector<const MpcOutput*> out(m.ny, nullptr);
    for (const auto& mo : mpc.outputs) out[mo.index] = &mo;

    for (int j = 0; j < m.nu; ++j) {
        OcpRow r;
        r.kind = OcpRow::Kind::Input;
        r.index = j;
        r.has_lower = r.has_upper = true;
        r.lower = in[j]->lower;
        r.upper = in[j]->upper;
        r.name = "U_" + upper(m.inputs[j].name);
        r.description = m.inputs[j].name + " [" + m.inputs[j].unit + "], hardware bounds, hard";
        o.rows.push_back(r);
    }
    for (int j = 0; j < m.nu; ++j) {
        if (!in[j]->rate_lower && !in[j]->rate_upper) continue;
        OcpRow r;
        r.kind = OcpRow::Kind::Rate;
        r.index = j;
        r.has_lower = in[j]->rate_lower.has_value();
        r.has_upper = in[j]->rate_upper.has_value();
        r.lower = in[j]->rate_lower.value_or(0.0);
        r.upper = in[j]->rate_upper.value_or(0.0);
        r.name = "DU_" + upper(m.inputs[j].name);
        r.description = "change of " + m.inputs[j].name + " per cycle [" + m.inputs[j].unit + "], hard";
        o.rows.push_back(r);
    }
    for (int k = 0; k < m.ny; ++k) {
        const MpcOutput* mo = out[k];
        if (!mo || (!mo->lower && !mo->upper)) continue;
        OcpRow r;
        r.kind = OcpRow::Kind::Output;
        r.index = k;
        r.has_lower = mo->lower.has_value();
        r.has_upper = mo->upper.has_value();
        r.lower = mo->lower.value_or(0.0);
        r.upper = mo->upper.value_or(0.0);
        r.soft = mo->soft;
        r.zl = mo->zl; r.zu = mo->zu; r.Zl = mo->Zl; r.Zu = mo->Zu;
        r.name = "Y_" + upper(m.outputs[k].name);
        r.description = m.outputs[k].name + " [" + m.outputs[k].unit + "], " + (mo->soft ? "soft" : "hard");
        o.rows.push_back(r);
    }
    o.ng = static_cast<int>(o.rows.size());

    o.y_ref.assign(o.horizon + 1, std::vector<double>(m.ny, 0.0));
    o.w_y.assign(m.ny, 0.0);
    for (int k = 0; k < m.ny; ++k) {
        if (!out[k]) continue;
        o.w_y[k] = out[k]->weight;
        const auto& ref = out[k]->reference;
        for (int i = 0; i <= o.horizon; ++i) {
            if (ref.empty()) continue;
            o.y_ref[i][k] = ref.size() == 1 ? ref[0] : ref[std::min<size_t>(i, ref.size() - 1)];
        }
    }
    for (int j = 0; j < m.nu; ++j) {
        o.u_ref.push_back(in[j]->reference);
        o.w_u.push_back(in[j]->weight);
        o.w_du.push_back(in[j]->rate_weight);
    }
    o.terminal_weight = mpc.terminal_weight;
    o.dist_gain.assign(m.ny, 0.0);
    for (const MpcDisturbance& e : mpc.disturbance)
        if (e.index >= 0 && e.index < m.ny) o.dist_gain[e.index] = e.gain;
    o.options = mpc.solver;
    const int unknowns = o.horizon * m.nu;
    // the inequality sides of the QP and the soft ones among them, and whether every soft side has the
    // quadratic penalty the active-set method needs (spec_validate rejects an explicit choice without)
    int sides = 0, soft_sides = 0;
    bool soft_quadratic = true;
    for (const OcpRow& r : o.rows) {
        const int n = (r.has_lower ? 1 : 0) + (r.has_upper ? 1 : 0);
        sides += o.horizon * n;
        if (!r.soft) continue;
        soft_sides += o.horizon * n;
        if ((r.has_lower && !(r.Zl > 0)) || (r.has_upper && !(r.Zu > 0))) soft_quadratic = false;
    }
    switch (o.options.qp_method) {
    case SolverOptions::QpMethod::Riccati:
        o.qp_method_reason = "mpc.solver.qp.method = riccati";
        break;
    case SolverOptions::QpMethod::Condensed:
        o.qp_method = "condensed";
        o.qp_method_reason = "mpc.solver.qp.method = condensed";
        break;
    case SolverOptions::QpMethod::ActiveSet:
        o.qp_method = "active_set";
        o.qp_method_reason = "mpc.solver.qp.method = active_set";
        break;
    case SolverOptions::QpMethod::Auto:
        if (unknowns > kCondensedMaxUnknowns) {
            o.qp_method_reason = "mpc.solver.qp.method = auto: N NU = " + std::to_string(unknowns) + " > " +
                                 std::to_string(kCondensedMaxUnknowns) + ", riccati";
        } else if (soft_quadratic) {
            o.qp_method = "active_set";
            o.qp_method_reason = "mpc.solver.qp.method = auto: N NU = " + std::to_string(unknowns) + " <= " +
                                 std::to_string(kCondensedMaxUnknowns) + ", active_set";
        } else {
            o.qp_method = "condensed";
            o.qp_method_reason = "mpc.solver.qp.method = auto: N NU = " + std::to_string(unknowns) + " <= " +
                                 std::to_string(kCondensedMaxUnknowns) +
                                 ", condensed (a soft bound without quadratic penalty rules out active_set)";
        }
        break;
    }
    o.qp_condensed = o.qp_method != "riccati";
    // the active set counts active-set changes, not interior-point iterations: unless the spec gives a
    // limit, every side may enter and leave once and every soft slack be freed once
    if (o.qp_method == "active_set" && !o.options.qp_max_iterations_given)
        o.options.qp_max_iterations = std::max(30, 2 * (sides + soft_sides));
    return o;
}

}  // namespace nmpcgen
