#!/usr/bin/env bash
# Installs rendezvous as a systemd service: the binary, the unit, the configuration (kept if
# one is there), a generated bearer token (kept if one is there), then `systemctl enable
# --now`. It installs only what the service runs on (the binary needs nothing but systemd)
# and builds nothing: build first as yourself, then install as root:
#
#   cargo build --release && sudo bash deploy/install.sh
#
# BIN=path/to/rendezvous installs that binary instead of target/release/rendezvous.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ "$(id -u)" != 0 ]; then
  echo "install: run as root (build first as yourself: cargo build --release && sudo bash deploy/install.sh)" >&2
  exit 1
fi
command -v systemctl >/dev/null || { echo "install: systemd (systemctl) is needed" >&2; exit 1; }

bin="${BIN:-$here/target/release/rendezvous}"
if [ ! -x "$bin" ]; then
  echo "install: no binary at $bin: build it first as yourself (cargo build --release, in $here)," >&2
  echo "install: then run sudo bash deploy/install.sh again; or point BIN= at a rendezvous binary" >&2
  exit 1
fi
if [ -z "${BIN:-}" ] && [ -n "$(find "$here/src" "$here/Cargo.toml" "$here/Cargo.lock" -newer "$bin" -print -quit 2>/dev/null)" ]; then
  echo "install: warning: $bin is older than the sources; rebuild (cargo build --release) to install the current code" >&2
fi
"$bin" --version >/dev/null || { echo "install: $bin does not run on this machine" >&2; exit 1; }

install -m 0755 "$bin" /usr/local/bin/rendezvous
install -d -m 0755 /usr/local/share/doc/rendezvous
install -m 0644 "$here/README.md" /usr/local/share/doc/rendezvous/README.md
install -d -m 0755 /etc/rendezvous
if [ ! -f /etc/rendezvous/config.toml ]; then
  install -m 0644 "$here/deploy/config.toml" /etc/rendezvous/config.toml
  echo "install: wrote /etc/rendezvous/config.toml (edit [[link]] for your radios)"
fi
if [ ! -s /etc/rendezvous/token ]; then
  (umask 077; head -c 32 /dev/urandom | od -An -tx1 | tr -d ' \n' > /etc/rendezvous/token)
  echo "install: generated a bearer token in /etc/rendezvous/token"
fi
chown root:root /etc/rendezvous/token
chmod 0600 /etc/rendezvous/token
# Check the configuration before systemd starts it: exit 2 names the file, line and field
# (or the token file); nothing is bound or opened.
if ! /usr/local/bin/rendezvous serve --config /etc/rendezvous/config.toml --check-config; then
  echo "install: fix /etc/rendezvous/config.toml (above), then run the install again; the service was not started" >&2
  exit 2
fi
install -m 0644 "$here/deploy/rendezvous.service" /etc/systemd/system/rendezvous.service
systemctl daemon-reload
systemctl enable --now rendezvous.service
systemctl --no-pager --lines=5 status rendezvous.service || true
echo "install: running; logs: journalctl -u rendezvous -f; API: curl http://127.0.0.1:8080/v1/health"
