"""CodeGraph planner API (codegraph.planner/v1)

You write a Python program that defines `policy(graph)`. CodeGraph calls it once per replanning
step (after every action chunk) with the current semantic graph, and your return value tells the
robot what to do next. The program runs in a sandbox: no imports, no files, no network, no
clock; a few milliseconds and megabytes at most. Module-level code may only define functions
and constants; everything else happens inside `policy`.

graph (read-only; rebuilt for every call):
  graph.step          int, the replanning step (0 at the start)
  graph.instruction   str, the long-horizon task instruction
  graph.objects       list[Obj], the task-relevant objects
  graph.edges         list[Edge], their relations
  graph.holding       Obj or None, what the gripper holds
  graph.seed          int, a per-episode seed for symmetric tie-breaks (no randomness here)
  graph.history       list of earlier graphs, oldest first, each with .step .objects .edges
                      .holding and the helpers below (ids their own); empty except in the
                      evaluation's `history` baseline
  graph.task_memory   list, YOURS: append to it (str, int, float, bool, None, list, dict);
                      it persists across calls and is the only state that does
Obj:   .id (str, stable: it follows the object, so bind roles to ids once; when two nodes
       turn out to be one object, the younger id is retired and task_memory is rewritten to
       name the older; after a pick of X, or a put of the held X, a held look-alike of X is
       X; an object set down keeps its id where it rests until it is picked up again: no
       planner needs to chase an object by where it should be), .name (e.g. "black cup"),
       .cls (e.g. "cup"), .attrs (dict, e.g. {"color": "black"}), .visible (bool: seen now;
       an occluded object keeps its node and its last relations), .held_at (int or None: the
       last step at which the hand held it), .held_for (int: steps in a row the hand has held
       it up to now; 0 when not held). A move of X is real only if X.held_at is at or after
       the step the move began (an object standing behind a plate can look "on" it unmoved).
Edge:  .src, .rel ("in" | "on" | "near"), .dst (object ids); "near" appears in both directions
Helpers:
  graph.get(id) -> Obj or None
  graph.find(cls=None, **attrs) -> list[Obj]       e.g. graph.find("cup", color="black")
  graph.has(src, rel, dst) -> bool                 e.g. graph.has(cube.id, "in", cup.id)
  graph.parent(id) -> Obj or None                  what the object is in or on
  graph.children(id) -> list[Obj]                  what is in or on the object
  graph.is_held(id) -> bool                        the gripper holds it
  graph.placed(src, rel, dst) -> bool              has(src, rel, dst) and src is not held:
                                                   a put is done only once the hand let go
  graph.pick(id) -> (subtask, relevant)            ("pick up the <name>", [id] + what it
                                                   stands on: that shows how high it stands)
Task memory by key (entries are dicts; these keep one entry per key):
  graph.memory(key, default=None) -> value         what remember stored under key, else default
  graph.remember(key, value)                       store value under key (replacing it)

Return (subtask, relevant):
  subtask   a short imperative instruction in the executor's grammar:
              "pick up the <name>", "put the <name> on the <name>",
              "put the <name> inside the <name>", "stack the <name> on the <name>",
              "put down the <name>" (the held object, set down where it was picked up)
  relevant  list of the object ids the subtask needs (the robot sees only these): the object
            acted on first, then the destination; a pick may add what the object stands
            on (graph.parent), which shows the robot how high it stands
Return ("done", []) when the task is complete.

Pattern: bind roles once and store the plan (graph.remember("plan", plan)); each call, read
it back (graph.memory("plan")), check with graph predicates (graph.placed, graph.is_held)
whether the current subtask is satisfied; if so record it as completed (e.g.
graph.remember("done", k)) and move on; otherwise re-issue it. Never repeat a completed
subtask, and say done only with the hand empty.

When the graph lacks what the task needs (no object fits a role), raise an exception that says
what is missing (e.g. raise ValueError("no black cup on a plate")). Then no new subtask is given
(the robot holds, or moves its cameras to see what is hidden), the scene is observed again and
policy is called on the updated graph, up to 5 steps in a row; task_memory keeps what the last
call that returned stored. A 6th raise in a row ends the task with that error.
"""


class _CgObj:
    def __init__(self, t):
        self.id = t[0]
        self.name = t[1]
        self.cls = t[2]
        self.attrs = t[3]
        self.visible = t[4]
        self.held_at = t[5]
        self.held_for = t[6]

    def __repr__(self):
        return "Obj(" + repr(self.id) + ")"


class _CgEdge:
    def __init__(self, t):
        self.src = t[0]
        self.rel = t[1]
        self.dst = t[2]

    def __repr__(self):
        return "Edge(" + repr(self.src) + ", " + repr(self.rel) + ", " + repr(self.dst) + ")"


class _CgGraph:
    def __init__(self, t):
        self.step = t[0]
        self.instruction = t[1]
        self.task_memory = t[5]
        self.seed = t[6]
        self.history = []
        if len(t) > 7:
            for h in t[7]:
                self.history.append(_CgGraph((h[0], t[1], h[1], h[2], h[3], [], t[6])))
        holding = t[4]
        objects = t[2]
        edges = t[3]
        self.objects = [_CgObj(o) for o in objects]
        self.edges = [_CgEdge(e) for e in edges]
        self.holding = None
        for o in self.objects:
            if o.id == holding:
                self.holding = o

    def get(self, id):
        for o in self.objects:
            if o.id == id:
                return o
        return None

    def find(self, cls=None, **attrs):
        out = []
        for o in self.objects:
            if cls is not None and o.cls != cls:
                continue
            if all(o.attrs.get(k) == v for k, v in attrs.items()):
                out.append(o)
        return out

    def has(self, src, rel, dst):
        for e in self.edges:
            if e.src == src and e.rel == rel and e.dst == dst:
                return True
        return False

    def parent(self, id):
        for e in self.edges:
            if e.src == id and e.rel != "near":
                return self.get(e.dst)
        return None

    def children(self, id):
        return [self.get(e.src) for e in self.edges if e.dst == id and e.rel != "near"]

    def is_held(self, id):
        return self.holding is not None and self.holding.id == id

    def placed(self, src, rel, dst):
        return self.has(src, rel, dst) and not self.is_held(src)

    def pick(self, id):
        parent = self.parent(id)
        return ("pick up the " + self.get(id).name, [id] + ([parent.id] if parent is not None else []))

    def memory(self, key, default=None):
        for entry in reversed(self.task_memory):
            if isinstance(entry, dict) and key in entry:
                return entry[key]
        return default

    def remember(self, key, value):
        # In place: a planner may hold graph.task_memory in a variable.
        i = len(self.task_memory) - 1
        while i >= 0:
            entry = self.task_memory[i]
            if isinstance(entry, dict) and len(entry) == 1 and key in entry:
                self.task_memory.pop(i)
            i -= 1
        self.task_memory.append({key: value})


def __cg_call(data):
    g = _CgGraph(data)
    out = policy(g)
    return (out, g.task_memory)


__cg_call(__cg_input)
