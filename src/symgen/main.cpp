// ssmm-symgen [--parametric] MODEL_TEXT OUT_DIR
//
// Loads a pinocchio::Model written by Python's `model.saveToText(path)`, runs Pinocchio's
// CasADi-templated algorithms on it and writes one serialized casadi::Function per file
// `OUT_DIR/<name>.casadi` (read back with casadi.Function.deserialize). With --parametric, the
// functions of the model's structure whose last input `p` holds its parameters (parametric.cpp).
#include "symgen.hpp"

#include <pinocchio/serialization.hpp>

#include <fstream>
#include <iostream>

int main(int argc, char ** argv)
{
  const bool parametric = argc == 4 && std::string(argv[1]) == "--parametric";
  if (argc != 3 && !parametric)
  {
    std::cerr << "usage: ssmm-symgen [--parametric] MODEL_TEXT OUT_DIR" << std::endl;
    return 2;
  }
  const char * model_text = argv[argc - 2];
  ssmm_symgen::Model model;
  try
  {
    model.loadFromText(model_text);
  }
  catch (const std::exception & e)
  {
    std::cerr << "ssmm-symgen: cannot load model text '" << model_text << "': " << e.what() << std::endl;
    return 3;
  }
  const std::string out_dir(argv[argc - 1]);
  std::vector<casadi::Function> all;
  if (parametric)
    all = ssmm_symgen::build_parametric(model);
  else
    for (auto builder : {ssmm_symgen::build_aba, ssmm_symgen::build_rnea, ssmm_symgen::build_crba,
                         ssmm_symgen::build_kinematics})
    {
      auto fs = builder(model);
      all.insert(all.end(), fs.begin(), fs.end());
    }
  for (const auto & f : all)
  {
    const std::string path = out_dir + "/" + f.name() + ".casadi";
    std::ofstream os(path);
    os << f.serialize();
    if (!os)
    {
      std::cerr << "ssmm-symgen: cannot write '" << path << "'" << std::endl;
      return 4;
    }
  }
  std::cout << all.size() << " functions written to " << out_dir << std::endl;
  return 0;
}
