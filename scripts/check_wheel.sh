#!/usr/bin/env bash
# Does the package stand on its own? Builds the wheel from this checkout, fails on any packaging
# warning in the build output, installs the wheel in a fresh virtual environment (dependencies
# from the package index, as pip is configured here), then runs the marina job from / so
# nothing in the checkout can be found. Prints one PASS/FAIL line last; exit 0 only on PASS.
#
#   bash scripts/check_wheel.sh          # PYTHON=python3.x to choose the interpreter
set -uo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PYTHON:-python3}"
start=$SECONDS
tmp="$(mktemp -d "${TMPDIR:-/tmp}/linegraph-wheel.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT

# The checked run: xy_error_mean of `linegraph marina --backend isam2` (docs/MARINA.md), the
# figure of record after a rigid fit over the whole log (metrics.json "fit": "whole trajectory").
EXPECT_XY=1.52
TOL_XY=0.03

fail() {  # fail LOG MESSAGE: show the end of LOG (if any), then the one verdict line
    if [ -n "$1" ] && [ -s "$1" ]; then tail -n 25 "$1"; fi
    echo "check_wheel: FAIL: $2"
    exit 1
}

# Nothing from the caller may point back into the checkout.
unset PYTHONPATH LINEGRAPH_MARINA_DATA PIP_REQUIRE_VIRTUALENV
# With it set, setuptools' build_py prints "warning: byte-compiling is disabled": a note about
# the environment, not the package, which would hide (or fake) a real packaging warning.
unset PYTHONDONTWRITEBYTECODE
export PIP_ROOT_USER_ACTION=ignore

# 1. Build from a copy of the files git knows (tracked, or new and not ignored): a stale build/
#    or *.egg-info in the checkout would otherwise leak into the wheel.
command -v git >/dev/null && git -C "$repo" rev-parse --git-dir >/dev/null 2>&1 \
    || fail "" "$repo is not a git checkout (the copy to build from is the files git knows)"
mkdir -p "$tmp/src" "$tmp/dist"
(cd "$repo" && git ls-files -z --cached --others --exclude-standard \
    | while IFS= read -r -d '' f; do if [ -e "$f" ] || [ -L "$f" ]; then printf '%s\0' "$f"; fi; done \
    | tar --null -T - -cf -) | tar -xf - -C "$tmp/src" || fail "" "could not copy the checkout"

"$PY" -m venv "$tmp/venv" || fail "" "$PY -m venv failed"
vpy="$tmp/venv/bin/python"
"$vpy" -m pip wheel -v --no-deps -w "$tmp/dist" "$tmp/src" >"$tmp/build.log" 2>&1 \
    || fail "$tmp/build.log" "pip wheel failed"
# Any line saying 'warn' counts, except pip's notes on this machine's index set-up (an extra
# index without some project's folder) and network retries: neither is about the package.
grep -i 'warn' "$tmp/build.log" \
    | grep -v -e "WARNING: Location '.*' is ignored: it is neither a file nor a directory" \
              -e "WARNING: Retrying (" >"$tmp/warnings.log"
[ -s "$tmp/warnings.log" ] && fail "$tmp/warnings.log" "the wheel build printed packaging warnings (above)"
wheels=("$tmp"/dist/linegraph-*.whl)
[ "${#wheels[@]}" = 1 ] && [ -f "${wheels[0]}" ] || fail "$tmp/build.log" "expected one linegraph wheel in $tmp/dist"
wheel="${wheels[0]}"

# 2. The wheel holds every file under linegraph/sources/data, and nothing else there.
"$vpy" - "$wheel" "$tmp/src/linegraph/sources/data" <<'EOF' >"$tmp/contents.log" 2>&1 || fail "$tmp/contents.log" "wheel contents"
import pathlib, sys, zipfile
wheel, src = sys.argv[1], pathlib.Path(sys.argv[2])
want = {"linegraph/sources/data/" + p.relative_to(src).as_posix() for p in src.rglob("*") if p.is_file()}
have = {n for n in zipfile.ZipFile(wheel).namelist() if n.startswith("linegraph/sources/data/")}
for name in sorted(want - have):
    print("missing from the wheel:", name)
for name in sorted(have - want):
    print("in the wheel but not in the checkout:", name)
sys.exit(1 if want != have or not want else 0)
EOF

# 3. A fresh environment with the wheel and its dependencies.
"$vpy" -m pip install "$wheel" >"$tmp/install.log" 2>&1 || fail "$tmp/install.log" "pip install of the wheel failed"

# 4. From /, the installed package alone: its own data, the console script, the marina job.
cd / || fail "" "cannot cd /"
"$vpy" - "$tmp/venv" "$tmp/src/linegraph/sources/data/scenarios" <<'EOF' >"$tmp/where.log" 2>&1 || fail "$tmp/where.log" "installed package"
import pathlib, sys
import linegraph
from linegraph.sources.datasets import default_bundle_dir
from linegraph.sources.sim.world import available_maps
venv, scen = pathlib.Path(sys.argv[1]).resolve(), pathlib.Path(sys.argv[2])
pkg = pathlib.Path(linegraph.__file__).resolve().parent
assert venv in pkg.parents, f"linegraph imported from {pkg}, not from the fresh venv"
assert pkg in default_bundle_dir().resolve().parents, f"marina data at {default_bundle_dir()}"
assert available_maps() == sorted(p.stem for p in scen.glob("*.json")), available_maps()
EOF
out="$tmp/marina"
"$tmp/venv/bin/linegraph" marina --backend isam2 --out "$out" --no-plot --quiet >"$tmp/run.log" 2>&1 \
    || fail "$tmp/run.log" "linegraph marina failed"
for f in trajectory.tum trajectory_aligned.tum ground_truth.tum metrics.json; do
    [ -s "$out/$f" ] || fail "$tmp/run.log" "linegraph marina wrote no $f"
done
xy="$("$vpy" -c 'import json, sys; m = json.load(open(sys.argv[1])); assert m["fit"] == "whole trajectory", m["fit"]
print(m["xy_error_mean"])' "$out/metrics.json")" \
    || fail "" "no xy_error_mean after the whole-trajectory fit in metrics.json"
"$vpy" -c 'import sys; x, e, t = map(float, sys.argv[1:]); sys.exit(abs(x - e) > t)' "$xy" "$EXPECT_XY" "$TOL_XY" \
    || fail "" "xy_error_mean $xy m is not within $TOL_XY m of $EXPECT_XY m"
size="$(du -k "$wheel" | cut -f1)"
echo "check_wheel: PASS: $(basename "$wheel") (${size} kB) installs in a fresh venv; marina isam2 from /:" \
     "xy_error_mean $(printf '%.3f' "$xy") m (want $EXPECT_XY +- $TOL_XY); $((SECONDS - start)) s"
