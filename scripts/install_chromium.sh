#!/usr/bin/env bash
# Install headless Chromium and its WebDriver (Debian packages `chromium`, `chromium-driver`,
# giving /usr/bin/chromium and /usr/bin/chromedriver) for tests/test_browser.py, when absent.
#
#   scripts/install_chromium.sh            # install if missing; warn (exit 0) if impossible
#   scripts/install_chromium.sh --strict   # same, but exit 1 when they cannot be installed
#
# Without them tests/test_browser.py is skipped with the reason; nothing else needs them.
set -euo pipefail

strict=0
[ "${1:-}" = "--strict" ] && strict=1

give_up() {
    echo "install_chromium.sh: $1; tests/test_browser.py will be skipped" >&2
    exit "$strict"
}

if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then
    echo "install_chromium.sh: found $(command -v chromium) and $(command -v chromedriver)"
    exit 0
fi
command -v apt-get >/dev/null 2>&1 || give_up "no apt-get on this system; install chromium and chromedriver yourself"

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        SUDO="sudo -n"
    else
        give_up "not root and no password-less sudo, cannot apt-get install chromium chromium-driver"
    fi
fi

export DEBIAN_FRONTEND=noninteractive
# Another apt-get (a second checkout's make test, say) may hold dpkg's lock: wait for it to be released.
LOCK_WAIT=(-o DPkg::Lock::Timeout=600)
echo "install_chromium.sh: apt-get install chromium chromium-driver"
$SUDO apt-get "${LOCK_WAIT[@]}" update -qq || give_up "apt-get update failed"
$SUDO apt-get "${LOCK_WAIT[@]}" install -y -qq chromium chromium-driver >/dev/null \
    || give_up "apt-get install chromium chromium-driver failed"
command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1 \
    || give_up "chromium or chromedriver still missing after apt-get install"
echo "install_chromium.sh: installed $(chromium --version 2>/dev/null | head -n 1)"
