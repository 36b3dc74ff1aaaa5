"""The real openpi client (openpi-client==0.1.2) against `codegraph serve`.

Usage: client.py SCENARIO URL OBSERVATION.msgpack
Prints one JSON document on stdout; exits non-zero when the scenario does not behave.
Scenarios:
  run           ActionChunkBroker(H=10) for 25 ticks: 3 inferences, one action row per tick
  two           two clients at once, each with two inferences
  expect-error  one inference that must raise the server's error
  die           one good inference, then one that must raise (the upstream died)
  garbage       raw websocket frames that are not openpi requests
  auth:KEY      without an api_key the connection is refused (401); with api_key=KEY it works
"""

import json
import sys
import threading

import numpy as np
import websockets.sync.client
from openpi_client import action_chunk_broker, msgpack_numpy, websocket_client_policy


def load(path):
    with open(path, "rb") as f:
        return msgpack_numpy.unpackb(f.read())


def entry(response):
    cg = response["codegraph"]
    return {
        "step": cg["step"],
        "subtask": cg["subtask"],
        "relevant": list(cg["relevant"]),
        "done": cg["done"],
        "timing_ms": {k: float(v) for k, v in cg["timing_ms"].items()},
    }


def run(url, obs):
    policy = websocket_client_policy.WebsocketClientPolicy(url)
    meta = policy.get_server_metadata()
    broker = action_chunk_broker.ActionChunkBroker(policy, action_horizon=10)
    shapes, entries = set(), []
    for _ in range(25):
        out = broker.infer(obs)
        assert isinstance(out["actions"], np.ndarray), type(out["actions"])
        shapes.add(tuple(out["actions"].shape))
        entries.append(entry(out))
    return {
        "metadata": {k: v for k, v in meta.items() if isinstance(v, (str, int, bool, dict))},
        "row_shapes": sorted(list(s) for s in shapes),
        "steps": sorted({e["step"] for e in entries}),
        "last": entries[-1],
    }


def two(url, obs):
    results = [None, None]

    def client(i):
        policy = websocket_client_policy.WebsocketClientPolicy(url)
        steps = []
        for _ in range(2):
            out = policy.infer(obs)
            assert out["actions"].ndim == 2
            steps.append(out["codegraph"]["step"])
        results[i] = steps

    threads = [threading.Thread(target=client, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return {"steps": results}


def expect_error(url, obs, good_first=0):
    policy = websocket_client_policy.WebsocketClientPolicy(url)
    for _ in range(good_first):
        policy.infer(obs)
    try:
        policy.infer(obs)
    except RuntimeError as e:
        return {"error": str(e)}
    raise SystemExit("the inference should have failed")


def garbage(url):
    seen = []
    for frame in [b"\x92\x01", "a text frame", msgpack_numpy.packb([1, 2, 3])]:
        with websockets.sync.client.connect(url, compression=None, max_size=None) as ws:
            ws.recv()  # metadata
            ws.send(frame)
            text = ws.recv()
            try:
                ws.recv()
            except websockets.exceptions.ConnectionClosed as closed:
                code = closed.rcvd.code if closed.rcvd else None
            seen.append({"text": text, "close_code": code})
    return {"replies": seen}


def auth(url, obs, key):
    out = {}
    try:
        websocket_client_policy.WebsocketClientPolicy(url)
        out["without_key"] = "connected"
    except Exception as e:  # websockets' InvalidStatus on HTTP 401
        out["without_key"] = f"{type(e).__name__}: {e}"
    policy = websocket_client_policy.WebsocketClientPolicy(url, api_key=key)
    out["with_key"] = entry(policy.infer(obs))
    return out


def main():
    scenario, url, path = sys.argv[1], sys.argv[2], sys.argv[3]
    obs = load(path)
    if scenario == "run":
        out = run(url, obs)
    elif scenario == "two":
        out = two(url, obs)
    elif scenario == "expect-error":
        out = expect_error(url, obs)
    elif scenario == "die":
        out = expect_error(url, obs, good_first=1)
    elif scenario == "garbage":
        out = garbage(url)
    elif scenario.startswith("auth:"):
        out = auth(url, obs, scenario.split(":", 1)[1])
    else:
        raise SystemExit(f"unknown scenario {scenario}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
