"""Fault injection for tests: ``KIND@N`` fires once, when a sample count reaches N.

Counts are samples per channel since the server started, over every task:

* ``underflow@N``: the AO generation stops after N generated samples with -200290, as if
  the application had not written in time (reported on the next write, stop or status
  query of the AO task, like the real driver).
* ``read-timeout@N``: the acquisition stalls after N acquired AI samples: reads that wait
  for later samples time out with -200284.
* ``overflow@N``: the AI buffer overflows after N acquired samples: -200279 on the next read.
* ``exit@N``: the process exits abruptly (status 3, no clean-up: a crashed or killed
  server) when the AO generation reaches N samples.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from ...errors import NbvsError

log = logging.getLogger(__name__)

KINDS = ("underflow", "read-timeout", "overflow", "exit")


class FaultSpecError(NbvsError, ValueError):
    """A bad ``--fault`` value (one line naming it and the form expected)."""


def parse_fault(text: str) -> tuple[str, int]:
    """``'underflow@5000'`` -> ``('underflow', 5000)``."""
    kind, sep, count = text.partition("@")
    if not sep or kind not in KINDS or not count.isdigit():
        raise FaultSpecError(
            f"bad fault {text!r}: use KIND@N with KIND one of {', '.join(KINDS)} and N a "
            "sample count >= 0, e.g. underflow@50000"
        )
    return kind, int(count)


@dataclass
class FaultPlan:
    """The faults still to fire: kind -> sample count."""

    at: dict[str, int] = field(default_factory=dict)

    @classmethod
    def from_specs(cls, specs: list[str], exit_after_samples: int | None = None) -> FaultPlan:
        plan = cls()
        for spec in specs:
            kind, n = parse_fault(spec)
            if kind in plan.at:
                raise FaultSpecError(f"fault {kind!r} given twice; give each kind once")
            plan.at[kind] = n
        if exit_after_samples is not None:
            plan.at["exit"] = exit_after_samples
        return plan

    def pending(self, kind: str) -> int | None:
        return self.at.get(kind)

    def fire(self, kind: str) -> None:
        """The fault fires now: logged (a warning, also without ``--verbose``), then gone."""
        n = self.at.pop(kind, None)
        if n is not None:
            log.warning("fault %s@%d fired", kind, n)
