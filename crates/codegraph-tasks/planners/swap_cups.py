# Swap Cups: swap the plates of the black and the blue cup using the empty plate as a buffer,
# starting with the cup the instruction names ("start with the black cup" / "... blue cup").

def plate_under(graph, obj_id):
    """The plate the object stands on, if any. Perception can give an object more than one
    support (a cup standing behind another one also looks "on" it); the plate is the one that
    counts here, whichever edge came first."""
    for e in graph.edges:
        if e.src == obj_id and e.rel == "on":
            dst = graph.get(e.dst)
            if dst is not None and dst.cls == "plate":
                return dst
    return None


def cup(graph, color):
    """The cup of that colour the task means: the one in the hand, else one on a plate (a cup
    of the same colour standing on the table is clutter; only the relation tells them apart)."""
    if graph.holding is not None and graph.holding.cls == "cup" and graph.holding.attrs.get("color") == color:
        return graph.holding
    found = graph.find("cup", color=color)
    on_plates = [c for c in found if plate_under(graph, c.id) is not None]
    if on_plates:
        return on_plates[0]
    return found[0] if found else None


def is_held(graph, obj_id):
    return graph.holding is not None and graph.holding.id == obj_id


def placed(graph, obj_id, dst_id):
    return graph.has(obj_id, "on", dst_id) and not is_held(graph, obj_id)


def first_color(instruction):
    """The cup to move first, read from the instruction (black unless blue is named first)."""
    text = instruction.lower()
    at = text.find("start with")
    if at >= 0:
        rest = text[at:]
        black, blue = rest.find("black"), rest.find("blue")
        if blue >= 0 and (black < 0 or blue < black):
            return "blue"
    return "black"


def empty_plate(graph, plates):
    """A plate with nothing on it (the buffer)."""
    for p in plates:
        if not graph.children(p.id):
            return p
    return None


def memory_entry(graph, key):
    """The task-memory dict stored under `key`, created empty the first time."""
    for entry in graph.task_memory:
        if isinstance(entry, dict) and key in entry:
            return entry[key]
    entry = {key: {}}
    graph.task_memory.append(entry)
    return entry[key]


def forget(graph, key):
    """Drops the task-memory entry stored under `key` (memory_entry's), if any."""
    for i, entry in enumerate(graph.task_memory):
        if isinstance(entry, dict) and key in entry:
            graph.task_memory.pop(i)
            return


def near_plate(graph, c, taken):
    """The one plate next to cup `c` with nothing on it, other than `taken`, if exactly one is:
    where the cup most likely stands when perception cannot tell (its base hidden from the
    oblique view, the plate out of the arm camera's sight)."""
    plates = [
        p for p in graph.find("plate")
        if p.id not in taken and not graph.children(p.id) and graph.has(c.id, "near", p.id)
    ]
    return plates[0] if len(plates) == 1 else None


def remember_starts(graph, cups):
    """Each cup's start plate, from the first step that shows it: perception may see what a
    cup stands on only later (hidden behind its look-alike at the start), and by the time the
    other cup's plate shows, the first may have moved. A cup this planner has moved (staged)
    is not at its start any more. Where no step has shown it yet, the latest guess from the
    plates next to it (near_plate) is kept too, for a cup lifted before its plate showed."""
    starts = memory_entry(graph, "starts")
    staged = memory_entry(graph, "staged")
    guesses = memory_entry(graph, "near_starts")
    for c in cups:
        if c is None or c.id in starts or c.id in staged or is_held(graph, c.id):
            continue
        p = plate_under(graph, c.id)
        if p is not None:
            starts[c.id] = p.id
            continue
        others = [v for k, v in starts.items() if k != c.id]
        guess = near_plate(graph, c, others)
        if guess is not None:
            guesses[c.id] = guess.id
    return starts, staged


def start_of(graph, c, starts, staged):
    """Cup `c`'s start plate: as seen, else (once it has been lifted, so no step will show it)
    the latest guess from the plates next to it."""
    if c.id in starts:
        return graph.get(starts[c.id])
    moved = is_held(graph, c.id) or c.id in staged
    guess = memory_entry(graph, "near_starts").get(c.id)
    return graph.get(guess) if moved and guess is not None else None


def staging_plate(graph, held):
    """Where to set the held cup down while the roles are unknown: a free plate other than its
    own start, preferring one where no other cup was seen or guessed to stand (a cup seen
    from the side hides the plate under it, so that plate looks free), and then one seen now
    (a plate node no view shows may be a detector's phantom the arm cannot find)."""
    starts = memory_entry(graph, "starts")
    guesses = memory_entry(graph, "near_starts")
    own = starts.get(held.id)
    taken = [v for k, v in starts.items() if k != held.id] + [v for k, v in guesses.items() if k != held.id]
    free = [p for p in graph.find("plate") if p.id != own and not graph.children(p.id)]
    clear = [p for p in free if p.id not in taken]
    for group in (clear, free):
        seen = [p for p in group if p.visible]
        if seen or group:
            return (seen or group)[0]
    return None


