"""Every compiled kernel documents each of its arguments, in order, as numpydoc ``name : type``
lines of a Parameters section (what ruff's D417 checks for a section that exists; this checks
that the section exists and follows the signature)."""

from __future__ import annotations

import inspect
import re

import igp_sim.core.cell_polygons  # noqa: F401 - every module with compiled functions
import igp_sim.nodes.publishing_loop  # noqa: F401
import igp_sim.study.life  # noqa: F401
from igp_sim.core import jit


def documented(func: object) -> list[str]:
    """The argument names of the Parameters section of ``func``'s docstring."""
    doc = inspect.getdoc(func) or ''
    match = re.search(r'^Parameters\n-{10,}\n(.*?)(?:\n\n[A-Z][a-z]+\n-{3,}|\Z)', doc,
                      re.S | re.M)
    if match is None:
        return []
    return re.findall(r'^(\w+) : \S', match.group(1), re.M)


def test_every_compiled_function_documents_its_arguments_in_order() -> None:
    assert len(jit.COMPILED) > 40  # the stream, stepper, loop, transducer, hold, life
    missing = {}
    for func in jit.COMPILED:
        names = list(inspect.signature(func).parameters)
        if documented(func) != names:
            missing[f'{func.__module__}.{func.__qualname__}'] = (names, documented(func))
    assert not missing, missing


def test_the_documentation_reader_finds_the_parameters() -> None:
    def example(a: int, b: float) -> None:
        """Summary.

        Parameters
        ----------
        a : int
            The first.
        b : float
            The second,
            over two lines.

        Returns
        -------
        nothing
        """
    assert documented(example) == ['a', 'b']
    assert documented(documented) == []
