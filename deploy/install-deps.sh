#!/usr/bin/env bash
# Installs granpack's build and test dependencies from Debian 12 packages.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends \
  g++ cmake make pkg-config ca-certificates \
  libeigen3-dev libsqlite3-dev sqlite3 nlohmann-json3-dev \
  libcpp-httplib-dev libssl-dev zlib1g-dev libbrotli-dev \
  libspdlog-dev libfmt-dev libgtest-dev libgmock-dev libbenchmark-dev \
  curl python3 time >/dev/null
