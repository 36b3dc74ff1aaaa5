# Not a reference planner: the version in the paper's pattern measured in bench/RESULTS.md
# (2026-12-25, tuning seed 401000), kept so that figure can be reproduced.
# Swap Cups: swap the plates of the black and the blue cup using the empty plate as a buffer,
# starting with the cup the instruction names ("start with the black cup" / "... blue cup").
# The plan binds once; until every role shows, what has shown is kept (each cup's start
# plate), and the first cup is already on its way: the arm's camera, coming over it, sees
# the plate under it.

def plate_under(graph, obj_id):
    """The plate the object stands on, if any (a cup behind another can also look "on" it)."""
    for e in graph.edges:
        if e.src == obj_id and e.rel == "on" and graph.get(e.dst) is not None and graph.get(e.dst).cls == "plate":
            return graph.get(e.dst)
    return None


def colors(graph):
    """The cup to move first and the other, from the instruction (black unless blue is named
    first after "start with")."""
    text = graph.instruction.lower()
    rest = text[text.find("start with"):] if "start with" in text else ""
    blue_first = "blue" in rest and (rest.find("blue") < rest.find("black") or "black" not in rest)
    return ("blue", "black") if blue_first else ("black", "blue")


def cup(graph, color):
    """The cup of that colour the task means: the one in the hand, else one on a plate (a cup
    of the same colour on the table is clutter; only the relation tells them apart)."""
    h = graph.holding
    if h is not None and h.cls == "cup" and h.attrs.get("color") == color:
        return h
    found = graph.find("cup", color=color)
    return ([c for c in found if plate_under(graph, c.id) is not None] + found + [None])[0]


def free_plates(graph, taken):
    """Plates nothing stands on, other than `taken`; those seen now first (a plate node no view
    shows may be a detector's phantom)."""
    free = [p for p in graph.find("plate") if p.id not in taken and not graph.children(p.id)]
    return [p for p in free if p.visible] + [p for p in free if not p.visible]


def bind(graph, first, second):
    """The swap plan once both start plates are known (seen, or the last one deduced once the
    first cup stands staged), else None; each start is kept from the first step that shows it."""
    starts, staged = graph.memory("starts", {}), graph.memory("staged")
    for c in (first, second):
        p = plate_under(graph, c.id)
        if c.id not in starts and c.id != staged and not graph.is_held(c.id) and p is not None:
            starts[c.id] = p.id
    graph.remember("starts", starts)
    a, b = starts.get(first.id), starts.get(second.id)
    buffer = plate_under(graph, first.id) if staged == first.id and not graph.is_held(first.id) else None
    if buffer is not None and (a is None) != (b is None):
        # The first cup stands on the buffer: the plate neither start names is the missing one.
        rest = [p.id for p in graph.find("plate") if p.id not in (a, b, buffer.id)]
        if len(rest) == 1:
            a, b = a or rest[0], b or rest[0]
    if a is None or b is None or a == b:
        return None
    if buffer is None:
        free = free_plates(graph, (a, b))
        buffer = free[0] if free else None
    if buffer is None or buffer.id in (a, b):
        return None
    plan = [[first.id, buffer.id], [second.id, a], [first.id, b]]
    graph.remember("plan", plan)
    graph.remember("since", graph.step)
    return plan


def pick(graph, obj_id):
    """A pick shows the object and what it stands on (how high it stands, in an oblique view)."""
    parent = graph.parent(obj_id)
    o = graph.get(obj_id)
    return ("pick up the " + o.name, [obj_id] + ([parent.id] if parent is not None else []))


def unbound(graph, first):
    """Roles not known yet: start towards the first cup, and stage it on a free plate no cup
    was seen on once it is in the hand (the roles bind at the next step that shows them)."""
    h = graph.holding
    if h is None:
        if first is None:
            raise ValueError("swap cups needs a black and a blue cup on two plates and an empty plate")
        return pick(graph, first.id)
    free = free_plates(graph, list(graph.memory("starts", {}).values()))
    if not free:
        return ("pick up the " + h.name, [h.id])  # keep holding it and look again
    graph.remember("staged", h.id)
    return ("put the " + h.name + " on the " + free[0].name, [h.id, free[0].id])


def policy(graph):
    first_color, second_color = colors(graph)
    first, second = cup(graph, first_color), cup(graph, second_color)
    plan, fresh = graph.memory("plan"), False
    if plan is None and first is not None and second is not None:
        plan, fresh = bind(graph, first, second), True
    if plan is None:
        return unbound(graph, first)
    k = graph.memory("done", 0)
    while k < len(plan) and graph.placed(plan[k][0], "on", plan[k][1]):
        moved = graph.get(plan[k][0])
        # Done only if the cup was moved since the last transfer (a cup standing behind a
        # plate can look "on" it); a plan bound just now has no past to check against.
        if not fresh and (moved.held_at is None or moved.held_at < graph.memory("since", 0)):
            break
        k += 1
        graph.remember("done", k)
        graph.remember("since", graph.step)
        fresh = False
    h = graph.holding
    if k == len(plan):
        if h is not None and h.cls == "cup":
            return ("put down the " + h.name, [h.id])  # the task ends with the hand empty
        return ("done", [])
    obj, dst = plan[k]
    if h is not None and h.cls == "cup" and h.id != obj and h.held_for >= 3:
        # Another cup held for steps (grasped by mistake, or one already moved): set it down.
        return ("put down the " + h.name, [h.id])
    if graph.is_held(obj):
        return ("put the " + graph.get(obj).name + " on the " + graph.get(dst).name, [obj, dst])
    return pick(graph, obj)
