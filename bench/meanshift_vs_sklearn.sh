#!/usr/bin/env bash
# MeanShift on the same 10k clustered 3-D points: `tandem basins` (C++) against
# sklearn.cluster.MeanShift, side by side in one run. Usage: bench/meanshift_vs_sklearn.sh BUILD_DIR
set -euo pipefail
build=${1:-build/default}
tandem="$build/tools/tandem/tandem"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

/usr/bin/python3 - "$work" "$tandem" <<'PY'
import subprocess, sys, time
import numpy as np
import sklearn.cluster

work, tandem = sys.argv[1], sys.argv[2]
rng = np.random.default_rng(0)
centres = np.array([[0.45, 0.20, 0.25], [0.30, -0.15, 0.35], [0.60, 0.0, 0.15], [0.35, 0.25, 0.45]])
sizes = [4000, 3000, 2000, 1000]
spreads = [0.012, 0.02, 0.01, 0.03]
x = np.vstack([c + s * rng.standard_normal((n, 3)) for c, n, s in zip(centres, sizes, spreads)])
path = f"{work}/points.csv"
np.savetxt(path, x, delimiter=",", header="x,y,z", comments="", fmt="%.17g")

print(f"{'case':<24}{'tandem (s)':>12}{'sklearn (s)':>13}{'sklearn / tandem':>18}")
for bin_seeding in (False, True):
    args = [tandem, "basins", "--points", path, "--out", f"{work}/b.json", "--min-support", "1"]
    if bin_seeding:
        args.append("--bin-seeding")
    start = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    ours = time.perf_counter() - start
    start = time.perf_counter()
    sklearn.cluster.MeanShift(bin_seeding=bin_seeding).fit(x)
    theirs = time.perf_counter() - start
    name = "10k points, bin seeding" if bin_seeding else "10k points, all seeds"
    print(f"{name:<24}{ours:>12.3f}{theirs:>13.3f}{theirs / ours:>18.1f}")
PY
