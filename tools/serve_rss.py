"""Peak RSS of `codegraph serve` per request against the frame size: two LIBERO-style views
of SIDE x SIDE with their int32 instance ids, through serve (release build) to a Python
websockets upstream. Usage: .venv-openpi/bin/python tools/serve_rss.py 512 1024 2048 4096
(`cargo build --release -p codegraph` first). VmHWM is reset between the two requests."""
import os
import subprocess
import sys
import tempfile
import threading
import time
import numpy as np
from openpi_client import msgpack_numpy
from websockets.sync.client import connect
from websockets.sync.server import serve as ws_serve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "codegraph")
PLANNER = os.path.join(ROOT, "planners", "pick_place_twice.py")

def upstream(ws):
    ws.send(msgpack_numpy.packb({}))
    for msg in ws:
        ws.send(msgpack_numpy.packb({"actions": np.zeros((10, 7))}))

srv = ws_serve(upstream, "127.0.0.1", 18020, max_size=None, compression=None)
threading.Thread(target=srv.serve_forever, daemon=True).start()

def status(pid, key):
    for line in open(f"/proc/{pid}/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024

def run(side):
    """One serve process, two requests of the same frame; prints a table row."""
    args = [BIN, "serve", "--listen", "127.0.0.1:18021", "--upstream", "ws://127.0.0.1:18020",
            "--planner", PLANNER, "--max-frame-mb", "1024", "--in-process"]
    if os.environ.get("CODEGRAPH_RSS_STATE_DIR"):  # measure with --state-dir too
        args += ["--state-dir", tempfile.mkdtemp(prefix="codegraph-rss-state-")]
    p = subprocess.Popen(args, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    h = w = side
    img = (np.random.default_rng(0).integers(0, 255, (h, w, 3))).astype(np.uint8)
    ids = np.zeros((h, w), np.int32)
    ids[h//4:h//2, w//4:w//2] = 1
    ids[h//2:3*h//4, w//2:3*w//4] = 2
    objects = [{"id": 1, "label": "cube", "color": "red"}, {"id": 2, "label": "plate", "color": "yellow"}]
    req = {"codegraph/episode": "rss", "observation/image": img, "observation/wrist_image": img.copy(), "observation/state": np.zeros(8),
           "prompt": "pick up the red cube and put it on the yellow plate, then on the green plate",
           "codegraph/segmentation": {"observation/image": {"ids": ids, "objects": objects},
                                      "observation/wrist_image": {"ids": ids, "objects": objects}}}
    frame = msgpack_numpy.packb(req)
    with connect("ws://127.0.0.1:18021", max_size=None, compression=None) as ws:
        ws.recv()
        start = status(p.pid, "VmRSS")
        ws.send(frame)
        first = msgpack_numpy.unpackb(ws.recv())
        first_peak = status(p.pid, "VmHWM")
        base = status(p.pid, "VmRSS")
        open(f"/proc/{p.pid}/clear_refs", "w").write("5")  # resets VmHWM
        ws.send(frame)
        resp = msgpack_numpy.unpackb(ws.recv())
        ok = "actions" in resp and "actions" in first
        peak = status(p.pid, "VmHWM")
    p.kill(); p.wait()
    F = len(frame)
    print(f"| {F/2**20:7.1f} MiB ({side}x{side}) | {start/2**20:6.1f} | {first_peak/2**20:7.1f} | {(first_peak-start)/F:4.2f}x | {base/2**20:6.1f} | {peak/2**20:7.1f} | {(peak-start)/F:4.2f}x | {ok} |")

print("| frame | RSS idle MiB | peak, 1st request | added / frame | RSS after | peak, 2nd request | added / frame (from idle) | answered |")
print("|---|---|---|---|---|---|---|---|")
for side in [int(a) for a in sys.argv[1:]]:
    run(side)
