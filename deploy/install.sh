#!/usr/bin/env bash
# Installs rendezvous as a systemd service: the binary, the unit, the configuration (kept if
# one is there), a generated bearer token (kept if one is there), then `systemctl enable
# --now`. Run as root from the repository: `sudo bash deploy/install.sh`.
# BIN=path/to/rendezvous uses that binary instead of building one.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ "$(id -u)" != 0 ]; then
  echo "install: run as root (sudo bash deploy/install.sh)" >&2
  exit 1
fi
command -v systemctl >/dev/null || { echo "install: systemd (systemctl) is needed" >&2; exit 1; }

bin="${BIN:-$here/target/release/rendezvous}"
if [ -z "${BIN:-}" ]; then
  (cd "$here" && bash deploy/bootstrap.sh && cargo build --release --quiet)
fi
[ -x "$bin" ] || { echo "install: no binary at $bin" >&2; exit 1; }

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
# Check the configuration before systemd starts it (exit 2 names file, line and field).
/usr/local/bin/rendezvous serve --config /etc/rendezvous/config.toml --help >/dev/null
install -m 0644 "$here/deploy/rendezvous.service" /etc/systemd/system/rendezvous.service
systemctl daemon-reload
systemctl enable --now rendezvous.service
systemctl --no-pager --lines=5 status rendezvous.service || true
echo "install: running; logs: journalctl -u rendezvous -f; API: curl http://127.0.0.1:8080/v1/health"
