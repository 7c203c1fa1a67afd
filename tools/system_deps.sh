#!/usr/bin/env bash
# Debian packages skillblend needs beyond the base image: EGL + Mesa for MuJoCo's offscreen
# rendering (report frames and animations), and Xvfb, a virtual X display, on which the live
# viewer's test opens MuJoCo's interactive (GLFW) viewer. Installs them when missing and running
# as root; otherwise says what is missing (rendering is optional: the report then says frames were
# skipped; the viewer test skips without Xvfb).
set -u
need=()
for pkg in libegl1 libgl1-mesa-dri xvfb; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "system_deps: installing ${need[*]}"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null \
    || echo "system_deps: could not install ${need[*]}; offscreen rendering or the viewer test will be skipped" >&2
else
  echo "system_deps: missing ${need[*]} (not root): offscreen rendering or the viewer test will be skipped" >&2
fi
exit 0
