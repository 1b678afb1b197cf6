# Sourced by scripts/test: the Debian packages the tests drive for real, installed once when missing:
# chromium (mjquad report's page, opened headless) and xvfb (mjquad view's window on a private X server).
need=()
command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || need+=(chromium)
command -v Xvfb >/dev/null 2>&1 || need+=(xvfb)
if [ "${#need[@]}" -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  echo "mjquad: installing ${need[*]} (apt-get; log: /tmp/mjquad-apt.log)" >&2
  if ! { $sudo apt-get update -q && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q "${need[@]}"; } \
      >/tmp/mjquad-apt.log 2>&1; then
    tail -n 20 /tmp/mjquad-apt.log >&2
    echo "mjquad: could not install ${need[*]}; the report and view tests need them" >&2
    exit 1
  fi
fi
