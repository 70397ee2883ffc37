#!/usr/bin/python3
"""Training memory and throughput of the vision path (docs/benchmarks.md "Policies from pixels"):
peak RSS of `tandem train` with camera frames in memory vs read on demand, for 100 and 300
Mini-Chair demos with both cameras, and samples/s with 1 and 2 data-parallel ranks.

Usage: bench/vision_data.py BUILD_DIR WORK_DIR [memory,ranks]   (WORK_DIR/demos.h5: 100 demos recorded with
`tandem record --cameras scene,wrist --image-size 64`, bench/vision_quality.sh's; the 300-demo
file repeats them 3 times, which is the same for memory as 300 recordings)."""
import os
import re
import subprocess
import sys
import time

import h5py

build, work = sys.argv[1], sys.argv[2]
parts = sys.argv[3].split(",") if len(sys.argv) > 3 else ["memory", "ranks"]
tandem = os.path.join(build, "tools", "tandem", "tandem")
demos100 = os.path.join(work, "demos.h5")
demos300 = os.path.join(work, "demos300.h5")


def replicate(source, target, times):
    if os.path.exists(target):
        return
    partial = target + ".partial"
    with h5py.File(source, "r") as src, h5py.File(partial, "w") as dst:
        data = dst.create_group("data")
        for k, v in src["data"].attrs.items():
            data.attrs[k] = v
        names = sorted(src["data"].keys(), key=lambda n: int(n.split("_")[1]))
        for r in range(times):
            for n in names:
                i = int(n.split("_")[1]) + r * len(names)
                src.copy(src["data"][n], data, name=f"demo_{i}")
        total = len(names) * times
        data.attrs["total"] = sum(data[f"demo_{i}"]["actions"].shape[0] for i in range(total))
        valid = [f"demo_{i}" for i in range(total) if i % 10 == 9]
        train = [f"demo_{i}" for i in range(total) if i % 10 != 9]
        mask = dst.create_group("mask")
        mask.create_dataset("train", data=[s.encode() for s in train])
        mask.create_dataset("valid", data=[s.encode() for s in valid])
    os.replace(partial, target)


def run(label, args):
    out = os.path.join(work, "runs", label)
    subprocess.run(["rm", "-rf", out], check=True)
    start = time.monotonic()
    proc = subprocess.Popen([tandem, "train", "--out", out] + args, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    output = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.monotonic() - start
    if status != 0:
        sys.exit(f"{label} failed:\n{output}")
    # every report but the first (start-up and the first, cold reads)
    rates = sorted(float(r) for r in re.findall(r"([0-9.]+) samples/s", output)[1:])
    median = rates[len(rates) // 2] if rates else float("nan")
    print(f"{label:44s} peak RSS {usage.ru_maxrss / 1024:7.0f} MiB  wall {wall:6.1f} s  "
          f"median {median:5.1f} samples/s over {len(rates)} reports", flush=True)


vision = ["--config", "configs/dit-vision.yaml", "--set", "train.log_every=5",
          "--set", "train.valid_every=100000", "--set", "train.checkpoint_every=100000"]
if "memory" in parts:
    replicate(demos100, demos300, 3)
    for name, path in (("100", demos100), ("300", demos300)):
        for cache in (0, 512):
            where = "in memory" if cache == 0 else f"cache {cache} MiB"
            run(f"dit-vision {name} demos, frames {where}",
                vision + ["--dataset", path, "--steps", "10", "--set",
                          f"train.image_cache_mb={cache}"])
for ranks in ((1, 2) if "ranks" in parts else ()):
    for cache in (0, 512):
        where = "in memory" if cache == 0 else f"cache {cache} MiB"
        run(f"dit-vision 100 demos, frames {where}, {ranks} rank(s)",
            vision + ["--dataset", demos100, "--steps", "300", "--nproc", str(ranks),
                      "--set", "train.log_every=25", "--set", f"train.image_cache_mb={cache}"])
    run(f"dit-small (state) 100 demos, {ranks} rank(s)",
        ["--config", "configs/dit-small.yaml", "--dataset", demos100, "--steps", "300",
         "--set", "train.log_every=50", "--nproc", str(ranks)])
