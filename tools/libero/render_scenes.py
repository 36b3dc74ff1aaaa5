#!/usr/bin/env python3
"""Render LIBERO scenes for CodeGraph's relation benchmark (`codegraph relations DIR`).

For each task of a suite and each of its first official initial states, three kinds of scene:

- `initial`: the official initial state, as LIBERO loads it;
- `goal`: the same with the task's `On`/`In` goals applied: each goal's subject is dropped onto
  (or into) its target and the physics settles it;
- `moved`: the same with one movable object dropped onto another object that can carry it
  (a seeded choice among the scene's supports and containers).

Every scene is written as a directory: `scene.json` (the task, every object with its instance
id, both cameras' calibration in the robot base frame, and the ground truth), and per view
(`agentview`, `wrist`) the upright RGB image, the instance ids (16-bit PNG, 0 = background) and
the metric depth (16-bit PNG, millimetres, 0 = no reading).

Ground truth is LIBERO's own predicates (`libero.libero.envs.predicates`): `On(a, b)` and
`In(a, b)` for every ordered pair of objects and fixtures; a goal region (a site such as
`wooden_cabinet_1_top_region` or `flat_stove_1_cook_region`) counts for the object that carries
it. Pairs in contact with the subject above the support that `On` rejects (LIBERO's `On` also
wants the centres within 3 cm) are listed as `ambiguous`: the benchmark scores neither way on
them.

Facts this relies on (checked by projecting each object's position onto its mask): MuJoCo
renders bottom-up, so the upright image is `img[::-1]`, and robosuite's intrinsics and
`get_camera_extrinsic_matrix` (world_from_camera, OpenCV axes) describe that upright image.

Run with `MUJOCO_GL=egl` (or `osmesa`) on a machine without a display, e.g.

    MUJOCO_GL=egl python tools/libero/render_scenes.py --suite libero_90 --out scenes/libero_90
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

# LIBERO's view names -> the names CodeGraph's views get (the wrist view is marked as such).
CAMERAS = {"agentview": "agentview", "robot0_eye_in_hand": "wrist"}
# The gripper's instance (its name contains this); every instance that is neither one of
# LIBERO's objects nor one of its fixtures is the robot (arm, mount, base) and left out.
GRIPPER_MARK = "Gripper"
# Physics steps after an object is dropped (robosuite's sim runs at 500 Hz: 1.5 s).
SETTLE_STEPS = 750
SCENE_VERSION = 1


def label_of(name: str) -> str:
    """`alphabet_soup_1` -> `alphabet soup`: what a segmenter would call the object."""
    return re.sub(r"_\d+$", "", name).replace("_", " ")


def upright(img: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(img[::-1])


def ids_rgb(ids: np.ndarray) -> np.ndarray:
    """Instance ids as CodeGraph's id images carry them: RGB, id = R + 256 G + 65536 B."""
    ids = ids.astype(np.uint32)
    return np.stack([ids & 255, (ids >> 8) & 255, (ids >> 16) & 255], axis=-1).astype(np.uint8)


