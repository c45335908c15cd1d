#!/usr/bin/env bash
# Create .venv (when missing) and install the project with everything it needs.
# Called by `make setup`; the Makefile has already exported the variables of hermetic.env.
set -euo pipefail
UV_VERSION=0.13.15
cd "$(dirname "$0")/.."
repo=$(pwd)

# open3d-cpu needs the Debian library libusb-1.0 at import time.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "Installing the Debian library libusb-1.0-0 (needed by open3d)"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
    else
        echo "open3d needs libusb-1.0: run 'sudo apt-get install libusb-1.0-0' and retry" >&2
        exit 1
    fi
fi

# The tests load the pipeline's report, the MLflow UI and the Prefect UI in a headless Chromium
# (Debian's build: a browser download of playwright's own cannot be had everywhere).
if ! command -v chromium >/dev/null; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "Installing the Debian package chromium (the tests render pages in it)"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    else
        echo "The tests need a headless Chromium: run 'sudo apt-get install chromium'" >&2
    fi
fi

python=${PYTHON:-python3.11}
command -v "$python" >/dev/null || python=python3
if [ ! -x .venv/bin/python ]; then
    "$python" -m venv .venv
fi
# uv installs the ~250 packages in about a minute, .pyc files included, where pip takes about
# five; pip is the fallback where uv cannot be had. uv reads no pip.conf, so pip's local wheel
# folders are handed to it, and it writes no .pyc files unless told (pip does): without them
# every process compiles torch and mlflow from source where PYTHONDONTWRITEBYTECODE is set,
# about 10 s a stage.
# torch==2.13.0 is pinned in pyproject.toml: on this machine its CPU wheel lies in /opt/wheels.
# tools/constraints.txt pins every other package to the version the pipeline's outputs came from.
if .venv/bin/python -m pip install -qq "uv==$UV_VERSION"; then   # -qq: errors only
    links=()
    for folder in ${PIP_FIND_LINKS:-} $(.venv/bin/python -m pip config get global.find-links 2>/dev/null); do
        [ -d "$folder" ] && links+=(--find-links "$folder")
    done
    .venv/bin/python -m uv pip install --quiet --compile-bytecode --python .venv/bin/python \
        "${links[@]}" -c tools/constraints.txt -e ".[dev]"
else
    echo "uv $UV_VERSION is not available: installing with pip (a few minutes)" >&2
    .venv/bin/python -m pip install --quiet -c tools/constraints.txt -e ".[dev]"
fi

# `source .venv/bin/activate` also brings the hermetic environment (a block kept at its end).
marker="# pasture hermetic environment"
sed -i "/^$marker\$/,\$d" .venv/bin/activate
{ echo "$marker"; .venv/bin/python -c "import sys; from adapters.environment import shell_exports; sys.stdout.write(shell_exports())"; } >> .venv/bin/activate

# DVC's site cache (otherwise /var/tmp/dvc) for plain `dvc` calls made outside make.
.venv/bin/dvc config --local core.site_cache_dir "$repo/.state/dvc-site-cache"
mkdir -p .state/tmp mlruns
echo "Environment ready: $(.venv/bin/python --version), $(.venv/bin/dvc --version | head -1) (dvc)"
