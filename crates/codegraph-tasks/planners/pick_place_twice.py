# Pick-and-Place Twice: move the cube from its plate to the other plate, then back.
# The start and end scenes look the same, so progress lives in graph.task_memory.

def on_a_plate(graph, obj_id):
    parent = graph.parent(obj_id)
    return parent is not None and parent.cls == "plate"


def cube_of(graph):
    """The cube the task means: the one in the hand, else one on a plate (a loose cube of the
    same colour elsewhere on the table is clutter; only the relation tells them apart)."""
    if graph.holding is not None and graph.holding.cls == "cube":
        return graph.holding
    cubes = graph.find("cube")
    on_plates = [c for c in cubes if on_a_plate(graph, c.id)]
    if on_plates:
        return on_plates[0]
    return cubes[0] if cubes else None


def support_of(graph, obj_id):
    """The plate (or anything) the object rests on, or None."""
    return graph.parent(obj_id)


def is_held(graph, obj_id):
    return graph.holding is not None and graph.holding.id == obj_id


def placed(graph, obj_id, rel, dst_id):
    """The object rests on/in dst and the gripper has let go of it."""
    return graph.has(obj_id, rel, dst_id) and not is_held(graph, obj_id)


def bind_plan(graph):
    """Role binding, once: remember which plate the cube started on."""
    for entry in graph.task_memory:
        if isinstance(entry, dict) and "plan" in entry:
            return entry["plan"]
    cube = cube_of(graph)
    if cube is None:
        return None
    start = support_of(graph, cube.id)
    plates = graph.find("plate")
    if start is None or len(plates) < 2:
        return None
    other = [p for p in plates if p.id != start.id][0]
    plan = [[cube.id, "on", other.id], [cube.id, "on", start.id]]
    graph.task_memory.append({"plan": plan})
    return plan


def last_plate_of_cube(graph):
    """The name of the plate a cube last rested on in the frame history, or None."""
    for past in reversed(graph.history):
        for c in past.find("cube"):
            p = past.parent(c.id)
            if p is not None and p.cls == "plate":
                return p.name
    return None


def rename(plan, old, new):
    """Every step of `plan` that moves `old` moves `new` instead (the tracker's id for the
    object changed)."""
    for step in plan:
        if step[0] == old:
            step[0] = new


def follow_the_plate(graph, plan, k):
    """The cube move `k` carries, when the one bound is not where the plan has it and the hand
    is empty. Unseen (the tracker lost its node; the cube came back as a new one): the one cube
    just like it on the move's destination (the move is done), else on the plate it starts
    from. Seen, but on neither (its node drifted onto a look-alike elsewhere on the table): the
    one just like it on the plate it starts from. The plan, kept in task_memory, is rewritten
    to its id."""
    obj, dst = plan[k][0], plan[k][2]
    o = graph.get(obj)
    if o is None or graph.holding is not None:
        return plan
    src = plan[(k + 1) % len(plan)][2]
    if o.visible:
        if graph.has(obj, "on", src) or graph.has(obj, "on", dst):
            return plan
        plates = (src,)
    else:
        plates = (dst, src)
    for plate in plates:
        there = [
            c for c in graph.find(o.cls)
            if c.id != obj and c.visible and c.attrs == o.attrs and graph.has(c.id, "on", plate)
        ]
        if len(there) == 1:
            rename(plan, obj, there[0].id)
            return plan
    return plan


UNSEEN_DESTINATION_STEPS = 2


