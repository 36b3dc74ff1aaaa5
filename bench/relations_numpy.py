#!/usr/bin/env python3
"""Plain-numpy implementation of CodeGraph's relation rules (crates/codegraph-core/src/relations),
the baseline the Rust benchmark is compared against.

Usage: relations_numpy.py SCENE_DIR [--runs N]
Reads view{v}.u32 + scene.json written by the Rust bench, times N full inductions (features,
rules, votes, resolution; masks given) and prints one JSON line:
{"median_ms": ..., "runs": N, "edges": [[src, rel, dst], ...], "holding": id-or-null}
"""
import json
import sys
import time
from pathlib import Path

import numpy as np

REL_ORDER = {"in": 0, "on": 1, "near": 2}


def is_class(label, classes, cfg):
    """RelationConfig::class_of: the label, its alias, its last word, that word's alias."""
    if not classes:
        return True
    label = label.strip().lower()
    aliases = cfg["class_aliases"]
    for l in (label, label.split(" ")[-1]):
        if l in classes or aliases.get(l) in classes:
            return True
    return False


def dilate(mask, r):
    if r == 0 or not mask.any():
        return mask.copy()
    out = mask.copy()
    for s in range(1, r + 1):
        out[:, s:] |= mask[:, :-s]
        out[:, :-s] |= mask[:, s:]
    rows = out.copy()
    for s in range(1, r + 1):
        out[s:, :] |= rows[:-s, :]
        out[:-s, :] |= rows[s:, :]
    return out


def convex_hull_mask(mask):
    ys = np.nonzero(mask.any(axis=1))[0]
    out = np.zeros_like(mask)
    if len(ys) == 0:
        return out
    pts = set()
    for y in ys:
        xs = np.nonzero(mask[y])[0]
        pts.add((int(xs[0]), int(y)))
        pts.add((int(xs[-1]), int(y)))
    pts = sorted(pts)
    if len(pts) < 3:
        hull = pts
    else:
        def cross(o, a, b):
            return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
        lower, upper = [], []
        for p in pts:
            while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
                lower.pop()
            lower.append(p)
        for p in reversed(pts):
            while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
                upper.pop()
            upper.append(p)
        hull = lower[:-1] + upper[:-1]
    rows = np.arange(ys[0], ys[-1] + 1)
    if len(hull) == 1:
        out[hull[0][1], hull[0][0]] = True
        return out
    lo = np.full(len(rows), np.inf)
    hi = np.full(len(rows), -np.inf)
    n = len(hull)
    for i in range(n):
        (ax, ay), (bx, by) = hull[i], hull[(i + 1) % n]
        sel = (rows >= min(ay, by)) & (rows <= max(ay, by))
        if ay == by:
            lo[sel] = np.minimum(lo[sel], min(ax, bx))
            hi[sel] = np.maximum(hi[sel], max(ax, bx))
        else:
            t = (rows[sel] - ay) / (by - ay)
            x = ax + t * (bx - ax)
            lo[sel] = np.minimum(lo[sel], x)
            hi[sel] = np.maximum(hi[sel], x)
    cols = np.arange(mask.shape[1])
    eps = 1e-9
    for k, y in enumerate(rows):
        if lo[k] <= hi[k]:
            out[y] = (cols >= np.ceil(lo[k] - eps)) & (cols <= np.floor(hi[k] + eps))
    return out


class Features:
    def __init__(self, oid, cls, mask, cfg):
        ys, xs = np.nonzero(mask)
        self.id, self.mask = oid, mask
        self.container = is_class(cls, cfg["container_classes"], cfg)
        self.support = is_class(cls, cfg["support_classes"], cfg)
        self.area = len(xs)
        self.bbox = (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)
        self.centroid = (xs.mean() + 0.5, ys.mean() + 0.5)
        h, w = mask.shape
        self.diagonal = float(np.hypot(w, h))
        self.hull = convex_hull_mask(mask)
        self.hull_area = int(self.hull.sum())
        self.tol = cfg["contact_tolerance_px"]
        self.dilated = dilate(mask, self.tol)
        self.width = self.bbox[2] - self.bbox[0]
        x0, y0, x1, y1 = self.bbox
        self.truncated = x0 == 0 or y0 == 0 or x1 >= w or y1 >= h
        t = self.tol
        self.grown = (max(x0 - t, 0), max(y0 - t, 0), min(x1 + t, w), min(y1 + t, h))

    def support_like(self, other):
        g, b = self.grown, other.bbox
        return min(g[2], b[2]) > max(g[0], b[0]) and min(g[3], b[3]) > max(g[1], b[1])

    def enclosure_in(self, other):
        direct = np.count_nonzero(self.mask & other.mask)
        hull = np.count_nonzero(self.mask & other.hull)
        return max(direct, hull) / self.area

    def contact_with(self, other):
        touching = np.count_nonzero(self.dilated & other.mask)
        return min(touching / max(self.width * self.tol, 1), 1.0)

    def fits_inside(self, other, cfg):
        return self.area <= cfg["in_max_area_ratio"] * other.hull_area


