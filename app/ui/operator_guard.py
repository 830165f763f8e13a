"""Only the operating client acts: a callback wrapped here runs for the operator (or for this
process's own calls) and tells anyone else, in a notification, who operates. Stop is never
wrapped: anyone may stop the robot."""

from __future__ import annotations


def tell_read_only(client, operator: int | None) -> None:
    if client is None:
        return
    who = "nobody operates" if operator is None else f"client {operator} operates"
    client.add_notification("Read-only", f"{who}: press Take control to operate "
                            "(Stop works for everyone).", color="yellow", auto_close_seconds=5.0)


def operator_only(runtime, fn):
    """A viser callback that calls fn(event) only for the operator."""
    def handler(event):
        if runtime.may_operate(getattr(event, "client_id", None)):
            return fn(event)
        tell_read_only(getattr(event, "client", None), runtime.operator)
        return None
    return handler
