#!/usr/bin/env bash
# Acceptance test of the README on a bare Debian 12: builds a minimal root file system with
# `debootstrap --variant=minbase bookworm` (no make, no compiler, no sudo, no git), copies in this
# machine's apt sources (its package mirror and network settings) and its CA certificate bundle,
# clones this repository into it and runs the README's two commands there, as root in a chroot:
#
#     ./make.sh demo && ./make.sh test
#
# Prints the time of each stage. Not part of CI: it downloads about 300 MB of packages and builds
# everything from scratch (no ccache). Needs root, git and debootstrap (installed when missing).
#
# Usage: scripts/fresh-machine-test.sh [--keep] [DIR]
#   DIR     where the root file system goes (default: a new folder under /var/tmp); removed at the
#           end unless --keep. The /proc, /sys and /dev mounts inside it are always removed, also
#           on failure or Ctrl-C.
#   REPO    (environment) what to clone: default this checkout, at its HEAD commit.
set -euo pipefail
keep=0
if [[ "${1:-}" == "--keep" ]]; then keep=1; shift; fi
here=$(cd "$(dirname "$0")/.." && pwd)
repo=${REPO:-$here}
suite=bookworm

die() { echo "fresh-machine-test: $*" >&2; exit 1; }
[[ $(id -u) -eq 0 ]] || die "needs root (debootstrap, mount and chroot)"
command -v git >/dev/null || die "needs git on this machine to clone the repository"
if ! command -v debootstrap >/dev/null; then
  echo "fresh-machine-test: installing debootstrap"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap >/dev/null
fi

if [[ $# -ge 1 ]]; then
  root=$(realpath -m "$1")
  [[ ! -e "$root" || -z "$(ls -A "$root")" ]] || die "$root exists and is not empty"
  mkdir -p "$root"
else
  root=$(mktemp -d /var/tmp/strapcal-fresh.XXXXXX)
fi

# Unmount everything below $root (deepest first), then remove it unless --keep. Never removes
# the folder while something is still mounted in it.
cleanup() {
  local rc=$? m
  set +e
  for m in $(awk -v r="$root" '$2 == r || index($2, r "/") == 1 { print $2 }' /proc/mounts | sort -r); do
    umount -l "$m" 2>/dev/null || echo "fresh-machine-test: could not unmount $m" >&2
  done
  if awk -v r="$root" '$2 == r || index($2, r "/") == 1 { found = 1 } END { exit !found }' /proc/mounts; then
    echo "fresh-machine-test: mounts remain below $root; left in place" >&2
  elif [[ $keep -eq 0 ]]; then
    rm -rf --one-file-system "$root"
  else
    echo "fresh-machine-test: kept $root"
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# This machine's Debian mirror: the first deb source for the suite (deb822 or one-line format).
mirror=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk -v s="$suite" '
  /^URIs:/ { u = $2 } /^Suites:/ { for (i = 2; i <= NF; i++) if ($i == s) { print u; exit } }
  /^$/ { u = "" }')
if [[ -z "$mirror" ]]; then
  mirror=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null |
           awk -v s="$suite" '$1 == "deb" { for (i = 2; i <= NF; i++) if ($i == s) { print $(i - 1); exit } }')
fi
mirror=${mirror:-http://deb.debian.org/debian}

elapsed() { echo $(( $(date +%s) - $1 )); }
t_all=$(date +%s)
echo "== debootstrap --variant=minbase $suite $root $mirror"
t0=$(date +%s)
debootstrap --variant=minbase "$suite" "$root" "$mirror" > "$root.debootstrap.log" 2>&1 ||
  { tail -n 30 "$root.debootstrap.log"; die "debootstrap failed (log above)"; }
rm -f "$root.debootstrap.log"
t_boot=$(elapsed "$t0")

# The machine's apt sources with their keys, and its network settings (Acquire::...), so that the
# chroot reaches the same mirror the same way; its CA bundle (for https, e.g. the npm registry),
# also as a local certificate so that installing ca-certificates keeps it.
rm -f "$root/etc/apt/sources.list" "$root"/etc/apt/sources.list.d/*
sources=()
for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
  if [[ -f "$f" ]]; then cp -a "$f" "$root$f"; sources+=("$f"); fi
done
[[ ${#sources[@]} -gt 0 ]] || die "no apt sources in /etc/apt to copy"
for d in trusted.gpg trusted.gpg.d keyrings auth.conf.d; do
  if [[ -e /etc/apt/$d ]]; then cp -a "/etc/apt/$d" "$root/etc/apt/"; fi
done
for f in /etc/apt/apt.conf.d/*; do
  if grep -qs '^[[:space:]]*Acquire' "$f"; then cp -a "$f" "$root/etc/apt/apt.conf.d/"; fi
done
for k in $(grep -hoiE 'signed-by[:=][[:space:]]*[^] ]+' "${sources[@]}" | sed -E 's/^signed-by[:=][[:space:]]*//I'); do
  if [[ -f "$k" && ! -e "$root$k" ]]; then mkdir -p "$root$(dirname "$k")" && cp -a "$k" "$root$k"; fi
done
if [[ -s /etc/ssl/certs/ca-certificates.crt ]]; then
  mkdir -p "$root/etc/ssl/certs" "$root/usr/local/share/ca-certificates"
  cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
  cp /etc/ssl/certs/ca-certificates.crt "$root/usr/local/share/ca-certificates/host-bundle.crt"
fi
cp /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true

echo "== git clone $repo (HEAD $(git -C "$repo" rev-parse --short HEAD))"
git clone --quiet --no-local "$repo" "$root/root/strapcal"
git -C "$root/root/strapcal" checkout --quiet --detach "$(git -C "$repo" rev-parse HEAD)"
ls -A "$root/root"

mount -t proc proc "$root/proc"
mount -t sysfs sysfs "$root/sys"
mount --rbind /dev "$root/dev"
mount --make-rslave "$root/dev"

# A clean environment as a root login has it; a proxy set here is passed on.
env_vars=(HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin TERM=dumb LANG=C.UTF-8)
for v in http_proxy https_proxy no_proxy HTTP_PROXY HTTPS_PROXY NO_PROXY; do
  if [[ -n "${!v:-}" ]]; then env_vars+=("$v=${!v}"); fi
done
in_chroot() { chroot "$root" /usr/bin/env -i "${env_vars[@]}" /bin/sh -c "cd /root/strapcal && $1"; }

echo "== in the chroot: command -v make gcc g++ (expected: none)"
in_chroot 'command -v make gcc g++ cc || true'
echo "== in the chroot: ./make.sh demo"
t0=$(date +%s)
in_chroot './make.sh demo'
t_demo=$(elapsed "$t0")
echo "== in the chroot: ./make.sh test"
t0=$(date +%s)
in_chroot './make.sh test'
t_test=$(elapsed "$t0")

echo "== fresh-machine-test: passed"
printf '%-32s %6d s\n' "debootstrap (minbase $suite)" "$t_boot" "./make.sh demo (set-up + build)" "$t_demo" \
  "./make.sh test" "$t_test" "total" "$(elapsed "$t_all")"
