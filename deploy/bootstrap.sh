#!/usr/bin/env bash
# Installs what the build and the tests need on a fresh Debian machine that has only Rust
# and Python: libclang (bindgen for the qhull crate), Debian's chromium (the status page
# test), socat (the serial-link flights) and a Python virtual environment with the pinned
# pymavlink for sitl/ and MAVProxy (the router flight). Safe to run again: it only does what
# is missing.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

# bindgen loads libclang.so (or libclang-N.so); libclang-cpp.so, which some images carry alone,
# is a different library and does not count.
have_libclang() {
  ldconfig -p 2>/dev/null | grep -Eq '[[:space:]]libclang(-[0-9.]+)?\.so' && return 0
  compgen -G '/usr/lib/llvm-*/lib/libclang.so*' >/dev/null && return 0
  compgen -G '/usr/lib/x86_64-linux-gnu/libclang-[0-9]*.so*' >/dev/null && return 0
  [ -n "${LIBCLANG_PATH:-}" ] && compgen -G "${LIBCLANG_PATH}/libclang*.so*" >/dev/null
}

# Installs Debian package $1 when run as root on a Debian machine (saying why: $2) and
# returns 0; otherwise returns 1 and the caller says what to do.
apt_install() {
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "bootstrap: installing $1 ($2)" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$1" >/dev/null
  else
    return 1
  fi
}

if ! have_libclang; then
  if ! apt_install libclang-dev "needed by the qhull crate's bindgen"; then
    echo "bootstrap: libclang is missing; run: sudo apt-get install -y libclang-dev" >&2
    exit 1
  fi
fi

# Debian's headless Chromium, for the status-page test (tests/service_e2e.rs); without it
# that check is skipped with a message, everything else runs.
if [ ! -x /usr/bin/chromium ]; then
  if ! apt_install chromium "the status page test opens the page headless"; then
    echo "bootstrap: chromium is missing, the status page test will be skipped; to run it: sudo apt-get install -y chromium" >&2
  fi
fi

# socat, for the flights over serial links (tests/e2e_links.rs: a pty pair per aircraft, as
# a telemetry radio's port would be); without it that test is skipped with a message.
if ! command -v socat >/dev/null; then
  if ! apt_install socat "the serial-link flight test makes pty pairs with it"; then
    echo "bootstrap: socat is missing, the serial-link flight test will be skipped; to run it: sudo apt-get install -y socat" >&2
  fi
fi

if [ -f "$here/sitl/requirements.txt" ]; then
  venv="$here/sitl/.venv"
  stamp="$venv/.requirements.sha"
  want="$(cat "$here/sitl/requirements.txt" "$here/sitl/requirements-router.txt" "$here/sitl/requirements-api.txt" | sha256sum | cut -d' ' -f1)"
  if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    if ! python3 -m venv "$venv" 2>/dev/null; then
      if apt_install python3-venv "the stubs' virtual environment"; then
        python3 -m venv "$venv"
      else
        echo "bootstrap: python3 venv is missing; run: sudo apt-get install -y python3-venv" >&2
        exit 1
      fi
    fi
    "$venv/bin/pip" install -q --disable-pip-version-check -r "$here/sitl/requirements.txt"
    "$venv/bin/pip" install -q --disable-pip-version-check --no-deps -r "$here/sitl/requirements-router.txt"
    "$venv/bin/pip" install -q --disable-pip-version-check -r "$here/sitl/requirements-api.txt"
    echo "$want" > "$stamp"
  fi
fi
