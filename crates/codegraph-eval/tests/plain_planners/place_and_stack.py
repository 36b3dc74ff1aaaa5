# Place-and-Stack, written the paper's way (a test fixture, not a reference planner): the cube
# into the cup it starts near, then the other cup stacked on that cup. The cube is hidden once
# inside, so which cup holds it is bound once and kept in graph.task_memory.

def held(graph, oid):
    return graph.holding is not None and graph.holding.id == oid


def placed(graph, oid, rel, dst):
    return graph.has(oid, rel, dst) and not held(graph, oid)


def remembered(graph, key):
    for entry in graph.task_memory:
        if isinstance(entry, dict) and key in entry:
            return entry[key]
    return None


def bind(graph):
    plan = remembered(graph, "plan")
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
    graph.task_memory.append({"plan": plan})
    return plan


def policy(graph):
    plan = bind(graph)
    k = len([e for e in graph.task_memory if isinstance(e, dict) and "done" in e])
    while k < len(plan) and placed(graph, plan[k][0], plan[k][1], plan[k][2]):
        graph.task_memory.append({"done": k})
        k += 1
    if k == len(plan):
        return ("done", [])
    obj, rel, dst = plan[k]
    name, dst_name = graph.get(obj).name, graph.get(dst).name
    if held(graph, obj):
        if rel == "in":
            return ("put the " + name + " inside the " + dst_name, [obj, dst])
        return ("stack the " + name + " on the " + dst_name, [obj, dst])
    parent = graph.parent(obj)
    return ("pick up the " + name, [obj] + ([parent.id] if parent is not None else []))
