"""Client side of bench/serve_bench.cpp's hardening figures, against a tandem server on PORT:

    serve_hardening.py throughput PORT CLIENTS REQUESTS [processes]
                                                          requests/s with CLIENTS clients at once
                                                          (threads, or a process each)
    serve_hardening.py hostile PORT KIND                  time until a hostile frame is refused
    serve_hardening.py fuzz PORT SECONDS MIN_FRAMES       mutated frames until both bounds are met

Each prints one JSON object on stdout. Frames are packed as openpi's msgpack_numpy does."""

import json
import multiprocessing
import os
import random
import struct
import sys
import threading
import time

import numpy as np
import websocket

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "serve"))
import openpi_client as client  # noqa: E402
from serve_roundtrip import make_observation  # noqa: E402


def client_requests(port, c, requests, start=None):
    """Client c's run: REQUESTS replies; the server's policy time of each (ms)."""
    ws, metadata = client.connect(port)
    obs = make_observation(metadata, np.random.default_rng(c))
    if start is not None:
        start.wait()
    policy_ms = [client.infer(ws, obs)["policy_timing"]["infer_ms"] for _ in range(requests)]
    ws.close()
    return policy_ms


def client_process(port, c, requests, start, answers):
    cpu = time.process_time()
    runs = client_requests(port, c, requests, start)
    answers.put((runs, time.monotonic(), time.process_time() - cpu))


def throughput(port, clients, requests, processes=False):
    """Threads of this process, or one process per client (as robots on their own machines)."""
    for c in range(clients):  # warm-up, one request each
        ws, metadata = client.connect(port)
        client.infer(ws, make_observation(metadata, np.random.default_rng(c)))
        ws.close()
    if processes:
        start, answers = multiprocessing.Barrier(clients + 1), multiprocessing.Queue()
        workers = [multiprocessing.Process(target=client_process,
                                           args=(port, c, requests, start, answers))
                   for c in range(clients)]
        for w in workers:
            w.start()
        start.wait()
        began = time.monotonic()
        runs, ends, cpus = zip(*[answers.get() for _ in workers])
        for w in workers:
            w.join()
        elapsed = max(ends) - began
        cpu = sum(cpus)
    else:
        runs = [None] * clients

        def run(c):
            runs[c] = client_requests(port, c, requests)

        cpu = time.process_time()
        elapsed = client.run_concurrently(clients, run)
        cpu = time.process_time() - cpu
    done = sum(len(r) for r in runs)
    return {"requests_per_s": done / elapsed, "requests": done,
            "policy_ms_median": float(np.median(sum(runs, []))),
            "client_cpu_ms_per_request": 1e3 * cpu / done}


def hostile_frame(kind):
    if kind == "list":  # 50 million small integers under observation/state: a 50 MB frame
        n = 50_000_000
        return b"\x81\xb1observation/state\xdd" + struct.pack("!I", n) + b"\x01" * n
    # a 64 MiB numpy array whose shape fits no field of the policy
    return client.packb({"observation/state": np.ones(64 << 20, dtype=np.uint8)})


def hostile(port, kind):
    payload = hostile_frame(kind)
    wire = websocket.ABNF.create_frame(payload, websocket.ABNF.OPCODE_BINARY).format()
    ws, _ = client.connect(port)
    answer = {}

    def read():
        try:
            opcode, frame = ws.recv_data_frame(True)
            answer["t"] = time.perf_counter()
            answer["text"] = frame.data.decode() if opcode == websocket.ABNF.OPCODE_TEXT else None
        except Exception as e:  # noqa: BLE001 - reported
            answer["t"] = time.perf_counter()
            answer["text"] = f"connection ended: {e}"

    reader = threading.Thread(target=read)
    reader.start()
    start = time.perf_counter()
    try:
        ws.sock.sendall(wire)
    except OSError:
        pass  # the server may close before the whole frame is sent
    sent = time.perf_counter()
    reader.join(60)
    ws.close()
    return {"bytes": len(payload), "refused_after_ms": 1000 * (answer["t"] - start),
            "send_ms": 1000 * (sent - start), "text": answer.get("text")}


def mutate(frame, rng):
    f = bytearray(frame)
    for _ in range(rng.randint(1, 4)):
        if not f:
            break
        at = rng.randrange(len(f))
        op = rng.randrange(6)
        if op == 0:
            f[at] = rng.randrange(256)
        elif op == 1:
            f[at] ^= 1 << rng.randrange(8)
        elif op == 2:
            f.insert(at, rng.randrange(256))
        elif op == 3:
            del f[at]
        elif op == 4:
            del f[at:]
        else:  # a length or count field blown up: 0xdd / 0xdf / 0xc6 with a huge size
            f[at:at + 1] = bytes([rng.choice([0xdd, 0xdf, 0xc6])]) + b"\xff\xff\xff\xf0"
    return bytes(f)


def fuzz(port, seconds, min_frames):
    rng = random.Random(2026)
    ws, metadata = client.connect(port)
    base = client.packb(make_observation(metadata, np.random.default_rng(0)))
    counts = {"frames": 0, "replies": 0, "errors": 0, "closed": 0, "invalid_text": 0}
    start = time.perf_counter()
    while (time.perf_counter() - start < seconds) or counts["frames"] < min_frames:
        frame = mutate(base, rng)
        try:
            ws.send_binary(frame)
            reply = ws.recv()
            counts["frames"] += 1
            if isinstance(reply, str):
                counts["errors"] += 1
                ws.shutdown()
                ws, _ = client.connect(port)
            else:
                counts["replies"] += 1
        except UnicodeDecodeError:  # a text frame that is not UTF-8: a server bug, counted
            counts["frames"] += 1
            counts["invalid_text"] += 1
            ws.shutdown()
            ws, _ = client.connect(port)
        except (websocket.WebSocketException, OSError):
            counts["frames"] += 1
            counts["closed"] += 1
            ws.shutdown()
            ws, _ = client.connect(port)
    ws.close()
    counts["seconds"] = time.perf_counter() - start
    return counts


if __name__ == "__main__":
    mode, port = sys.argv[1], int(sys.argv[2])
    if mode == "throughput":
        out = throughput(port, int(sys.argv[3]), int(sys.argv[4]),
                         len(sys.argv) > 5 and sys.argv[5] == "processes")
    elif mode == "hostile":
        out = hostile(port, sys.argv[3])
    else:
        out = fuzz(port, float(sys.argv[3]), int(sys.argv[4]))
    print(json.dumps(out))
