#!/usr/bin/env python3
"""Regenerates the tracking scenarios (per-step detections as painted shapes + expectations).
Images are 320x240. "side" is an oblique side camera (y grows downwards, the table at y~200);
"top" looks down. Run: python3 make_scenarios.py (writes *.json beside this file)."""
import json
from pathlib import Path

HERE = Path(__file__).parent


def rect(x0, y0, x1, y1):
    return {"kind": "rect", "x0": x0, "y0": y0, "x1": x1, "y1": y1}


def ell(cx, cy, rx, ry):
    return {"kind": "ellipse", "cx": cx, "cy": cy, "rx": rx, "ry": ry}


def det(label, shapes, embedding=None, **attributes):
    d = {"label": label, "shapes": shapes}
    if embedding is not None:
        d["embedding"] = embedding
    if attributes:
        d["attributes"] = attributes
    return d


# Side-view shapes.
def side_cup(cx, bottom, **kw):
    return det("cup", [rect(cx - 22, bottom - 50, cx + 22, bottom), ell(cx, bottom - 50, 22, 6)], **kw)


def side_plate(cx, y=205):
    return det("plate", [ell(cx, y, 40, 9)], [0.0, 0.0, 1.0])


def side_cube(cx, bottom, **kw):
    return det("cube", [rect(cx - 9, bottom - 18, cx + 9, bottom)], **kw)


def fingers(cx, top, half, height=30):
    return [rect(cx - half - 5, top, cx - half, top + height), rect(cx + half, top, cx + half + 5, top + height)]


# Top-view shapes.
def top_disk(label, cx, cy, r, embedding=None):
    return det(label, [ell(cx, cy, r, r)], embedding)


def top_square(label, cx, cy, half=8, embedding=None):
    return det(label, [rect(cx - half, cy - half, cx + half, cy + half)], embedding)


def step(views, closed=False, **expect):
    return {"gripper_closed": closed, "views": views, "expect": expect}


