#include "symgen.hpp"

#include <pinocchio/algorithm/crba.hpp>

namespace ssmm_symgen
{
  std::vector<casadi::Function> build_crba(const Model & model)
  {
    ADModel ad_model = model.cast<SX>();
    ADData ad_data(ad_model);
    SymVector q("q", model.nq);
    pinocchio::crba(ad_model, ad_data, q.eig, pinocchio::Convention::WORLD);
    // CRBA fills the upper triangle only; return the full symmetric matrix.
    ADMatrix M = ad_data.M;
    M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
    casadi::Function crba("crba", {q.cs}, {to_sx(M)}, {"q"}, {"M"});
    return {crba};
  }
} // namespace ssmm_symgen
