"""Closed loops run interleaved step by step: each in its own thread through the runner
(:func:`~ssmm_pin.closed_loop.runner.run`, unchanged: the same plant, the same metrics), one at a
time in a fixed round, so that every controller meets the machine's load of the same moments.

A loop's turn lasts from one control step to its next one (its solve, then the plant's step and
the runner's bookkeeping): only one thread is ever runnable, so no solve is timed while another
loop holds the interpreter.
"""

from __future__ import annotations

import dataclasses
import threading
import time

from ssmm_pin.closed_loop.runner import run
from ssmm_pin.control.base import Controller


class Turns:
    """Round-robin turns among named loops (one holder at a time); ``on_round`` is called each
    time the turn comes back to the first loop still running."""

    def __init__(self, names, on_round=None):
        self.order = list(names)
        self.active = set(self.order)
        self.current = self.order[0]
        self.on_round = on_round
        self._cond = threading.Condition()

    def wait(self, name: str) -> None:
        with self._cond:
            self._cond.wait_for(lambda: self.current == name)

    def _next(self, name: str) -> str | None:
        i = self.order.index(name)
        for step in range(1, len(self.order) + 1):
            cand = self.order[(i + step) % len(self.order)]
            if cand in self.active:
                return cand
        return None

    def pass_on(self, name: str, leaving: bool = False) -> None:
        """The holder ``name`` hands the turn to the next running loop (``leaving``: and stops)."""
        with self._cond:
            if leaving:
                self.active.discard(name)
            nxt = self._next(name)
            if nxt is not None and self.on_round is not None and self.order.index(nxt) <= self.order.index(name):
                self.on_round()
            self.current = nxt
            self._cond.notify_all()


class TakingTurns(Controller):
    """``inner`` stepping only on its turn (see :class:`Turns`); ``stats`` of every step kept in
    ``log``, with ``cpu_time`` [s]: the thread's CPU time of the step (unless ``inner`` reports
    its own, e.g. of another process). On a shared machine a process of lower priority waits while
    it is timed; CPU time does not count the waiting."""

    def __init__(self, inner: Controller, turns: Turns, key: str):
        super().__init__(inner.robot)
        self.inner, self.turns, self.key = inner, turns, key
        self.name = inner.name
        self.log: list[dict] = []

    def reset(self) -> None:
        self.inner.reset()
        self.log = []

    def step(self, t, measurement, reference):
        self.turns.pass_on(self.key)
        self.turns.wait(self.key)
        cpu = time.thread_time()
        cmd = self.inner.step(t, measurement, reference)
        cpu = time.thread_time() - cpu
        self.log.append({"cpu_time": cpu, **dataclasses.asdict(cmd.stats)})
        return cmd


def interleaved_runs(scenario, robot, controllers: dict, on_round=None) -> dict:
    """Run each controller of ``controllers`` (name -> controller) in ``scenario`` on the true
    ``robot``, interleaved step by step. Returns name -> (Result, per-step stats).

    Raises:
        whatever a loop raised (the first one, after every loop has stopped).
    """
    turns = Turns(controllers, on_round)
    wrapped = {k: TakingTurns(c, turns, k) for k, c in controllers.items()}
    results, errors = {}, {}

    def loop(key: str) -> None:
        turns.wait(key)
        try:
            results[key] = run(scenario, wrapped[key], robot, progress=False)
        except BaseException as exc:  # noqa: BLE001 (re-raised in the caller's thread below)
            errors[key] = exc
        finally:
            turns.pass_on(key, leaving=True)

    threads = [threading.Thread(target=loop, args=(k,), name=f"loop-{k}") for k in controllers]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    if errors:
        key, exc = next(iter(errors.items()))
        raise exc
    return {k: (results[k], wrapped[k].log) for k in controllers}
