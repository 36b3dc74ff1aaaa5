# Pick-and-Place Twice: the cube on its plate goes to the other plate, then back. Start and
# end look alike, so the start plate is bound once and kept in task memory.

def cube_of(graph):
    """The cube the task means: the one in the hand, else one on a plate (a loose cube of the
    same colour elsewhere on the table is clutter; only the relation tells them apart)."""
    if graph.holding is not None and graph.holding.cls == "cube":
        return graph.holding
    cubes = graph.find("cube")
    on_plates = [c for c in cubes if graph.parent(c.id) is not None and graph.parent(c.id).cls == "plate"]
    return (on_plates + cubes + [None])[0]


def bind_plan(graph):
    """Role binding, once: the cube, the plate it starts on and the other plate. Returns the
    plan and whether it was bound by this call."""
    plan = graph.memory("plan")
    if plan is not None:
        return plan, False
    cube = cube_of(graph)
    start = graph.parent(cube.id) if cube is not None else None
    others = [p for p in graph.find("plate") if start is not None and p.id != start.id]
    if start is None or not others:
        return None, True
    plan = [[cube.id, others[0].id], [cube.id, start.id]]
    graph.remember("plan", plan)
    graph.remember("since", graph.step)
    return plan, True


def from_the_present(graph):
    """No plan can be bound (the cube is in the hand and no memory says where it came from,
    as for a baseline whose memory starts empty every step): the plate it last stood on in the
    frame history is not where it goes; without history, a plate chosen by the episode seed."""
    cube, plates = cube_of(graph), graph.find("plate")
    if cube is None or not plates:
        raise ValueError("pick-and-place twice needs a cube and two plates")
    if not graph.is_held(cube.id):
        return graph.pick(cube.id)
    came_from = None
    for past in reversed(graph.history):
        for c in past.find("cube"):
            p = past.parent(c.id)
            if came_from is None and p is not None and p.cls == "plate":
                came_from = p.name
    others = [p for p in plates if came_from is not None and p.name != came_from]
    plate = others[0] if others else plates[graph.seed % len(plates)]
    return ("put the " + cube.name + " on the " + plate.name, [cube.id, plate.id])


def policy(graph):
    plan, fresh = bind_plan(graph)
    if plan is None:
        return from_the_present(graph)
    k = graph.memory("done", 0)
    while k < len(plan) and graph.placed(plan[k][0], "on", plan[k][1]):
        cube = graph.get(plan[k][0])
        # Done only if the cube was moved since the last move (a cube standing behind a plate
        # can look "on" it); a plan bound just now has no past to check against.
        if not fresh and (cube.held_at is None or cube.held_at < graph.memory("since", 0)):
            break
        k += 1
        graph.remember("done", k)
        graph.remember("since", graph.step)
        fresh = False
    h = graph.holding
    if k == len(plan):
        if h is not None and h.cls == "cube":
            # A cube like the task's is in the hand: it goes to the last plate first (identical
            # cubes can trade ids; the held one is often the task's).
            last = plan[-1][1]
            return ("put the " + h.name + " on the " + graph.get(last).name, [h.id, last])
        return ("done", [])
    cube, plate = plan[k]
    if h is not None and h.cls == "cube" and h.id != cube and h.held_for >= 3:
        # Another cube held for steps: a look-alike grasped by mistake. Set it down first.
        return ("put down the " + h.name, [h.id])
    if graph.is_held(cube):
        return ("put the " + graph.get(cube).name + " on the " + graph.get(plate).name, [cube, plate])
    return graph.pick(cube)
