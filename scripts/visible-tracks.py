#!/usr/bin/env python3
"""Keep the columns of a tracks CSV that a camera could see: drop the regions of the teeth, tongue,
mouth lining (mucosa), auricles, tragi, scalp and the back and sides of the neck (the catalog's names,
docs/regions.md). Used for the missing-points figures in docs/codec.md.
Usage: scripts/visible-tracks.py TRACKS.csv > VISIBLE.csv"""
import csv
import sys

HIDDEN = ("teeth", "Tongue", "tongue", "mucosa", "auricle", "tragus", "scalp", "Posterior_neck", "lateral_neck")

if len(sys.argv) != 2:
    sys.exit(__doc__.splitlines()[-1])
with open(sys.argv[1], newline="") as f:
    rows = list(csv.reader(f))
if not rows or not rows[0] or rows[0][0] != "frame":
    sys.exit(f"{sys.argv[1]}: line 1: expected a tracks header 'frame,<region>_x,...'")
keep = [i for i, name in enumerate(rows[0]) if not any(part in name for part in HIDDEN)]
out = csv.writer(sys.stdout, lineterminator="\n")
for row in rows:
    out.writerow([row[i] for i in keep])
