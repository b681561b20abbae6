#!/usr/bin/env bash
# Make the working tree small enough to travel to the GPU machine (64 MiB: tracked and untracked-not-ignored files
# and the carried folders), and put it back afterwards.
#   prepare: the wheels the device image lacks (wheels.txt) and this project's own wheel into .whl, the EGL loaders
#     into .gl, the three shipped checkpoints the GPU run starts from with float16 weights into .gpu_send, and
#     checkpoints/ out of the index (git rm --cached: the files stay on disk) and ignored (.git/info/exclude), since the
#     four fp32 checkpoints alone are 54 MiB. It prints what will travel.
#   restore: checkpoints/ back into the index as HEAD has it, and no longer ignored. Run it right after the device call:
#     until then a commit would delete the checkpoints (git status shows them as deleted).
# Usage: bash benchmarks/recipes/gpu/send.sh prepare|restore
set -euo pipefail
cd "$(dirname "$0")/../../.."
EXCLUDE=.git/info/exclude
case "${1:-}" in
  prepare)
    for d in /.whl/ /.gl/ /.gpu_send/; do grep -qx "$d" "$EXCLUDE" 2>/dev/null || echo "$d" >> "$EXCLUDE"; done
    mkdir -p .whl
    grep -v '^#' benchmarks/recipes/gpu/wheels.txt | xargs -n 1 .venv/bin/python -m pip download -q --no-deps \
      --only-binary=:all: --python-version 3.12 --implementation cp --platform manylinux_2_28_x86_64 \
      --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
      --platform manylinux1_x86_64 -d .whl
    rm -f .whl/lerobot_policy_robodreamer-*.whl
    .venv/bin/python -m pip wheel -q --no-deps --no-build-isolation -w .whl .
    if [ ! -d .gl ] || [ -z "$(ls .gl)" ]; then
      mkdir -p .gl /tmp/amd64/partial
      o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
      # shellcheck disable=SC2086  # o is a list of options
      apt-get $o update > /dev/null && (cd .gl && apt-get $o download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
    fi
    rm -rf .gpu_send
    for name in robodreamer_tabletop_cpu monolithic_tabletop_cpu image_bc_tabletop_cpu; do
      .venv/bin/python benchmarks/recipes/gpu/half_checkpoint.py half "checkpoints/$name" ".gpu_send/$name"
    done
    git rm -r -q --cached checkpoints
    grep -qx /checkpoints/ "$EXCLUDE" || echo /checkpoints/ >> "$EXCLUDE"
    tracked=$(git ls-files -z | xargs -0 du -cb | tail -1 | cut -f1)
    untracked=$(git ls-files -z --others --exclude-standard | xargs -0 -r du -cb | tail -1 | cut -f1)
    carried=$(du -cb .whl .gl .gpu_send | tail -1 | cut -f1)
    total=$((tracked + ${untracked:-0} + carried))
    echo "travels: tracked $tracked + untracked ${untracked:-0} + carried (.whl .gl .gpu_send) $carried = $total bytes" \
      "(limit $((64 * 1024 * 1024))). Run: bash benchmarks/recipes/gpu/send.sh restore after the device call."
    [ "$total" -lt $((64 * 1024 * 1024)) ] || { echo "too large to travel: restore, then carry less" >&2; exit 1; }
    ;;
  restore)
    sed -i '\#^/checkpoints/$#d' "$EXCLUDE"
    git reset -q HEAD -- checkpoints
    git status --short checkpoints
    echo "checkpoints/ is tracked again"
    ;;
  *) echo "usage: send.sh prepare|restore" >&2; exit 2 ;;
esac
