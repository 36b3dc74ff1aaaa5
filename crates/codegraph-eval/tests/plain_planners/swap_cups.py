# Swap Cups, written the paper's way (a test fixture, not a reference planner): the cup named
# first goes to the free plate, the other cup onto its plate, then the first onto the other's.
# The plates are bound once from the graph and kept in graph.task_memory.

def cup_on_a_plate(graph, color):
    for cup in graph.find("cup", color=color):
        parent = graph.parent(cup.id)
        if parent is not None and parent.cls == "plate":
            return cup, parent
    raise ValueError("no " + color + " cup on a plate")


def bind(graph):
    plan = graph.memory("plan")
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
    cup, plate = plan[k]
    name = graph.get(cup).name
    if graph.is_held(cup):
        return ("put the " + name + " on the " + graph.get(plate).name, [cup, plate])
    parent = graph.parent(cup)
    return ("pick up the " + name, [cup] + ([parent.id] if parent is not None else []))
