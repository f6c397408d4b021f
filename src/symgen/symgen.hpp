// Builders of named casadi::Function objects from Pinocchio's CasADi-templated algorithms.
// Each builder lives in its own translation unit so that the (heavy) template
// instantiations compile in parallel.
#pragma once

#include <pinocchio/autodiff/casadi.hpp>
#include <pinocchio/multibody.hpp>

#include <casadi/casadi.hpp>
#include <string>
#include <vector>

namespace ssmm_symgen
{
  using Model = pinocchio::ModelTpl<double>;
  using SX = casadi::SX;
  using ADModel = pinocchio::ModelTpl<SX>;
  using ADData = pinocchio::DataTpl<SX>;
  using ADVector = Eigen::Matrix<SX, Eigen::Dynamic, 1>;
  using ADMatrix = Eigen::Matrix<SX, Eigen::Dynamic, Eigen::Dynamic>;

  /// Symbolic column vector named `name` and its Eigen view.
  struct SymVector
  {
    SX cs;
    ADVector eig;
    SymVector(const std::string & name, int n)
    : cs(SX::sym(name, n))
    , eig(n)
    {
      for (int k = 0; k < n; ++k)
        eig[k] = cs(k);
    }
  };

  template<typename Derived>
  SX to_sx(const Eigen::MatrixBase<Derived> & m)
  {
    SX out = SX::zeros(static_cast<casadi_int>(m.rows()), static_cast<casadi_int>(m.cols()));
    for (Eigen::DenseIndex i = 0; i < m.rows(); ++i)
      for (Eigen::DenseIndex j = 0; j < m.cols(); ++j)
        out(static_cast<casadi_int>(i), static_cast<casadi_int>(j)) = m(i, j);
    return out;
  }

  std::vector<casadi::Function> build_aba(const Model & model);
  std::vector<casadi::Function> build_rnea(const Model & model);
  std::vector<casadi::Function> build_crba(const Model & model);
  std::vector<casadi::Function> build_kinematics(const Model & model);
  std::vector<casadi::Function> build_parametric(const Model & model);
} // namespace ssmm_symgen
