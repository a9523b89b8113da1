"""The package-wide error base: every error nbvs_ros raises on purpose is an :class:`NbvsError`.

An error names the problem and the fix in one line, ``"<problem>; <fix>"``, fit for an
``error: ...`` line of the CLI or a service response.  The concrete errors keep their
standard-library base too (``ValueError`` for bad input, ``RuntimeError`` for a failed step,
``TimeoutError`` for a wait), so ``except ValueError`` keeps working::

    class AnalysisInputError(NbvsError, ValueError): ...

    raise AnalysisInputError("force is never positive", "check the sign of the deflection")

Most errors pass one message that already holds both parts; it is kept as it is.  This module
imports nothing, so every layer (``core`` included) may import it.
"""

from __future__ import annotations


class NbvsError(Exception):
    """An error of nbvs_ros: the problem and the fix, one line.

    Parameters
    ----------
    problem : str
        What is wrong, naming the value or the step (e.g. ``"tip radius 1 m is outside the
        AFM range 1e-09-0.0001 m"``), or the whole one-line message.
    fix : str, optional
        What to do about it (e.g. ``"pass the radius in metres (e.g. 57e-9 for 57 nm)"``);
        empty when ``problem`` already says it.

    Attributes
    ----------
    problem, fix : str
        The two parts; ``str(error)`` is ``"<problem>; <fix>"`` (just ``problem`` without a
        fix).
    """

    def __init__(self, problem: str, fix: str = "") -> None:
        self.problem = problem
        self.fix = fix
        super().__init__(f"{problem}; {fix}" if fix else problem)