def by_elimination(graph, first, c, known, staged):
    """The start plate of cup `c` (either cup) when no step showed it, once the first cup
    stands staged on the buffer and the other cup's start (`known`) is known: the plate that is
    neither (the one left, else the one guessed or, for the second cup, seen next to it among
    those left; the staged first cup stands next to where it was staged)."""
    if first.id not in staged or is_held(graph, first.id):
        return None
    buffer = plate_under(graph, first.id)
    if buffer is None:
        return None
    rest = [p for p in graph.find("plate") if p.id not in (known.id, buffer.id)]
    if len(rest) == 1:
        return rest[0]
    guess = memory_entry(graph, "near_starts").get(c.id)
    if guess in [p.id for p in rest]:
        return graph.get(guess)
    if c.id == first.id:
        return None
    near = [p for p in rest if graph.has(c.id, "near", p.id)]
    return near[0] if len(near) == 1 else None


def bind_swap_plan(graph):
    """Role binding, once: the two cups, their start plates and the buffer; the three transfers
    respect container exclusivity (one cup per plate). Until every role is known, what is known
    is remembered (remember_starts)."""
    for entry in graph.task_memory:
        if isinstance(entry, dict) and "swap_plan" in entry:
            return entry["swap_plan"]
    first_c = first_color(graph.instruction)
    second_c = "blue" if first_c == "black" else "black"
    first, second = cup(graph, first_c), cup(graph, second_c)
    starts, staged = remember_starts(graph, [first, second])
    if first is None or second is None:
        return None
    first_plate = start_of(graph, first, starts, staged)
    second_plate = start_of(graph, second, starts, staged)
    if second_plate is None and first_plate is not None:
        second_plate = by_elimination(graph, first, second, first_plate, staged)
    elif first_plate is None and second_plate is not None:
        first_plate = by_elimination(graph, first, first, second_plate, staged)
    if first_plate is None or second_plate is None or first_plate.id == second_plate.id:
        return None
    if first.id in staged:
        # Already set down on a free plate while the roles were unknown: that is the buffer.
        buffer = None if is_held(graph, first.id) else plate_under(graph, first.id)
    else:
        others = [p for p in graph.find("plate") if p.id not in (first_plate.id, second_plate.id)]
        buffer = empty_plate(graph, others)
    if buffer is None or buffer.id in (first_plate.id, second_plate.id):
        return None
    plan = [[first.id, buffer.id], [second.id, first_plate.id], [first.id, second_plate.id]]
    # Bound: what was remembered to bind it is no longer needed.
    for key in ("starts", "staged", "near_starts"):
        forget(graph, key)
    graph.task_memory.append({"swap_plan": plan})
    return plan


def rename(plan, old, new):
    """Every step of `plan` that moves `old` moves `new` instead (the tracker's id for the
    object changed)."""
    for step in plan:
        if step[0] == old:
            step[0] = new


WRONG_HAND_STEPS = 3


def holds_another(graph, obj):
    """Whether the hand has held a cup other than `obj` for `WRONG_HAND_STEPS` steps in a row
    (counted in task_memory). The tracker may name the held cup wrongly for a step or two
    around a grasp; for longer, the hand holds a look-alike grasped by mistake, or a cup whose
    transfer is done, and no pick can follow until it is set down."""
    count = memory_entry(graph, "wrong_hand")
    h = graph.holding
    if h is None or h.cls != "cup" or h.id == obj:
        count.clear()
        return False
    n = count.get(h.id, 0) + 1
    count.clear()
    count[h.id] = n
    return n >= WRONG_HAND_STEPS


