#!/usr/bin/env python3
"""make mutants: the mutation check (issue 25). Applies, one at a time to a scratch copy of the sources, each
deliberate bug below, rebuilds the core's tests (the plain CMake package core/, built once in the copy) and runs
the tests that should catch it. A mutant is killed when a test fails; one that every test survives is a blind spot.

Prints per mutation `mutant <name> killed by <test> in <s> s` or `mutant <name> SURVIVED`, then
`mutants: <k> killed, <n> survived`; exits 1 if any survived (or a mutation no longer applies: the code it
targets moved, and the list must follow it). The working tree is never touched.

Usage: run_mutants.py [--scratch DIR] [--only NAME[,NAME]] [--jobs N]
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import time

# name, file, the exact text replaced (must occur once), its replacement, the gtest filter of the tests that should
# catch it.
MUTANTS = [
    ("tracker_input_perturbation_side_flipped", "core/src/tracked_buffer.cpp",
     "T = UncertainTransform::fromMessageUnchecked(s0.pose.R, s0.pose.t, s0.covariance, cfg.bounds, cfg.bound_sigmas);",
     "T = UncertainTransform::fromInternal(s0.pose.R, s0.pose.t, s0.covariance, cfg.bounds, cfg.bound_sigmas);",
     "TrackedBody*:TrackedBuffer*:FrameGraph*"),
    ("marker_covariance_not_rotated", "core/src/tracked_body.cpp",
     "return toMessageCovariance(R, scale * marker_model_.covariance);",
     "return toMessageCovariance(Mat3::Identity(), scale * marker_model_.covariance);",
     "TrackedBody*:BodyErrorModel*"),
    ("max_age_doubled", "core/include/surgnav/core/tracked_buffer.h",
     "if (age > rules_.max_age) {", "if (age > 2.0 * rules_.max_age) {",
     "TrackedBuffer*:FrameGraph*:NavigationSession*"),
    ("guarded_watch_valid_while_inconsistent", "core/src/navigation_session.cpp",
     "      r.status = LookupStatus::Inconsistent;\n", "",
     "NavigationSession*:Consistency*"),
    ("millimetre_covariance_scaled_once", "core/src/tracked_body.cpp",
     "return Mat6(s.asDiagonal() * C * s.asDiagonal());", "return Mat6(s.asDiagonal() * C);",
     "TrackedBody*"),
    ("still_window_scatter_dropped", "core/src/still_window.cpp",
     "a.mean = UncertainTransform::fromMessage(R, t, C + scatter / n);", "a.mean = UncertainTransform::fromMessage(R, t, C);",
     "StillWindow*"),
    ("lambda_max_is_trace_over_3", "core/src/error_bounds.cpp",
     "double largestEigenvalue(const Mat3& S) {\n", "double largestEigenvalue(const Mat3& S) {\n  return S.trace() / 3.0;\n",
     "ErrorBounds*"),
    ("joint_limit_check_off", "core/src/kinematic_edges.cpp",
     "if (v < l.lower - config_.limit_tolerance || v > l.upper + config_.limit_tolerance) {", "if (false) {",
     "KinematicEdges*"),
    ("fre_plausibility_check_off", "core/src/navigation_session_services.cpp",
     "const bool implausible = reply.plausibility > reply.plausibility_limit;", "const bool implausible = false;",
     "NavigationSession*"),
    ("audit_failure_ignored", "core/src/calibration_store.cpp",
     "    if (audit_errors_ != before_intent) {\n      return finish(false, names +",
     "    if (false) {\n      return finish(false, names +",
     "CalibrationStore*"),
    ("lookup_stamp_rounded_to_microseconds", "core/src/frame_graph_lookup.cpp",
     "  out.stamp = t_query;", "  out.stamp = Stamp::fromNs(t_query.ns() / 1000 * 1000);",
     "FrameGraph*:NavigationSession*:Time*"),
    ("consistency_threshold_for_3_dof", "core/include/surgnav/core/consistency.h",
     "constexpr int kDiscrepancyDof = 6;", "constexpr int kDiscrepancyDof = 3;",
     "Consistency*:Discrepancy*"),
    ("motion_term_dropped", "core/src/motion.cpp",
     "return sigma_t * sigma_t * (v.V * v.V.transpose() + v.covariance);", "return 0.0 * sigma_t * v.covariance;",
     "TimeModel*:Motion*"),
    ("hand_eye_fixed_robot_errors_dropped", "core/src/navigation_session_calibrations.cpp",
     "    w.joint_covariance += fixed;\n", "",
     "HandEyeSession*"),
]


def run(cmd, cwd=None, timeout=None):
    return subprocess.run(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)


def copy_sources(repo, scratch):
    """The tracked and untracked-not-ignored files of the working tree (as they are), into scratch/src. A file whose
    content the copy already holds is left alone, one that differs is written anew (a fresh mtime), so the scratch
    build that survives between runs rebuilds exactly what changed, also after a mutation was restored."""
    src = os.path.join(scratch, "src")
    files = run(["git", "-C", repo, "ls-files", "-z", "--cached", "--others", "--exclude-standard"]).stdout.split("\0")
    for f in filter(None, files):
        if not os.path.isfile(os.path.join(repo, f)):
            continue  # deleted in the working tree
        with open(os.path.join(repo, f), "rb") as fh:
            data = fh.read()
        dst = os.path.join(src, f)
        if os.path.isfile(dst):
            with open(dst, "rb") as fh:
                if fh.read() == data:
                    continue
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        with open(dst, "wb") as fh:
            fh.write(data)
        shutil.copymode(os.path.join(repo, f), dst)
    return src


def first_failure(output):
    m = re.search(r"^\[  FAILED  \] (\S+)", output, re.M)
    return m.group(1) if m else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scratch", default="/tmp/surgnav_mutants")
    ap.add_argument("--only", default="")
    ap.add_argument("--jobs", default=os.environ.get("JOBS", "2"))
    args = ap.parse_args()
    repo = os.path.realpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    os.makedirs(args.scratch, exist_ok=True)
    src = copy_sources(repo, args.scratch)
    # The real-data fixtures sit beside the repository (../shared/data/real, read by the core's tests).
    shared = os.path.join(args.scratch, "shared")
    if not os.path.exists(shared) and os.path.isdir(os.path.join(repo, "..", "shared")):
        os.symlink(os.path.realpath(os.path.join(repo, "..", "shared")), shared)
    build = os.path.join(args.scratch, "build")
    env_cmake = ["env", "-i", "HOME=" + args.scratch, "PATH=/usr/bin:/bin"]
    t0 = time.time()
    r = run(env_cmake + ["cmake", "-S", os.path.join(src, "core"), "-B", build, "-DCMAKE_BUILD_TYPE=RelWithDebInfo"])
    if r.returncode != 0:
        print(r.stdout[-3000:])
        print("mutants: cannot configure the core in %s" % build)
        return 2
    binary = os.path.join(build, "surgnav_core_tests")

    def build_tests():
        return run(env_cmake + ["cmake", "--build", build, "--target", "surgnav_core_tests", "--", "-j" + args.jobs])

    b = build_tests()
    if b.returncode != 0:
        print(b.stdout[-3000:])
        print("mutants: the unmutated core does not build")
        return 2
    base = run([binary], cwd=src, timeout=1800)
    if base.returncode != 0:
        print(base.stdout[-3000:])
        print("mutants: the unmutated core's tests fail (%s): fix them first" % first_failure(base.stdout))
        return 2
    print("mutants: the unmutated core builds and passes (%.0f s)" % (time.time() - t0), flush=True)

    only = set(filter(None, args.only.split(",")))
    killed = survived = broken = 0
    for name, path, old, new, tests in MUTANTS:
        if only and name not in only:
            continue
        file = os.path.join(src, path)
        with open(file) as f:
            original = f.read()
        if original.count(old) != 1:
            print("mutant %s DOES NOT APPLY: '%s' occurs %d times in %s" % (name, old.strip()[:60], original.count(old), path))
            broken += 1
            continue
        start = time.time()
        try:
            with open(file, "w") as f:
                f.write(original.replace(old, new))
            b = build_tests()
            if b.returncode != 0:
                print("mutant %s DOES NOT BUILD (fix the mutation):\n%s" % (name, b.stdout[-1500:]))
                broken += 1
                continue
            t = run([binary, "--gtest_filter=" + tests], cwd=src, timeout=1800)
            failed = first_failure(t.stdout)
            if t.returncode != 0:
                killed += 1
                print("mutant %s killed by %s in %.0f s" % (name, failed or "a crash (exit %d)" % t.returncode,
                                                           time.time() - start), flush=True)
            else:
                survived += 1
                print("mutant %s SURVIVED" % name, flush=True)
                print("  (tests %s passed with it, %.0f s)" % (tests, time.time() - start), flush=True)
        finally:
            with open(file, "w") as f:
                f.write(original)
    build_tests()  # leave the scratch build unmutated
    print("mutants: %d killed, %d survived%s" % (killed, survived, ", %d broken" % broken if broken else ""))
    return 0 if survived == 0 and broken == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
