#!/usr/bin/env python3
"""OpenCV's side of the detection bench: times CascadeClassifier.detectMultiScale
on the frames `marionette bench --stages haar` saved (target/haar_bench_WxH.png
by default), with the same cascade and parameters (scaleFactor 1.1,
minNeighbors 3, minSize 24), and prints the median ms per frame.

Usage: /usr/bin/python3 engine/benches/opencv_cascade.py [--threads N] [--runs R] FRAME.png...
Needs OpenCV's Python bindings (Debian: python3-opencv, for /usr/bin/python3; or pip
opencv-python-headless, for local comparison only)."""
import argparse, statistics, time

import cv2

ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--runs", type=int, default=10)
ap.add_argument("--cascade", default="/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml")
ap.add_argument("frames", nargs="+")
a = ap.parse_args()
cv2.setNumThreads(a.threads)
cc = cv2.CascadeClassifier(a.cascade)
if cc.empty():
    raise SystemExit(f"cannot load {a.cascade}")
for path in a.frames:
    img = cv2.imread(path)
    if img is None:
        raise SystemExit(f"cannot read {path}")
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    faces = cc.detectMultiScale(gray, scaleFactor=1.1, minNeighbors=3, minSize=(24, 24))
    ms = []
    for _ in range(a.runs):
        t0 = time.perf_counter()
        cc.detectMultiScale(gray, scaleFactor=1.1, minNeighbors=3, minSize=(24, 24))
        ms.append((time.perf_counter() - t0) * 1e3)
    h, w = gray.shape
    print(f"opencv {cv2.__version__} {w}x{h} threads={a.threads}: {statistics.median(ms):.1f} ms/frame "
          f"(median of {a.runs}), {len(faces)} faces  [{path}]")
