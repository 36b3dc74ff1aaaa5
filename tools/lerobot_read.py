#!/usr/bin/env python3
"""Reads a dataset with the real `lerobot` library (LeRobotDataset, offline, pyav video
backend) and prints, as JSON, what a training job would see: the version, episode and frame
counts, every frame's task, and each frame's prompt as openpi's PromptFromLeRobotTask derives it
(`meta.tasks[task_index]`), plus the camera tensors' shapes.

Usage: lerobot_read.py DATASET
"""
import json
import os
import sys

os.environ["HF_HUB_OFFLINE"] = "1"
try:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
except ImportError:  # lerobot < 0.3
    from lerobot.common.datasets.lerobot_dataset import LeRobotDataset


def main():
    root = sys.argv[1]
    ds = LeRobotDataset("local/codegraph-check", root=root, video_backend="pyav")
    tasks, prompts, shapes = [], [], {}
    meta_tasks = ds.meta.tasks
    for i in range(len(ds)):
        item = ds[i]
        tasks.append(item["task"])
        ti = int(item["task_index"])
        # openpi's PromptFromLeRobotTask: tasks[task_index]; lerobot 0.3 keeps a dict
        # {task_index: task}, 0.4 a DataFrame indexed by task.
        if isinstance(meta_tasks, dict):
            prompts.append(meta_tasks[ti])
        else:
            prompts.append(meta_tasks.index[meta_tasks["task_index"] == ti][0])
        if i == 0:
            shapes = {k: list(v.shape) for k, v in item.items() if hasattr(v, "shape") and len(v.shape) == 3}
    print(json.dumps({
        "version": ds.meta.info["codebase_version"],
        "episodes": ds.num_episodes,
        "frames": ds.num_frames,
        "tasks": tasks,
        "prompts": prompts,
        "image_shapes": shapes,
    }))


if __name__ == "__main__":
    main()