def follow_the_destination(graph, plan, k):
    """The plate move `k` goes to, when the hand holds its cube and the plate bound has been
    seen in no view for `UNSEEN_DESTINATION_STEPS` steps in a row (counted in task_memory): the
    tracker lost its node and a new one took the plate's sightings, and the arm waits over a
    plate no view shows. Then the one plate seen now just like it (its colour) that the plan
    does not use and nothing stands on is it; after twice as many steps, the one such plate of
    any colour (the plate's colour was misread when its node was made, the new node has it
    right). The plan, kept in task_memory, is rewritten to its id."""
    count = memory_entry(graph, "unseen_plate")
    obj, _, dst = plan[k]
    d = graph.get(dst)
    if d is None or d.visible or not is_held(graph, obj):
        count.clear()
        return plan
    n = count.get(dst, 0) + 1
    count.clear()
    count[dst] = n
    if n < UNSEEN_DESTINATION_STEPS:
        return plan
    used = [step[2] for step in plan]
    free = [p for p in graph.find(d.cls) if p.visible and p.id not in used and not graph.children(p.id)]
    like = [p for p in free if p.attrs == d.attrs]
    if len(like) != 1 and n >= 2 * UNSEEN_DESTINATION_STEPS:
        like = free
    if len(like) == 1:
        for step in plan:
            if step[2] == dst:
                step[2] = like[0].id
        count.clear()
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


def completed(graph):
    return [e for e in graph.task_memory if isinstance(e, dict) and "done" in e]


def name(graph, obj_id):
    return graph.get(obj_id).name


def pick_view(graph, obj_id):
    """A pick's relevant objects: the object and what it stands on (the executor sees whether
    it stands on a plate or the table, which places it in an oblique view)."""
    parent = graph.parent(obj_id)
    return [obj_id] + ([parent.id] if parent is not None else [])


def policy(graph):
    plan = bind_plan(graph)
    if plan is None:
        # Roles cannot be bound from this state (e.g. the cube is already in the hand and no
        # memory says where it came from): best effort from the present alone. Either plate is
        # as likely to be right, so the episode's seed picks one (not always the first).
        cube, plates = cube_of(graph), graph.find("plate")
        if cube is None or not plates:
            raise ValueError("pick-and-place twice needs a cube and two plates")
        if is_held(graph, cube.id):
            # A frame history (graph.history) shows where the cube came from: it goes to the
            # other plate. That is right on the way out and wrong on the way back: a short
            # history cannot tell the start from the end.
            came_from = last_plate_of_cube(graph)
            others = [p for p in plates if came_from is None or p.name != came_from]
            if came_from is not None and others:
                plate = others[0]
            else:
                plate = plates[graph.seed % len(plates)]
            return ("put the " + cube.name + " on the " + plate.name, [cube.id, plate.id])
        return ("pick up the " + cube.name, pick_view(graph, cube.id))
    lifted = note_a_lift(graph, ("cube",))
    k = len(completed(graph))
    while k < len(plan):
        plan = follow_the_plate(graph, plan, k)
        if not lifted or not placed(graph, plan[k][0], plan[k][1], plan[k][2]):
            break
        graph.task_memory.append({"done": k, "subtask": "put the cube on the plate"})
        lifted.clear()
        k += 1
    if k >= len(plan):
        h, (last_obj, _, last_dst) = graph.holding, plan[-1]
        moved = graph.get(last_obj)
        if h is not None and moved is not None and h.id != last_dst and h.cls == moved.cls:
            # The plan's cube looks back on its plate, yet the hand holds one just like it:
            # one of the two is the look-alike (identical cubes can trade ids). The task ends
            # with the cube on that plate and the hand empty, so the held one goes there too.
            return ("put the " + h.name + " on the " + name(graph, last_dst), [h.id, last_dst])
        return ("done", [])
    plan = follow_the_destination(graph, plan, k)
    obj, rel, dst = plan[k]
    if holds_another(graph, obj, ("cube",)):
        # A cube like it, held instead: set it down where it was picked up, then go on.
        return ("put down the " + graph.holding.name, [graph.holding.id])
    if is_held(graph, obj):
        return ("put the " + name(graph, obj) + " on the " + name(graph, dst), [obj, dst])
    return ("pick up the " + name(graph, obj), pick_view(graph, obj))
