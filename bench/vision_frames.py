#!/usr/bin/python3
"""What a vision policy sees around the person's readiness signals, or around any other kind of
event (docs/results.md "Policies from pixels"): for the first such events of one recorded demo or
rollout (recorded with images), the scene and wrist frames 1 s before, at, and 1 s after the
event, exactly as recorded (no resampling; shown 4x with nearest-neighbour pixels), as one PNG.
Usage: bench/vision_frames.py DATASET DEMO OUT.png [COUNT] [EVENT_KIND (default: signal)]"""
import json
import os
import struct
import sys
import zlib

import h5py
import numpy as np


def write_png(pixels, path):
    height, width, _ = pixels.shape
    raw = b"".join(b"\x00" + pixels[y].tobytes() for y in range(height))

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data +
                struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    with open(path + ".partial", "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) +
                chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))
    os.replace(path + ".partial", path)


def main():
    dataset, demo, out = sys.argv[1:4]
    count = int(sys.argv[4]) if len(sys.argv) > 4 else 3
    kind = sys.argv[5] if len(sys.argv) > 5 else "signal"
    with h5py.File(dataset, "r") as f:
        d = f["data"][demo]
        fps = float(f["data"].attrs["fps"])
        times = d["timestamps"][()]
        events = [e for e in json.loads(d["events"][()]) if e["kind"] == kind][:count]
        if not events:
            sys.exit(f"{dataset}: /data/{demo} has no {kind} events")
        rows = []
        for event in events:
            at = int(np.searchsorted(times, event["t"]))
            picks = [max(0, at - int(fps)), at, min(len(times) - 1, at + int(fps))]
            tiles = []
            for camera in ("scene_image", "wrist_image"):
                for i in picks:
                    tile = np.kron(d["obs"][camera][i], np.ones((4, 4, 1), dtype=np.uint8))
                    tile[:, -2:] = 255  # a white gap between tiles
                    tiles.append(tile)
            rows.append(np.concatenate(tiles, 1))
            print(f"row {len(rows)}: t = {event['t']:.1f} s, {event['detail']}; frames {picks} "
                  "(scene -1 s, 0, +1 s | wrist -1 s, 0, +1 s)")
        sheet = np.concatenate(rows, 0)
    write_png(sheet, out)
    print(f"{sheet.shape[1]} x {sheet.shape[0]} px -> {out}")


if __name__ == "__main__":
    main()
