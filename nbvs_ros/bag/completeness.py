"""What a recorded session is missing: sample continuity per (block topic, run), latched outputs.

The recorder feeds every SignalBlock header (:func:`~nbvs_ros.bag.cdr.signal_block_info`, no
data copy) and every other message's topic into a :class:`Completeness`; when the bag closes,
:meth:`Completeness.problems` lists, one line each, the runs with gaps (blocks or samples
lost), runs without their first or last block, runs missing on a block topic that recorded
other runs, runs the session summary names but the bag lacks, and expected latched outputs
without a message.  The list goes into the bag's ``custom_data`` (:data:`INCOMPLETE_KEY`, a
JSON list) and into the recorder's ``closed`` status.  ROS-free.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from .cdr import SignalBlockInfo

#: custom_data key of the recorder's list of what the bag misses (JSON list of strings).
INCOMPLETE_KEY = "nbvs.incomplete"


@dataclass
class _Track:
    """Continuity of one run on one block topic."""

    first_block: int = -1
    next_block: int = 0
    next_sample: int = 0
    blocks: int = 0
    gaps: int = 0
    lost_blocks: int = 0
    lost_samples: int = 0
    first_gap: str = ""
    last: bool = False

    def add(self, info: SignalBlockInfo) -> None:
        if self.blocks and info.block_index < self.next_block:
            return  # a repeat (transient-local replay to a late reader): nothing new
        if self.blocks == 0:
            self.first_block = info.block_index
        elif info.block_index != self.next_block or info.first_sample_index != self.next_sample:
            self.gaps += 1
            self.lost_blocks += info.block_index - self.next_block
            self.lost_samples += max(info.first_sample_index - self.next_sample, 0)
            if not self.first_gap:
                self.first_gap = (
                    f"blocks {self.next_block}-{info.block_index - 1}"
                    if info.block_index - 1 > self.next_block
                    else f"block {self.next_block}"
                )
        self.next_block = info.block_index + 1
        self.next_sample = info.first_sample_index + info.n_samples
        self.blocks += 1
        self.last = self.last or info.last


class Completeness:
    """Tracks one session's recorded messages; see the module docstring."""

    def __init__(
        self,
        block_topics: Iterable[str],
        latched_topics: Iterable[str],
        solo_topics: Iterable[str] = (),
    ) -> None:
        """``solo_topics``: block topics whose runs live on that topic alone (e.g. the
        thermal noise record of a calibration): checked there, never expected elsewhere."""
        self.block_topics = frozenset(block_topics)
        self.latched_topics = tuple(latched_topics)
        self.solo_topics = frozenset(solo_topics)
        self.tracks: dict[tuple[str, str], _Track] = {}
        self.counts: dict[str, int] = {}

    def block(self, topic: str, info: SignalBlockInfo) -> None:
        self.tracks.setdefault((topic, info.run_id), _Track()).add(info)

    def message(self, topic: str) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def open_runs(self) -> list[tuple[str, str]]:
        """(topic, run id) of runs begun but without their last block yet."""
        return sorted(k for k, t in self.tracks.items() if not t.last)

    def awaited(self, summary: Mapping | None = None, latched: bool = True) -> list[str]:
        """What a closing bag still waits for (empty: close).

        Runs begun without their last block; the summary's runs not yet complete on every
        block topic that recorded runs; with ``latched``, latched outputs without a message.
        Messages of different writers are not ordered: the 'end' event can overtake the
        estimator's outputs, and a large latched message whose fragments DDS repairs (after a
        heartbeat period) arrives late - closing on silence alone lost them.
        """
        out = [f"{t} run {r}" for t, r in self.open_runs()]
        topics = self._run_topics()
        for run in _summary_runs(summary):
            out.extend(
                f"{t} run {run}"
                for t in topics
                if (t, run) not in self.tracks  # begun ones are in open_runs
            )
        if latched:
            out.extend(t for t in self.latched_topics if not self.counts.get(t))
        return out

    def _run_topics(self) -> list[str]:
        """The block topics on which every (non-solo) run is expected."""
        return sorted({t for t, _r in self.tracks if t not in self.solo_topics})

    def problems(self, summary: Mapping | None = None, latched: bool = True) -> list[str]:
        """What is missing, one line per topic and run (empty: nothing is).

        ``summary``: the session summary of the 'end' event; its runs (MIIC iterations, hard
        reference) must be in the bag.  ``latched``: expect a message on every latched output
        (a session that finished; a failed one legitimately lacks its later outputs).
        """
        out: list[str] = []
        runs = sorted({r for _t, r in self.tracks} | set(_summary_runs(summary)))
        topics = self._run_topics()
        for run in runs:
            solo = sorted(t for t, r in self.tracks if r == run and t in self.solo_topics)
            for topic in solo or topics:
                t = self.tracks.get((topic, run))
                if t is None:
                    out.append(f"{topic} run {run}: not recorded")
                    continue
                what = []
                if t.first_block > 0:
                    what.append(f"first {t.first_block} blocks missing")
                if t.gaps:
                    what.append(
                        f"{t.gaps} gap(s), {t.lost_blocks} blocks / {t.lost_samples} samples "
                        f"lost (first: {t.first_gap})"
                    )
                if not t.last:
                    what.append(f"no last block (after block {t.next_block - 1})")
                if what:
                    out.append(f"{topic} run {run}: " + "; ".join(what))
            if not topics and not solo:  # a solo run (checked above) needs no run topic
                out.append(f"run {run}: no blocks recorded")
        if latched:
            out.extend(f"{t}: no message" for t in self.latched_topics if not self.counts.get(t))
        return out


def _summary_runs(summary: Mapping | None) -> list[str]:
    """Run ids a session summary names (its iterations and hard run); anything malformed in
    it (the summary comes from a client over the graph) is ignored, never raised on."""
    if not isinstance(summary, Mapping):
        return []
    miic = summary.get("miic")
    iterations = miic.get("iterations") if isinstance(miic, Mapping) else None
    runs = [
        it["run_id"]
        for it in (iterations if isinstance(iterations, list) else [])
        if isinstance(it, Mapping) and isinstance(it.get("run_id"), str) and it["run_id"]
    ]
    hard = summary.get("hard_run_id")
    if isinstance(hard, str) and hard:
        runs.append(hard)
    return runs


def incomplete_of(custom_data: Mapping[str, str]) -> list[str]:
    """The recorder's list of what a bag misses (from its custom_data); [] if none/unknown."""
    text = custom_data.get(INCOMPLETE_KEY, "")
    if not text:
        return []
    try:
        items = json.loads(text)
    except ValueError:
        return [text]
    return [str(i) for i in items] if isinstance(items, list) else [str(items)]
