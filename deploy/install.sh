#!/bin/sh
# Install the forcegrasp server into a virtualenv: the install step of deploy/Dockerfile, and what
# tests/test_deploy_install.py runs in a clean virtualenv (the Docker engine does not run on every
# machine that builds this project, so the image's steps are tested outside Docker).
#
# usage: deploy/install.sh VENV [SRC]
#   VENV  virtualenv to create (or reuse) and install into
#   SRC   the forcegrasp source tree (default: the folder above this script)
# environment:
#   PYTHON          interpreter that creates the venv (default python3)
#   VENV_ARGS       extra `python -m venv` arguments (e.g. --system-site-packages)
#   TORCH_SPEC      the torch requirement (default torch==2.13.0: the CPU wheel)
#   TORCH_PIP_ARGS  extra pip arguments of the torch step only (e.g. --index-url of torch's CPU
#                   wheels, or --find-links DIR with the wheel in DIR)
#   PIP_ARGS        extra pip arguments of both steps (e.g. --no-cache-dir, a PyPI mirror)
#   EXTRAS          extras to install (default server)
set -eu
VENV=${1:?usage: install.sh VENV [SRC]}
SRC=${2:-$(cd "$(dirname "$0")/.." && pwd)}
PYTHON=${PYTHON:-python3}
TORCH_SPEC=${TORCH_SPEC:-torch==2.13.0}
EXTRAS=${EXTRAS:-server}

if [ ! -x "$VENV/bin/python" ]; then
  # shellcheck disable=SC2086
  "$PYTHON" -m venv ${VENV_ARGS:-} "$VENV"
fi
# torch first and alone: it decides which wheel (CPU) the rest is built against.
# shellcheck disable=SC2086
"$VENV/bin/python" -m pip install --disable-pip-version-check -q ${PIP_ARGS:-} ${TORCH_PIP_ARGS:-} \
  "$TORCH_SPEC"
# A regular (non-editable) install: package data (the hand model) must travel inside the wheel.
# shellcheck disable=SC2086
"$VENV/bin/python" -m pip install --disable-pip-version-check -q ${PIP_ARGS:-} "$SRC[$EXTRAS]"

# Smoke test of the installed copy, from outside the source tree.
cd /
CHECK_DIR=$(mktemp -d)
"$VENV/bin/forcegrasp" --version
FORCEGRASP_DATA_DIR="$CHECK_DIR" FORCEGRASP_REDIS_URL="" "$VENV/bin/forcegrasp" serve --check
rm -rf "$CHECK_DIR"
