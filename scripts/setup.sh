#!/usr/bin/env bash
# Prepares zson's Python side, idempotently: a project-local environment holding libtorch (from
# PyPI's torch wheel, for tch) and the real readers the tests check our files with.
# A no-op when the environment already matches scripts/requirements.txt.
#
#   ZSON_VENV   where the environment lives (default: <repo>/.venv)
#   LIBTORCH    a libtorch you already have: then torch is not installed and tch uses yours
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${ZSON_VENV:-$root/.venv}"
req="$root/scripts/requirements.txt"
# habitat-lab, for the tests that load zson's datasets with habitat's own classes: installed
# without its declared dependencies (see the file's header).
habitat_req="$root/scripts/habitat-requirements.txt"
stamp="$venv/.zson-setup"

# libjpeg-turbo for recorded frames: Debian's libturbojpeg0-dev (with SIMD) where this can install
# it. Without it the build compiles the copy turbojpeg-sys bundles (cmake from the environment
# below; no SIMD): the same JPEG bytes, about four times slower to encode.
if ! pkg-config --exists libturbojpeg 2>/dev/null && [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null; then
  echo "setup: installing libturbojpeg0-dev (libjpeg-turbo) with apt-get" >&2
  if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -q libturbojpeg0-dev pkg-config >/dev/null 2>&1; then
    apt-get update -q >/dev/null 2>&1 || true
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q libturbojpeg0-dev pkg-config >/dev/null 2>&1 \
      || echo "setup: apt-get could not install libturbojpeg0-dev; building libjpeg-turbo from source (slower JPEG)" >&2
  fi
fi

want="$(cat "$req" "$habitat_req"; echo "LIBTORCH=${LIBTORCH:-}")"
if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" && -x "$venv/bin/python" ]]; then
  exit 0
fi

python="${PYTHON:-python3}"
command -v "$python" >/dev/null || { echo "setup: $python not found; zson needs python3 (3.10+)" >&2; exit 1; }
echo "setup: preparing the Python environment in $venv (first time only; torch is a large download)" >&2
[[ -x "$venv/bin/python" ]] || "$python" -m venv "$venv"
reqs=("$req")
if [[ -n "${LIBTORCH:-}" ]]; then
  # Keep the user's libtorch: install everything but torch.
  grep -v '^torch==' "$req" > "$venv/requirements-no-torch.txt"
  reqs=("$venv/requirements-no-torch.txt")
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "${reqs[0]}"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps -r "$habitat_req"
printf '%s' "$want" > "$stamp"
echo "setup: done" >&2
