#!/bin/sh
# Offline installer of the eomarl flight runtime, satellite @SAT_ID@, @TARGET@ (eomarl-flight @VERSION@).
#
#   sudo ./install.sh                 install (or update) and enable the systemd service
#   ./install.sh --root DIR --no-systemd --no-user
#                                     install under DIR instead of / (tests, staging); works in place
#   sudo ./install.sh --rollback      switch back to the previous release and restart
#
# Options: --prefix DIR (/opt/eomarl), --etc DIR (/etc/eomarl), --python PY (python3.11),
#          --user NAME (eomarl), --start (start/restart the service now), --no-systemd, --no-user.
#
# Order: 1. verify every file against SHA256SUMS (and refuse files it does not list) before
# anything is touched; 2. build a new release (venv from the bundled wheels, no index, no
# network; the policy bundle, read-only) beside the current one and verify it; 3. swap the
# `current` symlink atomically; 4. with --start: restart and watch the service, and roll back
# to the previous release if it does not stay up. No key is shipped: provision it at KEY_FILE.
set -eu

SAT_ID=@SAT_ID@
TARGET=@TARGET@
VERSION=@VERSION@
ROOT=""
PREFIX=/opt/eomarl
ETC=/etc/eomarl
PY=python3.11
SVC_USER=eomarl
SYSTEMD=1
MKUSER=1
START=0
ROLLBACK=0
UNIT=eomarl-flight-sat-$SAT_ID.service

die() { echo "install.sh: error: $*" >&2; exit 1; }
say() { echo "install.sh: $*"; }

while [ $# -gt 0 ]; do
    case "$1" in
        --root) ROOT=${2:?}; shift 2 ;;
        --prefix) PREFIX=${2:?}; shift 2 ;;
        --etc) ETC=${2:?}; shift 2 ;;
        --python) PY=${2:?}; shift 2 ;;
        --user) SVC_USER=${2:?}; shift 2 ;;
        --no-systemd) SYSTEMD=0; shift ;;
        --no-user) MKUSER=0; shift ;;
        --start) START=1; shift ;;
        --rollback) ROLLBACK=1; shift ;;
        -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
        *) die "unknown option $1 (see --help)" ;;
    esac
done

