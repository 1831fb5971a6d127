#!/usr/bin/env bash
# Installs the Mitsuba 3 reference toolchain (bench/mitsuba/).
#   scalar_rgb needs only the pip packages; llvm_ad_rgb (used by default, much faster) also needs
#   an LLVM shared library, which Dr.Jit loads at run time.
# Usage: bash bench/mitsuba/setup.sh            (SKIP_APT=1 to skip the apt-get part)
set -euo pipefail
PY=${PYTHON:-python3}

"$PY" -m pip install --quiet mitsuba==3.9.1 numpy

if [ "${SKIP_APT:-0}" != 1 ] && command -v apt-get >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
  # Debian 12 (bookworm) has libllvm19 in main; Dr.Jit 1.5 also works with the LLVM 14/15 there.
  if ! ( $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libllvm19 ); then
    echo "setup.sh: could not install libllvm19; llvm_ad_rgb may fall back to scalar_rgb" >&2
  fi
fi

# Dr.Jit searches libLLVM.so and /usr/lib/{x86_64-linux-gnu,aarch64-linux-gnu}/libLLVM*.so.*
# itself; DRJIT_LIBLLVM_PATH is only needed for a library elsewhere.
LIB=$(ls /usr/lib/x86_64-linux-gnu/libLLVM.so.19* /usr/lib/x86_64-linux-gnu/libLLVM-19.so \
          /usr/lib/aarch64-linux-gnu/libLLVM.so.19* 2>/dev/null | head -n1 || true)
echo "setup.sh: libLLVM 19: ${LIB:-not found} (set DRJIT_LIBLLVM_PATH=<path> if Dr.Jit misses it)"

"$PY" - <<'PYEOF'
import mitsuba as mi
print("mitsuba", mi.__version__)
try:
    mi.set_variant("llvm_ad_rgb")
    import drjit as dr
    x = dr.llvm.Float(1.0, 2.0) * 2.0
    dr.eval(x)
    libs = sorted({l.split()[-1] for l in open("/proc/self/maps") if "libLLVM" in l})
    print("llvm_ad_rgb OK, LLVM loaded from:", ", ".join(libs) or "?")
except Exception as e:  # noqa: BLE001
    print("llvm_ad_rgb unusable (%s); the scripts fall back to scalar_rgb" % e)
PYEOF
