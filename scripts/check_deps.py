#!/usr/bin/python3
"""Checks that everything surgnav uses at run time comes from the Debian packages it installs.

A used machine hides missing packages (CI once passed while a fresh machine lacked rosrun, python's std_srvs
and diagnostic_msgs). This check resolves, on this machine, every
  - python module imported by scripts/ and test/ (with importlib, as /usr/bin/python3 sees it),
  - ROS command the scripts, tests, launch files and Makefile run (rosrun, rostest, rosbag, ...),
  - shared library the built executables and libraries link (with ldd),
to the file that provides it, asks dpkg which package owns that file, and requires that package to be in
scripts/debian_packages.txt or in the Depends/Pre-Depends closure of the packages listed there (Recommends
are not installed: install_deps.sh passes --no-install-recommends). A failure names the module, command or
library, the file, the owning package and the file that uses it.

Usage: check_deps.py <repo> <devel_dir> [--junit results.xml] [--list extra_packages.txt ...]
Exit status 1 on any failure.
"""
import argparse
import ast
import os
import re
import shutil
import subprocess
import sys
from xml.sax.saxutils import escape

# The rosdep key of every Debian package the install list names, for package.xml (`rosdep install --from-paths`
# in a catkin workspace installs what the Makefile installs). None: no rosdep key exists (said in package.xml).
ROSDEP_KEYS = {
    "build-essential": None, "cmake": "cmake", "catkin": "catkin", "ros-core-dev": "roscpp",
    "libtf2-ros-dev": "tf2_ros", "libtf2-eigen-dev": "tf2_eigen", "libtf2-geometry-msgs-dev": "tf2_geometry_msgs",
    "librostest-dev": "rostest", "librosbag-dev": "rosbag", "ros-geometry-msgs": "geometry_msgs",
    "libvisualization-msgs-dev": "visualization_msgs", "libdiagnostic-msgs-dev": "diagnostic_msgs",
    "libstd-srvs-dev": "std_srvs", "libsensor-msgs-dev": "sensor_msgs", "python3-sensor-msgs": "sensor_msgs", "libeigen3-dev": "eigen", "libyaml-cpp-dev": "yaml-cpp",
    "liburdfdom-dev": "urdfdom", "liborocos-kdl-dev": "orocos_kdl", "libopenigtlink-dev": None,
    "libgtest-dev": "gtest", "googletest": "gtest", "libbenchmark-dev": "benchmark",
    "python3-rostest": "rostest", "python3-rosbag": "rosbag", "rosbash": "rosbash", "python3-rospy": "rospy",
    "python3-rospkg": "python3-rospkg", "python3-std-msgs": "std_msgs", "python3-std-srvs": "std_srvs",
    "python3-geometry-msgs": "geometry_msgs", "python3-diagnostic-msgs": "diagnostic_msgs",
    "python3-tf2-msgs": "tf2_msgs", "python3-matplotlib": "python3-matplotlib", "python3-numpy": "python3-numpy",
    "python3-yaml": "python3-yaml",
}

ROS_COMMANDS = ["rosrun", "roslaunch", "rostopic", "rosservice", "rosparam", "rosbag", "rostest", "roscore",
                "rosnode", "rosmsg", "catkin_make"]


def read_package_list(paths):
    packages = []
    for path in paths:
        with open(path) as f:
            for line in f:
                line = line.split("#", 1)[0].strip()
                if line:
                    packages.append(line)
    return packages


def installed_packages():
    """{package: (depends groups, provides)} of every installed package."""
    out = subprocess.run(
        ["dpkg-query", "-W", "-f=${Package}\t${db:Status-Abbrev}\t${Depends}\t${Pre-Depends}\t${Provides}\n"],
        check=True, capture_output=True, text=True).stdout
    pkgs = {}
    for line in out.splitlines():
        name, status, depends, predepends, provides = (line.split("\t") + [""] * 5)[:5]
        if not status.startswith("ii"):
            continue
        groups = []
        for field in (depends, predepends):
            for group in field.split(","):
                alternatives = [re.sub(r"\s*\(.*?\)|:\w+|\s", "", a) for a in group.split("|")]
                alternatives = [a for a in alternatives if a]
                if alternatives:
                    groups.append(alternatives)
        provided = [re.sub(r"\s*\(.*?\)|:\w+|\s", "", p) for p in provides.split(",") if p.strip()]
        pkgs[name] = (groups, provided)
    return pkgs


def closure(roots, pkgs):
    """Packages that installing `roots` with --no-install-recommends brings in (as installed here)."""
    providers = {}
    for name, (_, provided) in pkgs.items():
        for v in provided:
            providers.setdefault(v, []).append(name)

    def resolve(alternative):
        if alternative in pkgs:
            return [alternative]
        return providers.get(alternative, [])

    seen, stack = set(), list(roots)
    while stack:
        p = stack.pop()
        for name in resolve(p):
            if name in seen:
                continue
            seen.add(name)
            for group in pkgs[name][0]:
                # apt takes the first alternative that can be satisfied; on this machine that is the first
                # alternative that is installed.
                for alternative in group:
                    if resolve(alternative):
                        stack.append(alternative)
                        break
    return seen


