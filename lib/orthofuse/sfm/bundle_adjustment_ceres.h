// How the bundle adjustment drives Ceres: plain options, kept apart from the
// algorithm's options (bundle_adjustment.h) so that callers never see Ceres
// types. The conversion to ceres::Solver::Options lives in
// bundle_adjustment.cc.
#pragma once

#include <string>

namespace orthofuse {
namespace sfm {

struct CeresSolverOptions {
  // Linear solver of the Levenberg-Marquardt steps. kAuto: DENSE_SCHUR up to
  // dense_schur_max_images variable images, else SPARSE_SCHUR (SuiteSparse
  // CHOLMOD on the reduced camera matrix), else ITERATIVE_SCHUR with the
  // SCHUR_JACOBI preconditioner when no sparse library is available.
  enum class LinearSolver { kAuto, kDenseSchur, kSparseSchur, kIterativeSchur };
  LinearSolver linear_solver = LinearSolver::kAuto;
  int dense_schur_max_images = 150;   // images, >= 1
  int max_num_iterations = 50;        // >= 1
  double function_tolerance = 1e-6;   // relative cost change, > 0
  double gradient_tolerance = 1e-10;  // > 0
  double parameter_tolerance = 1e-8;  // relative step, > 0
  double max_solver_time_s = 0;       // wall time cap, s; 0 = none
  // Levenberg-Marquardt's first trust region radius (Ceres' default 1e4; the
  // damping is diag(J'J) / radius, and the radius grows x3 per good step).
  double initial_trust_region_radius = 1e4;  // > 0
  // Stop once a step after the first lowered the cost by less than this
  // fraction of it (0 = off: only Ceres' tolerances and max_num_iterations).
  // Unlike function_tolerance, which Ceres tests on the next candidate step
  // (its linear solve and cost evaluation done, then discarded), this keeps
  // the step just taken and computes no further one.
  double stop_relative_decrease = 0;  // [0, 1)
  int num_threads = 2;                // Jacobian evaluation and linear solver, >= 1
  // Ceres on several threads sums residuals, gradients and the Schur
  // complement in thread arrival order, so two runs differ in the last bits
  // (and the mapper's later decisions can amplify that). true: Ceres runs on
  // one thread whatever num_threads says, so the same input and seed give
  // the same bits; the mapper's own OpenMP loops still use num_threads.
  bool deterministic = true;
  bool print_progress = false;        // Ceres' per-iteration log to stdout

  std::string Validate() const;
};

const char* LinearSolverName(CeresSolverOptions::LinearSolver solver);

}  // namespace sfm
}  // namespace orthofuse
