#!/usr/bin/env bash
# Make sure ArgyllCMS's `colprof` exists: the gonio BRDF rig's ICC path (thesis §3.2, §5.4) builds
# its camera input profile and the printer profile of the soft proof with it. Installs the Debian
# package `argyll` with apt when run as root on Debian. Without it the engine still works: the
# float characterisation path (colour_chart.py) is unaffected, and the ICC path raises BadInput
# naming `argyll` and this install command.
set -u
if command -v colprof >/dev/null 2>&1; then
  echo "ArgyllCMS found: $(command -v colprof)"
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "no colprof: installing the Debian package argyll with apt-get"
  apt-get update -qq || true
  if DEBIAN_FRONTEND=noninteractive apt-get install -y -qq argyll >/dev/null && \
     command -v colprof >/dev/null 2>&1; then
    echo "installed argyll: $(command -v colprof)"
    exit 0
  fi
  echo "warning: could not install argyll (ArgyllCMS); the ICC path of the gonio BRDF rig is" \
       "unavailable (the float characterisation still works)" >&2
  exit 0
fi
echo "warning: no colprof (ArgyllCMS) and not root on Debian: the ICC path of the gonio BRDF" \
     "rig is unavailable; install it with 'sudo apt-get install argyll' (the float path works)" >&2
exit 0
