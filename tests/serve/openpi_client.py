"""An openpi-protocol client for tandem's server tests, on Debian's python3-msgpack and
python3-websocket. Arrays are packed exactly as openpi_client.msgpack_numpy does (bin keys,
obj.dtype.str, obj.tobytes()), so what passes here passes with openpi's own client.

    openpi_client.py CASE REQUEST.json RESULT.json

CASE is one of pack, unpack, roundtrip, failures, load, health. REQUEST holds the case's inputs
(port, observations); RESULT receives what the C++ test asserts on.
"""

import functools
import json
import socket
import struct
import sys
import threading
import time
import urllib.request

import msgpack
import numpy as np
import websocket


# --- openpi_client.msgpack_numpy, the same wire format ---------------------------------------

def pack_array(obj):
    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind in ("V", "O", "c"):
        raise ValueError(f"Unsupported dtype: {obj.dtype}")
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str,
                b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def unpack_array(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=obj[b"shape"])
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


packb = functools.partial(msgpack.packb, default=pack_array)
unpackb = functools.partial(msgpack.unpackb, object_hook=unpack_array)


# --- helpers ---------------------------------------------------------------------------------

def connect(port, timeout=30):
    ws = websocket.create_connection(f"ws://127.0.0.1:{port}", timeout=timeout)
    metadata = unpackb(ws.recv())
    return ws, metadata


def observation(req, state=None, **extra):
    """The request's state as float32, or `state` as given (any dtype)."""
    obs = {"observation/state": np.asarray(req["state"], dtype=np.float32) if state is None
           else state,
           "prompt": "hand over the screwdriver",
           # the measured orientation [qx, qy, qz, qw] the rotation limit starts from
           "observation/eef_quat": np.array([0.0, 0.0, 0.0, 1.0])}
    obs.update(extra)
    return obs


def infer(ws, obs):
    ws.send_binary(packb(obs))
    reply = ws.recv()
    if isinstance(reply, str):
        raise RuntimeError(f"Error in inference server:\n{reply}")
    return unpackb(reply)


def error_and_close(ws):
    """The server's error text frame and its close code (None when it sent something else)."""
    text, code = None, None
    deadline = time.time() + 30
    while time.time() < deadline:
        try:
            opcode, frame = ws.recv_data_frame(True)
        except websocket.WebSocketConnectionClosedException:
            break
        if opcode == websocket.ABNF.OPCODE_TEXT:
            text = frame.data.decode()
        elif opcode == websocket.ABNF.OPCODE_CLOSE:
            code = struct.unpack("!H", frame.data[:2])[0] if len(frame.data) >= 2 else None
            break
    return text, code


def describe(value):
    if isinstance(value, np.ndarray):
        return {"dtype": value.dtype.str, "shape": list(value.shape),
                "values": value.astype(np.float64).ravel().tolist()}
    if isinstance(value, np.generic):
        return {"scalar": value.item(), "dtype": value.dtype.str}
    if isinstance(value, dict):
        return {k: describe(v) for k, v in value.items()}
    if isinstance(value, bytes):
        return {"bytes": value.hex()}
    return value


# --- cases -----------------------------------------------------------------------------------

def case_pack(req):
    """A message with every kind of value openpi clients send, for the decoder test."""
    msg = {"observation/state": np.arange(6, dtype=np.float32).reshape(2, 3) / 4,
           "observation/image": (np.arange(2 * 3 * 4 * 3) % 256).astype(np.uint8).reshape(2, 3, 4, 3),
           "prompt": "pick up the leg",
           "nested": {"gain": np.float32(0.5), "count": np.int64(7), "flag": True,
                      "f64": np.array([1.5, -2.25], dtype=np.float64)},
           "empty": np.zeros((0, 8), dtype=np.float32)}
    return {"hex": packb(msg).hex()}


def case_unpack(req):
    return describe(unpackb(bytes.fromhex(req["hex"])))


def case_roundtrip(req):
    ws, metadata = connect(req["port"])
    reply = infer(ws, observation(req))
    ws.close()
    actions = reply["actions"]
    return {"metadata": describe(metadata), "dtype": actions.dtype.str,
            "shape": list(actions.shape), "actions": actions.tolist(),
            "keys": sorted(reply.keys()), "policy_infer_ms": reply["policy_timing"]["infer_ms"],
            "server_infer_ms": reply["server_timing"]["infer_ms"], "tandem": describe(reply["tandem"])}


