#!/usr/bin/env bash
# Build the API reference from the docstrings: docs/api -> docs/api/_build/html/index.html.
# Installs the docs extra into .venv the way scripts/setup.sh installs the test extra, then runs
# Sphinx with warnings as errors (-W) and every cross-reference checked (-n, nitpicky): any
# warning (a reST slip in a docstring, a reference to nothing) exits non-zero, after all of them
# are listed (--keep-going).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh docs
out=docs/api/_build
rm -rf "$out"
start=$(date +%s)
.venv/bin/python -m sphinx -b html -W -n --keep-going -q -d "$out/doctrees" docs/api "$out/html"
echo "API reference built in $(( $(date +%s) - start )) s: $out/html/index.html"
