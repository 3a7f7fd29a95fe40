#!/usr/bin/env bash
# Debian libraries for headless MuJoCo rendering with MUJOCO_GL=egl (Mesa's software EGL).
# Installs them only when missing, and only where apt-get can run as root; otherwise says what to install.
set -euo pipefail
pkgs="libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri"
if ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so.0' && ldconfig -p 2>/dev/null | grep -q 'libGL.so.1'; then
    exit 0
fi
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs
else
    echo "warning: headless rendering needs the EGL/GL libraries ($pkgs on Debian); rendering tests will fail" >&2
fi
