#include "symgen.hpp"

#include <pinocchio/algorithm/aba.hpp>

namespace ssmm_symgen
{
  std::vector<casadi::Function> build_aba(const Model & model)
  {
    ADModel ad_model = model.cast<SX>();
    ADData ad_data(ad_model);
    SymVector q("q", model.nq), v("v", model.nv), tau("tau", model.nv);
    pinocchio::aba(ad_model, ad_data, q.eig, v.eig, tau.eig, pinocchio::Convention::WORLD);
    casadi::Function aba(
      "aba", {q.cs, v.cs, tau.cs}, {to_sx(ad_data.ddq)}, {"q", "v", "tau"}, {"a"});
    return {aba};
  }
} // namespace ssmm_symgen
