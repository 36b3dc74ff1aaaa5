# Pick-and-Place Twice, written the paper's way (a test fixture, not a reference planner): bind
# the roles once from the graph, then re-issue the current subtask until the graph shows it
# done. Start and end look alike, so progress lives in graph.task_memory.

def bind(graph):
    plan = graph.memory("plan")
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
    graph.remember("plan", plan)
    return plan


def policy(graph):
    plan = bind(graph)
    k = graph.memory("done", 0)
    while k < len(plan) and graph.placed(plan[k][0], "on", plan[k][1]):
        k += 1
        graph.remember("done", k)
    if k == len(plan):
        return ("done", [])
    cube, plate = plan[k]
    name = graph.get(cube).name
    if graph.is_held(cube):
        return ("put the " + name + " on the " + graph.get(plate).name, [cube, plate])
    parent = graph.parent(cube)
    return ("pick up the " + name, [cube] + ([parent.id] if parent is not None else []))