_FILE_OWNERS = None


def file_owners():
    """{path: package} from dpkg's file lists (one read of /var/lib/dpkg/info instead of a dpkg -S per file)."""
    global _FILE_OWNERS
    if _FILE_OWNERS is None:
        _FILE_OWNERS = {}
        info = "/var/lib/dpkg/info"
        for name in os.listdir(info):
            if not name.endswith(".list"):
                continue
            pkg = name[:-5].split(":")[0]
            with open(os.path.join(info, name), errors="replace") as f:
                for line in f:
                    _FILE_OWNERS.setdefault(line.rstrip("\n"), pkg)
    return _FILE_OWNERS


def owner(path):
    """The Debian package owning `path` (trying the merged-/usr spellings), or None."""
    real = os.path.realpath(path)
    candidates = [path, real]
    for p in (path, real):
        candidates.append(p[4:] if p.startswith("/usr/") else "/usr" + p)
    owners = file_owners()
    for c in candidates:
        if c in owners:
            return owners[c]
    return None


def python_imports(repo):
    """{dotted module: first file that imports it} for scripts/ and test/ (relative paths)."""
    found = {}
    scripts = {f[:-3] for f in os.listdir(os.path.join(repo, "scripts")) if f.endswith(".py")}  # importable by path
    for top in ("scripts", "test"):
        for dirpath, _, files in os.walk(os.path.join(repo, top)):
            for name in sorted(files):
                if not name.endswith(".py"):
                    continue
                path = os.path.join(dirpath, name)
                local = scripts | {f[:-3] for f in os.listdir(dirpath) if f.endswith(".py")}
                with open(path) as f:
                    tree = ast.parse(f.read(), path)
                for node in ast.walk(tree):
                    modules = []
                    if isinstance(node, ast.Import):
                        modules = [a.name for a in node.names]
                    elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                        modules = [node.module]
                    for m in modules:
                        if m.split(".")[0] in local or m.split(".")[0] == "surgnav":
                            continue  # the project's own modules
                        found.setdefault(m, os.path.relpath(path, repo))
    return found


