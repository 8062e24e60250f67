"""Where a cold start's compile time goes: every numba compilation that ``igp-sim precompile``
makes on an empty cache, with the CPU seconds of each compiled function by itself (its callees
compiled inside it subtracted) and inclusive, from numba's ``numba:compile`` events.

    IGP_SIM_CACHE_DIR=$(mktemp -d) python benchmarks/compile_profile.py

(Without an empty cache the functions load from it and the list is short.) The compilations
form a chain: a caller is typed only once its callees are compiled, so the inclusive time of
the entry points (``warm_start``, ``advance_chunk``, ``publish_loop``) holds those below.
"""

from __future__ import annotations

import time

from numba.core import event


class _Timer(event.Listener):
    """CPU seconds per compiled function, by itself and inclusive."""

    def __init__(self) -> None:
        self.stack: list[list] = []  # [name, start, children's time]
        self.own: dict[str, float] = {}
        self.inclusive: dict[str, float] = {}

    def on_start(self, ev: event.Event) -> None:
        func = ev.data['dispatcher'].py_func
        name = f'{func.__module__.rsplit(".", 1)[-1]}.{func.__qualname__}'
        self.stack.append([name, time.process_time(), 0.0])

    def on_end(self, ev: event.Event) -> None:
        name, began, children = self.stack.pop()
        spent = time.process_time() - began
        self.own[name] = self.own.get(name, 0.0) + spent - children
        self.inclusive[name] = self.inclusive.get(name, 0.0) + spent
        if self.stack:
            self.stack[-1][2] += spent


def main() -> int:
    began, cpu = time.perf_counter(), time.process_time()
    timer = _Timer()
    event.register('numba:compile', timer)
    from igp_sim.core import jit, startup
    from igp_sim.core.pressure import PressureModel
    from igp_sim.nodes import publishing_loop
    from igp_sim.parameters import ModelParameters

    model = PressureModel.build(ModelParameters())
    startup.precompile(model)
    publishing_loop.exercise(model)
    print(f'cache {jit.CACHE_DIR}: {time.perf_counter() - began:.1f} s wall, '
          f'{time.process_time() - cpu:.1f} s CPU in all (imports and model build included)')
    print(f'{"own CPU s":>10} {"inclusive":>10}  function')
    for name in sorted(timer.own, key=timer.own.get, reverse=True):
        print(f'{timer.own[name]:10.2f} {timer.inclusive[name]:10.2f}  {name}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
