#!/usr/bin/env python3
"""Fan a `codegraph relabel` run out over a Ray cluster: one Ray task per shard
(`--shard-index i --num-shards n`, each writing a complete sub-dataset), then
`codegraph relabel merge` joins them into the dataset a single process would write.

    pip install -r tools/requirements-ray.txt
    python tools/ray_relabel.py --dataset IN --out OUT --num-shards 8 [--codegraph BIN] \
        [--address auto] -- --segmentation-key observation.ids

Everything after `--` goes to each `codegraph relabel` unchanged. On a multi-node cluster, IN,
OUT and the codegraph binary must be on storage every node sees (NFS, a mounted bucket); the
shards are written to OUT.shards/ and kept, so a failed task can be rerun (a rerun resumes).
Without --address, a local Ray instance is started with --num-cpus CPUs.
"""
import argparse
import pathlib
import shutil
import subprocess
import sys

import ray


@ray.remote(num_cpus=1, max_retries=2)
def relabel_shard(codegraph, dataset, shard_dir, index, count, extra):
    cmd = [codegraph, "relabel", "--dataset", dataset, "--out", shard_dir,
           "--shard-index", str(index), "--num-shards", str(count), *extra]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"shard {index}: {' '.join(cmd)} failed:\n{done.stderr}")
    return shard_dir


def main():
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        extra = argv[argv.index("--") + 1:]
        argv = argv[:argv.index("--")]
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--num-shards", type=int, required=True)
    p.add_argument("--codegraph", default=shutil.which("codegraph") or "codegraph")
    p.add_argument("--address", default=None, help="a Ray cluster address (default: start a local instance)")
    p.add_argument("--num-cpus", type=int, default=2, help="CPUs of the local instance")
    args = p.parse_args(argv)
    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=args.num_cpus, include_dashboard=False)
    out = pathlib.Path(args.out).resolve()
    shard_root = out.with_name(out.name + ".shards")
    shard_root.mkdir(parents=True, exist_ok=True)
    dataset = str(pathlib.Path(args.dataset).resolve())
    codegraph = str(pathlib.Path(args.codegraph).resolve()) if pathlib.Path(args.codegraph).exists() else args.codegraph
    futures = [
        relabel_shard.remote(codegraph, dataset, str(shard_root / f"shard-{i:05d}"), i, args.num_shards, extra)
        for i in range(args.num_shards)
    ]
    shards = ray.get(futures)
    subprocess.run([codegraph, "relabel", "merge", str(out), *shards], check=True)
    print(f"{args.num_shards} shards relabelled on Ray and merged into {out}")


if __name__ == "__main__":
    main()
