// Pinocchio's C++ RNEA (and CRBA, ABA) on the kvs M-16iB URDF, timed the same way as the kvs
// criterion bench: many calls on one fixed state, median and worst of batches. Built and run by
// scripts/bench_pinocchio.sh against the `pin` wheel's headers and libraries.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/urdf.hpp>

template <class F>
static void time_it(const char* name, F&& f) {
  const int batch = 2000, batches = 500;
  std::vector<double> per_call;
  for (int b = 0; b < batches; ++b) {
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < batch; ++i) f();
    auto t1 = std::chrono::steady_clock::now();
    per_call.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / batch);
  }
  std::sort(per_call.begin(), per_call.end());
  std::printf("pinocchio %-6s median %8.1f ns  p99 %8.1f ns  worst batch %8.1f ns\n", name, per_call[batches / 2],
              per_call[batches * 99 / 100], per_call.back());
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: rnea_bench model.urdf\n");
    return 2;
  }
  pinocchio::Model model;
  pinocchio::urdf::buildModel(argv[1], model);
  pinocchio::Data data(model);
  Eigen::VectorXd q(6), v(6), a(6);
  q << 0.1, 0.3, -0.2, 0.4, 0.5, -0.6;
  v << 0.3, -0.2, 0.5, 1.0, -0.7, 0.4;
  a << -0.7, 0.2, 1.1, -2.0, 0.5, 0.9;
  volatile double sink = 0;
  time_it("rnea", [&] { sink = sink + pinocchio::rnea(model, data, q, v, a)[0]; });
  time_it("crba", [&] { sink = sink + pinocchio::crba(model, data, q)(1, 1); });
  Eigen::VectorXd tau = pinocchio::rnea(model, data, q, v, a);
  time_it("aba", [&] { sink = sink + pinocchio::aba(model, data, q, v, tau)[0]; });
  return 0;
}
