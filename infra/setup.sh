#!/usr/bin/env bash
# Installs what fmimic needs, idempotently: Debian packages for headless MuJoCo rendering, a
# Python venv with pinned versions, and the Rust build. A second run skips what is there.
#
#   infra/setup.sh            system packages + venv
#   infra/setup.sh --bench    also the benchmark references (Open3D, pycpd)
#
# Everything cached lives under $FMIMIC_CACHE (default ~/.cache/fmimic), outside the clone.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cache="${FMIMIC_CACHE:-$HOME/.cache/fmimic}"
venv="$cache/venv"
mkdir -p "$cache"

say() { printf '[setup] %s\n' "$*" >&2; }

# --- Debian packages -------------------------------------------------------------------------
apt_packages=(libosmesa6 libgl1 python3-venv)
missing=()
for p in "${apt_packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  say "installing Debian packages: ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  say "Debian packages present"
fi

# --- Python venv -------------------------------------------------------------------------------
python="${FMIMIC_BOOTSTRAP_PYTHON:-python3}"
want_files=("$repo/infra/requirements.txt")
[[ "${1:-}" == "--bench" ]] && want_files+=("$repo/infra/requirements-bench.txt")
for f in "${want_files[@]}"; do
  stamp="$venv/.installed-$(basename "$f")"
  hash="$(sha256sum "$f" | cut -d' ' -f1)"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$hash" ] && [ -x "$venv/bin/python" ]; then
    say "venv up to date for $(basename "$f")"
    continue
  fi
  [ -x "$venv/bin/python" ] || { say "creating venv at $venv"; "$python" -m venv "$venv"; }
  say "installing $(basename "$f") into the venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$f"
  echo "$hash" > "$stamp"
done
