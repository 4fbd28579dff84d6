#!/usr/bin/env python3
"""Face detection, this engine against OpenCV, frame by frame in alternation.

On a shared machine a run's speed drifts by tens of percent within minutes,
so timing one program and then the other compares two moments as much as
two programs. This script keeps one `marionette detect - --json` process
running (raw RGB frames on its stdin, one JSON line back for each) and, in
each pair, times one detection there and OpenCV's detectMultiScale on the
same frame in this process, the two in alternating order, then prints both
medians, the median of the pairs' ratios and how many pairs each side won.
Both use the default cascade and OpenCV's parameters (scaleFactor 1.1,
minNeighbors 3, minSize 24). Ours is timed end to end as a user of the CLI
gets it (the frame written down the pipe, gray, pyramid, cascade,
grouping, the JSON line read back); OpenCV's from the gray image, as
engine/benches/opencv_cascade.py times it.

Usage:
  python3 engine/benches/detect_side_by_side.py [--cores 1|2] [--pairs 15]
      [--warmup 3] [--marionette target/release/marionette] FRAME.png...

--cores 1: both on CPU 0 (ours pinned with taskset, OpenCV with one thread
in this process pinned there). --cores 2: ours as a user runs it, with
default flags (on a software adapter that splits each detection between
one device per core), plus --flags where given, OpenCV with two threads,
both on CPUs 0 and 1.
Needs OpenCV's Python bindings (Debian: python3-opencv; or pip
opencv-python-headless)."""
import argparse, json, os, statistics, subprocess, time

import cv2

ap = argparse.ArgumentParser()
ap.add_argument("--cores", type=int, choices=[1, 2], default=2)
ap.add_argument("--pairs", type=int, default=15)
ap.add_argument("--warmup", type=int, default=3)
ap.add_argument("--marionette", default="target/release/marionette")
ap.add_argument("--cascade", default="/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml")
ap.add_argument("--flags", default="", help="extra `marionette detect` flags, e.g. --flags=--no-split")
ap.add_argument("frames", nargs="+")
a = ap.parse_args()

cc = cv2.CascadeClassifier(a.cascade)
if cc.empty():
    raise SystemExit(f"cannot load {a.cascade}")


def opencv(gray):
    return cc.detectMultiScale(gray, scaleFactor=1.1, minNeighbors=3, minSize=(24, 24))


for path in a.frames:
    bgr = cv2.imread(path)
    if bgr is None:
        raise SystemExit(f"cannot read {path}")
    h, w = bgr.shape[:2]
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).tobytes()
    cmd = [a.marionette, "detect", "-", "--size", f"{w}x{h}", "--json", "--cascade", a.cascade]
    cmd += a.flags.split()
    if a.cores == 1:
        cmd = ["taskset", "-c", "0"] + cmd
    # The child is started before this process pins itself (it would
    # inherit the pin).
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    ours = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
    os.sched_setaffinity(0, {0} if a.cores == 1 else {0, 1})
    cv2.setNumThreads(a.cores)

    def marionette():
        ours.stdin.write(rgb)
        ours.stdin.flush()
        line = ours.stdout.readline()
        if not line:
            raise SystemExit(f"marionette detect ended early ({' '.join(cmd)})")
        return json.loads(line)["faces"]

    for _ in range(a.warmup):
        faces_ours = marionette()
        faces_cv = opencv(gray)
    t_ours, t_cv, ratios = [], [], []
    for i in range(a.pairs):
        for side in ("ours", "cv") if i % 2 == 0 else ("cv", "ours"):
            t0 = time.perf_counter()
            marionette() if side == "ours" else opencv(gray)
            ms = (time.perf_counter() - t0) * 1e3
            (t_ours if side == "ours" else t_cv).append(ms)
        ratios.append(t_ours[-1] / t_cv[-1])
    ours.stdin.close()
    ours.wait()
    os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
    won = sum(r < 1 for r in ratios)
    how = "one core (CPU 0)" if a.cores == 1 else f"two cores (detect {a.flags or 'with default flags'}; OpenCV 2 threads)"
    print(f"{w}x{h} {how}, {a.pairs} alternating pairs [{path}]")
    print(f"  marionette {statistics.median(t_ours):.1f} ms/frame, {len(faces_ours)} faces")
    print(f"  opencv {cv2.__version__} {statistics.median(t_cv):.1f} ms/frame, {len(faces_cv)} faces")
    print(f"  ours/OpenCV median {statistics.median(ratios):.3f} (range {min(ratios):.2f}-{max(ratios):.2f}); "
          f"ours faster in {won} of {a.pairs}")
