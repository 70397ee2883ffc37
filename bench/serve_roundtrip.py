"""openpi-style client timing for bench/serve_bench.cpp: PORT REQUESTS -> JSON on stdout.

Builds the observation from the server's observation_shapes (random arrays of each dtype and
shape), sends REQUESTS sequential requests, and reports the client-side total minus the server's
policy_timing.infer_ms; then 4 clients at once for requests/s."""

import json
import os
import sys
import threading
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "serve"))
import openpi_client as client  # noqa: E402


def make_observation(metadata, rng):
    obs = {}
    for key, spec in metadata["observation_shapes"].items():
        if spec["dtype"] == "str":
            obs[key] = "hand over the screwdriver"
        elif spec["dtype"] == "|u1":
            obs[key] = rng.integers(0, 255, size=spec["shape"], dtype=np.uint8)
        else:
            # a robot at rest: position, identity orientation, gripper open (a measured
            # orientation field of its own is the identity quaternion)
            base = [0, 0, 0, 1] if spec["shape"] == [4] else [0.3, 0.0, 0.4, 0, 0, 0, 1, 1]
            obs[key] = np.resize(np.asarray(base, dtype=np.float32), spec["shape"])
    return obs


def timed(port, requests):
    ws, metadata = client.connect(port)
    obs = make_observation(metadata, np.random.default_rng(0))
    totals, infer, server = [], [], []
    for i in range(requests + 10):
        t = time.perf_counter()
        reply = client.infer(ws, obs)
        total = 1000 * (time.perf_counter() - t)
        if i >= 10:
            totals.append(total)
            infer.append(reply["policy_timing"]["infer_ms"])
            server.append(reply["server_timing"]["infer_ms"])
    ws.close()
    return np.asarray(totals), np.asarray(infer), np.asarray(server)


def main():
    port, requests = int(sys.argv[1]), int(sys.argv[2])
    totals, infer, server = timed(port, requests)
    overhead = totals - infer
    # where the overhead goes: on the server outside the policy (decode, checks, filter, encode),
    # and everything else (client packing, websocket, loopback, thread hand-offs)
    server_side = server - infer
    start = time.perf_counter()
    threads = [threading.Thread(target=timed, args=(port, requests)) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    rate = 4 * (requests + 10) / (time.perf_counter() - start)
    print(json.dumps({"total_median_ms": float(np.median(totals)),
                      "infer_median_ms": float(np.median(infer)),
                      "overhead_median_ms": float(np.median(overhead)),
                      "overhead_p90_ms": float(np.percentile(overhead, 90)),
                      "server_side_median_ms": float(np.median(server_side)),
                      "outside_server_median_ms": float(np.median(totals - server)),
                      "requests_per_s_4_clients": rate}))


if __name__ == "__main__":
    main()
