"""The simulated world of a task (cups, a measuring cup of rice and a pot, a drawer, on a
table), built from its task file, and the world's verdict: success judged by the state of the
objects, never by the sequence. Used by the headless task runner and by the app."""

from __future__ import annotations

from app.tasks.task_file import Task
from drivers.sim.objects import Cup, Drawer, TaskObjects, WorldParams


def build_task_objects(task: Task) -> TaskObjects:
    w = task.spec.world
    cups = [Cup(c.name, c.position_m, c.radius_top_m, c.radius_bottom_m, c.height_m,
                tuple(c.color_bgr), rice=c.rice, kind=kind, movable=kind != "pot")
            for kind, group in (("cup", w.cup), ("measuring_cup", w.measuring_cup),
                                ("pot", w.pot)) for c in group]
    drawers = [Drawer(d.name, d.closed_handle_m, d.axis, d.travel_m) for d in w.drawer]
    return TaskObjects(WorldParams(table_z_m=w.table_z_m, capture_m=w.capture_m,
                                   gripper_length_m=w.gripper_length_m), cups, drawers)


def judge(task: Task, world: TaskObjects) -> tuple[bool, str | None]:
    """Success by the state of the world, with the reason in words when it failed."""
    s = task.spec.success
    if s is None:
        return True, None
    if s.kind == "stacked":
        for outer, inner in zip(s.stack, s.stack[1:], strict=False):
            if not world.is_inside(inner, outer):
                return False, f"{inner} is not inside {outer}"
        return True, None
    if s.kind == "poured":
        pot = next(c for c in world.cups if c.kind == "pot")
        if pot.rice < s.min_fraction:
            return False, (f"{pot.rice * 100:.0f} % of the rice is in the pot "
                           f"({s.min_fraction * 100:.0f} % needed)")
        return True, None
    drawer = world.drawers[0]
    fraction = drawer.opening_m / drawer.travel_m
    if fraction < s.min_fraction:
        return False, (f"the drawer opened {fraction * 100:.0f} % of its travel "
                       f"({s.min_fraction * 100:.0f} % needed)")
    return True, None


def measure(task: Task, world: TaskObjects) -> dict:
    """What the world says, for the results: rice in the pot, drawer opening, cup nesting."""
    if task.spec.success is None:
        return {}
    kind = task.spec.success.kind
    if kind == "poured":
        return {"rice_in_pot": next(c.rice for c in world.cups if c.kind == "pot"),
                "spilled": world.spilled}
    if kind == "drawer_opened":
        d = world.drawers[0]
        return {"drawer_opened_fraction": d.opening_m / d.travel_m}
    stack = task.spec.success.stack
    return {"nested": [world.is_inside(i, o) for o, i in zip(stack, stack[1:], strict=False)]}
