# Place-and-Stack: put the cube into the cup nearest to it, then stack the other cup on that
# cup. Once inside, the cube is hidden, so which cup holds it is remembered in task_memory.

def is_held(graph, obj_id):
    return graph.holding is not None and graph.holding.id == obj_id


def placed(graph, obj_id, rel, dst_id):
    return graph.has(obj_id, rel, dst_id) and not is_held(graph, obj_id)


def nearest_cup(graph, cube, cups):
    """The cup the cube is in already (bound from the present alone, mid-task), else the cup
    it starts near (a near edge), else the first cup."""
    for cup in cups:
        if graph.has(cube.id, "in", cup.id):
            return cup
    for cup in cups:
        if graph.has(cube.id, "near", cup.id):
            return cup
    return cups[0]


def cup_the_cube_went_into(graph):
    """The name of the cup the cube was last in, or held over, in the frame history."""
    for past in reversed(graph.history):
        for c in past.find("cube"):
            p = past.parent(c.id)
            if p is not None and p.cls == "cup":
                return p.name
    return None


def bind_plan(graph):
    for entry in graph.task_memory:
        if isinstance(entry, dict) and "plan" in entry:
            return entry["plan"]
    cubes = graph.find("cube")
    cups = graph.find("cup")
    if not cubes or len(cups) < 2:
        return None
    cube = cubes[0]
    target = nearest_cup(graph, cube, cups)
    other = [c for c in cups if c.id != target.id][0]
    plan = [[cube.id, "in", target.id, "put"], [other.id, "on", target.id, "stack"]]
    graph.task_memory.append({"plan": plan})
    return plan


def follow_the_hand(graph, plan):
    """Identical objects can trade ids in the tracker (a lifted cube seen as a new one): when
    the hand holds an object that looks like one the plan moves, and that one is nowhere to be
    seen, the held one is it (the plan, kept in task_memory, is rewritten to its id)."""
    h = graph.holding
    if h is None:
        return plan
    for step in plan:
        o = graph.get(step[0])
        if o is not None and o.id != h.id and not o.visible and o.cls == h.cls and o.attrs == h.attrs:
            old = o.id
            for s in plan:
                if s[0] == old:
                    s[0] = h.id
            break
    return plan


def memory_entry(graph, key):
    """The task-memory dict stored under `key`, created empty the first time."""
    for entry in graph.task_memory:
        if isinstance(entry, dict) and key in entry:
            return entry[key]
    entry = {key: {}}
    graph.task_memory.append(entry)
    return entry[key]


WRONG_HAND_STEPS = 3


def holds_another(graph, obj, classes):
    """Whether the hand has held an object of one of `classes` other than `obj` for
    `WRONG_HAND_STEPS` steps in a row (counted in task_memory). The tracker may name the held
    object wrongly for a step or two around a grasp; for longer, the hand holds a look-alike
    grasped by mistake, and no pick can follow until it is set down."""
    count = memory_entry(graph, "wrong_hand")
    h = graph.holding
    if h is None or h.cls not in classes or h.id == obj:
        count.clear()
        return False
    n = count.get(h.id, 0) + 1
    count.clear()
    count[h.id] = n
    return n >= WRONG_HAND_STEPS


def note_a_lift(graph, classes):
    """Remembers (until the next move completes) that the hand has held an object of one of
    `classes`: no move is done without one, whatever perception says (an object standing
    behind its destination can look "on" or "in" it). With no memory from an earlier step
    (the first step, or a baseline whose memory starts empty every step) there is nothing to
    check against: the present decides alone."""
    fresh = not any(isinstance(e, dict) and "lifted" in e for e in graph.task_memory)
    lifted = memory_entry(graph, "lifted")
    if graph.holding is not None and graph.holding.cls in classes:
        lifted["yes"] = True
    # Not stored: it holds for this call only.
    return {"fresh": True} if fresh else lifted


def phrase(graph, step):
    obj, rel, dst, verb = step
    a, b = graph.get(obj).name, graph.get(dst).name
    if verb == "stack":
        return "stack the " + a + " on the " + b
    return "put the " + a + " inside the " + b


def pick_view(graph, obj_id):
    """A pick's relevant objects: the object and what it stands on (the executor sees whether
    it stands on a plate or the table, which places it in an oblique view)."""
    parent = graph.parent(obj_id)
    return [obj_id] + ([parent.id] if parent is not None else [])


def policy(graph):
    plan = bind_plan(graph)
    if plan is None:
        # No cube in the graph (e.g. hidden inside a cup, with no memory of which): best effort,
        # stack the second cup on the first.
        cups = graph.find("cup")
        if len(cups) < 2:
            # A cup missed so far (perception may find it at a later step): start with the
            # cube, whose pick needs no cup, and hold it while the roles cannot be bound.
            held = graph.holding
            if held is not None and held.cls == "cube":
                return ("pick up the " + held.name, [held.id])
            cubes = graph.find("cube")
            if held is None and cubes:
                return ("pick up the " + cubes[0].name, pick_view(graph, cubes[0].id))
            raise ValueError("place-and-stack needs a cube and two cups")
        # A frame history (graph.history) may show the cube going into a cup; else either cup
        # is as likely to hold it, and the episode's seed picks the base.
        into = cup_the_cube_went_into(graph)
        first = [c for c in cups if c.name == into]
        if first:
            base = first[0]
            top = [c for c in cups if c.id != base.id][0]
        else:
            base, top = (cups[0], cups[1]) if graph.seed % 2 == 0 else (cups[1], cups[0])
        step = [top.id, "on", base.id, "stack"]
        if placed(graph, top.id, "on", base.id):
            return ("done", [])
        if is_held(graph, top.id):
            return (phrase(graph, step), [top.id, base.id])
        return ("pick up the " + top.name, pick_view(graph, top.id))
    plan = follow_the_hand(graph, plan)
    lifted = note_a_lift(graph, ("cube", "cup"))
    k = len([e for e in graph.task_memory if isinstance(e, dict) and "done" in e])
    while k < len(plan) and lifted and placed(graph, plan[k][0], plan[k][1], plan[k][2]):
        graph.task_memory.append({"done": k, "subtask": phrase(graph, plan[k])})
        lifted.clear()
        k += 1
    if k >= len(plan):
        return ("done", [])
    obj, rel, dst, verb = plan[k]
    if holds_another(graph, obj, ("cube", "cup")):
        # Another cube or cup held instead: set it down where it was picked up, then go on.
        return ("put down the " + graph.holding.name, [graph.holding.id])
    if is_held(graph, obj):
        return (phrase(graph, plan[k]), [obj, dst])
    return ("pick up the " + graph.get(obj).name, pick_view(graph, obj))
