# Swap Cups, written the paper's way (a test fixture, not a reference planner): the cup named
# first goes to the free plate, the other cup onto its plate, then the first onto the other's.
# The plates are bound once from the graph and kept in graph.task_memory.

def held(graph, oid):
    return graph.holding is not None and graph.holding.id == oid


def placed(graph, oid, dst):
    return graph.has(oid, "on", dst) and not held(graph, oid)


def remembered(graph, key):
    for entry in graph.task_memory:
        if isinstance(entry, dict) and key in entry:
            return entry[key]
    return None


def cup_on_a_plate(graph, color):
    for cup in graph.find("cup", color=color):
        parent = graph.parent(cup.id)
        if parent is not None and parent.cls == "plate":
            return cup, parent
    raise ValueError("no " + color + " cup on a plate")


def bind(graph):
    plan = remembered(graph, "plan")
    if plan is not None:
        return plan
    first_color = "black" if "start with the black" in graph.instruction else "blue"
    second_color = "blue" if first_color == "black" else "black"
    first, first_plate = cup_on_a_plate(graph, first_color)
    second, second_plate = cup_on_a_plate(graph, second_color)
    free = [p for p in graph.find("plate") if not graph.children(p.id)]
    if not free:
        raise ValueError("no free plate")
    plan = [[first.id, free[0].id], [second.id, first_plate.id], [first.id, second_plate.id]]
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
    cup, plate = plan[k]
    name = graph.get(cup).name
    if held(graph, cup):
        return ("put the " + name + " on the " + graph.get(plate).name, [cup, plate])
    parent = graph.parent(cup)
    return ("pick up the " + name, [cup] + ([parent.id] if parent is not None else []))
