"""An openpi-protocol client for tandem's server tests, on Debian's python3-msgpack and
python3-websocket. Arrays are packed exactly as openpi_client.msgpack_numpy does (bin keys,
obj.dtype.str, obj.tobytes()), so what passes here passes with openpi's own client.

    openpi_client.py CASE REQUEST.json RESULT.json

CASE is one of pack, unpack, roundtrip, failures, load, health, auth, capacity, idle, stale,
hostile. REQUEST holds the case's inputs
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

def connect(port, timeout=30, api_key=None):
    # the header openpi's WebsocketClientPolicy(host, port, api_key) sends
    header = {"header": [f"Authorization: Api-Key {api_key}"]} if api_key else {}
    ws = websocket.create_connection(f"ws://127.0.0.1:{port}", timeout=timeout, **header)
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
    ws, _ = connect(req["port"], api_key=req.get("api_key"))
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
        # {"obs\xff\xfe": 1}: a key that is not UTF-8, quoted back in the error frame
        "invalid_utf8_key": lambda ws: ws.send_binary(b"\x81\xa5obs\xff\xfe\x01"),
    }
    out = {}
    for name, send in cases.items():
        ws, _ = connect(req["port"])
        send(ws)
        text, code = error_and_close(ws)
        ws.shutdown()  # the close handshake is done: close() would wait 3 s for another
        out[name] = {"text": text, "code": code, "after": good_request(req)}

    # a client that starts a frame and stalls: the first 20 bytes of a 1000-byte payload
    ws, _ = connect(req["port"])
    frame = websocket.ABNF.create_frame(b"\x00" * 1000, websocket.ABNF.OPCODE_BINARY).format()
    ws.sock.send(frame[:20])
    text, code = error_and_close(ws)
    ws.shutdown()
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


def status_of(port, api_key=None):
    """101 when the upgrade succeeds (the connection is closed again), else the HTTP status."""
    try:
        ws, _ = connect(port, api_key=api_key)
    except websocket.WebSocketBadStatusException as e:
        return e.status_code
    ws.close()
    return 101


def case_auth(req):
    return {"none": status_of(req["port"]), "wrong": status_of(req["port"], "not-the-key"),
            "prefix": status_of(req["port"], req["api_key"][:-1]),
            "right": good_request(req)}


def case_capacity(req):
    held = [connect(req["port"])[0] for _ in range(req["max_connections"])]
    over = status_of(req["port"])
    held.pop().close()
    after = None  # the server notices the close asynchronously
    deadline = time.time() + 10
    while after is None and time.time() < deadline:
        try:
            after = good_request(req)
        except websocket.WebSocketBadStatusException:
            time.sleep(0.05)
    for ws in held:
        ws.close()
    return {"over": over, "after": after}


def case_idle(req):
    """Answers every ping (websocket-client does) and sends nothing after one request."""
    ws, _ = connect(req["port"])
    infer(ws, observation(req))
    start, pings, code = time.time(), 0, None
    while time.time() - start < 30:
        try:
            opcode, frame = ws.recv_data_frame(True)
        except websocket.WebSocketConnectionClosedException:
            break
        if opcode == websocket.ABNF.OPCODE_PING:
            pings += 1
        elif opcode == websocket.ABNF.OPCODE_CLOSE:
            code = struct.unpack("!H", frame.data[:2])[0] if len(frame.data) >= 2 else None
            break
    return {"code": code, "pings": pings, "elapsed_s": time.time() - start}


def case_stale(req):
    out = {}
    for name, age_s in [("fresh", 0.0), ("old", 5.0), ("ahead", -5.0), ("absent", None)]:
        extra = {} if age_s is None else {"observation/unix_time_s": time.time() - age_s}
        ws, _ = connect(req["port"])
        ws.send_binary(packb(observation(req, **extra)))
        reply = ws.recv()
        if isinstance(reply, str):
            text, code = error_and_close(ws)
            out[name] = {"text": reply, "code": code}
            ws.shutdown()
        else:
            out[name] = {"shape": list(unpackb(reply)["actions"].shape)}
            ws.close()
    return out


def case_hostile(req):
    """A 50 MB frame: a plain list of 50 million small integers as observation/state."""
    n = 50_000_000
    frame = b"\x81\xb1observation/state\xdd" + struct.pack("!I", n) + b"\x01" * n
    ws, _ = connect(req["port"])
    start = time.perf_counter()
    try:
        ws.send_binary(frame)
    except (BrokenPipeError, ConnectionResetError, websocket.WebSocketConnectionClosedException):
        pass  # the server may close before the whole frame is sent
    text, code = error_and_close(ws)
    elapsed = time.perf_counter() - start
    ws.shutdown()
    return {"text": text, "code": code, "elapsed_s": elapsed, "after": good_request(req)}


def run_concurrently(clients, run):
    """Runs run(0) .. run(clients - 1) on threads at once; the seconds until all are done."""
    threads = [threading.Thread(target=run, args=(c,)) for c in range(clients)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return time.perf_counter() - start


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

    elapsed = run_concurrently(clients, run)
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
         "failures": case_failures, "load": case_load, "health": case_health,
         "auth": case_auth, "capacity": case_capacity, "idle": case_idle, "stale": case_stale,
         "hostile": case_hostile}

if __name__ == "__main__":
    with open(sys.argv[2]) as f:
        request = json.load(f)
    result = CASES[sys.argv[1]](request)
    with open(sys.argv[3], "w") as f:
        json.dump(result, f)
