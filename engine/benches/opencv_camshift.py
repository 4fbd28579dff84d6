#!/usr/bin/env python3
"""OpenCV's side of the tracking bench: the issue's reference, OpenCV's
classic CamShift loop for ONE object (as in its samples/python/camshift.py:
cvtColor to HSV, inRange(S >= 60, V >= 32), a 16-bin hue histogram of the
face, calcBackProject, the mask ANDed in, CamShift with (EPS | COUNT, 10,
1)), timed per frame on the same frames the tracking bench renders:

    marionette synth -o target/track_bench.y4m --script default \
        --background textured --noise 2 --frames 126
    /usr/bin/python3 engine/benches/opencv_camshift.py --threads 1 target/track_bench.y4m

The first 36 frames (the opening rest) are skipped, as the bench does; the
face window comes from the default Haar cascade on the first frame used.
Prints the median ms per frame (frames held in memory, played forwards then
backwards like the bench). Needs OpenCV's Python bindings (Debian:
python3-opencv; or pip opencv-python-headless)."""
import argparse, statistics, time

import cv2

ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--skip", type=int, default=36)
ap.add_argument("--frames", type=int, default=100, help="timed frames")
ap.add_argument("--warmup", type=int, default=20)
ap.add_argument("--cascade", default="/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml")
ap.add_argument("video")
a = ap.parse_args()
cv2.setNumThreads(a.threads)

cap = cv2.VideoCapture(a.video)
clip = []
while True:
    ok, img = cap.read()
    if not ok:
        break
    clip.append(img)
clip = clip[a.skip:]
if not clip:
    raise SystemExit(f"no frames after skipping {a.skip} in {a.video}")

cc = cv2.CascadeClassifier(a.cascade)
if cc.empty():
    raise SystemExit(f"cannot load {a.cascade}")
faces = cc.detectMultiScale(cv2.cvtColor(clip[0], cv2.COLOR_BGR2GRAY), 1.1, 3, minSize=(24, 24))
if len(faces) == 0:
    raise SystemExit("no face in the first frame")
x, y, w, h = (int(v) for v in faces[0])

hsv = cv2.cvtColor(clip[0], cv2.COLOR_BGR2HSV)
mask = cv2.inRange(hsv, (0.0, 60.0, 32.0), (180.0, 255.0, 255.0))
hist = cv2.calcHist([hsv[y:y + h, x:x + w]], [0], mask[y:y + h, x:x + w], [16], [0, 180])
cv2.normalize(hist, hist, 0, 255, cv2.NORM_MINMAX)
crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1)

window = (x, y, w, h)
period = max(1, 2 * len(clip) - 2)
ms = []
for k in range(a.warmup + a.frames):
    j = k % period
    frame = clip[j if j < len(clip) else period - j]
    t0 = time.perf_counter()
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, (0.0, 60.0, 32.0), (180.0, 255.0, 255.0))
    prob = cv2.calcBackProject([hsv], [0], hist, [0, 180], 1)
    prob &= mask
    box, window = cv2.CamShift(prob, window, crit)
    if k >= a.warmup:
        ms.append((time.perf_counter() - t0) * 1e3)
    if window[2] <= 0 or window[3] <= 0:
        window = (x, y, w, h)
hh, ww = clip[0].shape[:2]
print(f"opencv {cv2.__version__} {ww}x{hh} threads={a.threads}: hue back-projection + CamShift, one object: "
      f"{statistics.median(ms):.3f} ms/frame (median of {len(ms)})  [{a.video}]")
