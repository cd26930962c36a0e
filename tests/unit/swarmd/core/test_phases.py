"""The transition table itself (`swarmd.core.phases`): its shape, read as data.

That every entry is reachable, and that an unlisted one raises, is driven through a
real node in tests/unit/swarmd/core/test_node.py.
"""

from __future__ import annotations

import ast
from pathlib import Path

import swarmd.core
from swarmd.core.phases import (
    NODE_EFFECTS,
    TERMINAL,
    TRANSITIONS,
    WITHDRAW_REASONS,
    Effect,
    Phase,
    Trigger,
)

ACTIVE = [p for p in Phase if p not in TERMINAL]
LEAVING = {Trigger.SOLVED, Trigger.ADOPTED, Trigger.LAST_STEP}


def test_terminal_phases_have_no_exits() -> None:
    assert not [key for key in TRANSITIONS if key[0] in TERMINAL]


def test_every_trigger_and_effect_is_used() -> None:
    assert {trigger for _, trigger in TRANSITIONS} == set(Trigger)
    assert {e for t in TRANSITIONS.values() for e in t.effects} == set(Effect)


def test_every_phase_before_our_own_decision_can_adopt() -> None:
    for phase in ACTIVE:
        assert TRANSITIONS[(phase, Trigger.ADOPTED)].next is Phase.FLY
        assert TRANSITIONS[(phase, Trigger.LAST_STEP)].next is Phase.DONE


def entries_into(phase: Phase) -> set[tuple[Phase, Trigger]]:
    return {key for key, transition in TRANSITIONS.items() if transition.next is phase}


def test_only_the_last_decide_deadline_gives_up_and_only_the_last_step_finishes() -> None:
    assert entries_into(Phase.ABORTED) == {(Phase.DECIDE, Trigger.RETRIES_SPENT)}
    assert {trigger for _, trigger in entries_into(Phase.DONE)} == {Trigger.LAST_STEP}


def test_every_exit_from_fly_releases_the_held_decide_and_nothing_else_does() -> None:
    for (phase, trigger), transition in TRANSITIONS.items():
        releases = Effect.RELEASE_DECIDE in transition.effects
        leaves_fly = phase is Phase.FLY and trigger is not Trigger.START
        assert releases == leaves_fly, (phase, trigger)


def test_leaving_a_step_records_the_decision_first_and_moves_on() -> None:
    for (phase, trigger), transition in TRANSITIONS.items():
        if trigger not in LEAVING:
            assert Effect.RECORD_DECISION not in transition.effects, (phase, trigger)
            assert Effect.SETTLE_REPORT not in transition.effects, (phase, trigger)
            continue
        # Adopting settles our own report first (reveal or withdraw): nobody waits for it.
        settles = trigger is not Trigger.SOLVED  # a solve comes after our reveal
        effects = transition.effects
        assert (effects[0] is Effect.SETTLE_REPORT) == settles, (phase, trigger)
        assert effects[int(settles)] is Effect.RECORD_DECISION
        assert Effect.LEAVE_STEP in transition.effects
        last = trigger is Trigger.LAST_STEP
        assert (Effect.FINISH in transition.effects) == last
        assert (Effect.SEND_DECIDE in transition.effects) == last  # no next point to wait for
        assert (Effect.NEXT_STEP in transition.effects) == (not last)


def test_an_ask_changes_nothing_but_what_is_published() -> None:
    asks = {key: t for key, t in TRANSITIONS.items() if key[1] is Trigger.ASK_DUE}
    assert {phase for phase, _ in asks} == {Phase.REVEAL, Phase.DECIDE}
    for (phase, _), transition in asks.items():
        assert transition == (phase, (Effect.ASK,), False)  # same phase, its clock running
    assert all(t.restarts for key, t in TRANSITIONS.items() if key not in asks)


def test_the_effects_that_feed_the_node_come_last() -> None:
    # They may fire a further transition, which must find this one's effects all done.
    for key, transition in TRANSITIONS.items():
        fed = [i for i, e in enumerate(transition.effects) if e in NODE_EFFECTS]
        assert fed in ([], [len(transition.effects) - 1]), key


def test_every_withdrawal_names_its_reason() -> None:
    withdrawing = {t for (_, t), v in TRANSITIONS.items() if Effect.WITHDRAW in v.effects}
    assert withdrawing == set(WITHDRAW_REASONS)
    assert set(WITHDRAW_REASONS.values()) == {"unreachable", "no_fix", "late"}


def phase_assignments(path: Path) -> list[str]:
    """The functions in `path` that assign an attribute named `phase`."""
    found = []
    for function in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(function, ast.FunctionDef):
            continue
        for node in ast.walk(function):
            targets = node.targets if isinstance(node, ast.Assign) else []
            targets += [node.target] if isinstance(node, ast.AugAssign | ast.AnnAssign) else []
            names = [t for target in targets for t in ast.walk(target)]
            if any(isinstance(t, ast.Attribute) and t.attr == "phase" for t in names):
                found.append(f"{path.name}:{function.name}")
    return found


def test_only_node_fire_sets_the_phase() -> None:
    core = Path(swarmd.core.__file__).parent
    found = [f for path in sorted(core.glob("*.py")) for f in phase_assignments(path)]
    # IllegalTransitionError keeps the phase it was raised in, as a field.
    assert sorted(found) == ["node.py:_fire", "phases.py:__init__"]
