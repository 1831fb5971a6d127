#!/usr/bin/env bash
# Runs every test of the project: Rust unit, integration and doc tests of the workspace, then
# the Python package's tests (scripts/test_python.sh: wheel built into a fresh venv).
# Installs what it needs (Rust from rustup if cargo is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v cargo >/dev/null 2>&1; then
  curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal
  # shellcheck disable=SC1091
  source "$HOME/.cargo/env"
fi
# The Khronos glTF validator checks every .glb the tests write (skipped if npm is missing).
if command -v npm >/dev/null 2>&1 && [ ! -d tools/gltf-validator/node_modules ]; then
  npm ci --prefix tools/gltf-validator --no-audit --no-fund || echo "warning: gltf-validator not installed; glb validation skipped"
fi
cargo test --workspace --doc
cargo test --workspace --all-targets
bash scripts/test_python.sh
