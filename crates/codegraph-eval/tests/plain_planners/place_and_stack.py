# Place-and-Stack, written the paper's way (a test fixture, not a reference planner): the cube
# into the cup it starts near, then the other cup stacked on that cup. The cube is hidden once
# inside, so which cup holds it is bound once and kept in graph.task_memory.

def bind(graph):
    plan = graph.memory("plan")
    if plan is not None:
        return plan
    cubes = graph.find("cube")
    cups = graph.find("cup")
    if not cubes or len(cups) < 2:
        raise ValueError("needs a cube and two cups")
    cube = cubes[0]
    near = [c for c in cups if graph.has(cube.id, "near", c.id)]
    target = near[0] if near else cups[0]
    other = [c for c in cups if c.id != target.id][0]
    plan = [[cube.id, "in", target.id], [other.id, "on", target.id]]
    graph.remember("plan", plan)
    return plan


def policy(graph):
    plan = bind(graph)
    k = graph.memory("done", 0)
    while k < len(plan) and graph.placed(plan[k][0], plan[k][1], plan[k][2]):
        k += 1
        graph.remember("done", k)
    if k == len(plan):
        return ("done", [])
    obj, rel, dst = plan[k]
    name, dst_name = graph.get(obj).name, graph.get(dst).name
    if graph.is_held(obj):
        if rel == "in":
            return ("put the " + name + " inside the " + dst_name, [obj, dst])
        return ("stack the " + name + " on the " + dst_name, [obj, dst])
    parent = graph.parent(obj)
    return ("pick up the " + name, [obj] + ([parent.id] if parent is not None else []))