def good_request(req):
    ws, _ = connect(req["port"])
    reply = infer(ws, observation(req))
    ws.close()
    return list(reply["actions"].shape)


def case_failures(req):
    state = np.asarray(req["state"], dtype=np.float32)
    nan_state = state.copy()
    nan_state[-1, 0] = np.nan
    big = np.zeros(req["too_large_bytes"], dtype=np.uint8)
    cases = {
        "malformed": lambda ws: ws.send_binary(b"\x85\xa3abc\xc1garbage"),
        "wrong_dtype": lambda ws: ws.send_binary(packb(observation(req, state.astype(np.int64)))),
        "wrong_shape": lambda ws: ws.send_binary(packb(observation(req, state[:1]))),
        "missing_key": lambda ws: ws.send_binary(packb({"prompt": "no state"})),
        "nan": lambda ws: ws.send_binary(packb(observation(req, nan_state))),
        "too_large": lambda ws: ws.send_binary(packb(observation(req, big=big))),
        "text_frame": lambda ws: ws.send("{\"observation/state\": []}"),
        "not_a_map": lambda ws: ws.send_binary(packb([1, 2, 3])),
    }
    out = {}
    for name, send in cases.items():
        ws, _ = connect(req["port"])
        send(ws)
        text, code = error_and_close(ws)
        ws.close()
        out[name] = {"text": text, "code": code, "after": good_request(req)}

    # a client that starts a frame and stalls: the first 20 bytes of a 1000-byte payload
    ws, _ = connect(req["port"])
    frame = websocket.ABNF.create_frame(b"\x00" * 1000, websocket.ABNF.OPCODE_BINARY).format()
    ws.sock.send(frame[:20])
    text, code = error_and_close(ws)
    ws.close()
    out["stall"] = {"text": text, "code": code, "after": good_request(req)}

    # a client that disconnects halfway through a request
    ws, _ = connect(req["port"])
    payload = packb(observation(req))
    frame = websocket.ABNF.create_frame(payload, websocket.ABNF.OPCODE_BINARY).format()
    ws.sock.send(frame[: len(frame) // 2])
    ws.sock.shutdown(socket.SHUT_RDWR)
    ws.sock.close()
    out["disconnect"] = {"after": good_request(req)}
    return out


def case_load(req):
    clients, requests = req["clients"], req["requests"]
    results = [None] * clients

    def run(c):
        failures, ordered, own = 0, True, True
        try:
            ws, _ = connect(req["port"])
        except Exception as e:  # noqa: BLE001 - every failure is counted
            results[c] = {"failures": requests, "ordered": False, "own": False, "error": str(e)}
            return
        latencies = []
        for i in range(requests):
            state = np.asarray(req["state"], dtype=np.float32).copy()
            x = -0.6 + 0.35 * c + 0.0002 * i  # each client's robot stands somewhere else
            state[:, 0] = x
            try:
                t = time.perf_counter()
                reply = infer(ws, observation(req, state))
                latencies.append(time.perf_counter() - t)
                ordered &= int(reply["tandem"]["request"]) == i + 1
                own &= abs(float(reply["actions"][0, 0]) - x) < 0.1
            except Exception:  # noqa: BLE001
                failures += 1
        ws.close()
        results[c] = {"failures": failures, "ordered": bool(ordered), "own": bool(own),
                      "median_ms": 1000 * float(np.median(latencies)) if latencies else -1}

    threads = [threading.Thread(target=run, args=(c,)) for c in range(clients)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - start
    return {"clients": results, "requests_per_s": clients * requests / elapsed}


def case_health(req):
    with urllib.request.urlopen(f"http://127.0.0.1:{req['port']}/healthz", timeout=10) as r:
        body = r.read().decode()
        status = r.status
    ws, metadata = connect(req["port"])
    reply = infer(ws, observation(req))
    ws.close()
    return {"status": status, "body": body, "shape": list(reply["actions"].shape),
            "version": metadata["tandem_version"]}


CASES = {"pack": case_pack, "unpack": case_unpack, "roundtrip": case_roundtrip,
         "failures": case_failures, "load": case_load, "health": case_health}

if __name__ == "__main__":
    with open(sys.argv[2]) as f:
        request = json.load(f)
    result = CASES[sys.argv[1]](request)
    with open(sys.argv[3], "w") as f:
        json.dump(result, f)