class Scene:
    """One LIBERO env at one task, with the helpers that move objects and read the truth."""

    def __init__(self, suite, task_index: int, size: int):
        from libero.libero import get_libero_path
        from libero.libero.envs import OffScreenRenderEnv

        self.task = suite.get_task(task_index)
        bddl = os.path.join(get_libero_path("bddl_files"), self.task.problem_folder, self.task.bddl_file)
        self.wrapper = OffScreenRenderEnv(
            bddl_file_name=bddl,
            camera_heights=size,
            camera_widths=size,
            camera_segmentations="instance",
            camera_depths=True,
        )
        self.wrapper.seed(0)
        self.wrapper.reset()
        self.env = self.wrapper.env
        self.init_states = suite.get_task_init_states(task_index)
        self.instances = list(self.env.model.instances_to_ids.keys())

    def close(self):
        self.wrapper.close()

    # -- state ------------------------------------------------------------------------------

    def set_init(self, k: int):
        """Official initial state `k`, settled: LIBERO's states hold objects a little above
        their supports (openpi's client waits 10 control steps for them to fall)."""
        self.wrapper.set_init_state(self.init_states[k])
        self.settle()

    def settle(self):
        """Runs the physics with the robot held where it is (without its controller the arm
        would fall onto the table)."""
        robot = self.env.robots[0]
        qpos = list(robot._ref_joint_pos_indexes) + list(getattr(robot, "_ref_gripper_joint_pos_indexes", []))
        qvel = list(robot._ref_joint_vel_indexes) + list(getattr(robot, "_ref_gripper_joint_vel_indexes", []))
        data = self.env.sim.data
        held = np.array(data.qpos[qpos])
        for _ in range(SETTLE_STEPS):
            self.env.sim.step()
            data.qpos[qpos] = held
            data.qvel[qvel] = 0.0
        self.env.sim.forward()

    def body_pos(self, name: str) -> np.ndarray:
        return np.array(self.env.sim.data.body_xpos[self.env.obj_body_id[name]])

    def top_z(self, name: str) -> float:
        """The highest point of `name`'s geoms, world frame."""
        box = self.aabb(name, np.eye(4))
        return float(box[1][2]) if box else float(self.body_pos(name)[2])

    def aabb(self, name: str, base_from_world: np.ndarray) -> list | None:
        """`name`'s axis-aligned box in the robot base frame, from its geoms' own boxes."""
        model, data = self.env.sim.model, self.env.sim.data
        raw = getattr(model, "_model", model)
        geoms = self.env.model.instances_to_ids.get(name, {}).get("geom", [])
        corners = []
        for g in geoms:
            centre, half = raw.geom_aabb[g][:3], raw.geom_aabb[g][3:]
            rot = np.array(data.geom_xmat[g]).reshape(3, 3)
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        local = centre + half * np.array([sx, sy, sz])
                        world = data.geom_xpos[g] + rot @ local
                        corners.append((base_from_world @ np.append(world, 1.0))[:3])
        if not corners:
            return None
        corners = np.array(corners)
        return [corners.min(axis=0).round(4).tolist(), corners.max(axis=0).round(4).tolist()]

    def touching(self, a: str, b: str) -> bool:
        """Whether any geom of instance `a` is in contact with one of `b` (robosuite's own
        `check_contact` fails on models whose contact geoms it did not record)."""
        geoms = self.env.model.instances_to_ids
        ga, gb = set(geoms.get(a, {}).get("geom", [])), set(geoms.get(b, {}).get("geom", []))
        data = self.env.sim.data
        for i in range(data.ncon):
            c = data.contact[i]
            if (c.geom1 in ga and c.geom2 in gb) or (c.geom1 in gb and c.geom2 in ga):
                return True
        return False

    def drop(self, subject: str, target_xyz: np.ndarray) -> bool:
        """Puts `subject` (a free object) above `target_xyz` upright and lets it fall."""
        obj = self.env.get_object(subject)
        joints = getattr(obj, "joints", [])
        if not joints:
            return False
        qpos = np.concatenate([target_xyz, [1.0, 0.0, 0.0, 0.0]])
        self.env.sim.data.set_joint_qpos(joints[-1], qpos)
        self.env.sim.data.set_joint_qvel(joints[-1], np.zeros(6))
        self.env.sim.forward()
        self.settle()
        return True

    def place_on(self, subject: str, target: str) -> bool:
        """Drops `subject` onto or into `target` (an object, a fixture or a region site)."""
        if target in self.env.object_sites_dict:
            xyz = np.array(self.env.sim.data.get_site_xpos(target))
        else:
            xyz = self.body_pos(target)
            xyz[2] = self.top_z(target)
        height = self.top_z(subject) - self.body_pos(subject)[2]
        xyz[2] += max(height, 0.02) + 0.02
        return self.drop(subject, xyz)

    def apply_goal(self) -> list:
        """Applies the task's `On`/`In` goals; returns the ones it could apply."""
        applied = []
        for state in self.env.parsed_problem["goal_state"]:
            if len(state) == 3 and state[0].lower() in ("on", "in"):
                if self.place_on(state[1], state[2]):
                    applied.append(list(state))
        return applied

    # -- truth ------------------------------------------------------------------------------

    def carrier(self, name: str) -> str | None:
        """The instance that `name` is or belongs to (a region site belongs to its parent)."""
        if name in self.instances:
            return name
        state = self.env.object_states_dict.get(name)
        parent = getattr(state, "parent_name", None)
        return parent if parent in self.instances else None

    def truth(self, objects: list) -> tuple[list, list]:
        from libero.libero.envs.predicates import eval_predicate_fn

        states = self.env.object_states_dict
        self.unevaluated = []
        names = {o["name"] for o in objects}
        relations, ambiguous = set(), set()
        for a in names:
            for b_name, b_state in states.items():
                b = self.carrier(b_name)
                if b is None or b == a or b not in names or a not in states:
                    continue
                for rel in ("on", "in"):
                    if rel == "in" and b_name == b and not hasattr(self.env.get_object(b), "in_box"):
                        continue  # LIBERO's In needs a container's box: `b` is none
                    try:
                        holds = eval_predicate_fn(rel, states[a], b_state)
                    except (AttributeError, NotImplementedError) as e:
                        # A state type without the predicate's geometry: say so, never guess.
                        self.unevaluated.append({"src": a, "rel": rel, "dst": b_name, "why": repr(e)})
                        continue
                    if holds:
                        relations.add((a, rel, b))
        # A pair both `on` and `in` (two regions of one fixture: the bowl on the cabinet is
        # also inside its top drawer's region box): on when its body is above the carrier's top.
        for a, _, b in [r for r in relations if r[1] == "on"]:
            if (a, "in", b) in relations:
                above = self.body_pos(a)[2] >= self.top_z(b) - 0.01
                relations.discard((a, "in", b) if above else (a, "on", b))
        for a in names:
            for b in names:
                if a == b or (a, "on", b) in relations or (a, "in", b) in relations:
                    continue
                if b in self.env.objects_dict or b in self.env.fixtures_dict:
                    if self.touching(a, b) and self.body_pos(a)[2] > self.body_pos(b)[2]:
                        ambiguous.add((a, b))
        to_json = lambda t: {"src": t[0], "rel": t[1], "dst": t[2]}
        return (
            [to_json(r) for r in sorted(relations)],
            [{"src": a, "dst": b} for a, b in sorted(ambiguous)],
        )

    # -- views ------------------------------------------------------------------------------

    def write(self, out: Path, meta: dict):
        from robosuite.utils import camera_utils as cu

        out.mkdir(parents=True, exist_ok=True)
        obs = self.env._get_observations(force_update=True)
        sim = self.env.sim
        base = sim.model.body_name2id("robot0_base")
        world_from_base = np.eye(4)
        world_from_base[:3, :3] = np.array(sim.data.body_xmat[base]).reshape(3, 3)
        world_from_base[:3, 3] = sim.data.body_xpos[base]
        base_from_world = np.linalg.inv(world_from_base)
        views, seen = [], set()
        for cam, view in CAMERAS.items():
            rgb = upright(obs[f"{cam}_image"])
            ids = upright(obs[f"{cam}_segmentation_instance"][..., 0]).astype(np.uint16)
            depth_m = upright(cu.get_real_depth_map(sim, obs[f"{cam}_depth"])[..., 0])
            h, w = ids.shape
            k = cu.get_camera_intrinsic_matrix(sim, cam, h, w)
            world_from_camera = cu.get_camera_extrinsic_matrix(sim, cam)
            base_from_camera = base_from_world @ world_from_camera
            depth_mm = np.clip(np.round(depth_m * 1000.0), 0, 65535).astype(np.uint16)
            Image.fromarray(rgb).save(out / f"{view}_rgb.png")
            Image.fromarray(ids_rgb(ids)).save(out / f"{view}_ids.png")
            Image.fromarray(depth_mm).save(out / f"{view}_depth.png")
            seen.update(int(i) for i in np.unique(ids) if i > 0)
            views.append(
                {
                    "name": view,
                    "wrist": view == "wrist",
                    "rgb": f"{view}_rgb.png",
                    "ids": f"{view}_ids.png",
                    "depth_mm": f"{view}_depth.png",
                    "camera": {
                        "intrinsics": {
                            "width": w,
                            "height": h,
                            "fx": float(k[0, 0]),
                            "fy": float(k[1, 1]),
                            "cx": float(k[0, 2]),
                            "cy": float(k[1, 2]),
                        },
                        "world_from_camera": base_from_camera.tolist(),
                    },
                }
            )
        objects, gripper = [], None
        for index, name in enumerate(self.instances):
            instance = index + 1  # robosuite's instance segmentation: 0 is the background
            if GRIPPER_MARK in name:
                gripper = instance
                continue
            if name not in self.env.objects_dict and name not in self.env.fixtures_dict:
                continue  # the robot
            objects.append(
                {
                    "instance": instance,
                    "name": name,
                    "label": label_of(name),
                    "fixture": name in self.env.fixtures_dict,
                    "aabb_m": self.aabb(name, base_from_world),
                    "seen": instance in seen,
                }
            )
        relations, ambiguous = self.truth(objects)
        scene = {
            "version": SCENE_VERSION,
            **meta,
            "language": self.task.language,
            "gripper_instance": gripper,
            "objects": objects,
            "views": views,
            "relations": relations,
            "ambiguous": ambiguous,
            "unevaluated": self.unevaluated,
        }
        (out / "scene.json").write_text(json.dumps(scene, indent=1))


