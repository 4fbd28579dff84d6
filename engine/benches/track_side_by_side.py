#!/usr/bin/env python3
"""`marionette track` as a user runs it (default flags, three parts, Y4M
decode and JSON output included) against OpenCV's one-object CamShift loop
(VideoCapture decode, HSV, inRange, calcBackProject, CamShift), alternating
in one run on the same clip; prints each pair and the medians of ms/frame.

    marionette synth -o target/track_bench.y4m --script default \\
        --background textured --noise 2 --frames 600
    python3 engine/benches/track_side_by_side.py target/release/marionette \\
        target/track_bench.y4m --runs 5 --threads 2

marionette's figure is its own summary line (`-v`: frames and seconds from
the first frame read to the last line written, the first frame's face
search included); OpenCV's is the loop's wall time over the same frames
(the face found once before it, as the tracker's first frame does).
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
ap.add_argument("--flags", default="", help="extra marionette track flags")
a = ap.parse_args()
cv2.setNumThreads(a.threads)


def ours():
    cmd = [a.marionette, "track", a.video, "--json", "-v"] + a.flags.split()
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=True)
    m = re.search(r"(\d+) frames in ([\d.]+) s", p.stderr)
    if not m:
        raise SystemExit(f"no summary line in marionette's log:\n{p.stderr}")
    return float(m.group(2)) * 1e3 / int(m.group(1))


def opencv():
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
    window, n = (x, y, w, h), 0
    t0 = time.perf_counter()
    while ok:
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, (0.0, 60.0, 32.0), (180.0, 255.0, 255.0))
        prob = cv2.calcBackProject([hsv], [0], hist, [0, 180], 1)
        prob &= mask
        _, window = cv2.CamShift(prob, window, crit)
        if window[2] <= 0 or window[3] <= 0:
            window = (x, y, w, h)
        n += 1
        ok, frame = cap.read()
    return (time.perf_counter() - t0) * 1e3 / n


pairs = []
for i in range(a.runs):
    pairs.append((ours(), opencv()))
    print(f"run {i + 1}: marionette track {pairs[-1][0]:.3f} ms/frame, opencv {cv2.__version__} "
          f"({a.threads} threads) {pairs[-1][1]:.3f} ms/frame", flush=True)
m, o = statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)
print(f"median: marionette {m:.3f} ms/frame, opencv {o:.3f} ms/frame, ratio {m / o:.2f}")
