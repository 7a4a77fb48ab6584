#!/usr/bin/env bash
# Every test: installs what the firmware tests need when it is missing (the
# Cortex-M4F target, QEMU), then runs the workspace's tests, the QEMU ones
# among them, and the examples.
set -euo pipefail
cd "$(dirname "$0")/.."
rustup target add thumbv7em-none-eabihf >/dev/null
if ! command -v qemu-system-arm >/dev/null; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends qemu-system-arm >/dev/null
fi
cargo test --workspace
# The examples run as a user would run them (scripts/examples.sh).
scripts/examples.sh