def movable(scene: Scene) -> list:
    return [n for n in scene.env.objects_dict if getattr(scene.env.get_object(n), "joints", [])]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", default="libero_90", help="a LIBERO benchmark suite")
    parser.add_argument("--tasks", default="all", help="task indices (e.g. 0,3,7 or 0-9) or all")
    parser.add_argument("--init-states", type=int, default=1, help="official initial states per task")
    parser.add_argument("--variants", default="initial,goal,moved")
    parser.add_argument("--size", type=int, default=256, help="image width and height")
    parser.add_argument("--seed", type=int, default=0, help="seed of the moved scenes' choices")
    parser.add_argument("--out", required=True, type=Path)
    args = parser.parse_args(argv)

    from libero.libero import benchmark

    suite = benchmark.get_benchmark_dict()[args.suite]()
    if args.tasks == "all":
        tasks = list(range(suite.n_tasks))
    else:
        tasks = []
        for part in args.tasks.split(","):
            lo, _, hi = part.partition("-")
            tasks.extend(range(int(lo), int(hi or lo) + 1))
    variants = args.variants.split(",")
    unknown = set(variants) - {"initial", "goal", "moved"}
    if unknown:
        parser.error(f"unknown variants {sorted(unknown)}")
    started, written = time.time(), 0
    for done, t in enumerate(tasks):
        scene = Scene(suite, t, args.size)
        try:
            for k in range(min(args.init_states, len(scene.init_states))):
                # Per task and state, so a subset of tasks renders the same scenes as all.
                rng = np.random.default_rng([args.seed, t, k])
                for variant in variants:
                    scene.set_init(k)
                    meta = {"suite": args.suite, "task_index": t, "task": scene.task.name,
                            "init_state": k, "variant": variant}
                    if variant == "goal":
                        meta["applied"] = scene.apply_goal()
                        if not meta["applied"]:
                            continue  # no On/In goal (a drawer, a knob): nothing to apply
                    elif variant == "moved":
                        subjects = movable(scene)
                        targets = [n for n in scene.instances if n in scene.env.objects_dict
                                   or n in scene.env.fixtures_dict]
                        if not subjects:
                            continue
                        subject = subjects[rng.integers(len(subjects))]
                        options = [n for n in targets if n != subject]
                        target = options[rng.integers(len(options))]
                        scene.place_on(subject, target)
                        meta["applied"] = [["on", subject, target]]
                    scene.write(args.out / f"{args.suite}_{t:03d}_{variant}_{k}", meta)
                    written += 1
        finally:
            scene.close()
        elapsed = time.time() - started
        print(f"[{done + 1}/{len(tasks)}] task {t} ({scene.task.name}): {written} scenes, "
              f"{elapsed:.0f} s", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
