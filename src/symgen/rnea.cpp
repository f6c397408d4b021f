#include "symgen.hpp"

#include <pinocchio/algorithm/rnea.hpp>

namespace ssmm_symgen
{
  std::vector<casadi::Function> build_rnea(const Model & model)
  {
    ADModel ad_model = model.cast<SX>();
    ADData ad_data(ad_model);
    SymVector q("q", model.nq), v("v", model.nv), a("a", model.nv);

    pinocchio::rnea(ad_model, ad_data, q.eig, v.eig, a.eig);
    casadi::Function rnea("rnea", {q.cs, v.cs, a.cs}, {to_sx(ad_data.tau)}, {"q", "v", "a"}, {"tau"});

    pinocchio::computeGeneralizedGravity(ad_model, ad_data, q.eig);
    casadi::Function gravity("gravity", {q.cs}, {to_sx(ad_data.g)}, {"q"}, {"g"});

    pinocchio::nonLinearEffects(ad_model, ad_data, q.eig, v.eig);
    casadi::Function nle("nonlinear_effects", {q.cs, v.cs}, {to_sx(ad_data.nle)}, {"q", "v"}, {"nle"});

    pinocchio::computeCoriolisMatrix(ad_model, ad_data, q.eig, v.eig);
    casadi::Function coriolis("coriolis", {q.cs, v.cs}, {to_sx(ad_data.C)}, {"q", "v"}, {"C"});
    return {rnea, gravity, nle, coriolis};
  }
} // namespace ssmm_symgen
