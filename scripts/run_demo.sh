#!/usr/bin/env bash
# The main job of `make demo`.
set -euo pipefail
build_dir=${1:-build}
devel_dir=${2:-$build_dir/devel}
"$devel_dir/lib/surgnav/surgnav_example"
