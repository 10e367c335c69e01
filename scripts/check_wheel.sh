#!/usr/bin/env bash
# Build the wheel, install it into a fresh venv outside the repo and run the CLI from an empty
# directory, as a user of the package would: the shipped model and configs must be inside the wheel,
# neither the build nor a clean run may print a deprecation warning or an "error:" line, and the
# installed venv (CPU torch + the core dependencies) must stay <= 1.5 GB.
# Usage: bash scripts/check_wheel.sh   (needs python3 with venv; about 2 minutes)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
log="$work/log"

fail() { echo "check_wheel: $*" >&2; exit 1; }
clean() {  # fail if a log holds a warning or error line (the user would read it in a good run)
  if grep -Ein "deprecat|warning|error" "$1"; then fail "$2 printed the lines above"; fi
}

"$PYTHON" -m venv "$work/venv"
venv="$work/venv/bin"
"$venv/python" -m pip install --quiet "torch==2.13.0"  # the local CPU wheel (see scripts/setup.sh)
# Build from a copy of the tracked files: a stale build/ or stray file in the work tree must not reach the wheel.
mkdir "$work/src" && git ls-files -z | xargs -0 cp -P --parents -t "$work/src"  # -P: the highway_lc/configs symlink as a symlink
# ...and the portable kernels the tree built (`highway-lc compile --portable`, which scripts/setup.sh runs): the wheel ships them.
kernels=highway_lc/backends/batched/kernels
[ -d "$kernels" ] || fail "no portable kernels in $kernels: run highway-lc compile --portable (scripts/setup.sh does)"
cp -r --parents "$kernels" "$work/src"
"$venv/python" -m pip wheel --no-deps --verbose --wheel-dir "$work/dist" "$work/src" > "$log" 2>&1 || { cat "$log"; fail "wheel build failed"; }
grep -i "SetuptoolsDeprecationWarning" "$log" && fail "the wheel build warns (above)"
wheel=$(ls "$work"/dist/highway_lc-*.whl)
"$venv/python" - "$wheel" <<'PY'
import sys, zipfile
names = set(zipfile.ZipFile(sys.argv[1]).namelist())
need = [n for n in names if n.endswith("/manifest.json") and "/kernels/" in n][:1] or ["highway_lc/backends/batched/kernels/<key>/manifest.json"]
need += ["highway_lc/py.typed", "highway_lc/policies/models/safe_ppo.zip", "highway_lc/configs/ppo_paper.yaml", "highway_lc/configs/dense.yaml"]
missing = [n for n in need if n not in names]
if missing or not any(n.endswith("licenses/LICENSE") for n in names):
    sys.exit(f"check_wheel: the wheel lacks {missing or 'LICENSE'}")
PY
"$venv/python" -m pip install --quiet "$wheel"
# The core install (CPU torch, no extra) stays small: at most 1.5 GB on disk.
size_mb=$(du -sm "$work/venv" | cut -f1)
[ "$size_mb" -le 1536 ] || fail "the core install takes ${size_mb} MB (> 1536 MB): a dependency belongs in an extra"
echo "check_wheel: core install ${size_mb} MB"

mkdir "$work/user" && cd "$work/user"
# A headless user: none of SDL's or the desktop's variables (CI's own SDL_AUDIODRIVER included).
run() { env -u SDL_VIDEODRIVER -u SDL_AUDIODRIVER -u DISPLAY -u WAYLAND_DISPLAY -u XDG_RUNTIME_DIR "$venv/highway-lc" "$@"; }
run evaluate --policy pretrained --shield --episodes 2 --json out.json > table.txt 2> stderr.txt || { cat stderr.txt; fail "evaluate failed"; }
clean stderr.txt "highway-lc evaluate"
# A first batched run in an empty kernel cache installs the shipped kernels: nothing compiles (no announcement).
NUMBA_CACHE_DIR="$work/numba" run evaluate --backend batched --policy pretrained --shield --episodes 2 --no-progress > batched.txt 2> stderr.txt \
  || { cat stderr.txt; fail "evaluate --backend batched failed"; }
clean stderr.txt "highway-lc evaluate --backend batched"
if grep -i "compiling" stderr.txt; then fail "a first batched run compiled the kernels: the wheel's portable kernels were not used"; fi
ls "$work"/numba/highway-lc-*/warm-serial-shield > /dev/null || fail "the shipped kernels were not installed into the empty cache"
# (the markers come with the install, so also count Numba's files: a kernel compiled here would add its own)
shipped_nbc=$(find "$work/venv" -path "*/batched/kernels/*" -name "*.nbc" | wc -l)
cached_nbc=$(find "$work"/numba -name "*.nbc" | wc -l)
[ "$cached_nbc" -eq "$shipped_nbc" ] || fail "the first batched run compiled kernels: $cached_nbc cached files, $shipped_nbc shipped"
# Training with its defaults (the batched backend, the compiled PPO update: one rollout, one update) in the core
# install, which has no SciPy: the compiled update once needed it (Numba's np.dot) and fell back to SB3's.
if "$venv/python" -c "import scipy" 2> /dev/null; then fail "the core install has SciPy: a dependency pulled it in"; fi
run train --out trained --timesteps 4096 --no-progress > train.txt 2> stderr.txt || { cat stderr.txt; fail "train failed"; }
clean stderr.txt "highway-lc train"
run render --policy pretrained --shield --config configs/dense.yaml --out episode.gif --max-seconds 3 > render.json 2> stderr.txt \
  || { cat stderr.txt; fail "render failed"; }
clean stderr.txt "highway-lc render"
"$venv/python" - <<'PY'
import json
import imageio.v3 as iio
evaluation, render = json.load(open("out.json")), json.load(open("render.json"))
frames = iio.imread("episode.gif")
# (the GIF writer may merge identical consecutive frames, e.g. the held last one)
assert 1 < len(frames) <= render["frames"] and frames.mean() > 10, f"the GIF is empty or black: {len(frames)} frames, mean {frames.mean():.1f}"
print(f"check_wheel: ok (evaluate: success rate {evaluation['success_rate']:.2f}; render: {render['frames']} frames)")
PY