ABSTAIN = "abstain"  # a view's "cannot tell"; None is a no, a number a yes with its score


def h_overlap(a, b):
    return max(0, min(a.bbox[2], b.bbox[2]) - max(a.bbox[0], b.bbox[0])) / max(a.width, 1)


def unless_truncated(verdict, a, b):
    """A view cutting a or b at the border abstains rather than vote no."""
    if verdict is None and (a.truncated or b.truncated) and a.support_like(b):
        return ABSTAIN
    return verdict


def rule_in(a, b, cfg):
    return unless_truncated(rule_in_view(a, b, cfg), a, b)


def rule_on(a, b, cfg):
    return unless_truncated(rule_on_view(a, b, cfg), a, b)


def rule_in_view(a, b, cfg):
    """Views of unknown orientation (the benchmark scene declares none)."""
    if not b.container or not a.fits_inside(b, cfg):
        return None
    e = a.enclosure_in(b)
    if e >= cfg["in_min_containment"]:
        return e
    maybe = (e >= cfg["abstain_min_overlap"] and a.bbox[3] > b.bbox[1]
             and a.bbox[3] <= b.bbox[3] + a.tol
             and h_overlap(a, b) >= cfg["on_min_horizontal_overlap"])
    return ABSTAIN if maybe else None


def rule_on_view(a, b, cfg):
    if not b.support:
        return None
    c = a.contact_with(b)
    if c < cfg["on_min_contact"]:
        return None
    enclosed = (not b.container and a.enclosure_in(b) >= cfg["in_min_containment"]
                and a.fits_inside(b, cfg))
    b_width = b.bbox[2] - b.bbox[0]
    above = (a.centroid[1] < b.centroid[1] and b_width >= cfg["on_min_support_width"] * a.width
             and h_overlap(a, b) >= cfg["on_min_horizontal_overlap"])
    if not above or a.bbox[3] > b.bbox[3] + a.tol:
        side = None
    else:
        inset = a.bbox[3] - b.bbox[1]
        flat = (not b.container and b.bbox[3] - b.bbox[1] < b_width
                and 2 * b_width >= 3 * a.width)
        min_inset = max(cfg["on_min_base_inset"] * a.width, cfg["on_min_base_inset_px"],
                        cfg["on_min_flat_inset_px"] if flat else 0.0)
        if inset < min_inset:
            side = ABSTAIN
        elif inset > cfg["on_top_region"] * (b.bbox[3] - b.bbox[1]) + a.tol:
            side = None
        elif b.container and inset > cfg["on_rim_region"] * (b.bbox[3] - b.bbox[1]) + a.tol:
            side = ABSTAIN
        else:
            side = c
    if side is not None and side != ABSTAIN:
        return side
    return c if enclosed else side


def rule_near(a, b, cfg):
    d = np.hypot(a.centroid[0] - b.centroid[0], a.centroid[1] - b.centroid[1]) / a.diagonal
    if d <= cfg["near_max_distance"]:
        return 1.0 - d / cfg["near_max_distance"]
    return ABSTAIN if d <= cfg["near_max_distance"] * cfg["near_abstain_factor"] else None


def rule_holding(band, grasp, a, cfg):
    if not np.any(band & a.mask):
        return None
    inside = np.count_nonzero(a.mask & grasp) / a.area
    return inside if inside >= cfg["holding_min_fraction"] else None


