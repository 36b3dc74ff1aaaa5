#!/usr/bin/env python3
"""Reads a LeRobot dataset (v2.1 or v3.0) with pyarrow, as lerobot and openpi do, and checks
that it is consistent: info.json totals, the `huggingface` features metadata of every data file,
task tables, episode tables, index columns, and every frame's task string.

Usage: lerobot_check.py DATASET [--expect-tasks FILE.json]
Prints one JSON summary on stdout: {"version", "episodes", "frames", "tasks", "frame_tasks"}.
With --expect-tasks (a JSON list of each frame's expected task string), fails unless they match.
"""
import json
import pathlib
import sys

import pyarrow.parquet as pq


def fail(msg):
    print(f"lerobot_check: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    root = pathlib.Path(sys.argv[1])
    expect = None
    if "--expect-tasks" in sys.argv:
        expect = json.loads(pathlib.Path(sys.argv[sys.argv.index("--expect-tasks") + 1]).read_text())
    info = json.loads((root / "meta/info.json").read_text())
    version = info["codebase_version"]
    features = info["features"]
    if version == "v2.1":
        tasks = {}
        for line in (root / "meta/tasks.jsonl").read_text().splitlines():
            row = json.loads(line)
            tasks[row["task_index"]] = row["task"]
        episodes = [json.loads(l) for l in (root / "meta/episodes.jsonl").read_text().splitlines()]
        stats = [json.loads(l) for l in (root / "meta/episodes_stats.jsonl").read_text().splitlines()]
        if len(stats) != len(episodes):
            fail("episodes_stats.jsonl and episodes.jsonl differ in length")
        files = []
        for ep in episodes:
            chunk = ep["episode_index"] // info["chunks_size"]
            files.append(root / info["data_path"].format(episode_chunk=chunk, episode_index=ep["episode_index"]))
            for key, f in features.items():
                if f["dtype"] == "video":
                    v = root / info["video_path"].format(episode_chunk=chunk, video_key=key, episode_index=ep["episode_index"])
                    if not v.is_file():
                        fail(f"missing video {v}")
        lengths = [ep["length"] for ep in episodes]
    elif version == "v3.0":
        t = pq.read_table(root / "meta/tasks.parquet")
        meta = json.loads(t.schema.metadata[b"pandas"])
        if meta["index_columns"] != ["task"]:
            fail("tasks.parquet is not indexed by task")
        tasks = dict(zip(t.column("task_index").to_pylist(), t.column("task").to_pylist()))
        if list(tasks) != sorted(tasks):
            fail("tasks.parquet is not ordered by task_index")
        eps = pq.read_table(sorted((root / "meta/episodes").glob("*/*.parquet"))[0]).to_pylist()
        files = sorted({root / info["data_path"].format(chunk_index=e["data/chunk_index"], file_index=e["data/file_index"]) for e in eps})
        lengths = [e["length"] for e in eps]
        for e in eps:
            for key, f in features.items():
                if f["dtype"] == "video":
                    v = root / info["video_path"].format(video_key=key, chunk_index=e[f"videos/{key}/chunk_index"], file_index=e[f"videos/{key}/file_index"])
                    if not v.is_file():
                        fail(f"missing video {v}")
        json.loads((root / "meta/stats.json").read_text())
    else:
        fail(f"unsupported version {version}")
    frame_tasks = []
    index = 0
    for f in files:
        table = pq.read_table(f)
        hf = json.loads(table.schema.metadata[b"huggingface"])["info"]["features"]
        want = [k for k, v in features.items() if v["dtype"] != "video"]
        if list(hf) != want or table.column_names != want:
            fail(f"{f}: columns {table.column_names} / hf features {list(hf)}, expected {want}")
        for row in table.select(["index", "task_index"]).to_pylist():
            if row["index"] != index:
                fail(f"{f}: index {row['index']}, expected {index}")
            index += 1
            frame_tasks.append(tasks[row["task_index"]])
    if index != info["total_frames"] or index != sum(lengths):
        fail(f"{index} frames, info says {info['total_frames']}, episodes say {sum(lengths)}")
    if len(lengths) != info["total_episodes"] or len(tasks) != info["total_tasks"]:
        fail("totals in info.json do not match")
    if expect is not None and expect != frame_tasks:
        bad = next(i for i, (a, b) in enumerate(zip(expect + [None] * len(frame_tasks), frame_tasks)) if a != b)
        fail(f"frame {bad}: task {frame_tasks[bad]!r}, expected {expect[bad] if bad < len(expect) else None!r}")
    print(json.dumps({"version": version, "episodes": len(lengths), "frames": index, "tasks": len(tasks), "frame_tasks": frame_tasks}))


if __name__ == "__main__":
    main()