def write(name, description, views, relevant, steps):
    doc = {"description": description, "width": 320, "height": 240, "views": views,
           "relevant": relevant, "steps": steps}
    (HERE / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")


RED, GREEN = [1.0, 0.1, 0.0], [0.0, 1.0, 0.1]


def cube_into_cup():
    cube = lambda cx, b: side_cube(cx, b, embedding=GREEN)
    cup_s = lambda: side_cup(220, 200, embedding=RED)
    cup_t = lambda: top_disk("cup", 220, 120, 28, RED)
    cube_t = lambda cx, half=8: top_square("cube", cx, 120, half, GREEN)
    far = {"gripper": fingers(150, 20, 20)}
    steps = [
        step({"side": {**far, "detections": [cup_s(), cube(80, 200)]},
              "top": {"detections": [cup_t(), cube_t(80)]}},
             nodes=["cube_1", "cup_1"], no_edges=[["cube_1", "in", "cup_1"]], holding=None),
        step({"side": {"gripper": fingers(80, 150, 11), "detections": [cup_s(), cube(80, 170)]},
              "top": {"gripper": [rect(64, 112, 69, 128), rect(91, 112, 96, 128)],
                      "detections": [cup_t(), cube_t(80)]}},
             closed=True, holding="cube_1"),
        step({"side": {"gripper": fingers(220, 110, 11), "detections": [cup_s(), cube(220, 130)]},
              "top": {"gripper": [rect(204, 112, 209, 128), rect(231, 112, 236, 128)],
                      "detections": [cup_t(), cube_t(220)]}},
             closed=True, holding="cube_1", no_edges=[["cube_1", "in", "cup_1"]]),
        # Released: hidden from the side, seen inside the cup from above.
        step({"side": {"gripper": fingers(220, 105, 20), "detections": [cup_s()]},
              "top": {"gripper": [rect(196, 112, 201, 128), rect(239, 112, 244, 128)],
                      "detections": [cup_t(), cube_t(220)]}},
             holding=None, edges=[["cube_1", "in", "cup_1"]], visible={"cube_1": True}),
    ]
    for _ in range(3):  # The top camera moved on; the cube is out of sight for good.
        steps.append(step({"side": {**far, "detections": [cup_s()]}, "top": {}},
                          nodes=["cube_1", "cup_1"], visible={"cube_1": False, "cup_1": True},
                          edges=[["cube_1", "in", "cup_1"]], last_seen={"cube_1": 3}, holding=None))
    write("cube_into_cup", "A cube is put into a cup and disappears; its node and in-edge persist.",
          ["side", "top"], ["cube", "cup"], steps)


def carry_cup_with_cube():
    cube_t = lambda cx: top_square("cube", cx, 120, 8, GREEN)
    plates_s = [side_plate(100), side_plate(240)]
    plates_t = lambda: [top_disk("plate", 100, 120, 45, [0.0, 0.0, 1.0]), top_disk("plate", 240, 120, 45, [0.0, 0.0, 1.0])]
    cup_t = lambda cx: top_disk("cup", cx, 120, 28, RED)
    steps = [
        step({"side": {"detections": plates_s + [side_cup(100, 200, embedding=RED)]},
              "top": {"detections": plates_t() + [cup_t(100), cube_t(100)]}},
             nodes=["cube_1", "cup_1", "plate_1", "plate_2"],
             edges=[["cube_1", "in", "cup_1"], ["cup_1", "on", "plate_1"]]),
        # Grasped: the hand covers the cup's opening from above.
        step({"side": {"gripper": fingers(100, 150, 23), "detections": plates_s + [side_cup(100, 200, embedding=RED)]},
              "top": {"gripper": [rect(88, 100, 112, 140)], "detections": plates_t() + [cup_t(100)]}},
             closed=True, holding="cup_1", edges=[["cube_1", "in", "cup_1"]], visible={"cube_1": False},
             no_edges=[["cup_1", "on", "plate_1"]]),
        step({"side": {"gripper": fingers(170, 120, 23), "detections": plates_s + [side_cup(170, 170, embedding=RED)]},
              "top": {"gripper": [rect(158, 100, 182, 140)], "detections": plates_t() + [cup_t(170)]}},
             closed=True, holding="cup_1", edges=[["cube_1", "in", "cup_1"]],
             centroid={"cube_1": ["top", 170.0, 120.0, 4.0]}),
        step({"side": {"gripper": fingers(240, 150, 30), "detections": plates_s + [side_cup(240, 200, embedding=RED)]},
              "top": {"gripper": [rect(205, 110, 210, 130), rect(270, 110, 275, 130)],
                      "detections": plates_t() + [cup_t(240), cube_t(240)]}},
             holding=None, visible={"cube_1": True},
             edges=[["cube_1", "in", "cup_1"], ["cup_1", "on", "plate_2"]],
             nodes=["cube_1", "cup_1", "plate_1", "plate_2"],
             centroid={"cube_1": ["top", 240.0, 120.0, 3.0]}),
    ]
    write("carry_cup_with_cube", "The cup holding the hidden cube is carried to another plate; the cube follows.",
          ["side", "top"], ["cube", "cup", "plate"], steps)


def swap_identical_cups():
    E = [1.0, 0.0, 0.0]
    plates = [side_plate(60), side_plate(160), side_plate(260)]
    cups = {"a": (60, 205), "b": (160, 205)}
    steps = []

    def frame(held=None, fx=None, top=None, half=23, closed=False, **expect):
        dets = list(plates) + [side_cup(x, b, embedding=E) for k, (x, b) in sorted(cups.items())]
        view = {"detections": dets}
        if fx is not None:
            view["gripper"] = fingers(fx, top, half)
        else:
            view["gripper"] = fingers(160, 10, 30)
        steps.append(step({"side": view}, closed=closed, **expect))

    frame(nodes=["cup_1", "cup_2", "plate_1", "plate_2", "plate_3"],
          edges=[["cup_1", "on", "plate_1"], ["cup_2", "on", "plate_2"]])
    names = {"a": "cup_1", "b": "cup_2"}
    plate_of = {60: "plate_1", 160: "plate_2", 260: "plate_3"}
    for key, dst in [("a", 260), ("b", 60), ("a", 160)]:
        src = cups[key][0]
        frame(fx=src, top=170, closed=True, holding=names[key])
        mid = (src + dst) // 2
        cups[key] = (mid, 120)
        frame(fx=mid, top=85, closed=True, holding=names[key])
        cups[key] = (dst, 205)
        frame(fx=dst, top=170, closed=True, holding=names[key])
        frame(fx=dst, top=165, half=32, holding=None, edges=[[names[key], "on", plate_of[dst]]])
    steps[-1]["expect"]["edges"] = [["cup_1", "on", "plate_2"], ["cup_2", "on", "plate_1"]]
    steps[-1]["expect"]["nodes"] = ["cup_1", "cup_2", "plate_1", "plate_2", "plate_3"]
    write("swap_identical_cups", "Two identical cups swap places via the buffer plate; ids never mix.",
          ["side"], ["cup", "plate"], steps)


def leave_and_return():
    cube = lambda cx: side_cube(cx, 200, embedding=GREEN, color="green")
    plate = side_plate(160)
    steps = [step({"side": {"detections": [plate, cube(60)]}}, nodes=["cube_1", "plate_1"])]
    for _ in range(3):
        steps.append(step({"side": {"detections": [plate]}}, visible={"cube_1": False}, nodes=["cube_1", "plate_1"]))
    steps.append(step({"side": {"detections": [plate, cube(70)]}}, visible={"cube_1": True},
                      nodes=["cube_1", "plate_1"], last_seen={"cube_1": 4}))
    for _ in range(3):
        steps.append(step({"side": {"detections": [plate]}}, visible={"cube_1": False}))
    # Back far from where it left: confirmed after two frames, then re-identified by appearance.
    steps.append(step({"side": {"detections": [plate, cube(290)]}}, visible={"cube_1": False},
                      nodes=["cube_1", "plate_1"]))
    steps.append(step({"side": {"detections": [plate, cube(290)]}}, visible={"cube_1": True},
                      nodes=["cube_1", "plate_1"], centroid={"cube_1": ["side", 290.0, 191.0, 2.0]}))
    write("leave_and_return", "A cube leaves the view twice and comes back, near and far; it keeps its id.",
          ["side"], ["cube", "plate"], steps)


def false_positive():
    base = [side_plate(160), side_cup(160, 205, embedding=RED)]
    ghost = side_cube(60, 200, embedding=GREEN)
    bowl = det("bowl", [ell(270, 195, 25, 10)])
    n = ["cup_1", "plate_1"]
    steps = [step({"side": {"detections": base}}, nodes=n)]
    steps.append(step({"side": {"detections": base}}, nodes=n))
    steps.append(step({"side": {"detections": base + [ghost]}}, nodes=n))
    steps.append(step({"side": {"detections": base + [bowl]}}, nodes=n))
    steps.append(step({"side": {"detections": base + [bowl]}}, nodes=n))
    steps.append(step({"side": {"detections": base + [bowl, ghost]}}, nodes=n))
    steps.append(step({"side": {"detections": base + [ghost]}}, nodes=["cup_1", "plate_1", "cube_1"],
                      last_seen={"cube_1": 6}))
    write("false_positive", "A one-frame detection is not added, an irrelevant one never is, a real one is after two.",
          ["side"], ["cube", "cup", "plate"], steps)


def missing_frames():
    cup_s, cup_t = side_cup(160, 205, embedding=RED), top_disk("cup", 160, 120, 28, RED)
    plate_s, plate_t = side_plate(160), top_disk("plate", 160, 120, 45, [0.0, 0.0, 1.0])
    n = ["cup_1", "plate_1"]
    steps = [step({"side": {"detections": [plate_s, cup_s]}, "top": {"detections": [plate_t, cup_t]}},
                  nodes=n, edges=[["cup_1", "on", "plate_1"]])]
    for _ in range(4):
        steps.append(step({"side": {"detections": [plate_s]}, "top": {"detections": [plate_t]}},
                          nodes=n, visible={"cup_1": False}, edges=[["cup_1", "on", "plate_1"]],
                          last_seen={"cup_1": 0}))
    steps.append(step({"side": {"detections": [plate_s, cup_s]}, "top": {"detections": [plate_t, cup_t]}},
                      nodes=n, visible={"cup_1": True}, edges=[["cup_1", "on", "plate_1"]], last_seen={"cup_1": 5}))
    write("missing_frames", "The detector misses the cup for four frames; the node stays, invisible, with its edge.",
          ["side", "top"], ["cup", "plate"], steps)


def moving_wrist_identical_cubes():
    # An uncalibrated wrist camera moves 60 px a step over two identical cubes 60 px apart, so
    # each cube appears where the other was. The two plates (unique colours) show the motion.
    def scene(dx):
        return {"detections": [
            top_disk("plate", 70 + dx, 170, 30, [0.0, 0.0, 1.0]) | {"attributes": {"color": "yellow"}},
            top_disk("plate", 150 + dx, 190, 30, [1.0, 0.0, 1.0]) | {"attributes": {"color": "pink"}},
            top_square("cube", 60 + dx, 60, 8, [0.0, 1.0, 0.1]),
            top_square("cube", 120 + dx, 60, 8, [0.0, 1.0, 0.1]),
        ]}
    n = ["cube_1", "cube_2", "plate_1", "plate_2"]
    steps = [step({"top": scene(0)}, nodes=n, centroid={"cube_1": ["top", 60, 60, 1], "cube_2": ["top", 120, 60, 1]})]
    for k in (1, 2):
        steps.append(step({"top": scene(60 * k)}, nodes=n,
                          centroid={"cube_1": ["top", 60 + 60 * k, 60, 1], "cube_2": ["top", 120 + 60 * k, 60, 1]}))
    write("moving_wrist_identical_cubes",
          "A moving uncalibrated camera shifts two identical cubes by their spacing; the plates show the motion, ids stay.",
          ["top"], ["cube", "plate"], steps)


def wrist_finds_the_cube_on_its_plate():
    # A camera that had seen nothing comes over a plate with a cube on it, beside an identical
    # cube on the table; too few shared anchors for geometry: what the cube rests on decides.
    plate = [0.0, 0.0, 1.0]
    side = {"detections": [
        side_plate(100) | {"attributes": {"color": "yellow"}},
        side_cube(100, 205, embedding=RED),
        side_cube(220, 212, embedding=RED),
    ]}
    top = {"detections": [
        top_disk("plate", 150, 120, 40, plate) | {"attributes": {"color": "yellow"}},
        top_square("cube", 150, 120, 9, RED),
        top_square("cube", 270, 60, 9, RED),
    ]}
    n = ["cube_1", "cube_2", "plate_1"]
    steps = [step({"side": side, "top": {"detections": []}}, nodes=n, edges=[["cube_1", "on", "plate_1"]]),
             step({"side": side, "top": top}, nodes=n, edges=[["cube_1", "on", "plate_1"]],
                  centroid={"cube_1": ["top", 150, 120, 1], "plate_1": ["top", 150, 120, 1]})]
    write("wrist_finds_the_cube_on_its_plate",
          "A view new to two identical cubes grounds the one on the plate on the node that is on it.",
          ["side", "top"], ["cube", "plate"], steps)


def moving_view_cube_stays_on_its_plate():
    # An uncalibrated camera moves 50 px a step over two identical cubes 50 px apart, one on a
    # plate; with one unique anchor (the plate) the motion is unknown, and the cube off the
    # plate appears where the one on it was: what each rests on keeps the ids.
    def scene(dx):
        return {"detections": [
            top_disk("plate", 150 - dx, 120, 30, [0.0, 0.0, 1.0]) | {"attributes": {"color": "yellow"}},
            top_square("cube", 150 - dx, 120, 8, RED),
            top_square("cube", 200 - dx, 120, 8, RED),
        ]}
    n = ["cube_1", "cube_2", "plate_1"]
    steps = [step({"top": scene(0)}, nodes=n, edges=[["cube_1", "on", "plate_1"]],
                  centroid={"cube_1": ["top", 150, 120, 1], "cube_2": ["top", 200, 120, 1]}),
             step({"top": scene(50)}, nodes=n, edges=[["cube_1", "on", "plate_1"]],
                  centroid={"cube_1": ["top", 100, 120, 1], "cube_2": ["top", 150, 120, 1]})]
    write("moving_view_cube_stays_on_its_plate",
          "A camera moving by the spacing of two identical cubes, one on a plate: the cube on the plate keeps its id.",
          ["top"], ["cube", "plate"], steps)


if __name__ == "__main__":
    for f in [cube_into_cup, carry_cup_with_cube, swap_identical_cups, leave_and_return, false_positive, missing_frames,
              moving_wrist_identical_cubes, wrist_finds_the_cube_on_its_plate,
              moving_view_cube_stays_on_its_plate]:
        f()
