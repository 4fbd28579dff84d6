#!/usr/bin/env python3
"""marionette's godfather recognition beside OpenCV's, on the same protocol
as host/src/faces/tests.rs (docs/faces.md): ORL s1-s20 of ../shared, each
split enrols 10 people from images 1-5 and probes their images 6-10 (50
probes) and all images of the other 10 (100 strangers).

- marionette: `faces enrol --crop` and `faces identify --crop --json`, its own
  calibrated threshold (nothing chosen on the probes), by default and with
  the paper's eigenfaces (`--method eigen`).
- OpenCV (cv2.face, from opencv-contrib-python): EigenFaceRecognizer,
  FisherFaceRecognizer and LBPHFaceRecognizer with their defaults; closed set
  (nearest person), and open set with the best threshold that names at most
  3 % of the strangers, chosen on these very probes (OpenCV has no rule).

    python3 -m venv /tmp/cv && /tmp/cv/bin/pip install numpy opencv-contrib-python-headless==4.14.0.94
    cargo build --release && /tmp/cv/bin/python tests/eval/faces_opencv.py target/release/marionette
"""
import json, os, subprocess, sys, tempfile

import cv2
import numpy as np

# The splits of host/src/faces/tests.rs (SPLITS), as enrolled people.
SPLITS = [
    [1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
    [11, 12, 13, 14, 15, 16, 17, 18, 19, 20],
    [2, 4, 5, 6, 8, 9, 11, 12, 18, 19],
    [1, 3, 5, 6, 9, 12, 13, 14, 15, 17],
    [2, 3, 4, 6, 7, 9, 14, 15, 16, 18],
    [3, 4, 6, 7, 8, 9, 10, 14, 17, 19],
    [2, 4, 5, 8, 9, 10, 11, 16, 18, 19],
]
MAX_STRANGERS = 0.03

binary = os.path.realpath(sys.argv[1] if len(sys.argv) > 1 else "target/release/marionette")
here = os.path.dirname(os.path.realpath(__file__))
shared = os.path.realpath(os.environ.get("MARIONETTE_SHARED", os.path.join(here, "../../../shared")))
orl = os.path.join(shared, "identities/orl")


def path(p, i):
    return os.path.join(orl, f"s{p}/{i}.pgm")


def probes(enrolled):
    strangers = [p for p in range(1, 21) if p not in enrolled]
    return [(p, path(p, i)) for p in enrolled for i in range(6, 11)] + [(None, path(p, i)) for p in strangers for i in range(1, 11)]


def score(named):
    """named: per probe (truth, name or None). Returns (named right, strangers named)."""
    right = sum(1 for t, n in named if t is not None and n == t)
    false = sum(1 for t, n in named if t is None and n is not None)
    return right, false


def marionette(enrolled, method):
    with tempfile.TemporaryDirectory() as d:
        db = os.path.join(d, "g.db")
        for p in enrolled:
            subprocess.run([binary, "faces", "enrol", "--db", db, f"s{p}", "--crop", "--method", method] + [path(p, i) for i in range(1, 6)],
                           check=True, capture_output=True)
        ps = probes(enrolled)

        def names(extra):
            out = subprocess.run([binary, "faces", "identify", "--db", db, "--crop", "--json"] + extra + [f for _, f in ps],
                                 check=True, capture_output=True, text=True).stdout.splitlines()
            found = [json.loads(l)["faces"][0]["name"] for l in out]
            return score([(t, None if n is None else int(n[1:])) for (t, _), n in zip(ps, found)])

        # Closed set: a threshold nothing exceeds names the nearest person.
        return names(["--threshold", "1e9"])[0], *names([])


def opencv(make, enrolled):
    images = [cv2.imread(path(p, i), cv2.IMREAD_GRAYSCALE) for p in enrolled for i in range(1, 6)]
    labels = np.array([p for p in enrolled for i in range(1, 6)], dtype=np.int32)
    r = make()
    r.train(images, labels)
    results = [(t, *r.predict(cv2.imread(f, cv2.IMREAD_GRAYSCALE))) for t, f in probes(enrolled)]
    closed = sum(1 for t, l, _ in results if t is not None and l == t)
    # The best threshold on these probes that names at most 3 % of the strangers.
    stranger = sorted(d for t, _, d in results if t is None)
    allowed = int(MAX_STRANGERS * len(stranger))
    threshold = stranger[allowed]  # names d < threshold: `allowed` strangers at most
    right = sum(1 for t, l, d in results if t is not None and l == t and d < threshold)
    false = sum(1 for t, _, d in results if t is None and d < threshold)
    return closed, right, false


rows = {"marionette (own threshold)": [], "marionette --method eigen (own threshold)": [], "Eigen": [], "Fisher": [], "LBPH": []}
makers = {"Eigen": cv2.face.EigenFaceRecognizer_create, "Fisher": cv2.face.FisherFaceRecognizer_create,
          "LBPH": cv2.face.LBPHFaceRecognizer_create}
for enrolled in SPLITS:
    rows["marionette (own threshold)"].append(marionette(enrolled, "fisher"))
    rows["marionette --method eigen (own threshold)"].append(marionette(enrolled, "eigen"))
    for name, make in makers.items():
        rows[name].append(opencv(make, enrolled))
    print(f"split {enrolled}: " + ", ".join(f"{k} {v[-1][1]}/50 named, {v[-1][2]}/100 strangers" for k, v in rows.items()), flush=True)

n = len(SPLITS)
print(f"\n| recogniser | closed set | open set: named right | strangers named |")
print("|---|---|---|---|")
for name, v in rows.items():
    closed = f"{100 * sum(r[0] for r in v) / (50 * n):.1f} %"
    print(f"| {name} | {closed} | {100 * sum(r[1] for r in v) / (50 * n):.1f} % | {100 * sum(r[2] for r in v) / (100 * n):.1f} % |")
print(f"\nOpenCV's open-set threshold is chosen on the probes (<= {MAX_STRANGERS:.0%} strangers named); marionette's is calibrated on the enrolment.")
