#!/usr/bin/env bash
# stepmirror's one developer entry point. Sets itself up on a fresh Debian machine:
# system packages (Xvfb, Qt's xcb libraries, Mesa EGL), a .venv, the project in editable mode.
#
#   ./dev.sh play [ARGS...]   open the player on the bundled sample (headless render if no display)
#   ./dev.sh test [ARGS...]   import contracts, ruff, mypy and the whole pytest suite (under Xvfb)
#   ./dev.sh setup            only set up
#   ./dev.sh extract          rebuild packages/'s sample from assets/ with the extractor
#   ./dev.sh bench            run every benchmark in benchmarks/
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$(pwd)
VENV="$ROOT/.venv"
PY="$VENV/bin/python"

APT_PACKAGES=(xvfb xauth libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libglx-mesa0
  libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0 libxcb-render-util0 libxcb-shape0
  libxcb-xinerama0 libxcb-xkb1 libxkbcommon-x11-0 libxcb-cursor0 libfontconfig1 libdbus-1-3)

say() { printf '\033[1m[stepmirror]\033[0m %s\n' "$*" >&2; }

setup_system() {
  local missing=()
  for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null; then sudo="sudo"; else
      say "missing system packages (${missing[*]}) and no root: GUI tests will be skipped"; return 0
    fi
  fi
  say "installing system packages: ${missing[*]}"
  $sudo apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
}

setup_python() {
  if [ ! -x "$PY" ]; then
    say "creating .venv"
    python3 -m venv "$VENV"
  fi
  # Reinstall only when the dependency list or the pinned versions changed since the last
  # install. constraints.txt pins every package to the versions the suite last passed with:
  # the registry moves on between runs (OpenCV 4.13 changed the hand segmentation's recall,
  # manifold3d 4 and trimesh 5 their APIs), and CI must test what was tested here.
  local stamp="$VENV/.stepmirror-deps" want
  want=$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    say "installing Python dependencies into .venv"
    "$PY" -m pip install -q --upgrade pip 2>&1 | grep -v "is ignored" || true
    "$PY" -m pip install -q -c constraints.txt -e ".[dev]" 2>&1 | grep -vE "is ignored|^\s*!!|WheelFile|with strategy" || true
    "$PY" -c "import player, extractor, devices, moderngl, PySide6, trimesh, cv2, mcap" \
      || { say "Python dependencies failed to install"; exit 1; }
    echo "$want" > "$stamp"
  fi
}

setup() { setup_system; setup_python; }

with_display() {
  # Run "$@" with an X server: the real one if there is one, else a private Xvfb.
  if [ -n "${DISPLAY:-}" ]; then "$@"; return; fi
  if command -v xvfb-run >/dev/null; then
    xvfb-run -a -s "-screen 0 1920x1080x24 -nolisten tcp" "$@"
  else
    "$@"
  fi
}

cmd=${1:-play}; shift || true
case "$cmd" in
  setup) setup ;;
  play)
    setup
    if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
      mkdir -p out
      say "no display here: rendering the sample headless instead (stepmirror play --screenshot out/sample.png --step 1)"
      exec "$VENV/bin/stepmirror" play --screenshot out/sample.png --step 1 --size 1920x1080 "$@"
    fi
    exec "$VENV/bin/stepmirror" play "$@" ;;
  test)
    setup
    say "import contracts"; "$VENV/bin/lint-imports" --no-cache
    say "ruff"; "$VENV/bin/ruff" check .
    say "mypy"; "$VENV/bin/mypy"
    say "pytest"
    with_display "$PY" -m pytest -n 2 "$@" ;;
  extract) setup; exec "$PY" -m extractor.sample "$@" ;;
  bench)
    setup
    for b in benchmarks/*.py; do say "$b"; with_display "$PY" "$b"; done ;;
  *) sed -n '2,11p' "$0"; exit 2 ;;
esac
