#include "symgen.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/energy.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace ssmm_symgen
{
  // The model's structure (joints, tree, frames) with its parameters as symbols `p`:
  // per joint j = 1..njoints-1 the ten dynamic parameters of its body (Pinocchio's
  // Inertia::toDynamicParameters order: m, m c, the inertia about the joint frame's origin
  // Ixx Ixy Iyy Ixz Iyz Izz) and the translation of its placement in its parent (3); then the
  // armature (nv). The layout is ssmm_pin.dynamics.parametric.parameter_vector's. A body that is
  // massless in `model` stays massless (its ten entries are not used): m c / m has no value there.
  static SymVector parametrize(const Model & model, ADModel & ad)
  {
    const int nj = static_cast<int>(model.njoints) - 1;
    SymVector p("p", 13 * nj + model.nv);
    int k = 0;
    for (int j = 1; j <= nj; ++j)
    {
      const auto uj = static_cast<size_t>(j);
      if (model.inertias[uj].mass() > 0) // a massless body (e.g. between two base joints) stays one
        ad.inertias[uj] = pinocchio::InertiaTpl<SX>::FromDynamicParameters(p.eig.segment<10>(k));
      k += 10;
      ad.jointPlacements[uj].translation() = p.eig.segment<3>(k);
      k += 3;
    }
    ad.armature = p.eig.segment(k, model.nv);
    return p;
  }

  std::vector<casadi::Function> build_parametric(const Model & model)
  {
    std::vector<casadi::Function> out;
    using Names = std::vector<std::string>;
    {
      ADModel ad = model.cast<SX>();
      SymVector p = parametrize(model, ad);
      ADData data(ad);
      SymVector q("q", model.nq), v("v", model.nv), tau("tau", model.nv);
      pinocchio::aba(ad, data, q.eig, v.eig, tau.eig, pinocchio::Convention::WORLD);
      out.emplace_back("aba_p", casadi::SXVector{q.cs, v.cs, tau.cs, p.cs}, casadi::SXVector{to_sx(data.ddq)},
                       Names{"q", "v", "tau", "p"}, Names{"a"});
    }
    {
      ADModel ad = model.cast<SX>();
      SymVector p = parametrize(model, ad);
      ADData data(ad);
      SymVector q("q", model.nq), v("v", model.nv), a("a", model.nv);
      pinocchio::rnea(ad, data, q.eig, v.eig, a.eig);
      out.emplace_back("rnea_p", casadi::SXVector{q.cs, v.cs, a.cs, p.cs}, casadi::SXVector{to_sx(data.tau)},
                       Names{"q", "v", "a", "p"}, Names{"tau"});
    }
    {
      ADModel ad = model.cast<SX>();
      SymVector p = parametrize(model, ad);
      ADData data(ad);
      SymVector q("q", model.nq);
      pinocchio::crba(ad, data, q.eig, pinocchio::Convention::WORLD);
      ADMatrix M = data.M;
      M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
      out.emplace_back("crba_p", casadi::SXVector{q.cs, p.cs}, casadi::SXVector{to_sx(M)}, Names{"q", "p"},
                       Names{"M"});
    }
    {
      ADModel ad = model.cast<SX>();
      SymVector p = parametrize(model, ad);
      ADData data(ad);
      SymVector q("q", model.nq);
      pinocchio::computeJointJacobians(ad, data, q.eig);
      pinocchio::updateFramePlacements(ad, data);
      const int nf = static_cast<int>(model.nframes);
      SX pos = SX::zeros(3, nf), jac = SX::zeros(6 * nf, model.nv);
      for (int f = 0; f < nf; ++f)
      {
        const auto & oMf = data.oMf[static_cast<size_t>(f)];
        for (int i = 0; i < 3; ++i)
          pos(i, f) = oMf.translation()[i];
        ADMatrix J = ADMatrix::Zero(6, model.nv);
        pinocchio::getFrameJacobian(ad, data, static_cast<pinocchio::FrameIndex>(f), pinocchio::LOCAL_WORLD_ALIGNED, J);
        for (int i = 0; i < 6; ++i)
          for (int c = 0; c < model.nv; ++c)
            jac(6 * f + i, c) = J(i, c);
      }
      out.emplace_back("frames_position_p", casadi::SXVector{q.cs, p.cs}, casadi::SXVector{pos}, Names{"q", "p"},
                       Names{"position"});
      out.emplace_back("frames_jacobian_p", casadi::SXVector{q.cs, p.cs}, casadi::SXVector{jac}, Names{"q", "p"},
                       Names{"J"});
      ADVector com = pinocchio::centerOfMass(ad, data, q.eig, false);
      out.emplace_back("center_of_mass_p", casadi::SXVector{q.cs, p.cs}, casadi::SXVector{to_sx(com)},
                       Names{"q", "p"}, Names{"com"});
    }
    {
      // Pinocchio's energies (the kinetic energy of the bodies: no armature, as
      // computeKineticEnergy), the storage function of the NMPC's passivity row.
      ADModel ad = model.cast<SX>();
      SymVector p = parametrize(model, ad);
      ADData data(ad);
      SymVector q("q", model.nq), v("v", model.nv);
      SX T = pinocchio::computeKineticEnergy(ad, data, q.eig, v.eig);
      out.emplace_back("kinetic_energy_p", casadi::SXVector{q.cs, v.cs, p.cs}, casadi::SXVector{T},
                       Names{"q", "v", "p"}, Names{"T"});
      SX P = pinocchio::computePotentialEnergy(ad, data, q.eig);
      out.emplace_back("potential_energy_p", casadi::SXVector{q.cs, p.cs}, casadi::SXVector{P}, Names{"q", "p"},
                       Names{"P"});
    }
    {
      // The configuration manifold depends on the joints only: no parameters.
      ADModel ad = model.cast<SX>();
      SymVector q("q", model.nq), v("v", model.nv), q1("q1", model.nq);
      ADVector q_next(model.nq);
      pinocchio::integrate(ad, q.eig, v.eig, q_next);
      out.emplace_back("integrate", casadi::SXVector{q.cs, v.cs}, casadi::SXVector{to_sx(q_next)},
                       Names{"q", "v"}, Names{"q_next"});
      ADVector dq(model.nv);
      pinocchio::difference(ad, q.eig, q1.eig, dq);
      out.emplace_back("difference", casadi::SXVector{q.cs, q1.cs}, casadi::SXVector{to_sx(dq)},
                       Names{"q0", "q1"}, Names{"dq"});
    }
    return out;
  }
} // namespace ssmm_symgen
