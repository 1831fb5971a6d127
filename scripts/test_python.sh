#!/usr/bin/env bash
# The Python tests: builds the wheel of crates/radiosity-py with maturin into a fresh virtual
# environment (target/python-venv; maturin, numpy, scipy, pytest and mypy from PyPI), builds
# the CLI (the tests compare with it), runs pytest over python/tests and mypy --strict over the
# package, its stubs and the tests. Run by scripts/test.sh after the Rust tests.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
VENV=target/python-venv
rm -rf "$VENV" target/wheels
"$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --upgrade pip
"$VENV/bin/python" -m pip install --quiet "maturin>=1.9,<2" numpy scipy pytest mypy
"$VENV/bin/maturin" build --release --interpreter "$VENV/bin/python" --out target/wheels
"$VENV/bin/python" -m pip install --quiet --no-deps target/wheels/radiosity-*.whl
cargo build --release -p radiosity-cli
cd python/tests  # import the installed package, not the source folder
RADIOSITY_CLI="$OLDPWD/target/release/radiosity" "../../$VENV/bin/python" -m pytest -q -p no:cacheprovider
cd "$OLDPWD"
"$VENV/bin/python" -m mypy --config-file pyproject.toml
