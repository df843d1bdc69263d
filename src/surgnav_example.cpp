// Command-line example of the core: the pointer tip in tracker coordinates, tracker -> pointer -> pointer_tip,
// with the tracker's pose covariance and a pivot-calibrated tip offset, and its 95 % bound.
// Usage: surgnav_example [confidence]
#include <cstdio>
#include <cstdlib>
#include <exception>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

using namespace surgnav;

int main(int argc, char** argv) {
  try {
    const double confidence = argc > 1 ? std::atof(argv[1]) : kDefaultConfidence;
    // Pointer body 1.5 m in front of the camera; NDI Polaris-class pose error: 0.25 mm per axis, 1 mrad.
    Vec6 sigma_pointer;
    sigma_pointer << 2.5e-4, 2.5e-4, 2.5e-4, 1e-3, 1e-3, 1e-3;
    const UncertainTransform T_tracker_pointer = UncertainTransform::fromMessage(
        matrixFromRpy(0.3, -0.2, 1.1), Vec3(0.05, -0.10, -1.50), sigma_pointer.cwiseAbs2().asDiagonal());
    // Tip 0.16 m along the pointer's -z, pivot-calibrated to 0.2 mm per axis.
    Vec6 sigma_tip;
    sigma_tip << 2e-4, 2e-4, 2e-4, 0, 0, 0;
    const UncertainTransform T_pointer_tip =
        UncertainTransform::fromMessage(Mat3::Identity(), Vec3(0, 0, -0.16), sigma_tip.cwiseAbs2().asDiagonal());

    const UncertainTransform T_tracker_tip = T_tracker_pointer * T_pointer_tip;
    const PointErrorReport r = pointErrorReport(T_tracker_tip, Vec3::Zero(), confidence);
    std::printf("pointer_tip in tracker: (%.4f, %.4f, %.4f) m\n", r.point.position.x(), r.point.position.y(),
                r.point.position.z());
    std::printf("  rms %.3f mm, %.0f %% bound %.3f mm, worst case (3 sigma box) %.3f mm\n", 1e3 * r.position.rms,
                100 * confidence, 1e3 * r.position.bound, 1e3 * r.position.worst_case);
    std::printf("  orientation: rms %.3f mrad, %.0f %% bound %.3f mrad\n", 1e3 * r.orientation.rms, 100 * confidence,
                1e3 * r.orientation.bound);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "surgnav_example: %s\n", e.what());
    return 1;
  }
}
