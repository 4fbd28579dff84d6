#!/usr/bin/env bash
# The tracker's accuracy sweep of docs/tracking.md ("Accuracy" in the tracking
# section): 100 synthetic scenes, each rendered by `marionette synth`, tracked
# by `marionette track --json --cpu` (the CPU twins, identical to the GPU
# path) and scored by `marionette eval --json`; prints the worst scene of each
# figure. Not run by CI (about 10 minutes on 2 cores); one scene is on disk
# at a time.
#
#   cargo build --release && bash tests/eval/scenes.sh target/release/marionette [OUT_DIR]
set -euo pipefail
bin=$(realpath "${1:?usage: scenes.sh MARIONETTE_BINARY [OUT_DIR]}")
out=${2:-target/eval-scenes}
mkdir -p "$out"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
scenes() {
  for sc in default circles lines wave point ear cross touch occlusions quick; do
    for bg in plain textured cluttered; do
      echo "$sc-$bg-7 --script $sc --background $bg --seed 7 --noise 2"
      echo "$sc-$bg-11 --script $sc --background $bg --seed 11 --noise 3 --lighting 0.2"
      echo "$sc-$bg-23 --script $sc --background $bg --seed 23 --noise 3 --lighting 0.2"
    done
  done
  local tones=(fair medium tan brown dark) i=0
  for d in 2.0 2.2 2.5 2.8 3.0; do
    for sc in default occlusions; do
      echo "$sc-d$d --script $sc --background textured --seed 5 --noise 2 --motion-blur 3 --distance $d --skin ${tones[$i]}"
    done
    i=$((i + 1))
  done
}
# Runs a command with its stderr kept aside, shown only if it fails.
quiet() { "$@" 2>"$out/stderr" || { cat "$out/stderr" >&2; exit 1; }; }
scenes | while read -r name args; do
  # shellcheck disable=SC2086 # args are words
  quiet "$bin" synth -o "$out/scene.y4m" --truth "$out/scene.truth" $args >/dev/null
  quiet "$bin" track "$out/scene.y4m" --json --cpu >"$out/scene.track"
  quiet "$bin" eval --json "$out/scene.truth" "$out/scene.track" >"$out/$name.json"
done
rm -f "$out/scene.y4m" "$out/scene.truth" "$out/scene.track" "$out/stderr"
python3 - "$out" <<'PY'
import glob, json, os, sys
keys = ["head mean px", "head p95 px", "hand mean px", "hand p95 px", "occluded max px",
        "re-acquired after (frames)", "acquired after (frames)", "identity swaps"]
worst = {k: (0.0, "-") for k in keys}
def note(key, value, scene):
    if value is not None and value > worst[key][0]:
        worst[key] = (value, scene)
files = sorted(glob.glob(os.path.join(sys.argv[1], "*.json")))
for f in files:
    scene, parts = os.path.basename(f)[:-5], json.load(open(f))["parts"]
    note("head mean px", parts["head"]["mean_error_px"], scene)
    note("head p95 px", parts["head"]["p95_error_px"], scene)
    swaps = sum(p["identity_swaps"] for p in parts.values())
    note("identity swaps", swaps, scene)
    for hand in ("right_hand", "left_hand"):
        p = parts[hand]
        note("hand mean px", p["mean_error_px"], scene)
        note("hand p95 px", p["p95_error_px"], scene)
        note("occluded max px", p["occluded_max_error_px"], scene)
        note("re-acquired after (frames)", max(p["reacquire_frames"] or [0]), scene)
    for name, p in parts.items():
        # Never acquired counts as the whole clip.
        acquire = p.get("acquire_frames")
        note("acquired after (frames)", p["visible_frames"] if acquire is None else acquire, scene)
print(f"{len(files)} scenes, worst of each:")
for key, (value, scene) in worst.items():
    print(f"  {key:28} {value:7.2f}  ({scene})")
PY
