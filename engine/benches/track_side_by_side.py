#!/usr/bin/env python3
"""`marionette track` as a user runs it (default flags, three parts, Y4M
decode and JSON output included) against OpenCV's one-object CamShift loop
(VideoCapture decode, HSV, inRange, calcBackProject, CamShift), alternating
in one run on the same clip; prints each run and the medians of ms/frame.

    marionette synth -o target/track_bench.y4m --script default \\
        --background textured --noise 2 --frames 600
    python3 engine/benches/track_side_by_side.py target/release/marionette \\
        target/track_bench.y4m --runs 5 --threads 2 --flags=--no-pin

marionette's figure is its own summary line (`-v`: frames and seconds from
the first frame read to the last line written, the first frame's face
search and the periodic re-detections included); OpenCV's is the loop's
wall time over the same frames (the face found once before it), with
VideoCapture decoding as it goes, and over the frames decoded beforehand.
Needs OpenCV's Python bindings (pip opencv-python-headless, or Debian's
python3-opencv)."""
import argparse, re, statistics, subprocess, time

import cv2

ap = argparse.ArgumentParser()
ap.add_argument("marionette")
ap.add_argument("video")
ap.add_argument("--runs", type=int, default=5)
ap.add_argument("--threads", type=int, default=2, help="OpenCV's threads")
ap.add_argument("--cascade", default="/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml")
ap.add_argument("--flags", action="append", default=[],
                help="also time marionette track with these flags (repeatable), e.g. --flags=--no-pin")
a = ap.parse_args()
cv2.setNumThreads(a.threads)


def ours(flags=""):
    cmd = [a.marionette, "track", a.video, "--json", "-v"] + flags.split()
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=True)
    m = re.search(r"(\d+) frames in ([\d.]+) s", p.stderr)
    if not m:
        raise SystemExit(f"no summary line in marionette's log:\n{p.stderr}")
    return float(m.group(2)) * 1e3 / int(m.group(1))


def opencv(in_memory):
    """The loop over VideoCapture's frames (decode included), or over the
    same frames decoded beforehand (the loop alone)."""
    cc = cv2.CascadeClassifier(a.cascade)
    cap = cv2.VideoCapture(a.video)
    ok, frame = cap.read()
    if not ok:
        raise SystemExit(f"cannot read {a.video}")
    faces = cc.detectMultiScale(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), 1.1, 3, minSize=(24, 24))
    x, y, w, h = (int(v) for v in faces[0]) if len(faces) else (0, 0, 64, 64)
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, (0.0, 60.0, 32.0), (180.0, 255.0, 255.0))
    hist = cv2.calcHist([hsv[y:y + h, x:x + w]], [0], mask[y:y + h, x:x + w], [16], [0, 180])
    cv2.normalize(hist, hist, 0, 255, cv2.NORM_MINMAX)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1)
    held = None
    if in_memory:
        held = [frame]
        while True:
            ok, f = cap.read()
            if not ok:
                break
            held.append(f)
    window, n = (x, y, w, h), 0
    t0 = time.perf_counter()
    while True:
        if held is not None:
            if n == len(held):
                break
            frame = held[n]
        elif n > 0:
            ok, frame = cap.read()
            if not ok:
                break
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, (0.0, 60.0, 32.0), (180.0, 255.0, 255.0))
        prob = cv2.calcBackProject([hsv], [0], hist, [0, 180], 1)
        prob &= mask
        _, window = cv2.CamShift(prob, window, crit)
        if window[2] <= 0 or window[3] <= 0:
            window = (x, y, w, h)
        n += 1
    return (time.perf_counter() - t0) * 1e3 / n


names = ["track (defaults)"] + [f"track {f}" for f in a.flags] + \
    [f"opencv {cv2.__version__} {a.threads} thr., decode", f"opencv {cv2.__version__} {a.threads} thr., in memory"]
rows = []
for i in range(a.runs):
    row = [ours()] + [ours(f) for f in a.flags] + [opencv(False), opencv(True)]
    rows.append(row)
    print(f"run {i + 1}: " + ", ".join(f"{n} {v:.3f}" for n, v in zip(names, row)) + "  (ms/frame)", flush=True)
meds = [statistics.median(r[k] for r in rows) for k in range(len(names))]
print("medians: " + ", ".join(f"{n} {v:.3f}" for n, v in zip(names, meds)) + "  (ms/frame)")