class Vote:
    def __init__(self):
        self.yes = self.no = 0
        self.total = 0.0

    def cast(self, s):
        if s is None:
            self.no += 1
        elif s == ABSTAIN:
            pass
        else:
            self.yes += 1
            self.total += s

    def holds(self):
        """A strict majority of the views that voted."""
        return self.yes >= 1 and self.yes > self.no

    def holds_for_gripper(self):
        return self.yes >= 1 and self.yes >= self.no

    def score(self):
        return self.total / self.yes if self.yes else 0.0


def induce(views, gripper_closed, cfg):
    """views: list of (objects [(id, cls, mask)], gripper mask or None)."""
    votes, holding_votes = {}, {}
    for objects, gripper in views:
        feats = [Features(i, c, m, cfg) for i, c, m in objects]
        for i, a in enumerate(feats):
            for j, b in enumerate(feats):
                if i == j:
                    continue
                votes.setdefault((a.id, "in", b.id), Vote()).cast(rule_in(a, b, cfg))
                votes.setdefault((a.id, "on", b.id), Vote()).cast(rule_on(a, b, cfg))
                if i < j:
                    votes.setdefault((a.id, "near", b.id), Vote()).cast(rule_near(a, b, cfg))
        if gripper_closed and gripper is not None:
            band = dilate(gripper, cfg["holding_tolerance_px"])
            grasp = convex_hull_mask(band)
            for a in feats:
                holding_votes.setdefault(a.id, Vote()).cast(rule_holding(band, grasp, a, cfg))
    return resolve(votes, holding_votes)


def resolve(votes, holding_votes):
    key = lambda k: (k[0], REL_ORDER[k[1]], k[2])
    evidence = [(k, v) for k, v in sorted(votes.items(), key=lambda kv: key(kv[0])) if v.yes > 0]
    held = [(v.score(), oid) for oid, v in sorted(holding_votes.items()) if v.holds_for_gripper()]
    holding = None
    if held:
        top = max(s for s, _ in held)
        holding = min(oid for s, oid in held if s == top)
    best = {}
    for (src, rel, dst), v in evidence:
        if rel == "near" or not v.holds() or src == holding:
            continue
        rank = 1 if rel == "in" else 0
        cur = best.get(src)
        if cur is not None:
            (_, _, cdst), cv, crank = cur
            if cdst == dst and rank != crank:
                better = rank > crank
            else:
                better = v.score() > cv.score()
            if not better:
                continue
        best[src] = ((src, rel, dst), v, rank)
    supports = []
    for src in sorted(best):
        (s, rel, dst), v, _ = best[src]
        back = best.get(dst)
        if back is not None and back[0][2] == src:
            bs, vs = back[1].score(), v.score()
            if bs > vs or (bs == vs and src > dst):
                continue
        supports.append((s, rel, dst))
    related = {(s, d) for s, _, d in supports} | {(d, s) for s, _, d in supports}
    edges = list(supports)
    for (src, rel, dst), v in evidence:
        if rel == "near" and v.holds() and (src, dst) not in related:
            edges += [(src, "near", dst), (dst, "near", src)]
    edges.sort(key=key)
    return edges, holding


def load(scene_dir):
    meta = json.loads((scene_dir / "scene.json").read_text())
    w, h = meta["width"], meta["height"]
    views = []
    for v in range(len(meta["views"])):
        ids = np.fromfile(scene_dir / f"view{v}.u32", dtype="<u4").reshape(h, w)
        objects = [(o["id"], o["class"], ids == o["instance"]) for o in meta["objects"]]
        objects = [(i, c, m) for i, c, m in objects if m.any()]
        gripper = ids == meta["gripper_instance"]
        views.append((objects, gripper if gripper.any() else None))
    return views, meta["gripper_closed"], meta["config"]


def main():
    scene_dir = Path(sys.argv[1])
    runs = int(sys.argv[sys.argv.index("--runs") + 1]) if "--runs" in sys.argv else 20
    views, closed, cfg = load(scene_dir)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        edges, holding = induce(views, closed, cfg)
        times.append((time.perf_counter() - t0) * 1e3)
    print(json.dumps({"median_ms": float(np.median(times)), "runs": runs,
                      "edges": [list(e) for e in edges], "holding": holding}))


if __name__ == "__main__":
    main()
