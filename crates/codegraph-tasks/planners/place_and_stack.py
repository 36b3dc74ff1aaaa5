# Place-and-Stack: the cube into the cup it starts near, then the other cup stacked on that
# cup. The cube is hidden once inside, so which cup holds it is bound once and kept in task
# memory.

def bind_plan(graph):
    """Role binding, once: the cube, the cup it goes into (the one it is in already, else the
    one it starts near, else the first) and the cup stacked on it. Returns the plan and whether
    it was bound by this call."""
    plan = graph.memory("plan")
    if plan is not None:
        return plan, False
    cubes, cups = graph.find("cube"), graph.find("cup")
    if not cubes or len(cups) < 2:
        return None, True
    cube = cubes[0]
    inside = [c for c in cups if graph.has(cube.id, "in", c.id)]
    near = [c for c in cups if graph.has(cube.id, "near", c.id)]
    target = (inside + near + cups)[0]
    other = [c for c in cups if c.id != target.id][0]
    plan = [[cube.id, "in", target.id], [other.id, "on", target.id]]
    graph.remember("plan", plan)
    graph.remember("since", graph.step)
    return plan, True


def from_the_present(graph):
    """No plan can be bound. With fewer than two cups in the graph, pick the cube (its pick
    needs no cup) and hold it until the cups show. Otherwise (a baseline whose memory starts
    empty every step) stack a cup on the one the cube went into in the frame history, else on
    one chosen by the episode seed."""
    cups, held = graph.find("cup"), graph.holding
    if len(cups) < 2:
        cubes = graph.find("cube")
        if held is not None and held.cls == "cube":
            return ("pick up the " + held.name, [held.id])
        if held is None and cubes:
            return graph.pick(cubes[0].id)
        raise ValueError("place-and-stack needs a cube and two cups")
    into = None
    for past in reversed(graph.history):
        for c in past.find("cube"):
            p = past.parent(c.id)
            if into is None and p is not None and p.cls == "cup":
                into = p.name
    base = ([c for c in cups if c.name == into] + [cups[graph.seed % 2]])[0]
    top = [c for c in cups if c.id != base.id][0]
    if graph.placed(top.id, "on", base.id):
        return ("done", [])
    return act(graph, [top.id, "on", base.id])



def act(graph, move):
    obj, rel, dst = move
    name, dst_name = graph.get(obj).name, graph.get(dst).name
    if not graph.is_held(obj):
        return graph.pick(obj)
    if rel == "in":
        return ("put the " + name + " inside the " + dst_name, [obj, dst])
    return ("stack the " + name + " on the " + dst_name, [obj, dst])


def policy(graph):
    plan, fresh = bind_plan(graph)
    if plan is None:
        return from_the_present(graph)
    k = graph.memory("done", 0)
    while k < len(plan) and graph.placed(plan[k][0], plan[k][1], plan[k][2]):
        moved = graph.get(plan[k][0])
        # Done only if it was moved since the last move (a cup standing behind another can look
        # "on" it); a plan bound just now has no past to check against.
        if not fresh and (moved.held_at is None or moved.held_at < graph.memory("since", 0)):
            break
        k += 1
        graph.remember("done", k)
        graph.remember("since", graph.step)
        fresh = False
    if k == len(plan):
        return ("done", [])
    h = graph.holding
    if h is not None and h.cls in ("cube", "cup") and h.id != plan[k][0] and h.held_for >= 3:
        # Another object held for steps: grasped by mistake. Set it down first.
        return ("put down the " + h.name, [h.id])
    return act(graph, plan[k])
