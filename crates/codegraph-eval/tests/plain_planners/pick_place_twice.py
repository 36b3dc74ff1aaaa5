# Pick-and-Place Twice, written the paper's way (a test fixture, not a reference planner): bind
# the roles once from the graph, then re-issue the current subtask until the graph shows it
# done. Start and end look alike, so progress lives in graph.task_memory.

def held(graph, oid):
    return graph.holding is not None and graph.holding.id == oid


def placed(graph, oid, dst):
    return graph.has(oid, "on", dst) and not held(graph, oid)


def remembered(graph, key):
    for entry in graph.task_memory:
        if isinstance(entry, dict) and key in entry:
            return entry[key]
    return None


def bind(graph):
    plan = remembered(graph, "plan")
    if plan is not None:
        return plan
    on_plates = []
    for cube in graph.find("cube"):
        parent = graph.parent(cube.id)
        if parent is not None and parent.cls == "plate":
            on_plates.append(cube)
    if not on_plates:
        raise ValueError("no cube on a plate")
    cube = on_plates[0]
    start = graph.parent(cube.id)
    others = [p for p in graph.find("plate") if p.id != start.id]
    if not others:
        raise ValueError("no other plate")
    plan = [[cube.id, others[0].id], [cube.id, start.id]]
    graph.task_memory.append({"plan": plan})
    return plan


def policy(graph):
    plan = bind(graph)
    k = len([e for e in graph.task_memory if isinstance(e, dict) and "done" in e])
    while k < len(plan) and placed(graph, plan[k][0], plan[k][1]):
        graph.task_memory.append({"done": k})
        k += 1
    if k == len(plan):
        return ("done", [])
    cube, plate = plan[k]
    name = graph.get(cube).name
    if held(graph, cube):
        return ("put the " + name + " on the " + graph.get(plate).name, [cube, plate])
    parent = graph.parent(cube)
    return ("pick up the " + name, [cube] + ([parent.id] if parent is not None else []))