case "$ROOT" in ""|/*) ;; *) ROOT=$(cd "$ROOT" && pwd) ;; esac
P=$ROOT$PREFIX
E=$ROOT$ETC
STATE_DIR=$ROOT/var/lib/eomarl
LOG_DIR=$ROOT/var/log/eomarl
KEY_FILE=$E/keys/sat-$SAT_ID.key
UNIT_DIR=$ROOT/etc/systemd/system
[ "$MKUSER" = 1 ] || SVC_USER=$(id -un)
use_systemctl() { [ "$SYSTEMD" = 1 ] && [ -z "$ROOT" ] && command -v systemctl >/dev/null 2>&1; }

replace() {  # rename(2): atomic, also over a symlink (busybox mv has no -T)
    "$PY" -c 'import os, sys; os.replace(sys.argv[1], sys.argv[2])' "$1" "$2"
}

switch_to() {  # atomically point $P/current at releases/$1, keeping the old target as $P/previous
    old=$(readlink "$P/current" 2>/dev/null || true)
    ln -sfn "releases/$1" "$P/current.new" && replace "$P/current.new" "$P/current"
    if [ -n "$old" ] && [ "$old" != "releases/$1" ]; then
        ln -sfn "$old" "$P/previous.new" && replace "$P/previous.new" "$P/previous"
    fi
}

service_stays_up() {  # the service is active and still active (same PID) 10 s later
    systemctl restart "$UNIT" || return 1
    sleep 3
    pid=$(systemctl show -p MainPID --value "$UNIT")
    sleep 10
    systemctl is-active --quiet "$UNIT" && [ "$pid" != 0 ] && [ "$(systemctl show -p MainPID --value "$UNIT")" = "$pid" ]
}

if [ "$ROLLBACK" = 1 ]; then
    prev=$(readlink "$P/previous" 2>/dev/null) || die "no previous release under $P"
    switch_to "${prev#releases/}"
    say "rolled back to $prev"
    if use_systemctl; then systemctl restart "$UNIT"; fi
    exit 0
fi

# -- 1. verify the tarball's contents before anything else -------------------------------
cd "$(dirname "$0")"
command -v sha256sum >/dev/null 2>&1 || die "sha256sum not found (coreutils or busybox)"
[ -f SHA256SUMS ] || die "SHA256SUMS missing"
sha256sum -c --quiet SHA256SUMS || die "checksum mismatch: the package is damaged or was modified; nothing installed"
listed=$(sed 's/^[0-9a-f]*  //' SHA256SUMS | sort)
present=$(find . -type f ! -name SHA256SUMS | sed 's|^\./||' | sort)
[ "$listed" = "$present" ] || die "files not listed in SHA256SUMS: $(echo "$present" | grep -vxF "$listed" | tr '\n' ' ')"
say "verified $(echo "$listed" | wc -l | tr -d ' ') files against SHA256SUMS"

arch=$(uname -m)
[ "$arch" = "$TARGET" ] || die "this package is for $TARGET, this machine is $arch"
command -v "$PY" >/dev/null 2>&1 || die "$PY not found (CPython 3.11 is required)"
"$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || die "$PY is not CPython 3.11"

# -- 2. build and verify the new release --------------------------------------------------
RELEASE=$VERSION-$(sha256sum SHA256SUMS | cut -c1-12)
REL=$P/releases/$RELEASE
mkdir -p "$P/releases"
# built in place (venv scripts name their interpreter by absolute path); `current` points at a
# release only once it is complete and verified, so a half-built one is never run
if [ -f "$REL/.complete" ]; then
    say "release $RELEASE is already installed; re-verifying it"
else
    if [ -d "$REL" ]; then chmod -R u+w "$REL"; rm -rf "$REL"; fi
    mkdir -p "$REL"
    "$PY" -m venv --without-pip "$REL/venv"
    PIP=$(ls wheels/pip-*.whl)
    "$REL/venv/bin/python" "$PIP/pip" install --quiet --no-index --find-links wheels --no-cache-dir \
        --disable-pip-version-check "eomarl-flight==$VERSION" || die "offline install of the wheels failed"
    cp -R bundle "$REL/bundle"
    cp deploy.json "$REL/deploy.json"
    chmod -R a-w "$REL/bundle"
fi
# the signature is checked against the flight.toml the service will use: the installed one if
# there is one (it is kept on update), else this package's
TRUST_TOML=config/flight.toml
[ -f "$E/flight.toml" ] && TRUST_TOML=$E/flight.toml
"$REL/venv/bin/python" - "$REL/bundle" "$SAT_ID" "$TRUST_TOML" <<'PYEOF' || die "policy bundle refused (signature, key or files; see above); nothing switched"
import sys
from flight.config import load_config
from flight.policy import load_bundle
from interfaces.errors import EomarlError
try:
    p = load_bundle(sys.argv[1], int(sys.argv[2]), trust=load_config(sys.argv[3]).bundle.trust_store())
except EomarlError as exc:
    print(f"install.sh: {exc} (trusted keys from {sys.argv[3]} [bundle])", file=sys.stderr)
    sys.exit(1)
print(f"install.sh: bundle verified: sat {p.sat_id}, {p.manifest['algorithm']}, model sha256 {p.model_sha256[:12]}, "
      f"signed by a key trusted in {sys.argv[3]}")
PYEOF
"$REL/venv/bin/eomarl-flight" --help >/dev/null || die "eomarl-flight does not start"
touch "$REL/.complete"

# -- configuration, key placeholder, state and log directories -------------------------
if [ "$MKUSER" = 1 ] && ! id -u "$SVC_USER" >/dev/null 2>&1; then
    useradd --system --home-dir /var/lib/eomarl --no-create-home --shell /usr/sbin/nologin "$SVC_USER"
fi
mkdir -p "$E/keys" "$STATE_DIR" "$LOG_DIR"
chmod 0700 "$E/keys"
if [ -f "$E/flight.toml" ]; then
    cp config/flight.toml "$E/flight.toml.new"
    say "kept $E/flight.toml; this release's default is $E/flight.toml.new"
else
    cp config/flight.toml "$E/flight.toml"
fi
if [ "$MKUSER" = 1 ]; then chown "$SVC_USER:$SVC_USER" "$E/keys" "$STATE_DIR" "$LOG_DIR"; fi
[ -f "$KEY_FILE" ] || say "no signing key yet: provision 32 bytes at $KEY_FILE (mode 0600, owner $SVC_USER)"

# -- systemd unit ---------------------------------------------------------------------------
mkdir -p "$UNIT_DIR"
sed -e "s|@PREFIX@|$P|g" -e "s|@ETC@|$E|g" -e "s|@KEY_FILE@|$KEY_FILE|g" -e "s|@STATE_DIR@|$STATE_DIR|g" \
    -e "s|@LOG_DIR@|$LOG_DIR|g" -e "s|@USER@|$SVC_USER|g" systemd/eomarl-flight.service > "$UNIT_DIR/$UNIT.new"
mv "$UNIT_DIR/$UNIT.new" "$UNIT_DIR/$UNIT"

# -- 3. switch, 4. start and roll back on failure ------------------------------------------
switch_to "$RELEASE"
say "installed release $RELEASE at $P/current"
if use_systemctl; then
    systemctl daemon-reload
    systemctl enable --quiet "$UNIT"
    if [ "$START" = 1 ]; then
        if service_stays_up; then
            say "$UNIT is running release $RELEASE"
        else
            prev=$(readlink "$P/previous" 2>/dev/null || true)
            [ -n "$prev" ] || die "$UNIT does not stay up and there is no previous release (journalctl -u $UNIT)"
            switch_to "${prev#releases/}"
            systemctl restart "$UNIT" || true
            die "$UNIT did not stay up on $RELEASE: rolled back to $prev (journalctl -u $UNIT)"
        fi
    fi
fi
