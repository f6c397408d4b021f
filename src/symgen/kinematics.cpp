#include "symgen.hpp"

#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/energy.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

namespace ssmm_symgen
{
  std::vector<casadi::Function> build_kinematics(const Model & model)
  {
    ADModel ad_model = model.cast<SX>();
    ADData ad_data(ad_model);
    SymVector q("q", model.nq), v("v", model.nv), q1("q1", model.nq);
    std::vector<casadi::Function> out;

    SX T = pinocchio::computeKineticEnergy(ad_model, ad_data, q.eig, v.eig);
    out.emplace_back("kinetic_energy", casadi::SXVector{q.cs, v.cs}, casadi::SXVector{T},
                     std::vector<std::string>{"q", "v"}, std::vector<std::string>{"T"});
    SX P = pinocchio::computePotentialEnergy(ad_model, ad_data, q.eig);
    out.emplace_back("potential_energy", casadi::SXVector{q.cs}, casadi::SXVector{P},
                     std::vector<std::string>{"q"}, std::vector<std::string>{"P"});

    ADVector q_next(model.nq);
    pinocchio::integrate(ad_model, q.eig, v.eig, q_next);
    out.emplace_back("integrate", casadi::SXVector{q.cs, v.cs}, casadi::SXVector{to_sx(q_next)},
                     std::vector<std::string>{"q", "v"}, std::vector<std::string>{"q_next"});
    ADVector dq(model.nv);
    pinocchio::difference(ad_model, q.eig, q1.eig, dq);
    out.emplace_back("difference", casadi::SXVector{q.cs, q1.cs}, casadi::SXVector{to_sx(dq)},
                     std::vector<std::string>{"q0", "q1"}, std::vector<std::string>{"dq"});

    // All frames at once: positions (3 x nframes), rotations (9 x nframes, column-major R),
    // and LOCAL_WORLD_ALIGNED Jacobians stacked (6 nframes x nv).
    pinocchio::computeJointJacobians(ad_model, ad_data, q.eig);
    pinocchio::updateFramePlacements(ad_model, ad_data);
    const int nf = static_cast<int>(model.nframes);
    SX pos = SX::zeros(3, nf), rot = SX::zeros(9, nf), jac = SX::zeros(6 * nf, model.nv);
    for (int f = 0; f < nf; ++f)
    {
      const auto & oMf = ad_data.oMf[static_cast<size_t>(f)];
      for (int i = 0; i < 3; ++i)
        pos(i, f) = oMf.translation()[i];
      for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i)
          rot(3 * j + i, f) = oMf.rotation()(i, j);
      ADMatrix J = ADMatrix::Zero(6, model.nv);
      pinocchio::getFrameJacobian(
        ad_model, ad_data, static_cast<pinocchio::FrameIndex>(f), pinocchio::LOCAL_WORLD_ALIGNED, J);
      for (int i = 0; i < 6; ++i)
        for (int k = 0; k < model.nv; ++k)
          jac(6 * f + i, k) = J(i, k);
    }
    out.emplace_back("frames_placement", casadi::SXVector{q.cs}, casadi::SXVector{pos, rot},
                     std::vector<std::string>{"q"}, std::vector<std::string>{"position", "rotation"});
    out.emplace_back("frames_jacobian", casadi::SXVector{q.cs}, casadi::SXVector{jac},
                     std::vector<std::string>{"q"}, std::vector<std::string>{"J"});

    ADVector com = pinocchio::centerOfMass(ad_model, ad_data, q.eig, false);
    out.emplace_back("center_of_mass", casadi::SXVector{q.cs}, casadi::SXVector{to_sx(com)},
                     std::vector<std::string>{"q"}, std::vector<std::string>{"com"});
    return out;
  }
} // namespace ssmm_symgen
