#!/usr/bin/python3
"""Where the gripper closes relative to the nearest item, for grasps that held it and grasps that
missed (docs/results.md "Policies from pixels"): for every closure in a recorded dataset or a
rollout record (the gripper action crossing below 0.5), the offset from the tool centre point
(eef_pos) to the nearest item's position at the moment of closing, split by what the closure did,
as the robot's own fingers tell it one second in (or at reopening): "held" (the fingers stopped on
something, opening >= 0.05), "missed" (they closed on nothing, or the simulator logged a
grasp-miss when the gripper reopened), "brief" (reopened within 0.5 s, no miss logged) or "far"
(no item within 8 cm), and by where the item was: "tray" (within 5 cm of where the episode
started it), "take-back" (within 10 cm of one of the person's hands after the person's latest
signal was "handing back"), "hand-over" (in a hand otherwise: the item just delivered) or
"elsewhere". Prints the median and 90th percentile of |dx|, |dy|, |dz| per outcome and place,
in mm.
Usage: bench/grasp_offsets.py FILE.h5 [FILE.h5 ...]"""
import json
import sys

import h5py
import numpy as np

NEAR = 0.08  # m: the simulator's radius for "closed next to an item" (src/sim/env.cpp)
AT_TRAY = 0.05  # m: an item this close to its position at the episode's start is in its tray
IN_HAND = 0.10  # m: an item this close to a hand is held by the person (the grip: ~7 cm)
EMPTY = 0.05  # finger opening below which the fingers met nothing (a screwdriver stops them at ~0.22)
PLACES = ("tray", "take-back", "hand-over", "elsewhere")


def closures(demo):
    """(frame of closing, frame of reopening or None) for each closure of one episode."""
    closed = demo["actions"][:, -1] < 0.5
    out, start = [], None
    for i, c in enumerate(closed):
        if c and start is None:
            start = i
        elif not c and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, None))
    return out


def classify(demo, fps):
    obs = demo["obs"]
    items = sorted(k for k in obs if k.endswith("_pos") and not k.startswith(("eef", "hand_")))
    tcp = obs["eef_pos"][()]
    positions = np.stack([obs[k][()] for k in items], 1)  # frames x items x 3
    times = demo["timestamps"][()]
    hands = np.stack([obs["hand_left_pos"][()], obs["hand_right_pos"][()]], 1)
    opening = obs["gripper"][()].reshape(-1)
    events = json.loads(demo["events"][()])
    misses = [e["t"] for e in events if e["kind"] == "grasp-miss"]
    signals = [(e["t"], e["detail"]) for e in events if e["kind"] == "signal"]
    rows = []
    for start, end in closures(demo):
        offsets = positions[start] - tcp[start]
        nearest = int(np.argmin(np.linalg.norm(offsets, axis=1)))
        if np.linalg.norm(offsets[nearest]) > NEAR:
            rows.append(("far", offsets[nearest]))
            continue
        stop = end if end is not None else len(times) - 1
        later = min(stop, start + int(fps))  # one second into the closure, or its end
        reopened = times[end] if end is not None else None
        logged = reopened is not None and any(abs(t - reopened) <= 1.5 / fps for t in misses)
        settled = later - start >= fps / 2
        outcome = ("missed" if logged or (settled and opening[later] < EMPTY) else
                   "held" if settled else "brief")
        item = positions[start, nearest]
        latest = [d for t, d in signals if t <= times[start]]
        place = ("tray" if np.linalg.norm(item - positions[0, nearest]) < AT_TRAY else
                 "elsewhere" if np.linalg.norm(hands[start] - item, axis=1).min() >= IN_HAND else
                 "take-back" if latest and latest[-1].endswith("handing back") else "hand-over")
        rows.append((f"{outcome}, {place}", offsets[nearest]))
    return rows


def main():
    for path in sys.argv[1:]:
        with h5py.File(path, "r") as f:
            fps = float(f["data"].attrs["fps"])
            rows = [r for name in f["data"] for r in classify(f["data"][name], fps)]
        print(f"{path}: {len(rows)} closures")
        outcomes = [f"{o}, {p}" for o in ("held", "missed", "brief") for p in PLACES] + ["far"]
        for outcome in outcomes:
            picked = np.array([o for kind, o in rows if kind == outcome]).reshape(-1, 3)
            if not len(picked):
                continue
            a = 1000 * np.abs(picked)
            med, p90 = np.median(a, 0), np.percentile(a, 90, 0)
            print(f"  {outcome:18s} {len(picked):4d}  |dx| |dy| |dz| median {med[0]:5.1f} "
                  f"{med[1]:5.1f} {med[2]:5.1f} mm, 90th percentile {p90[0]:5.1f} {p90[1]:5.1f} "
                  f"{p90[2]:5.1f} mm; dz mean {1000 * picked[:, 2].mean():+5.1f} mm")


if __name__ == "__main__":
    main()
