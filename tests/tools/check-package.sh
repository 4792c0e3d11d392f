#!/usr/bin/env bash
# The Debian package, built from this build tree and checked without installing it on this machine:
#   1. cpack builds it (into BUILD/package-test; the build is up to date, so nothing is compiled);
#   2. its control data: name, version, Depends only on packages of Debian's archive that dpkg-shlibdeps
#      found (none a -dev package, each installed here, so each exists in the archive this machine
#      uses), Recommends mesa-vulkan-drivers, /etc/mrnav/mrnavd.toml a conffile, maintainer scripts;
#   3. its files: every one a robot needs, at the paths the unit, the man pages and docs/install.md name;
#   4. dpkg -x into a throwaway root, then from there: `mrnav --version`, `mrnavd --version`, `mrnavd
#      --check-config` on the packaged /etc/mrnav/mrnavd.toml, `man` renders both pages, the unit's
#      ExecStart names the packaged paths and passes `systemd-analyze verify` (with those paths moved
#      into the throwaway root), systemd-sysusers and systemd-tmpfiles apply the package's snippets to
#      that root (the mrnav user, /var/lib/mrnav owned by it).
# Not checked here: dpkg -i with its maintainer scripts on a clean Debian 12 (`tools/run package
# --install` does that on the machine it runs on), the service running under systemd, the udev rule
# matching a real adapter.
#
# Usage: check-package.sh BUILD_DIR VERSION
set -euo pipefail
build=$(cd "$1" && pwd)
version=$2
fail() { echo "check-package: $*" >&2; exit 1; }
say() { echo "check-package: $*"; }