def module_files(modules, devel):
    """{module: origin file or '' (built in) or None (not found)} as /usr/bin/python3 resolves them."""
    code = ("import importlib.util, json, sys\n"
            "out = {}\n"
            "for m in sys.argv[1:]:\n"
            "    try:\n"
            "        s = importlib.util.find_spec(m)\n"
            "    except Exception:\n"
            "        s = None\n"
            "    if s is None: out[m] = None\n"
            "    elif s.origin in (None, 'built-in', 'frozen'):\n"
            "        locs = list(s.submodule_search_locations or [])\n"
            "        out[m] = locs[0] if locs else ''\n"
            "    else: out[m] = s.origin\n"
            "print(json.dumps(out))\n")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.path.join(devel, "lib/python3/dist-packages") + ":" + env.get("PYTHONPATH", "")
    import json
    r = subprocess.run(["/usr/bin/python3", "-c", code] + sorted(modules), capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise RuntimeError("python module resolution failed: " + r.stderr)
    return json.loads(r.stdout)


def ros_commands_used(repo):
    used = {}
    pattern = re.compile(r"\b(" + "|".join(ROS_COMMANDS) + r")\b")
    for top in ("scripts", "test", "launch", "Makefile", ".ci"):
        root = os.path.join(repo, top)
        paths = [root] if os.path.isfile(root) else [os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs]
        for path in sorted(paths):
            if os.path.basename(path) in ("check_deps.py", "debian_packages.txt", "install_deps.sh"):
                continue
            try:
                text = open(path, errors="replace").read()
            except OSError:
                continue
            for m in pattern.finditer(text):
                used.setdefault(m.group(1), os.path.relpath(path, repo))
    return used


def elf_files(devel, build):
    roots = [os.path.join(devel, "lib")]
    out = []
    for root in roots:
        for dirpath, _, files in os.walk(root):
            for f in sorted(files):
                p = os.path.join(dirpath, f)
                if os.path.islink(p) or not os.path.isfile(p):
                    continue
                with open(p, "rb") as fh:
                    if fh.read(4) == b"\x7fELF":
                        out.append(p)
    return out


def linked_libraries(binaries, own_dirs):
    """{library path: first binary that links it} (our own libraries left out)."""
    libs = {}
    for b in binaries:
        r = subprocess.run(["ldd", b], capture_output=True, text=True)
        for line in r.stdout.splitlines():
            m = re.search(r"=>\s*(\S+)\s*\(0x", line)
            if not m:
                continue
            lib = m.group(1)
            if lib == "not":
                continue
            if any(os.path.realpath(lib).startswith(d) for d in own_dirs):
                continue
            libs.setdefault(lib, b)
        for line in r.stdout.splitlines():
            if "not found" in line:
                libs.setdefault("NOT FOUND: " + line.split("=>")[0].strip(), b)
    return libs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("repo")
    ap.add_argument("devel")
    ap.add_argument("--build", default="")
    ap.add_argument("--junit", default="")
    ap.add_argument("--list", action="append", default=[])
    args = ap.parse_args()
    repo = os.path.realpath(args.repo)
    devel = os.path.realpath(args.devel)
    build = os.path.realpath(args.build) if args.build else os.path.join(repo, "build")
    list_files = [os.path.join(repo, "scripts/debian_packages.txt")] + args.list
    listed = read_package_list(list_files)
    pkgs = installed_packages()
    allowed = closure(listed, pkgs)
    not_installed = [p for p in listed if p not in pkgs]
    own = [repo + "/", devel + "/", build + "/"]

    failures = {"packages": [], "python_modules": [], "commands": [], "shared_libraries": []}
    counts = {}
    for p in not_installed:
        failures["packages"].append("listed package '%s' is not installed (run scripts/install_deps.sh)" % p)
    counts["packages"] = len(listed)

    def check(kind, name, path, used_by):
        if path is None:
            failures[kind].append("%s '%s' (used by %s) is not available on this machine" % (kind[:-1], name, used_by))
            return
        if any(os.path.realpath(path).startswith(d) for d in own):
            return
        pkg = owner(path)
        if pkg is None:
            failures[kind].append("%s '%s' (used by %s) resolves to '%s', which no Debian package owns"
                                  % (kind[:-1], name, used_by, path))
        elif pkg not in allowed:
            failures[kind].append("%s '%s' (used by %s) comes from Debian package '%s' (%s), which %s does not "
                                  "list, nor any package it depends on" % (kind[:-1], name, used_by, pkg, path,
                                                                           "scripts/debian_packages.txt"))

    # package.xml declares the rosdep key of every listed package.
    import xml.etree.ElementTree as ET
    declared = {e.text.strip() for e in ET.parse(os.path.join(repo, "package.xml")).getroot()
                if e.tag.endswith("depend") and e.text}
    failures["rosdep_keys"] = []
    for p in read_package_list([os.path.join(repo, "scripts/debian_packages.txt")]):
        if p not in ROSDEP_KEYS:
            failures["rosdep_keys"].append("listed package '%s' has no rosdep key in scripts/check_deps.py's ROSDEP_KEYS "
                                           "(add it, and its key to package.xml)" % p)
        elif ROSDEP_KEYS[p] and ROSDEP_KEYS[p] not in declared:
            failures["rosdep_keys"].append("package.xml does not declare rosdep key '%s' (Debian package '%s')"
                                           % (ROSDEP_KEYS[p], p))
    counts["rosdep_keys"] = len(ROSDEP_KEYS)

    imports = python_imports(repo)
    files = module_files(imports.keys(), devel)
    counts["python_modules"] = len(imports)
    for m, used_by in sorted(imports.items()):
        f = files.get(m)
        if f == "":
            continue  # built into the interpreter
        check("python_modules", m, f, used_by)

    commands = ros_commands_used(repo)
    counts["commands"] = len(commands)
    for c, used_by in sorted(commands.items()):
        check("commands", c, shutil.which(c, path="/usr/bin:/bin"), used_by)

    libs = linked_libraries(elf_files(devel, build), own)
    counts["shared_libraries"] = len(libs)
    for lib, used_by in sorted(libs.items()):
        if lib.startswith("NOT FOUND: "):
            failures["shared_libraries"].append("library '%s' (linked by %s) is not found"
                                                % (lib[11:], os.path.relpath(used_by, repo)))
            continue
        check("shared_libraries", os.path.basename(lib), lib, os.path.relpath(used_by, repo))

    total_failures = sum(len(v) for v in failures.values())
    for kind, items in failures.items():
        for item in items:
            print("check_deps: FAILED: " + item)
    print("check_deps: %d listed packages (%d with dependencies), %d python modules, %d ROS commands, %d shared "
          "libraries checked: %s" % (counts["packages"], len(allowed), counts["python_modules"], counts["commands"],
                                     counts["shared_libraries"],
                                     "all from listed packages" if not total_failures else
                                     "%d problem(s)" % total_failures))
    if args.junit:
        os.makedirs(os.path.dirname(args.junit), exist_ok=True)
        with open(args.junit, "w") as f:
            f.write('<?xml version="1.0" encoding="utf-8"?>\n<testsuite name="check_deps" tests="%d" failures="%d">\n'
                    % (len(failures), sum(1 for v in failures.values() if v)))
            for kind, items in failures.items():
                f.write('  <testcase classname="check_deps" name="%s">' % kind)
                if items:
                    f.write('<failure message="%s">%s</failure>' % (escape(items[0], {'"': "&quot;"}),
                                                                   escape("\n".join(items))))
                f.write("</testcase>\n")
            f.write("</testsuite>\n")
    return 1 if total_failures else 0


if __name__ == "__main__":
    sys.exit(main())
