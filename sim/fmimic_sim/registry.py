"""The task registry: every task module, its variants, and a lookup that refuses unknown names."""

from __future__ import annotations

from types import ModuleType

from .errors import UnknownTaskError
from .tasks import (
    brush_pan,
    open_door,
    open_drawer,
    open_microwave,
    peg_insertion,
    pick_up_cup,
    pour_cup_to_cup,
    press_button,
    put_fruit_on_plate,
    reach_target,
    sauce_spread,
    stack_block,
    sweep_table,
    take_lid_off_saucepan,
)

_MODULES: tuple[ModuleType, ...] = (
    reach_target,
    pick_up_cup,
    press_button,
    stack_block,
    put_fruit_on_plate,
    take_lid_off_saucepan,
    open_drawer,
    open_door,
    open_microwave,
    sauce_spread,
    brush_pan,
    sweep_table,
    pour_cup_to_cup,
    peg_insertion,
)

TASKS: dict[str, ModuleType] = {m.NAME: m for m in _MODULES}


def get(name: str) -> ModuleType:
    try:
        return TASKS[name]
    except KeyError:
        raise UnknownTaskError(name, sorted(TASKS)) from None


def listing() -> list[dict]:
    """Task name, instruction text and variants, in registry order."""
    return [{"name": m.NAME, "text": m.TEXT, "variants": list(m.VARIANTS)} for m in _MODULES]