out=$build/package-test
rm -rf "$out"
mkdir -p "$out"
(cd "$build" && cpack -G DEB -B "$out" > "$out/cpack.log" 2>&1) || { cat "$out/cpack.log" >&2; fail "cpack failed"; }
rm -rf "$out/_CPack_Packages"
debs=("$out"/mrnav_*.deb)
[ ${#debs[@]} -eq 1 ] && [ -f "${debs[0]}" ] || fail "expected one mrnav_*.deb in $out, found: ${debs[*]}"
deb=${debs[0]}
arch=$(dpkg --print-architecture)
[ "$(basename "$deb")" = "mrnav_${version}_${arch}.deb" ] || fail "$deb: expected mrnav_${version}_${arch}.deb"
say "$deb: $(du -h "$deb" | cut -f1)"

# --- control data
field() { dpkg-deb --field "$deb" "$1"; }
[ "$(field Package)" = mrnav ] || fail "Package: $(field Package)"
[ "$(field Version)" = "$version" ] || fail "Version: $(field Version), expected $version"
depends=$(field Depends)
say "Depends: $depends"
[ -n "$depends" ] || fail "no Depends: dpkg-shlibdeps found nothing"
# Installed packages and the virtual ones they provide (libspdlog1.10 provides libspdlog1.10-fmt9).
installed=$(dpkg-query -W -f='${db:Status-Abbrev} ${Package} ${Provides}\n' | awk '$1 == "ii" { $1 = ""; print }' |
            sed -E 's/\([^)]*\)//g; s/,/ /g' | tr -s ' ' '\n' | sed -E 's/:.*//' | sort -u)
IFS=',' read -ra entries <<< "$depends"
names=()
for entry in "${entries[@]}"; do
  name=$(sed -E 's/^[[:space:]]*//; s/[[:space:](|].*//' <<< "$entry")
  case "$name" in *-dev) fail "Depends on a development package: $name" ;; esac
  grep -qxF "$name" <<< "$installed" || fail "Depends names $name, which no installed Debian package is or provides"
  names+=("$name")
done
for lib in 'libopencv-calib3d*' libvulkan1 libsystemd0 'libfreenect0*' 'libstdc++6' systemd; do
  found=0
  for name in "${names[@]}"; do
    # shellcheck disable=SC2053
    [[ $name == $lib ]] && found=1
  done
  [ $found -eq 1 ] || fail "Depends lacks $lib: $depends"
done
grep -q mesa-vulkan-drivers <<< "$(field Recommends)" || fail "Recommends lacks mesa-vulkan-drivers: $(field Recommends)"

control=$out/control
dpkg-deb --control "$deb" "$control"
[ "$(cat "$control/conffiles")" = /etc/mrnav/mrnavd.toml ] || fail "conffiles: $(cat "$control/conffiles")"
for script in postinst prerm postrm; do
  [ -x "$control/$script" ] || fail "no executable $script"
  sh -n "$control/$script" || fail "$script: syntax error"
done
grep -q 'systemd-sysusers mrnav.conf' "$control/postinst" || fail "postinst does not make the mrnav user"
grep -q 'systemd-tmpfiles --create mrnav.conf' "$control/postinst" || fail "postinst does not make /var/lib/mrnav"

# --- files
contents=$(dpkg-deb --contents "$deb" | awk '{ print $6 }' | sed 's|^\./|/|')
for f in /usr/bin/mrnav /usr/bin/mrnavd /usr/bin/mrnavd-stop-robot /etc/mrnav/mrnavd.toml /usr/lib/systemd/system/mrnavd.service \
         /usr/lib/udev/rules.d/99-pioneer.rules /usr/lib/sysusers.d/mrnav.conf /usr/lib/tmpfiles.d/mrnav.conf \
         /usr/share/man/man1/mrnav.1.gz /usr/share/man/man8/mrnavd.8.gz /usr/share/mrnav/scenarios/lab-6m.toml \
         /usr/share/doc/mrnav/README.md /usr/share/doc/mrnav/install.md /usr/share/doc/mrnav/calibration.md \
         /usr/share/doc/mrnav/safety.md; do
  grep -qx "$f" <<< "$contents" || fail "the package lacks $f"
done
if grep -q '^/usr/local' <<< "$contents"; then fail "files under /usr/local: $(grep '^/usr/local' <<< "$contents" | head -3)"; fi

# --- the programs and the unit, from a throwaway root
root=$out/root
dpkg -x "$deb" "$root"
got=$("$root/usr/bin/mrnav" --version)
[ "$got" = "$version" ] || fail "mrnav --version: '$got', expected $version"
got=$("$root/usr/bin/mrnavd" --version)
[ "$got" = "$version" ] || fail "mrnavd --version: '$got', expected $version"
"$root/usr/bin/mrnavd" --check-config "$root/etc/mrnav/mrnavd.toml" || fail "mrnavd --check-config on the packaged mrnavd.toml"
for page in man1/mrnav.1.gz man8/mrnavd.8.gz; do
  text=$(MANWIDTH=100 man -l "$root/usr/share/man/$page" 2> "$out/man.err") || fail "man $page: $(cat "$out/man.err")"
  grep -q -- '--help' <<< "$text" || fail "man $page has no options"
done
grep -q 'calibrate' <<< "$(man -l "$root/usr/share/man/man1/mrnav.1.gz" 2>/dev/null)" || fail "mrnav(1) does not list calibrate"

unit=$root/usr/lib/systemd/system/mrnavd.service
grep -qx 'ExecStart=/usr/bin/mrnavd --config /etc/mrnav/mrnavd.toml' "$unit" ||
  fail "the unit's ExecStart: $(grep ExecStart "$unit")"
grep -qx 'ExecStopPost=/usr/bin/mrnavd-stop-robot --config /etc/mrnav/mrnavd.toml' "$unit" ||
  fail "the unit's ExecStopPost (the helper that stops a robot left driving): $(grep ExecStopPost "$unit")"
if grep -v '^#' "$unit" | grep -q /usr/local; then fail "the unit names /usr/local: $(grep /usr/local "$unit")"; fi
mkdir -p "$out/verify"
sed -e "s|/usr/bin/mrnavd|$root/usr/bin/mrnavd|" -e "s|/etc/mrnav/|$root/etc/mrnav/|" "$unit" > "$out/verify/mrnavd.service"
verify=$(systemd-analyze verify "$out/verify/mrnavd.service" 2>&1) || fail "systemd-analyze verify: $verify"
if grep -Eq 'mrnavd|rror|arning' <<< "$verify"; then fail "systemd-analyze verify: $verify"; fi

grep -Eq '^SUBSYSTEM=="tty".*SYMLINK\+="pioneer".*TAG\+="systemd"' "$root/usr/lib/udev/rules.d/99-pioneer.rules" ||
  fail "the udev rule does not make a systemd-tagged /dev/pioneer"

# sysusers and tmpfiles against the throwaway root (its own /etc/passwd and /etc/group).
mkdir -p "$root/etc"
grep -v '^mrnav:' /etc/passwd > "$root/etc/passwd" || true
grep -v '^mrnav:' /etc/group > "$root/etc/group" || true
systemd-sysusers --root="$root" "$root/usr/lib/sysusers.d/mrnav.conf" > "$out/sysusers.log" 2>&1 ||
  fail "systemd-sysusers: $(cat "$out/sysusers.log")"
grep -q '^mrnav:' "$root/etc/passwd" || fail "systemd-sysusers made no mrnav user"
for g in dialout video plugdev; do
  grep -Eq "^$g:[^:]*:[0-9]+:(.*,)?mrnav(,|$)" "$root/etc/group" || fail "mrnav is not in group $g"
done
systemd-tmpfiles --root="$root" --create "$root/usr/lib/tmpfiles.d/mrnav.conf" > "$out/tmpfiles.log" 2>&1 ||
  fail "systemd-tmpfiles: $(cat "$out/tmpfiles.log")"
uid=$(awk -F: '$1 == "mrnav" { print $3 }' "$root/etc/passwd")
[ -d "$root/var/lib/mrnav/goals" ] || fail "no /var/lib/mrnav/goals"
[ "$(stat -c '%u %a' "$root/var/lib/mrnav")" = "$uid 2775" ] ||
  fail "/var/lib/mrnav: $(stat -c '%u %a' "$root/var/lib/mrnav"), expected $uid 2775"

say "ok: $(grep -c . <<< "$contents") paths; mrnav and mrnavd $version run from the package; the unit verifies"
