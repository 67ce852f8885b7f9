#!/usr/bin/env bash
# Sets up the peer benchmark (tools/scripts/bench_mitsuba.py): Mitsuba 3 on the CPU (its llvm_ad_rgb
# variant) and Intel Open Image Denoise, in a Python venv at .venv-peer (git-ignored). The benchmark is
# not a dependency of the renderer: nothing in the build or the tests needs it.
# Idempotent: libllvm19 is installed only when missing, the venv is reused, pip skips what is there.
# Usage: tools/scripts/setup_peer_bench.sh        then: .venv-peer/bin/python tools/scripts/bench_mitsuba.py ...
set -euo pipefail
cd "$(dirname "$0")/../.."

# Dr.Jit's LLVM backend needs an LLVM >= 16 (shared/PLATFORM.md); Debian 12's default is 14.
if ! dpkg-query -W -f='${Status}' libllvm19 2>/dev/null | grep -q "install ok installed"; then
  echo "setup_peer_bench: installing libllvm19"
  sudo_cmd=""
  if [ "$(id -u)" != 0 ]; then sudo_cmd="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo_cmd apt-get update -qq
  $sudo_cmd apt-get install -y -qq --no-install-recommends libllvm19
else
  echo "setup_peer_bench: libllvm19 already installed"
fi
if [ ! -e /usr/lib/x86_64-linux-gnu/libLLVM-19.so ] && [ ! -e /usr/lib/x86_64-linux-gnu/libLLVM-19.so.1 ]; then
  echo "setup_peer_bench: libllvm19 is installed but /usr/lib/x86_64-linux-gnu/libLLVM-19.so(.1) is missing" >&2
  exit 1
fi

venv=.venv-peer
if [ ! -x "$venv/bin/python" ]; then
  echo "setup_peer_bench: creating $venv"
  python3 -m venv "$venv"
fi
# Pinned: the versions the measurements in docs/measurements/mitsuba-* were taken with.
"$venv/bin/python" -m pip install -q --disable-pip-version-check \
  mitsuba==3.9.1 drjit==1.5.0 pyoidn==2.5.1.0 numpy==2.4.6 cffi==2.1.1 pycparser==3.12
"$venv/bin/python" - <<'EOF'
import os
os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
from importlib.metadata import version
import mitsuba as mi, drjit as dr, numpy, pyoidn
mi.set_variant("llvm_ad_rgb")
print(f"setup_peer_bench: ok: mitsuba {mi.__version__}, drjit {dr.__version__}, numpy {numpy.__version__}, "
      f"pyoidn {version('pyoidn')}, variant {mi.variant()}, {dr.thread_count()} threads")
EOF