def follow_the_plate(graph, plan, k):
    """The cup transfer `k` moves, when the one bound is not where the plan has it and the hand
    is empty. Unseen (the tracker lost its node, left stale where it was last seen; the cup came
    back as a new one): the one cup just like it standing on the transfer's destination (the
    transfer is done), else on the plate it starts from (the one the previous transfer freed,
    or the buffer). Seen, but on neither plate (its node has drifted onto a look-alike on the
    table): the one just like it on the plate it starts from. The plan, kept in task_memory,
    is rewritten to its id."""
    obj = plan[k][0]
    o = graph.get(obj)
    if o is None or graph.holding is not None:
        return plan
    src = plan[(k + 1) % len(plan)][1]
    if o.visible:
        if graph.has(obj, "on", src) or graph.has(obj, "on", plan[k][1]):
            return plan
        plates = (src,)
    else:
        plates = (plan[k][1], src)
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
    """The plate transfer `k` goes to, when the hand holds its cup and the plate bound has been
    seen in no view for `UNSEEN_DESTINATION_STEPS` steps in a row (counted in task_memory): the
    tracker lost its node and a new one took the plate's sightings, and the arm waits over a
    plate no view shows. Then the one plate seen now just like it (its colour) that the plan
    does not use and nothing stands on is it; after twice as many steps, the one such plate of
    any colour (the plate's colour was misread when its node was made, the new node has it
    right). The plan, kept in task_memory, is rewritten to its id."""
    count = memory_entry(graph, "unseen_plate")
    obj, dst = plan[k]
    d = graph.get(dst)
    if d is None or d.visible or not is_held(graph, obj):
        count.clear()
        return plan
    n = count.get(dst, 0) + 1
    count.clear()
    count[dst] = n
    if n < UNSEEN_DESTINATION_STEPS:
        return plan
    used = [step[1] for step in plan]
    free = [p for p in graph.find(d.cls) if p.visible and p.id not in used and not graph.children(p.id)]
    like = [p for p in free if p.attrs == d.attrs]
    if len(like) != 1 and n >= 2 * UNSEEN_DESTINATION_STEPS:
        like = free
    if len(like) == 1:
        for step in plan:
            if step[1] == dst:
                step[1] = like[0].id
        count.clear()
    return plan


def pick_view(graph, obj_id):
    """A pick's relevant objects: the object and what it stands on (the executor sees whether
    it stands on a plate or the table, which places it in an oblique view)."""
    parent = graph.parent(obj_id)
    return [obj_id] + ([parent.id] if parent is not None else [])


def note_a_lift(graph):
    """Remembers (until the next transfer completes) that the hand has held a cup: no transfer
    is done without one, whatever perception says (a cup standing behind a plate can look
    "on" it). With no memory from an earlier step (the first step, or a baseline whose memory
    starts empty every step) there is nothing to check against: the present decides alone."""
    fresh = not any(isinstance(e, dict) and "lifted" in e for e in graph.task_memory)
    lifted = memory_entry(graph, "lifted")
    if graph.holding is not None and graph.holding.cls == "cup":
        lifted["cup"] = True
    # Not stored: it holds for this call only.
    return {"fresh": True} if fresh else lifted


def policy(graph):
    lifted = note_a_lift(graph)
    plan = bind_swap_plan(graph)
    if plan is None:
        # Roles cannot be bound from this state (a cup is in the hand and no memory says where
        # it came from): best effort from the present alone, stage the held cup on a free plate.
        held = graph.holding
        if held is not None:
            buffer = staging_plate(graph, held)
            if buffer is not None:
                # Remembered as moved: where it stands next is not where it started.
                memory_entry(graph, "staged")[held.id] = True
                return ("put the " + held.name + " on the " + buffer.name, [held.id, buffer.id])
            # No free plate to be seen: keep holding it and look again (set down anywhere but
            # the buffer, the first cup would break the swap's first move).
            return ("pick up the " + held.name, [held.id])
        # Not yet known which plate a cup stands on (hidden behind its look-alike from here):
        # start towards the cup the swap moves first. Its pick needs no plate, and the arm's
        # camera, coming over the cup, sees the plate under it; the roles are bound at the
        # next step that shows it.
        first = cup(graph, first_color(graph.instruction))
        if graph.holding is None and first is not None:
            return ("pick up the " + first.name, pick_view(graph, first.id))
        raise ValueError("swap cups needs a black and a blue cup on two plates and an empty plate")
    k = len([e for e in graph.task_memory if isinstance(e, dict) and "done" in e])
    while k < len(plan):
        plan = follow_the_plate(graph, plan, k)
        if not lifted or not placed(graph, plan[k][0], plan[k][1]):
            break
        graph.task_memory.append({"done": k})
        lifted.clear()
        k += 1
    if k >= len(plan):
        held = graph.holding
        if held is not None and held.cls == "cup":
            # Every cup is where it goes, yet the hand holds one (a look-alike): the task ends
            # with the hand empty.
            return ("put down the " + held.name, [held.id])
        return ("done", [])
    plan = follow_the_destination(graph, plan, k)
    obj, dst = plan[k]
    if holds_another(graph, obj):
        held, o = graph.holding, graph.get(obj)
        if k > 0 or o is None or held.attrs != o.attrs:
            # Set down where it was picked up, then go on.
            return ("put down the " + held.name, [held.id])
        # In the first transfer, a cup like the first one held for steps is most often that
        # one under another node's name (its node drifted onto the look-alike), and setting
        # the first cup down anywhere but the buffer would break the swap's first move: the
        # hand is followed.
        rename(plan, obj, held.id)
        obj = held.id
    name, dst_name = graph.get(obj).name, graph.get(dst).name
    if is_held(graph, obj):
        return ("put the " + name + " on the " + dst_name, [obj, dst])
    return ("pick up the " + name, pick_view(graph, obj))
